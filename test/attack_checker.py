#!/usr/bin/python3
"""rostest checker: a hostile peer attacks a running lock-step loop
(test/attack.test: synthetic machine, 8 dies).  Each case is injected into
the live topics with a few lines of rospy, as issue 12 found them:

  vision_huge     a VisionMeasurement FOUND with x_m = 1e300
  vision_nan      one with sigma_m NaN
  encoder_huge    an EncoderSample with position 1e300 (next tick)
  command_huge    ForceCommands of 1e6 N for the tick in flight
  command_flood   500 forged ForceCommands for old ticks
                  (both from another node than the controller: ignored, counted)
  encoder_jump    an EncoderSample tick +1000 (last: it faults the supervisor)

Outcome: no node dies, the run ends (sim/evaluation_done), every rejection is
counted in /diagnostics, the supervisor faults on the jump with its reason
on controller/supervisor, the table stays inside the supervisor's travel
window and within 2 mm of where the fault found it until the operator's
controller/reset_fault, after which the job goes on: no abort, no hang, no
runaway.
"""
import os
import sys
import threading
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import UInt64

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages  # noqa: E402
import live_wait  # noqa: E402


class Attack(unittest.TestCase):
    def test_attacks_are_refused_counted_and_end_in_a_safe_stop(self):
        import_messages()
        from poi_motion.msg import ControllerTask, EncoderSample, ForceCommand, SimTruth, SupervisorStatus, \
            TrialSummary, VisionMeasurement
        lock = threading.Lock()
        state = {"encoder": None, "diag": {}, "sup": [], "truth": [], "done": None, "tasks": []}

        def on_encoder(m):
            with lock:
                state["encoder"] = m

        def on_diag(arr):
            with lock:
                for st in arr.status:
                    state["diag"][st.name] = {kv.key: kv.value for kv in st.values}

        def on_sup(m):
            with lock:
                state["sup"].append(m)

        def on_truth(m):
            with lock:
                state["truth"].append((m.tick, m.table_position_m))

        def on_done(m):
            with lock:
                state["done"] = m.data

        # The simulator holds tick 0 until this checker listens (summary_listeners:=1).
        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: None, queue_size=100)
        rospy.Subscriber("/controller/task", ControllerTask, lambda m: state["tasks"].append(m), queue_size=100)
        rospy.Subscriber("/encoder", EncoderSample, on_encoder, queue_size=1)
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=1000)
        rospy.Subscriber("/controller/supervisor", SupervisorStatus, on_sup, queue_size=100)
        rospy.Subscriber("/sim/truth", SimTruth, on_truth, queue_size=100000)
        rospy.Subscriber("/sim/evaluation_done", UInt64, on_done, queue_size=1)
        timeout = rospy.get_param("~timeout_s", 150.0)

        wait_for = live_wait.Waiter(self, lock, timeout).wait_for

        def latest():
            with lock:
                return state["encoder"]

        wait_for("the run to start", lambda: state["encoder"] is not None and state["encoder"].tick > 400)
        # The attacker's publishers only now: a publisher of command or
        # vision/measurement counts as a peer for the simulator's start.
        vision = rospy.Publisher("/vision/measurement", VisionMeasurement, queue_size=10)
        encoder = rospy.Publisher("/encoder", EncoderSample, queue_size=10)
        command = rospy.Publisher("/command", ForceCommand, queue_size=1000)
        time.sleep(0.5)  # our publishers connected

        # vision_huge, vision_nan
        m = VisionMeasurement()
        m.header.stamp = latest().header.stamp
        m.x_m, m.sigma_m, m.status, m.confidence = 1e300, 1e-6, VisionMeasurement.STATUS_FOUND, 1.0
        vision.publish(m)
        m2 = VisionMeasurement()
        m2.header.stamp = latest().header.stamp
        m2.x_m, m2.sigma_m, m2.status, m2.confidence = 0.0, float("nan"), VisionMeasurement.STATUS_FOUND, 1.0
        vision.publish(m2)
        # encoder_huge: the next tick's sample with a position of 1e300
        e = EncoderSample()
        e.header.stamp = latest().header.stamp
        e.tick, e.position_m = latest().tick + 1, 1e300
        encoder.publish(e)
        # command_huge: 1e6 N for the tick in flight, a few times
        for _ in range(20):
            c = ForceCommand()
            c.tick, c.force_n, c.camera_roi_m = latest().tick, 1e6, 0.0
            command.publish(c)
            time.sleep(0.002)
        # command_flood: 500 forged commands for old ticks
        for i in range(500):
            c = ForceCommand()
            c.tick, c.force_n, c.camera_roi_m = max(0, latest().tick - 50 - i), -200.0, float("nan")
            command.publish(c)
        time.sleep(0.3)
        # encoder_jump: +1000
        e = EncoderSample()
        e.header.stamp = latest().header.stamp
        e.tick, e.position_m = latest().tick + 1000, latest().position_m
        encoder.publish(e)

        wait_for("the supervisor's fault", lambda: any(s.state in (s.FAULT, s.STOPPED) for s in state["sup"]))
        # The operator's reset: the jump is over, so it is granted, the
        # supervisor is ok again and the job goes on.
        from std_srvs.srv import Trigger
        rospy.wait_for_service("/controller/reset_fault", timeout=10)
        time.sleep(0.2)
        with lock:
            dies_at_reset = len(state["tasks"])
        reply = rospy.ServiceProxy("/controller/reset_fault", Trigger)()
        print("reset_fault: success %s: %s" % (reply.success, reply.message))
        self.assertTrue(reply.success, reply.message)
        wait_for("the supervisor ok again", lambda: state["sup"][-1].state in (0, 1))
        wait_for("the end of the run (sim/evaluation_done)", lambda: state["done"] is not None)
        time.sleep(0.5)  # the last diagnostics

        with lock:
            sup = list(state["sup"])
            diag = dict(state["diag"])
            truth = list(state["truth"])
        fault = next(s for s in sup if s.state == s.FAULT)
        with lock:
            tasks = list(state["tasks"])
        # The job waited through the fault and goes on after the reset (the
        # machine's own clock ran on, so the run ends before the job's last die).
        print("dies begun: %d at the reset, %d at the end" % (dies_at_reset, len(tasks)))
        self.assertGreater(len(tasks), dies_at_reset, "the job did not go on after the reset")
        print("supervisor: %s (%g, limit %g), safe stop %s" % (fault.reason, fault.value, fault.limit,
                                                                fault.safe_stop))
        self.assertIn("sequence jump", fault.reason)
        self.assertEqual(fault.safe_stop, "hold")  # a jump holds on the genuine samples that go on
        ctl, sim = diag.get("poi_motion controller", {}), diag.get("poi_motion table_sim", {})
        print("controller diagnostics: " + ", ".join("%s=%s" % kv for kv in sorted(ctl.items())))
        print("table_sim diagnostics: " + ", ".join("%s=%s" % kv for kv in sorted(sim.items())))
        self.assertGreaterEqual(int(ctl["encoder jumps"]), 1)
        self.assertGreaterEqual(int(ctl["measurements refused"]), 2)
        # The 1e300 sample either came first (refused, run as missing) or after
        # the genuine one (a repeat of the latest tick, answered with the same
        # command): counted either way.
        self.assertGreaterEqual(int(ctl["encoder samples rejected"]) + int(ctl["encoder stale"]) +
                                int(ctl["encoder repeats answered"]), 1)
        self.assertIn(ctl["supervisor state"], ("ok", "degraded"))  # after the reset
        self.assertGreaterEqual(int(ctl["supervisor transitions"]), 2)
        # The forged commands come from another node than the controller: the
        # drive takes its commands from one master only (all 520 ignored).
        self.assertGreaterEqual(int(sim["commands from another node"]), 520)
        # The table: inside the travel window all along, and after the fault
        # within 2 mm of where it was.
        self.assertTrue(all(abs(x) < 0.2 for _, x in truth))
        fault_tick = fault.header.stamp.to_sec() / 125e-6
        reset = next(s for s in sup if s.state == s.OK and s.header.stamp > fault.header.stamp)
        reset_tick = reset.header.stamp.to_sec() / 125e-6
        at_fault = [x for k, x in truth if fault_tick <= k <= reset_tick]
        self.assertTrue(at_fault, "no truth after the fault")
        drift = max(abs(x - at_fault[0]) for x in at_fault)
        print("table between the fault and the reset: %d ticks, max drift %.1f um" % (len(at_fault), drift * 1e6))
        # The hold stops a 40 mm/s move within v^2 / 2a = 16 um plus the PD's overshoot
        # (a ramp to 0 N let the table coast 3.6 mm here).
        self.assertLess(drift, 0.2e-3)
        # Every node is still there.
        import rosnode
        nodes = rosnode.get_node_names()
        for n in ("/poi_manager", "/table_sim", "/controller", "/evaluator"):
            self.assertIn(n, nodes)


if __name__ == "__main__":
    rospy.init_node("attack_checker")
    rostest.rosrun("poi_motion", "attack_checker", Attack, sys.argv)
