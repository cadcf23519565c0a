#!/usr/bin/python3
"""scripts/run_launch.py, against a fake roslaunch on PATH: the exit status
says whether the run worked (roslaunch's own does not).

usage: test_run_launch.py   (prints "N passed, M failed" last)
"""
import os
import stat
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

RUN_LAUNCH = os.path.join(HERE, "..", "scripts", "run_launch.py")


class RunLaunch(unittest.TestCase):
    def launch(self, body, *args):
        """run_launch.py with `body` as the fake roslaunch's shell script."""
        with tempfile.TemporaryDirectory() as tmp:
            fake = os.path.join(tmp, "roslaunch")
            with open(fake, "w") as f:
                f.write("#!/bin/sh\n" + body + "\n")
            os.chmod(fake, os.stat(fake).st_mode | stat.S_IEXEC)
            env = dict(os.environ, PATH=tmp + ":/usr/bin:/bin")
            p = timed_run.run(["/usr/bin/python3", RUN_LAUNCH] + [a.replace("TMP", tmp) for a in args] +
                              ["--", "poi_motion", "x.launch"], timeout=60, check=False, env=env,
                              capture_output=True, text=True)
            return p.returncode, p.stdout, p.stderr

    def test_a_clean_run_passes_and_its_output_is_kept(self):
        rc, out, err = self.launch('echo "[poi_manager-2] has died!"; echo "process has finished cleanly"')
        self.assertEqual(rc, 0, err)
        self.assertIn("finished cleanly", out)

    def test_a_crashed_node_fails(self):
        rc, _, err = self.launch('echo "REQUIRED process [poi_manager-2] has died!"; '
                                 'echo "process has died [pid 4242, exit code -6, cmd /usr/lib/nodelet/nodelet manager]."')
        self.assertEqual(rc, 1)
        self.assertIn("exit code -6 (pid 4242)", err)

    def test_a_run_stopped_short_fails(self):
        rc, _, err = self.launch('echo "evaluator: the run ended after 3 scored dies, before the job\'s last"')
        self.assertEqual(rc, 1)
        self.assertIn("before the job's last die", err)

    def test_a_missing_report_fails(self):
        rc, _, err = self.launch("true", "--expect", "TMP/table.txt")
        self.assertEqual(rc, 1)
        self.assertIn("expected output missing or empty", err)
        rc, _, err = self.launch("echo x > $(dirname $0)/table.txt", "--expect", "TMP/table.txt")
        self.assertEqual(rc, 0, err)

    def test_roslaunch_failing_fails(self):
        rc, _, err = self.launch("exit 3")
        self.assertEqual(rc, 1)
        self.assertIn("status 3", err)

    def test_a_hung_launch_is_stopped(self):
        rc, _, err = self.launch("sleep 30", "--timeout", "0.5")
        self.assertEqual(rc, 1)
        self.assertIn("longer than 0.5 s", err)

    def test_the_log_goes_to_its_file(self):
        with tempfile.TemporaryDirectory() as d:
            log = os.path.join(d, "launch.log")
            rc, out, _ = self.launch('echo hello', "--log", log)
            self.assertEqual(rc, 0)
            self.assertEqual(out, "")
            with open(log) as f:
                self.assertEqual(f.read(), "hello\n")


if __name__ == "__main__":
    sys.exit(summary_main.run_suite(unittest.defaultTestLoader.loadTestsFromModule(sys.modules[__name__])))
