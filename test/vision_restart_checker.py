#!/usr/bin/python3
"""rostest checker: the vision node is killed mid-run and started again.

While it is down the controller goes on with the encoder alone: each die
settles where the encoder and the last offset estimate put it (the augmented
filter carries the offset over a die change, so SSE = |Delta_i - that
estimate|, bounded by the spread of the offsets), and its diagnostics say
"encoder-only".  A vision node started again is picked up: the diagnostics go
back to OK and the dies after it are fused to well under a micrometre again.
"""
import os
import subprocess
import sys
import threading
import time
import unittest

import rosnode
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages  # noqa: E402


class VisionRestart(unittest.TestCase):
    def setUp(self):
        self.lock = threading.Lock()
        self.rows = []
        self.diags = []  # (wall time, level, message, values)
        TrialSummary = import_messages()
        rospy.Subscriber("/sim/trial_summary", TrialSummary, self.on_summary, queue_size=1000)
        rospy.Subscriber("/diagnostics", DiagnosticArray, self.on_diag, queue_size=1000)
        self.timeout = rospy.get_param("~timeout_s", 200.0)
        self.t0 = time.time()
        self.restarted = None

    def tearDown(self):
        if self.restarted is not None and self.restarted.poll() is None:
            self.restarted.terminate()  # the node this test started
            try:
                self.restarted.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.restarted.kill()
                self.restarted.wait(timeout=10)

    def on_summary(self, m):
        with self.lock:
            self.rows.append(m)

    def on_diag(self, arr):
        for st in arr.status:
            if st.name == "poi_motion controller":
                with self.lock:
                    self.diags.append((time.time(), st.level, st.message, {kv.key: kv.value for kv in st.values}))

    def wait_for(self, what, cond):
        while time.time() - self.t0 < self.timeout and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            time.sleep(0.01)
        self.fail("timed out waiting for " + what)

    def dies_done(self):
        return len(self.rows)

    def test_kill_and_restart_vision(self):
        self.wait_for("die 3", lambda: self.dies_done() >= 3)
        self.assertTrue(all(r.sse_m < 1e-6 for r in self.rows), "dies before the kill should be fused")
        killed_after = self.dies_done()
        rosnode.kill_nodes(["/vision"])
        t_kill = time.time()
        self.wait_for("an encoder-only diagnostic", lambda: any(
            t > t_kill and lvl == DiagnosticStatus.WARN and "encoder-only" in msg for t, lvl, msg, _ in self.diags))
        # Three dies that start after the loss was reported run on the encoder alone.
        with self.lock:
            lost_at = self.dies_done()
        self.wait_for("3 dies without vision", lambda: self.dies_done() >= lost_at + 4)
        with self.lock:
            blind = self.rows[lost_at + 1:lost_at + 4]
        for r in blind:
            print("without vision: die %d offset %.1f um SSE %.3f um frames %d" % (
                r.die, r.offset_m * 1e6, r.sse_m * 1e6, r.frames))
            # Held, not lost: within the 20 um spread of the offsets.
            self.assertLess(r.sse_m, 20.5e-6)
            self.assertAlmostEqual(r.mae_m, r.sse_m, delta=0.1e-6)  # no frame corrects the estimate
        # The offsets change by 5 um per die: a blind die is visibly off.
        self.assertGreater(max(r.sse_m for r in blind), 4e-6)

        exe = os.path.join(rospy.get_param("~bin_dir"), "vision_node")
        self.restarted = subprocess.Popen([exe, "__name:=vision"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL)
        t_restart = time.time()
        self.wait_for("the diagnostics back to OK", lambda: any(
            t > t_restart and lvl == DiagnosticStatus.OK for t, lvl, _, _ in self.diags))
        with self.lock:
            back_at = self.dies_done()
            received = [int(v["measurements received"]) for t, _, _, v in self.diags]
        self.wait_for("the last die", lambda: self.rows and self.rows[-1].last)
        with self.lock:
            after = self.rows[back_at + 1:]
            print("killed after die %d, encoder-only reported by die %d, vision back by die %d of %d" % (
                killed_after, lost_at, back_at, len(self.rows)))
        self.assertGreaterEqual(len(after), 3, "the run ended before the restarted vision node was used")
        self.assertGreater(received[-1], received[0])
        for r in after:
            self.assertLess(r.sse_m, 1e-6, "die %d after the restart: SSE %.3f um" % (r.die, r.sse_m * 1e6))
        print("after the restart: %d dies, worst SSE %.3f um" % (len(after), max(r.sse_m for r in after) * 1e6))


if __name__ == "__main__":
    rospy.init_node("vision_restart_checker")
    rostest.rosrun("poi_motion", "vision_restart_checker", VisionRestart, sys.argv)
