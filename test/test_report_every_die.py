#!/usr/bin/python3
"""The report race of issue 11, guarded: the main command's ROS run
(experiment.launch with record:=true report:=DIR, nodelets, lock-step, full
machine) is launched 10 times; every run's table.txt and trial_summary.csv
must hold every die, and the CSV must equal poi_run's per-die figures (to
its 12 printed digits).  Before the evaluator wrote the report itself, a
reporter that subscribed late (the recorder counted as "the reporter") lost
dies in 3 of 5 runs.

usage: test_report_every_die.py PATH/TO/poi_run SCENARIO PATH/TO/experiment.launch   (in the devel space's env.sh)
"""
import csv
import json
import os
import socket
import subprocess
import sys
import tempfile
import unittest

POI_RUN = sys.argv[1] if len(sys.argv) > 1 else "poi_run"
SCENARIO = sys.argv[2] if len(sys.argv) > 2 else ""
LAUNCH = sys.argv[3] if len(sys.argv) > 3 else "experiment.launch"
RUNS = 10
# One run of three dies takes 3-6 s here (start-up included); 20x that.
LAUNCH_TIMEOUT_S = 120


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ReportHasEveryDie(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        out = subprocess.run([POI_RUN, SCENARIO, "--machine", "full", "--seed", "1", "--json"], check=True,
                             capture_output=True, text=True, timeout=60).stdout
        cls.ref = json.loads(out)["variants"][0]["single"]

    def test_ten_runs_every_die_in_every_report(self):
        env = dict(os.environ, ROS_HOSTNAME="localhost")
        env["PATH"] = "/usr/bin:/bin:" + env.get("PATH", "")
        with tempfile.TemporaryDirectory() as tmp:
            for run in range(RUNS):
                folder = os.path.join(tmp, "run%d" % run)
                port = free_port()
                env["ROS_MASTER_URI"] = "http://127.0.0.1:%d" % port
                env["ROS_HOME"] = os.path.join(tmp, "ros_home")
                p = subprocess.run(["roslaunch", "-p", str(port), LAUNCH,
                                    "scenario:=" + SCENARIO, "report:=" + folder, "record:=true"],
                                   capture_output=True, text=True, timeout=LAUNCH_TIMEOUT_S, env=env)
                where = "run %d (roslaunch exit %d)" % (run, p.returncode)
                self.assertTrue(os.path.isfile(os.path.join(folder, "table.txt")), where + ": no table.txt\n" +
                                p.stdout[-2000:])
                with open(os.path.join(folder, "table.txt")) as f:
                    rows = [l for l in f.read().splitlines()[1:] if l.strip()]
                self.assertEqual(len(rows), len(self.ref), where + ": table.txt\n" + "\n".join(rows))
                with open(os.path.join(folder, "trial_summary.csv")) as f:
                    got = list(csv.DictReader(f))
                self.assertEqual([int(r["die"]) for r in got], [r["die"] for r in self.ref], where)
                for g, r in zip(got, self.ref):
                    for key, ref_key in (("sse_m", "sse_um"), ("mae_m", "mae_um")):
                        want = float("%.12g" % (r[ref_key] * 1e-6))
                        self.assertEqual(float(g[key]), want, "%s die %s %s" % (where, g["die"], key))
                self.assertTrue(os.path.isfile(os.path.join(folder, "run.bag")), where + ": no bag")
                print("run %d: %d dies in table.txt and trial_summary.csv, equal to poi_run" % (run, len(got)))


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import summary_main
    summary_main.run()
