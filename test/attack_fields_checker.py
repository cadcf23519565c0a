#!/usr/bin/python3
"""rostest checker of the attack catalogue's field cases (test/attack_fields.test:
lock-step, synthetic machine, separate node processes, 200 dies paced to half real
time; a forged message that must come before the genuine one is sent while
the node that would send the genuine one is held with SIGSTOP).

A hostile peer publishes into the live loop, one case after the other, bad
values of every field of the controller's inputs (EncoderSample,
VisionMeasurement) and of the machine side's (ForceCommand, vision/ack):
non-finite and out-of-range values, stamps in the future and the past,
sequence numbers backwards, forwards past the window and 2^63, an encoder
tick k+2 in lock-step, floods.  After each case the checker waits for the
next /diagnostics of the controller and the simulator and judges it:

- counted: the rejection counters of the component that got the input moved
  by at least the number of messages refused (for measurements: every one
  received is fused or counted);
- no runaway: |table| on sim/truth inside the supervisor's travel window;
- no abort: the manager process is alive;
- a supervisor fault is a safe outcome: it is reported, and reset through
  controller/reset_fault before the next case.
At the end: the run ends (sim/evaluation_done, no hang) and every node is
still registered.  Each case's row goes to ~results_file (JSON) for
scripts/attack_catalogue.py.
"""
import os
import signal
import sys
import time
import unittest

import rospy
import rostest
from std_msgs.msg import UInt64

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import attack_common as ac  # noqa: E402

CTL, SIM = "poi_motion controller", "poi_motion table_sim"
FLOOD = ("table_sim_ros.cpp TableSimRos::handle_command (lock-step): the first command for the tick in flight wins, "
         "from any publisher; forged commands for the coming ticks queued ahead of the controller's take those "
         "ticks (clamped 1e6 N and NaN -> 0 N applied), and the simulated drive has no travel limit of its own "
         "(SimulatedMachine::apply_force), so the supervisor's fault cannot stop the table")
# A fault that every reset re-raises.  The spiral once seen here was an
# encoder sample 5 mm off (enc_pos_step_5mm): taken by the filter, it threw
# the velocity estimate past its limit and the offset estimate 215 um off, so
# the reset faulted again (die offset implausible) until the NIS window
# emptied.  The filter's encoder plausibility gate (estimator.encoder_gate_um)
# now refuses such a sample (test_supervised_loop, AnEncoderGlitchIsGated...).
SPIRAL = ("poi_controller.cpp PoiController::reset_fault: a granted reset is followed by a new fault at once: "
          "the estimator's state is still corrupted by the attack")
U63, U64MAX = 2 ** 63, 2 ** 64 - 1
# The controller's counters of encoder samples it did not run as given.
ENC_KEYS = ["encoder samples rejected", "encoder samples gated (implausible jump)", "encoder stale", "encoder repeats answered", "encoder jumps",
            "encoder samples refused", "encoder stamps refused", "encoder bad stamps"]
# What becomes of a measurement: fused, or one of these (a name the
# controller may add later is matched by its words, see vision_counted()).
VIS_WORDS = ("refused", "rejected", "bad stamp", "too old", "future", "non-finite", "duplicate", "out of order",
             "queue full", "dropped", "invalid", "unknown", "gated", "stale die", "status")
# The simulator's counters of commands it did not apply as given.
CMD_KEYS = ["commands from another node", "stale commands", "non-finite commands", "refused commands", "amplifier clamps",
            "refused ROI requests"]


def vision_accounted(values):
    """Measurements fused plus every counter of a refused or gated one."""
    total = ac.counter_sum(values, ["frames fused", "callback errors"])
    for k in values:
        if k == "measurements received" or k == "frames fused":
            continue
        if any(w in k for w in VIS_WORDS) and k.startswith(("frames", "measurements")):
            total += ac.counter_sum(values, [k])
    return total


class AttackFields(unittest.TestCase):
    def test_field_attacks(self):
        import_messages()
        from poi_motion.msg import EncoderSample, ForceCommand, SupervisorStatus, TrialSummary, VisionMeasurement
        from std_srvs.srv import Trigger
        cat = ac.Catalogue("attack_fields")
        results_file = rospy.get_param("~results_file", "")
        timeout_s = rospy.get_param("~timeout_s", 200.0)
        t_start = time.time()
        g = ac.LiveGraph()
        latest = {"enc": None, "vis": None, "done": None}
        # Encoder attacks are sent from the encoder callback, for the tick
        # after the one just seen: so some arrive before the genuine sample
        # (lock-step: the simulator publishes it only after our tick's command).
        armed = {"make": None, "left": 0, "every": 25, "n": 0}

        def on_encoder(m):
            latest["enc"] = m
            make = armed["make"]
            if make is not None and armed["left"] > 0:
                armed["n"] += 1
                if armed["n"] % armed["every"] == 0:
                    armed["left"] -= 1
                    publishers["enc"].publish(make(m))
        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: None, queue_size=100)
        rospy.Subscriber("/encoder", EncoderSample, on_encoder, queue_size=1)
        rospy.Subscriber("/vision/measurement", VisionMeasurement, lambda m: latest.__setitem__("vis", m),
                         queue_size=1)
        rospy.Subscriber("/controller/supervisor", SupervisorStatus, g.on_supervisor, queue_size=100)
        rospy.Subscriber("/sim/evaluation_done", UInt64, lambda m: latest.__setitem__("done", m.data), queue_size=1)

        publishers = {}
        self.assertTrue(g.wait(lambda: latest["enc"] is not None and latest["enc"].tick > 800 and
                               CTL in g.diag and SIM in g.diag, 60.0), "the run did not start")
        # Node mode: one process per component, so one can be held (SIGSTOP)
        # while a forged message goes in ahead of the genuine one.
        pids = {n: node_pid(n, "/attack_fields_checker") for n in ("/table_sim", "/controller", "/evaluator")}
        self.assertTrue(all(pids.values()), "nodes missing: %s" % pids)
        # The attacker's publishers only now (a publisher of command or
        # vision/measurement counts as a peer for the simulator's start).
        enc_pub = rospy.Publisher("/encoder", EncoderSample, queue_size=10000)
        publishers["enc"] = enc_pub
        vis_pub = rospy.Publisher("/vision/measurement", VisionMeasurement, queue_size=10000)
        cmd_pub = rospy.Publisher("/command", ForceCommand, queue_size=10000)
        ack_pub = rospy.Publisher("/vision/ack", UInt64, queue_size=10)
        time.sleep(0.5)
        reset = rospy.ServiceProxy("/controller/reset_fault", Trigger)

        def enc(tick, pos, stamp=None):
            e = EncoderSample()
            e.header.stamp = latest["enc"].header.stamp if stamp is None else stamp
            e.header.frame_id = "world"
            e.tick, e.position_m = tick, pos
            return e

        def vis(x=None, sigma=3.5e-6, status=0, conf=1.0, stamp=None):
            m = VisionMeasurement()
            m.header.stamp = latest["enc"].header.stamp if stamp is None else stamp
            m.header.frame_id = "camera"
            m.x_m = latest["vis"].x_m if x is None else x
            m.sigma_m, m.status, m.confidence = sigma, status, conf
            return m

        def cmd(tick=None, force=0.0, roi=0.0):
            c = ForceCommand()
            c.header.stamp = latest["enc"].header.stamp
            c.tick = latest["enc"].tick if tick is None else tick
            c.force_n, c.camera_roi_m = force, roi
            return c

        def publish(pub, msgs, batch=200):
            for i, m in enumerate(msgs):
                pub.publish(m)
                if (i + 1) % batch == 0:
                    time.sleep(0.02)

        def supervisor_state():
            return g.snapshot(CTL)[0].get("supervisor state", "?")

        faults = []  # (case, reason) of every fault seen, reset at once

        def faulted():
            with g.lock:
                return bool(g.sup) and g.sup[-1].state in (SupervisorStatus.FAULT, SupervisorStatus.STOPPED)

        def reset_now(case_id):
            """A fault is a safe outcome: the operator resets it at once (a fault
            that lasts several dies does not recover, see reset_after_long_fault)."""
            with g.lock:
                reason = g.sup[-1].reason
            t0 = time.time()
            while time.time() - t0 < 3.0 and faulted():
                try:
                    if reset().success:
                        break
                except rospy.ServiceException:
                    pass
                time.sleep(0.01)
            g.wait(lambda: not (g.sup and g.sup[-1].state in (2, 3)), 2.0)
            faults.append((case_id, reason))
            return reason

        def settle(case_id, n=2, timeout_s=20.0):
            """Two more diagnostics of the controller and the simulator, resetting any fault at once."""
            with g.lock:
                start = {nm: g.diag_seq.get(nm, 0) for nm in (CTL, SIM)}
            seen, t0 = [], time.time()
            while time.time() - t0 < timeout_s and not rospy.is_shutdown():
                if faulted():
                    seen.append(reset_now(case_id))
                with g.lock:
                    if all(g.diag_seq.get(nm, 0) >= start[nm] + n for nm in start):
                        return True, seen
                time.sleep(0.002)
            return False, seen

        only = [c for c in rospy.get_param("~only", "").split(",") if c]

        def case(case_id, injected, expected, inject, keys=None, counted=None, comp=CTL, allow_fault=True,
                 extra=None, pending_fix="", need=None):
            """Run one case: snapshot, inject, wait for the diagnostics, judge.
            counted: how many the rejection counters `keys` of `comp` must move by
            (None: not required); 'vision': every received measurement accounted.
            need: (key, n): that counter itself must move by n (the check was reached)."""
            if only and case_id not in only:
                return True
            if latest["done"] is not None:
                return cat.add(case_id, injected, expected, "NOT RUN: the run had ended", False)
            b_ctl, b_sim = g.snapshot(CTL)[0], g.snapshot(SIM)[0]
            inject()
            # Until the attack is over (armed encoder attacks), then two more
            # diagnostics of each: the counters of the case are in.
            t0 = time.time()
            seen = []
            while armed["left"] > 0 and latest["done"] is None and time.time() - t0 < 20.0:
                if faulted():
                    seen.append(reset_now(case_id))
                time.sleep(0.002)
            armed["make"] = None
            ok_wait, more = settle(case_id)
            seen += more
            a_ctl, a_sim = g.snapshot(CTL)[0], g.snapshot(SIM)[0]
            before, after = (b_ctl, a_ctl) if comp == CTL else (b_sim, a_sim)
            # A forged message can still be on its way on a loaded machine (our
            # publisher's thread, TCP): before calling it uncounted, give it 3 s
            # more of diagnostics.
            t_late = time.time()
            while keys is not None and isinstance(counted, int) and time.time() - t_late < 3.0 and \
                    sum(ac.deltas(before, after, keys).values()) < counted:
                time.sleep(0.1)
                a_ctl, a_sim = g.snapshot(CTL)[0], g.snapshot(SIM)[0]
                after = a_ctl if comp == CTL else a_sim
            obs, passed = [], ok_wait
            if not ok_wait:
                obs.append("HANG: no diagnostics for 20 s" if latest["done"] is None else "the run ended meanwhile")
            if need is not None:
                need_keys = list(need[0]) if isinstance(need[0], (list, tuple)) else [need[0]]
                d = ac.counter_sum(after, need_keys) - ac.counter_sum(before, need_keys)
                if d < need[1]:
                    passed = False
                    obs.append("check not reached: %s +%d (< %d)" % (" or ".join(need_keys), d, need[1]))
            if keys is not None:
                d = ac.deltas(before, after, keys)
                obs.append(ac.fmt_deltas(d))
                if counted is not None and sum(d.values()) < counted:
                    passed = False
                    obs.append("UNCOUNTED: %d of %d" % (sum(d.values()), counted))
            if counted == "vision":
                rec = ac.counter_sum(a_ctl, ["measurements received"]) - ac.counter_sum(b_ctl, ["measurements received"])
                acc = vision_accounted(a_ctl) - vision_accounted(b_ctl)
                moved = {k: v for k, v in ac.deltas(b_ctl, a_ctl, list(a_ctl)).items()
                         if k.startswith(("frames", "measurements"))}
                obs.append(ac.fmt_deltas(moved))
                # The diagnostics are published after a tick, whose step fused or
                # refused every measurement received before it: no slack.
                if acc < rec:
                    passed = False
                    obs.append("UNCOUNTED: %d received, %d fused or counted" % (rec, acc))
            if extra is not None:
                ok, text = extra(b_ctl, a_ctl, b_sim, a_sim)
                obs.append(text)
                passed = passed and ok
            if seen:
                obs.append("supervisor fault (%s), reset" % ", ".join(sorted(set(seen))))
                if not allow_fault:
                    passed = False
            if faulted():
                passed = False
                obs.append("supervisor still in fault 3 s after: every reset faulted again")
                pending_fix = pending_fix or SPIRAL
            else:
                obs.append("supervisor %s" % g.snapshot(CTL)[0].get("supervisor state", "?"))
            with g.lock:
                mx = g.max_abs_x
            passed = ac.judge_table_and_nodes(obs, mx, ac.dead_nodes(pids)) and passed
            return cat.add(case_id, injected, expected, "; ".join(obs), passed, pending_fix)

        k = lambda: latest["enc"].tick  # noqa: E731
        V, C = "refused, counted", "ignored (not the controller's), counted"
        def held(node, make):
            """Hold `node` (SIGSTOP: the process this test's launch started),
            publish make(latest encoder sample), let it go on (SIGCONT): the forged
            message is in before the held node's next one."""
            def go():
                pid = pids[node]
                os.kill(pid, signal.SIGSTOP)
                try:
                    # Our subscriber has the last sample the held node published: no new
                    # one for 50 ms (on a loaded machine rospy can lag the 4 kHz topic by
                    # more than that, and a forged "k+1" was then the controller's k).
                    seen, t_hold = None, time.time()
                    while time.time() - t_hold < 3.0:
                        time.sleep(0.05)
                        now = latest["enc"].tick
                        if now == seen:
                            break
                        seen = now
                    msg = make(latest["enc"])
                    for pub, m in (msg if isinstance(msg, list) else [msg]):
                        pub.publish(m)
                    time.sleep(0.05)  # in the receiver's socket
                finally:
                    os.kill(pid, signal.SIGCONT)
            return go

        def arm(make, times=8, every=25):
            """Send make(sample just seen) `times` times, every `every` ticks."""
            def go():
                armed.update(make=make, left=times, every=every, n=0)
            return go

        def at(m, **kw):
            """A forged sample for the tick after m (sent while the simulator is held)."""
            e = enc(m.tick + 1, m.position_m, m.header.stamp + rospy.Duration(125e-6))
            for f, v in kw.items():
                if f == "stamp":
                    e.header.stamp = v
                else:
                    setattr(e, f, v)
            return e

        # The position check reached: the sample refused as not finite or
        # implausible, or, when our view of the held simulator lagged by one
        # sample on a loaded machine and the forged tick was the controller's
        # latest, answered as a repeat (its position never looked at).
        REJ = (["encoder samples rejected", "encoder repeats answered"], 1)
        # --- EncoderSample: position (8 forged samples for the next tick each) ---
        case("enc_pos_nan", "EncoderSample tick k+1, position_m NaN",
             "run as missing, counted (encoder samples rejected; the genuine one then stale)",
             held("/table_sim", lambda m: (enc_pub, at(m, position_m=float("nan")))), ENC_KEYS, 1, need=REJ)
        case("enc_pos_neg_inf", "EncoderSample tick k+1, position_m -inf", "run as missing, counted",
             held("/table_sim", lambda m: (enc_pub, at(m, position_m=float("-inf")))), ENC_KEYS, 1, need=REJ)
        case("enc_pos_1001m", "EncoderSample tick k+1, position_m 1001 m (off +-1 km)", "run as missing, counted",
             held("/table_sim", lambda m: (enc_pub, at(m, position_m=1001.0))), ENC_KEYS, 1, need=REJ)
        # --- EncoderSample: stamp (not used after the first sample) ---
        case("enc_stamp_zero", "EncoderSample tick k+1, genuine position, stamp 0", "no effect beyond its tick",
             held("/table_sim", lambda m: (enc_pub, at(m, stamp=rospy.Time(0)))), ENC_KEYS, None)
        case("enc_stamp_future", "EncoderSample tick k+1, genuine position, stamp +1e6 s",
             "no effect beyond its tick", held("/table_sim", lambda m: (enc_pub, at(m, stamp=m.header.stamp + rospy.Duration(1e6)))),
             ENC_KEYS, None)
        # --- EncoderSample: tick (sequence) ---
        case("enc_tick_back_100", "EncoderSample tick k-100", "ignored as old, counted (encoder stale)",
             lambda: enc_pub.publish(enc(max(0, k() - 100), 0.0)), ENC_KEYS, 1)
        case("enc_tick_zero", "EncoderSample tick 0", "ignored as old, counted (encoder stale)",
             lambda: enc_pub.publish(enc(0, 0.0)), ENC_KEYS, 1)
        case("enc_flood_old_2000", "2000 EncoderSamples of old ticks (flood)", "each ignored and counted",
             lambda: publish(enc_pub, [enc(max(0, k() - 10 - i), 0.0) for i in range(2000)]), ENC_KEYS, 2000)

        case("enc_tick_k_plus_2", "EncoderSample tick k+2 (lock-step: skips k+1)",
             "no hang: k+1 run encoder-less, the genuine k+1 counted stale; the simulator's command watch goes on",
             held("/table_sim", lambda m: (enc_pub, enc(m.tick + 2, m.position_m))),
             ENC_KEYS + ["encoder gaps"], 1,
             extra=lambda b, a, bs, as_: (True, "simulator: " + ac.fmt_deltas(
                 ac.deltas(bs, as_, ["command timeouts", "stale commands"]))))
        # --- VisionMeasurement: every field ---
        case("vis_x_nan", "VisionMeasurement FOUND, x_m NaN", V, lambda: vis_pub.publish(vis(x=float("nan"))),
             ["measurements refused"], 1)
        case("vis_x_inf", "VisionMeasurement FOUND, x_m +inf", V, lambda: vis_pub.publish(vis(x=float("inf"))),
             ["measurements refused"], 1)
        case("vis_x_2m", "VisionMeasurement FOUND, x_m 2 m", V, lambda: vis_pub.publish(vis(x=2.0)),
             ["measurements refused"], 1)
        case("vis_sigma_neg", "VisionMeasurement FOUND, sigma_m -1e-6", V, lambda: vis_pub.publish(vis(sigma=-1e-6)),
             ["measurements refused"], 1)
        case("vis_sigma_inf", "VisionMeasurement FOUND, sigma_m +inf", V,
             lambda: vis_pub.publish(vis(sigma=float("inf"))), ["measurements refused"], 1)
        case("vis_conf_nan", "VisionMeasurement FOUND, confidence NaN", V,
             lambda: vis_pub.publish(vis(conf=float("nan"))), ["measurements refused"], 1)
        case("vis_conf_2", "VisionMeasurement FOUND, confidence 2", V, lambda: vis_pub.publish(vis(conf=2.0)),
             ["measurements refused"], 1)
        case("vis_status_99", "VisionMeasurement status 99 (no such status)",
             "refused, counted (every received measurement fused or counted)",
             lambda: vis_pub.publish(vis(status=99)), counted="vision",
             pending_fix="controller_ros.cpp ControllerRos::handle_measurement: a status other than FOUND returns "
                         "before any check; an undefined status (> STATUS_BAD_IMAGE) is neither refused nor counted")
        stamp_fix = ("controller_ros.cpp ControllerRos::publish_diagnostics: the estimator's frames_from_future, "
                     "frames_non_finite, frames_out_of_order, frames_duplicate, frames_queue_full "
                     "(EstimatorDiagnostics) and PoiController::inbox_dropped() are not in /diagnostics")
        case("vis_stamp_future_1s", "VisionMeasurement FOUND, genuine x, stamp +1 s (capture in the future)",
             "refused, counted", lambda: vis_pub.publish(vis(stamp=latest["enc"].header.stamp + rospy.Duration(1.0))),
             counted="vision", pending_fix=stamp_fix)
        case("vis_stamp_max", "VisionMeasurement FOUND, genuine x, stamp 4e9 s", "refused, counted",
             lambda: vis_pub.publish(vis(stamp=rospy.Time(4e9))), counted="vision", pending_fix=stamp_fix)
        case("vis_stamp_zero", "VisionMeasurement FOUND, genuine x, stamp 0 (long past)", "refused as too old, counted",
             lambda: vis_pub.publish(vis(stamp=rospy.Time(0))), counted="vision", pending_fix=stamp_fix)

        def vis_flood():
            base = latest["vis"].x_m + 50e-6
            publish(vis_pub, [vis(x=base) for _ in range(1000)])
        case("vis_flood_1000_50um", "1000 plausible VisionMeasurements 50 um off, one capture stamp (flood)",
             "each fused once at most or counted (duplicate/dropped); no runaway", vis_flood, counted="vision",
             pending_fix=stamp_fix)
        # --- ForceCommand (machine side: the simulator's amplifier and watchdog) ---
        case("cmd_force_nan", "ForceCommand for the tick in flight, force_n NaN", "ignored (not the controller's), counted",
             held("/controller", lambda m: (cmd_pub, cmd(force=float("nan")))), CMD_KEYS, 1, comp=SIM,
             need=("commands from another node", 1))
        case("cmd_force_inf", "ForceCommand for the tick in flight, force_n -inf", "ignored (not the controller's), counted",
             held("/controller", lambda m: (cmd_pub, cmd(force=float("-inf")))), CMD_KEYS, 1, comp=SIM,
             need=("commands from another node", 1))
        case("cmd_force_neg_1e9", "ForceCommand for the tick in flight, force_n -1e9 N",
             "ignored (not the controller's), counted", held("/controller", lambda m: (cmd_pub, cmd(force=-1e9))), CMD_KEYS, 1,
             need=("commands from another node", 1),
             comp=SIM)
        case("cmd_roi_nan", "ForceCommand for the tick in flight, camera_roi_m NaN", C,
             held("/controller", lambda m: (cmd_pub, cmd(force=0.0, roi=float("nan")))), CMD_KEYS, 1, comp=SIM,
             need=("commands from another node", 1))
        case("cmd_roi_1km", "ForceCommand for the tick in flight, camera_roi_m 1000 m", C,
             held("/controller", lambda m: (cmd_pub, cmd(force=0.0, roi=1000.0))), CMD_KEYS, 1, comp=SIM,
             need=("commands from another node", 1))
        case("cmd_tick_future", "ForceCommand tick k+100", "ignored, counted",
             lambda: cmd_pub.publish(cmd(tick=k() + 100)), CMD_KEYS, 1, comp=SIM)
        case("cmd_tick_2pow63", "ForceCommand tick 2^63", "ignored, counted",
             lambda: cmd_pub.publish(cmd(tick=U63)), CMD_KEYS, 1, comp=SIM)
        # --- vision/ack (machine side, lock-step) ---
        case("ack_lie_2pow64m1", "vision/ack 2^64-1 (more measurements acknowledged than published)",
             "clamped to the measurements sent, counted (the simulator keeps waiting for later ones)",
             lambda: ack_pub.publish(UInt64(U64MAX)),
             ["acks beyond the measurements sent"], 1, comp=SIM)

        # --- last, the cases that fault the supervisor: each fault holds the job while the
        # machine's dies go on, and the lags add up (see reset_after_long_fault) ---
        case("enc_pos_step_5mm", "EncoderSample tick k+1, position_m +5 mm (inside the travel, wrong)",
             "gated as implausible (run as missing), counted; no fault",
             held("/table_sim", lambda m: (enc_pub, at(m, position_m=m.position_m + 5e-3))), ENC_KEYS, 1,
             allow_fault=False, need=("encoder samples gated (implausible jump)", 1))
        case("enc_tick_plus_9", "EncoderSample tick k+1+9 (just past the 8-tick window)",
             "refused: encoder jumps +1, supervisor fault (hold), reset",
             held("/table_sim", lambda m: (enc_pub, enc(m.tick + 10, m.position_m))), ENC_KEYS + ["encoder gaps"], 1,
             need=("encoder jumps", 1))
        case("enc_tick_2pow63", "EncoderSample tick 2^63", "refused without a loop: encoder jumps +1, fault, reset",
             arm(lambda m: enc(U63, m.position_m), times=1), ["encoder jumps"], 1)
        case("enc_tick_2pow64m1", "EncoderSample tick 2^64-1", "refused: encoder jumps +1, fault, reset",
             arm(lambda m: enc(U64MAX, m.position_m), times=1), ["encoder jumps"], 1)
        # --- recovery: a fault that lasts (the operator resets it 8 dies later) ---
        def long_fault():
            if only and "reset_after_long_fault" not in only:
                return
            injected = "EncoderSample tick 2^63, then controller/reset_fault only after 8 dies (3200 ticks) in fault"
            expected = "reset granted; the job goes on: no new fault in the 8 dies after the reset"
            if latest["done"] is not None:
                return cat.add("reset_after_long_fault", injected, expected, "NOT RUN: the run had ended", False)
            armed.update(make=lambda m: enc(U63, m.position_m), left=1, every=1, n=0)
            got = g.wait(lambda: bool(g.sup) and g.sup[-1].state in (2, 3), 10.0)
            k0 = k()
            g.wait(lambda: latest["enc"].tick > k0 + 3200 or latest["done"] is not None, 30.0)
            with g.lock:
                n_sup = len(g.sup)
            ok = False
            try:
                ok = reset().success
            except rospy.ServiceException:
                pass
            k1 = k()
            g.wait(lambda: latest["enc"].tick > k1 + 3200 or latest["done"] is not None, 30.0)
            with g.lock:
                later = [m for m in g.sup[n_sup:] if m.state in (2, 3)]
                mx = g.max_abs_x
            obs = "fault %s; reset %s; %d faults in the 8 dies after it%s; max|x| %.3g mm" % (
                "seen" if got else "NOT seen", "granted" if ok else "refused", len(later),
                (" (first: %s %.3g m, limit %.3g)" % (later[0].reason, later[0].value, later[0].limit)) if later else "",
                mx * 1e3)
            if faulted():
                reset_now("reset_after_long_fault")
            cat.add("reset_after_long_fault", injected, expected, obs, got and ok and not later and mx < 0.2,
                    pending_fix=SPIRAL)
        long_fault()

        # --- the very last: a command flood from another node (ignored by the drive) ---
        case("cmd_flood_5000", "5000 ForceCommands for future ticks, NaN force, 1e6 N (flood)",
             "each ignored (not the controller's), counted; the controller keeps the table",
             lambda: publish(cmd_pub, [cmd(tick=k() + 2 + i, force=[float("nan"), 1e6][i % 2]) for i in range(5000)]),
             CMD_KEYS, 5000, comp=SIM, need=("commands from another node", 5000))

        # The end: the run ends, nothing died, the table stayed inside the window.
        ended = g.wait(lambda: latest["done"] is not None, max(5.0, timeout_s - (time.time() - t_start)))
        import rosnode
        nodes = rosnode.get_node_names()
        missing = [n for n in ("/table_sim", "/controller", "/evaluator") if n not in nodes]
        with g.lock:
            mx = g.max_abs_x
        cat.add("run_end_fields", "all of the above in one lock-step run",
                "the run ends (sim/evaluation_done), every node alive, |table| < 0.2 m",
                "ended %s; nodes missing %s; max|x| %.3g mm" % (ended, missing or "none", mx * 1e3),
                ended and not missing and mx < ac.TRAVEL_WINDOW_M)
        cat.finish(self, results_file)


if __name__ == "__main__":
    rospy.init_node("attack_fields_checker")
    rostest.rosrun("poi_motion", "attack_fields_checker", AttackFields, sys.argv)
