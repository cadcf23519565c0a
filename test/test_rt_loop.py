#!/usr/bin/python3
"""poi_rt_loop, the whole loop in wall-clock real time (issue 13): a short
run scores every die from its lock-free telemetry, loses no sample, says what
the system granted, and refuses bad options by name.  No timing thresholds
(scripts/bench_realtime.py measures those against cyclictest).

usage: test_rt_loop.py POI_RT_LOOP SCENARIO
"""
import json
import subprocess
import sys
import tempfile
import unittest

EXE, SCENARIO = sys.argv[1], sys.argv[2]


def run(*args, timeout=120):
    return subprocess.run([EXE, SCENARIO] + list(args), capture_output=True, text=True, timeout=timeout)


class RtLoop(unittest.TestCase):
    def test_a_run_scores_every_die_from_the_telemetry(self):
        # 2 runs of scenario 1 (2 x 2000 ticks, 0.5 s): 10 dies.
        r = run("--periods", "4000", "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        j = json.loads(r.stdout.strip().splitlines()[-1])
        print("poi_rt_loop:", j)
        self.assertEqual(j["ticks"], 4000)
        self.assertEqual(j["dies"], 10)
        self.assertEqual(j["telemetry_dropped"], 0)
        self.assertLess(j["sse_max_um"], 5.0)  # the controller ran: scenario 1 places its dies to a few um
        self.assertIn(j["fifo"], (True, False))
        if not j["fifo"]:
            self.assertIn("SCHED_FIFO", j["notes"])  # a refusal always says why
        self.assertGreaterEqual(j["misses"], 0)

    def test_the_full_machine_with_its_vision_thread(self):
        # The full machine (ODE table, rendered frames located on a vision
        # thread beside the loop): 3 dies at 1 ms frames, 0.15 s.  Every frame
        # captured is accounted for: it reached the controller, was lost
        # (counted), was not located, or was still on its way at the end.  How
        # many came late depends on the machine's load (the vision thread
        # runs at normal priority): only when none did are the dies held to
        # poi_run's accuracy.
        with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
            f.write("simulation: {machine: full}\ndies: {offsets_um: [20, 15, 10]}\nsensors: {h_vision_ms: 1.0}\n")
            f.flush()
            r = subprocess.run([EXE, f.name, "--json"], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        j = json.loads(r.stdout.strip().splitlines()[-1])
        print("poi_rt_loop, full machine:", j)
        self.assertEqual(j["dies"], 3)
        self.assertEqual(j["frames_captured"], 150)
        self.assertEqual(j["frames_delivered"] + j["frames_lost"] + j["frames_not_located"] +
                         j["frames_in_flight_at_end"], 150)
        self.assertLessEqual(j["frames_late"], j["frames_delivered"])
        self.assertLessEqual(j["frames_in_flight_at_end"], 64)  # at most the vision thread's queue
        if j["frames_late"] == 0:
            self.assertLess(j["sse_max_um"], 1.0)

    def test_bad_options_are_refused_by_name(self):
        for args, what in ((["--priority", "100"], "priority = 100"), (["--periods", "0"], "--periods"),
                           (["--seconds", "-1"], "--seconds"), (["--frobnicate"], "unknown option")):
            r = run(*args)
            self.assertEqual(r.returncode, 2, args)
            self.assertIn(what, r.stderr, args)


if __name__ == "__main__":
    unittest.main(argv=[sys.argv[0]], verbosity=2)
