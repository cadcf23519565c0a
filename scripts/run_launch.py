#!/usr/bin/python3
"""roslaunch that says whether the run worked: its exit status is non-zero
when a node died abnormally or the run did not finish, which roslaunch itself
never says (it exits 0 when a required node crashes).

usage: run_launch.py [--log FILE] [--expect FILE]... [--timeout S] -- ROSLAUNCH_ARGS...

- Runs `roslaunch ROSLAUNCH_ARGS...`, its output to --log (default: stdout).
- Fails (status 1, the reason on stderr) when:
  * roslaunch itself fails;
  * a process died with a non-zero exit code ("process has died [pid N, exit code C" with C != 0; a clean
    shutdown at the end of a run exits 0);
  * the evaluator says the run ended before the job's last die (a supervisor fault stopped it);
  * an --expect file (the report's table.txt, say) is missing or empty;
  * roslaunch runs longer than --timeout seconds (default 3600; then it is stopped).
"""
import argparse
import os
import re
import signal
import subprocess
import sys

DIED = re.compile(r"process has died \[pid (\d+), exit code (-?\d+), cmd ([^\]\n]*)")
UNFINISHED = "before the job's last"


def check_output(text, expect):
    """The reasons the run failed, from its output and the expected files."""
    reasons = []
    for pid, code, cmd in DIED.findall(text):
        if int(code) != 0:
            reasons.append("a process died with exit code %s (pid %s): %s" % (code, pid, cmd.strip()[:200]))
    if UNFINISHED in text:
        reasons.append("the run ended before the job's last die (see controller/supervisor in the log)")
    for f in expect:
        if not (os.path.isfile(f) and os.path.getsize(f) > 0):
            reasons.append("expected output missing or empty: " + f)
    return reasons


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", help="write roslaunch's output here (default: stdout)")
    ap.add_argument("--expect", action="append", default=[], help="a file the run must write (repeatable)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds before roslaunch is stopped")
    ap.add_argument("roslaunch_args", nargs=argparse.REMAINDER)
    a = ap.parse_args(argv)
    args = a.roslaunch_args[1:] if a.roslaunch_args[:1] == ["--"] else a.roslaunch_args
    if not args:
        ap.error("no roslaunch arguments (after --)")
    if not (a.timeout > 0):
        ap.error("--timeout = %r: must be > 0 seconds" % a.timeout)
    p = subprocess.Popen(["roslaunch"] + args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        out, _ = p.communicate(timeout=a.timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGINT)
        try:
            out, _ = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, _ = p.communicate()
        timed_out = True
    if a.log:
        with open(a.log, "w") as f:
            f.write(out)
    else:
        sys.stdout.write(out)
    reasons = check_output(out, a.expect)
    if p.returncode != 0 and not timed_out:
        reasons.insert(0, "roslaunch exited with status %d" % p.returncode)
    if timed_out:
        reasons.insert(0, "roslaunch ran longer than %g s and was stopped" % a.timeout)
    for r in reasons:
        sys.stderr.write("run_launch: %s\n" % r)
    return 1 if reasons else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
