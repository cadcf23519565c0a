"""The topic contract, checked on a live graph: no message outside sim/
carries ground truth, and the sensor topics a machine publishes carry nothing
of the job or the plan.  Used by the rostest checkers (pipeline, learning)."""
import rospy
import roslib.message

# Types that hold ground truth or scores computed from it.
TRUTH_TYPES = ("poi_motion/SimTruth", "poi_motion/SimTrialTruth", "poi_motion/TrialSummary",
               "poi_motion/LearningSummary")
# Field names that only ground truth would have.
TRUTH_WORDS = ("true", "truth")
# Field names of the job or the plan, which no sensor knows.
PLAN_WORDS = ("die", "trial", "reference", "target", "nominal", "plan", "release", "samples")
# What the machine side publishes (README, "Topic contract").
SENSOR_TOPICS = ("/encoder", "/accelerometer", "/camera/image", "/camera/camera_info", "/joint_states")


def fields_with(msg_class, words, prefix=""):
    """Names of fields (recursively) of msg_class that contain one of `words`."""
    out = []
    for name, typ in zip(msg_class.__slots__, msg_class._slot_types):
        full = prefix + name
        if any(w in name for w in words):
            out.append(full)
        base = typ.split("[")[0]
        if "/" in base or base == "Header":
            sub = roslib.message.get_message_class("std_msgs/Header" if base == "Header" else base)
            if sub is not None:
                out += fields_with(sub, words, full + ".")
    return out


def assert_no_truth_outside_sim(tc, allowed_prefixes=("/sim/",)):
    """Every topic published now outside sim/ has a type without truth fields."""
    checked = 0
    for topic, typ in rospy.get_published_topics():
        if topic.startswith(tuple(allowed_prefixes)):
            continue
        tc.assertNotIn(typ, TRUTH_TYPES, "%s (%s): ground truth outside sim/" % (topic, typ))
        cls = roslib.message.get_message_class(typ)
        tc.assertIsNotNone(cls, "%s: type %s not found" % (topic, typ))
        tc.assertEqual(fields_with(cls, TRUTH_WORDS), [], "%s (%s) carries ground truth" % (topic, typ))
        if topic in SENSOR_TOPICS:
            tc.assertEqual(fields_with(cls, PLAN_WORDS), [], "%s (%s) carries the job or the plan" % (topic, typ))
        checked += 1
    tc.assertGreater(checked, 3, "too few topics to check")
    return checked
