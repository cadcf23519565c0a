#!/usr/bin/python3
"""Prints and saves the per-die table of a ROS run (launch/experiment.launch).

Listens to trial_summary (ground truth from the table simulator), prints the
per-die SSE / MAE / ST beside the seed's Table I when the scenario file has it,
and writes <folder>/table.txt and <folder>/trial_summary.csv (SI units).
"""
import math
import os

import rospy
import yaml
from poi_motion_msgs import message_module

TrialSummary = message_module().TrialSummary


class Report:
    def __init__(self):
        self.folder = rospy.get_param("~folder", "")
        scenario = rospy.get_param("table_sim/scenario_file", "")
        self.table1 = None
        if scenario and os.path.isfile(scenario):
            with open(scenario) as f:
                self.table1 = (yaml.safe_load(f) or {}).get("seed_table1")
        self.rows = []
        rospy.Subscriber("trial_summary", TrialSummary, self.on_summary, queue_size=100)

    def on_summary(self, m):
        self.rows.append(m)
        if m.last:
            self.write()

    def write(self):
        lines = ["die  offset_um |  SSE_um  seed_T1 |  MAE_um  seed_T1 |   ST_ms  seed_T1 | frames"]
        for m in self.rows:
            d = m.die - 1
            t1 = self.table1 if self.table1 and d < len(self.table1.get("sse_um", [])) else None
            st = "never" if math.isnan(m.st_s) else "%.2f" % (m.st_s * 1e3)
            lines.append("%3d  %9.3f | %7.3f %8s | %7.3f %8s | %7s %8s | %6d" % (
                m.die, m.offset_m * 1e6, m.sse_m * 1e6, "%.3f" % t1["sse_um"][d] if t1 else "",
                m.mae_m * 1e6, "%.3f" % t1["mae_um"][d] if t1 else "", st,
                "%.2f" % t1["st_ms"][d] if t1 else "", m.frames))
        text = "\n".join(lines)
        rospy.loginfo("per-die table of the ROS run:\n%s", text)
        print(text, flush=True)
        if self.folder:
            os.makedirs(self.folder, exist_ok=True)
            with open(os.path.join(self.folder, "table.txt"), "w") as f:
                f.write(text + "\n")
            with open(os.path.join(self.folder, "trial_summary.csv"), "w") as f:
                f.write("die,offset_m,sse_m,mae_m,st_s,frames\n")
                for m in self.rows:
                    f.write("%d,%.12g,%.12g,%.12g,%.12g,%d\n" % (m.die, m.offset_m, m.sse_m, m.mae_m, m.st_s,
                                                                 m.frames))


if __name__ == "__main__":
    rospy.init_node("report")
    Report()
    rospy.spin()
