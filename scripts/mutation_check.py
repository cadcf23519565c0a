#!/usr/bin/python3
"""Mutation check of the test suite (issue 10); run it through mutation_check.sh.

Applies each one-line fault of scripts/mutations.txt, one at a time, to a
scratch copy of the repository, rebuilds it incrementally with colcon, runs
the whole ctest suite and records whether a test failed (CAUGHT), none did
(SURVIVED) or the fault did not build (BUILD-FAILED: fix the mutation).  The
file is put back exactly after every mutation.  Not part of CI.

    bash scripts/mutation_check.sh [--only ID,...] [--list] [--keep] [--fast]
                                   [--check [--build]] [--no-baseline]
                                   [--ignore-baseline-failures] [--tests REGEX]
                                   [--mutations FILE] [--scratch DIR]

Environment: MUTATION_SCRATCH (default /work/mutation_scratch), MUTATION_JOBS
(make -j, default 1: the machine is shared).  Exit status: 0 when every
mutation run was CAUGHT (with --check: every pattern applies [and builds]),
1 otherwise, 2 on a setup error (bad pattern file, scratch build or baseline
failure), 130 when interrupted.
"""

import argparse
import datetime
import json
import os
import re
import shlex
import shutil
import signal
import stat
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MUTATIONS_FILE = os.path.join(REPO, "scripts", "mutations.txt")
DEFAULT_SCRATCH = "/work/mutation_scratch"
PACKAGE = "poi_motion"

# Copied like `rsync -a --exclude build --exclude install --exclude log
# --exclude .git --exclude results`: a name is excluded at any depth, and an
# excluded path in the scratch copy is never deleted.  (Also Python caches.)
EXCLUDED_NAMES = {"build", "install", "log", ".git", "results", "__pycache__"}
EXCLUDED_SUFFIXES = (".pyc",)
# The scratch copy's own files, next to the copied sources.
MARKER = ".poi_mutation_scratch"
REPORT = "mutation_report.md"
CHECK_REPORT = "mutation_build_check.md"  # --check --build: does not overwrite the last real report
LOGS = "mutation_logs"
ROS_HOME = ".ros_home"
SCRATCH_OWN = {MARKER, REPORT, CHECK_REPORT, LOGS, ROS_HOME}

ID_RE = re.compile(r"^[A-Za-z0-9_-]+$")


class SetupError(Exception):
    """A problem that stops the whole check (exit 2)."""


class PatternError(Exception):
    """A mutation whose exact-string pattern does not apply."""


class Mutation:
    def __init__(self, mid, lineno):
        self.id = mid
        self.defined_at = lineno
        self.file = self.desc = self.old = self.new = None

    def apply_to(self, text):
        """(mutated text, line number); PatternError unless `old` occurs exactly once
        and the result differs from the input in exactly one line."""
        n = text.count(self.old)
        if n != 1:
            raise PatternError("%s: %s: pattern found %d times (must be exactly once): %s"
                               % (self.id, self.file, n, self.old))
        i = text.index(self.old)
        mutated = text[:i] + self.new + text[i + len(self.old):]
        a, b = text.split("\n"), mutated.split("\n")
        changed = [k for k in range(min(len(a), len(b))) if a[k] != b[k]]
        if len(a) != len(b) or len(changed) != 1:
            raise PatternError("%s: %s: the replacement changes %d lines (must be one)"
                               % (self.id, self.file, len(changed)))
        return mutated, changed[0] + 1


def parse_mutations(path):
    """The blocks of mutations.txt, in file order."""
    if not os.path.isfile(path):
        raise SetupError("%s: missing" % path)
    out, cur = [], None
    with open(path, encoding="utf-8") as f:
        for lineno, raw in enumerate(f, 1):
            line = raw.rstrip("\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            m = re.match(r"^\[(.*)\]\s*$", line)
            if m:
                if not ID_RE.match(m.group(1)):
                    raise SetupError("%s:%d: bad mutation id '%s'" % (path, lineno, m.group(1)))
                cur = Mutation(m.group(1), lineno)
                out.append(cur)
                continue
            m = re.match(r"^(file|desc|old|new):(.*)$", line)
            if not m or cur is None:
                raise SetupError("%s:%d: expected '[id]' or 'file:/desc:/old:/new:', got: %s" % (path, lineno, line))
            key, value = m.group(1), m.group(2).strip()
            if getattr(cur, key) is not None:
                raise SetupError("%s:%d: %s given twice for %s" % (path, lineno, key, cur.id))
            if not value:
                raise SetupError("%s:%d: empty %s for %s" % (path, lineno, key, cur.id))
            setattr(cur, key, value)
    ids = set()
    for m in out:
        for key in ("file", "desc", "old", "new"):
            if getattr(m, key) is None:
                raise SetupError("%s:%d: mutation %s has no %s:" % (path, m.defined_at, m.id, key))
        if m.old == m.new:
            raise SetupError("%s:%d: mutation %s: old and new are the same" % (path, m.defined_at, m.id))
        if m.id in ids:
            raise SetupError("%s:%d: mutation id %s used twice" % (path, m.defined_at, m.id))
        if os.path.isabs(m.file) or ".." in m.file.split("/"):
            raise SetupError("%s:%d: mutation %s: file must be relative to the repository" % (path, m.defined_at, m.id))
        ids.add(m.id)
    if not out:
        raise SetupError("%s: no mutations" % path)
    return out


def read(path):
    with open(path, encoding="utf-8", newline="") as f:
        return f.read()


def write(path, text):
    # A fresh modification time: make rebuilds what depends on the file.
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(text)


def check_patterns(root, mutations):
    """Lines of a check of every pattern against the sources under root; (ok, lines)."""
    ok, lines = True, []
    for m in mutations:
        path = os.path.join(root, m.file)
        try:
            if not os.path.isfile(path):
                raise PatternError("%s: %s: no such file" % (m.id, m.file))
            _, line = m.apply_to(read(path))
            lines.append("  ok       %-32s %s:%d" % (m.id, m.file, line))
        except PatternError as e:
            ok = False
            lines.append("  FAILED   %s" % e)
    return ok, lines


# ---------------------------------------------------------------------------
# Scratch copy.

def excluded(name):
    return name in EXCLUDED_NAMES or name.endswith(EXCLUDED_SUFFIXES)


def sync_tree(src, dst):
    """Makes dst a copy of src (minus the excluded names); returns (copied, deleted).

    Unlike `rsync -a` (not installed here anyway) it compares by content and
    gives a copied file a fresh modification time: after an interrupted run, a
    source restored with its older mtime would leave the mutant's object file
    looking up to date, and the next build would test the mutant again."""
    copied = deleted = 0
    for dirpath, dirnames, filenames in os.walk(src):
        dirnames[:] = sorted(d for d in dirnames if not excluded(d))
        out_dir = os.path.normpath(os.path.join(dst, os.path.relpath(dirpath, src)))
        if os.path.lexists(out_dir) and (os.path.islink(out_dir) or not os.path.isdir(out_dir)):
            os.remove(out_dir)
        os.makedirs(out_dir, exist_ok=True)
        for name in filenames:
            if excluded(name):
                continue
            s, d = os.path.join(dirpath, name), os.path.join(out_dir, name)
            if os.path.islink(s):
                target = os.readlink(s)
                if not (os.path.islink(d) and os.readlink(d) == target):
                    remove(d)
                    os.symlink(target, d)
                    copied += 1
                continue
            if os.path.lexists(d) and (os.path.islink(d) or not os.path.isfile(d)):
                remove(d)
            if not os.path.exists(d) or not same_content(s, d):
                shutil.copyfile(s, d)
                copied += 1
            if stat.S_IMODE(os.stat(s).st_mode) != stat.S_IMODE(os.stat(d).st_mode):
                shutil.copymode(s, d)
    # Delete what the source no longer has; excluded names and the scratch
    # copy's own files are kept (as rsync --delete keeps excluded files).
    for dirpath, dirnames, filenames in os.walk(dst):
        rel = os.path.relpath(dirpath, dst)
        for name in sorted(dirnames + filenames):
            if excluded(name) or (rel == "." and name in SCRATCH_OWN):
                continue
            if not os.path.lexists(os.path.join(src, rel, name)):
                remove(os.path.join(dirpath, name))
                deleted += 1
        dirnames[:] = [d for d in dirnames if not excluded(d) and not (rel == "." and d in SCRATCH_OWN)
                       and os.path.isdir(os.path.join(dirpath, d)) and not os.path.islink(os.path.join(dirpath, d))]
    return copied, deleted


def same_content(a, b):
    if os.path.getsize(a) != os.path.getsize(b):
        return False
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            x, y = fa.read(1 << 20), fb.read(1 << 20)
            if x != y:
                return False
            if not x:
                return True


def remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.remove(path)


def prepare_scratch(scratch):
    real, repo = os.path.realpath(scratch), os.path.realpath(REPO)
    if real == repo or repo.startswith(real.rstrip("/") + "/") or real.startswith(repo + "/"):
        raise SetupError("scratch %s must lie outside the repository %s (and not contain it)" % (scratch, REPO))
    if os.path.exists(real):
        if not os.path.isdir(real):
            raise SetupError("scratch %s is not a directory" % scratch)
        if os.listdir(real) and not os.path.exists(os.path.join(real, MARKER)):
            raise SetupError("scratch %s is not empty and was not made by this script (no %s): "
                             "choose another MUTATION_SCRATCH or empty it" % (scratch, MARKER))
    os.makedirs(real, exist_ok=True)
    with open(os.path.join(real, MARKER), "w") as f:
        f.write("scratch copy of %s for scripts/mutation_check.sh; safe to delete\n" % REPO)
    logs = os.path.join(real, LOGS)
    if os.path.isdir(logs):  # this run's logs only (the report is rewritten too)
        shutil.rmtree(logs)
    os.makedirs(logs)
    os.makedirs(os.path.join(real, ROS_HOME), exist_ok=True)
    return real


def clean_workspace(scratch):
    """Deletes the scratch copy's sources, build, install and log; keeps the report and the logs."""
    for name in os.listdir(scratch):
        if name in (REPORT, CHECK_REPORT, LOGS, MARKER):
            continue
        p = os.path.join(scratch, name)
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p)
        else:
            os.remove(p)


# ---------------------------------------------------------------------------
# Processes: each command in its own session, so that whatever it leaves
# behind (a rostest node) can be ended by its process group, and only that.

def group_members(sid):
    """Processes still in the session (and process group) a command was started in."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open("/proc/%s/stat" % entry) as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[0] != "Z" and int(fields[2]) == sid and int(fields[3]) == sid:  # state, pgrp, session
            pids.append(int(entry))
    return pids


def kill_group(proc):
    """Ends what is left of the session proc was started in (its own, see run())."""
    sid = proc.pid  # start_new_session: the child led a new session and process group
    left = group_members(sid)
    for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 2.0)):
        if not group_members(sid):
            break
        try:
            os.killpg(sid, sig)
        except (ProcessLookupError, PermissionError):
            break
        deadline = time.time() + wait_s
        while time.time() < deadline and group_members(sid):
            proc.poll()  # reaps the command itself once it has ended
            time.sleep(0.1)
    proc.poll()
    return left


def print_tail(path, n=40):
    with open(path, errors="replace") as f:
        tail = f.readlines()[-n:]
    sys.stdout.write("".join("    | " + l for l in tail))


def run(cmd, log_path, env, cwd):
    """Runs cmd with its output in log_path; (return code, seconds)."""
    t0 = time.time()
    with open(log_path, "w") as log:
        log.write("$ (cd %s && %s)\n" % (shlex.quote(cwd), shlex.join(cmd)))
        log.flush()
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            rc = proc.wait()
        finally:
            left = kill_group(proc)  # stragglers of a finished command; the command itself when interrupted
            if left:
                log.write("mutation_check: ended %d process(es) left in the command's session: %s\n"
                          % (len(left), " ".join(map(str, left))))
    return rc, time.time() - t0


def on_sigterm(signum, frame):
    raise KeyboardInterrupt()


def base_env(scratch, jobs):
    env = dict(os.environ)
    # The pyenv python3 first on PATH cannot import rospy or SciPy; Debian's can.
    env["PATH"] = "/usr/bin:/bin:/usr/sbin:/sbin:" + env.get("PATH", "")
    env.setdefault("ROS_HOSTNAME", "localhost")
    env.setdefault("ROS_MASTER_URI", "http://127.0.0.1:11311")
    env["ROS_HOME"] = os.path.join(scratch, ROS_HOME)  # rostest logs stay in the scratch copy
    env["MAKEFLAGS"] = "-j%d" % jobs
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def sourced_env(scratch, env):
    """env after `source $SCRATCH/install/setup.sh` (as scripts/common.sh does)."""
    out = subprocess.run(["bash", "-c", 'set +u; . "$1/install/setup.sh" >/dev/null 2>&1 || exit 3; env -0', "_",
                          scratch], env=env, stdout=subprocess.PIPE, check=False)
    if out.returncode != 0:
        raise SetupError("cannot source %s/install/setup.sh" % scratch)
    result = {}
    for item in out.stdout.split(b"\0"):
        if b"=" in item:
            k, v = item.split(b"=", 1)
            result[k.decode()] = v.decode(errors="replace")
    return result


def colcon_build(scratch, env, log_path):
    cmd = ["colcon", "build", "--base-paths", scratch, "--event-handlers", "console_direct+",
           "--cmake-args", "-DCMAKE_BUILD_TYPE=Release"]
    return run(cmd, log_path, env, scratch)


def parse_ctest(text):
    """(failed test names, number of tests run) from ctest's output."""
    failed = []
    if "The following tests FAILED:" in text:
        block = text.split("The following tests FAILED:", 1)[1]
        failed = re.findall(r"^\s*\d+ - (\S+) \(", block, re.M)
    m = re.search(r"(\d+)% tests passed, (\d+) tests? failed out of (\d+)", text)
    return failed, int(m.group(3)) if m else 0


def ctest_run(build_dir, env, log_path, fast, regex):
    failed_log = os.path.join(build_dir, "Testing", "Temporary", "LastTestsFailed.log")
    if os.path.exists(failed_log):
        os.remove(failed_log)
    cmd = ["ctest", "--test-dir", build_dir, "--output-on-failure"]
    if fast:
        cmd.append("--stop-on-failure")
    if regex:
        cmd += ["-R", regex]
    rc, secs = run(cmd, log_path, env, build_dir)
    with open(log_path, errors="replace") as f:
        failed, total = parse_ctest(f.read())
    if os.path.exists(failed_log):  # "N:name" per failed test
        with open(failed_log) as f:
            listed = [l.strip().split(":", 1)[1] for l in f if ":" in l]
        failed = listed or failed
    return rc, secs, failed, total


def ctest(scratch, env, log_path, fast, regex):
    """Runs the suite; a failed test is run once more (ctest --rerun-failed) and
    counts only if it fails again: a flaky test (the ROS pipeline on a loaded
    machine) must neither catch a mutation nor stop the check.
    Returns dict(rc, secs, failed, flaky, total)."""
    build_dir = os.path.join(scratch, "build", PACKAGE)
    stem = re.sub(r"(\.test)?\.log$", "", log_path)
    rc, secs, failed, total = ctest_run(build_dir, env, log_path, fast, regex)
    flaky = []
    if failed:
        rc2, secs2 = run(["ctest", "--test-dir", build_dir, "--output-on-failure", "--rerun-failed"],
                         stem + ".rerun.log", env, build_dir)
        secs += secs2
        with open(stem + ".rerun.log", errors="replace") as f:
            again, _ = parse_ctest(f.read())
        if rc2 == 0:
            again = []
        elif not again:
            again = failed  # ctest failed without naming a test: keep the first verdict
        flaky = [t for t in failed if t not in again]
        failed = [t for t in failed if t in again]
        if fast and not failed:
            # --stop-on-failure stopped at a flake: the rest of the suite has not run.
            full = ctest(scratch, env, stem + ".full.test.log", False, regex)
            full["secs"] += secs
            full["flaky"] = flaky + [t for t in full["flaky"] if t not in flaky]
            return full
    return {"rc": rc, "secs": secs, "failed": failed, "flaky": flaky, "total": total}


def short_test_names(scratch, env):
    """ctest name -> a readable one: a rostest's generated name spells out its
    arguments' paths (_ctest_poi_motion_rostest_pipeline__poi_run__work_...);
    it becomes 'rostest pipeline.test nodelets:=false' (path arguments left out)."""
    build_dir = os.path.join(scratch, "build", PACKAGE)
    out = subprocess.run(["ctest", "--test-dir", build_dir, "--show-only=json-v1"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, check=False)
    names = {}
    try:
        tests = json.loads(out.stdout.decode(errors="replace")).get("tests", [])
    except ValueError:
        return names
    for t in tests:
        name, words = t.get("name", ""), " ".join(t.get("command") or []).split()
        if "rostest" not in name:
            continue
        for i, w in enumerate(words):
            if w.endswith(".test") and "/" in w and "rostest" in " ".join(words[:i]):
                extra = [a for a in words[i + 1:] if ":=" in a and "/" not in a]
                names[name] = " ".join(["rostest", os.path.basename(w)] + extra)
                break
    return names


def display(names, failed):
    return [names.get(t, t) for t in failed]


# ---------------------------------------------------------------------------
# Report.

def fmt_s(s):
    return "-" if s is None else "%dm%02ds" % (int(s) // 60, int(s) % 60)


def md_escape(s):
    return s.replace("|", "\\|")


def failed_cell(row):
    cell = ", ".join(row.get("failed", [])) or "-"
    if row.get("flaky"):
        cell += " (flaky, passed on rerun: %s)" % ", ".join(row["flaky"])
    return cell


def report_text(rows, header_lines):
    lines = list(header_lines)
    lines.append("")
    lines.append("| # | id | file | description | result | failed tests | build | tests |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for i, r in enumerate(rows, 1):
        m = r["m"]
        lines.append("| %d | %s | %s:%s | %s | %s | %s | %s | %s |" % (
            i, m.id, m.file, r.get("line", "?"), md_escape(m.desc), r["result"],
            md_escape(failed_cell(r)), fmt_s(r.get("build_s")), fmt_s(r.get("test_s"))))
    counts = {}
    for r in rows:
        counts[r["result"]] = counts.get(r["result"], 0) + 1
    lines.append("")
    lines.append("Totals: " + ", ".join("%s %d" % (k, v) for k, v in sorted(counts.items())) +
                 " (of %d)" % len(rows))
    return "\n".join(lines) + "\n"


def write_report(scratch, rows, header_lines, name=REPORT):
    text = report_text(rows, header_lines)
    with open(os.path.join(scratch, name), "w") as f:
        f.write(text)
    return text


# ---------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser(
        prog="mutation_check.sh",
        description="Apply one-line faults to a scratch copy, rebuild, run ctest, report CAUGHT/SURVIVED/BUILD-FAILED.")
    ap.add_argument("--only", metavar="ID,...", help="run only these mutations (comma-separated ids)")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--keep", action="store_true",
                    help="keep the scratch workspace (sources, build, install; left clean) for the next run; "
                         "without it only the report and the logs are left in the scratch directory")
    ap.add_argument("--fast", action="store_true",
                    help="ctest --stop-on-failure: a caught mutation stops at its first failing test")
    ap.add_argument("--check", action="store_true",
                    help="only check that every pattern is found exactly once in the repository's sources")
    ap.add_argument("--build", action="store_true",
                    help="with --check: also build the scratch copy with each mutation (no tests)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the test run of the unmutated scratch copy")
    ap.add_argument("--ignore-baseline-failures", action="store_true",
                    help="go on when the unmutated suite fails; its failing tests then count for no mutation")
    ap.add_argument("--tests", metavar="REGEX", help="run only the ctest tests matching REGEX (ctest -R)")
    ap.add_argument("--mutations", metavar="FILE", default=MUTATIONS_FILE,
                    help="the mutation list (default: scripts/mutations.txt)")
    ap.add_argument("--scratch", metavar="DIR",
                    default=os.environ.get("MUTATION_SCRATCH", DEFAULT_SCRATCH),
                    help="scratch directory (default: $MUTATION_SCRATCH or %s)" % DEFAULT_SCRATCH)
    args = ap.parse_args()
    if args.build and not args.check:
        ap.error("--build goes with --check")
    jobs_s = os.environ.get("MUTATION_JOBS", "1")
    if not jobs_s.isdigit() or int(jobs_s) < 1:
        ap.error("MUTATION_JOBS must be a positive integer, not '%s'" % jobs_s)
    jobs = int(jobs_s)

    mutations = parse_mutations(args.mutations)
    if args.only:
        wanted = [s.strip() for s in args.only.split(",") if s.strip()]
        known = {m.id: m for m in mutations}
        unknown = [w for w in wanted if w not in known]
        if unknown:
            raise SetupError("--only: unknown mutation id(s) %s (see --list)" % ", ".join(unknown))
        mutations = [known[w] for w in dict.fromkeys(wanted)]

    if args.list:
        for i, m in enumerate(mutations, 1):
            print("%2d  %-32s %-36s %s" % (i, m.id, m.file, m.desc))
        return 0

    # Every pattern must apply to the repository's current sources.
    ok, lines = check_patterns(REPO, mutations)
    print("Patterns against %s (%d mutations):" % (REPO, len(mutations)))
    print("\n".join(lines))
    if not ok:
        print("mutation_check: some patterns no longer apply: update %s" % args.mutations)
        return 1 if args.check else 2
    if args.check and not args.build:
        print("mutation_check: every pattern is found exactly once and changes one line")
        return 0

    signal.signal(signal.SIGTERM, on_sigterm)
    scratch = prepare_scratch(args.scratch)
    logs = os.path.join(scratch, LOGS)
    env = base_env(scratch, jobs)
    rows, mutated_path, original = [], None, None
    report_name = CHECK_REPORT if args.check else REPORT
    started = datetime.datetime.now()
    header = ["# Mutation check", "",
              "Repository: %s; scratch copy: %s; started %s; make -j%d%s." % (
                  REPO, scratch, started.strftime("%Y-%m-%d %H:%M"), jobs, "; ctest --stop-on-failure" if args.fast
                  else ""),
              "Logs: %s/<id>.build.log, <id>.test.log (<id>.rerun.log: the failed tests once more; a test "
              "counts only if it fails again), <id>.diff." % logs]
    try:
        rc = subprocess.run(["bash", os.path.join(REPO, "scripts", "install_deps.sh")], env=env).returncode
        if rc != 0:
            raise SetupError("scripts/install_deps.sh failed")
        t0 = time.time()
        copied, deleted = sync_tree(REPO, scratch)
        print("Scratch copy %s: %d files copied, %d deleted (%.1f s)" % (scratch, copied, deleted, time.time() - t0))
        print("Building the scratch copy (colcon, make -j%d; a first build takes ~10 min) ..." % jobs, flush=True)
        rc, secs = colcon_build(scratch, env, os.path.join(logs, "00_scratch_build.log"))
        if rc != 0:
            print_tail(os.path.join(logs, "00_scratch_build.log"))
            raise SetupError("the unmutated scratch copy does not build (%s)" % os.path.join(logs, "00_scratch_build.log"))
        print("  built in %s" % fmt_s(secs))
        tenv = sourced_env(scratch, env)
        names = short_test_names(scratch, tenv)

        ignored = set()
        if not args.check and not args.no_baseline:
            print("Baseline: the test suite on the unmutated copy ...", flush=True)
            r = ctest(scratch, tenv, os.path.join(logs, "00_baseline.test.log"), False, args.tests)
            failed = r["failed"]
            print("  %d tests, %d failed (%s)%s%s" % (
                r["total"], len(failed), fmt_s(r["secs"]), (": " + ", ".join(display(names, failed))) if failed else "",
                ("; flaky (failed, then passed on rerun): " + ", ".join(display(names, r["flaky"])))
                if r["flaky"] else ""))
            if r["total"] == 0 or (r["rc"] != 0 and not failed and not r["flaky"]):
                raise SetupError("ctest found no tests or did not run (%s)" % os.path.join(logs, "00_baseline.test.log"))
            if r["flaky"]:
                header.append("Flaky in the baseline (failed, then passed on rerun): %s."
                              % ", ".join(display(names, r["flaky"])))
            if failed:
                if not args.ignore_baseline_failures:
                    raise SetupError("the unmutated suite fails (%s): fix that first, or pass "
                                     "--ignore-baseline-failures" % ", ".join(display(names, failed)))
                ignored = set(failed)
                header.append("Baseline failures, ignored: %s." % ", ".join(sorted(display(names, failed))))

        for i, m in enumerate(mutations, 1):
            row = {"m": m, "result": "ERROR", "failed": []}
            rows.append(row)
            path = os.path.join(scratch, m.file)
            print("[%d/%d] %s (%s): %s" % (i, len(mutations), m.id, m.file, m.desc), flush=True)
            try:
                original = read(path)
                text, row["line"] = m.apply_to(original)
            except (OSError, PatternError) as e:
                row["result"] = "PATTERN-MISSING"
                print("  PATTERN-MISSING: %s" % e)
                continue
            mutated_path = path
            try:
                write(path, text)
                with open(os.path.join(logs, m.id + ".diff"), "w") as f:
                    f.write("--- %s:%d\n-%s\n+%s\n" % (m.file, row["line"], original.split("\n")[row["line"] - 1],
                                                       text.split("\n")[row["line"] - 1]))
                rc, row["build_s"] = colcon_build(scratch, env, os.path.join(logs, m.id + ".build.log"))
                if rc != 0:
                    row["result"] = "BUILD-FAILED"
                    print("  BUILD-FAILED after %s (%s)" % (fmt_s(row["build_s"]),
                                                            os.path.join(logs, m.id + ".build.log")))
                    print_tail(os.path.join(logs, m.id + ".build.log"), 15)
                    continue
                if args.check:
                    row["result"] = "BUILDS"
                    print("  builds (%s)" % fmt_s(row["build_s"]))
                    continue
                print("  built in %s; testing ..." % fmt_s(row["build_s"]), flush=True)
                r = ctest(scratch, tenv, os.path.join(logs, m.id + ".test.log"), args.fast, args.tests)
                row["test_s"] = r["secs"]
                row["failed"] = display(names, [t for t in r["failed"] if t not in ignored])
                row["flaky"] = display(names, r["flaky"])
                if row["failed"]:
                    row["result"] = "CAUGHT"
                elif r["total"] > 0 and (r["rc"] == 0 or r["failed"] or r["flaky"]):
                    row["result"] = "SURVIVED"
                else:
                    row["result"] = "ERROR"  # ctest failed without naming a test
                print("  %s in %s (%d tests run%s%s)" % (
                    row["result"], fmt_s(row["test_s"]), r["total"],
                    ("; failed: " + ", ".join(row["failed"])) if row["failed"] else "",
                    ("; flaky, passed on rerun: " + ", ".join(row["flaky"])) if row["flaky"] else ""), flush=True)
            finally:
                write(path, original)  # exactly the original bytes, with a fresh mtime
                mutated_path = None
                if read(path) != original:
                    raise SetupError("%s: could not be restored" % path)
                write_report(scratch, rows, header, report_name)

        if args.keep and rows:
            print("Rebuilding the restored scratch copy (--keep) ...", flush=True)
            rc, secs = colcon_build(scratch, env, os.path.join(logs, "99_restore_build.log"))
            print("  %s (%s)" % ("built" if rc == 0 else "FAILED", fmt_s(secs)))
    except KeyboardInterrupt:
        print("\nmutation_check: interrupted")
        if mutated_path is not None:
            write(mutated_path, original)
        if rows and rows[-1]["result"] == "ERROR":
            rows[-1]["result"] = "INTERRUPTED"
        if rows:
            print(write_report(scratch, rows, header + ["", "**Interrupted**: partial table."], report_name))
        return 130
    except SetupError as e:
        if mutated_path is not None:
            write(mutated_path, original)
        print("mutation_check: %s" % e)
        return 2

    elapsed = (datetime.datetime.now() - started).total_seconds()
    header.append("Finished after %s." % fmt_s(elapsed))
    text = write_report(scratch, rows, header, report_name)
    if not args.keep:
        clean_workspace(scratch)
    print()
    print(text)
    print("Report: %s" % os.path.join(scratch, report_name))
    good = "BUILDS" if args.check else "CAUGHT"
    return 0 if rows and all(r["result"] == good for r in rows) else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except SetupError as e:
        print("mutation_check: %s" % e)
        sys.exit(2)
