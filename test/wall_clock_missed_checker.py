#!/usr/bin/python3
"""rostest checker of the wall-clock mode's missing commands.

README: in sim_time:=false the simulator ticks on an 8 kHz steady timer with
the latest command it has; a missing one is counted and the previous force
held, for at most the drive's watchdog (~command_timeout_ticks, 8): after
that 0 N.  The checker stops the controller process (SIGSTOP) for a while after
die 1 and lets it go on (SIGCONT); the recorded bag has, per tick, the force
the simulator applied and the command it came from (applied_force) beside
every command the controller sent (command).  Asserted:
- every tick's force is that of the command it names: its own when on time,
  else the latest one received (0 N before the first), so across a stretch
  without a new command the previous force is held;
- the ticks without their own command are the simulator's count, tick by
  tick (applied_force.missed_commands) and in /diagnostics at each die's end;
- ticks were missed, and some stretch of several ticks was held on one
  command (the pause makes sure of it).  Where the pause's stretch lies and
  how long it is is not asserted: on this shared machine the simulator's own
  timer falls behind by tens of ms (measured: holds of up to 273 ticks away
  from the pause, and 99.8 % of ticks run on the previous tick's command
  with nodes), so only the counts and forces are exact.
"""
import os
import signal
import sys
import threading
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import live_wait  # noqa: E402

# The controller is stopped for less than a die (50 ms), long enough for a few
# hundred 125 us ticks to go by without a command.
PAUSE_S = 0.04


class WallClockMissed(unittest.TestCase):
    def test_missing_commands_are_counted_and_the_force_held(self):
        TrialSummary = import_messages()
        from std_msgs.msg import UInt64
        lock = threading.Lock()
        rows, diags = [], []
        # (the launch's summary_listeners: the simulator starts once this listens)
        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: rows.append(m), queue_size=100)

        def on_diag(arr):
            for st in arr.status:
                if st.name == "poi_motion table_sim":
                    with lock:
                        diags.append((st.level, st.message, {kv.key: kv.value for kv in st.values}))
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=1000)
        timeout = rospy.get_param("~timeout_s", 100.0)

        wait_for = live_wait.Waiter(self, lock, timeout).wait_for

        # The table simulator's diagnostics at the end of die 1: the run is on.
        wait_for("die 1's simulator diagnostics", lambda: diags)
        pid = node_pid("/controller", "/wall_clock_missed_checker")
        self.assertIsNotNone(pid, "no /controller node")
        os.kill(pid, signal.SIGSTOP)  # the node this test's launch started
        try:
            time.sleep(PAUSE_S)
        finally:
            os.kill(pid, signal.SIGCONT)
        # The machine's last tick (not the evaluator's last die: how well the
        # stalled, unsupervised loop places dies is not this test's business).
        wait_for("the simulator's last tick",
                 lambda: diags and diags[-1][2]["ticks done"] == diags[-1][2]["ticks total"])
        closed = rospy.wait_for_message("/recorder/closed", UInt64, timeout=60).data
        self.assertGreater(closed, 0)

        import rosbag
        applied, commands, repeats = {}, {}, 0
        with rosbag.Bag(rospy.get_param("~bag")) as bag:
            for topic, m, _ in bag.read_messages(topics=["/applied_force", "/command"]):
                d = applied if topic == "/applied_force" else commands
                if topic == "/command" and m.tick in d:
                    # The answer to a sample the machine sent again (it holds its
                    # first tick until answered): the same command once more.
                    self.assertEqual((m.force_n, m.camera_roi_m), (d[m.tick].force_n, d[m.tick].camera_roi_m),
                                     "/command: two different commands for tick %d" % m.tick)
                    repeats += 1
                    continue
                self.assertNotIn(m.tick, d, "%s: two messages for tick %d" % (topic, m.tick))
                d[m.tick] = m
        with lock:
            diags = list(diags)
        last = diags[-1][2]
        n = int(last["ticks total"])
        self.assertEqual(int(last["ticks done"]), n)
        self.assertEqual(sorted(applied), list(range(n)), "applied_force: not one message per tick")

        # The drive's watchdog: a command older than this many ticks is not applied.
        timeout_ticks = int(rospy.get_param("/table_sim/command_timeout_ticks", 8))
        missed, held_run, runs, checked, watchdog = 0, 0, [], 0, 0
        watchdog_at = {}
        for k in range(n):
            a = applied[k]
            on_time = a.have_command and a.command_tick == k
            if not on_time:
                missed += 1
            self.assertEqual(a.missed_commands, missed, "tick %d: the simulator's count" % k)
            if a.have_command and k - a.command_tick > timeout_ticks:
                # Too old: the watchdog applies 0 N, whatever the last command said.
                self.assertEqual(a.force_n, 0.0, "tick %d: command %d is %d ticks old: the watchdog's 0 N" % (
                    k, a.command_tick, k - a.command_tick))
                watchdog += 1
                watchdog_at[k] = watchdog
                if held_run:
                    runs.append((k - held_run, held_run))
                held_run = 0
                continue
            watchdog_at[k] = watchdog
            if a.have_command:
                self.assertLessEqual(a.command_tick, k, "tick %d: a command from the future" % k)
                # A command the simulator got may be missing from the bag: at 8 kHz
                # a publisher drops the oldest message for a subscriber whose
                # queue (100) is full, per subscriber, and wall-clock mode does
                # not wait for the recorder.  Those ticks are counted, not checked.
                if a.command_tick in commands:
                    self.assertEqual(a.force_n, commands[a.command_tick].force_n,
                                     "tick %d: the force of command %d" % (k, a.command_tick))
                    checked += 1
            else:
                self.assertEqual(a.force_n, 0.0, "tick %d: no command yet" % k)
            # The previous force held: no new command, the same force.
            prev = applied[k - 1] if k > 0 else None
            if prev and not on_time and a.have_command and prev.have_command and a.command_tick == prev.command_tick:
                self.assertEqual(a.force_n, prev.force_n, "tick %d: the previous force held" % k)
                held_run += 1
            else:
                if held_run:
                    runs.append((k - held_run, held_run))
                held_run = 0
        if held_run:
            runs.append((n - held_run, held_run))

        # /diagnostics: at the end of each die, the count up to that die's last tick.
        for level, message, values in diags:
            done = int(values["ticks done"])
            count = int(values["missed commands"])
            self.assertEqual(count, applied[done - 1].missed_commands, "diagnostics after %d ticks" % done)
            self.assertEqual(int(values["watchdog ticks"]), watchdog_at[done - 1], "diagnostics after %d ticks" % done)
            self.assertEqual(values["mode"], "wall clock")
            if count:
                self.assertEqual(level, DiagnosticStatus.WARN)
                self.assertIn("%d commands missed (the previous force held)" % count, message)
        self.assertEqual(int(last["missed commands"]), missed)

        start, longest = max(runs, key=lambda r: r[1]) if runs else (0, 0)
        print("%d ticks, %d without their own command (diagnostics: %s); %d commands recorded, %d ticks' force "
              "checked against theirs; longest hold %d ticks from tick %d (controller stopped %.0f ms = %d ticks "
              "after die 1)" % (n, missed, last["missed commands"], len(commands), checked, longest, start,
                                PAUSE_S * 1e3, round(PAUSE_S / 125e-6)))
        self.assertGreater(checked, 0)
        # The pause (40 ms = 320 ticks) outlasts the watchdog: those ticks ran at 0 N.
        print("watchdog (%d ticks): %d ticks at 0 N; %d commands sent again for a repeated sample" % (
            timeout_ticks, watchdog, repeats))
        self.assertGreater(watchdog, 0)
        self.assertLessEqual(longest, timeout_ticks)
        self.assertGreater(missed, 0)
        self.assertGreater(longest, 1, "no stretch of ticks held on one command")


if __name__ == "__main__":
    rospy.init_node("wall_clock_missed_checker")
    rostest.rosrun("poi_motion", "wall_clock_missed_checker", WallClockMissed, sys.argv)
