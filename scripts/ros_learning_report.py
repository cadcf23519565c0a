#!/usr/bin/python3
"""Prints and saves the per-trial table of a ROS learning run (launch/learning.launch).

Listens to learning_summary (ground truth from the flexible machine's
simulator) and writes <folder>/learning_table.txt and
<folder>/learning_summary.csv (SI units in the column names).
"""
import os

import rospy
from poi_motion_msgs import message_module

LearningSummary = message_module().LearningSummary


class Report:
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
        self.rows = []
        rospy.Subscriber("learning_summary", LearningSummary, self.on_summary, queue_size=1000)

    def on_summary(self, m):
        self.rows.append(m)
        if m.last:
            self.write()

    def write(self):
        lines = ["trial | ||e^z||_2 um  max|e^z| um | ||e^y||_2 um  max|e^y| um   (e^z: true point of interest; "
                 "minimising %s)" % self.error]
        for m in self.rows:
            lines.append("%5d | %12.3f %12.3f | %12.3f %12.3f" % (
                m.trial, m.ez_true_2norm_m * 1e6, m.ez_true_peak_m * 1e6, m.ey_2norm_m * 1e6, m.ey_peak_m * 1e6))
        text = "\n".join(lines)
        rospy.loginfo("per-trial table of the ROS learning run:\n%s", text)
        print(text, flush=True)
        if self.folder:
            os.makedirs(self.folder, exist_ok=True)
            with open(os.path.join(self.folder, "learning_table.txt"), "w") as f:
                f.write(text + "\n")
            with open(os.path.join(self.folder, "learning_summary.csv"), "w") as f:
                f.write("trial,samples,ez_true_2norm_m,ez_true_peak_m,ey_2norm_m,ey_peak_m\n")
                for m in self.rows:
                    f.write("%d,%d,%.17g,%.17g,%.17g,%.17g\n" % (m.trial, m.samples, m.ez_true_2norm_m,
                                                                 m.ez_true_peak_m, m.ey_2norm_m, m.ey_peak_m))


if __name__ == "__main__":
    rospy.init_node("learning_report")
    Report()
    rospy.spin()
