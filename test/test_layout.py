#!/usr/bin/python3
"""The architecture the README describes, checked so that it cannot drift:

- src/ mirrors include/poi_motion/: every source of the libraries sits in the
  folder of its header's module, under the same name;
- the core library (control, estimation, vision, learning, identification
  and the top-level model / statistics / validation) includes no header of
  the simulator side (sim/, experiment/, io/), no ROS, ODE or matio header;
- the built libpoi_motion_core.so links no ROS, ODE or matio library.

usage: test_layout.py SOURCE_DIR PATH/TO/libpoi_motion_core.so
"""
import os
import re
import subprocess
import sys
import unittest

SRC = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
CORE_SO = sys.argv[2] if len(sys.argv) > 2 else ""

CORE_MODULES = ("control", "estimation", "vision", "learning", "identification")
CORE_TOP = ("model", "statistics", "validation")
SIM_MODULES = ("sim", "experiment", "io")
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^">]+)[">]', re.M)
FORBIDDEN_SYSTEM = ("ros/", "ode/", "matio", "nodelet/", "tf2", "sensor_msgs/", "std_msgs/", "rosbag/")


def core_files():
    """(path, text) of every core header and source."""
    out = []
    for base, ext in ((os.path.join(SRC, "include", "poi_motion"), ".hpp"), (os.path.join(SRC, "src"), ".cpp")):
        for m in CORE_MODULES:
            d = os.path.join(base, m)
            for f in sorted(os.listdir(d)) if os.path.isdir(d) else []:
                if f.endswith(ext):
                    out.append(os.path.join(d, f))
        for t in CORE_TOP:
            p = os.path.join(base, t + ext)
            if os.path.exists(p):
                out.append(p)
    return [(p, open(p).read()) for p in out]


class Layout(unittest.TestCase):
    def test_sources_mirror_headers(self):
        src = os.path.join(SRC, "src")
        checked = 0
        for m in CORE_MODULES + SIM_MODULES:
            d = os.path.join(src, m)
            self.assertTrue(os.path.isdir(d), "src/%s missing: the sources must mirror include/poi_motion/%s" % (m, m))
            for f in os.listdir(d):
                if not f.endswith(".cpp"):
                    continue
                header = os.path.join(SRC, "include", "poi_motion", m, f[:-4] + ".hpp")
                self.assertTrue(os.path.exists(header), "src/%s/%s has no header include/poi_motion/%s/%s.hpp"
                                % (m, f, m, f[:-4]))
                checked += 1
        for t in CORE_TOP:
            self.assertTrue(os.path.exists(os.path.join(src, t + ".cpp")), "src/%s.cpp missing" % t)
        self.assertFalse(os.path.exists(os.path.join(src, "core")), "src/core/ is back: sources go to their module")
        self.assertGreater(checked, 20)

    def test_core_includes_no_simulator_and_no_ros(self):
        files = core_files()
        self.assertGreater(len(files), 30)
        for path, text in files:
            for inc in INCLUDE.findall(text):
                where = "%s includes <%s>" % (os.path.relpath(path, SRC), inc)
                for m in SIM_MODULES:
                    self.assertFalse(inc.startswith("poi_motion/%s/" % m), where + ": the core must not need the simulator")
                self.assertFalse(inc.startswith("poi_motion_ros/"), where)
                for bad in FORBIDDEN_SYSTEM:
                    self.assertFalse(inc.startswith(bad), where)

    def test_core_library_links_no_ros_ode_or_matio(self):
        self.assertTrue(os.path.isfile(CORE_SO), "no core library at %r" % CORE_SO)
        out = subprocess.run(["ldd", CORE_SO], capture_output=True, text=True, timeout=60, check=True).stdout
        libs = [l.split()[0] for l in out.splitlines() if l.strip()]
        self.assertTrue(any("opencv" in l for l in libs), out)  # the check reads the right file
        for l in libs:
            for bad in ("libode", "libmatio", "libroscpp", "librosbag", "libnodelet", "libtf2"):
                self.assertFalse(l.startswith(bad), "libpoi_motion_core links %s" % l)


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import summary_main
    summary_main.run()
