#!/usr/bin/python3
"""Independent SciPy oracle for the plant model of poi_motion (eq. 7 and 17).

Usage: /usr/bin/python3 test/test_model_scipy.py PATH_TO_poi_run

For every config/scenario*.yaml (config is ../config relative to this file) it runs
`poi_run CONFIG --print-model`, which prints one JSON line

    {"mass_kg", "damping_n_s_per_m", "h_s", "sigma_force_n", "F", "G", "Q"}

and compares F and G with scipy.signal.cont2discrete((A, B, C, D), h,
method='zoh') for A = [[0, 1], [0, -c/m]], B = [[0], [1/m]], C = [[1, 0]],
D = [[0]], to 1e-12 relative, and Q with sigma^2 G G^T.  A few extra (m, c, h)
are tested through temporary scenario files, including c = 0 and a very heavy
damping.  SeriesExport checks `poi_run --csv --mat`: the .mat holds exactly the
CSV's columns, each an N x 1 double vector whose values print as the CSV's
text (12 significant digits) and are NaN exactly where the CSV cell is empty.
Every TestCase of the module runs (summary_main); the last line printed is
"N passed, M failed"; the exit status is non-zero unless every test ran and
passed.
"""

import glob
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from scipy.signal import cont2discrete

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

CONFIG_DIR = os.path.normpath(os.path.join(HERE, "..", "config"))
POI_RUN = None  # set from argv[1] in main()

RTOL = 1e-12


def run_print_model(config_path):
    """Runs poi_run CONFIG --print-model and returns the parsed JSON object."""
    # --print-model takes a few ms; 60 s only stops a hung poi_run (timed_run names it).
    proc = timed_run.run([POI_RUN, config_path, "--print-model"], timeout=60, check=False, capture_output=True)
    if proc.returncode != 0:
        raise AssertionError("poi_run %s --print-model exited with %d: %s"
                             % (config_path, proc.returncode, proc.stderr.strip()))
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if len(lines) != 1:
        raise AssertionError("expected one JSON line from --print-model, got %r" % proc.stdout)
    return json.loads(lines[0])


def scipy_zoh(m, c, h):
    A = np.array([[0.0, 1.0], [0.0, -c / m]])
    B = np.array([[0.0], [1.0 / m]])
    C = np.array([[1.0, 0.0]])
    D = np.array([[0.0]])
    Ad, Bd, _, _, dt = cont2discrete((A, B, C, D), h, method="zoh")
    assert dt == h
    return np.asarray(Ad, dtype=float), np.asarray(Bd, dtype=float).reshape(2)


def assert_close(tc, actual, expected, what, rtol=RTOL):
    """Elementwise |a - e| <= rtol * |e|, with an absolute floor of
    rtol * 1e-3 * max|e| for entries that are zero (or underflow) in one of
    the two, e.g. e^{-ah} for a very heavy damping."""
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    tc.assertEqual(actual.shape, expected.shape, what)
    tc.assertTrue(np.all(np.isfinite(actual)), "%s: non-finite entries %r" % (what, actual))
    scale = np.max(np.abs(expected))
    floor = rtol * 1e-3 * scale
    err = np.abs(actual - expected)
    tol = np.maximum(rtol * np.abs(expected), floor)
    bad = err > tol
    if np.any(bad):
        tc.fail("%s differs:\n actual   %r\n expected %r\n rel err  %r"
                % (what, actual.tolist(), expected.tolist(),
                   (err / np.maximum(np.abs(expected), 1e-300)).tolist()))


def check_model(tc, model, m=None, c=None, h=None, sigma=None):
    """Compares one --print-model object with SciPy; m, c, h, sigma (if
    given) are the values the scenario file asked for."""
    for key in ("mass_kg", "damping_n_s_per_m", "h_s", "sigma_force_n", "F", "G", "Q"):
        tc.assertIn(key, model)
    mm, cc, hh, ss = (float(model["mass_kg"]), float(model["damping_n_s_per_m"]),
                      float(model["h_s"]), float(model["sigma_force_n"]))
    if m is not None:
        tc.assertEqual(mm, m)
    if c is not None:
        tc.assertEqual(cc, c)
    if h is not None:
        tc.assertAlmostEqual(hh / h, 1.0, delta=1e-15)
    if sigma is not None:
        tc.assertEqual(ss, sigma)
    F = np.array(model["F"], dtype=float)
    G = np.array(model["G"], dtype=float)
    Q = np.array(model["Q"], dtype=float)
    tc.assertEqual(F.shape, (2, 2))
    tc.assertEqual(G.shape, (2,))
    tc.assertEqual(Q.shape, (2, 2))

    Fs, Gs = scipy_zoh(mm, cc, hh)
    label = "m=%r c=%r h=%r" % (mm, cc, hh)
    assert_close(tc, F, Fs, label + " F")
    assert_close(tc, G, Gs, label + " G")
    # Structure of eq. 7: F(1,0) = 0 and F(0,0) = 1 up to rounding.
    tc.assertLessEqual(abs(F[1, 0]), 1e-15, label)
    tc.assertLessEqual(abs(F[0, 0] - 1.0), RTOL, label)

    # Eq. 17 with the printed G and with SciPy's G.
    Qx = ss * ss * np.outer(G, G)
    assert_close(tc, Q, Qx, label + " Q vs sigma^2 G G^T (printed G)", rtol=1e-14)
    assert_close(tc, Q, ss * ss * np.outer(Gs, Gs), label + " Q vs sigma^2 G G^T (SciPy G)")
    # (s^2 G) G^T is evaluated entry by entry, so Q(0,1) and Q(1,0) may differ
    # in the last bit.
    tc.assertLessEqual(abs(Q[0, 1] - Q[1, 0]), 4e-16 * abs(Q[0, 1]), label + " Q symmetric")


class ConfigModels(unittest.TestCase):
    """One test per config/scenario*.yaml (methods added below)."""

    def test_config_dir_not_empty(self):
        self.assertTrue(glob.glob(os.path.join(CONFIG_DIR, "scenario*.yaml")), "no config/scenario*.yaml in " + CONFIG_DIR)


def _make_config_test(path):
    def test(self):
        check_model(self, run_print_model(path))
    return test


for _path in sorted(glob.glob(os.path.join(CONFIG_DIR, "scenario*.yaml"))):
    _name = "test_config_" + os.path.splitext(os.path.basename(_path))[0]
    setattr(ConfigModels, _name, _make_config_test(_path))


# (mass_kg, damping_n_s_per_m, h_encoder_ms, force_noise_n or None).  The
# default iteration (50 ms) must be a whole number of encoder periods and
# h_vision (8 ms) >= h_encoder.
EXTRA_CASES = [
    (4.0, 40.0, 0.125, None),        # the configured axis
    (4.0, 0.0, 0.125, None),         # c = 0: the double integrator
    (1.0, 0.0, 2.0, 0.5),            # c = 0, long period
    (0.5, 3.0, 1.0, None),
    (25.0, 2500.0, 0.05, 1.0),       # a h = 5e-3 at a short period
    (10.0, 1e4, 5.0, None),          # a h = 5
    (1.0, 1e6, 0.125, None),         # very heavy damping: a h = 125, e^{-ah} ~ 5e-55
    (0.1, 1e6, 1.0, 3.0),            # a h = 1e4, e^{-ah} = 0
    (1e4, 1e-3, 5.0, None),          # heavy mass, tiny damping
    (0.001, 1e6, 2.0, None),         # a h = 2e6: the closed form keeps F(0,0) = 1
]



class ExtraModels(unittest.TestCase):
    """Temporary scenario files with other (m, c, h)."""

    def _model_for(self, m, c, h_ms, sigma):
        plant = "plant: {mass_kg: %r, damping_n_s_per_m: %r%s}\n" % (
            m, c, "" if sigma is None else ", force_noise_n: %r" % sigma)
        sensors = "sensors: {h_encoder_ms: %r, h_vision_ms: 8}\n" % h_ms
        fd, path = tempfile.mkstemp(suffix=".yaml", prefix="h2_model_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(plant + sensors)
            return run_print_model(path)
        finally:
            os.unlink(path)

    def test_bad_plant_is_refused(self):
        fd, path = tempfile.mkstemp(suffix=".yaml", prefix="h2_model_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write("plant: {mass_kg: 0}\n")
            proc = timed_run.run([POI_RUN, path, "--print-model"], timeout=60, check=False, capture_output=True)
        finally:
            os.unlink(path)
        self.assertNotEqual(proc.returncode, 0)
        self.assertIn("plant.mass_kg", proc.stderr)
        self.assertEqual(proc.stdout.strip(), "")


def _make_extra_test(m, c, h_ms, sigma):
    def test(self):
        model = self._model_for(m, c, h_ms, sigma)
        check_model(self, model, m=m, c=c, h=h_ms * 1e-3, sigma=0.02 if sigma is None else sigma)
        if c == 0.0:
            # Closed form of the double integrator as a second oracle.
            h = h_ms * 1e-3
            assert_close(self, model["F"], [[1.0, h], [0.0, 1.0]], "double integrator F")
            assert_close(self, model["G"], [h * h / (2.0 * m), h / m], "double integrator G")
    return test


for _i, (_m, _c, _h, _s) in enumerate(EXTRA_CASES):
    setattr(ExtraModels, "test_extra_%02d_m%g_c%g_h%gms" % (_i, _m, _c, _h), _make_extra_test(_m, _c, _h, _s))



# Every name ends with its unit (README, "--mat FILE": "same names, units in
# them"); these three are dimensionless.
UNIT_SUFFIXES = ("_m_per_s2", "_s", "_m", "_n")
DIMENSIONLESS = ("die", "nis", "mode")


class SeriesExport(unittest.TestCase):
    """poi_run --mat writes the --csv series as MATLAB column vectors of the same names."""

    def test_mat_equals_csv(self):
        import csv
        import scipy.io
        with tempfile.TemporaryDirectory() as tmp:
            csv_path, mat_path = os.path.join(tmp, "s.csv"), os.path.join(tmp, "s.mat")
            # poi_run takes ~0.05 s here; 60 s is the generous limit of a hung run.
            timed_run.run([POI_RUN, os.path.join(CONFIG_DIR, "scenario1_hv1.yaml"), "--csv", csv_path,
                           "--mat", mat_path], timeout=60, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            with open(csv_path, newline="") as f:
                rows = list(csv.reader(f))
            m = scipy.io.loadmat(mat_path)
        header, body = rows[0], rows[1:]
        # 0.25 s of 8 kHz ticks; vision / innovation cells are empty between frames.
        self.assertGreaterEqual(len(body), 1000, "too short a series to compare")
        variables = sorted(k for k in m if not k.startswith("__"))
        self.assertEqual(variables, sorted(header), "the .mat variables are not the CSV columns")
        self.assertEqual(len(set(header)), len(header), "a CSV column name is repeated")
        for name in header:
            self.assertTrue(name in DIMENSIONLESS or name.endswith(UNIT_SUFFIXES),
                            "%s: the name does not end with its unit" % name)
        n_empty = 0
        for j, name in enumerate(header):
            x = m[name]
            self.assertEqual(x.dtype, np.float64, name)
            self.assertEqual(x.shape, (len(body), 1), "%s is not an N x 1 column vector" % name)
            x = x.ravel()
            # The CSV prints 12 significant digits (std::ostream, precision 12 = %.12g) and
            # leaves a non-finite value empty: the .mat value printed the same way must give the
            # CSV's text cell by cell, and be NaN exactly where the CSV is empty.
            for i, row in enumerate(body):
                cell = row[j]
                if cell == "":
                    n_empty += 1
                    ok = np.isnan(x[i])
                else:
                    ok = "%.12g" % x[i] == cell
                if not ok:
                    self.fail("%s row %d: .mat %r, CSV %r" % (name, i + 1, x[i], cell))
        # Both kinds of cell were compared (frames every 8 ticks at h_vision = 1 ms).
        self.assertGreater(n_empty, 0)
        self.assertLess(n_empty, len(body) * len(header))


class SeriesSchema(unittest.TestCase):
    """One schema owns the series: poi_run's --print-series-schema, its CSV header and the README agree."""

    def schema(self):
        out = timed_run.run([POI_RUN, "--print-series-schema"], timeout=60, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
        cols = json.loads(out.stdout)
        for c in cols:
            self.assertEqual(sorted(c), ["meaning", "name", "unit"], c)
            self.assertTrue(c["meaning"], "%s has no meaning" % c["name"])
        return cols

    def test_csv_header_is_the_schema(self):
        names = [c["name"] for c in self.schema()]
        with tempfile.TemporaryDirectory() as tmp:
            csv_path = os.path.join(tmp, "s.csv")
            timed_run.run([POI_RUN, os.path.join(CONFIG_DIR, "scenario1_hv1.yaml"), "--csv", csv_path],
                          timeout=60, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            with open(csv_path) as f:
                header = f.readline().strip().split(",")
        self.assertEqual(header, names)

    def test_readme_lists_the_schema(self):
        import re
        with open(os.path.join(HERE, "..", "README.md")) as f:
            text = f.read()
        start = text.find("`series.csv` columns:")
        self.assertGreaterEqual(start, 0, "README has no `series.csv` columns: paragraph")
        # The list ends where the paragraph says how to load the file.
        paragraph = text[start:text.find("Load it with", start)]
        listed = []
        for code in re.findall(r"`([^`]*)`", paragraph)[1:]:
            listed += [n.strip() for n in code.split(",") if n.strip()]
        self.assertEqual(listed, [c["name"] for c in self.schema()])


def main():
    global POI_RUN
    if len(sys.argv) < 2:
        sys.stderr.write("usage: %s PATH_TO_poi_run\n" % sys.argv[0])
        return 2
    POI_RUN = os.path.abspath(sys.argv[1])
    if not (os.path.isfile(POI_RUN) and os.access(POI_RUN, os.X_OK)):
        sys.stderr.write("poi_run not found or not executable: %s\n" % POI_RUN)
        print("0 passed, 1 failed")
        return 1
    # Every TestCase of this module (no hand-kept list: SeriesExport was once left out of
    # one and ran nowhere); a skip, an expected failure or no test at all is a failure.
    sys.argv = sys.argv[:1]
    return summary_main.run_suite(unittest.defaultTestLoader.loadTestsFromModule(sys.modules[__name__]))


if __name__ == "__main__":
    sys.exit(main())
