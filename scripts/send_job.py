#!/usr/bin/python3
"""Sends a job to the running controller as an actionlib goal
(controller/place_dies, poi_motion/PlaceDiesAction) and prints its feedback
and result: per die the controller's estimated end error and its sigma, the
frames fused and any flags.

The dies are those of a scenario file (their layout: count and pitch; never
their offsets, which the controller does not know), or ~dies and ~pitch_um.

Parameters (private):
  ~scenario_file   scenario YAML (dies.offsets_um gives the count, dies.pitch_um the pitch)
  ~dies            number of dies (instead of the scenario's), >= 1
  ~pitch_um        die pitch [um] (default: the scenario's, else 220)
  ~first_die       1-based die of the layout to start from (default 1)
  ~timeout_s       wall time to wait for the server, then for the result (default 600)
Exit status 0 when the job succeeded, 1 otherwise.
"""
import math
import os
import sys

import actionlib
import rospy
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from poi_motion_msgs import message_module  # noqa: E402


def job_from_params():
    doc = {}
    path = rospy.get_param("~scenario_file", "")
    if path:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
    dies_doc = doc.get("dies") or {}
    n = rospy.get_param("~dies", len(dies_doc.get("offsets_um", [20, 15, 10, 5, 0])))
    if not isinstance(n, int) or n < 1:
        raise ValueError("~dies = %r: must be an integer >= 1" % (n,))
    # As the scenario parser does: the default pitch is the literal 220e-6 m,
    # a value in um is scaled, so the goal carries the controller's own doubles.
    if rospy.has_param("~pitch_um"):
        pitch_m = float(rospy.get_param("~pitch_um")) * 1e-6
    else:
        pitch_m = dies_doc["pitch_um"] * 1e-6 if "pitch_um" in dies_doc else 220e-6
    if not (math.isfinite(pitch_m) and pitch_m > 0):
        raise ValueError("~pitch_um = %r: must be a positive number" % (pitch_m * 1e6,))
    first = rospy.get_param("~first_die", 1)
    return [-(i - 1) * pitch_m for i in range(first, first + n)]


def main():
    rospy.init_node("send_job")
    msgs = message_module()
    try:
        nominal = job_from_params()
    except (ValueError, OSError, yaml.YAMLError) as e:
        rospy.logfatal("send_job: %s", e)
        return 1
    timeout = rospy.Duration(rospy.get_param("~timeout_s", 600.0))
    client = actionlib.SimpleActionClient("controller/place_dies", msgs.PlaceDiesAction)
    if not client.wait_for_server(timeout):
        rospy.logfatal("send_job: no controller/place_dies server")
        return 1

    def feedback(f):
        rospy.loginfo("send_job: die %d of %d begun (z_hat %.3f um, sigma %.3f um, mode %d)", f.die, len(nominal),
                      f.z_hat_m * 1e6, f.sigma_m * 1e6, f.mode)

    client.send_goal(msgs.PlaceDiesGoal(die_nominal_m=nominal), feedback_cb=feedback)
    rospy.loginfo("send_job: %d dies sent", len(nominal))
    if not client.wait_for_result(timeout):
        if rospy.is_shutdown():
            rospy.loginfo("send_job: shut down before the job's result")
        else:
            rospy.logerr("send_job: no result within %.0f s; cancelling", timeout.to_sec())
            client.cancel_goal()
        return 1
    r = client.get_result()
    state = client.get_state()
    lines = ["die  est. end error_um  sigma_um  frames  flags"]
    for i, (e, s, n, fl) in enumerate(zip(r.end_error_m, r.end_sigma_m, r.frames_fused, r.flags)):
        lines.append("%3d  %17.3f  %8.3f  %6d  %s" % (i + 1, e * 1e6, s * 1e6, n, fl))
    rospy.loginfo("send_job: %s (%s):\n%s", client.get_goal_status_text(),
                  "succeeded" if state == actionlib.GoalStatus.SUCCEEDED else "state %d" % state, "\n".join(lines))
    return 0 if state == actionlib.GoalStatus.SUCCEEDED else 1


if __name__ == "__main__":
    sys.exit(main())
