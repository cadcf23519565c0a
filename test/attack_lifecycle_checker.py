#!/usr/bin/python3
"""rostest checker of the attack catalogue's lifecycle cases
(test/attack_lifecycle.test): node kills, a full disk, an interrupted
recording.  Each case is a launch of its own (roslaunch experiment.launch on
this test's master, in a process group of its own), so that killing a
required node, which ends the launch, ends only that case:

  kill_<node>_<sig>_<mode>   SIGKILL or SIGINT of table_sim, controller,
                             evaluator, recorder (vision: full machine) once
                             the run is going, lock-step or wall-clock (nodes)
  recorder_sigkill_reindex   a SIGKILLed recorder: `rosbag reindex` recovers
                             its bag, which loses at most ~1 s
  disk_full_recording        the bag on a 1 MB tmpfs (root only; skipped with
                             a message otherwise; always unmounted): the
                             recording stops with an error, the run goes on
  disk_full_diagnostic       ... and says so in /diagnostics

Judged per case: no abort (roslaunch reports no node dead but the killed
one, no node left behind), no hang (the launch ends within ~hang_s of the
kill, or the run's end), no runaway (|table| on sim/truth inside the
supervisor's travel window to the end).  ~cases: quick | full | a comma list.
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

import rospy
import rostest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import attack_common as ac  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
SUBPROCESS_TIMEOUT_S = 60
LOCK, WALL = "lockstep", "wallclock"

# id: (node, signal, mode, machine)
KILLS_QUICK = [
    ("controller", signal.SIGKILL, LOCK), ("controller", signal.SIGINT, LOCK),
    ("controller", signal.SIGKILL, WALL), ("controller", signal.SIGINT, WALL),
    ("table_sim", signal.SIGKILL, LOCK), ("table_sim", signal.SIGINT, WALL),
    ("evaluator", signal.SIGKILL, LOCK),
]
KILLS_FULL = KILLS_QUICK + [
    ("table_sim", signal.SIGINT, LOCK), ("table_sim", signal.SIGKILL, WALL),
    ("evaluator", signal.SIGINT, LOCK), ("evaluator", signal.SIGKILL, WALL), ("evaluator", signal.SIGINT, WALL),
    ("recorder", signal.SIGINT, LOCK), ("recorder", signal.SIGKILL, WALL), ("recorder", signal.SIGINT, WALL),
    ("vision", signal.SIGINT, LOCK), ("vision", signal.SIGKILL, WALL), ("vision", signal.SIGINT, WALL),
]
SIGNAME = {signal.SIGKILL: "sigkill", signal.SIGINT: "sigint"}
REQUIRED = ("table_sim", "controller", "evaluator", "recorder")


def case_id(node, sig, mode):
    return "kill_%s_%s_%s" % (node, SIGNAME[sig], mode)


def died_nodes(log_text):
    """Nodes roslaunch reported dead ("[name-N] process has died", "REQUIRED process [name-N] has died!"),
    unless it says they exited cleanly ("process has finished cleanly", exit code 0): the nodelet manager
    ends so at the end of every run, when the simulator shuts it down."""
    died = set()
    for m in re.finditer(r"\[([A-Za-z_]+)-\d+\] (?:process )?has died", log_text):
        after = log_text[m.end():m.end() + 300]
        if "finished cleanly" in after.split("Initiating shutdown")[0] or re.match(r" \[pid \d+, exit code 0,", after):
            continue
        died.add(m.group(1))
    return sorted(died)


class AttackLifecycle(unittest.TestCase):
    def test_lifecycle_attacks(self):
        import_messages()
        cat = ac.Catalogue("attack_lifecycle")
        self.cat = cat
        self.g = ac.LiveGraph()
        self.tmp = tempfile.mkdtemp(prefix="poi_attack_")
        self.hang_s = rospy.get_param("~hang_s", 30.0)
        which = rospy.get_param("~cases", "quick")
        kills = KILLS_FULL if which == "full" else KILLS_QUICK
        wanted = None if which in ("quick", "full") else set(which.split(","))
        if wanted:
            kills = [k for k in KILLS_FULL if case_id(*k) in wanted]
        try:
            for node, sig, mode in kills:
                self.kill_case(node, sig, mode)
            if wanted is None or "recorder_sigkill_reindex" in wanted:
                self.recorder_reindex_case()
            if wanted is None or wanted & {"disk_full_recording", "disk_full_diagnostic"}:
                self.disk_full_case()
        finally:
            cat.write(rospy.get_param("~results_file", ""))
            if cat.failures():
                print("the launches' logs: %s" % self.tmp)  # kept for a failing case
            else:
                shutil.rmtree(self.tmp, ignore_errors=True)
        cat.assert_none_failed(self)

    # -- one launch ----------------------------------------------------------
    def launch(self, name, args, kill=None, sig=None, after_ticks=2400, mount_check=None):
        """Runs experiment.launch with args; once sim/truth has passed after_ticks,
        sends sig to node `kill`.  Returns a dict of what was seen."""
        g = self.g
        with g.lock:
            g.max_abs_x, g.truth_ticks, g.last_truth = 0.0, 0, None
            g.diag.clear()
            g.diag_seq.clear()
        log_path = os.path.join(self.tmp, name + ".log")
        out = {"log": log_path, "rc": None, "hang": False, "killed_pid": None, "left_behind": [], "tick_at_kill": None}
        with open(log_path, "w") as log:
            p = subprocess.Popen(["roslaunch", os.path.join(SRC, "launch", "experiment.launch")] + args, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
            pids = {}
            try:
                started = g.wait(lambda: g.truth_ticks > after_ticks, 60.0)
                out["started"] = started
                for n in ("table_sim", "controller", "evaluator", "recorder", "vision"):
                    pid = node_pid("/" + n, "/attack_lifecycle_checker")
                    if pid:
                        pids[n] = pid
                if kill and started:
                    with g.lock:
                        out["tick_at_kill"] = g.last_truth.tick if g.last_truth else None
                    if kill in pids:
                        out["killed_pid"] = pids[kill]
                        os.kill(pids[kill], sig)  # a node this case's launch started
                t0 = time.time()
                try:
                    out["rc"] = p.wait(timeout=self.hang_s + (30.0 if kill in (None, "vision", "recorder") else 0.0))
                except subprocess.TimeoutExpired:
                    out["hang"] = True
                out["end_s"] = time.time() - t0
            finally:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGINT)  # the launch of this case
                    try:
                        p.wait(timeout=20)
                    except subprocess.TimeoutExpired:
                        os.killpg(p.pid, signal.SIGKILL)
                        p.wait(timeout=10)
            # Nothing of the launch may be left running.
            time.sleep(0.5)
            for n, pid in pids.items():
                try:
                    os.kill(pid, 0)
                    with open("/proc/%d/stat" % pid) as f:
                        if f.read().split()[2] == "Z":
                            continue
                    out["left_behind"].append(n)
                    os.kill(pid, signal.SIGKILL)  # ours: started by this case's launch
                except (OSError, IOError):
                    pass
        with open(log_path) as f:
            out["text"] = f.read()
        with g.lock:
            out["max_abs_x"] = g.max_abs_x
            out["diag"] = {k: dict(v) for k, v in g.diag.items()}
            out["last_tick"] = g.last_truth.tick if g.last_truth else None
        out["died"] = died_nodes(out["text"])
        out["pids"] = pids
        return out

    def judge(self, cid, injected, expected, out, kill=None, extra_ok=True, extra_obs="", pending_fix=""):
        obs, ok = [], extra_ok
        if not out.get("started"):
            ok = False
            obs.append("the run did not start")
        others = [n for n in out["died"] if n != kill]
        if others:
            ok = False
            obs.append("ABORT: %s died too" % ", ".join(others))
        if out["left_behind"]:
            ok = False
            obs.append("left running: %s" % ", ".join(out["left_behind"]))
        if out["hang"]:
            ok = False
            obs.append("HANG: the launch did not end")
        else:
            obs.append("launch ended %.1f s after, rc %s" % (out["end_s"], out["rc"]))
        if kill and out["killed_pid"] is None:
            ok = False
            obs.append("no /%s to kill" % kill)
        obs.append("max|x| %.3g mm" % (out["max_abs_x"] * 1e3))
        if not out["max_abs_x"] < ac.TRAVEL_WINDOW_M:
            ok = False
            obs.append("RUNAWAY")
        if extra_obs:
            obs.append(extra_obs)
        return cat_add(self.cat, cid, injected, expected, "; ".join(obs), ok, pending_fix)

    def args_for(self, mode, machine="synthetic", record=False, bag=None, nodelets=False, scenario=None):
        sc = scenario or os.path.join(HERE, "config", "attack_kill_dies.yaml" if machine == "synthetic"
                                      else "many_dies.yaml")
        a = ["scenario:=" + sc, "machine:=" + machine, "nodelets:=%s" % str(nodelets).lower(),
             "sim_time:=%s" % str(mode == LOCK).lower(), "ack_timeout_s:=0.5",
             "summary_listeners:=1"]  # the run waits for this checker's subscriptions (LiveGraph)
        if mode == LOCK:
            a.append("max_real_time_factor:=1")
        if record:
            a += ["record:=true", "bag:=" + bag]
        return a

    # -- the cases -----------------------------------------------------------
    def kill_case(self, node, sig, mode):
        cid = case_id(node, sig, mode)
        machine = "full" if node == "vision" else "synthetic"
        bag = os.path.join(self.tmp, cid, "run.bag")
        out = self.launch(cid, self.args_for(mode, machine, record=node == "recorder", bag=bag), kill=node, sig=sig)
        if node in REQUIRED:
            expected = "roslaunch ends the run (a required node), nothing else dies or stays, |table| < 0.2 m"
        else:
            expected = "the run goes on without it (encoder-only) to its end, |table| < 0.2 m"
        extra_ok, extra = True, ""
        if node == "vision":
            ctl = out["diag"].get("poi_motion controller", {})
            extra = "controller after the kill: %s" % ("encoder-only" if ctl.get("vision_lost") == "true" else
                                                      "fusing (%s)" % ctl.get("vision_lost", "?"))
            extra_ok = out["rc"] == 0
        self.judge(cid, "%s of /%s once the run is going (%s, nodes)" % (SIGNAME[sig].upper(), node, mode),
                   expected, out, kill=node, extra_ok=extra_ok, extra_obs=extra)

    def recorder_reindex_case(self):
        cid = "recorder_sigkill_reindex"
        bag = os.path.join(self.tmp, cid, "run.bag")
        out = self.launch(cid, self.args_for(LOCK, record=True, bag=bag), kill="recorder", sig=signal.SIGKILL,
                          after_ticks=8000)
        obs, ok = "", False
        try:
            r = subprocess.run(["rosbag", "reindex", bag], capture_output=True, text=True, timeout=120)
            info = subprocess.run(["rosbag", "info", "--yaml", "--key=end", bag], capture_output=True, text=True,
                                  timeout=60)
            import rosbag
            last_tick = -1
            n = 0
            with rosbag.Bag(bag) as b:
                for _, m, _ in b.read_messages(topics=["/sim/truth"]):
                    last_tick = max(last_tick, m.tick)
                    n += 1
            lost_s = (out["tick_at_kill"] - last_tick) * 125e-6 if out["tick_at_kill"] is not None else float("nan")
            ok = r.returncode == 0 and n > 0 and lost_s <= 1.0
            obs = "reindex rc %d, rosbag info end %s s; %d truths recovered, the last at tick %d; tick at the kill " \
                  "%s: %.3f s lost" % (r.returncode, info.stdout.strip(), n, last_tick, out["tick_at_kill"], lost_s)
        except Exception as e:  # noqa: BLE001 (the case's outcome, said in its row)
            obs = "recovery failed: %s" % e
        self.judge(cid, "SIGKILL of /recorder mid-run (lock-step), then rosbag reindex + rosbag info",
                   "the bag is recovered and loses at most ~the last second", out, kill="recorder", extra_ok=ok,
                   extra_obs=obs)

    def disk_full_case(self):
        injected = "the bag on a 1 MB tmpfs (mount -t tmpfs -o size=1m), record:=true, nodelets, lock-step"
        if os.geteuid() != 0:
            for cid in ("disk_full_recording", "disk_full_diagnostic"):
                cat_add(self.cat, cid, injected, "-", "SKIPPED: not root (mount needs root)", True)
            return
        mnt = os.path.join(self.tmp, "full")
        os.makedirs(mnt)
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", mnt], check=True, timeout=30)
        try:
            out = self.launch("disk_full", self.args_for(LOCK, record=True, bag=os.path.join(mnt, "run", "run.bag"),
                                                         nodelets=True), after_ticks=800)
            text = out["text"]
            stopped = "the recording stops here" in text
            df = subprocess.run(["df", "-k", mnt], capture_output=True, text=True, timeout=30).stdout.split("\n")[1]
            self.judge("disk_full_recording", injected,
                       "the recording stops with an error, the run and the manager go on to the end (rc 0)", out,
                       extra_ok=stopped and out["rc"] == 0 and "scored" in text,
                       pending_fix="bag_recorder_ros.cpp BagRecorderRos::close_bag / ~BagRecorderRos: after "
                                   "bag_.close() threw on the full disk, the rosbag::Bag member's destructor closes "
                                   "again and throws out of a destructor: 'terminate called after throwing an "
                                   "instance of rosbag::BagIOException, what(): Error writing to file: writing 4 "
                                   "bytes, wrote 2 bytes'; the nodelet manager aborts (exit -6) when the recorder "
                                   "is unloaded at the end of the run" if "terminate called" in text else "",
                       extra_obs="recorder error logged: %s; run scored: %s; tmpfs: %s" % (
                           stopped, "scored" in text, " ".join(df.split()[1:5])))
            rec = [(n, v) for n, v in out["diag"].items() if "recorder" in n]
            errs = sum(ac.counter_sum(v, [k for k in v if "error" in k or "fail" in k]) for _, v in rec)
            cat_add(self.cat, "disk_full_diagnostic", injected,
                    "the recorder's write error in /diagnostics (a status of the recorder, its error counter >= 1)",
                    "recorder statuses in /diagnostics: %s; error counters %d" % ([n for n, _ in rec] or "none", errs),
                    errs >= 1,
                    "bag_recorder_ros.cpp BagRecorderRos: write_errors_ and failed_ are kept but never published; "
                    "the recorder has no /diagnostics (only ROS_ERROR in the log)")
        finally:
            r = subprocess.run(["umount", mnt], capture_output=True, timeout=30)
            if r.returncode != 0:
                subprocess.run(["umount", "-l", mnt], capture_output=True, timeout=30)


def cat_add(cat, cid, injected, expected, observed, ok, pending_fix=""):
    return cat.add(cid, injected, expected, observed, ok, pending_fix)


if __name__ == "__main__":
    rospy.init_node("attack_lifecycle_checker")
    rostest.rosrun("poi_motion", "attack_lifecycle_checker", AttackLifecycle, sys.argv)
