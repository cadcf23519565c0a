"""The attack catalogue's shared parts (test/attack_*_checker.py,
scripts/attack_catalogue.py): a live view of the graph (the /diagnostics
counters of every component, the table's truth, the supervisor), and the
catalogue of cases with their outcome, written as JSON for the script.

A case is one attack: what is injected, what must follow, what was seen.
Every case must end without an abort (no node dies but the one killed),
without a hang (the run ends, or the stop is seen within the time limit),
without a runaway (|table| stays inside the supervisor's travel window, read
on sim/truth) and with every refused input counted in /diagnostics.
"""
import json
import os
import threading
import time

import rospy
from diagnostic_msgs.msg import DiagnosticArray

# The supervisor's default travel window (control/supervisor.hpp): +-0.2 m.
TRAVEL_WINDOW_M = 0.2


def counter_sum(values, keys):
    """Sum of the integer counters `keys` of one status's values (a missing key: 0)."""
    total = 0
    for k in keys:
        try:
            total += int(float(values.get(k, 0)))
        except ValueError:
            pass
    return total


class Catalogue:
    """The cases of one checker, in order; JSON to ~results_file."""

    def __init__(self, suite):
        self.suite, self.cases = suite, []

    def add(self, case_id, injected, expected, observed, passed, pending_fix=""):
        row = {"suite": self.suite, "id": case_id, "injected": injected, "expected": expected,
               "observed": observed, "result": "PASS" if passed else "FAIL"}
        if pending_fix and not passed:
            row["defect"] = pending_fix
        self.cases.append(row)
        print("[%s] %-28s %s | %s" % (row["result"], case_id, injected, observed))
        return passed

    def write(self, path):
        if not path:
            return
        folder = os.path.dirname(path)
        if folder:
            os.makedirs(folder, exist_ok=True)
        with open(path, "w") as f:
            json.dump(self.cases, f, indent=1)

    def failures(self):
        return [c for c in self.cases if c["result"] != "PASS"]

    def assert_none_failed(self, test):
        fails = self.failures()
        test.assertEqual(fails, [], "failing cases:\n" + "\n".join("%s: %s" % (c["id"], c["observed"]) for c in fails))

    def finish(self, test, path):
        """Writes the cases to path (the checker's ~results_file) and fails the test on any FAIL."""
        self.write(path)
        self.assert_none_failed(test)


def dead_nodes(pids):
    """The names in {name: pid} whose process is gone."""
    dead = []
    for name, pid in pids.items():
        try:
            os.kill(pid, 0)  # a node this checker's launch started
        except OSError:
            dead.append(name)
    return dead


def judge_table_and_nodes(obs, max_abs_m, dead, label="max|x|"):
    """Appends the largest |table| and the nodes' fate to obs; False on a runaway
    (outside the supervisor's travel window) or a dead node."""
    ok = True
    obs.append("%s %.3g mm" % (label, max_abs_m * 1e3))
    if not max_abs_m < TRAVEL_WINDOW_M:
        ok = False
        obs.append("RUNAWAY")
    if dead:
        ok = False
        obs.append("ABORT: %s died" % ", ".join(dead))
    else:
        obs.append("nodes alive")
    return ok


class LiveGraph:
    """Subscriptions to what every case is judged by."""

    def __init__(self, with_truth=True):
        self.lock = threading.Lock()
        self.diag = {}        # status name -> {key: value}
        self.diag_seq = {}    # status name -> arrays received with it
        self.diag_level = {}  # status name -> (level, message)
        self.max_abs_x = 0.0
        self.truth_ticks = 0
        self.last_truth = None
        self.sup = []
        self.done = None
        rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diag, queue_size=1000)
        if with_truth:
            from poi_motion.msg import SimTruth, TrialSummary
            rospy.Subscriber("/sim/truth", SimTruth, self._on_truth, queue_size=100000)
            # A listener of the summaries: a launch with summary_listeners:=1
            # holds its first tick until we are connected (a wall-clock run of
            # 2 s could otherwise be over before our subscriptions were).
            rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: None, queue_size=100)

    def _on_diag(self, arr):
        with self.lock:
            for st in arr.status:
                self.diag[st.name] = {kv.key: kv.value for kv in st.values}
                self.diag_seq[st.name] = self.diag_seq.get(st.name, 0) + 1
                self.diag_level[st.name] = (st.level, st.message)

    def _on_truth(self, m):
        with self.lock:
            x = m.table_position_m
            # NaN counts as a runaway too.
            if not (abs(x) <= self.max_abs_x):
                self.max_abs_x = abs(x) if x == x else float("inf")
            self.truth_ticks += 1
            self.last_truth = m

    def on_supervisor(self, m):
        with self.lock:
            self.sup.append(m)

    def snapshot(self, name):
        with self.lock:
            return dict(self.diag.get(name, {})), self.diag_seq.get(name, 0)

    def wait_diag(self, names, n=2, timeout_s=20.0):
        """Until each status in `names` has been published n more times (False: timed out)."""
        with self.lock:
            start = {nm: self.diag_seq.get(nm, 0) for nm in names}
        t0 = time.time()
        while time.time() - t0 < timeout_s and not rospy.is_shutdown():
            with self.lock:
                if all(self.diag_seq.get(nm, 0) >= start[nm] + n for nm in names):
                    return True
            time.sleep(0.01)
        return False

    def wait(self, cond, timeout_s):
        t0 = time.time()
        while time.time() - t0 < timeout_s and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return True
            time.sleep(0.005)
        return False


def deltas(before, after, keys):
    """{key: after - before} of the integer counters `keys` (only the non-zero ones)."""
    out = {}
    for k in keys:
        d = counter_sum(after, [k]) - counter_sum(before, [k])
        if d:
            out[k] = d
    return out


def fmt_deltas(d):
    return ", ".join("%s +%d" % kv for kv in sorted(d.items())) if d else "no counter moved"
