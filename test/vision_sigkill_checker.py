#!/usr/bin/python3
"""rostest checker: the vision node is SIGKILLed mid-run and not started
again (test/vision_sigkill.test).  A SIGKILLed node stays listed by the
master, so the simulator sees a publisher that never answers.  Issue 12 found
every frame then waited ~ack_timeout_s (0.5 s here): 57 dies x 50 frames
would be 24 minutes.  Now, after two write-offs in a row, the simulator takes
the node as silent: it publishes only every 10th frame and waits for none.

- The run after the kill finishes in well under a minute of wall time.
- Few measurements are written off: those in flight, plus the two that tell.
- Probe frames were published, and the controller runs encoder-only.
"""
import os
import signal
import sys
import threading
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import live_wait  # noqa: E402


class VisionSigkill(unittest.TestCase):
    def test_a_silent_vision_node_is_not_waited_for(self):
        TrialSummary = import_messages()
        lock = threading.Lock()
        rows, diag = [], {}

        def on_diag(arr):
            with lock:
                for st in arr.status:
                    diag[st.name] = (st.level, st.message, {kv.key: kv.value for kv in st.values})

        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: rows.append(m), queue_size=1000)
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=1000)
        wait_for = live_wait.Waiter(self, lock, rospy.get_param("~timeout_s", 200.0), 0.005).wait_for
        wait_for("die 3", lambda: len(rows) >= 3)
        pid = node_pid("/vision", "/vision_sigkill_checker")
        self.assertIsNotNone(pid, "no /vision node")
        os.kill(pid, signal.SIGKILL)  # the node this test's launch started; nothing restarts it
        t_kill = time.time()
        wait_for("the last die", lambda: rows and rows[-1].last)
        after_s = time.time() - t_kill
        time.sleep(0.5)
        with lock:
            sim = diag["poi_motion table_sim"][2]
            ctl_level, ctl_message, _ = diag["poi_motion controller"]
        late, probes = int(sim["late measurements"]), int(sim["probe frames"])
        print("killed after die 3 of %d; the rest took %.1f s of wall time; %d measurements written off, %d probe "
              "frames; controller: %s" % (len(rows), after_s, late, probes, ctl_message))
        self.assertLess(after_s, 60.0)
        self.assertLessEqual(late, 10)
        self.assertGreater(probes, 0)
        self.assertIn("encoder-only", ctl_message)


if __name__ == "__main__":
    rospy.init_node("vision_sigkill_checker")
    rostest.rosrun("poi_motion", "vision_sigkill_checker", VisionSigkill, sys.argv)
