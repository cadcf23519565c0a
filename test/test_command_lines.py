#!/usr/bin/python3
"""Honest command lines (issue 16): every executable reads its numbers whole
("5abc", "2.9" and "1e308" for a count or a seed are refused with exit code 2
and a message naming the option, the text and the accepted range, not read as
5, 2 and 1), answers --help with its usage on stdout and exit code 0, and
refuses an unknown option with exit code 2.

Run from another directory with no scenario argument, the apps take the
installed scenario (when the package is installed: SHARE_DIR).

usage: test_command_lines.py BIN_DIR CONFIG [SHARE_DIR]
"""
import os
import subprocess
import sys
import unittest

BIN = sys.argv[1] if len(sys.argv) > 1 else "."
CONFIG = sys.argv[2] if len(sys.argv) > 2 else "config/scenario1_hv1.yaml"
SHARE = sys.argv[3] if len(sys.argv) > 3 else ""
TIMEOUT_S = 60


def run(*args, cwd=None):
    p = subprocess.run([os.path.join(os.path.abspath(BIN), args[0])] + list(args[1:]), stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True, timeout=TIMEOUT_S, cwd=cwd)
    return p.returncode, p.stdout, p.stderr


class CommandLines(unittest.TestCase):
    def refused(self, rc_out_err, option, text, rng):
        rc, out, err = rc_out_err
        self.assertEqual(rc, 2, (out, err))
        self.assertIn("%s = '%s'" % (option, text), err)
        self.assertIn(rng, err)

    def test_counts_and_seeds_are_read_whole(self):
        cases = [
            (("poi_run", CONFIG, "--seeds", "5abc"), "--seeds", "5abc", "[0, 1000000]"),
            (("poi_run", CONFIG, "--seeds", "2.9"), "--seeds", "2.9", "[0, 1000000]"),
            (("poi_run", CONFIG, "--seeds", ""), "--seeds", "", "[0, 1000000]"),
            (("poi_run", CONFIG, "--seed", "1e308"), "--seed", "1e308", "whole number"),
            (("poi_run", CONFIG, "--seed", "-1"), "--seed", "-1", "whole number"),
            (("poi_run", CONFIG, "--seed", "99999999999999999999"), "--seed", "99999999999999999999", "whole number"),
            (("poi_camera_study", CONFIG, "--seeds", "3x"), "--seeds", "3x", "[1, 1000000]"),
            (("poi_slip_study", CONFIG, "--seeds", "10.5"), "--seeds", "10.5", "[1, 1000000]"),
            (("poi_slip_study", CONFIG, "--outliers", "0.05abc"), "--outliers", "0.05abc", "must be a number"),
            (("poi_slip_study", CONFIG, "--slip-um", "nan"), "--slip-um", "nan", "must be a number"),
            (("poi_rt_loop", CONFIG, "--periods", "1e5"), "--periods", "1e5", "[1, 100000000]"),
            (("poi_rt_loop", CONFIG, "--seconds", "inf"), "--seconds", "inf", "must be a number"),
            (("poi_learn", "--trials", "8x"), "--trials", "8x", "[1, 10000]"),
            (("poi_learn", "--seed", "1.5"), "--seed", "1.5", "whole number"),
        ]
        for args, option, text, rng in cases:
            with self.subTest(args=args):
                self.refused(run(*args), option, text, rng)

    def test_help_is_an_answer(self):
        for exe in ("poi_run", "poi_learn", "poi_replay", "poi_camera_study", "poi_slip_study", "poi_rt_loop"):
            with self.subTest(exe=exe):
                rc, out, err = run(exe, "--help")
                self.assertEqual(rc, 0, (out, err))
                self.assertIn("usage: " + exe, out + err)

    def test_unknown_options_are_refused(self):
        for args in (("poi_run", CONFIG, "--sede", "3"), ("poi_learn", "--trails", "3"),
                     ("poi_replay", "--bgs", "x.bag"), ("poi_camera_study", CONFIG, "--seed", "3")):
            with self.subTest(args=args):
                rc, out, err = run(*args)
                self.assertEqual(rc, 2, (out, err))
                self.assertTrue("unknown option" in err or "usage" in err, err)

    def test_the_default_scenario_from_anywhere(self):
        installed = os.path.join(SHARE, "config", "scenario1_hv1.yaml")
        if not SHARE or not os.path.exists(installed):
            self.skipTest("the package is not installed (%s)" % installed)
        rc, out, err = run("poi_run", "--seeds", "0", cwd="/")
        self.assertEqual(rc, 0, err)
        self.assertIn(installed, out)

    def test_an_empty_or_twice_keyed_file_is_refused(self):
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            empty = os.path.join(d, "empty.yaml")
            with open(empty, "w") as f:
                f.write("# nothing\n")
            rc, out, err = run("poi_run", empty)
            self.assertEqual(rc, 2, (out, err))
            self.assertIn(empty + ": empty", err)
            twice = os.path.join(d, "twice.yaml")
            with open(twice, "w") as f:
                f.write("seed: 1\nsensors: {h_vision_ms: 1}\nsensors: {h_vision_ms: 8}\n")
            rc, out, err = run("poi_run", twice)
            self.assertEqual(rc, 2, (out, err))
            self.assertIn("sensors: given twice", err)

    def test_the_camera_profile_is_named_or_refused(self):
        rc, out, err = run("poi_run", CONFIG, "--machine", "full", "--camera", "real")
        self.assertEqual(rc, 2, (out, err))
        self.assertIn("--camera = 'real': must be 'ideal' or 'faithful'", err)
        rc, out, err = run("poi_run", CONFIG, "--machine", "full", "--print-model")
        self.assertEqual(rc, 0, err)
        for camera, says in (("ideal", "ideal camera, the filter takes it as white"),
                             ("faithful", "error-prone camera, the filter takes it as modelled")):
            with self.subTest(camera=camera):
                rc, out, err = run("poi_run", CONFIG, "--camera", camera, "--seeds", "0")
                self.assertEqual(rc, 0, err)
                self.assertIn(says, out)

    def test_a_number_read_whole_still_runs(self):
        rc, out, err = run("poi_run", CONFIG, "--seeds", "2", "--seed", "7", "--json")
        self.assertEqual(rc, 0, err)
        self.assertIn('"seed":7', out.replace(" ", ""))


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
