"""Test-session isolation: DDS stays on loopback and every session gets its own domain.

Set before any test imports rclpy, so every node and every subprocess a test starts inherits it.
``AIMOLE_TEST_DOMAIN_ID`` pins the domain (parallel runs on one machine pick distinct ones);
otherwise it is derived from the process id so two concurrent sessions rarely share one.
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get(
    "AIMOLE_TEST_DOMAIN_ID", str(1 + os.getpid() % 100)
)
