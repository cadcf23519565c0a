#!/usr/bin/python3
"""rostest checker of the learning loop (launch/learning.launch): ~trials
(default 5) RBF-ILC trials on the flexible machine, minimising ~error (default
fused: the fused estimate of the point of interest; true: the simulator's
truth, which the RBF-ILC node takes from sim/trial_truth).

- The true POI error 2-norm falls monotonically, within 1 % of the previous
  trial (noise), and trial 4 is at least 5x below trial 0.
- The ROS run equals the single-process poi_learn, trial by trial (1e-12 relative).
- The ILC node's report: learning_trials.csv and learning.mat (read back by SciPy).
- The RBF-ILC node run on the recorded bag (~bag) computes the same theta_{j+1}
  as it did live.
"""
import csv
import os
import subprocess
import sys
import tempfile
import time
import unittest

import rospy
import rostest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages  # noqa: E402,F401

TRIALS = 5  # set from ~trials in main
ERROR = "fused"  # set from ~error in main
# poi_learn, the offline RBF-ILC node and poi_replay on five trials: about 1 s
# here (measured); a loaded shared machine may take 100x as long, not more.
SUBPROCESS_TIMEOUT_S = 120
MONOTONE_TOLERANCE = 0.01


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


class Row:
    """A learning_summary.csv row with LearningSummary's field names."""

    def __init__(self, r):
        self.trial = int(r["trial"])
        for k in ("ez_true_2norm_m", "ez_true_peak_m", "ey_2norm_m", "ey_peak_m"):
            setattr(self, k, float(r[k]))


class Learning(unittest.TestCase):
    def test_five_trials(self):
        import_messages()
        from poi_motion.msg import LearningSummary
        from std_msgs.msg import UInt64
        timeout = rospy.get_param("~timeout_s", 200.0)
        t0 = time.time()
        # The evaluator scores every trial (sim/evaluation_done, latched) and
        # writes them all to learning_summary.csv; its last one is latched.
        done = rospy.wait_for_message("/sim/evaluation_done", UInt64, timeout=timeout)
        self.assertEqual(done.data, TRIALS)
        last = rospy.wait_for_message("/sim/learning_summary", LearningSummary, timeout=10)
        self.assertTrue(last.last)
        self.assertEqual(last.trial, TRIALS - 1)
        report = rospy.get_param("~report")
        rows = [Row(r) for r in read_csv(os.path.join(report, "learning_summary.csv"))]
        self.assertEqual([m.trial for m in rows], list(range(TRIALS)))
        self.assertEqual(rows[-1].ez_true_2norm_m, last.ez_true_2norm_m)
        # The machine publishes sensors only; no truth outside sim/ (the graph is still up).
        import contract_check
        contract_check.assert_no_truth_outside_sim(self)
        ez = [m.ez_true_2norm_m for m in rows]
        print("true POI error 2-norm per trial [um]: " + " ".join("%.3f" % (e * 1e6) for e in ez))
        for j in range(1, TRIALS):
            self.assertLessEqual(ez[j], ez[j - 1] * (1 + MONOTONE_TOLERANCE), "trial %d" % j)
        self.assertLess(ez[-1], ez[0] / 5.0)

        # The single-process runner gives the same trials.
        bin_dir = rospy.get_param("~bin_dir")
        src = rospy.get_param("~source_dir")
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([os.path.join(bin_dir, "poi_learn"), "--setup", src + "/config/flexible_machine.yaml",
                            "--models", src + "/config/flexible_models.yaml", "--learning",
                            src + "/config/flexible_learning.yaml", "--trials", str(TRIALS), "--signals", ERROR,
                            "--sections", "1", "--out", tmp, "--quiet"], check=True, capture_output=True,
                           timeout=SUBPROCESS_TIMEOUT_S)
            ref = [r for r in read_csv(os.path.join(tmp, "learning_trials.csv")) if r["variant"] == "rbf_" + ERROR]
        self.assertEqual(len(ref), TRIALS)
        for m, r in zip(rows, ref):
            self.assertAlmostEqual(m.ez_true_2norm_m, float(r["ez_true_2norm_m"]), delta=1e-12 * float(r["ez_true_2norm_m"]))
            self.assertAlmostEqual(m.ey_2norm_m, float(r["ey_2norm_m"]), delta=1e-12 * float(r["ey_2norm_m"]))

        print("%.1f s: poi_learn compared" % (time.time() - t0))
        # The ILC node's report, complete once the last trial's update is written.
        live = []
        while time.time() - t0 < timeout and len(live) < TRIALS:
            try:
                live = read_csv(os.path.join(report, "learning_trials.csv"))
            except OSError:
                pass
            time.sleep(0.05)
        self.assertEqual([int(r["trial"]) for r in live], list(range(TRIALS)))
        import scipy.io
        mat = scipy.io.loadmat(os.path.join(report, "learning.mat"))
        n = len(mat["r_m"])
        self.assertEqual(mat["z_hat_m"].shape, (n, TRIALS))
        self.assertEqual(mat["kv_ka_theta"].shape[0], TRIALS + 1)

        # Relearning from the recorded bag gives the same theta_{j+1}.
        bag = rospy.get_param("~bag")
        print("%.1f s: waiting for the bag" % (time.time() - t0))
        rospy.wait_for_message("/recorder/closed", UInt64, timeout=60)
        print("%.1f s: bag closed" % (time.time() - t0))
        with tempfile.TemporaryDirectory() as tmp:
            # The learning file with the run's error (a command-line _error:=true would be a bool).
            learning_file = os.path.join(tmp, "learning.yaml")
            with open(src + "/config/flexible_learning.yaml") as f:
                text = f.read()
            with open(learning_file, "w") as f:
                f.write(text.replace("error: fused", "error: " + ERROR))
            p = subprocess.run([os.path.join(bin_dir, "rbf_ilc_node"), "__name:=rbf_ilc_offline",
                                "_setup_file:=" + src + "/config/flexible_machine.yaml",
                                "_models_file:=" + src + "/config/flexible_models.yaml",
                                "_learning_file:=" + learning_file,
                                "_bag:=" + bag, "_report:=" + tmp], capture_output=True, text=True,
                               timeout=SUBPROCESS_TIMEOUT_S)
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
            offline = read_csv(os.path.join(tmp, "learning_trials.csv"))
        self.assertEqual(len(offline), TRIALS)  # the simulator waited for the recorder: every trial is in the bag
        for a, b in zip(live, offline):
            for k in a:
                if k.startswith("theta_next") or k.endswith("_next_n_s_per_m") or k.endswith("next_kg"):
                    self.assertEqual(a[k], b[k], "trial %s %s" % (a["trial"], k))
        print("offline from %s: %d trials, theta_{j+1} equal to the live run's" % (bag, len(offline)))

        # poi_replay feeds the last recorded trial to the same update and writes theta_{j+1}.
        import yaml
        with tempfile.TemporaryDirectory() as tmp:
            theta_file = os.path.join(tmp, "theta.yaml")
            subprocess.run([os.path.join(bin_dir, "poi_replay"), "--bag", bag, "--setup",
                            src + "/config/flexible_machine.yaml", "--models", src + "/config/flexible_models.yaml",
                            "--learning", src + "/config/flexible_learning.yaml", "--error", ERROR,
                            "--write-theta", theta_file], check=True, capture_output=True, text=True,
                           timeout=SUBPROCESS_TIMEOUT_S)
            with open(theta_file) as f:
                y = yaml.safe_load(f)
        self.assertEqual(y["trial"], TRIALS)
        want = [float(live[-1][k]) for k in live[-1] if k.startswith("theta_next")]
        self.assertEqual(len(y["initial_theta"]), len(want))
        for a, b in zip(y["initial_theta"], want):
            self.assertAlmostEqual(a, b, delta=1e-12 * max(1.0, abs(b)))


if __name__ == "__main__":
    rospy.init_node("learning_checker")
    TRIALS = int(rospy.get_param("~trials", TRIALS))
    ERROR = str(rospy.get_param("~error", ERROR))
    rostest.rosrun("poi_motion", "learning_checker", Learning, sys.argv)
