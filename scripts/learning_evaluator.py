#!/usr/bin/python3
"""The learning run's evaluator (simulation only): scores each trial of a ROS
learning run (launch/learning.launch) against the simulator's ground truth.

Subscribes
  trial/data        poi_motion/TrialData     the controller's trial: reference r, encoder y
  sim/trial_truth   poi_motion/SimTrialTruth the simulator's true tip position z of the trial
  controller/trial  poi_motion/LearningTask  the job's number of trials (which trial is the last)
Publishes (latched)
  sim/evaluator_ready  std_msgs/Bool     once subscribed (the simulator's trial 0 waits for it)
  sim/learning_summary poi_motion/LearningSummary per trial: ||r - z||_2, max |r - z|, ||r - y||_2,
                       max |r - y| (the seed-001 figures of merit), last = the job's last trial
  sim/evaluation_done  std_msgs/UInt64   trials scored, after the last (the simulator's shutdown waits)
Writes (~folder, optional) learning_table.txt and learning_summary.csv (SI
units in the column names) after the last trial.

The controller knows no truth and the simulator no plan: the trial's pieces
are paired here by trial index.  Nothing outside sim/ carries truth.
"""
import math
import os

import rospy
from std_msgs.msg import Bool, UInt64

from poi_motion_msgs import message_module

msgs = message_module()


def norms(r, x):
    """||r - x||_2 and max |r - x|, summed in sample order (as poi_learn)."""
    if len(r) != len(x):
        raise ValueError("lengths differ: %d reference samples, %d measured" % (len(r), len(x)))
    s, peak = 0.0, 0.0
    for a, b in zip(r, x):
        e = a - b
        s += e * e
        peak = max(peak, abs(e))
    return math.sqrt(s), peak


class Evaluator:
    def __init__(self):
        self.folder = rospy.get_param("~folder", "")
        self.error = rospy.get_param("rbf_ilc/error", "")
        if not self.error:
            try:
                import yaml
                with open(rospy.get_param("rbf_ilc/learning_file", "")) as f:
                    self.error = ((yaml.safe_load(f) or {}).get("learning") or {}).get("error", "fused")
            except (OSError, TypeError):
                self.error = "no learning (fixed feedforward)"
        self.data, self.truth = {}, {}
        self.trials = None
        self.rows = []
        self.rejected = 0
        self.summary_pub = rospy.Publisher("sim/learning_summary", msgs.LearningSummary, queue_size=100, latch=True)
        self.done_pub = rospy.Publisher("sim/evaluation_done", UInt64, queue_size=1, latch=True)
        self.ready_pub = rospy.Publisher("sim/evaluator_ready", Bool, queue_size=1, latch=True)
        rospy.Subscriber("controller/trial", msgs.LearningTask, self.on_task, queue_size=10)
        rospy.Subscriber("trial/data", msgs.TrialData, self.on_data, queue_size=10)
        rospy.Subscriber("sim/trial_truth", msgs.SimTrialTruth, self.on_truth, queue_size=10)
        self.ready_pub.publish(Bool(data=True))

    def on_task(self, m):
        self.trials = m.trials

    def on_data(self, m):
        self.data[m.trial] = m
        self.score(m.trial)

    def on_truth(self, m):
        self.truth[m.trial] = m
        self.score(m.trial)

    def score(self, j):
        if j not in self.data or j not in self.truth:
            return
        d, t = self.data.pop(j), self.truth.pop(j)
        try:
            if t.first_tick != d.first_tick:
                raise ValueError("the truth starts at tick %d, the trial at tick %d" % (t.first_tick, d.first_tick))
            ez, ez_peak = norms(d.r_m, t.z_true_m)
            ey, ey_peak = norms(d.r_m, d.y_m)
        except ValueError as e:
            self.rejected += 1
            rospy.logerr("learning_evaluator: trial %d not scored: %s (%d rejected)", j, e, self.rejected)
            return
        m = msgs.LearningSummary()
        m.header.stamp = d.header.stamp
        m.trial = j
        m.samples = len(d.r_m)
        m.ez_true_2norm_m, m.ez_true_peak_m, m.ey_2norm_m, m.ey_peak_m = ez, ez_peak, ey, ey_peak
        m.last = self.trials is not None and j + 1 >= self.trials
        self.rows.append(m)
        self.summary_pub.publish(m)
        rospy.loginfo("learning_evaluator: trial %d: ||e^z||_2 %.3f um, max |e^z| %.3f um (true tip); "
                      "||e^y||_2 %.3f um, max |e^y| %.3f um", j, ez * 1e6, ez_peak * 1e6, ey * 1e6, ey_peak * 1e6)
        if m.last:
            self.write()
            self.done_pub.publish(UInt64(data=len(self.rows)))

    def write(self):
        lines = ["trial | ||e^z||_2 um  max|e^z| um | ||e^y||_2 um  max|e^y| um   (e^z: true point of interest; "
                 "minimising %s)" % self.error]
        for m in self.rows:
            lines.append("%5d | %12.3f %12.3f | %12.3f %12.3f" % (
                m.trial, m.ez_true_2norm_m * 1e6, m.ez_true_peak_m * 1e6, m.ey_2norm_m * 1e6, m.ey_peak_m * 1e6))
        text = "\n".join(lines)
        rospy.loginfo("per-trial table of the ROS learning run:\n%s", text)
        print(text, flush=True)
        if not self.folder:
            return
        try:
            os.makedirs(self.folder, exist_ok=True)
            with open(os.path.join(self.folder, "learning_table.txt"), "w") as f:
                f.write(text + "\n")
            with open(os.path.join(self.folder, "learning_summary.csv"), "w") as f:
                f.write("trial,samples,ez_true_2norm_m,ez_true_peak_m,ey_2norm_m,ey_peak_m\n")
                for m in self.rows:
                    f.write("%d,%d,%.17g,%.17g,%.17g,%.17g\n" % (m.trial, m.samples, m.ez_true_2norm_m,
                                                                 m.ez_true_peak_m, m.ey_2norm_m, m.ey_peak_m))
        except OSError as e:
            rospy.logerr("learning_evaluator: writing the report to %s failed: %s", self.folder, e)


if __name__ == "__main__":
    rospy.init_node("learning_evaluator")
    Evaluator()
    rospy.spin()
