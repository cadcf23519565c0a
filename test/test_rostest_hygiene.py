#!/usr/bin/python3
"""Every rostest (test/*.test) bounds its checker with a time-limit, and every
subprocess a checker (test/*_checker.py) starts is bounded too: subprocess.run and
friends with timeout=, a Popen by a wait() or communicate() with timeout= on
the same name (or handed to a helper that has one).  A checker that hangs
fails by its time-limit instead of holding CI until someone notices.

usage: test_rostest_hygiene.py TEST_DIR
"""
import ast
import glob
import os
import sys
import unittest
import xml.etree.ElementTree as ET

TEST_DIR = sys.argv[1]
BOUNDED_CALLS = {"run", "call", "check_call", "check_output"}


def target_name(node):
    """'p' for p, 'self.restarted' for self.restarted."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = target_name(node.value)
        return base + "." + node.attr if base else None
    return None


def has_timeout(call):
    return any(k.arg == "timeout" for k in call.keywords)


def is_subprocess(call, names):
    f = call.func
    return isinstance(f, ast.Attribute) and f.attr in names and isinstance(f.value, ast.Name) and \
        f.value.id == "subprocess"


class Hygiene(unittest.TestCase):
    def test_every_rostest_has_a_time_limit(self):
        files = sorted(glob.glob(os.path.join(TEST_DIR, "*.test")))
        self.assertGreater(len(files), 0)
        for path in files:
            tests = ET.parse(path).getroot().iter("test")
            for t in tests:
                limit = t.get("time-limit")
                self.assertIsNotNone(limit, "%s: <test %s> has no time-limit" % (path, t.get("test-name")))
                self.assertGreater(float(limit), 0.0, path)
                # Its own waits end first, so it fails with a message, not a kill.
                for p in t.iter("param"):
                    if p.get("name") == "timeout_s":
                        self.assertLess(float(p.get("value")), float(limit), path)

    def test_every_subprocess_of_a_checker_has_a_timeout(self):
        # The checkers the rostests run (and the helpers they import, all *_checker.py).
        files = sorted(glob.glob(os.path.join(TEST_DIR, "*_checker.py")))
        for path in glob.glob(os.path.join(TEST_DIR, "*.test")):
            for t in ET.parse(path).getroot().iter("test"):
                if os.path.isfile(os.path.join(TEST_DIR, t.get("type") + ".cpp")):
                    continue  # a gtest (add_rostest_gtest): no subprocesses, bounded by its time-limit
                self.assertIn(os.path.join(TEST_DIR, t.get("type")), files, path)
        checked = 0
        for path in files:
            with open(path) as f:
                tree = ast.parse(f.read(), path)
            popens, bounded = [], set()
            # Helpers that bound a process handed to them (def stop(p): p.communicate(timeout=...)).
            helpers = set()
            for fn in ast.walk(tree):
                if isinstance(fn, ast.FunctionDef) and fn.args.args:
                    arg = fn.args.args[0].arg
                    for c in ast.walk(fn):
                        if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute) and \
                                c.func.attr in ("wait", "communicate") and target_name(c.func.value) == arg and \
                                has_timeout(c):
                            helpers.add(fn.name)
            for node in ast.walk(tree):
                if isinstance(node, ast.Call):
                    if is_subprocess(node, BOUNDED_CALLS):
                        checked += 1
                        self.assertTrue(has_timeout(node), "%s:%d: subprocess.%s without timeout=" % (
                            path, node.lineno, node.func.attr))
                    elif isinstance(node.func, ast.Attribute) and node.func.attr in ("wait", "communicate") and \
                            has_timeout(node):
                        bounded.add(target_name(node.func.value))
                    elif isinstance(node.func, ast.Name) and node.func.id in helpers and node.args:
                        bounded.add(target_name(node.args[0]))
                if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and \
                        is_subprocess(node.value, {"Popen"}):
                    popens.append((target_name(node.targets[0]), node.lineno))
            for name, line in popens:
                checked += 1
                self.assertIn(name, bounded, "%s:%d: Popen %s is never waited for with a timeout" % (
                    path, line, name))
        self.assertGreater(checked, 0)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
