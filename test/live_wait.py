"""Waiting on a live ROS graph in the rostest checkers: a deadline from the
checker's ~timeout_s, a lock around the state the callbacks fill."""
import time

import rospy


class Waiter:
    """wait_for(what, cond) polls cond() under `lock` until it is true, or fails
    the test naming `what` once `timeout_s` have passed since construction."""

    def __init__(self, test, lock, timeout_s, poll_s=0.001):
        self.test, self.lock, self.timeout_s, self.poll_s = test, lock, timeout_s, poll_s
        self.t0 = time.time()

    def wait_for(self, what, cond):
        while time.time() - self.t0 < self.timeout_s and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            time.sleep(self.poll_s)
        self.test.fail("timed out waiting for " + what)
