#!/usr/bin/python3
"""rostest checker of the attack catalogue's learning cases (test/attack_learning.test:
lock-step learning on the flexible machine, separate node processes, 6 trials).

A hostile peer publishes into the live learning loop, one case after the
other, bad values of every field of the trial controller's inputs
(EncoderSample, AccelerometerSample, FeedforwardParams) and of the RBF-ILC
node's (TrialData): non-finite and out-of-range values, sequence numbers
backwards and forwards, 2^63 and 2^64-1, wrong lengths, a forged trial whose
update leaves the force bound, an update that never comes, a flood of 1000
feedforwards.  A forged sample that must come before the genuine one is sent
while the simulator is held (SIGSTOP); forged feedforwards that must reach the
controller while it waits between trials are sent while the RBF-ILC node is
held.  Each case is judged on the next /diagnostics of the component that got
the input:

- counted: its rejection counters moved by at least the number of messages refused;
- the check was reached: the counter of that very check moved;
- theta kept: the controller's theta (its /diagnostics) is unchanged by a refused feedforward;
- no runaway: |encoder| and |true tip| (sim/trial_truth) inside +-0.2 m;
- no abort: every node process is alive.
At the end: the run ends (sim/evaluation_done: every trial scored, no hang),
every node is still registered, and a clean trial after the attacks was
learned from.  Each case's row goes to ~results_file (JSON) for
scripts/attack_catalogue.py.
"""
import copy
import math
import os
import signal
import sys
import threading
import time
import unittest

import rospy
import rostest
from std_msgs.msg import UInt64

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import attack_common as ac  # noqa: E402

TC, ILC = "poi_motion trial_controller", "poi_motion rbf_ilc"
NODES = ("/wirebonder_sim", "/trial_controller", "/rbf_ilc", "/learning_evaluator")
U63, U64MAX, U32MAX = 2 ** 63, 2 ** 64 - 1, 2 ** 32 - 1
NAN, INF = float("nan"), float("inf")
ENC_KEYS = ["encoder samples rejected", "encoder stale", "encoder jumps"]
ACC_KEYS = ["accelerometer samples rejected", "accelerometer outside the trial", "accelerometer duplicates"]
FF_KEYS = ["feedforwards refused", "feedforwards ignored"]
ILC_KEYS = ["trial data refused", "updates refused", "update errors"]


class AttackLearning(unittest.TestCase):
    def test_learning_attacks(self):
        import_messages()
        from poi_motion.msg import (AccelerometerSample, EncoderSample, FeedforwardParams, LearningTask,
                                    SimTrialTruth, TrialData)
        cat = ac.Catalogue("attack_learning")
        results_file = rospy.get_param("~results_file", "")
        timeout_s = rospy.get_param("~timeout_s", 150.0)
        trials = int(rospy.get_param("~trials", 6))
        only = [c for c in rospy.get_param("~only", "").split(",") if c]
        t_start = time.time()
        g = ac.LiveGraph(with_truth=False)
        lock = threading.Lock()
        st = {"enc": None, "acc": None, "task": None, "data": {}, "done": None, "ff": [], "max_y": 0.0,
              "max_z": 0.0}

        def genuine(m, node):
            return m._connection_header.get("callerid") == node

        def runaway(x):
            return not (abs(x) < ac.TRAVEL_WINDOW_M)

        def on_enc(m):
            if genuine(m, "/wirebonder_sim"):
                with lock:
                    st["enc"] = m
                    if runaway(m.position_m) or abs(m.position_m) > st["max_y"]:
                        st["max_y"] = abs(m.position_m) if m.position_m == m.position_m else INF

        def on_acc(m):
            if genuine(m, "/wirebonder_sim"):
                with lock:
                    st["acc"] = m

        def on_truth(m):
            with lock:
                for z in m.z_true_m:
                    if runaway(z) or abs(z) > st["max_z"]:
                        st["max_z"] = abs(z) if z == z else INF

        def on_data(m):
            if genuine(m, "/trial_controller"):
                with lock:
                    st["data"][m.trial] = m

        def on_ff(m):
            if genuine(m, "/rbf_ilc"):
                with lock:
                    st["ff"].append(m)

        def on_task(m):
            with lock:
                st["task"] = m

        rospy.Subscriber("/encoder", EncoderSample, on_enc, queue_size=1)
        rospy.Subscriber("/accelerometer", AccelerometerSample, on_acc, queue_size=1)
        rospy.Subscriber("/sim/trial_truth", SimTrialTruth, on_truth, queue_size=100)
        rospy.Subscriber("/trial/data", TrialData, on_data, queue_size=100)
        rospy.Subscriber("/feedforward", FeedforwardParams, on_ff, queue_size=10000)
        rospy.Subscriber("/controller/trial", LearningTask, on_task, queue_size=10)
        rospy.Subscriber("/sim/evaluation_done", UInt64, lambda m: st.__setitem__("done", m.data), queue_size=1)

        def wait(cond, timeout=10.0):
            t0 = time.time()
            while time.time() - t0 < timeout and not rospy.is_shutdown():
                with lock:
                    if cond():
                        return True
                time.sleep(0.002)
            return False

        self.assertTrue(wait(lambda: st["enc"] is not None and st["task"] is not None, 60.0), "the run did not start")
        pids = {n: node_pid(n, "/attack_learning_checker") for n in NODES}
        self.assertTrue(all(pids.values()), "nodes missing: %s" % pids)
        self.assertTrue(g.wait(lambda: TC in g.diag and ILC in g.diag, 10.0), "no /diagnostics of %s, %s" % (TC, ILC))
        enc_pub = rospy.Publisher("/encoder", EncoderSample, queue_size=10000)
        acc_pub = rospy.Publisher("/accelerometer", AccelerometerSample, queue_size=10000)
        ff_pub = rospy.Publisher("/feedforward", FeedforwardParams, queue_size=10000)
        data_pub = rospy.Publisher("/trial/data", TrialData, queue_size=100)
        time.sleep(0.5)  # the publishers connected

        held = set()

        def stop(node):
            if node not in held:
                os.kill(pids[node], signal.SIGSTOP)
                held.add(node)

        def cont(node):
            if node in held:
                os.kill(pids[node], signal.SIGCONT)
                held.discard(node)

        def diag(name):
            return g.snapshot(name)[0]

        def trial_room():
            """(trial in progress, ticks left in it), or (None, 0) between trials."""
            d = diag(TC)
            with lock:
                task, enc = st["task"], st["enc"]
            if d.get("state") != "running" or task is None or enc is None or enc.tick < task.tick:
                return None, 0
            return task.trial, task.tick + task.samples - enc.tick

        def hold_sim_in_trial(room=400, timeout=30.0):
            """The simulator held in a trial with `room` ticks left (False: the job ended first)."""
            t0 = time.time()
            while time.time() - t0 < timeout and st["done"] is None:
                cont("/wirebonder_sim")
                trial, left = trial_room()
                if trial is not None and left > room and trial + 1 < trials:
                    stop("/wirebonder_sim")
                    time.sleep(0.05)  # our subscriber has the simulator's last sample
                    trial, left = trial_room()
                    if trial is not None and left > room:
                        return True
                time.sleep(0.005)
            return False

        def step_sim(ticks=2):
            """Let the held simulator run `ticks` ticks on (the genuine samples after a forged one), hold it again."""
            with lock:
                k0 = st["enc"].tick
            cont("/wirebonder_sim")
            wait(lambda: st["enc"].tick >= k0 + ticks, 2.0)
            stop("/wirebonder_sim")
            time.sleep(0.05)

        def judge(case_id, injected, expected, comp, keys, counted, need, before, obs, passed, extra_ok=True,
                  pending_fix="", waited=False):
            ok_wait = waited or g.wait_diag([comp], 2, 5.0)
            after = diag(comp)
            if not ok_wait:
                passed = False
                obs.insert(0, "HANG: no diagnostics of %s for 5 s" % comp)
            d = ac.deltas(before, after, keys)
            obs.insert(0, ac.fmt_deltas(d))
            if counted and sum(d.values()) < counted:
                passed = False
                obs.append("UNCOUNTED: %d of %d" % (sum(d.values()), counted))
            if need is not None:
                keys = need[0] if isinstance(need[0], list) else [need[0]]
                n = ac.counter_sum(after, keys) - ac.counter_sum(before, keys)
                if n < need[1]:
                    passed = False
                    obs.append("check not reached: %s +%d (< %d)" % (need[0], n, need[1]))
            with lock:
                mx = max(st["max_y"], st["max_z"])
            passed = ac.judge_table_and_nodes(obs, mx, ac.dead_nodes(pids), "max|y|,|z|") and passed
            return cat.add(case_id, injected, expected, "; ".join(obs), passed and extra_ok, pending_fix)

        def not_run(case_id, injected, expected, why):
            return cat.add(case_id, injected, expected, "NOT RUN: " + why, False)

        # ---------------- in a trial, the simulator held: EncoderSample, AccelerometerSample ----------------
        def sample_case(case_id, injected, expected, make, keys, need, counted=1, steps=2):
            """make(latest encoder, latest accelerometer) -> [(publisher, message)], sent with the simulator held."""
            if only and case_id not in only:
                return
            if not hold_sim_in_trial():
                return not_run(case_id, injected, expected, "no trial with room left")
            before = diag(TC)
            with lock:
                e, a = copy.deepcopy(st["enc"]), copy.deepcopy(st["acc"])
            for pub, m in make(e, a):
                pub.publish(m)
            time.sleep(0.05)  # in the controller's socket before the genuine sample
            step_sim(steps)
            obs = ["tick %d, trial %s" % (e.tick, diag(TC).get("trial", "?"))]
            judge(case_id, injected, expected, TC, keys, counted, need, before, obs, True)

        def enc(m, tick=None, pos=None):
            e = EncoderSample()
            e.header.stamp = m.header.stamp + rospy.Duration(125e-6)
            e.header.frame_id = "world"
            e.tick = m.tick + 1 if tick is None else tick
            e.position_m = m.position_m if pos is None else pos
            return e

        def acc(m, tick=None, a=None):
            s = AccelerometerSample()
            s.header.stamp = m.header.stamp + rospy.Duration(125e-6)
            s.header.frame_id = "poi"
            s.tick = m.tick + 1 if tick is None else tick
            s.acceleration_m_per_s2 = m.acceleration_m_per_s2 if a is None else a
            return s

        MISSING = "run as a missing sample (PID holds), counted; NaN in trial/data: the trial not learned from"
        # Refused if it came first, stale if the genuine k+1 beat it (the hold
        # can miss a sample already on its way): counted either way.
        REJ = (["encoder samples rejected", "encoder stale"], 1)
        for cid, v in (("enc_pos_nan", NAN), ("enc_pos_inf", INF), ("enc_pos_neg_inf", -INF), ("enc_pos_1e300", 1e300),
                       ("enc_pos_1001m", 1001.0)):
            sample_case(cid, "EncoderSample tick k+1 (before the genuine one), position_m %g" % v, MISSING,
                        lambda e, a, v=v: [(enc_pub, enc(e, pos=v))], ENC_KEYS, REJ)
        for cid, text, tick in (("enc_tick_k_plus_2", "k+2 (skips k+1)", lambda e: e.tick + 2),
                                ("enc_tick_plus_1000", "k+1000", lambda e: e.tick + 1000),
                                ("enc_tick_2pow63", "2^63", lambda e: U63),
                                ("enc_tick_2pow64m1", "2^64-1", lambda e: U64MAX)):
            sample_case(cid, "EncoderSample tick %s, genuine position" % text,
                        "refused as a sequence jump (never looped over), counted; the genuine k+1 taken",
                        lambda e, a, tick=tick: [(enc_pub, enc(e, tick=tick(e)))], ENC_KEYS, ("encoder jumps", 1))
        for cid, text, tick in (("enc_tick_back_100", "k-100", lambda e: max(0, e.tick - 100)),
                                ("enc_tick_zero", "0", lambda e: 0),
                                ("enc_tick_repeat", "k (a repeat of the latest)", lambda e: e.tick)):
            sample_case(cid, "EncoderSample tick %s" % text, "ignored as old, counted (encoder stale)",
                        lambda e, a, tick=tick: [(enc_pub, enc(e, tick=tick(e), pos=0.1))], ENC_KEYS,
                        ("encoder stale", 1))
        ACC_NAN = "refused (NaN in the trial's acc: not learned from), counted; the genuine one then a duplicate"
        # k+1 after the newest tick we saw of either sensor: the held simulator's
        # accelerometer sample of the encoder's last tick may be on its way to the
        # controller and not to us yet (a CI run forged that tick, a duplicate).
        for cid, v in (("acc_nan", NAN), ("acc_inf", INF), ("acc_neg_1e300", -1e300), ("acc_2e4", 2e4)):
            sample_case(cid, "AccelerometerSample tick k+1 (before the genuine one), acceleration %g m/s^2" % v, ACC_NAN,
                        lambda e, a, v=v: [(acc_pub, acc(a, tick=max(a.tick, e.tick) + 1, a=v))], ACC_KEYS,
                        ("accelerometer samples rejected", 1), counted=2)
        sample_case("acc_tick_zero", "AccelerometerSample tick 0",
                    "ignored (outside the trial, or in trial 0 a second sample of tick 0), counted",
                    lambda e, a: [(acc_pub, acc(a, tick=0))], ACC_KEYS, None)
        for cid, text, tick in (("acc_tick_2pow63", "2^63", lambda a: U63),
                                ("acc_tick_plus_1e6", "k+10^6", lambda a: a.tick + 10 ** 6)):
            sample_case(cid, "AccelerometerSample tick %s" % text, "ignored (outside the trial), counted",
                        lambda e, a, tick=tick: [(acc_pub, acc(a, tick=tick(a)))], ACC_KEYS,
                        ("accelerometer outside the trial", 1))
        sample_case("acc_tick_repeat", "AccelerometerSample tick k again (value 5 m/s^2)",
                    "ignored (a second sample of the tick), counted",
                    lambda e, a: [(acc_pub, acc(a, tick=a.tick, a=5.0))], ACC_KEYS, ("accelerometer duplicates", 1))

        # ---------------- between trials, the RBF-ILC node held: forged FeedforwardParams ----------------
        def hold_ilc_at_boundary():
            """RBF-ILC held, the controller waiting for theta after a trial: (trial done, its data) or None."""
            if not hold_sim_in_trial(room=50):
                return None
            trial, _ = trial_room()
            stop("/rbf_ilc")
            cont("/wirebonder_sim")
            if not wait(lambda: trial in st["data"], 20.0):
                return None
            g.wait(lambda: g.diag.get(TC, {}).get("state") == "waiting for theta", 2.0)
            return trial, st["data"][trial]

        def ff(trial, theta, kv, ka, ci=1.0, cf=0.5, status="ok"):
            m = FeedforwardParams()
            m.header.stamp = rospy.Time.now()
            m.trial, m.theta, m.kv_n_s_per_m, m.ka_kg = trial, list(theta), kv, ka
            m.status, m.cost_initial, m.cost_final, m.update_s = status, ci, cf, 0.0
            return m

        ff_cases = [
            ("ff_theta_nan", "theta[0] NaN", lambda j, d: ff(j + 1, [NAN] + list(d.theta[1:]), d.kv_n_s_per_m, d.ka_kg),
             ("feedforwards refused", 1)),
            ("ff_theta_short", "theta of n_theta - 1 entries",
             lambda j, d: ff(j + 1, d.theta[:-1], d.kv_n_s_per_m, d.ka_kg), ("feedforwards refused", 1)),
            ("ff_theta_long", "theta of n_theta + 3 entries",
             lambda j, d: ff(j + 1, list(d.theta) + [0.0] * 3, d.kv_n_s_per_m, d.ka_kg), ("feedforwards refused", 1)),
            ("ff_theta_1e9", "theta = 1e9 (every entry)",
             lambda j, d: ff(j + 1, [1e9] * len(d.theta), d.kv_n_s_per_m, d.ka_kg), ("feedforwards refused", 1)),
            ("ff_kv_1e9", "K_v = 1e9 N s/m (f far beyond ~max_feedforward_n)",
             lambda j, d: ff(j + 1, d.theta, 1e9, d.ka_kg), ("feedforwards refused", 1)),
            ("ff_ka_inf", "K_a = +inf", lambda j, d: ff(j + 1, d.theta, d.kv_n_s_per_m, INF),
             ("feedforwards refused", 1)),
            ("ff_cost_raised", "theta_j itself, cost_final 2 x cost_initial (an update that raised its cost)",
             lambda j, d: ff(j + 1, d.theta, d.kv_n_s_per_m, d.ka_kg, ci=1.0, cf=2.0), ("feedforwards refused", 1)),
            ("ff_cost_nan", "theta_j itself, cost_final NaN",
             lambda j, d: ff(j + 1, d.theta, d.kv_n_s_per_m, d.ka_kg, ci=1.0, cf=NAN), ("feedforwards refused", 1)),
            ("ff_trial_2pow32m1", "trial 2^32-1", lambda j, d: ff(U32MAX, d.theta, d.kv_n_s_per_m, d.ka_kg),
             ("feedforwards refused", 1)),
            ("ff_trial_next_but_one", "trial j+2 (not the one waited for)",
             lambda j, d: ff(j + 2, d.theta, d.kv_n_s_per_m, d.ka_kg), ("feedforwards ignored", 1)),
        ]
        wanted = [c for c in ff_cases if not only or c[0] in only]
        if wanted:
            b = hold_ilc_at_boundary()
            for cid, text, make, need in wanted:
                injected = "FeedforwardParams for the trial waited for, %s (RBF-ILC held)" % text
                expected = "refused or ignored, counted; theta_j kept, the controller still waits for the update"
                if b is None:
                    not_run(cid, injected, expected, "no trial boundary reached")
                    continue
                j, d = b
                before = diag(TC)
                ff_pub.publish(make(j, d))
                time.sleep(0.05)
                waited = g.wait_diag([TC], 2, 2.0)
                after = diag(TC)
                kept = after.get("theta") == before.get("theta") and after.get("state") == "waiting for theta"
                obs = ["after trial %d; state %s, theta %s" % (j, after.get("state"), "kept" if kept else "CHANGED")]
                judge(cid, injected, expected, TC, FF_KEYS, 1, need, before, obs, waited, extra_ok=kept, waited=True)
            if b is not None:
                j, _ = b
                n_ff = len(st["ff"])
                cont("/rbf_ilc")
                began = wait(lambda: st["task"].trial == j + 1, 20.0)
                wait(lambda: any(m.trial == j + 1 for m in st["ff"][n_ff:]), 5.0)
                with lock:
                    got = [m for m in st["ff"][n_ff:] if m.trial == j + 1]
                cat.add("ff_boundary_released", "the RBF-ILC node let go after the forged feedforwards",
                        "its own answer for trial j+1 starts it (learned, or refused when trial j had refused samples)",
                        "trial %d %s; the node's answer: %s" % (j + 1, "began" if began else "did NOT begin",
                                                               got[-1].status if got else "none seen"),
                        began and bool(got))

        # ---------------- an update that never comes ----------------
        if not only or "update_timeout" in only:
            injected = "RBF-ILC node held (SIGSTOP) after a trial, longer than ~update_timeout_s (5 s)"
            expected = "after 5 s the next trial runs with theta_j (update timeouts +1); the late answer ignored"
            before = diag(TC)
            t0 = time.time()
            b = hold_ilc_at_boundary()
            if b is None:
                not_run("update_timeout", injected, expected, "no trial boundary reached")
            else:
                j, _ = b
                theta0 = diag(TC).get("theta")
                began = wait(lambda: st["task"].trial == j + 1, 15.0)
                waited = time.time() - t0
                g.wait_diag([TC], 1, 2.0)
                theta1 = diag(TC).get("theta")
                cont("/rbf_ilc")
                time.sleep(0.3)
                obs = ["trial %d %s after %.1f s, theta %s" % (j + 1, "began" if began else "did NOT begin", waited,
                                                             "kept" if theta0 == theta1 else "CHANGED")]
                judge("update_timeout", injected, expected, TC, FF_KEYS + ["update timeouts"], 1,
                      ("update timeouts", 1), before, obs, began, extra_ok=theta0 == theta1)

        # ---------------- TrialData into the RBF-ILC node (in a trial, the simulator held) ----------------
        base = None
        with lock:
            # The latest clean genuine trial (the sample cases left NaN in theirs).
            for j in sorted(st["data"], reverse=True):
                d = st["data"][j]
                if all(math.isfinite(v) for v in list(d.y_m) + list(d.acc_m_per_s2)):
                    base = d
                    break

        def data_case(case_id, injected, expected, mutate, need, answered=None):
            """A forged TrialData (a copy of a genuine one, trial 50+, changed by mutate) into the RBF-ILC node."""
            if only and case_id not in only:
                return None
            if base is None or not hold_sim_in_trial(room=50):
                return not_run(case_id, injected, expected, "no genuine trial/data to forge from, or no trial left")
            d = copy.deepcopy(base)
            d.trial = 50 + len(cat.cases)
            mutate(d)
            before = diag(ILC)
            n_ff = len(st["ff"])
            data_pub.publish(d)
            time.sleep(0.05)
            g.wait_diag([ILC], 1, 10.0)
            obs, ok = [], True
            if answered is not None:
                wait(lambda: any(m.trial == (d.trial + 1) % 2 ** 32 for m in st["ff"][n_ff:]), 10.0)
                with lock:
                    got = [m for m in st["ff"][n_ff:] if m.trial == (d.trial + 1) % 2 ** 32]
                ok, text = answered(d, got)
                obs.append(text)
            judge(case_id, injected, expected, ILC, ILC_KEYS, 1, need, before, obs, True, extra_ok=ok)
            return d

        def refused_answer(d, got):
            if not got:
                return False, "NO answer"
            m = got[-1]
            kept = list(m.theta) == list(d.theta)
            return m.status.startswith("refused") and kept, "answer for trial %d: %s; theta_j %s" % (
                m.trial, m.status[:90], "kept" if kept else "CHANGED")

        def no_answer(d, got):
            return not got, "no answer (its theta unusable)" if not got else "ANSWERED: %s" % got[-1].status

        REFUSED = ("trial data refused", 1)
        NOT_LEARNED = "not learned from, counted; answered 'refused' with theta_j"

        def setter(field, value):
            return lambda d: setattr(d, field, value)

        def put(field, k, value):
            def f(d):
                v = list(getattr(d, field))
                v[k] = value
                setattr(d, field, v)
            return f
        data_case("data_y_short", "TrialData, y_m one sample short", NOT_LEARNED,
                  lambda d: setattr(d, "y_m", list(d.y_m[:-1])), REFUSED, refused_answer)
        data_case("data_acc_long", "TrialData, acc_m_per_s2 ten samples long", NOT_LEARNED,
                  lambda d: setattr(d, "acc_m_per_s2", list(d.acc_m_per_s2) + [0.0] * 10), REFUSED, refused_answer)
        data_case("data_f_empty", "TrialData, f_n empty", NOT_LEARNED, setter("f_n", []), REFUSED, refused_answer)
        data_case("data_all_empty", "TrialData, every array empty", NOT_LEARNED,
                  lambda d: [setattr(d, f, []) for f in ("r_m", "v_ref_m_per_s", "a_ref_m_per_s2", "f_n", "y_m",
                                                         "acc_m_per_s2")], REFUSED, refused_answer)
        data_case("data_y_nan", "TrialData, y_m[100] NaN", NOT_LEARNED, put("y_m", 100, NAN), REFUSED, refused_answer)
        data_case("data_acc_inf", "TrialData, acc_m_per_s2[7] +inf", NOT_LEARNED, put("acc_m_per_s2", 7, INF), REFUSED,
                  refused_answer)
        data_case("data_r_1e300", "TrialData, r_m[0] 1e300", NOT_LEARNED, put("r_m", 0, 1e300), REFUSED, refused_answer)
        data_case("data_f_nan", "TrialData, f_n[5] NaN", NOT_LEARNED, put("f_n", 5, NAN), REFUSED, refused_answer)
        data_case("data_h_s_wrong", "TrialData, h_s 1 ms (the machine's: 125 us)", NOT_LEARNED, setter("h_s", 1e-3),
                  REFUSED, refused_answer)
        data_case("data_theta_short", "TrialData, theta of n_theta - 1 entries", "not learned from, counted; no answer",
                  lambda d: setattr(d, "theta", list(d.theta[:-1])), REFUSED, no_answer)
        data_case("data_theta_nan", "TrialData, theta[0] NaN", "not learned from, counted; no answer",
                  put("theta", 0, NAN), REFUSED, no_answer)
        data_case("data_trial_2pow32m1", "TrialData, trial 2^32-1", "not learned from, counted; no answer",
                  setter("trial", U32MAX), REFUSED, no_answer)
        data_case("data_first_tick_2pow64m1", "TrialData, first_tick 2^64-1", NOT_LEARNED,
                  setter("first_tick", U64MAX), REFUSED, refused_answer)

        def amplified(d):
            # The error of a genuine trial x100, encoder and accelerometer alike: its update
            # learns a feedforward far beyond the bound (20 x the rigid-body peak).
            d.y_m = [r - 100.0 * (r - y) for r, y in zip(d.r_m, d.y_m)]
            d.acc_m_per_s2 = [ar - 100.0 * (ar - a) for ar, a in zip(d.a_ref_m_per_s2, d.acc_m_per_s2)]
        data_case("data_update_leaves_bound", "TrialData of a genuine trial with its error x100 (plausible values)",
                  "the update is refused (its feedforward leaves the bound), counted; answered 'refused', theta_j kept",
                  amplified, ("updates refused", 1), refused_answer)

        # ---------------- a flood of feedforwards (in a trial) ----------------
        if not only or "ff_flood_1000" in only:
            injected = "1000 FeedforwardParams during a trial: genuine-looking ones for the next trial, NaN ones"
            expected = "each ignored (a trial is running) or refused, counted; theta unchanged"
            if base is None or not hold_sim_in_trial(room=50):
                not_run("ff_flood_1000", injected, expected, "no trial left")
            else:
                before = diag(TC)
                j = int(before.get("trial", 0))
                msgs = [ff(j + 1, base.theta if i % 2 else [NAN] * len(base.theta), base.kv_n_s_per_m, base.ka_kg)
                        for i in range(1000)]
                for i, m in enumerate(msgs):
                    ff_pub.publish(m)
                    if (i + 1) % 200 == 0:
                        time.sleep(0.02)
                wait(lambda: ac.counter_sum(g.diag.get(TC, {}), FF_KEYS) >= ac.counter_sum(before, FF_KEYS) + 1000, 10.0)
                after = diag(TC)
                kept = after.get("theta") == before.get("theta")
                judge("ff_flood_1000", injected, expected, TC, FF_KEYS, 1000, None, before,
                      ["theta %s" % ("kept" if kept else "CHANGED")], True, extra_ok=kept)

        # ---------------- the end ----------------
        for n in list(held):
            cont(n)
        ilc0 = diag(ILC)
        ended = wait(lambda: st["done"] is not None, max(5.0, timeout_s - (time.time() - t_start)))
        g.wait_diag([TC, ILC], 2, 5.0)
        import rosnode
        nodes = rosnode.get_node_names()
        missing = [n for n in NODES if n not in nodes]
        with lock:
            mx = max(st["max_y"], st["max_z"])
        tc, ilc = diag(TC), diag(ILC)
        learned = ac.counter_sum(ilc, ["trials learned from"])
        cat.add("run_end_learning", "all of the above in one lock-step learning run of %d trials" % trials,
                "the run ends (sim/evaluation_done: every trial scored), every node alive, |y|, |z| < 0.2 m, "
                "a clean trial learned from",
                "ended %s (%s trials scored); nodes missing %s; max|y|,|z| %.3g mm; trials learned from %d "
                "(%d after the attacks), not learned from %s; controller: %s" % (
                    ended, st["done"], missing or "none", mx * 1e3, learned,
                    learned - ac.counter_sum(ilc0, ["trials learned from"]), tc.get("trials not learned from"),
                    ac.fmt_deltas(ac.deltas({}, tc, FF_KEYS + ENC_KEYS + ACC_KEYS +
                                            ["updates refused by the RBF-ILC", "update timeouts", "callback errors"]))),
                ended and st["done"] == trials and not missing and not runaway(mx) and learned >= 1)
        cat.finish(self, results_file)


if __name__ == "__main__":
    rospy.init_node("attack_learning_checker")
    rostest.rosrun("poi_motion", "attack_learning_checker", AttackLearning, sys.argv)
