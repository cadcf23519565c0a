#!/usr/bin/python3
"""scripts/poi_sweep.py on a tiny sweep (2 x 2 points, 3 seeds, synthetic machine).

The table has every parameter and metric column and one row per point x die
(and agrees with poi_run run by hand); a second run computes nothing and leaves
the table as it was; a pre-written partial table (with a torn last line) and a
run killed after its first point are completed; a local Dask cluster started
here gives the same numbers; a point poi_run refuses is recorded, not fatal;
bad sweep definitions stop with the key's name.  Prints measured throughput
(3 seeds per point: process start-up dominates; see poi_sweep.py --bench).

usage: test_sweep.py PATH/TO/poi_run
"""
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

POI_RUN = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else "poi_run"
HERE = os.path.dirname(os.path.abspath(__file__))
SWEEP = os.path.join(HERE, "..", "scripts", "poi_sweep.py")
BASE = os.path.abspath(os.path.join(HERE, "..", "config", "scenario1_hv1.yaml"))
PYTHON = "/usr/bin/python3"
PARAMS = ["sensors.h_vision_ms", "sensors.tau_vision_ms"]
METRICS = ["sse_mean_um", "sse_median_um", "sse_p95_um", "mae_mean_um", "mae_median_um", "mae_p95_um",
           "st_median_ms", "st_p95_ms", "st_never_share", "offset_error_std_um", "offset_sigma_predicted_um",
           "offset_std_ratio", "frames_fused", "floor_sigma_um"]
RUN_INFO = ("elapsed_s", "host")  # differ from run to run
TINY = """
name: tiny
base: %s
machine: synthetic
seed: 1
seeds: 3
grid:
  sensors.h_vision_ms: [1, 4]
  sensors.tau_vision_ms: [0.5, 0.875]
""" % BASE
THROUGHPUT = []


def env(tmp):
    """poi_sweep's per-point temporary files go below the test's folder (a killed run leaves its own)."""
    return dict(os.environ, TMPDIR=tmp)


def sweep(args, cwd, check=True):
    t0 = time.monotonic()
    p = subprocess.run([PYTHON, SWEEP] + args + ["--poi-run", POI_RUN], cwd=cwd, capture_output=True, text=True,
                       timeout=240, env=env(cwd))
    p.seconds = time.monotonic() - t0
    if check and p.returncode != 0:
        raise AssertionError("poi_sweep %s: exit %d\n%s" % (" ".join(args), p.returncode, p.stderr))
    return p


def computed(p):
    m = re.search(r"(\d+) computed", p.stderr)
    if not m:
        raise AssertionError("no summary line in:\n" + p.stderr)
    return int(m.group(1))


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def by_point_die(rows):
    return {(r["key"], r["die"]): {k: v for k, v in r.items() if k not in RUN_INFO} for r in rows}


class Sweep(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="test_sweep_")
        cls.def_path = cls.write("tiny.yaml", TINY)
        cls.table = os.path.join(cls.tmp, "full.csv")
        cls.first = sweep([cls.def_path, "--out", cls.table, "--workers", "2"], cls.tmp)
        THROUGHPUT.append(("local, 2 workers", 4, cls.first.seconds))
        cls.rows = read(cls.table)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)
        print("throughput (tiny sweep, 3 seeds per point, %d cores; machine shared):" % (os.cpu_count() or 1))
        for label, n, s in THROUGHPUT:
            print("  %-60s %d points in %5.2f s (whole command) = %5.2f points/s" % (label, n, s, n / s))

    @classmethod
    def write(cls, name, text):
        path = os.path.join(cls.tmp, name)
        with open(path, "w") as f:
            f.write(text)
        return path

    def test_1_table_has_every_column_and_one_row_per_point_and_die(self):
        self.assertEqual(computed(self.first), 4)
        cols = set(self.rows[0])
        for c in PARAMS + METRICS + ["key", "status", "error", "seed", "seeds", "die", "machine", "scenario"]:
            self.assertIn(c, cols)
        self.assertEqual(len(self.rows), 4 * 5)
        keys = {r["key"] for r in self.rows}
        self.assertEqual(len(keys), 4)
        for k in keys:
            self.assertEqual(sorted(int(r["die"]) for r in self.rows if r["key"] == k), [1, 2, 3, 4, 5])
        grid = {(float(r["sensors.h_vision_ms"]), float(r["sensors.tau_vision_ms"])) for r in self.rows}
        self.assertEqual(grid, {(1, 0.5), (1, 0.875), (4, 0.5), (4, 0.875)})
        for r in self.rows:
            self.assertEqual((r["status"], r["seed"], r["seeds"], r["machine"]), ("ok", "1", "3", "synthetic"))
            for c in ("sse_mean_um", "mae_mean_um", "offset_sigma_predicted_um", "floor_sigma_um"):
                self.assertGreater(float(r[c]), 0.0, c)

    def test_2_numbers_are_poi_run_s(self):
        # The point h = 4 ms, tau = 0.875 ms run by hand.
        scen = os.path.join(self.tmp, "by_hand.yaml")
        with open(BASE) as f:
            text = f.read().replace("h_vision_ms: 1\n", "h_vision_ms: 4\n")
        with open(scen, "w") as f:
            f.write(text)
        d = json.loads(subprocess.run([POI_RUN, scen, "--machine", "synthetic", "--seed", "1", "--seeds", "3",
                                       "--json"], check=True, capture_output=True, text=True).stdout)
        mc = d["variants"][0]["mc"]
        rows = [r for r in self.rows if float(r["sensors.h_vision_ms"]) == 4
                and float(r["sensors.tau_vision_ms"]) == 0.875]
        self.assertEqual(len(rows), 5)
        for r in rows:
            m = mc[int(r["die"]) - 1]
            self.assertEqual(float(r["sse_mean_um"]), m["sse_um"]["mean"])
            self.assertEqual(float(r["mae_p95_um"]), m["mae_um"]["p95"])
            self.assertEqual(float(r["offset_error_std_um"]), m["offset_error_std_um"])

    def test_3_second_run_computes_nothing(self):
        out = os.path.join(self.tmp, "resume.csv")
        shutil.copy(self.table, out)
        with open(out, "rb") as f:
            before = f.read()
        p = sweep([self.def_path, "--out", out, "--workers", "2"], self.tmp)
        self.assertEqual(computed(p), 0, p.stderr)
        self.assertIn("4 already", p.stderr)
        with open(out, "rb") as f:
            self.assertEqual(f.read(), before)

    def test_4_partial_table_is_completed(self):
        out = os.path.join(self.tmp, "partial.csv")
        with open(self.table) as f:
            lines = f.readlines()
        first_key = lines[1].split(",")[0]
        keep = [lines[0]] + [ln for ln in lines[1:] if ln.startswith(first_key)]
        other = [ln for ln in lines[1:] if not ln.startswith(first_key)]
        with open(out, "w") as f:
            f.writelines(keep + other[:2])          # a point with 2 of its 5 dies ...
            f.write(other[2][:len(other[2]) // 2])  # ... and a torn line
        p = sweep([self.def_path, "--out", out, "--workers", "2"], self.tmp)
        self.assertEqual(computed(p), 3, p.stderr)
        self.assertEqual(by_point_die(read(out)), by_point_die(self.rows))

    def test_5_killed_run_is_completed(self):
        # A poi_run that takes 0.4 s longer per point, so the sweep can be killed after its first point.
        slow = self.write("slow_poi_run.sh", "#!/bin/sh\ncase \"$*\" in *--json*) sleep 0.4;; esac\n"
                                             "exec '%s' \"$@\"\n" % POI_RUN)
        os.chmod(slow, 0o755)
        out = os.path.join(self.tmp, "killed.csv")
        proc = subprocess.Popen([PYTHON, SWEEP, self.def_path, "--out", out, "--workers", "1", "--poi-run", slow],
                                cwd=self.tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env(self.tmp))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if os.path.exists(out) and len(read(out)) >= 5:
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        n_before = len({r["key"] for r in read(out)})
        self.assertGreaterEqual(n_before, 1)
        self.assertLess(n_before, 4, "the sweep finished before it was killed")
        p = sweep([self.def_path, "--out", out, "--workers", "2"], self.tmp)
        self.assertEqual(computed(p), 4 - n_before, p.stderr)
        self.assertEqual(by_point_die(read(out)), by_point_die(self.rows))

    def test_6_one_worker(self):
        out = os.path.join(self.tmp, "one.csv")
        p = sweep([self.def_path, "--out", out, "--workers", "1"], self.tmp)
        THROUGHPUT.append(("local, 1 worker", 4, p.seconds))
        self.assertEqual(by_point_die(read(out)), by_point_die(self.rows))

    def test_7_local_dask_cluster_gives_the_same_numbers(self):
        try:
            from dask.distributed import LocalCluster
        except ImportError:
            self.fail("dask.distributed is missing: apt-get install python3-distributed python3-dask "
                      "(scripts/install_deps.sh)")
        import logging
        import warnings
        logging.getLogger("distributed").setLevel(logging.ERROR)
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="tornado")
        t0 = time.monotonic()
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        start = time.monotonic() - t0
        try:
            out = os.path.join(self.tmp, "dask.csv")
            p = sweep([self.def_path, "--out", out, "--scheduler", cluster.scheduler_address], self.tmp)
            THROUGHPUT.append(("Dask LocalCluster, 2 workers (start %.1f s not counted)" % start, 4, p.seconds))
            self.assertIn("Dask", p.stderr)
            self.assertEqual(computed(p), 4)
            self.assertEqual(by_point_die(read(out)), by_point_die(self.rows))
        finally:
            cluster.close()

    def test_8_refused_point_is_recorded(self):
        d = self.write("refused.yaml", TINY.replace("seeds: 3", "seeds: 2").replace(
            "  sensors.h_vision_ms: [1, 4]\n  sensors.tau_vision_ms: [0.5, 0.875]",
            "  sensors.tau_vision_ms: [0.5, 2]\nset:\n  estimator.fusion: larsen"))
        out = os.path.join(self.tmp, "refused.csv")
        p = sweep([d, "--out", out, "--workers", "2"], self.tmp)
        self.assertEqual(p.returncode, 0)
        rows = read(out)
        self.assertEqual(len(rows), 2 * 5)
        ok = [r for r in rows if r["sensors.tau_vision_ms"] == "0.5"]
        bad = [r for r in rows if r["sensors.tau_vision_ms"] == "2"]
        self.assertTrue(all(r["status"] == "ok" and r["error"] == "" for r in ok))
        self.assertTrue(all(r["status"] == "refused" and "sensors.tau_vision_ms" in r["error"] for r in bad))
        self.assertTrue(all(r["sse_mean_um"] == "" for r in bad))
        self.assertEqual(sorted(int(r["die"]) for r in bad), [1, 2, 3, 4, 5])
        self.assertTrue(all(r["estimator.fusion"] == "larsen" for r in rows))
        print("  refused point recorded: %s" % bad[0]["error"])
        # Refused points are final: a second run computes nothing.
        self.assertEqual(computed(sweep([d, "--out", out, "--workers", "2"], self.tmp)), 0)

    def test_9_bad_definitions_name_the_key(self):
        cases = [
            (TINY.replace("sensors.h_vision_ms:", "sensors.h_vison_ms:"), ["sensors.h_vison_ms", "not a scenario key"]),
            (TINY.replace("seeds: 3", "seeds: 0"), ["seeds = 0", "[1, 100000]"]),
            (TINY.replace("grid:", "grdi:"), ["unknown key 'grdi'"]),
            (TINY.replace("[1, 4]", "4"), ["grid.sensors.h_vision_ms = 4", "non-empty list"]),
            (TINY.replace("machine: synthetic", "machine: fast"), ["machine = 'fast'", "synthetic, full"]),
            (TINY.replace("grid:", "zip:").replace("[1, 4]", "[1, 4, 8]"), ["zip", "lengths 3, 2"]),
            (TINY.replace("base: " + BASE, "base: no_such_file.yaml"), ["base = 'no_such_file.yaml'", "cannot read"]),
        ]
        for i, (text, needles) in enumerate(cases):
            d = self.write("bad%d.yaml" % i, text)
            out = os.path.join(self.tmp, "bad%d.csv" % i)
            p = sweep([d, "--out", out], self.tmp, check=False)
            self.assertEqual(p.returncode, 1, p.stderr)
            for n in needles:
                self.assertIn(n, p.stderr)
            self.assertNotIn("Traceback", p.stderr)
            self.assertFalse(os.path.exists(out))
            print("  bad definition refused: %s" % p.stderr.strip().splitlines()[-1])
        p = sweep([self.def_path, "--workers", "0"], self.tmp, check=False)
        self.assertEqual(p.returncode, 1)
        self.assertIn("--workers = 0: must be an integer in [1, 4096]", p.stderr)


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    import summary_main
    summary_main.run()
