#!/usr/bin/python3
"""poi_replay on bags written here from poi_run's series (no ROS graph, no
master): with the recorded settings it reproduces the recorded estimates with a
0 m gap, and a NaN or inf in a recorded estimate or in the ground truth is
reported as such -- printed "nan m" / "inf m", in the CSV as nan / inf, never
as the 0 m that std::max(0, NaN) used to give -- and a setting whose figures
are NaN is never the best one.

usage: test_replay_nonfinite.py BIN_DIR SCENARIO.yaml
(BIN_DIR holds poi_run and poi_replay; their devel space the messages.)
"""
import csv
import math
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np
import rosbag
import rospy
import scipy.io

BIN_DIR, SCENARIO = sys.argv[1], sys.argv[2]
# The generated messages of the devel space beside the binaries.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(BIN_DIR.rstrip("/"))), "lib", "python3",
                                "dist-packages"))
from poi_motion.msg import EncoderSample, ForceCommand, SimTruth, StateEstimate, VisionMeasurement  # noqa: E402

TIMEOUT_S = 60  # each subprocess; a one-die run and replay take well under a second


def run(args):
    return subprocess.run(args, check=True, capture_output=True, text=True, timeout=TIMEOUT_S).stdout


class ReplayNonFinite(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        mat = os.path.join(cls.tmp.name, "series.mat")
        run([os.path.join(BIN_DIR, "poi_run"), SCENARIO, "--machine", "full", "--seed", "1", "--mat", mat])
        s = scipy.io.loadmat(mat)
        cls.s = {k: v.ravel() for k, v in s.items() if not k.startswith("__")}
        cls.h = float(cls.s["t_s"][1] - cls.s["t_s"][0])
        # One die: its nominal offset is 0, so the encoder reading and the
        # measurement are the series' die-frame values exactly (z_e + 0).
        assert set(cls.s["die"]) == {1.0}, "the scenario must have one die"

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def write_bag(self, name, z_hat=None, z_true=None):
        """The series as a record:=true bag would hold it."""
        s = self.s
        z_hat = s["z_hat_m"] if z_hat is None else z_hat
        z_true = s["z_true_m"] if z_true is None else z_true
        force = s["u_n"]
        path = os.path.join(self.tmp.name, name)
        with rosbag.Bag(path, "w") as bag:
            received = 0  # measurements the controller had before each tick
            for k in range(len(s["t_s"])):
                stamp = rospy.Time.from_sec(1.0 + k * self.h)
                e = EncoderSample(tick=k, position_m=s["z_encoder_die_m"][k])
                bag.write("/encoder", e, stamp)
                if math.isfinite(s["vision_m"][k]):
                    # Fused at tick k: it arrived before the controller's tick k.
                    capture = int(round(s["vision_capture_s"][k] / self.h))
                    v = VisionMeasurement(x_m=s["vision_m"][k], status=VisionMeasurement.STATUS_FOUND, confidence=1.0)
                    # Stamped with the capture time on the simulator's clock (from 0).
                    v.header.stamp = rospy.Time(0, capture * int(round(self.h * 1e9)))
                    bag.write("/vision/measurement", v, stamp)
                    received += 1
                bag.write("/command", ForceCommand(tick=k, force_n=force[k]), stamp)
                bag.write("/state_estimate", StateEstimate(tick=k, z_hat_m=z_hat[k], bias_m=s["offset_hat_m"][k],
                                                           measurements_received=received), stamp)
                # The true offset is not in the series: off_um is not checked here.
                bag.write("/sim/truth", SimTruth(tick=k, first_die=1, die_position_m=[z_true[k]],
                                                 die_offset_m=[float("nan")]), stamp)
        return path

    @staticmethod
    def replay_args(bag):
        # The bag has no camera images: say which machine's R_v the filter uses.
        return [os.path.join(BIN_DIR, "poi_replay"), "--bag", bag, "--scenario", SCENARIO, "--machine", "full"]

    def replay(self, bag, *extra):
        out_csv = bag + ".csv"
        out = run(self.replay_args(bag) + ["--csv", out_csv] + list(extra))
        with open(out_csv) as f:
            rows = list(csv.DictReader(f))
        table = [l for l in out.splitlines() if l.startswith("  ") and "|" in l and "setting" not in l]
        return out, rows, table

    def test_clean_bag_reproduces_the_estimates(self):
        out, rows, table = self.replay(self.write_bag("clean.bag"))
        print(out)
        self.assertEqual(len(rows), 1)
        # Bit for bit: the replay runs the controller's filter on the same inputs.
        self.assertEqual(float(rows[0]["max_recorded_gap_m"]), 0.0)
        self.assertTrue(table[0].rstrip().endswith("| 0 m"), table[0])
        for key in ("mae_m", "nis_mean", "nis_outside", "max_autocorr"):
            self.assertTrue(math.isfinite(float(rows[0][key])), key)

    def test_nan_recorded_estimate_is_reported(self):
        z = self.s["z_hat_m"].copy()
        z[len(z) // 2] = np.nan  # one tick in the middle
        out, rows, table = self.replay(self.write_bag("nan_estimate.bag", z_hat=z))
        print(table[0])
        self.assertTrue(math.isnan(float(rows[0]["max_recorded_gap_m"])), rows[0])
        self.assertTrue(table[0].rstrip().endswith("| nan m"), table[0])

    def test_inf_recorded_estimate_is_reported(self):
        z = self.s["z_hat_m"].copy()
        z[-1] = np.inf
        out, rows, table = self.replay(self.write_bag("inf_estimate.bag", z_hat=z))
        print(table[0])
        self.assertEqual(float(rows[0]["max_recorded_gap_m"]), math.inf)
        self.assertTrue(table[0].rstrip().endswith("| inf m"), table[0])

    def test_nan_truth_makes_the_error_nan_and_never_best(self):
        z = self.s["z_true_m"].copy()
        z[len(z) // 4] = np.nan
        bag = self.write_bag("nan_truth.bag", z_true=z)
        out, rows, table = self.replay(bag)
        print(table[0])
        self.assertTrue(math.isnan(float(rows[0]["mae_m"])), rows[0])
        self.assertIn(" nan ", table[0])
        # The estimates themselves are untouched: still the recorded ones.
        self.assertEqual(float(rows[0]["max_recorded_gap_m"]), 0.0)
        # The objective (truth: the mean MAE) is NaN: no setting can be the
        # best one, nothing is written, and the run says so.
        best = os.path.join(self.tmp.name, "best.yaml")
        p = subprocess.run(self.replay_args(bag) + ["--write-best", best], capture_output=True, text=True,
                           timeout=TIMEOUT_S)
        self.assertEqual(p.returncode, 1, p.stdout + p.stderr)
        self.assertIn("no setting could be evaluated", p.stderr)
        self.assertFalse(os.path.exists(best))


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
