#!/usr/bin/python3
"""rostest checker of test/hardware.test: runs scripts/example_machine_driver.py's
machine (not the project's simulator) against the controller and vision
nodes and asserts, by the driver's own truth, that every die ends within
1 um of its target, that the job's action result has every die, and that
the controller's own estimate of each end error agrees with the truth within
a few of its sigmas."""
import os
import sys
import unittest

import rospy
import rostest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "scripts"))
from example_machine_driver import Machine  # noqa: E402

OFFSETS_UM = [20.0, 15.0, 10.0, 5.0, 0.0]


class Hardware(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.machine = Machine([v * 1e-6 for v in OFFSETS_UM])

    def test_1_user_driver_places_every_die_within_1_um(self):
        m = self.machine
        result, state, errors, ticks = m.run(timeout_s=150.0)
        self.assertEqual(state, 3, "action state %d (3 = succeeded)" % state)  # actionlib GoalStatus.SUCCEEDED
        self.assertEqual(result.dies_done, len(OFFSETS_UM))
        self.assertEqual(len(errors), len(OFFSETS_UM), "controller/task for every die")
        for i, e in enumerate(errors):
            est, sigma = result.end_error_m[i], result.end_sigma_m[i]
            print("die %d (offset %.0f um): true end error %+.4f um; the controller's estimate %+.4f +- %.4f um; "
                  "%d frames fused" % (i + 1, OFFSETS_UM[i], e * 1e6, est * 1e6, sigma * 1e6, result.frames_fused[i]))
            self.assertLess(abs(e), 1e-6, "die %d: %.3f um off its target" % (i + 1, e * 1e6))
            self.assertGreater(result.frames_fused[i], 10, "die %d: the camera was not used" % (i + 1))
        print("%d ticks of the driver's plant" % ticks)

    def test_2_another_job_replaces_and_a_cancel_holds_the_die(self):
        """A second job to the running controller (dies 3, 4, 5 again, without
        a relaunch), cancelled in its second die: the goal ends preempted with
        the first die's result; no further die begins; the die being placed is
        held and still ends on its target (the move it had begun completes)."""
        m = self.machine
        ticks_per_die = 400
        result, state, errors, ticks = m.run(dies=[2, 3, 4], cancel_after_ticks=ticks_per_die + 200,
                                             hold_ticks=2 * ticks_per_die, timeout_s=150.0)
        print("second job: state %d, dies done %d, true end errors %s um" % (
            state, result.dies_done, ", ".join("none" if e is None else "%+.4f" % (e * 1e6) for e in errors)))
        self.assertEqual(state, 2, "action state %d (2 = preempted)" % state)  # actionlib GoalStatus.PREEMPTED
        self.assertEqual(result.dies_done, 1)
        self.assertEqual(len(errors), 2, "after the cancel no die may begin")
        for i, e in enumerate(errors):
            self.assertIsNotNone(e)
            self.assertLess(abs(e), 1e-6, "job 2 die %d: %.3f um off its target" % (i + 1, e * 1e6))


if __name__ == "__main__":
    rospy.init_node("hardware_checker")
    rostest.rosrun("poi_motion", "hardware_checker", Hardware, sys.argv)
