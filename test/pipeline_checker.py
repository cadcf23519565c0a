#!/usr/bin/python3
"""rostest checker of the whole pipeline (lock-step, full machine, several dies).

The ROS run and the single-process runner (poi_run, same scenario and seed)
are the same computation: every tick's estimate, command, reference, offset
and its sigma, the true die position and every processed frame's innovation
and NIS are compared bit for bit over every die, and so are the per-die SSE,
MAE and settling time.  No tolerance: the lock-step loop feeds the same
doubles through the same core code in the same order, and both sides carry
all 17 digits (the bag holds float64; poi_run --mat writes the doubles and
--json prints %.17g).  A NaN or inf fails, on either side.

The bag then goes through poi_replay: with the recorded settings it gives a
0 m gap; --set and --grid change its numbers; --write-best writes the argmin
of the objective; and its NIS and whiteness figures equal the ones
recomputed here from poi_run's innovations.
"""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np
import rospy
import rostest

# Every subprocess this checker starts: poi_run and poi_replay on three dies
# take well under a second; a shared machine may be 100x slower, not 1000x.
SUBPROCESS_TIMEOUT_S = 120


def import_messages():
    """The generated Python messages (scripts/poi_motion_msgs.py finds them
    in the devel space even where catkin's test environment does not put
    them on the path); returns TrialSummary, and poi_motion.msg imports."""
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
    from poi_motion_msgs import message_module
    return message_module().TrialSummary


def node_pid(name, caller):
    """The pid of the process now registered as node `name` (None: none is)."""
    import xmlrpc.client
    import rosgraph
    import rosnode
    try:
        api = rosnode.get_api_uri(rosgraph.Master(caller), name, skip_cache=True)
        if not api:
            return None
        code, _, pid = xmlrpc.client.ServerProxy(api).getPid(caller)
        return pid if code == 1 else None
    except (OSError, xmlrpc.client.Error, rosnode.ROSNodeIOException):
        return None


def run(args):
    return subprocess.run(args, check=True, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S).stdout


def by_tick(msgs, what):
    """{tick: message}, one message per tick."""
    out = {}
    for m in msgs:
        if m.tick in out:
            raise AssertionError("%s: two messages for tick %d" % (what, m.tick))
        out[m.tick] = m
    return out


def die_position(truth, die):
    """The true world x of 1-based die `die` in a SimTruth's window of dies."""
    i = int(die) - truth.first_die
    if not 0 <= i < len(truth.die_position_m):
        raise AssertionError("tick %d: die %d is not in the truth's window %d..%d" % (
            truth.tick, die, truth.first_die, truth.first_die + len(truth.die_position_m) - 1))
    return truth.die_position_m[i]


def replay_rows(path):
    """poi_replay --csv: one dict per setting, numbers as floats (17 digits)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in r:
            if k != "setting":
                r[k] = float(r[k]) if r[k] != "" else None
    return rows


def figures_of(row):
    """What a replay row says about a setting (everything but its label)."""
    return tuple(row[k] for k in ("mae_m", "offset_error_rms_m", "nis_mean", "nis_outside", "max_autocorr",
                                  "autocorr_bound", "fused", "gated"))


def assert_reproduces(test, row):
    """The recorded settings reproduce the recorded estimates: the gap is a
    finite 0 (a NaN gap fails here, as it must)."""
    gap = row["max_recorded_gap_m"]
    test.assertIsNotNone(gap, "the replay found no recorded estimates")
    test.assertTrue(math.isfinite(gap), "replay gap %r m: non-finite estimates" % gap)
    test.assertEqual(gap, 0.0, "replay gap %r m" % gap)


class Pipeline(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        TrialSummary = import_messages()
        from std_msgs.msg import UInt64
        cls.poi_run = rospy.get_param("~poi_run")
        cls.poi_replay = os.path.join(os.path.dirname(cls.poi_run), "poi_replay")
        cls.scenario = rospy.get_param("~scenario_file")
        cls.bag = rospy.get_param("~bag")
        cls.tmp = tempfile.TemporaryDirectory()
        rows = []
        from poi_motion.msg import PlaceDiesActionResult
        cls.action_results = []
        rospy.Subscriber("/controller/place_dies/result", PlaceDiesActionResult, cls.action_results.append,
                         queue_size=10)
        rospy.Subscriber("/sim/trial_summary", TrialSummary, rows.append, queue_size=100)
        timeout = rospy.get_param("~timeout_s", 200.0)
        t0 = time.time()
        while not (rows and rows[-1].last) and time.time() - t0 < timeout and not rospy.is_shutdown():
            time.sleep(0.05)
        if not (rows and rows[-1].last):
            raise AssertionError("no final trial summary within %.0f s" % timeout)
        cls.closed = rospy.wait_for_message("/recorder/closed", UInt64, timeout=60).data

        # poi_run: the per-die figures (JSON) and the whole series at full precision (.mat).
        import scipy.io
        mat = os.path.join(cls.tmp.name, "series.mat")
        cls.ref = json.loads(run([cls.poi_run, cls.scenario, "--machine", "full", "--seed", "1", "--json",
                                  "--mat", mat]))["variants"][0]
        cls.series = {k: v.ravel() for k, v in scipy.io.loadmat(mat).items() if not k.startswith("__")}

        import rosbag
        with rosbag.Bag(cls.bag) as bag:
            info = bag.get_type_and_topic_info().topics
            cls.counts = {t: info[t].message_count for t in info}
            msgs = {t: [] for t in ("/encoder", "/command", "/state_estimate", "/sim/truth", "/vision/measurement",
                                    "/sim/trial_summary", "/controller/task")}
            for topic, m, _ in bag.read_messages(topics=list(msgs)):
                msgs[topic].append(m)
        cls.msgs = msgs
        # Every die's summary: the bag has them all (the recorder is a summary
        # listener the simulator waits for; this checker may subscribe after
        # the first dies, and gets only the latched last one live).
        cls.summaries = msgs["/sim/trial_summary"]
        if not (cls.summaries and cls.summaries[-1].last and cls.summaries[-1].die == rows[-1].die):
            raise AssertionError("the bag's trial summaries end with die %s, the live one is die %d" % (
                cls.summaries[-1].die if cls.summaries else None, rows[-1].die))
        cls.live_last = rows[-1]

    @classmethod
    def nominal(cls, die):
        """The nominal offset -(die - 1) pitch of a 1-based die (the job's layout)."""
        import yaml
        with open(cls.scenario) as f:
            doc = yaml.safe_load(f) or {}
        dies = doc.get("dies") or {}
        # As the scenario parser does: the default is the literal 220e-6 m, a
        # file's value is read in um and scaled.
        pitch_m = dies["pitch_um"] * 1e-6 if "pitch_um" in dies else 220e-6
        return -(int(die) - 1) * pitch_m

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    # -- the topic contract --------------------------------------------------

    def test_no_truth_outside_sim_and_no_plan_in_sensors(self):
        import contract_check
        n = contract_check.assert_no_truth_outside_sim(self)
        print("topic contract: %d topics outside sim/ carry no truth; sensor topics carry no plan" % n)

    # -- the bag is complete ------------------------------------------------

    def test_bag_has_one_message_per_tick(self):
        """No message lost at 8 kHz: one message per tick on every per-tick
        topic and one per frame on the camera topics."""
        print("bag %s: %d messages: %s" % (self.bag, self.closed, ", ".join(
            "%s %d" % (t, n) for t, n in sorted(self.counts.items()))))
        self.assertEqual(sum(self.counts.values()), self.closed)
        n_ticks = len(self.series["t_s"])
        frames = sum(m.frames for m in self.summaries)
        self.assertEqual([m.tick for m in self.msgs["/encoder"]], list(range(n_ticks)))
        for topic in ("/encoder", "/command", "/state_estimate", "/clock", "/tf"):
            self.assertEqual(self.counts.get(topic), n_ticks, topic)
        # The truth of every tick and the end state after the last.
        self.assertEqual(self.counts.get("/sim/truth"), n_ticks + 1)
        # The controller says when it begins each die of its job.
        tasks = self.msgs["/controller/task"]
        self.assertEqual([t.die for t in tasks], list(range(1, len(self.summaries) + 1)))
        self.assertEqual([t.tick for t in tasks], [int(np.flatnonzero(self.series["die"] == t.die)[0]) for t in tasks])
        for topic in ("/camera/camera_info", "/camera/image", "/vision/measurement", "/vision/ack", "/sim/vision_release"):
            self.assertEqual(self.counts.get(topic), frames, topic)
        self.assertEqual(self.counts.get("/sim/trial_summary"), len(self.summaries))

    # -- ROS == poi_run ------------------------------------------------------

    def assert_same_series(self, name, ros, ref):
        """Bit for bit and finite: the first mismatch is reported with its tick."""
        ros, ref = np.asarray(ros, dtype=float), np.asarray(ref, dtype=float)
        self.assertEqual(ros.shape, ref.shape, name)
        bad = np.flatnonzero(~np.isfinite(ros))
        self.assertEqual(bad.size, 0, "%s: ROS value %r at tick %s" % (name, ros[bad[:1]], bad[:1]))
        bad = np.flatnonzero(~np.isfinite(ref))
        self.assertEqual(bad.size, 0, "%s: poi_run value %r at tick %s" % (name, ref[bad[:1]], bad[:1]))
        diff = np.flatnonzero(ros != ref)
        if diff.size:
            k = diff[0]
            self.fail("%s differs at %d of %d ticks, first at tick %d: ROS %.17g, poi_run %.17g (relative %.3g)" % (
                name, diff.size, ros.size, k, ros[k], ref[k], abs(ros[k] - ref[k]) / max(abs(ref[k]), 1e-300)))

    def test_series_equal_poi_run_tick_by_tick(self):
        s = self.series
        n = len(s["t_s"])
        enc = by_tick(self.msgs["/encoder"], "/encoder")
        cmd = by_tick(self.msgs["/command"], "/command")
        est = by_tick(self.msgs["/state_estimate"], "/state_estimate")
        truth = by_tick(self.msgs["/sim/truth"], "/sim/truth")
        for what, d in (("/encoder", enc), ("/command", cmd), ("/state_estimate", est)):
            self.assertEqual(sorted(d), list(range(n)), what + ": not one message per tick 0..%d" % (n - 1))
        self.assertEqual(sorted(truth), list(range(n + 1)), "/sim/truth: ticks 0..%d and the end state" % (n - 1))
        ticks = range(n)
        self.assertGreater(len(set(s["die"])), 1, "the scenario should have several dies")
        # The encoder carries what it knows, the position; the die each tick
        # belongs to is the controller's job (die i from tick (i-1) N), so the
        # encoder's view of the die adds that die's nominal offset.
        self.assert_same_series("z_encoder_die_m", [enc[k].position_m + self.nominal(s["die"][k]) for k in ticks],
                                s["z_encoder_die_m"])
        self.assert_same_series("z_true_m (sim/truth)", [die_position(truth[k], s["die"][k]) for k in ticks],
                                s["z_true_m"])
        self.assert_same_series("z_hat_m (state_estimate)", [est[k].z_hat_m for k in ticks], s["z_hat_m"])
        self.assert_same_series("u_n (command)", [cmd[k].force_n for k in ticks], s["u_n"])
        self.assert_same_series("u_n (state_estimate)", [est[k].force_n for k in ticks], s["u_n"])
        self.assert_same_series("ff_n (state_estimate)", [est[k].feedforward_n for k in ticks], s["ff_n"])
        self.assert_same_series("r_m (state_estimate)", [est[k].reference_m for k in ticks], s["r_m"])
        self.assert_same_series("offset_hat_m", [est[k].bias_m for k in ticks], s["offset_hat_m"])
        # poi_run writes sqrt(P(2,2)); IEEE sqrt is correctly rounded in both.
        self.assert_same_series("offset_sigma_m", [math.sqrt(est[k].covariance[8]) for k in ticks],
                                s["offset_sigma_m"])
        self.assert_same_series("mode", [est[k].mode for k in ticks], s["mode"])
        # Not compared: acc_poi_m_per_s2 (the simulator publishes the
        # accelerometer only with ~publish_accelerometer; see table_sim_ros.cpp).

        # Frames: released at the same ticks with the same positions and capture
        # times; the filter processed a frame at the same ticks, with the same
        # innovation and NIS (state_estimate carries the last frame's).
        h = s["t_s"][1]  # = 1 * h_encoder, the double poi_run multiplies by
        # A measurement is fused at the first tick whose state estimate counts
        # it as received (the controller fuses on arrival).
        received = [est[k].measurements_received for k in ticks]
        self.assertEqual(received, sorted(received), "measurements_received must not decrease")
        self.assertEqual(received[-1], len(self.msgs["/vision/measurement"]))
        released = {}
        for i, m in enumerate(self.msgs["/vision/measurement"]):
            k = next(t for t in ticks if received[t] > i)
            self.assertEqual(m.status, m.STATUS_FOUND, "tick %d: localiser status %d" % (k, m.status))
            self.assertNotIn(k, released, "two measurements fused at tick %d" % k)
            released[k] = m
        vision_ticks = np.flatnonzero(np.isfinite(s["vision_m"]))
        self.assertEqual(sorted(released), list(vision_ticks), "release ticks")
        # The measurement is in the camera frame; the camera's origin is world x 0.
        self.assert_same_series("vision_m", [0.0 + released[k].x_m for k in vision_ticks], s["vision_m"][vision_ticks])
        self.assert_same_series("vision_capture_s", [round(released[k].header.stamp.to_sec() / h) * h
                                                     for k in vision_ticks],
                                s["vision_capture_s"][vision_ticks])
        processed = np.flatnonzero(np.isfinite(s["innovation_m"]))
        self.assertEqual(len(processed), self.ref["diagnostics"]["frames_fused"] + self.ref["diagnostics"]["frames_gated"])
        self.assert_same_series("innovation_m", [est[k].innovation_m for k in processed], s["innovation_m"][processed])
        self.assert_same_series("nis", [est[k].nis for k in processed], s["nis"][processed])
        print("ROS equals poi_run bit for bit over %d dies, %d ticks, %d frames" % (
            len(set(s["die"])), n, len(processed)))

    def test_die_figures_equal_poi_run(self):
        """SSE, MAE and settling time per die: the simulator's TrialSummary equals
        poi_run's figures exactly (poi_run prints x * 1e6 with 17 digits, so the
        same product of the ROS double is the same double), and the MAE is the
        mean |z - z^| over the die's ticks of the recorded series, summed in
        tick order as compute_die_metrics does."""
        ref = self.ref["single"]
        self.assertEqual([m.die for m in self.summaries], list(range(1, len(ref) + 1)))
        self.assertEqual(len(self.summaries), len(ref))
        self.assertGreater(len(ref), 1)
        live, bagged = self.live_last, self.summaries[-1]
        # NaN (a die that never settled) is equal to NaN here: the same message, live and bagged.
        def fields(m):
            return tuple("nan" if isinstance(x, float) and math.isnan(x) else x
                         for x in (m.die, m.sse_m, m.mae_m, m.st_s, m.frames))
        self.assertEqual(fields(live), fields(bagged), "live vs bagged summary")
        s = self.series
        est = by_tick(self.msgs["/state_estimate"], "/state_estimate")
        truth = by_tick(self.msgs["/sim/truth"], "/sim/truth")
        for m, r in zip(self.summaries, ref):
            print("die %d: ROS SSE %.17g m MAE %.17g m ST %.6g ms; poi_run SSE %s um MAE %s um ST %s ms" % (
                m.die, m.sse_m, m.mae_m, m.st_s * 1e3, r["sse_um"], r["mae_um"], r["st_ms"]))
            self.assertEqual(m.die, r["die"])
            for v in (m.sse_m, m.mae_m):
                self.assertTrue(math.isfinite(v), "die %d: %r" % (m.die, v))
            self.assertEqual(m.sse_m * 1e6, r["sse_um"], "die %d SSE" % m.die)
            self.assertEqual(m.mae_m * 1e6, r["mae_um"], "die %d MAE" % m.die)
            # A die that never settles (inside +-1 um to its end: the faithful
            # camera's per-die error can keep it out) is NaN here and null in
            # poi_run's JSON; otherwise the same double.
            if r["st_ms"] is None:
                self.assertTrue(math.isnan(m.st_s), "die %d: poi_run never settled, ROS %r" % (m.die, m.st_s))
            else:
                self.assertEqual(m.st_s * 1e3, r["st_ms"], "die %d settling time" % m.die)
            ticks = np.flatnonzero(s["die"] == m.die)
            for name, zt, zh in (("poi_run series", s["z_true_m"][ticks], s["z_hat_m"][ticks]),
                                 ("bag", [die_position(truth[k], m.die) for k in ticks],
                                  [est[k].z_hat_m for k in ticks])):
                total = 0.0
                for a, b in zip(zt, zh):
                    total += abs(a - b)
                self.assertEqual(total / len(ticks), m.mae_m, "die %d: MAE recomputed from the %s" % (m.die, name))

    def test_job_came_as_a_goal_and_its_result_is_the_controllers_view(self):
        """The launch sent the scenario's dies as an action goal; the result
        has one entry per die: the estimated end error (z_hat - target at the
        die's last tick, the poi_run series' value), a finite sigma and the
        frames fused."""
        deadline = time.time() + 30
        while not self.action_results and time.time() < deadline:
            time.sleep(0.05)
        self.assertTrue(self.action_results, "no controller/place_dies result")
        from actionlib_msgs.msg import GoalStatus
        res = self.action_results[-1]
        self.assertEqual(res.status.status, GoalStatus.SUCCEEDED, res.status.text)
        r, s = res.result, self.series
        n_dies = len(self.summaries)
        self.assertEqual(r.dies_done, n_dies)
        self.assertEqual(len(r.end_error_m), n_dies)
        for i in range(n_dies):
            last = int(np.flatnonzero(s["die"] == i + 1)[-1])
            self.assertEqual(r.end_error_m[i], s["z_hat_m"][last] - 220e-6, "die %d" % (i + 1))
            self.assertTrue(math.isfinite(r.end_sigma_m[i]) and r.end_sigma_m[i] > 0, r.end_sigma_m)
            self.assertEqual(r.frames_fused[i], self.ref["single"][i]["frames_fused"], "die %d" % (i + 1))
            self.assertEqual(r.flags[i], "", "die %d" % (i + 1))
        print("action result: %s" % ", ".join("die %d %+.4f +- %.4f um (%d frames)" % (
            i + 1, r.end_error_m[i] * 1e6, r.end_sigma_m[i] * 1e6, r.frames_fused[i]) for i in range(n_dies)))

    # -- replay --------------------------------------------------------------

    def replay(self, name, *args):
        out_csv = os.path.join(self.tmp.name, name + ".csv")
        out = run([self.poi_replay, "--bag", self.bag, "--scenario", self.scenario, "--csv", out_csv] + list(args))
        return out, replay_rows(out_csv)

    def test_replay_reproduces_the_recorded_estimates(self):
        out, rows = self.replay("recorded")
        print(out)
        self.assertEqual(len(rows), 1)
        assert_reproduces(self, rows[0])
        row = [l for l in out.splitlines() if "(the scenario's)" in l and "|" in l][0]
        self.assertTrue(row.rstrip().endswith("| 0 m"), row)
        # Its truth objective is the mean of the dies' MAE, which are the ROS run's.
        dies = [m.mae_m for m in self.summaries]
        self.assertEqual(rows[0]["mae_m"], sum(dies) / len(dies))
        self.assertEqual(rows[0]["fused"] + rows[0]["gated"], len(self.msgs["/vision/measurement"]))

    def test_replay_gap_assertion_fails_on_nan(self):
        """The same bag with one recorded estimate of the second die made NaN:
        poi_replay prints a NaN gap (it printed 0 m before) and the assertion
        above fails on it."""
        import rosbag
        corrupt = os.path.join(self.tmp.name, "nan.bag")
        die2 = [int(k) for k in np.flatnonzero(self.series["die"] == 2)]
        bad_tick = die2[len(die2) // 2]
        with rosbag.Bag(self.bag) as src, rosbag.Bag(corrupt, "w") as dst:
            for topic, m, t in src.read_messages(topics=["/encoder", "/command", "/state_estimate", "/sim/truth",
                                                         "/vision/measurement"]):
                if topic == "/state_estimate" and m.tick == bad_tick:
                    m.z_hat_m = float("nan")
                dst.write(topic, m, t)
        out_csv = os.path.join(self.tmp.name, "nan.csv")
        out = run([self.poi_replay, "--bag", corrupt, "--scenario", self.scenario, "--machine", "full",
                   "--csv", out_csv])
        rows = replay_rows(out_csv)
        self.assertTrue(math.isnan(rows[0]["max_recorded_gap_m"]), rows[0])
        self.assertIn("| nan m", out)
        with self.assertRaises(AssertionError):
            assert_reproduces(self, rows[0])

    def test_set_and_grid_change_the_numbers(self):
        _, (recorded,) = self.replay("recorded_again")
        # The recorded value of localizer.sigma_um (the default, 0.05 um) set
        # explicitly: the same numbers, the 0 m row.
        _, (same,) = self.replay("set_recorded", "--set", "localizer.sigma_um=0.05")
        self.assertEqual(figures_of(same), figures_of(recorded))
        assert_reproduces(self, same)
        # Other values: other estimates, other figures.
        for setting in ("localizer.sigma_um=0.2", "estimator.fusion=larsen", "estimator.gate_probability=0.6"):
            _, (other,) = self.replay("set_" + setting, "--set", setting)
            print("--set %s: %s" % (setting, other))
            self.assertGreater(other["max_recorded_gap_m"], 0.0, setting)
            self.assertNotEqual(other["mae_m"], recorded["mae_m"], setting)
            self.assertNotEqual(other["nis_mean"], recorded["nis_mean"], setting)

        sigmas, fusions = ("0.02", "0.05", "0.2"), ("repropagate", "larsen")
        best_file = os.path.join(self.tmp.name, "best.yaml")
        out, rows = self.replay("grid", "--grid", "localizer.sigma_um=" + ",".join(sigmas),
                                "--grid", "estimator.fusion=" + ",".join(fusions), "--write-best", best_file)
        print(out)
        labels = ["localizer.sigma_um=%s estimator.fusion=%s" % (s, f) for f in fusions for s in sigmas]
        self.assertEqual([r["setting"] for r in rows], labels)
        # Every combination gives its own numbers ...
        self.assertEqual(len({(r["mae_m"], r["nis_mean"]) for r in rows}), len(rows), rows)
        # ... and the recorded one is the scenario's row, with the 0 m gap.
        for r in rows:
            if r["setting"] == "localizer.sigma_um=0.05 estimator.fusion=repropagate":
                self.assertEqual(figures_of(r), figures_of(recorded))
                assert_reproduces(self, r)
            else:
                self.assertGreater(r["max_recorded_gap_m"], 0.0, r["setting"])
        self.check_best(out, rows, best_file, "truth", lambda r: r["mae_m"])

        # The objective that needs no ground truth picks its own argmin.
        best_file = os.path.join(self.tmp.name, "best_innovations.yaml")
        out, rows = self.replay("grid_innovations", "--objective", "innovations", "--grid",
                                "localizer.sigma_um=" + ",".join(sigmas), "--write-best", best_file)
        self.check_best(out, rows, best_file, "innovations", lambda r: abs(r["nis_mean"] - 1.0) + r["max_autocorr"])

    def check_best(self, out, rows, best_file, objective, score):
        """--write-best wrote the argmin of the objective over the rows: its
        settings in the scenario file, which poi_run loads as is."""
        import yaml
        scores = [score(r) for r in rows]
        self.assertTrue(all(math.isfinite(v) for v in scores), rows)
        best = rows[scores.index(min(scores))]
        self.assertEqual(scores.count(min(scores)), 1, "a tie: the argmin is not unique")
        self.assertIn("best (%s): %s\n" % (objective, best["setting"]), out)
        with open(best_file) as f:
            doc = yaml.safe_load(f)
        with open(self.scenario) as f:
            base = yaml.safe_load(f)
        for kv in best["setting"].split():
            key, value = kv.split("=")
            section, name = key.split(".")
            self.assertEqual(doc[section][name], yaml.safe_load(value), "%s in %s" % (key, best_file))
        self.assertEqual(doc["dies"], base["dies"])
        self.assertEqual(doc["seed"], base["seed"])
        loaded = json.loads(run([self.poi_run, best_file, "--machine", "full", "--json"]))["variants"][0]
        if "estimator.fusion" in best["setting"]:
            self.assertEqual(loaded["fusion"], doc["estimator"]["fusion"])
        print("best (%s): %s (score %.17g)" % (objective, best["setting"], min(scores)))

    def test_replay_nis_and_whiteness_figures(self):
        """NIS mean, share outside the chi-square(1) 95 % band and the largest
        autocorrelation of the normalised innovations at lags 1-5, recomputed
        here from poi_run's innovations (the ROS run's, bit for bit, see above):
        the replay's figures are these numbers exactly (the same sums in the
        same order; the band's ends from SciPy, not the replay's constants)."""
        from scipy.stats import chi2
        s = self.series
        processed = np.isfinite(s["innovation_m"])
        nu = [float(v) for v in s["innovation_m"][processed] / s["innovation_sigma_m"][processed]]
        nis = [float(v) for v in s["nis"][processed]]
        n = len(nu)
        self.assertGreater(n, 5)
        total = 0.0
        for v in nis:
            total += v
        nis_mean = total / n
        lo, hi = chi2.ppf(0.025, 1), chi2.ppf(0.975, 1)
        outside = sum(1 for v in nis if not lo <= v <= hi) / n
        mean = 0.0
        for v in nu:
            mean += v
        mean /= n
        var = 0.0
        for v in nu:
            var += (v - mean) * (v - mean)
        rho = []
        for lag in range(1, 6):
            c = 0.0
            for i in range(lag, n):
                c += (nu[i] - mean) * (nu[i - lag] - mean)
            rho.append(abs(c / var))
        bound = 1.96 / math.sqrt(n)
        # An independent formula for the same numbers: NumPy, another order of sums.
        d = np.asarray(nu) - np.mean(nu)
        rho_np = [abs(np.dot(d[lag:], d[:-lag]) / np.dot(d, d)) for lag in range(1, 6)]
        # Agreement to a few ulps of the sums of n terms: n * 2^-52 relative.
        self.assertTrue(np.allclose(rho, rho_np, rtol=n * np.finfo(float).eps, atol=0.0), (rho, rho_np))
        print("innovations %d: NIS mean %.6f, outside the band [%.6g, %.6g] %.1f %%, |rho| lags 1-5 %s "
              "vs bound %.4f (%s)" % (n, nis_mean, lo, hi, 100 * outside, " ".join("%.4f" % r for r in rho), bound,
                                     "white" if max(rho) <= bound else "not white"))

        _, (row,) = self.replay("nis")
        self.assertEqual(row["fused"] + row["gated"], n)
        self.assertEqual(row["nis_mean"], nis_mean)
        self.assertEqual(row["nis_outside"], outside)
        self.assertEqual(row["max_autocorr"], max(rho))
        self.assertEqual(row["autocorr_bound"], bound)

    # -- the fourth component ------------------------------------------------

    def test_rbf_ilc_nodelet_loaded(self):
        if not rospy.get_param("~nodelets", True):
            return
        # All four components in one manager: the RBF-ILC nodelet is up and listening.
        import rosgraph
        master = rosgraph.Master("/pipeline_checker")
        _, subs, _ = master.getSystemState()
        listeners = dict(subs).get("/trial/data", [])
        self.assertTrue(listeners, "no subscriber of /trial/data: the RBF-ILC nodelet did not load")


if __name__ == "__main__":
    rospy.init_node("pipeline_checker")
    rostest.rosrun("poi_motion", "pipeline_checker", Pipeline, sys.argv)
