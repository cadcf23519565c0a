#!/usr/bin/python3
"""The real-time loop against this machine's physical limit (issue 13).

Runs, one after the other in the same invocation and with the same period,
priority and memory locking:
  - cyclictest (rt-tests): `cyclictest -m -p P -i PERIOD_US -l N -q -h 20000`,
    the wake-up lateness of a thread that does nothing else;
  - poi_rt_loop: the whole controller loop on the synthetic machine on
    poi_motion's real-time loop (absolute deadlines, SCHED_FIFO when granted);
  - with --ros, the ROS wall-clock mode (simulator and controller each on a
    real-time loop of their own; the controller as a nodelet, then as a
    node), the job lasting as many ticks, with `rostopic hz /encoder` beside
    it: the controller's own lateness figures from its /diagnostics;
idle and again under load (LOAD busy-loop processes, one per core by
default), and prints one row per run: p50 / p99 / p99.9 / max lateness, the
wake-ups later than one period (misses) and their share, with our loop's
ratio to cyclictest's p99 and misses, and the load average.  A benchmark,
not a test: the numbers depend on the machine and its load.

usage: bench_realtime.py [--periods N] [--priority P] [--period-us U] [--load K] [--no-load] [--ros]
                         [--poi-rt-loop PATH]
"""
import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def find_poi_rt_loop(given):
    for c in [given, os.path.join(HERE, "poi_rt_loop"),
              os.path.join(HERE, "..", "install", "poi_motion", "lib", "poi_motion", "poi_rt_loop"),
              os.path.join(HERE, "..", "build", "poi_motion", "devel", "lib", "poi_motion", "poi_rt_loop")]:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return os.path.abspath(c)
    sys.exit("bench_realtime: poi_rt_loop not found (build the workspace, or give --poi-rt-loop)")


def percentile(hist, total, p):
    want = p / 100.0 * total
    seen = 0
    for us, n in hist:
        seen += n
        if seen >= want and seen > 0:
            return float(us)
    return float(hist[-1][0]) if hist else 0.0


def run_cyclictest(periods, priority, period_us):
    cmd = ["cyclictest", "-m", "-p", str(priority), "-i", str(period_us), "-l", str(periods), "-q", "-h", "20000"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=periods * period_us * 1e-6 * 3 + 60)
    if out.returncode != 0:
        sys.exit("bench_realtime: %s failed: %s" % (" ".join(cmd), out.stderr.strip()))
    hist, overflows, mx = [], 0, 0.0
    for line in out.stdout.splitlines():
        m = re.match(r"^(\d{6})\s+(\d+)", line)
        if m:
            hist.append((int(m.group(1)), int(m.group(2))))
        elif line.startswith("# Histogram Overflows:"):
            overflows = int(line.split(":")[1].split()[0])
        elif line.startswith("# Max Latencies:"):
            mx = float(line.split(":")[1].split()[0])
    total = sum(n for _, n in hist) + overflows
    late = sum(n for us, n in hist if us > period_us) + overflows
    return {"who": "cyclictest", "ticks": total, "p50": percentile(hist, total, 50), "p99": percentile(hist, total, 99),
            "p999": percentile(hist, total, 99.9), "max": mx, "misses": late, "granted": "as asked"}


def run_poi(exe, periods, priority, scenario):
    cmd = [exe, scenario, "--periods", str(periods), "--priority", str(priority), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=periods * 125e-6 * 3 + 60)
    if out.returncode != 0:
        sys.exit("bench_realtime: %s failed: %s" % (" ".join(cmd), out.stderr.strip()))
    j = json.loads(out.stdout.strip().splitlines()[-1])
    granted = "FIFO %s, mlock %s" % ("yes" if j["fifo"] else "no", "yes" if j["mlock"] else "no")
    if j["notes"]:
        granted += " (" + j["notes"] + ")"
    return {"who": "poi_rt_loop", "ticks": j["ticks"], "p50": j["p50_us"], "p99": j["p99_us"], "p999": j["p999_us"],
            "max": j["max_us"], "misses": j["misses"], "granted": granted, "dies": j["dies"],
            "never": j["dies_never_settled"]}


def process_rss_kb(pattern):
    """VmRSS [kB] of the (first) process whose command line contains `pattern`, 0 if none."""
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
    for pid in out:
        try:
            with open("/proc/%s/status" % pid) as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1])
        except OSError:
            continue
    return 0


def ros_scenario(folder, dies):
    """Scenario 1's die offsets repeated for `dies` dies.  This machine has one
    axis, so the wafer is one row of them, dies x 220 um long (2.6 m for a
    10-minute soak): the supervisor's travel window and the table's limit
    switches are set to hold it (their defaults, +-200 mm, end a job of more
    than 900 dies in a travel-limit fault)."""
    path = os.path.join(folder, "bench_ros_rt_%d.yaml" % dies)
    offsets = [20, 15, 10, 5, 0, 5, 10, 15]
    travel_mm = dies * 0.220 + 50.0
    with open(path, "w") as f:
        f.write("name: \"ROS wall-clock benchmark, %d dies\"\nseed: 1\nsimulation: {machine: synthetic}\n" % dies)
        f.write("dies: {offsets_um: [%s]}\n" % ", ".join(str(offsets[i % len(offsets)]) for i in range(dies)))
        f.write("supervisor: {travel_min_mm: -50, travel_max_mm: %.0f}\ntable: {limit_switch_mm: %.0f}\n" % (
            travel_mm, travel_mm + 10.0))
    return path


CPUS = [-1, -1]  # --ros-cpus: the controller's and the simulator's loop CPUs


def run_ros(periods, priority, nodelets, folder):
    """One ROS run in a process of its own (rospy joins one master per process)."""
    out = subprocess.run(["/usr/bin/python3", os.path.abspath(__file__), "--ros-one",
                          "nodelets" if nodelets else "nodes", "--periods", str(periods), "--priority", str(priority),
                          "--ros-cpus=%d,%d" % tuple(CPUS)],  # "=": a value "-1,-1" is not an option
                         capture_output=True, text=True, timeout=periods * 125e-6 * 4 + 300)
    if out.returncode != 0:
        sys.exit("bench_realtime: the ROS run failed: %s" % (out.stderr.strip() or out.stdout.strip())[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_ros_here(periods, priority, nodelets, folder):
    """The ROS wall-clock mode: simulator and controller each on their own
    real-time loop (nodelets in one manager, or separate nodes), the job
    lasting `periods` ticks; `rostopic hz /encoder` beside it.  Returns the
    controller's last /diagnostics as a row, the simulator's late ticks and
    rostopic hz's median rate."""
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    dies = max(1, periods // 400)
    if dies > 100000:
        sys.exit("bench_realtime: --periods %d: a scenario holds at most 100000 dies (40 000 000 ticks)" % periods)
    sc = ros_scenario(folder, dies)
    env = dict(os.environ)
    proc = subprocess.Popen(["roslaunch", "poi_motion", "experiment.launch", "scenario:=" + sc, "machine:=synthetic",
                             "sim_time:=false", "shutdown_when_done:=false", "summary_listeners:=1",
                             "nodelets:=" + ("true" if nodelets else "false"),
                             "controller_rt_cpu:=%d" % CPUS[0], "sim_rt_cpu:=%d" % CPUS[1],
                             "controller_rt_priority:=%d" % priority, "sim_rt_priority:=%d" % max(0, priority - 10)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    ctl, sim, hz = {}, {}, []
    hz_proc = None
    try:
        time.sleep(3.0)
        rospy.init_node("bench_realtime", anonymous=True, disable_signals=True)
        from poi_motion.msg import TrialSummary
        done = []
        rospy.Subscriber("/sim/trial_summary", TrialSummary, lambda m: done.append(m.last), queue_size=1000)

        def on_diag(arr):
            for st in arr.status:
                d = {kv.key: kv.value for kv in st.values}
                if st.name == "poi_motion controller":
                    ctl.clear()
                    ctl.update(d)
                elif st.name == "poi_motion table_sim":
                    sim.clear()
                    sim.update(d)
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=1000)
        hz_proc = subprocess.Popen(["rostopic", "hz", "/encoder", "-w", "8000"], stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, text=True, start_new_session=True)
        t0 = time.time()

        def machine_done():  # the simulator's last tick is done (a faulted job never ends)
            return sim.get("ticks done") is not None and sim.get("ticks done") == sim.get("ticks total")
        rss = []  # the controller's process: VmRSS [kB] every 5 s (a soak shows growth)
        pattern = "poi_manager" if nodelets else "controller_node"
        next_rss = time.time() + 5.0
        while not any(done) and not machine_done() and time.time() - t0 < periods * 125e-6 * 3 + 120:
            if proc.poll() is not None:
                sys.exit("bench_realtime: the launch ended early (exit %s): a required node died (see "
                         "~/.ros/log/latest)" % proc.returncode)
            time.sleep(0.05)
            if time.time() >= next_rss:
                next_rss += 5.0
                r = process_rss_kb(pattern)
                if r:
                    rss.append(r)
        time.sleep(0.5)
    finally:
        if hz_proc:
            os.killpg(hz_proc.pid, signal.SIGINT)
            out = hz_proc.communicate(timeout=30)[0]
            hz = [float(m.group(1)) for m in re.finditer(r"average rate: ([0-9.]+)", out)]
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
    if not ctl:
        sys.exit("bench_realtime: no controller diagnostics from the ROS run")
    granted = "FIFO %s, mlock %s" % ("yes" if ctl.get("SCHED_FIFO") == "true" else "no",
                                     "yes" if ctl.get("memory locked") == "true" else "no")
    if ctl.get("real-time refusals"):
        granted += " (" + ctl["real-time refusals"] + ")"
    hz_median = sorted(hz)[len(hz) // 2] if hz else float("nan")
    return {"who": "ROS controller (%s)" % ("nodelet" if nodelets else "node"), "ticks": int(ctl["loop ticks"]),
            "p50": float(ctl["loop lateness p50 [us]"]), "p99": float(ctl["loop lateness p99 [us]"]),
            "p999": float(ctl["loop lateness p99.9 [us]"]), "max": float(ctl["loop lateness max [us]"]),
            "misses": int(ctl["deadline misses"]), "granted": granted,
            "rss_kb": rss,
            "extra": ("controller process VmRSS %d kB at 5 s, %d kB at most, %d kB at the end; " % (
                rss[0], max(rss), rss[-1]) if rss else "") +
                     "encoder %.0f Hz (rostopic hz, median of %d windows; %+.2f %% of 8000); periods without a "
                     "sample %s, ticks without theirs %s, late samples %s, encoder age p50/p99 %s/%s us; simulator late "
                     "ticks %s; supervisor %s" % (
                         hz_median, len(hz), (hz_median / 8000.0 - 1.0) * 100.0,
                         ctl.get("periods without an encoder sample"),
                         ctl.get("ticks run without their sample (overdue)"),
                         ctl.get("encoder samples after their tick (late)"),
                         ctl.get("encoder age p50 [us]"), ctl.get("encoder age p99 [us]"),
                         sim.get("late ticks (> one period)", "?"), ctl.get("supervisor state") + (
                             "" if ctl.get("supervisor reason") in (None, "none") else " (%s)" % ctl["supervisor reason"]))}


def start_load(k):
    return [subprocess.Popen(["/usr/bin/python3", "-c", "while True: pass"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL) for _ in range(k)]


def stop_load(procs):
    for p in procs:
        p.kill()
    for p in procs:
        p.wait(timeout=10)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=100000, help="ticks per run (>= 1e5 for the issue's tables)")
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--period-us", type=int, default=125)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2, help="busy-loop processes under load")
    ap.add_argument("--no-load", action="store_true", help="idle only")
    ap.add_argument("--poi-rt-loop", default=None)
    ap.add_argument("--scenario", default=os.path.join(HERE, "..", "config", "scenario1_hv1.yaml"))
    ap.add_argument("--ros-one", choices=["nodelets", "nodes"], help=argparse.SUPPRESS)
    ap.add_argument("--ros-cpus", default="-1,-1",
                    help="with --ros: CONTROLLER,SIMULATOR CPUs to pin the two real-time loops to (-1: none)")
    ap.add_argument("--ros", action="store_true",
                    help="also the ROS wall-clock mode (controller nodelet and node; needs a sourced workspace and "
                         "no ROS master running)")
    a = ap.parse_args(argv)
    try:
        CPUS[:] = [int(v) for v in a.ros_cpus.split(",")]
        assert len(CPUS) == 2 and all(-1 <= c < 1024 for c in CPUS)
    except (ValueError, AssertionError):
        sys.exit("bench_realtime: --ros-cpus %r: must be two CPU numbers in [-1, 1023], e.g. 1,0" % a.ros_cpus)
    if a.ros_one:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(run_ros_here(a.periods, a.priority, a.ros_one == "nodelets", tmp)))
        return 0
    if a.period_us != 125:
        sys.exit("bench_realtime: poi_rt_loop runs at the scenario's 125 us encoder period; --period-us must be 125")
    if not shutil.which("cyclictest"):
        sys.exit("bench_realtime: cyclictest not found: apt-get install rt-tests (scripts/install_deps.sh does)")
    exe = find_poi_rt_loop(a.poi_rt_loop)
    scenario = a.scenario
    if not os.path.isfile(scenario):
        scenario = os.path.join(os.path.dirname(exe), "..", "..", "share", "poi_motion", "config", "scenario1_hv1.yaml")
    rows = []
    for cond in (["idle"] if a.no_load else ["idle", "load"]):
        load = start_load(a.load) if cond == "load" else []
        try:
            time.sleep(0.5 if load else 0.0)
            c = run_cyclictest(a.periods, a.priority, a.period_us)
            la_c = os.getloadavg()[0]
            p = run_poi(exe, a.periods, a.priority, scenario)
            la_p = os.getloadavg()[0]
            ros = []
            if a.ros:
                with tempfile.TemporaryDirectory() as tmp:
                    for nodelets in (True, False):
                        r = run_ros(a.periods, a.priority, nodelets, tmp)
                        r.update(load=os.getloadavg()[0])
                        ros.append(r)
        finally:
            stop_load(load)
        c.update(cond=cond, load=la_c)
        p.update(cond=cond, load=la_p)
        for r in [p] + ros:
            r["cond"] = cond
            r["ratio_p99"] = r["p99"] / c["p99"] if c["p99"] > 0 else float("inf")
            r["ratio_misses"] = r["misses"] / c["misses"] if c["misses"] > 0 else (
                0.0 if r["misses"] == 0 else float("inf"))
        rows += [c, p] + ros
    print("period %d us, priority %d, %d ticks per run, load: %s" % (
        a.period_us, a.priority, a.periods, "none" if a.no_load else "%d busy-loop processes (python3)" % a.load))
    print("| condition | who | ticks | p50 us | p99 us | p99.9 us | max us | misses (> 1 period) | share | p99 / cyclictest | misses / cyclictest | load avg | granted |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| %s | %s | %d | %.0f | %.0f | %.0f | %.0f | %d | %.1e | %s | %s | %.2f | %s |" % (
            r["cond"], r["who"], r["ticks"], r["p50"], r["p99"], r["p999"], r["max"], r["misses"],
            r["misses"] / max(1, r["ticks"]), "%.2f" % r["ratio_p99"] if "ratio_p99" in r else "–",
            "%.2f" % r["ratio_misses"] if "ratio_misses" in r else "–", r["load"], r["granted"]))
    for r in rows:
        if r.get("extra"):
            print("note: %s, %s: %s" % (r["cond"], r["who"], r["extra"]))
    for r in rows:
        if r["who"] == "poi_rt_loop" and r.get("never"):
            print("note: %s run: %d of %d dies never settled within 1 um" % (r["cond"], r["never"], r["dies"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
