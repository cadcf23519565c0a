#!/usr/bin/python3
"""rostest checker: waits for the per-die summaries of the ROS run and compares
them with the single-process runner (poi_run) for the same scenario and seed."""
import json
import os
import subprocess
import sys
import time
import unittest

import rospy
import rostest


def import_messages():
    """The generated Python messages live in the devel space beside poi_run;
    catkin's test environment does not always put them on the path."""
    try:
        from poi_motion.msg import TrialSummary  # noqa: F401
    except ImportError:
        devel = os.path.dirname(os.path.dirname(os.path.dirname(rospy.get_param("~poi_run"))))
        sys.path.insert(0, os.path.join(devel, "lib", "python3", "dist-packages"))
        import importlib
        import poi_motion  # noqa: F401
        importlib.reload(poi_motion)
    from poi_motion.msg import TrialSummary
    return TrialSummary


class Pipeline(unittest.TestCase):
    def test_one_die_equals_single_process_run(self):
        TrialSummary = import_messages()
        rows = []
        rospy.Subscriber("/trial_summary", TrialSummary, rows.append, queue_size=100)
        timeout = rospy.get_param("~timeout_s", 200.0)
        t0 = time.time()
        while not (rows and rows[-1].last) and time.time() - t0 < timeout and not rospy.is_shutdown():
            time.sleep(0.05)
        self.assertTrue(rows and rows[-1].last, "no final trial summary within %.0f s" % timeout)
        ref = json.loads(subprocess.run(
            [rospy.get_param("~poi_run"), rospy.get_param("~scenario_file"), "--machine", "full", "--seed", "1",
             "--json"], check=True, capture_output=True, text=True).stdout)["variants"][0]["single"]
        self.assertEqual(len(rows), len(ref))
        for m, r in zip(rows, ref):
            print("die %d: ROS SSE %.6f um MAE %.6f um; poi_run SSE %.6f um MAE %.6f um" % (
                m.die, m.sse_m * 1e6, m.mae_m * 1e6, r["sse_um"], r["mae_um"]))
            self.assertLess(m.sse_m, 1e-6)
            self.assertAlmostEqual(m.sse_m, r["sse_um"] * 1e-6, delta=1e-9)
            self.assertAlmostEqual(m.mae_m, r["mae_um"] * 1e-6, delta=1e-9)
        self.check_bag(rows)
        if rospy.get_param("~nodelets", True):
            # All four components in one manager: the RBF-ILC nodelet is up and listening.
            import rosgraph
            master = rosgraph.Master("/pipeline_checker")
            _, subs, _ = master.getSystemState()
            listeners = dict(subs).get("/trial/data", [])
            self.assertTrue(listeners, "no subscriber of /trial/data: the RBF-ILC nodelet did not load")

    def check_bag(self, rows):
        """No message lost at 8 kHz: the bag has one message per tick on every
        per-tick topic and one per frame on the camera topics."""
        import rosbag
        from std_msgs.msg import UInt64
        msg = rospy.wait_for_message("/recorder/closed", UInt64, timeout=60)
        path = rospy.get_param("~bag")
        with rosbag.Bag(path) as bag:
            info = bag.get_type_and_topic_info().topics
            counts = {t: info[t].message_count for t in info}
            ticks = [m.tick for _, m, _ in bag.read_messages(topics=["/encoder"])]
        print("bag %s: %d messages: %s" % (path, msg.data, ", ".join(
            "%s %d" % (t, n) for t, n in sorted(counts.items()))))
        self.assertEqual(sum(counts.values()), msg.data)
        n_ticks = 400 * len(rows)  # 50 ms per die at 8 kHz
        frames = sum(m.frames for m in rows)
        self.assertEqual(ticks, list(range(n_ticks)))
        for topic in ("/encoder", "/command", "/state_estimate", "/truth", "/clock", "/tf"):
            self.assertEqual(counts.get(topic), n_ticks, topic)
        for topic in ("/camera/frame_info", "/camera/image", "/vision/measurement", "/vision/ack"):
            self.assertEqual(counts.get(topic), frames, topic)
        self.assertEqual(counts.get("/trial_summary"), len(rows))
        self.check_replay(path)

    def check_replay(self, bag):
        """Replaying the bag through the estimator with the recorded settings
        reproduces the recorded estimates exactly; a grid search writes a
        scenario file the runner loads as is."""
        import tempfile
        bin_dir = os.path.dirname(rospy.get_param("~poi_run"))
        scenario = rospy.get_param("~scenario_file")
        out = subprocess.run([os.path.join(bin_dir, "poi_replay"), "--bag", bag, "--scenario", scenario],
                             check=True, capture_output=True, text=True).stdout
        print(out)
        row = [l for l in out.splitlines() if "(the scenario's)" in l and "|" in l][0]
        self.assertTrue(row.rstrip().endswith("| 0 m"), row)
        with tempfile.TemporaryDirectory() as tmp:
            best = os.path.join(tmp, "best.yaml")
            out = subprocess.run([os.path.join(bin_dir, "poi_replay"), "--bag", bag, "--scenario", scenario,
                                  "--grid", "localizer.sigma_um=0.02,0.05,0.2", "--grid",
                                  "estimator.fusion=repropagate,larsen", "--write-best", best],
                                 check=True, capture_output=True, text=True).stdout
            rows = [l for l in out.splitlines() if l.startswith("  localizer.sigma_um=")]
            self.assertEqual(len(rows), 6, out)  # 3 x 2 settings, each evaluated
            self.assertIn("wrote " + best, out)
            subprocess.run([rospy.get_param("~poi_run"), best, "--machine", "full"], check=True, capture_output=True)


if __name__ == "__main__":
    rospy.init_node("pipeline_checker")
    rostest.rosrun("poi_motion", "pipeline_checker", Pipeline, sys.argv)
