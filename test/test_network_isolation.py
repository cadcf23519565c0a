#!/usr/bin/python3
"""Nothing of a run is reachable from outside it by default (issue 12).

roscpp binds each node's XML-RPC server to 0.0.0.0 whatever ROS_HOSTNAME says
(and its TCPROS server too with ROS_IP on a real address), so the scripts run
roslaunch in a network namespace of its own (run_launch.py, by default;
scripts/isolated.sh for any command).  This test starts a real launch
(experiment.launch, one die, synthetic machine, nodelets, shutdown_when_done
false so that it stays up) through scripts/run_launch.py with its defaults,
waits for its nodes, lists every listening TCP socket of the launch's
processes (/proc/PID/net/tcp and tcp6, matched to the processes by the
socket inodes in /proc/PID/fd), checks that the master and a TCPROS server of
every node are among them, and connects to each port from the test's own
namespace, on 127.0.0.1, ::1 and every other address the namespace has: each
attempt must fail, while the same ports answer from inside the launch's
namespace (scripts/join.sh).  The control, POI_MOTION_NETWORK=host: the same
launch on the test's network, where a TCPROS port does answer on a
non-loopback address.  When the test's namespace has no such address (under
run_tests.sh, which runs `colcon test` in a namespace of its own), both
checks run again in a lab namespace that has one (10.251.0.1 on its lo);
when that cannot be made either, the controls are skipped, saying why.

Every process the test starts is stopped at the end (SIGTERM to run_launch.py,
which stops roslaunch; then SIGKILL to whatever of the launch is left: the
processes in the launch's private namespace, or the recorded descendants of
roslaunch in host mode).  The whole test ends within TOTAL_TIMEOUT_S.

usage: test_network_isolation.py LAUNCH SCENARIO SCRIPTS_DIR [--lab]   (workspace sourced, or devel's env.sh)
       test_network_isolation.py --probe nodes MASTER_PORT | --probe connect PORT...   (internal)
"""
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import xmlrpc.client

HERE = os.path.dirname(os.path.abspath(__file__))
THIS = os.path.abspath(__file__)
TOTAL_TIMEOUT_S = 420       # the whole test (the lab's own run included)
LAB_TIMEOUT_S = 240         # the lab's run of the two launch checks
STARTUP_TIMEOUT_S = 90      # a launch's nodes up (3-8 s here)
LAUNCH_LIMIT_S = 300        # run_launch.py --timeout: a forgotten launch ends by itself
CONNECT_TIMEOUT_S = 2.0
LAB_ADDRESS = "10.251.0.1"
# The roscpp nodes of experiment.launch, synthetic machine, nodelets (send_job.py,
# rospy, is gone once the one-die job is done).
CPP_NODES = ["/rosout", "/poi_manager", "/table_sim", "/evaluator", "/controller"]


# ---------------------------------------------------------------------------
# /proc: processes, namespaces, sockets, addresses

def proc_stat(pid):
    """(ppid, start time) of a live process, else None."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[19])


def all_pids():
    return [int(e) for e in os.listdir("/proc") if e.isdigit()]


def descendants(root):
    """root and every live process below it."""
    children = {}
    for pid in all_pids():
        st = proc_stat(pid)
        if st:
            children.setdefault(st[0], []).append(pid)
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        if proc_stat(pid):
            out.append(pid)
            todo.extend(children.get(pid, []))
    return out


def netns(pid="self"):
    try:
        return os.readlink("/proc/%s/ns/net" % pid)
    except OSError:
        return None


def cmdline(pid):
    try:
        with open("/proc/%d/cmdline" % pid, "rb") as f:
            return [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
    except OSError:
        return []


def describe_process(pid):
    args = cmdline(pid)
    name = next((a.split(":=", 1)[1] for a in args if a.startswith("__name:=")), "")
    prog = os.path.basename(args[1] if len(args) > 1 and args[0].endswith("python3") else (args[0] if args else "?"))
    return ("%s (%s)" % (prog, name)) if name else prog


def socket_inodes(pid):
    inodes = set()
    try:
        for fd in os.listdir("/proc/%d/fd" % pid):
            try:
                link = os.readlink("/proc/%d/fd/%s" % (pid, fd))
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(int(link[8:-1]))
    except OSError:
        pass
    return inodes


def hex_address(h):
    """/proc/net/tcp{,6}'s address: 32-bit words in host (little-endian) order."""
    raw = bytes.fromhex(h)
    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return socket.inet_ntop(socket.AF_INET if len(raw) == 4 else socket.AF_INET6, raw)


def listen_table(path):
    """[(address, port, inode)] of the LISTEN sockets in a /proc/.../net/tcp{,6} file."""
    rows = []
    try:
        with open(path) as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[3] != "0A":  # TCP_LISTEN
                    continue
                addr, port = cols[1].split(":")
                rows.append((hex_address(addr), int(port, 16), int(cols[9])))
    except OSError:
        pass
    return rows


def namespace_listeners(pid):
    """Every listening TCP socket of pid's network namespace."""
    return listen_table("/proc/%s/net/tcp" % pid) + listen_table("/proc/%s/net/tcp6" % pid)


def launch_sockets(pids):
    """The listening sockets of these processes: [dict(pid, what, address, port)]."""
    owner = {}
    for pid in pids:
        for inode in socket_inodes(pid):
            owner.setdefault(inode, pid)
    seen, out = set(), []
    for ns_pid in {netns(p): p for p in pids if netns(p)}.values():
        for addr, port, inode in namespace_listeners(ns_pid):
            if inode in owner and inode not in seen:
                seen.add(inode)
                out.append({"pid": owner[inode], "what": describe_process(owner[inode]), "address": addr,
                            "port": port, "inode": inode})
    return sorted(out, key=lambda s: (s["pid"], s["port"]))


def own_addresses():
    """The addresses of this namespace: (IPv4 list, IPv6 list of (address, scope id))."""
    v4 = []
    try:
        with open("/proc/net/fib_trie") as f:
            lines = f.read().splitlines()
        for prev, line in zip(lines, lines[1:]):
            if line.strip() == "/32 host LOCAL":
                a = prev.strip().lstrip("|-+ ").strip()
                if a not in v4:
                    v4.append(a)
    except OSError:
        pass
    v6 = []
    try:
        with open("/proc/net/if_inet6") as f:
            for line in f:
                cols = line.split()
                a = socket.inet_ntop(socket.AF_INET6, bytes.fromhex(cols[0]))
                v6.append((a, int(cols[1], 16) if a.startswith("fe80") else 0))
    except OSError:
        pass
    return v4, v6


def outside_targets():
    """Where a client in the test's namespace would try: loopback first, then the rest."""
    v4, v6 = own_addresses()
    targets = [("127.0.0.1", 0)] + [(a, 0) for a in v4 if not a.startswith("127.")]
    targets += [(a, s) for a, s in v6]
    return targets


def is_loopback(address):
    return address.startswith("127.") or address == "::1"


def connect(address, port, scope=0):
    """'connected' or why not."""
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    dest = (address, port, 0, scope) if family == socket.AF_INET6 else (address, port)
    s = socket.socket(family, socket.SOCK_STREAM)
    s.settimeout(CONNECT_TIMEOUT_S)
    try:
        s.connect(dest)
        return "connected"
    except socket.timeout:
        return "timeout"
    except OSError as e:
        return type(e).__name__ if type(e) is not OSError else "errno %s" % e.errno
    finally:
        s.close()


def listening_here(port):
    """A socket of the test's own namespace listens on this port (an attempt on it would not say anything)."""
    return any(p == port for _, p, _ in namespace_listeners("self"))


def probe_main(args):
    """--probe nodes PORT: {node: XML-RPC port} from the master; --probe connect PORT...: {port: result} on
    127.0.0.1.  Runs in the launch's namespace (scripts/join.sh) or in the test's."""
    if args[0] == "nodes":
        master = xmlrpc.client.ServerProxy("http://127.0.0.1:%s" % args[1])
        socket.setdefaulttimeout(5.0)
        nodes = {}
        try:
            code, _, state = master.getSystemState("/network_isolation_probe")
            names = sorted({n for kind in state for _, ns in kind for n in ns})
            for n in names:
                code, _, uri = master.lookupNode("/network_isolation_probe", n)
                if code == 1:
                    nodes[n] = int(uri.rstrip("/").rsplit(":", 1)[1])
        except (OSError, xmlrpc.client.Error):
            pass
        print(json.dumps(nodes))
    elif args[0] == "connect":
        print(json.dumps({p: connect("127.0.0.1", int(p)) for p in args[1:]}))
    return 0


# ---------------------------------------------------------------------------
# A launch through run_launch.py, and its clean-up

class Launch:
    def __init__(self, case, tmp, network, port, multi_host=None):
        self.case, self.network, self.port = case, network, port
        self.log = os.path.join(tmp, "launch_%s_%d.log" % (network, port))
        self.out = os.path.join(tmp, "run_launch_%s_%d.out" % (network, port))
        self.env = dict(os.environ, ROS_HOSTNAME="localhost", ROS_MASTER_URI="http://127.0.0.1:%d" % port,
                        ROS_HOME=os.path.join(tmp, "ros_home"), PYTHONDONTWRITEBYTECODE="1")
        self.env["PATH"] = "/usr/bin:/bin:/usr/sbin:/sbin:" + self.env.get("PATH", "")
        self.env.pop("POI_MOTION_NETWORK", None)  # isolated: the default, nothing said
        if network == "host":
            self.env["POI_MOTION_NETWORK"] = "host"
        if multi_host:  # what the README asks of a multi-host setup: ROS_IP and ROS_MASTER_URI on a real address
            self.env.pop("ROS_HOSTNAME")
            self.env.update(ROS_IP=multi_host, ROS_MASTER_URI="http://%s:%d" % (multi_host, port))
        self.proc = None
        self.roslaunch = None
        self.ns = None
        self.known = {}  # pid -> start time: every process of the launch seen

    def __enter__(self):
        cmd = ["/usr/bin/python3", os.path.join(SCRIPTS, "run_launch.py"), "--timeout", str(LAUNCH_LIMIT_S),
               "--log", self.log, "--", "-p", str(self.port), LAUNCH, "scenario:=" + SCENARIO,
               "machine:=synthetic", "shutdown_when_done:=false"]
        with open(self.out, "w") as out:
            self.proc = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)
        return self

    def remember(self):
        if self.roslaunch is None:
            # run_launch.py's own child (unshare execs the command; a fork of roslaunch would look the same)
            for pid in descendants(self.proc.pid):
                if (proc_stat(pid) or (0,))[0] == self.proc.pid and \
                        any(os.path.basename(a) == "roslaunch" for a in cmdline(pid)[:2]):
                    self.roslaunch = pid
                    self.ns = netns(pid)
        pids = descendants(self.roslaunch) if self.roslaunch else []
        for pid in pids:
            st = proc_stat(pid)
            if st:
                self.known[pid] = st[1]
        return pids

    def tail(self):
        text = ""
        for path in (self.out, self.log):
            try:
                with open(path, errors="replace") as f:
                    text += "--- %s:\n%s\n" % (path, f.read()[-3000:])
            except OSError:
                pass
        return text

    def probe(self, *args):
        """The probe, in the launch's namespace (through scripts/join.sh when it has one of its own)."""
        cmd = ["/usr/bin/python3", THIS, "--probe"] + [str(a) for a in args]
        if self.ns != netns():
            cmd = ["bash", os.path.join(SCRIPTS, "join.sh"), str(self.roslaunch)] + cmd
        r = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=60)
        self.case.assertEqual(r.returncode, 0, "probe %s failed: %s" % (" ".join(cmd), r.stderr[-2000:]))
        return json.loads(r.stdout)

    def wait_ready(self):
        """(nodes {name: xmlrpc port}, the launch's listening sockets) once every roscpp node listens."""
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        last = nodes = None
        while True:
            self.case.assertIsNone(self.proc.poll(), "run_launch.py ended (status %s) before its nodes were up\n%s"
                                   % (self.proc.returncode, self.tail()))
            pids = self.remember()
            if self.roslaunch and self.ns:
                nodes = self.probe("nodes", self.port)
                socks = launch_sockets(pids)
                ports_of = {}
                for s in socks:
                    ports_of.setdefault(s["pid"], set()).add(s["port"])
                pid_of_port = {s["port"]: s["pid"] for s in socks}
                ready = all(n in nodes and nodes[n] in pid_of_port and
                            len(ports_of[pid_of_port[nodes[n]]]) >= 2 for n in CPP_NODES)
                # ... and the listing stays the same for a second (send_job.py, rospy, is gone after the
                # job, and its sockets with it), every socket of a private namespace with its process.
                here = {s["inode"] for s in socks}
                if self.ns != netns():
                    ready = ready and here == {i for _, _, i in namespace_listeners(self.roslaunch)}
                if ready and self.port in pid_of_port:
                    if here == last:
                        return nodes, socks
                    last = here
                else:
                    last = None
            if time.monotonic() > deadline:
                seen = "roslaunch pid %s; nodes %s; listening %s" % (
                    self.roslaunch, nodes,
                    ["%s %s:%d" % (s["what"], s["address"], s["port"]) for s in launch_sockets(pids)])
                self.stop()  # run_launch.py writes roslaunch's output to its log when it stops
                self.case.fail("the launch's nodes were not up within %d s (%s)\n%s"
                               % (STARTUP_TIMEOUT_S, seen, self.tail()))
            time.sleep(1.0)

    def __exit__(self, *exc):
        self.stop()
        return False

    def stop(self):
        if self.proc is None:
            return
        self.remember()
        # run_launch.py stops roslaunch (SIGINT to it, SIGKILL 30 s later) when it gets SIGTERM.
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
        try:
            self.proc.wait(timeout=45)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        # Whatever of the launch is left: in its own namespace every process is the launch's; on the host
        # network only those seen below roslaunch (same pid, same start time).
        left = []
        for pid in all_pids():
            st = proc_stat(pid)
            if not st or pid == os.getpid():
                continue
            private = self.ns is not None and self.ns != netns() and netns(pid) == self.ns
            if private or self.known.get(pid) == st[1]:
                left.append(pid)
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if left:
            sys.stderr.write("test_network_isolation: killed %d process(es) left by the launch: %s\n"
                             % (len(left), " ".join(map(str, left))))
        self.proc = None


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def print_sockets(title, nodes, socks):
    xmlrpc_of = {p: n for n, p in nodes.items()}
    print("\n%s: %d listening sockets" % (title, len(socks)))
    for s in socks:
        role = "XML-RPC of " + xmlrpc_of[s["port"]] if s["port"] in xmlrpc_of else ""
        print("  pid %-7d %-30s %s:%d %s" % (s["pid"], s["what"], s["address"], s["port"], role))


# ---------------------------------------------------------------------------

class NetworkIsolation(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="poi_netiso_")

    def launch(self, network, multi_host=None):
        port = free_port()
        while listening_here(port):
            port = free_port()
        return Launch(self, self.tmp, network, port, multi_host)

    def node_roles(self, nodes, socks, master_port):
        """{node: (pid, xmlrpc port, [tcpros ports])}; asserts the master and a TCPROS server per roscpp node."""
        self.assertIn(master_port, [s["port"] for s in socks], "no master listening on %d" % master_port)
        by_port = {s["port"]: s for s in socks}
        roles = {}
        for n in CPP_NODES:
            self.assertIn(n, nodes, "node %s not registered with the master" % n)
            self.assertIn(nodes[n], by_port, "%s: its XML-RPC port %d is not among the launch's sockets"
                          % (n, nodes[n]))
            pid = by_port[nodes[n]]["pid"]
            tcpros = sorted(s["port"] for s in socks if s["pid"] == pid and s["port"] != nodes[n])
            self.assertGreaterEqual(len(tcpros), 1, "%s (pid %d): no TCPROS server listening" % (n, pid))
            roles[n] = (pid, nodes[n], tcpros)
        return roles

    def test_isolated_launch_is_unreachable_from_outside(self):
        targets = outside_targets()
        with self.launch("isolated") as run:
            nodes, socks = run.wait_ready()
            print_sockets("isolated launch (pid %d, %s; test in %s)" % (run.roslaunch, run.ns, netns()),
                          nodes, socks)
            self.assertNotEqual(run.ns, netns(), "the launch runs in the test's own network namespace")
            roles = self.node_roles(nodes, socks, run.port)
            # Everything that listens in the launch's namespace is the launch's (the namespace is its own).
            in_ns = [p for p in all_pids() if proc_stat(p) and netns(p) == run.ns]
            below = set(run.remember())
            every = launch_sockets(in_ns)
            print("  in its namespace: %d processes, %d listening sockets; not below roslaunch: %s"
                  % (len(in_ns), len(every), ["%d %s" % (p, describe_process(p)) for p in in_ns if p not in below]))
            foreign = [s for s in every if s["pid"] not in below]
            self.assertEqual(foreign, [], "listeners in the launch's namespace that are not the launch's")
            unowned = {i for _, _, i in namespace_listeners(run.roslaunch)} - {s["inode"] for s in every}
            self.assertEqual(unowned, set(), "listening sockets of the launch's namespace with no process")
            wildcard = [s for s in socks if s["address"] in ("0.0.0.0", "::")]
            print("  of which on every interface of its namespace (0.0.0.0 / ::): %d; TCPROS: %s"
                  % (len(wildcard), ", ".join("%s %s" % (n, r[2]) for n, r in roles.items())))
            ports = sorted({s["port"] for s in socks})
            # They are live: from inside the launch's namespace (scripts/join.sh) every one answers.
            inside = run.probe("connect", *ports)
            self.assertEqual({int(p): r for p, r in inside.items()}, {p: "connected" for p in ports},
                             "from inside the launch's namespace")
            print("  from inside its namespace (scripts/join.sh), 127.0.0.1: %d of %d ports answer"
                  % (sum(r == "connected" for r in inside.values()), len(ports)))
            results, reached, skipped = {}, [], []
            for port in ports:
                if listening_here(port):
                    skipped.append(port)  # a socket of the test's own namespace has it: says nothing
                    continue
                for addr, scope in targets:
                    r = connect(addr, port, scope)
                    results[(addr, port)] = r
                    if r == "connected":
                        reached.append("%s:%d" % (addr, port))
            summary = {}
            for (addr, _), r in results.items():
                summary.setdefault(addr, {}).setdefault(r, 0)
                summary[addr][r] += 1
            print("  from the test's namespace: %d attempts on %d ports x %d addresses (%s):"
                  % (len(results), len(ports) - len(skipped), len(targets), ", ".join(a for a, _ in targets)))
            for addr, counts in summary.items():
                print("    %-28s %s" % (addr, ", ".join("%s %d" % kv for kv in sorted(counts.items()))))
            if skipped:
                print("  not tried (the test's own namespace listens on them too): %s" % skipped)
            self.assertEqual(reached, [], "reachable from outside the launch's namespace")
            self.assertIn(run.port, [p for (_, p) in results], "the master's port was not tried")
            self.assertTrue(all(p in [q for (_, q) in results] for r in roles.values() for p in r[2]),
                            "a TCPROS port was not tried")
            run.stop()
        self.assertEqual([p for p in all_pids() if proc_stat(p) and netns(p) == run.ns], [],
                         "processes left in the launch's namespace")

    def outside(self):
        """The test's non-loopback IPv4 addresses, or None once the lab has run in their stead."""
        v4, _ = own_addresses()
        outside = [a for a in v4 if not is_loopback(a)]
        if not outside:
            if LAB:
                self.fail("the lab namespace has no %s" % LAB_ADDRESS)
            if not hasattr(NetworkIsolation, "lab_result"):  # once, for both controls
                NetworkIsolation.lab_result = False
                NetworkIsolation.lab_result = self.lab()
            if NetworkIsolation.lab_result is False:
                self.fail("the checks in the lab namespace failed (see the first control's output)")
            if NetworkIsolation.lab_result is not True:
                self.skipTest(NetworkIsolation.lab_result)
            return None
        return outside

    def test_host_network_control_is_reachable(self):
        """Control: POI_MOTION_NETWORK=host, ROS_HOSTNAME=localhost; node XML-RPC answers outside.

        roscpp's TCPROS servers then listen on 127.0.0.1, but its XML-RPC servers (xmlrpcpp) on 0.0.0.0."""
        outside = self.outside()
        if outside is None:
            print("(ran in the lab namespace, above)")
            return
        with self.launch("host") as run:
            nodes, socks = run.wait_ready()
            print_sockets("POI_MOTION_NETWORK=host launch, ROS_HOSTNAME=localhost (pid %d, %s, the test's own)"
                          % (run.roslaunch, run.ns), nodes, socks)
            self.assertEqual(run.ns, netns())
            roles = self.node_roles(nodes, socks, run.port)
            reached = self.try_nodes(roles, outside)
            self.assertTrue(any(kind == "XML-RPC" for kind, _ in reached),
                            "without isolation no node's XML-RPC port answered on %s" % outside)

    def test_host_network_multi_host_tcpros_is_reachable(self):
        """Control: POI_MOTION_NETWORK=host, ROS_IP on a real address (multi-host); TCPROS answers."""
        outside = self.outside()
        if outside is None:
            print("(ran in the lab namespace, above)")
            return
        with self.launch("host", multi_host=outside[0]) as run:
            nodes, socks = run.wait_ready()
            print_sockets("POI_MOTION_NETWORK=host launch, ROS_IP=%s (pid %d)" % (outside[0], run.roslaunch),
                          nodes, socks)
            roles = self.node_roles(nodes, socks, run.port)
            reached = self.try_nodes(roles, outside)
            self.assertTrue(any(kind == "TCPROS" for kind, _ in reached),
                            "multi-host: no TCPROS port answered on %s" % outside)
            self.assertEqual(connect(outside[0], run.port), "connected", "multi-host: the master")

    def try_nodes(self, roles, outside):
        """[(XML-RPC | TCPROS, where)] of the node ports that answer on the outside addresses; prints all."""
        reached = []
        counts = {}
        for n, (pid, xmlrpc_port, tcpros) in roles.items():
            for kind, port in [("XML-RPC", xmlrpc_port)] + [("TCPROS", p) for p in tcpros]:
                for addr in outside:
                    r = connect(addr, port)
                    counts.setdefault(kind, {}).setdefault(r, 0)
                    counts[kind][r] += 1
                    if r == "connected":
                        reached.append((kind, "%s:%d (%s)" % (addr, port, n)))
        for kind, c in sorted(counts.items()):
            print("  %-7s ports of the %d roscpp nodes on %s: %s" % (kind, len(roles), ", ".join(outside),
                                                                    ", ".join("%s %d" % kv for kv in sorted(c.items()))))
        return reached

    def lab(self):
        """The launch checks again, in a namespace of their own that has LAB_ADDRESS: True, or why it could
        not be made."""
        # The address on lo (no kernel module needed, as a dummy interface would): not a loopback address, so
        # a socket bound to 127.0.0.1 does not answer on it and one bound to 0.0.0.0 does, as for a client on
        # another host.
        setup = "set -e; ip link set lo up; ip addr add %s/32 dev lo; exec \"$@\"" % LAB_ADDRESS
        test = ["/usr/bin/python3", THIS, LAUNCH, SCENARIO, SCRIPTS, "--lab"]
        made = None
        for flags in (["-n"], ["-r", "-n"]) if os.geteuid() == 0 else (["-r", "-n"],):
            probe = ["unshare"] + flags + ["sh", "-c", setup, "sh", "true"]
            try:
                r = subprocess.run(probe, capture_output=True, text=True, timeout=30)
            except (OSError, subprocess.SubprocessError) as e:
                r = None
                why = str(e)
            if r is not None and r.returncode == 0:
                made = ["unshare"] + flags + ["sh", "-c", setup, "sh"] + test
                break
            why = r.stderr.strip() if r is not None else why
        if made is None:
            return ("the test's namespace has no non-loopback address (run_tests.sh runs colcon test in a "
                    "namespace of its own) and no lab namespace with %s could be made (%s): "
                    "the POI_MOTION_NETWORK=host controls did not run" % (LAB_ADDRESS, why))
        print("\nthe test's namespace has only loopback addresses: the checks again in a lab namespace "
              "with %s" % LAB_ADDRESS)
        sys.stdout.flush()
        p = subprocess.Popen(made, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
        try:
            out, _ = p.communicate(timeout=LAB_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGTERM)  # its own clean-up stops its launches
            try:
                out, _ = p.communicate(timeout=90)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                out, _ = p.communicate(timeout=30)
        print("\n".join("  lab | " + l for l in out.splitlines()))
        self.assertEqual(p.returncode, 0, "the checks in the lab namespace failed")
        return True


class Wrapper(unittest.TestCase):
    """scripts/isolated.sh and run_launch.py: isolated by default, host on request, never silently unisolated."""

    def run_wrapper(self, cmd, **env):
        e = dict(os.environ)
        e.pop("POI_MOTION_NETWORK", None)
        e.update(env)
        return subprocess.run(cmd, env=e, capture_output=True, text=True, timeout=60)

    def test_isolated_sh_has_a_namespace_of_its_own_with_lo_up(self):
        # /proc/self/net/dev: this namespace's interfaces (/sys/class/net is the one sysfs was mounted in)
        show = ["/usr/bin/python3", "-c", "import os, json, socket, fcntl, struct; "
                "ifs = sorted(l.split(':')[0].strip() for l in open('/proc/self/net/dev').readlines()[2:]); "
                "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); "
                "flags = struct.unpack('16sH', fcntl.ioctl(s, 0x8913, struct.pack('16sH22x', b'lo', 0))[:18])[1]; "
                "print(json.dumps([os.readlink('/proc/self/ns/net'), ifs, 0, flags]))"]
        r = self.run_wrapper(["bash", os.path.join(SCRIPTS, "isolated.sh")] + show)
        self.assertEqual(r.returncode, 0, r.stderr)
        ns, ifaces, _, flags = json.loads(r.stdout)
        self.assertNotEqual(ns, netns())
        self.assertEqual(ifaces, ["lo"])
        self.assertTrue(flags & 1, "lo is not up")
        r = self.run_wrapper(["bash", os.path.join(SCRIPTS, "isolated.sh"), "/usr/bin/python3", "-c",
                              "import socket; s = socket.create_server(('127.0.0.1', 0)); "
                              "socket.create_connection(s.getsockname(), 2); print('ok')"])
        self.assertEqual((r.returncode, r.stdout.strip()), (0, "ok"), r.stderr)
        r = self.run_wrapper(["bash", os.path.join(SCRIPTS, "isolated.sh")] + show, POI_MOTION_NETWORK="host")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(json.loads(r.stdout)[0], netns())

    def test_no_namespace_no_run(self):
        with tempfile.TemporaryDirectory() as tmp:
            fake = os.path.join(tmp, "unshare")
            with open(fake, "w") as f:
                f.write("#!/bin/sh\necho 'unshare: unshare failed: Operation not permitted' >&2\nexit 1\n")
            os.chmod(fake, 0o755)
            marker = os.path.join(tmp, "ran")
            r = self.run_wrapper(["bash", os.path.join(SCRIPTS, "isolated.sh"), "touch", marker],
                                 POI_MOTION_UNSHARE=fake)
            self.assertEqual(r.returncode, 1)
            self.assertIn("cannot make a private network namespace", r.stderr)
            self.assertIn("POI_MOTION_NETWORK=host", r.stderr)
            self.assertFalse(os.path.exists(marker), "the command ran unisolated")
            roslaunch = os.path.join(tmp, "roslaunch")
            with open(roslaunch, "w") as f:
                f.write("#!/bin/sh\ntouch %s\n" % marker)
            os.chmod(roslaunch, 0o755)
            r = self.run_wrapper(["/usr/bin/python3", os.path.join(SCRIPTS, "run_launch.py"), "--", "x.launch"],
                                 POI_MOTION_UNSHARE=fake, PATH=tmp + ":/usr/bin:/bin")
            self.assertEqual(r.returncode, 1)
            self.assertIn("run_launch: cannot make a private network namespace", r.stderr)
            self.assertFalse(os.path.exists(marker), "roslaunch ran unisolated")
            r = self.run_wrapper(["/usr/bin/python3", os.path.join(SCRIPTS, "run_launch.py"), "--", "x.launch"],
                                 POI_MOTION_UNSHARE=fake, PATH=tmp + ":/usr/bin:/bin", POI_MOTION_NETWORK="host")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertTrue(os.path.exists(marker), "POI_MOTION_NETWORK=host: roslaunch did not run")

    def test_run_launch_in_its_namespace_defaults_ros_hostname_to_localhost(self):
        with tempfile.TemporaryDirectory() as tmp:
            roslaunch = os.path.join(tmp, "roslaunch")
            with open(roslaunch, "w") as f:
                f.write("#!/bin/sh\necho \"hostname=$ROS_HOSTNAME ip=$ROS_IP $(readlink /proc/self/ns/net)\"\n")
            os.chmod(roslaunch, 0o755)
            env = {k: v for k, v in os.environ.items() if k not in ("ROS_HOSTNAME", "ROS_IP")}
            env["PATH"] = tmp + ":/usr/bin:/bin"
            for extra, want in (({}, "hostname=localhost ip= "), ({"ROS_IP": "127.0.0.1"}, "hostname= ip=127.0.0.1 ")):
                r = subprocess.run(["/usr/bin/python3", os.path.join(SCRIPTS, "run_launch.py"), "--", "x.launch"],
                                   env=dict(env, **extra), capture_output=True, text=True, timeout=60)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertTrue(r.stdout.startswith(want), r.stdout)
                self.assertNotIn(netns(), r.stdout)

    def test_a_bad_network_value_is_refused(self):
        r = self.run_wrapper(["bash", os.path.join(SCRIPTS, "isolated.sh"), "true"], POI_MOTION_NETWORK="open")
        self.assertEqual(r.returncode, 1)
        self.assertIn("POI_MOTION_NETWORK = 'open'", r.stderr)


def main(argv):
    global LAUNCH, SCENARIO, SCRIPTS, LAB
    if argv[:1] == ["--probe"]:
        return probe_main(argv[1:])
    if len(argv) < 3:
        sys.stderr.write(__doc__)
        return 2
    LAUNCH, SCENARIO, SCRIPTS = (os.path.abspath(a) for a in argv[:3])
    LAB = "--lab" in argv[3:]

    def on_signal(signum, frame):
        raise KeyboardInterrupt("signal %d" % signum)  # through every clean-up, then out
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGALRM, on_signal)
    signal.alarm(LAB_TIMEOUT_S - 30 if LAB else TOTAL_TIMEOUT_S)
    loader = unittest.defaultTestLoader
    suite = unittest.TestSuite()
    if LAB:
        for name in ("test_isolated_launch_is_unreachable_from_outside", "test_host_network_control_is_reachable",
                     "test_host_network_multi_host_tcpros_is_reachable"):
            suite.addTest(NetworkIsolation(name))
    else:
        suite.addTests(loader.loadTestsFromTestCase(Wrapper))
        suite.addTests(loader.loadTestsFromTestCase(NetworkIsolation))
    try:
        result = unittest.TextTestRunner(verbosity=2, stream=sys.stdout).run(suite)
    except KeyboardInterrupt as e:
        print("test_network_isolation: stopped (%s; the limit is %d s)" % (e, TOTAL_TIMEOUT_S))
        return 1
    n_skip = len(result.skipped)
    n_fail = len(result.failures) + len(result.errors) + len(result.unexpectedSuccesses)
    print("%d passed, %d failed, %d skipped" % (result.testsRun - n_fail - n_skip, n_fail, n_skip))
    for _, why in result.skipped:
        print("SKIPPED: %s" % why)
    return 0 if result.wasSuccessful() and result.testsRun > 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
