#!/usr/bin/python3
"""scripts/poi_sweep.py on a tiny sweep (2 x 2 points, 3 seeds, synthetic machine).

The table has every parameter and metric column and one row per point x die
(and agrees with poi_run run by hand); a second run computes nothing and leaves
the table as it was; a pre-written partial table (with a torn last line) and a
run killed after its first point (deterministically: a gated poi_run holds the
second point) are completed; a local Dask cluster started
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
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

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


# A sweep command here takes 0.2-1.3 s (the Dask one the longest); 60 s only stops a hung
# one, and the whole process group goes (poi_sweep's poi_run children too).
SWEEP_TIMEOUT_S = 60
# How long test_5 waits for the sweep to reach its gate (it gets there in ~0.3 s).
GATE_WAIT_S = 60
# A gated poi_run for test_5: the first point (the first --json call) runs at once; every
# later one leaves GATE/blocked.PID and waits for GATE/release, which the test never
# creates; after 120 s it gives up (exit 3), so a leaked one cannot hang forever.
GATED_POI_RUN = """#!/bin/sh
case "$*" in
  *--json*)
    if ! mkdir '%(gate)s/first' 2>/dev/null; then
      touch '%(gate)s/blocked.'$$
      i=0
      while [ ! -e '%(gate)s/release' ]; do
        i=$((i + 1)); [ $i -gt 1200 ] && exit 3
        sleep 0.1
      done
    fi;;
esac
exec '%(poi_run)s' "$@"
"""


def sweep(args, cwd, check=True):
    p = timed_run.run([PYTHON, SWEEP] + args + ["--poi-run", POI_RUN], timeout=SWEEP_TIMEOUT_S, check=False,
                      own_group=True, cwd=cwd, capture_output=True, env=env(cwd))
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
        # ~0.05 s; 60 s only stops a hung poi_run.
        d = json.loads(timed_run.run([POI_RUN, scen, "--machine", "synthetic", "--seed", "1", "--seeds", "3",
                                      "--json"], timeout=60, capture_output=True).stdout)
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
        # Killed while it cannot make progress: with one worker and a gated poi_run, the first
        # point finishes and the second waits at the gate for good.  The sweep is killed once
        # the second point is at the gate and the first point's 5 rows are in the table, so
        # exactly one point is done, whatever the machine's speed.
        gate = os.path.join(self.tmp, "gate")
        os.mkdir(gate)
        gated = self.write("gated_poi_run.sh", GATED_POI_RUN % {"gate": gate, "poi_run": POI_RUN})
        os.chmod(gated, 0o755)
        out = os.path.join(self.tmp, "killed.csv")
        cmd = [PYTHON, SWEEP, self.def_path, "--out", out, "--workers", "1", "--poi-run", gated]
        log_path = os.path.join(self.tmp, "killed.stderr")
        log = open(log_path, "w")
        proc = subprocess.Popen(cmd, cwd=self.tmp, stdout=subprocess.DEVNULL, stderr=log, env=env(self.tmp),
                                start_new_session=True)
        try:
            deadline = time.monotonic() + GATE_WAIT_S
            while True:
                blocked = [f for f in os.listdir(gate) if f.startswith("blocked.")]
                rows = read(out) if os.path.exists(out) else []
                complete = [r for r in rows if None not in r.values() and r["key"]]
                if blocked and len(complete) >= 5:
                    break
                if proc.poll() is not None:
                    with open(log_path) as f:
                        self.fail("the sweep ended (exit %d) before reaching the gate:\n%s"
                                  % (proc.returncode, f.read()))
                if time.monotonic() > deadline:
                    self.fail("the sweep did not reach the gate within %d s (%d rows, %d at the gate): %s"
                              % (GATE_WAIT_S, len(rows), len(blocked), timed_run.describe(cmd)))
                time.sleep(0.02)
            self.assertEqual(len(blocked), 1, "more than one point at the gate with one worker")
        finally:
            os.killpg(proc.pid, signal.SIGKILL)  # the sweep and the poi_run waiting at the gate
            proc.wait(timeout=30)
            log.close()
        rows = read(out)
        self.assertEqual(len({r["key"] for r in rows}), 1, "not exactly the first point in the killed table")
        self.assertEqual(len(rows), 5)
        p = sweep([self.def_path, "--out", out, "--workers", "2"], self.tmp)
        self.assertEqual(computed(p), 3, p.stderr)
        self.assertIn("1 already", p.stderr)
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
    summary_main.run()
