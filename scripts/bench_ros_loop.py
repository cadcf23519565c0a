#!/usr/bin/python3
"""Benchmark of the ROS loop: lock-step ticks per second with one nodelet
manager and with separate node processes, their real-time factors, which hop
costs most, and the wall-clock mode's tick jitter.  Prints rows.

    scripts/bench_ros_loop.py [--dies N] [--repeats R]

Needs a built and sourced workspace (source install/setup.sh) and no ROS
master running: each run is its own roslaunch, which starts and stops one.

Lock-step speed is the simulator's own figure (its log line "X s simulated in
Y s wall"), measured from tick 0 to the last force.  The single-process runner
(poi_run, same scenario) gives what the computation alone costs, so the rest
of a ROS run's wall time is messaging:

  per tick   (synthetic machine): encoder -> controller -> command -> simulator,
             the round trip every tick waits for;
  per frame  (full machine, beyond the synthetic run and beyond poi_run's own
             rendering + localisation): camera/image + camera_info -> vision ->
             vision/measurement -> controller -> vision/ack -> simulator.
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile

LINE = re.compile(r"lock-step: ([0-9.]+) s simulated in ([0-9.]+) s wall")
H_ENCODER_S = 1.25e-4
H_VISION_S = 1e-3     # the benchmark scenario's frames (scenario_file)
ITERATION_S = 0.05    # and its iteration (the default)
OFFSETS = [20, 15, 10, 5, 0, 5, 10, 15]  # 5 um steps: neighbours never touch


def scenario_file(folder, dies, machine):
    path = os.path.join(folder, "bench_%s_%d.yaml" % (machine, dies))
    with open(path, "w") as f:
        f.write("name: \"ROS loop benchmark, %d dies\"\nseed: 1\nsimulation: {machine: %s}\n" % (dies, machine))
        f.write("dies: {offsets_um: [%s]}\n" % ", ".join(str(OFFSETS[i % len(OFFSETS)]) for i in range(dies)))
        f.write("sensors: {h_vision_ms: 1.0}\n")
    return path


def roslaunch(args, timeout=600):
    out = subprocess.run(["roslaunch", "poi_motion", "experiment.launch"] + args, capture_output=True, text=True,
                         timeout=timeout).stdout
    return out


def lockstep(scenario, machine, nodelets):
    out = roslaunch(["scenario:=" + scenario, "machine:=" + machine, "nodelets:=" + nodelets])
    m = LINE.search(out)
    if not m:
        sys.exit("bench_ros_loop: no lock-step summary in the roslaunch output:\n" + out[-3000:])
    return float(m.group(1)), float(m.group(2))


SPEED = re.compile(r"speed: .*\(([0-9.]+) ms for ([0-9.]+) ms simulated")


def poi_run_compute(poi_run, scenario, machine):
    """The single run's own compute time [s], as poi_run's "speed:" line says:
    from tick 0 to the last, like the simulator's lock-step figure.  (The
    process's wall time, start-up and scenario loading included, was used
    before and could exceed a short ROS run's: negative hop costs.)"""
    out = subprocess.run([poi_run, scenario, "--machine", machine], check=True, capture_output=True,
                         text=True).stdout
    m = SPEED.search(out)
    if not m:
        sys.exit("bench_ros_loop: no speed line in poi_run's output:\n" + out[-2000:])
    return float(m.group(1)) * 1e-3


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dies", type=int, default=40, help="dies per synthetic run (400 ticks each; default 40)")
    ap.add_argument("--full-dies", type=int, default=10, help="dies per full-machine run (default 10)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per row; the median is printed (default 5)")
    ap.add_argument("--poi-run", default=None, help="path of poi_run (default: beside this script)")
    a = ap.parse_args()
    poi_run = a.poi_run or os.path.join(os.path.dirname(os.path.abspath(__file__)), "poi_run")
    if not os.path.exists(poi_run):
        sys.exit("bench_ros_loop: no poi_run at %s (give --poi-run)" % poi_run)

    with tempfile.TemporaryDirectory() as tmp:
        rows = {}
        print("%-10s %-9s %6s %8s %9s %11s %9s" % ("machine", "layout", "dies", "ticks", "wall_s", "ticks_per_s",
                                                    "x_real"))
        for machine, dies in (("synthetic", a.dies), ("full", a.full_dies)):
            sc = scenario_file(tmp, dies, machine)
            for layout, nodelets in (("nodelets", "true"), ("nodes", "false")):
                runs = [lockstep(sc, machine, nodelets) for _ in range(a.repeats)]
                sim_s = runs[0][0]
                wall_s = statistics.median(w for _, w in runs)
                ticks = round(sim_s / H_ENCODER_S)
                rows[(machine, layout)] = (ticks, wall_s, dies)
                print("%-10s %-9s %6d %8d %9.3f %11.0f %9.2f" % (machine, layout, dies, ticks, wall_s,
                                                                  ticks / wall_s, sim_s / wall_s))
            rows[(machine, "poi_run")] = statistics.median(poi_run_compute(poi_run, sc, machine)
                                                           for _ in range(a.repeats))

        print()
        print("%-9s %-34s %12s" % ("layout", "hop", "cost_us"))
        for layout in ("nodelets", "nodes"):
            ticks_s, wall_s, dies_s = rows[("synthetic", layout)]
            per_tick = (wall_s - rows[("synthetic", "poi_run")]) / ticks_s
            ticks_f, wall_f, dies_f = rows[("full", layout)]
            frames = dies_f * round(ITERATION_S / H_VISION_S)
            compute_per_frame = (rows[("full", "poi_run")] - rows[("synthetic", "poi_run")] * dies_f / dies_s) / frames
            frame_total = (wall_f - ticks_f * (wall_s / ticks_s)) / frames
            print("%-9s %-34s %12.1f" % (layout, "encoder->command round trip /tick", per_tick * 1e6))
            print("%-9s %-34s %12.1f" % (layout, "frame: render+image+localise+ack", frame_total * 1e6))
            messaging = frame_total - compute_per_frame
            if messaging >= 0.0:
                print("%-9s %-34s %12.1f" % (layout, "  of which messaging (- poi_run)", messaging * 1e6))
            else:
                # Separate processes render, localise and pass ticks at once on
                # two cores: the frame's work hides behind the ticks' messaging,
                # and the serial split (ticks + frames) does not hold.
                print("%-9s %-34s %12s" % (layout, "  of which messaging (- poi_run)", "overlapped"))
        print("%-9s %-34s %12.1f" % ("-", "render + localise (poi_run) /frame", compute_per_frame * 1e6))

        print()
        print("wall-clock mode: scripts/bench_realtime.py --ros (its lateness and misses against cyclictest's)")


if __name__ == "__main__":
    main()
