#!/usr/bin/python3
"""The real-time loop against this machine's physical limit (issue 13).

Runs, one after the other in the same invocation and with the same period,
priority and memory locking:
  - cyclictest (rt-tests): `cyclictest -m -p P -i PERIOD_US -l N -q -h 20000`,
    the wake-up lateness of a thread that does nothing else;
  - poi_rt_loop: the whole controller loop on the synthetic machine on
    poi_motion's real-time loop (absolute deadlines, SCHED_FIFO when granted);
idle and again under load (LOAD busy-loop processes, one per core by
default), and prints one row per run: p50 / p99 / p99.9 / max lateness, the
wake-ups later than one period (misses) and their share, with our loop's
ratio to cyclictest's p99 and misses, and the load average.  A benchmark,
not a test: the numbers depend on the machine and its load.

usage: bench_realtime.py [--periods N] [--priority P] [--period-us U] [--load K] [--no-load] [--poi-rt-loop PATH]
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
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
    a = ap.parse_args(argv)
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
        finally:
            stop_load(load)
        c.update(cond=cond, load=la_c)
        p.update(cond=cond, load=la_p)
        p["ratio_p99"] = p["p99"] / c["p99"] if c["p99"] > 0 else float("inf")
        p["ratio_misses"] = p["misses"] / c["misses"] if c["misses"] > 0 else (0.0 if p["misses"] == 0 else float("inf"))
        rows += [c, p]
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
        if r["who"] == "poi_rt_loop" and r.get("never"):
            print("note: %s run: %d of %d dies never settled within 1 um" % (r["cond"], r["never"], r["dies"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
