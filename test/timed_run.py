"""subprocess.run for the Python tests in test/: every command has a time limit.

A hung poi_run (or poi_report.py, poi_sweep.py, ...) must fail its test, not
block CI.  run() is subprocess.run with a mandatory timeout; on expiry the
command (with own_group=True its whole process group, e.g. poi_sweep's poi_run
children) is killed and an AssertionError names the command and the limit.
With check=True (the default) a non-zero exit status is an AssertionError that
names the command, the status and the end of its stderr."""
import os
import shlex
import signal
import subprocess
import time


def describe(cmd):
    return " ".join(shlex.quote(str(c)) for c in cmd) if isinstance(cmd, (list, tuple)) else str(cmd)


def _kill(p, own_group):
    try:
        if own_group:
            os.killpg(p.pid, signal.SIGKILL)
        else:
            p.kill()
    except ProcessLookupError:
        pass


def run(cmd, timeout, check=True, input=None, capture_output=False, own_group=False, **kwargs):
    """Runs cmd to completion within timeout seconds; returns a CompletedProcess
    with .seconds (wall time).  kwargs go to subprocess.Popen (text defaults to True)."""
    if timeout is None or timeout <= 0:
        raise ValueError("timed_run.run needs a positive timeout")
    kwargs.setdefault("text", True)
    if capture_output:
        kwargs["stdout"] = kwargs["stderr"] = subprocess.PIPE
    if input is not None:
        kwargs["stdin"] = subprocess.PIPE
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, start_new_session=own_group, **kwargs)
    try:
        out, err = p.communicate(input=input, timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(p, own_group)
        p.communicate()
        raise AssertionError("timed out after %g s (the test's limit; killed): %s" % (timeout, describe(cmd)))
    except BaseException:
        _kill(p, own_group)
        p.wait()
        raise
    cp = subprocess.CompletedProcess(cmd, p.returncode, out, err)
    cp.seconds = time.monotonic() - t0
    if check and p.returncode != 0:
        tail = "" if not isinstance(err, str) else "\n".join(err.strip().splitlines()[-10:])
        raise AssertionError("exit status %d after %.1f s: %s\n%s" % (p.returncode, cp.seconds, describe(cmd), tail))
    return cp
