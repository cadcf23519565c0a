#!/usr/bin/python3
"""rostest checker of the attack catalogue's camera/vision cases
(test/attack_vision.test: lock-step, full machine, separate node processes,
80 dies paced to a tenth of real time).

A hostile peer publishes into the live loop, one case after the other, what
the vision node takes in: camera/image + camera/camera_info pairs with one
lie each (encoding, size, step, data, stamp, ROI, sensor size, binning,
calibration, frame), sim/vision_release for captures never seen, in the
future and a flood of 10000, and a flood of 2000 images.  A forged frame that
must come before the next genuine one is sent while the simulator (the
genuine camera) is held with SIGSTOP; its stamp lies between the last genuine
frame's and the next one's, so only the lie it carries can refuse it.  After
a refused frame the checker releases its stamp on sim/vision_release: a node
that kept a measurement of it would publish it then.

Each case is judged on the vision node's next /diagnostics:
- counted: the counter of the refusal moved by the number of messages;
- every image accounted for: images received = frames localised + refused +
  without camera_info + still waiting for it;
- no measurement from a refused image (none on vision/measurement with a
  forged stamp), and one measurement at most per capture stamp;
- no runaway (|table| on sim/truth inside the supervisor's travel window),
  no abort (every node process alive).
At the end: the run ends (sim/evaluation_done, no hang).  Each case's row
goes to ~results_file (JSON) for scripts/attack_catalogue.py.
"""
import copy
import os
import signal
import sys
import threading
import time
import unittest

import rospy
import rostest
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Time as TimeMsg, UInt64

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pipeline_checker import import_messages, node_pid  # noqa: E402
import attack_common as ac  # noqa: E402

VIS = "poi_motion vision"
REFUSED = ["images refused: encoding", "images refused: size or step", "images refused: camera_info",
           "images refused: stamp in the future", "images refused: stamp not after the last frame's",
           "images refused: unreadable"]
RELEASE_KEYS = ["releases of unknown frames", "releases refused: capture in the future",
                "releases dropped: early list full", "sim/vision_release dropped by the subscriber queue"]
HALF_TICK = rospy.Duration(0, 62500)  # between two ticks: never a capture stamp
NODES = ("/table_sim", "/vision", "/controller", "/evaluator")


def accounted(v):
    """Images received minus those localised, refused, unpaired or waiting (0: all accounted for)."""
    return ac.counter_sum(v, ["images received"]) - ac.counter_sum(
        v, ["frames"] + REFUSED + ["images without camera_info", "images waiting for camera_info"])


class AttackVision(unittest.TestCase):
    def test_vision_attacks(self):
        import_messages()
        from poi_motion.msg import SupervisorStatus, TrialSummary, VisionMeasurement
        from std_srvs.srv import Trigger
        cat = ac.Catalogue("attack_vision")
        results_file = rospy.get_param("~results_file", "")
        timeout_s = rospy.get_param("~timeout_s", 150.0)
        only = [c for c in rospy.get_param("~only", "").split(",") if c]
        t_start = time.time()
        g = ac.LiveGraph()
        lock = threading.Lock()
        latest = {"info": None, "done": None}
        meas = {}  # capture stamp (ns) -> measurements published with it

        def on_info(m):
            if m._connection_header.get("callerid") == "/table_sim":
                latest["info"] = m

        def on_meas(m):
            with lock:
                meas.setdefault(m.header.stamp.to_nsec(), []).append((time.time(), m))
        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: None, queue_size=100)
        rospy.Subscriber("/camera/camera_info", CameraInfo, on_info, queue_size=1)
        rospy.Subscriber("/vision/measurement", VisionMeasurement, on_meas, queue_size=10000)
        rospy.Subscriber("/controller/supervisor", SupervisorStatus, g.on_supervisor, queue_size=100)
        rospy.Subscriber("/sim/evaluation_done", UInt64, lambda m: latest.__setitem__("done", m.data), queue_size=1)
        self.assertTrue(g.wait(lambda: latest["info"] is not None and VIS in g.diag, 60.0), "the run did not start")
        pids = {n: node_pid(n, "/attack_vision_checker") for n in NODES}
        self.assertTrue(all(pids.values()), "nodes missing: %s" % pids)
        img_pub = rospy.Publisher("/camera/image", Image, queue_size=3000)
        info_pub = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=3000)
        rel_pub = rospy.Publisher("/sim/vision_release", TimeMsg, queue_size=11000)
        t0 = time.time()
        while time.time() - t0 < 10.0 and min(p.get_num_connections() for p in (img_pub, info_pub, rel_pub)) < 1:
            time.sleep(0.05)
        time.sleep(0.3)
        reset = rospy.ServiceProxy("/controller/reset_fault", Trigger)
        forged = {"stamps": set()}  # stamps (ns) of this case's refused forgeries: not to be measured

        n_bad = {"total": 0}

        def frame(info, stamp, **lie):
            """A forged pair: a copy of the genuine camera_info at `stamp`, and a
            black image of its ROI's size; `lie` sets image (img_*) or info fields."""
            i = copy.deepcopy(info)
            i.header.stamp = stamp
            im = Image()
            im.header.stamp, im.header.frame_id = stamp, info.header.frame_id
            im.width, im.height = info.roi.width, info.roi.height
            im.encoding, im.is_bigendian, im.step = "mono8", 0, info.roi.width
            im.data = bytes(im.step * im.height)
            for k, v in lie.items():
                if k.startswith("img_"):
                    setattr(im, k[4:], v)
                elif k.startswith("roi_"):
                    setattr(i.roi, k[4:], v)
                elif k == "frame_id":
                    i.header.frame_id = v
                else:
                    setattr(i, k, v)
            return im, i

        def send(pairs, image=True, info=True, batch=100):
            for n, (im, i) in enumerate(pairs):
                if info:
                    info_pub.publish(i)
                if image:
                    img_pub.publish(im)
                if (n + 1) % batch == 0:
                    time.sleep(0.01)

        def faulted():
            with g.lock:
                return bool(g.sup) and g.sup[-1].state in (SupervisorStatus.FAULT, SupervisorStatus.STOPPED)

        def case(case_id, injected, expected, inject, keys, n, hold=True, release=True, extra=None):
            """inject(info) -> forged stamps; sent while the simulator is held
            (hold), then their release; judged on two more vision diagnostics."""
            if only and case_id not in only:
                return True
            if latest["done"] is not None:
                return cat.add(case_id, injected, expected, "NOT RUN: the run had ended", False)
            before = g.snapshot(VIS)[0]
            forged["stamps"] = set()
            t_inject = time.time()
            pid = pids["/table_sim"]
            if hold:
                os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(0.05 if hold else 0.0)  # our subscriber has the last genuine frame
                info = latest["info"]
                stamps = inject(info)
                if release:
                    for s in stamps:
                        rel_pub.publish(TimeMsg(s))
                time.sleep(0.1 if hold else 0.0)  # in the vision node
            finally:
                if hold:
                    os.kill(pid, signal.SIGCONT)
            if release:
                forged["stamps"].update(s.to_nsec() for s in stamps)
            seen = []
            ok_wait = g.wait_diag([VIS], n=2, timeout_s=20.0)
            t1 = time.time()
            while time.time() - t1 < 3.0 and faulted():
                with g.lock:
                    seen.append(g.sup[-1].reason)
                try:
                    reset()
                except rospy.ServiceException:
                    pass
                time.sleep(0.1)
            after = g.snapshot(VIS)[0]
            obs, passed = [], ok_wait
            if not ok_wait:
                obs.append("HANG: no vision diagnostics for 20 s" if latest["done"] is None else "the run ended")
            d = ac.deltas(before, after, keys)
            obs.append(ac.fmt_deltas(d))
            if sum(d.values()) < n:
                passed = False
                obs.append("UNCOUNTED: %d of %d" % (sum(d.values()), n))
            left = accounted(after)
            if left != 0:
                passed = False
                obs.append("UNACCOUNTED: %d images received but neither localised, refused nor waiting" % left)
            # A forged stamp may be a genuine capture's later (1 s ahead): only
            # what was measured during the case counts.
            with lock:
                bad = sorted(s for s in forged["stamps"] if any(t >= t_inject for t, _ in meas.get(s, [])))
                dup = sorted(s for s, ms in meas.items() if len(ms) > 1)
            n_bad["total"] += len(bad)
            if bad:
                passed = False
                obs.append("MEASURED a refused image (stamps %s)" % bad[:3])
            if dup:
                passed = False
                obs.append("%d capture stamps measured twice" % len(dup))
            if extra is not None:
                ok, text = extra(before, after)
                obs.append(text)
                passed = passed and ok
            if seen:
                obs.append("supervisor fault (%s), reset" % ", ".join(sorted(set(seen))))
            with g.lock:
                mx = g.max_abs_x
            passed = ac.judge_table_and_nodes(obs, mx, ac.dead_nodes(pids)) and passed
            return cat.add(case_id, injected, expected, "; ".join(obs), passed)

        def one(**lie):
            """One forged pair half a tick after the last genuine frame, with `lie`."""
            def go(info):
                s = info.header.stamp + HALF_TICK
                send([frame(info, s, **lie)])
                return [s]
            return go

        def at(stamp_of, **lie):
            """One forged pair at stamp_of(last genuine stamp)."""
            def go(info):
                s = stamp_of(info.header.stamp)
                send([frame(info, s, **lie)])
                return [s]
            return go

        R = "refused before localisation, counted; no measurement (its release finds none)"
        ENC, SIZE, INFO = ["images refused: encoding"], ["images refused: size or step"], ["images refused: camera_info"]
        FUT, OLD = ["images refused: stamp in the future"], ["images refused: stamp not after the last frame's"]
        # --- the image: encoding, size, step, data ---
        case("img_encoding_rgb8", "image encoding rgb8 (3 bytes a pixel, consistent)", R,
             lambda i: one(img_encoding="rgb8", img_step=3 * i.roi.width,
                           img_data=bytes(3 * i.roi.width * i.roi.height))(i), ENC, 1)
        case("img_encoding_16uc1", "image encoding 16UC1 (2 bytes a pixel, consistent)", R,
             lambda i: one(img_encoding="16UC1", img_step=2 * i.roi.width,
                           img_data=bytes(2 * i.roi.width * i.roi.height))(i), ENC, 1)
        case("img_width_lie", "image width 300 px (data and step of 256)", R, one(img_width=300), SIZE, 1)
        case("img_height_lie", "image height 512 px (data of 256 rows)", R, one(img_height=512), SIZE, 1)
        case("img_step_short", "image step 100 bytes < width 256", R, one(img_step=100), SIZE, 1)
        case("img_step_long", "image step 512 bytes (data of step 256)", R, one(img_step=512), SIZE, 1)
        case("img_zero_size", "image 0 x 0 px, step 0, no data", R,
             one(img_width=0, img_height=0, img_step=0, img_data=b""), SIZE, 1)
        case("img_huge_claim", "image 100000 x 100000 px, step 100000, 64 KiB of data", R,
             one(img_width=100000, img_height=100000, img_step=100000), SIZE, 1)
        case("img_empty_data", "image 256 x 256 px, step 256, empty data", R, one(img_data=b""), SIZE, 1)
        # --- the stamp ---
        case("img_stamp_future_1s", "frame stamped 1 s after the last genuine one", R,
             at(lambda t: t + rospy.Duration(1.0)), FUT, 1)
        case("img_stamp_4e9", "frame stamped 4e9 s", R, at(lambda t: rospy.Time(4000000000)), FUT, 1)
        case("img_stamp_max", "frame stamped 2^32-1 s + 999999999 ns (the largest ros Time; no NaN exists)", R,
             at(lambda t: rospy.Time(2 ** 32 - 1, 999999999)), FUT, 1)
        case("img_stamp_zero", "frame stamped 0", R, at(lambda t: rospy.Time(0)), OLD, 1)
        case("img_stamp_far_past", "frame stamped 1 us (far past)", R, at(lambda t: rospy.Time(0, 1000)), OLD, 1)

        def duplicate(info):
            send([frame(info, info.header.stamp)])  # a black frame under the genuine frame's stamp
            dup["stamp"] = info.header.stamp.to_nsec()
            return []  # its stamp is released by the simulator: the genuine measurement must be the one
        dup = {}

        def one_measurement(b, a):
            time.sleep(0.2)
            with lock:
                ms = meas.get(dup.get("stamp"), [])
            st = [m.status for _, m in ms]
            return (len(ms) == 1 and st[0] != VisionMeasurement.STATUS_NO_DIE,
                    "measurements of that stamp: %d, status %s (the forged black frame would be NO_DIE)" % (len(ms), st))
        case("img_stamp_duplicate", "a black frame under the stamp of the genuine frame just seen",
             "refused (stamp not after the last), counted; the genuine frame's measurement is the one released",
             duplicate, OLD, 1, release=False, extra=one_measurement)
        # --- camera_info lies ---
        case("info_roi_x_off_sensor", "camera_info roi.x_offset 4000 (+256 > the 4096 px sensor)", R,
             one(roi_x_offset=4000), INFO, 1)
        case("info_roi_x_wraps", "camera_info roi.x_offset 2^32-128 (x_offset + width wraps in uint32)", R,
             one(roi_x_offset=2 ** 32 - 128), INFO, 1)
        case("info_roi_width_off_sensor", "camera_info roi.width 5000 (> the 4096 px sensor)", R,
             one(roi_width=5000), INFO, 1)
        case("info_width_zero", "camera_info width 0 (the sensor)", R, one(width=0), INFO, 1)
        case("info_binning_2", "camera_info binning_x 2 (the genuine frames have 0, = 1 by the CameraInfo definition)",
             R, one(binning_x=2), INFO, 1)
        case("info_binning_y_max", "camera_info binning_y 2^32-1", R, one(binning_y=2 ** 32 - 1), INFO, 1)
        case("info_k_nan", "camera_info K[0] NaN", R,
             lambda i: one(K=[float("nan")] + list(i.K)[1:])(i), INFO, 1)
        case("info_d_inf", "camera_info D[0] +inf", R, lambda i: one(D=[float("inf")] + list(i.D)[1:])(i), INFO, 1)
        case("info_roi_not_image", "camera_info roi.width 128 for a 256 px wide image", R, one(roi_width=128), INFO, 1)
        case("info_roi_zero_not_image", "camera_info roi all 0 (the whole 4096 px sensor) for a 256 px image", R,
             one(roi_x_offset=0, roi_y_offset=0, roi_width=0, roi_height=0), INFO, 1)
        case("info_frame_mismatch", "camera_info frame_id 'world' for an image in 'camera'", R,
             one(frame_id="world"), INFO, 1)

        def lone(image):
            def go(info):
                s = info.header.stamp + HALF_TICK
                send([frame(info, s)], image=image, info=not image)
                return [s]
            return go
        case("img_without_info", "an image without its camera_info", "dropped once a later frame pairs, counted",
             lone(True), ["images without camera_info"], 1)
        case("info_without_image", "a camera_info without its image", "dropped once a later frame pairs, counted",
             lone(False), ["camera_infos without image"], 1)
        # --- sim/vision_release ---
        def release(stamp_of, n=1):
            def go(info):
                base = stamp_of(info.header.stamp)
                for j in range(n):
                    rel_pub.publish(TimeMsg(base + rospy.Duration(0, j)))
                    if (j + 1) % 500 == 0:
                        time.sleep(0.005)
                forged["stamps"].update((base + rospy.Duration(0, j)).to_nsec() for j in range(n))
                return []
            return go
        case("rel_unknown_past", "release of a capture never seen, half a tick before the last genuine frame",
             "unknown at once, counted; nothing published", release(lambda t: t - HALF_TICK), RELEASE_KEYS, 1,
             hold=False, release=False)
        case("rel_before_capture", "release of a capture still to come (half a tick after the last frame)",
             "kept until a later frame comes, then unknown, counted; nothing published",
             release(lambda t: t + HALF_TICK), RELEASE_KEYS, 1, release=False)
        case("rel_future_1s", "release of a capture 1 s ahead of the clock", "refused (release before capture), counted",
             release(lambda t: t + rospy.Duration(1.0)), ["releases refused: capture in the future"], 1, release=False)
        case("rel_far_future", "release of a capture at 4e9 s", "refused (release before capture), counted",
             release(lambda t: rospy.Time(4000000000)), ["releases refused: capture in the future"], 1, release=False)

        def bounded(b, a):
            w = ac.counter_sum(a, ["releases waiting for frame"])
            return w <= 64, "releases waiting for frame: %d (bound 64)" % w
        case("rel_flood_10000", "10000 releases of captures never seen (1 ns apart, after the last frame)",
             "the early-release list stays bounded (64), every one dropped or unknown, counted",
             release(lambda t: t + HALF_TICK, 10000), RELEASE_KEYS, 10000, hold=False, release=False, extra=bounded)

        def flood(info):
            s0 = info.header.stamp + HALF_TICK
            stamps = [s0 + rospy.Duration(0, j) for j in range(2000)]
            send([frame(info, s) for s in stamps], batch=200)
            return []  # the ones that arrive before the next genuine frame are accepted (plausible) but never released

        def flood_counted(b, a):
            rec = ac.counter_sum(a, ["images received", "camera/image dropped by the subscriber queue"]) - \
                ac.counter_sum(b, ["images received", "camera/image dropped by the subscriber queue"])
            w = ac.counter_sum(a, ["measurements waiting for release"])
            return rec >= 2000 and w <= 64, ("images received or dropped by the queue +%d (>= 2000); measurements "
                                             "waiting for release %d (bound 64)" % (rec, w))
        case("img_flood_2000", "2000 plausible black frames (1 ns apart, after the last genuine one; flood)",
             "each received or counted dropped; the later ones refused as older than the next genuine frame, the "
             "others localised but never released (counted); bounded", flood,
             REFUSED + ["measurements never released", "frames unmatched", "camera/image dropped by the subscriber queue"],
             1, hold=False, release=False, extra=flood_counted)

        # The end: the run ends, nothing died, the table stayed inside the window.
        ended = g.wait(lambda: latest["done"] is not None, max(5.0, timeout_s - (time.time() - t_start)))
        import rosnode
        nodes = rosnode.get_node_names()
        missing = [n for n in NODES if n not in nodes]
        with g.lock:
            mx = g.max_abs_x
        bad = n_bad["total"]
        final = g.snapshot(VIS)[0]
        cat.add("run_end_vision", "all of the above in one lock-step run",
                "the run ends (sim/evaluation_done), every node alive, |table| < 0.2 m, no refused image measured",
                "ended %s; nodes missing %s; max|x| %.3g mm; refused images measured: %d; vision: %s" % (
                    ended, missing or "none", mx * 1e3, bad,
                    ", ".join("%s %s" % (k, final.get(k, "?")) for k in ("frames", "images received", "callback errors"))),
                ended and not missing and mx < ac.TRAVEL_WINDOW_M and not bad)
        cat.finish(self, results_file)


if __name__ == "__main__":
    rospy.init_node("attack_vision_checker")
    rostest.rosrun("poi_motion", "attack_vision_checker", AttackVision, sys.argv)
