#!/usr/bin/python3
"""Each node, given a bad parameter, exits with status 1 and a message naming
the parameter (or the scenario key), the value and the accepted range."""
import os
import subprocess
import sys
import tempfile
import unittest

import rospy
import rostest


class BadParameter(unittest.TestCase):
    def run_node(self, node, params):
        ns = "/bad_%s_%d" % (node, abs(hash(str(params))) % 10000)
        for k, v in params.items():
            rospy.set_param("%s/%s" % (ns, k), v)
        exe = os.path.join(rospy.get_param("~bin_dir"), node + "_node")
        p = subprocess.run([exe, "__name:=" + ns.strip("/")], capture_output=True, text=True, timeout=30)
        return p.returncode, p.stdout + p.stderr

    def test_missing_scenario_file(self):
        for node in ("controller", "vision", "table_sim"):
            rc, out = self.run_node(node, {"machine": "full"})
            self.assertEqual(rc, 1, node + ": " + out)
            self.assertIn("scenario_file", out, node)

    def test_out_of_range_key_in_the_scenario(self):
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            f.write("sensors: {sigma_vision_um: -1}\n")
        rc, out = self.run_node("controller", {"scenario_file": f.name})
        os.unlink(f.name)
        self.assertEqual(rc, 1, out)
        self.assertIn("sensors.sigma_vision_um = -1", out)
        self.assertIn("must lie in", out)

    def test_bad_override(self):
        rc, out = self.run_node("controller", {"scenario_file": rospy.get_param("~scenario_file"),
                                               "fusion": "kalman"})
        self.assertEqual(rc, 1, out)
        self.assertIn("estimator.fusion", out)
        self.assertIn("repropagate", out)

    def test_bad_machine(self):
        rc, out = self.run_node("table_sim", {"scenario_file": rospy.get_param("~scenario_file"),
                                              "machine": "virtual"})
        self.assertEqual(rc, 1, out)
        self.assertIn("machine", out)
        self.assertIn("'synthetic', 'full'", out)


if __name__ == "__main__":
    rospy.init_node("bad_param_checker")
    rostest.rosrun("poi_motion", "bad_param_checker", BadParameter, sys.argv)
