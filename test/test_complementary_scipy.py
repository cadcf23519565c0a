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
  - the complementary pair: LP = sosfiltfilt(L, x), HP = x - LP.
The last line printed is "N passed, M failed"; the exit status is non-zero
on any failure.
"""

import subprocess
import sys

import numpy as np
from scipy import signal

TOOL = None  # set from argv[1]
DESIGN_TOL = 1e-12
FILTER_TOL = 1e-10

PASSED = 0
FAILED = 0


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
    proc = subprocess.run([TOOL] + [str(a) for a in args], input=text, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, universal_newlines=True, timeout=60)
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
        proc = subprocess.run([TOOL, "batch"], input="".join(parts), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, universal_newlines=True, timeout=600)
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


def test_complementary(batch):
    rng = np.random.default_rng(11)
    for order in (1, 2, 3, 4, 6, 8):
        for fc in (7.5, 20.0, 400.0):
            sos = signal.butter(order, fc, btype="low", output="sos", fs=FS_HZ)
            x = np.cumsum(rng.standard_normal(4000)) * 1e-6 + 1e-3
            what = "complementary N=%d fc=%g" % (order, fc)

            def chk(got, x=x, lp_ref=signal.sosfiltfilt(sos, x), what=what):
                if not not_refused(got, what):
                    return
                lp, hp = got[:x.size], got[x.size:]
                e1 = rel_err(lp, lp_ref)
                e2 = np.max(np.abs(hp - (x - lp_ref))) / np.max(np.abs(x))
                e3 = np.max(np.abs(lp + hp - x)) / np.max(np.abs(x))
                check(e1 <= FILTER_TOL and e2 <= FILTER_TOL and e3 <= 1e-12,
                      what + ": LP %.3g, HP %.3g, LP+HP-x %.3g" % (e1, e2, e3))

            batch.add(["complementary", order, fc, FS_HZ], x, chk)


def main():
    global TOOL
    if len(sys.argv) != 2:
        print("usage: test_complementary_scipy.py PATH_TO_poi_filter_tool")
        return 2
    TOOL = sys.argv[1]
    tests = (test_butter_sos, test_butter_ba, test_other_sample_rate, test_filters,
             test_ba_filters, test_padlen_and_short_signals, test_complementary)
    batch = Batch()
    for t in tests:
        try:
            t(batch)
            batch.run()
        except Exception as exc:  # a crash counts as one failure of that test
            check(False, "%s raised %r" % (t.__name__, exc))
    print("%d passed, %d failed" % (PASSED, FAILED))
    return 0 if FAILED == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
