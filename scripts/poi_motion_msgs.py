"""The generated poi_motion messages for the ROS report scripts.

Imported by scripts beside it (their folder is on sys.path).  When the caller
did not put the package's Python path on sys.path (rostest from the build
tree), the messages are found in <prefix>/lib/python3/dist-packages beside
this file's lib/poi_motion.
"""
import importlib
import os
import sys


def message_module():
    """poi_motion.msg, wherever the build put it: already on sys.path (a
    sourced install space), in a prefix of CMAKE_PREFIX_PATH (catkin's test
    environment names the devel space there, but does not always put its
    Python folder on the path: not in a fresh clone, whose folder did not yet
    exist when catkin wrote its environment), or beside this file
    (<prefix>/lib/poi_motion/ -> <prefix>/lib/python3/dist-packages)."""
    try:
        return importlib.import_module("poi_motion.msg")
    except ImportError:
        pass
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    candidates = [os.path.join(p, "lib", "python3", "dist-packages")
                  for p in os.environ.get("CMAKE_PREFIX_PATH", "").split(":") if p]
    candidates.append(os.path.join(here, "python3", "dist-packages"))
    for c in candidates:
        if os.path.isfile(os.path.join(c, "poi_motion", "msg", "__init__.py")):
            sys.path.insert(0, c)
            for name in [m for m in sys.modules if m == "poi_motion" or m.startswith("poi_motion.")]:
                del sys.modules[name]
            return importlib.import_module("poi_motion.msg")
    raise ImportError("poi_motion.msg: not on sys.path nor in any of " + ", ".join(candidates))
