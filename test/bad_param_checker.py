#!/usr/bin/python3
"""Every component, given a missing or a bad parameter, refuses to start with
a message naming the parameter, the value and the accepted range -- as a node
(exit status 1), as a standalone nodelet and loaded into a nodelet manager
(the load fails, the `nodelet load` client exits non-zero, and the manager
lives on and still loads a good nodelet).

Each run gets its own namespace (/bad_param_<counter>_<component>), whose
parameters are deleted after the run.
"""
import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time
import unittest

import rosgraph
import roslib.packages
import rospy
import rostest

# A component that refuses its parameters exits within a second or two (the
# learning components read three YAML files first); one that hangs is a failure.
RUN_TIMEOUT_S = 30

#: component -> (node executable, nodelet type)
COMPONENTS = {
    "table_sim": ("table_sim_node", "poi_motion/TableSimNodelet"),
    "vision": ("vision_node", "poi_motion/VisionNodelet"),
    "controller": ("controller_node", "poi_motion/ControllerNodelet"),
    "bag_recorder": ("bag_recorder_node", "poi_motion/BagRecorderNodelet"),
    "evaluator": ("evaluator_node", "poi_motion/EvaluatorNodelet"),
    "wirebonder_sim": ("wirebonder_sim_node", "poi_motion/WirebonderSimNodelet"),
    "trial_controller": ("trial_controller_node", "poi_motion/TrialControllerNodelet"),
    "rbf_ilc": ("rbf_ilc_node", "poi_motion/RbfIlcNodelet"),
}


def stop(p):
    """Ends a process this checker started: SIGINT (a ROS node's clean
    shutdown), SIGKILL if it is not gone within RUN_TIMEOUT_S; its output."""
    p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=RUN_TIMEOUT_S)[0] or ""
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate(timeout=RUN_TIMEOUT_S)[0] or ""


def rng(lo, hi):
    """poi_motion::require_in_range's wording (format_value is %.17g)."""
    return "must lie in [%.17g, %.17g]" % (lo, hi)


def good_params(component):
    """What each component needs to start (see its *_ros.cpp and the launch files)."""
    scenario = rospy.get_param("~scenario_file")
    learning = {"setup_file": rospy.get_param("~setup_file"), "models_file": rospy.get_param("~models_file"),
                "learning_file": rospy.get_param("~learning_file")}
    return {
        "table_sim": {"scenario_file": scenario},
        "vision": {"scenario_file": scenario},
        "controller": {"scenario_file": scenario},
        "evaluator": {"scenario_file": scenario},
        "bag_recorder": {"bag": os.path.join(tempfile.gettempdir(), "poi_motion_bad_param_never_written.bag"),
                         "topics": "encoder command"},
        "wirebonder_sim": {"setup_file": learning["setup_file"]},
        "trial_controller": dict(learning),
        "rbf_ilc": dict(learning),
    }[component]


def cases(component):
    """(what, params, parameter named in the message, texts the message must hold)."""
    good = good_params(component)

    def without(key):
        p = dict(good)
        del p[key]
        return p

    def bad(**kv):
        p = dict(good)
        p.update(kv)
        return p
    missing = {
        "table_sim": ("scenario_file", ["missing; must name a scenario YAML file"]),
        "vision": ("scenario_file", ["missing; must name a scenario YAML file"]),
        "controller": ("scenario_file", ["missing; must name a scenario YAML file"]),
        "evaluator": ("scenario_file", ["missing; must name a scenario YAML file"]),
        "bag_recorder": ("bag", ["missing (the output .bag path)"]),
        "wirebonder_sim": ("setup_file", ["missing (config/flexible_machine.yaml)"]),
        "trial_controller": ("models_file", ["missing (config/flexible_models.yaml)"]),
        "rbf_ilc": ("learning_file", ["missing (config/flexible_learning.yaml)"]),
    }[component]
    # One parameter of each component's own (not the shared scenario file),
    # out of its range: the message quotes the value and the range.
    out_of_range = {
        "table_sim": ({"max_real_time_factor": -2.5}, "max_real_time_factor",
                      ["max_real_time_factor = -2.5: " + rng(0, 1e6)]),
        "vision": ({"diagnostics_every_frames": -5}, "diagnostics_every_frames",
                   ["diagnostics_every_frames = -5: must lie in [0, 1000000]"]),
        "controller": ({"diagnostics_period_s": -0.25}, "diagnostics_period_s",
                       ["diagnostics_period_s = -0.25: " + rng(0, 1e6)]),
        "bag_recorder": ({"quiet_s": 99.5}, "quiet_s", ["quiet_s = 99.5: " + rng(0, 60)]),
        "evaluator": ({"min_summary_subscribers": 101}, "min_summary_subscribers",
                      ["min_summary_subscribers = 101: " + rng(0, 100)]),
        "wirebonder_sim": ({"seed": -1}, "seed", ["seed = -1: must be an integer >= 0"]),
        "trial_controller": ({"task": "third"}, "task", ["task = 'third': must be 'default' or 'second'"]),
        "rbf_ilc": ({"error": "imagined"}, "error", ["error = 'imagined': must be 'encoder', 'fused' or 'true'"]),
    }[component]
    return [("missing " + missing[0], without(missing[0]), missing[0], missing[1]),
            ("bad " + out_of_range[1], bad(**out_of_range[0]), out_of_range[1], out_of_range[2])]


class BadParameter(unittest.TestCase):
    counter = itertools.count(1)

    @classmethod
    def setUpClass(cls):
        cls.bin_dir = rospy.get_param("~bin_dir")
        cls.nodelet = roslib.packages.find_node("nodelet", "nodelet")[0]

    def namespace(self, component):
        """Deterministic and unique: a counter, not hash() (randomised per process)."""
        return "/bad_param_%03d_%s" % (next(self.counter), component)

    def run_in(self, ns, params, args):
        """Runs args with params under ns; deletes them afterwards."""
        for k, v in params.items():
            rospy.set_param("%s/%s" % (ns, k), v)
        try:
            p = subprocess.run(args + ["__name:=" + ns.strip("/")], capture_output=True, text=True,
                               timeout=RUN_TIMEOUT_S)
        finally:
            if rospy.has_param(ns):
                rospy.delete_param(ns)
        self.assertFalse(rospy.has_param(ns), ns + " left behind")
        return p.returncode, p.stdout + p.stderr

    def run_node(self, node, params):
        ns = self.namespace(node)
        rc, out = self.run_in(ns, params, [os.path.join(self.bin_dir, node + "_node")])
        return rc, out, ns

    def assert_message(self, out, ns, param, texts, where):
        self.assertIn("%s/%s" % (ns, param), out, where + ": the message does not name the parameter:\n" + out)
        for t in texts:
            self.assertIn(t, out, where + ":\n" + out)

    # -- nodes --------------------------------------------------------------

    def test_every_node_refuses_a_missing_or_bad_parameter(self):
        for component in COMPONENTS:
            for what, params, param, texts in cases(component):
                rc, out, ns = self.run_node(component, params)
                where = "%s node, %s" % (component, what)
                print("%s: exit %d: %s" % (where, rc, [l for l in out.splitlines() if param in l][:1]))
                self.assertEqual(rc, 1, where + ":\n" + out)
                self.assert_message(out, ns, param, texts, where)

    def test_good_parameters_are_accepted(self):
        """The cases above differ from a start only in the one parameter: with
        good_params the constructor passes (the node then waits for its peers;
        it is stopped after it said it is up)."""
        for component in ("controller", "trial_controller"):
            ns = self.namespace(component)
            for k, v in good_params(component).items():
                rospy.set_param("%s/%s" % (ns, k), v)
            p = subprocess.Popen([os.path.join(self.bin_dir, component + "_node"), "__name:=" + ns.strip("/")],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            try:
                # Up = registered with the master (the constructor has returned
                # and advertised its topics).
                deadline = time.time() + RUN_TIMEOUT_S
                while p.poll() is None and time.time() < deadline and not self.is_registered(ns):
                    time.sleep(0.05)
                self.assertIsNone(p.poll(), component + " exited with good parameters")
                self.assertTrue(self.is_registered(ns), component + " did not come up")
            finally:
                out = stop(p)
                rospy.delete_param(ns)
            self.assertNotIn("FATAL", out)

    @staticmethod
    def is_registered(ns):
        pubs, _, _ = rosgraph.Master("/bad_param_checker").getSystemState()
        return any(ns in nodes for _, nodes in pubs)

    def test_the_recorder_refuses_a_bag_path_through_a_symlink(self):
        # The bag at a path that is a symlink to someone's file: refused, and
        # the file is left as it was.
        with tempfile.TemporaryDirectory() as d:
            victim = os.path.join(d, "victim.txt")
            with open(victim, "w") as f:
                f.write("not yours\n")
            link = os.path.join(d, "run.bag")
            os.symlink(victim, link)
            rc, out, ns = self.run_node("bag_recorder", {"bag": link, "topics": "encoder"})
            self.assertEqual(rc, 1, out)
            self.assert_message(out, ns, "bag", ["symbolic link; refused"], "recorder, symlinked bag")
            with open(victim) as f:
                self.assertEqual(f.read(), "not yours\n")

    def test_out_of_range_key_in_the_scenario(self):
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            f.write("sensors: {sigma_vision_um: -1}\n")
        try:
            rc, out, _ = self.run_node("controller", {"scenario_file": f.name})
        finally:
            os.unlink(f.name)
        self.assertEqual(rc, 1, out)
        self.assertIn("sensors.sigma_vision_um = -1: " + rng(1e-6, 1e4), out)

    def test_bad_override(self):
        rc, out, _ = self.run_node("controller", {"scenario_file": rospy.get_param("~scenario_file"),
                                                  "fusion": "kalman"})
        self.assertEqual(rc, 1, out)
        self.assertIn("estimator.fusion", out)
        self.assertIn("kalman", out)
        self.assertIn("repropagate", out)

    def test_bad_machine(self):
        rc, out, ns = self.run_node("table_sim", {"scenario_file": rospy.get_param("~scenario_file"),
                                                  "machine": "virtual"})
        self.assertEqual(rc, 1, out)
        self.assertIn(ns + "/machine", out)
        self.assertIn("virtual", out)
        self.assertIn("'synthetic', 'full'", out)

    # -- nodelets -----------------------------------------------------------

    def test_every_standalone_nodelet_refuses_a_missing_or_bad_parameter(self):
        for component, (_, nodelet_type) in COMPONENTS.items():
            for what, params, param, texts in cases(component):
                ns = self.namespace(component)
                rc, out = self.run_in(ns, params, [self.nodelet, "standalone", nodelet_type])
                where = "%s standalone nodelet, %s" % (component, what)
                print("%s: exit %d" % (where, rc))
                # nodelet 1.10's standalone exits 255 when the load fails; the
                # wrapper also asks for shutdown, for versions that spin on.
                self.assertNotEqual(rc, 0, where + ":\n" + out)
                self.assert_message(out, ns, param, texts, where)

    def test_every_nodelet_load_fails_and_the_manager_lives_on(self):
        manager = self.namespace("manager")
        log = tempfile.NamedTemporaryFile("w+", suffix=".log")
        mgr = subprocess.Popen([self.nodelet, "manager", "__name:=" + manager.strip("/")], stdout=log,
                               stderr=subprocess.STDOUT)
        try:
            deadline = time.time() + RUN_TIMEOUT_S
            while not self.has_load_service(manager) and time.time() < deadline and mgr.poll() is None:
                time.sleep(0.05)
            self.assertTrue(self.has_load_service(manager), "the manager did not come up")
            for component, (_, nodelet_type) in COMPONENTS.items():
                for what, params, param, texts in cases(component):
                    ns = self.namespace(component)
                    start = os.path.getsize(log.name)
                    rc, out = self.run_in(ns, params, [self.nodelet, "load", nodelet_type, manager, "--no-bond"])
                    with open(log.name) as f:
                        f.seek(start)
                        manager_out = f.read()
                    where = "%s nodelet loaded into a manager, %s" % (component, what)
                    print("%s: load exit %d, manager %s" % (where, rc, "up" if mgr.poll() is None else "gone"))
                    # The load fails: the client says so and exits non-zero ...
                    self.assertNotEqual(rc, 0, where + ":\n" + out)
                    self.assertIn("Failed to load nodelet", out, where)
                    # ... the manager says why ...
                    self.assert_message(manager_out, ns, param, texts, where + " (manager output)")
                    # ... and is still there.
                    self.assertIsNone(mgr.poll(), where + ": the manager exited:\n" + manager_out)
            # Still working: a good nodelet loads into it (and subscribes).
            ns = self.namespace("vision")
            for k, v in good_params("vision").items():
                rospy.set_param("%s/%s" % (ns, k), v)
            good = subprocess.Popen([self.nodelet, "load", "poi_motion/VisionNodelet", manager, "--no-bond",
                                     "__name:=" + ns.strip("/")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True)
            try:
                topic = "/camera/image"
                deadline = time.time() + RUN_TIMEOUT_S
                while good.poll() is None and time.time() < deadline and not self.subscribes(manager, topic):
                    time.sleep(0.05)
                if good.poll() is not None:
                    self.fail("the good load exited %d: %s" % (good.returncode, good.stdout.read()))
                self.assertTrue(self.subscribes(manager, topic), "the good vision nodelet did not load")
            finally:
                stop(good)  # SIGINT: the client unloads it
                rospy.delete_param(ns)
        finally:
            stop(mgr)
            log.close()

    @staticmethod
    def has_load_service(manager):
        _, _, srvs = rosgraph.Master("/bad_param_checker").getSystemState()
        return any(name == manager + "/load_nodelet" for name, _ in srvs)

    @staticmethod
    def subscribes(node, topic):
        _, subs, _ = rosgraph.Master("/bad_param_checker").getSystemState()
        return node in dict(subs).get(topic, [])


if __name__ == "__main__":
    rospy.init_node("bad_param_checker")
    rostest.rosrun("poi_motion", "bad_param_checker", BadParameter, sys.argv)
