#!/usr/bin/python3
"""The attack catalogue of issue 12: runs the attack rostests and prints one
row per case (id, what is injected, what must follow, what was seen,
PASS/FAIL).  Exits non-zero on any FAIL.

  scripts/attack_catalogue.py            # quick form (CI): the new suites' quick cases + attack.test
  scripts/attack_catalogue.py --full     # every kill, and the existing rostests the catalogue refers to
  scripts/attack_catalogue.py --suite attack_fields   # one suite

Each suite is a rostest (test/attack_*.test) whose checker writes its cases
as JSON (its results_file arg); the existing rostests that cover a case are
rows of their own, judged by their exit status.  Runs the rostests as ctest
does (the build tree's env_cached.sh, the source test/ folder) when the build
tree is there, else `rostest` from the sourced workspace.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time

SRC = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The existing rostests: what each covers (README "Bad input and faults").
EXISTING = [
    ("attack", "attack.test", "in one nodelet manager: FOUND x_m 1e300, NaN sigma, encoder 1e300, 1e6 N commands, "
     "500 commands for old ticks, encoder tick +1000",
     "refused and counted; the jump faults the supervisor (hold within 0.2 mm), reset, the run ends", True),
    ("vision_sigkill", "vision_sigkill.test", "SIGKILL of the vision node (lock-step, full machine), not restarted",
     "the simulator stops waiting for the silent node (probes); the run ends in < 60 s", False),
    ("vision_restart", "vision_restart.test", "vision node killed after die 3 of 60 and started again",
     "frames fused again after the restart", False),
    ("vision_respawn", "vision_respawn.test", "SIGKILL of the vision node with vision_respawn:=true",
     "roslaunch restarts it; every die after that fused", False),
    ("wall_clock_missed", "wall_clock_missed.test", "controller held (SIGSTOP) 40 ms in wall-clock mode",
     "missed commands counted tick by tick; the drive's watchdog applies 0 N after 8 ticks", False),
    ("bad_param", "bad_param.test", "a missing or bad parameter of each of the 7 components (nodes, nodelets)",
     "each refuses to start naming the parameter, the value and the range", False),
]
SUITES = ["attack_fields", "attack_lifecycle", "attack_vision", "attack_learning"]


def rostest_cmd(test, args):
    env_cached = os.path.join(SRC, "build", "poi_motion", "catkin_generated", "env_cached.sh")
    base = ["/usr/bin/python3", "/usr/bin/rostest", "--pkgdir=" + SRC, "--package=poi_motion",
            os.path.join(SRC, "test", test)] + args
    return ([env_cached] if os.path.exists(env_cached) else []) + base


def run(test, args, timeout_s, log_dir):
    log = os.path.join(log_dir, test.replace(".test", ".log"))
    env = dict(os.environ)
    env["PATH"] = "/usr/bin:" + env.get("PATH", "")  # Debian's python3 (rospy), not a pyenv one
    t0 = time.time()
    with open(log, "w") as f:
        try:
            rc = subprocess.run(rostest_cmd(test, args), stdout=f, stderr=subprocess.STDOUT, env=env,
                                timeout=timeout_s).returncode
        except subprocess.TimeoutExpired:
            rc = "timeout"
    return rc, time.time() - t0, log


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--full", action="store_true", help="every case, and the existing rostests it refers to")
    ap.add_argument("--quick", action="store_true", help="the CI form (default)")
    ap.add_argument("--suite", action="append", help="only this suite (attack_fields, attack_lifecycle, attack_vision, attack_learning, or an "
                                                     "existing one: attack, vision_sigkill, ...)")
    ap.add_argument("--width", type=int, default=0, help="wrap the columns at this width (0: one line a case)")
    a = ap.parse_args()
    log_dir = tempfile.mkdtemp(prefix="poi_attack_catalogue_")
    rows, t_all = [], time.time()
    for suite in SUITES:
        if a.suite and suite not in a.suite:
            continue
        results = os.path.join(log_dir, suite + ".json")
        args = ["results_file:=" + results]
        if suite == "attack_lifecycle":
            args.append("cases:=" + ("full" if a.full else "quick"))
        rc, wall, log = run(suite + ".test", args, 900 if a.full else 600, log_dir)
        print("# %s: rostest exit %s in %.0f s (log %s)" % (suite, rc, wall, log), flush=True)
        try:
            with open(results) as f:
                cases = json.load(f)
        except (OSError, ValueError):
            cases = []
        rows += cases
        if not cases or (rc != 0 and all(c["result"] == "PASS" for c in cases)):
            rows.append({"suite": suite, "id": suite + "_run", "injected": "the suite's rostest",
                         "expected": "runs to its end and writes its cases",
                         "observed": "rostest exit %s, %d cases written (see %s)" % (rc, len(cases), log),
                         "result": "FAIL"})
    for name, test, injected, expected, quick in EXISTING:
        if a.suite and name not in a.suite:
            continue
        if not (a.full or quick or (a.suite and name in a.suite)):
            rows.append({"suite": "existing", "id": name, "injected": injected, "expected": expected,
                         "observed": "not run in the quick form (ctest -R %s; --full)" % name, "result": "REF"})
            continue
        args = ["bin_dir:=" + os.path.join(SRC, "build", "poi_motion", "devel", "lib", "poi_motion")] \
            if name == "bad_param" else []
        rc, wall, log = run(test, args, 400, log_dir)
        rows.append({"suite": "existing", "id": name, "injected": injected, "expected": expected,
                     "observed": "rostest exit %s in %.0f s" % (rc, wall), "result": "PASS" if rc == 0 else "FAIL"})

    print()
    print("| # | suite | case | injected | expected | observed | result |")
    print("|---|---|---|---|---|---|---|")
    for i, r in enumerate(rows, 1):
        cells = [str(i), r["suite"], r["id"], r["injected"], r["expected"], r["observed"], r["result"]]
        if a.width:
            cells = [textwrap.shorten(c, a.width) if j in (3, 4) else c for j, c in enumerate(cells)]
        print("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    fails = [r for r in rows if r["result"] == "FAIL"]
    n_cases = sum(1 for r in rows if r["result"] in ("PASS", "FAIL") and not r["id"].endswith("_run"))
    print()
    print("%d cases run (%d rows), %d PASS, %d FAIL, %d by reference; %.0f s wall" % (
        n_cases, len(rows), sum(r["result"] == "PASS" for r in rows), len(fails),
        sum(r["result"] == "REF" for r in rows), time.time() - t_all))
    for r in fails:
        if r.get("defect"):
            print("FAILING pending a fix: %s: %s" % (r["id"], r["defect"]))
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
