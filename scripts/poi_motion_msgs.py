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
    """poi_motion.msg."""
    try:
        return importlib.import_module("poi_motion.msg")
    except ImportError:
        prefix_lib = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        sys.path.insert(0, os.path.join(prefix_lib, "python3", "dist-packages"))
        import poi_motion  # noqa: F401
        importlib.reload(poi_motion)
        return importlib.import_module("poi_motion.msg")
