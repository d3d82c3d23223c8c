"""Make every ROS 2 Python module unimportable in this interpreter.

Used as a pytest plugin (``-p ros_blocker``) for the algorithm suites and by the foundation test
that imports ``aimole_core`` in a subprocess: both prove the core runs where no ROS exists.
"""

from __future__ import annotations

import importlib.abc
import sys

ROS_MODULE_PREFIXES = (
    "rclpy", "rosidl", "rmw", "rcl_", "rpyutils", "ament_index_python", "launch",
    "std_msgs", "sensor_msgs", "trajectory_msgs", "builtin_interfaces", "aimole_msgs",
)


class _RefuseRos(importlib.abc.MetaPathFinder):
    """Meta-path finder that raises ImportError for ROS 2 modules."""

    def find_spec(self, fullname, path=None, target=None):  # noqa: D102 - finder protocol
        if fullname.split(".")[0].startswith(ROS_MODULE_PREFIXES):
            raise ImportError(f"ROS module {fullname!r} is blocked: this run must work without ROS")
        return None


sys.meta_path.insert(0, _RefuseRos())
