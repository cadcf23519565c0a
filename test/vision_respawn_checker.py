#!/usr/bin/python3
"""rostest checker of vision_respawn:=true: the vision node (a separate
process) is SIGKILLed mid-run -- a crash, no shutdown of its own -- and
roslaunch starts it again; the dies after that are fused again.

- Before the kill the run is the single-process one (lock-step): each die's
  SSE and MAE equal poi_run's exactly.
- The node roslaunch started is a new process (another pid) under the same
  name; the controller receives its measurements and fuses, in every die
  that starts after that, at least the frames poi_run fuses there, and each
  such die ends within half the smallest offset step of the target: a die
  that kept the previous die's offset estimate would be off by the step.
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time
import unittest

import yaml

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402

POI_RUN_TIMEOUT_S = 120  # 60 dies of the full machine: about 3 s here


def vision_pid():
    return node_pid("/vision", "/vision_respawn_checker")


class VisionRespawn(unittest.TestCase):
    def setUp(self):
        self.lock = threading.Lock()
        self.rows = []
        self.diags = []  # (wall time, level, message, values)
        TrialSummary = import_messages()
        rospy.Subscriber("/sim/trial_summary", TrialSummary, self.on_summary, queue_size=1000)
        rospy.Subscriber("/diagnostics", DiagnosticArray, self.on_diag, queue_size=1000)
        self.timeout = rospy.get_param("~timeout_s", 200.0)
        with open(rospy.get_param("~scenario_file")) as f:
            sensors = yaml.safe_load(f).get("sensors", {})
        self.h_encoder_s = sensors.get("h_encoder_ms", 0.125) * 1e-3  # the scenario's default: 8 kHz
        self.t0 = time.time()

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
            time.sleep(0.005)
        self.fail("timed out waiting for " + what)

    def test_sigkill_and_respawn(self):
        self.wait_for("die 3", lambda: len(self.rows) >= 3)
        pid = vision_pid()
        self.assertIsNotNone(pid, "no /vision node")
        os.kill(pid, signal.SIGKILL)  # the node this test's launch started; roslaunch respawns it
        t_kill = time.time()
        with self.lock:
            killed_after = len(self.rows)
            before = list(self.rows[:killed_after])
        # roslaunch's respawn: a new process under the same name.  (SIGKILL
        # leaves the dead node registered until its successor registers, so
        # the simulator holds each frame in flight for ~ack_timeout_s and
        # writes it off: a stall of a few frames, too short for the
        # controller's vision timeout, not an encoder-only stretch.)
        deadline = time.time() + 30
        new_pid = None
        while time.time() < deadline and not rospy.is_shutdown():
            new_pid = vision_pid()
            if new_pid not in (None, pid):
                break
            time.sleep(0.05)
        self.assertNotIn(new_pid, (None, pid), "roslaunch did not respawn /vision")
        with self.lock:
            received_at_respawn = int(self.diags[-1][3]["measurements received"])
            fused_at_respawn = int(self.diags[-1][3]["frames fused"])
        # The respawned node's measurements reach the controller.
        self.wait_for("measurements from the respawned node", lambda: int(
            self.diags[-1][3]["measurements received"]) > received_at_respawn)
        with self.lock:
            back_at = len(self.rows)
        self.wait_for("the last die", lambda: self.rows and self.rows[-1].last)
        # The controller's diagnostics of the job's last tick: they come on
        # another connection than the evaluator's last row, and may come
        # after it (two dies' frames were missing from the count in one CI
        # run when the diagnostics of 0.1 s earlier were taken for the end).
        with self.lock:
            end_tick = int(round(self.rows[-1].header.stamp.to_sec() / self.h_encoder_s))
        self.wait_for("the controller's diagnostics of tick %d" % (end_tick - 1),
                      lambda: int(self.diags[-1][3]["tick"]) + 1 >= end_tick)
        with self.lock:
            rows = list(self.rows)
            fused_end = int(self.diags[-1][3]["frames fused"])
        print("SIGKILLed vision (pid %d) after die %d; respawned as pid %d; its measurements in by die %d of %d" % (
            pid, killed_after, new_pid, back_at, len(rows)))
        # poi_run only now: the run is paced at real time and the kill is meant for die 4.
        ref = json.loads(subprocess.run(
            [rospy.get_param("~poi_run"), rospy.get_param("~scenario_file"), "--machine", "full", "--seed", "1",
             "--json"], check=True, capture_output=True, text=True, timeout=POI_RUN_TIMEOUT_S).stdout)
        ref = ref["variants"][0]["single"]
        self.assertEqual([m.die for m in rows], list(range(1, len(ref) + 1)))
        # Before the kill the run is poi_run's, to the last bit.
        self.assertGreaterEqual(len(before), 3)
        for m, r in zip(before, ref):
            self.assertEqual(m.sse_m * 1e6, r["sse_um"], "die %d before the kill" % m.die)
            self.assertEqual(m.mae_m * 1e6, r["mae_um"], "die %d before the kill" % m.die)
        offsets = [r["offset_um"] * 1e-6 for r in ref]
        # A die that kept the previous die's offset estimate is off by the
        # change; the smallest change between neighbours (5 um in
        # many_dies.yaml) halved separates the two.
        half_step = min(abs(a - b) for a, b in zip(offsets, offsets[1:])) / 2.0

        # The dies that start after that: every frame poi_run fuses in them is
        # fused (the filter's count over the window from the respawn to the
        # end holds them all), and each ends corrected by the camera.
        after = rows[back_at + 1:]
        self.assertGreaterEqual(len(after), 3, "the run ended before the respawned vision node was used")
        expected = sum(ref[m.die - 1]["frames_fused"] for m in after)
        self.assertGreaterEqual(fused_end - fused_at_respawn, expected, "frames fused after the respawn")
        for r in after:
            self.assertLess(r.sse_m, half_step, "die %d after the respawn: SSE %.3f um" % (r.die, r.sse_m * 1e6))
        lost = sum(r["frames_fused"] for r in ref) - fused_end
        print("after the respawn: %d dies, worst SSE %.4f um (half the offset step: %.1f um); %d frames fused "
              "(poi_run fuses %d in those dies); the run fused %d frames fewer than poi_run" % (
                  len(after), max(r.sse_m for r in after) * 1e6, half_step * 1e6, fused_end - fused_at_respawn,
                  expected, lost))

if __name__ == "__main__":
    rospy.init_node("vision_respawn_checker")
    rostest.rosrun("poi_motion", "vision_respawn_checker", VisionRespawn, sys.argv)
