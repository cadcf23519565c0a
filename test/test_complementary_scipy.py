#!/usr/bin/python3
"""Independent SciPy oracle for the Butterworth design and zero-phase filters
of poi_motion (include/poi_motion/estimation/complementary_filter.hpp).

Usage: /usr/bin/python3 test/test_complementary_scipy.py PATH_TO_poi_filter_tool

Cross-checks, through the helper program src/apps/poi_filter_tool.cpp:
  - butter(N, fc, btype, output='sos', fs=fs) coefficient by coefficient and by
    frequency response (sosfreqz), and butter(..., output='ba'), to 1e-12,
    for orders 1..8, low and high, cut-offs from 1e-4 to 0.49 of fs;
  - sosfilt and lfilter (zero initial state), sosfiltfilt and filtfilt
    (defaults: padtype='odd', default padlen and initial conditions) to 1e-10
    relative on random signals of several lengths, down to padlen + 1;
  - the padding lengths, and that a signal of exactly padlen samples is
    refused by both;
  - the complementary pair: LP = sosfiltfilt(L, x), HP = x - LP, and HP
    against an independent oracle (seed 001, Appendix B): SciPy's own
    Butterworth high-pass, sosfiltfilt(butter(N, fc, 'high'), x), in the
    interior (where the padding's edge transients have decayed); sums of sines
    through LP and HP come out scaled by |L|^2 and |H|^2 of SciPy's designs
    with zero phase; and |L|^2 + |H|^2 = 1 (sosfreqz of SciPy's and of the
    tool's low- and high-pass designs) and eq. B.1 at the prewarped frequency.
The last line printed is "N passed, M failed"; the exit status is non-zero
on any failure.
"""

import os
import sys

import numpy as np
from scipy import signal

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import timed_run  # noqa: E402

TOOL = None  # set from argv[1]
DESIGN_TOL = 1e-12
FILTER_TOL = 1e-10

PASSED = 0
FAILED = 0
BATCH_SECONDS = []  # (jobs, wall seconds) of each tool batch, printed at the end


def check(ok, what):
    global PASSED, FAILED
    if ok:
        PASSED += 1
    else:
        FAILED += 1
        print("FAIL: " + what)


def run(args, stdin_values=None):
    """One tool process (used for the refusals: exit status and message)."""
    text = None
    if stdin_values is not None:
        text = "".join("%.17g\n" % v for v in stdin_values)
    # One refusal takes a few ms; 30 s only stops a hung tool (timed_run names the command).
    proc = timed_run.run([TOOL] + [str(a) for a in args], timeout=30, check=False, input=text,
                         capture_output=True)
    return proc.returncode, proc.stdout, proc.stderr


class Batch:
    """Jobs for `poi_filter_tool batch`, run in one process; each job's check
    is called with the numbers the tool returned (None if it refused the job)."""

    def __init__(self):
        self.jobs = []

    def add(self, args, x, check_fn):
        self.jobs.append(([str(a) for a in args], [] if x is None else list(x), check_fn))

    def run(self):
        parts = []
        for args, x, _ in self.jobs:
            parts.append(" ".join(args) + " %d\n" % len(x))
            parts.append("".join("%.17g\n" % v for v in x))
        # The largest batch (the complementary jobs, ~270k samples) takes ~0.7 s; 60 s
        # (~80x) only stops a hung tool.
        proc = timed_run.run([TOOL, "batch"], timeout=60, check=False, input="".join(parts),
                             capture_output=True)
        BATCH_SECONDS.append((len(self.jobs), proc.seconds))
        if proc.returncode != 0:
            raise AssertionError("batch exited with %d: %s" % (proc.returncode, proc.stderr.strip()))
        tokens = proc.stdout.split()
        pos = 0
        for args, _, check_fn in self.jobs:
            m = int(tokens[pos])
            pos += 1
            values = None
            if m >= 0:
                values = np.array([float(t) for t in tokens[pos:pos + m]])
                pos += m
            try:
                check_fn(values)
            except Exception as exc:  # a crash in a check counts as its failure
                check(False, "%s: check raised %r" % (" ".join(args), exc))
        self.jobs = []


def rel_err(actual, expected):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    if actual.shape != expected.shape:
        return np.inf
    scale = max(np.max(np.abs(expected)), 1e-300)
    return np.max(np.abs(actual - expected)) / scale


BTYPES = ("low", "high")
FS_HZ = 8000.0
# Cut-offs [Hz] at 8 kHz: 1e-4 fs up to 0.49 fs, and the seed-like 7.5 Hz.
CUTOFFS_HZ = (0.8, 7.5, 137.0, 1000.0, 2000.0, 3920.0)


def not_refused(values, what):
    if values is None:
        check(False, what + ": refused by the tool")
        return False
    return True


def test_butter_sos(batch):
    for order in range(1, 9):
        for btype in BTYPES:
            for fc in CUTOFFS_HZ:
                what = "butter sos N=%d %s fc=%g" % (order, btype, fc)
                ref = signal.butter(order, fc, btype=btype, output="sos", fs=FS_HZ)

                def chk(got, ref=ref, what=what):
                    if not not_refused(got, what):
                        return
                    if got.size != ref.size:
                        check(False, what + ": %d coefficients, SciPy %d" % (got.size, ref.size))
                        return
                    got = got.reshape(-1, 6)
                    # Section by section: b relative to max|b| of that section, a to max|a|.
                    err = 0.0
                    for s in range(ref.shape[0]):
                        err = max(err, rel_err(got[s, :3], ref[s, :3]), rel_err(got[s, 3:], ref[s, 3:]))
                    check(err <= DESIGN_TOL, what + ": coefficient error %.3g" % err)
                    # Overall transfer function.
                    w = np.linspace(0.0, np.pi, 257)
                    _, h_ref = signal.sosfreqz(ref, worN=w)
                    _, h_got = signal.sosfreqz(got, worN=w)
                    herr = np.max(np.abs(h_got - h_ref)) / np.max(np.abs(h_ref))
                    check(herr <= DESIGN_TOL, what + ": response error %.3g" % herr)

                batch.add(["butter", order, fc, FS_HZ, btype, "sos"], None, chk)


def test_butter_ba(batch):
    for order in range(1, 9):
        for btype in BTYPES:
            for fc in CUTOFFS_HZ:
                what = "butter ba N=%d %s fc=%g" % (order, btype, fc)
                b_ref, a_ref = signal.butter(order, fc, btype=btype, output="ba", fs=FS_HZ)

                def chk(got, b_ref=b_ref, a_ref=a_ref, what=what):
                    if not not_refused(got, what):
                        return
                    nb = int(got[0])
                    b, a = got[1:1 + nb], got[1 + nb:]
                    eb, ea = rel_err(b, b_ref), rel_err(a, a_ref)
                    check(eb <= DESIGN_TOL and ea <= DESIGN_TOL,
                          what + ": b error %.3g, a error %.3g" % (eb, ea))

                batch.add(["butter", order, fc, FS_HZ, btype, "ba"], None, chk)


def test_other_sample_rate(batch):
    for order, fc, fs in ((3, 100.0, 1000.0), (4, 0.3, 2.0), (2, 7.5e-3, 1.0), (5, 45.0, 100.0)):
        for btype in BTYPES:
            what = "butter sos N=%d %s fc=%g fs=%g" % (order, btype, fc, fs)
            ref = signal.butter(order, fc, btype=btype, output="sos", fs=fs)

            def chk(got, ref=ref, what=what):
                if not not_refused(got, what):
                    return
                got = got.reshape(-1, 6)
                check(got.shape == ref.shape
                      and np.max(np.abs(got - ref)) <= DESIGN_TOL * np.max(np.abs(ref)), what)

            batch.add(["butter", order, fc, fs, btype, "sos"], None, chk)


def add_filter_job(batch, cmd, args, x, ref, what):
    def chk(y):
        if not not_refused(y, what):
            return
        e = rel_err(y, ref)
        check(e <= FILTER_TOL, what + ": error %.3g" % e)

    batch.add([cmd] + args, x, chk)


def test_filters(batch):
    # sos: cut-offs down to 7.5 Hz at 8 kHz (f_c / fs ~ 1e-3).  Much lower,
    # SciPy's own sosfilt_zi (a solve of I - A with a condition number ~
    # (fs / f_c)^2) is only good to ~1e-10 and the comparison measures that.
    rng = np.random.default_rng(20240601)
    for order in range(1, 9):
        for btype in BTYPES:
            for fc in (7.5, 137.0, 1000.0, 3500.0):
                sos = signal.butter(order, fc, btype=btype, output="sos", fs=FS_HZ)
                padlen = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
                for n in (padlen + 1, padlen + 7, 200, 3000):
                    x = rng.standard_normal(n) + 0.3 * np.cumsum(rng.standard_normal(n)) / np.sqrt(n)
                    tag = "N=%d %s fc=%g n=%d" % (order, btype, fc, n)
                    args = [order, fc, FS_HZ, btype]
                    add_filter_job(batch, "sosfilt", args, x, signal.sosfilt(sos, x), "sosfilt " + tag)
                    add_filter_job(batch, "sosfiltfilt", args, x, signal.sosfiltfilt(sos, x),
                                   "sosfiltfilt " + tag)


def test_ba_filters(batch):
    # (b, a) filters of high order and low cut-off are ill-conditioned (SciPy
    # recommends sos); the cross-check keeps them where double precision holds.
    rng = np.random.default_rng(7)
    for order in range(1, 9):
        for btype in BTYPES:
            for fc in (400.0, 1000.0, 2500.0):
                if order >= 7 and fc < 1000.0:
                    continue
                b, a = signal.butter(order, fc, btype=btype, output="ba", fs=FS_HZ)
                padlen = 3 * max(len(a), len(b))
                for n in (padlen + 1, 500, 3000):
                    x = rng.standard_normal(n)
                    tag = "N=%d %s fc=%g n=%d" % (order, btype, fc, n)
                    args = [order, fc, FS_HZ, btype]
                    add_filter_job(batch, "lfilter", args, x, signal.lfilter(b, a, x), "lfilter " + tag)
                    add_filter_job(batch, "filtfilt", args, x, signal.filtfilt(b, a, x),
                                   "filtfilt " + tag)


def test_padlen_and_short_signals(batch):
    rng = np.random.default_rng(3)
    for order in range(1, 9):
        for btype in BTYPES:
            fc = 300.0
            sos = signal.butter(order, fc, btype=btype, output="sos", fs=FS_HZ)
            b, a = signal.butter(order, fc, btype=btype, output="ba", fs=FS_HZ)
            pad_sos = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
            pad_ba = 3 * max(len(a), len(b))
            what = "padlen N=%d %s" % (order, btype)

            def chk(got, expected=[pad_sos, pad_ba], what=what):
                if not_refused(got, what):
                    check(list(got) == expected, what + ": %s, SciPy %s" % (list(got), expected))

            batch.add(["padlen", order, fc, FS_HZ, btype], None, chk)
            # A signal of exactly padlen samples: SciPy raises ValueError, the
            # tool (one process, to see its exit status and message) refuses it.
            for cmd, pad, ref in (("sosfiltfilt", pad_sos, lambda x: signal.sosfiltfilt(sos, x)),
                                  ("filtfilt", pad_ba, lambda x: signal.filtfilt(b, a, x))):
                x = rng.standard_normal(pad)
                try:
                    ref(x)
                    scipy_refuses = False
                except ValueError:
                    scipy_refuses = True
                rc, _, err = run([cmd, order, fc, FS_HZ, btype], x)
                check(scipy_refuses and rc != 0 and "padding length" in err,
                      "%s N=%d %s refuses %d samples (rc %d, %s)" % (cmd, order, btype, pad, rc, err.strip()))


# The complementary pair (seed 001, eq. 4 and Appendix B).  The tool gives
# LP_zp(x) = sosfiltfilt(L, x) and HP_zp(x) = x - LP_zp(x).  Appendix B: the
# zero-phase Butterworth pair of one order and cut-off is power complementary,
# |L|^2 + |H|^2 = 1, so HP_zp must be the zero-phase Butterworth high-pass,
# sosfiltfilt(H, x) with H = butter(n, f_c, btype='high'): response |H|^2,
# zero phase.  The two differ only by the padding's edge transients, which
# decay like r^k (r the largest pole radius; L and H have the same poles), so
# they are compared in the interior, MARGIN_DECAY of the transient away from
# both ends.
MARGIN_DECAY = 1e-13


def cond_tol(fc, fs=FS_HZ):
    """Tolerance of the complementary-pair checks at cut-off fc.

    The poles sit ~2 pi fc / fs from z = 1 (or from z = -1 near Nyquist), so the
    designs and the zero-phase filters lose digits like kappa = (fs / min(fc,
    fs/2 - fc))^2: SciPy's own |L|^2 + |H|^2 is 1 only to 7.7e-10 at fc = 1e-4 fs.
    Measured on this tool and SciPy 1.10 (the largest error of each check and
    its share of this tolerance are printed at the end): errors grow with kappa
    (HP vs sosfiltfilt(butter high) interior 8.5e-12 of max|x| at 7.5 Hz, 8e-15
    at 400 Hz; sine gains 2.1e-12 at 20 Hz; power sums 7.7e-10 at 0.8 Hz, 3.6e-15
    at 2 kHz), and the largest is 0.09 of 1e-13 + eps kappa (N = 8, 137 Hz):
    >= 11x head room at every cut-off."""
    kappa = (fs / min(fc, fs / 2.0 - fc)) ** 2
    return 1e-13 + np.finfo(float).eps * kappa


MEASURED = {}  # check -> (largest error / its tolerance, error, case), printed at the end


def measured(what, err, tol, case):
    ratio = float(err) / tol
    if what not in MEASURED or ratio > MEASURED[what][0]:
        MEASURED[what] = (ratio, float(err), case)
    return err <= tol


def zero_phase_margin(order, fc, fs=FS_HZ):
    """Samples after which the edge transients of sosfiltfilt with L or H have decayed by MARGIN_DECAY."""
    r = 0.0
    for btype in BTYPES:
        for sec in signal.butter(order, fc, btype=btype, output="sos", fs=fs):
            r = max(r, np.max(np.abs(np.roots(sec[3:]))))
    return int(np.ceil(np.log(MARGIN_DECAY) / np.log(r)))


def butter_power(order, fc, btype, w, fs=FS_HZ):
    """|H(e^{jw})|^2 of SciPy's own Butterworth design."""
    _, h = signal.sosfreqz(signal.butter(order, fc, btype=btype, output="sos", fs=fs), worN=w)
    return np.abs(h) ** 2


def test_complementary(batch):
    rng = np.random.default_rng(11)
    for order in (1, 2, 3, 4, 6, 8):
        for fc in (7.5, 20.0, 400.0):
            m = zero_phase_margin(order, fc)
            n = max(4000, 2 * m + 2000)  # >= 2000 interior samples
            sos = signal.butter(order, fc, btype="low", output="sos", fs=FS_HZ)
            sos_high = signal.butter(order, fc, btype="high", output="sos", fs=FS_HZ)
            x = np.cumsum(rng.standard_normal(n)) * 1e-6 + 1e-3
            what = "complementary N=%d fc=%g n=%d" % (order, fc, n)

            def chk(got, x=x, m=m, fc=fc, lp_ref=signal.sosfiltfilt(sos, x),
                    hp_butter=signal.sosfiltfilt(sos_high, x), what=what):
                if not not_refused(got, what):
                    return
                if got.size != 2 * x.size:
                    check(False, what + ": %d numbers, expected %d" % (got.size, 2 * x.size))
                    return
                lp, hp = got[:x.size], got[x.size:]
                scale = np.max(np.abs(x))
                e1 = rel_err(lp, lp_ref)
                check(e1 <= FILTER_TOL, what + ": LP vs sosfiltfilt(L, x): %.3g" % e1)
                e2 = np.max(np.abs(hp - (x - lp_ref))) / scale
                check(e2 <= FILTER_TOL, what + ": HP vs x - sosfiltfilt(L, x): %.3g" % e2)
                # The independent oracle: SciPy's Butterworth high-pass, zero phase, away from the edges.
                inner = slice(m, x.size - m)
                e3 = np.max(np.abs(hp[inner] - hp_butter[inner])) / scale
                check(measured("HP vs sosfiltfilt(butter high), interior / max|x|", e3, cond_tol(fc), what),
                      what + ": HP vs sosfiltfilt(butter(high), x) in [%d, %d): %.3g of max|x|"
                      % (m, x.size - m, e3))

            batch.add(["complementary", order, fc, FS_HZ], x, chk)


def test_complementary_sine_gains(batch):
    """HP_zp and LP_zp of a sum of sines: in the interior each sine comes out
    scaled by |H|^2 (resp. |L|^2) of SciPy's own designs and not shifted (zero
    phase); a least-squares fit of sin and cos of every frequency gives both."""
    rng = np.random.default_rng(5)
    for order in (1, 2, 3, 4, 6, 8):
        for fc in (20.0, 400.0):
            freqs = fc * np.array([0.25, 0.5, 0.9, 1.0, 1.1, 2.0, 4.0])
            phases = rng.uniform(0.0, 2.0 * np.pi, freqs.size)
            m = zero_phase_margin(order, fc)
            n = 2 * m + max(2000, int(np.ceil(4 * FS_HZ / freqs.min())))  # 4 periods of the lowest sine
            t = np.arange(n) / FS_HZ
            arg = 2.0 * np.pi * freqs[None, :] * t[:, None] + phases[None, :]
            x = np.sin(arg).sum(axis=1)
            inner = slice(m, n - m)
            basis = np.hstack([np.sin(arg[inner]), np.cos(arg[inner])])
            w = 2.0 * np.pi * freqs / FS_HZ
            gains = {"HP": butter_power(order, fc, "high", w), "LP": butter_power(order, fc, "low", w)}
            what = "complementary sines N=%d fc=%g" % (order, fc)

            def chk(got, x=x, inner=inner, basis=basis, gains=gains, freqs=freqs, tol=cond_tol(fc), what=what):
                if not not_refused(got, what):
                    return
                for name, y in (("LP", got[:x.size]), ("HP", got[x.size:])):
                    coef = np.linalg.lstsq(basis, y[inner], rcond=None)[0]
                    in_phase, quadrature = coef[:freqs.size], coef[freqs.size:]
                    err = np.abs(in_phase - gains[name])
                    k = int(np.argmax(err))
                    check(measured("sine gain vs |butter|^2", err[k], tol, what),
                          "%s: %s gain at %g Hz %.15g, |butter(%s)|^2 %.15g" % (
                              what, name, freqs[k], in_phase[k], "high" if name == "HP" else "low", gains[name][k]))
                    q = np.max(np.abs(quadrature))
                    check(measured("sine quadrature (zero phase)", q, tol, what),
                          "%s: %s not zero phase: quadrature %.3g" % (what, name, q))

            batch.add(["complementary", order, fc, FS_HZ], x, chk)


def test_power_complementary(batch):
    """Appendix B, eq. B.1 / B.2, in the frequency domain: SciPy's own low-
    and high-pass designs (sosfreqz) and the tool's designs sum to one in
    power, and |L|^2 is eq. B.1 at the prewarped frequency tan(w/2) / tan(pi f_c / fs)."""
    w = np.concatenate([np.linspace(0.0, np.pi, 1025), 2.0 * np.pi * np.array(CUTOFFS_HZ) / FS_HZ])
    with np.errstate(divide="ignore", over="ignore"):  # w = 0 and w = pi: the limits 0 and 1 come out exactly
        for order in range(1, 9):
            for fc in CUTOFFS_HZ:
                what = "power complementary N=%d fc=%g" % (order, fc)
                low, high = butter_power(order, fc, "low", w), butter_power(order, fc, "high", w)
                tol = cond_tol(fc)
                e = np.max(np.abs(low + high - 1.0))
                check(measured("SciPy |L|^2 + |H|^2 - 1", e, tol, what), what + " (SciPy's designs): max ||L|^2 + |H|^2 - 1| = %.3g" % e)
                wp = np.tan(w / 2.0) / np.tan(np.pi * fc / FS_HZ)
                e_b1 = max(np.max(np.abs(low - 1.0 / (1.0 + wp ** (2 * order)))),
                           np.max(np.abs(high - 1.0 / (1.0 + wp ** (-2.0 * order)))))
                check(measured("SciPy |L|^2, |H|^2 vs eq. B.1", e_b1, tol, what), what + ": SciPy's |L|^2, |H|^2 vs eq. B.1: %.3g" % e_b1)

                tool = {}

                def keep_low(got, tool=tool):
                    tool["low"] = got

                def chk_high(got, tool=tool, tol=tol, what=what):
                    if not (not_refused(tool.get("low"), what + " low") and not_refused(got, what + " high")):
                        return
                    _, hl = signal.sosfreqz(tool["low"].reshape(-1, 6), worN=w)
                    _, hh = signal.sosfreqz(got.reshape(-1, 6), worN=w)
                    e = np.max(np.abs(np.abs(hl) ** 2 + np.abs(hh) ** 2 - 1.0))
                    check(measured("tool |L|^2 + |H|^2 - 1", e, tol, what), what + " (the tool's designs): max ||L|^2 + |H|^2 - 1| = %.3g" % e)

                batch.add(["butter", order, fc, FS_HZ, "low", "sos"], None, keep_low)
                batch.add(["butter", order, fc, FS_HZ, "high", "sos"], None, chk_high)


def main():
    global TOOL
    if len(sys.argv) != 2:
        print("usage: test_complementary_scipy.py PATH_TO_poi_filter_tool")
        return 2
    TOOL = sys.argv[1]
    tests = (test_butter_sos, test_butter_ba, test_other_sample_rate, test_filters,
             test_ba_filters, test_padlen_and_short_signals, test_complementary,
             test_complementary_sine_gains, test_power_complementary)
    batch = Batch()
    for t in tests:
        try:
            t(batch)
            batch.run()
        except Exception as exc:  # a crash counts as one failure of that test
            check(False, "%s raised %r" % (t.__name__, exc))
    for what, (ratio, err, case) in sorted(MEASURED.items()):
        print("  largest %-50s %.3g = %.3f of its tolerance (%s)" % (what, err, ratio, case))
    print("  tool batches (jobs, s): " + ", ".join("%d %.2f" % b for b in BATCH_SECONDS))
    if PASSED + FAILED == 0:  # a run that checked nothing guards nothing
        check(False, "no check ran")
    print("%d passed, %d failed" % (PASSED, FAILED))
    return 0 if FAILED == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
