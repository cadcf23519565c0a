#!/usr/bin/python3
"""roslaunch that says whether the run worked: its exit status is non-zero
when a node died abnormally or the run did not finish, which roslaunch itself
never says (it exits 0 when a required node crashes).

usage: run_launch.py [--log FILE] [--expect FILE]... [--timeout S] [--network isolated|host] -- ROSLAUNCH_ARGS...

- Runs `roslaunch ROSLAUNCH_ARGS...`, its output to --log (default: stdout).
- Network (--network, default $POI_MOTION_NETWORK, else isolated): `isolated`
  runs roslaunch in a network namespace of its own with only the loopback
  interface up (and ROS_HOSTNAME=localhost unless ROS_HOSTNAME or ROS_IP is
  set), so nothing of the run is reachable from another host or from the rest
  of this one: not the master, not the TCPROS servers, not the XML-RPC server
  of each roscpp node, which listens on 0.0.0.0 whatever ROS_HOSTNAME says.
  `unshare -n` as root, else `unshare -rn` (a user namespace too); when
  neither works it fails rather than run unisolated.  `host`: no namespace,
  as plain roslaunch (a multi-host setup; set ROS_IP / ROS_MASTER_URI
  yourself; the nodes then listen on every interface).  scripts/isolated.sh
  runs any command the same way (exec_in_network() below); scripts/join.sh
  runs a command inside a running launch's namespace.
- SIGINT / SIGTERM stop roslaunch (SIGINT to its process group, SIGKILL 30 s
  later) before run_launch exits (status 128 + the signal).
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
import shlex
import signal
import subprocess
import sys

DIED = re.compile(r"process has died \[pid (\d+), exit code (-?\d+), cmd ([^\]\n]*)")
UNFINISHED = "before the job's last"
NETWORKS = ("isolated", "host")
# Runs in the new namespace, before the command: brings `lo` up (a new network
# namespace has only lo, and it is down; the kernel gives it 127.0.0.1 and ::1
# when it comes up), then becomes the command.  ioctl, so iproute2 is not needed.
# Loopback is the only address there, so ROS_HOSTNAME defaults to localhost.
LO_UP_AND_EXEC = (
    "import fcntl, os, socket, struct, sys\n"
    "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
    "flags = struct.unpack('16sH', fcntl.ioctl(s, 0x8913, struct.pack('16sH22x', b'lo', 0))[:18])[1]\n"  # SIOCGIFFLAGS
    "fcntl.ioctl(s, 0x8914, struct.pack('16sH22x', b'lo', flags | 1))\n"  # SIOCSIFFLAGS, IFF_UP
    "s.close()\n"
    "if not os.environ.get('ROS_HOSTNAME') and not os.environ.get('ROS_IP'):\n"
    "    os.environ['ROS_HOSTNAME'] = 'localhost'\n"
    "try:\n"
    "    os.execvp(sys.argv[1], sys.argv[1:])\n"
    "except OSError as e:\n"
    "    sys.exit('isolated: cannot run %s: %s' % (sys.argv[1], e))\n")


class NetworkError(Exception):
    """No private network namespace could be made (or a bad POI_MOTION_NETWORK)."""


def network_mode(value=None):
    """--network's value, else $POI_MOTION_NETWORK, else 'isolated'."""
    mode = value if value is not None else (os.environ.get("POI_MOTION_NETWORK") or "isolated")
    if mode not in NETWORKS:
        raise NetworkError("POI_MOTION_NETWORK = %r: must be 'isolated' (the default) or 'host'" % mode)
    return mode


def isolated_argv(cmd):
    """cmd, prefixed so that it runs in a new network namespace with lo up.
    Tries `unshare -n` (root), then `unshare -rn` (an unprivileged user
    namespace); NetworkError when neither works.  $POI_MOTION_UNSHARE names
    the unshare program (default: unshare on PATH; the tests use a fake)."""
    unshare = os.environ.get("POI_MOTION_UNSHARE") or "unshare"
    tried = []
    for flags in (["-n"], ["-r", "-n"]) if os.geteuid() == 0 else (["-r", "-n"],):
        probe = [unshare] + flags + ["true"]
        try:
            r = subprocess.run(probe, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, timeout=30)
        except (OSError, subprocess.SubprocessError) as e:
            tried.append("%s: %s" % (shlex.join(probe), e))
            continue
        if r.returncode == 0:
            return [unshare] + flags + ["--", "/usr/bin/python3", "-c", LO_UP_AND_EXEC] + list(cmd)
        tried.append("%s: %s" % (shlex.join(probe), (r.stderr.strip() or "exit status %d" % r.returncode)))
    raise NetworkError(
        "cannot make a private network namespace for the run (%s).  Run as root, or allow unprivileged user "
        "namespaces (sysctl kernel.unprivileged_userns_clone=1, user.max_user_namespaces > 0; a container needs "
        "them or CAP_SYS_ADMIN), or set POI_MOTION_NETWORK=host to run without isolation (then every node's "
        "XML-RPC server, and with ROS_IP its TCPROS server too, listens on every interface)" % "; ".join(tried))


def network_argv(cmd, mode=None):
    """cmd as the network mode wants it run."""
    return isolated_argv(cmd) if network_mode(mode) == "isolated" else list(cmd)


def exec_in_network(cmd, mode=None):
    """Becomes cmd, in a network namespace of its own unless the mode is host
    (scripts/isolated.sh).  Exits with status 1 and the reason on stderr when
    isolation is wanted and impossible: never runs unisolated instead."""
    try:
        argv = network_argv(cmd, mode)
    except NetworkError as e:
        sys.stderr.write("isolated: %s\n" % e)
        sys.exit(1)
    try:
        os.execvp(argv[0], argv)
    except OSError as e:
        sys.stderr.write("isolated: cannot run %s: %s\n" % (argv[0], e))
        sys.exit(127)


class Interrupted(Exception):
    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


def on_signal(signum, frame):
    raise Interrupted(signum)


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
    ap.add_argument("--network", choices=NETWORKS, default=None,
                    help="isolated: roslaunch in a private network namespace (the default, or $POI_MOTION_NETWORK); "
                         "host: on this host's network (multi-host setups)")
    ap.add_argument("roslaunch_args", nargs=argparse.REMAINDER)
    a = ap.parse_args(argv)
    args = a.roslaunch_args[1:] if a.roslaunch_args[:1] == ["--"] else a.roslaunch_args
    if not args:
        ap.error("no roslaunch arguments (after --)")
    if not (a.timeout > 0):
        ap.error("--timeout = %r: must be > 0 seconds" % a.timeout)
    try:
        cmd = network_argv(["roslaunch"] + args, a.network)
    except NetworkError as e:
        sys.stderr.write("run_launch: %s\n" % e)
        return 1
    interrupted = None
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    except Interrupted as e:
        return 128 + e.signum
    try:
        out, _ = p.communicate(timeout=a.timeout)
        timed_out = False
    except (subprocess.TimeoutExpired, Interrupted) as e:
        # roslaunch runs in a session of its own (a Ctrl-C reaches run_launch only): stop it and all it started.
        interrupted = e.signum if isinstance(e, Interrupted) else None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        try:
            os.killpg(p.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            out, _ = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            out, _ = p.communicate()
        timed_out = interrupted is None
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
    if interrupted is not None:
        sys.stderr.write("run_launch: stopped by signal %d; roslaunch stopped with it\n" % interrupted)
        return 128 + interrupted
    for r in reasons:
        sys.stderr.write("run_launch: %s\n" % r)
    return 1 if reasons else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
