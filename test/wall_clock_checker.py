#!/usr/bin/python3
"""rostest checker of the wall-clock real-time mode: the simulator ticks on an
8 kHz steady timer with the latest command it has; the controller ticks on its
own real-time loop and reports in /diagnostics how late it woke (p50 / p99 /
p99.9 / max), its deadline misses, what its queues dropped and what the system
granted, and the loop still positions every die.  Only the shape of the figures is
asserted (these machines are shared: how fast they are is a benchmark's job,
scripts/bench_ros_loop.py)."""
import math
import os
import sys
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages  # noqa: E402

KEYS = ("deadline misses", "loop ticks", "loop lateness p50 [us]", "loop lateness p99 [us]",
        "loop lateness p99.9 [us]", "loop lateness max [us]", "loop lateness samples",
        "periods without an encoder sample", "ticks run without their sample (overdue)",
        "encoder samples after their tick (late)", "encoder age p50 [us]", "encoder age p99 [us]", "encoder queue dropped",
        "measurement queue dropped", "telemetry dropped", "SCHED_FIFO", "memory locked")


class WallClock(unittest.TestCase):
    def test_jitter_and_deadline_misses_are_reported(self):
        TrialSummary = import_messages()
        rows, diags = [], []
        rospy.Subscriber("/sim/trial_summary", TrialSummary, rows.append, queue_size=100)

        def on_diag(arr):
            for st in arr.status:
                if st.name == "poi_motion controller":
                    diags.append({kv.key: kv.value for kv in st.values})
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=100)
        timeout = rospy.get_param("~timeout_s", 100.0)
        t0 = time.time()
        while not (rows and rows[-1].last) and time.time() - t0 < timeout and not rospy.is_shutdown():
            time.sleep(0.05)
        self.assertTrue(rows and rows[-1].last, "no final trial summary within %.0f s" % timeout)
        self.assertGreaterEqual(len(diags), 1, "no controller diagnostics")
        for d in diags:
            for k in KEYS:
                self.assertIn(k, d)
            p50, p99, mx = (float(d["loop lateness %s [us]" % q]) for q in ("p50", "p99", "max"))
            n = int(d["loop lateness samples"])
            misses = int(d["deadline misses"])
            print("tick %s: loop lateness p50 %.1f us, p99 %.1f us, max %.1f us over %d ticks; %d deadline misses; "
                  "%s periods without an encoder sample, %s ticks without theirs, %s late samples; encoder age p50 %s us; "
                  "SCHED_FIFO %s" % (
                      d["tick"], p50, p99, mx, n, misses, d["periods without an encoder sample"],
                      d["ticks run without their sample (overdue)"], d["encoder samples after their tick (late)"],
                      d["encoder age p50 [us]"], d["SCHED_FIFO"]))
            # Every tick the machine ran, the loop ran: with its sample, or
            # without it when it was overdue (then counted, and a late one is
            # counted when it comes).
            self.assertLessEqual(int(d["encoder samples after their tick (late)"]),
                                 int(d["ticks run without their sample (overdue)"]))
            self.assertIn(d["SCHED_FIFO"], ("true", "false"))
            if d["SCHED_FIFO"] == "false":
                self.assertIn("real-time refusals", d)  # a refusal always says why
            self.assertGreater(n, 0)
            self.assertTrue(all(math.isfinite(v) and v >= 0.0 for v in (p50, p99, mx)))
            self.assertLessEqual(p50, p99)
            self.assertLessEqual(p99, mx)
            self.assertGreaterEqual(misses, 0)
        self.assertEqual(len(rows), 5)
        for m in rows:
            print("die %d: SSE %.3f um, MAE %.3f um" % (m.die, m.sse_m * 1e6, m.mae_m * 1e6))
            self.assertLess(m.sse_m, 5e-6)


if __name__ == "__main__":
    rospy.init_node("wall_clock_checker")
    rostest.rosrun("poi_motion", "wall_clock_checker", WallClock, sys.argv)
