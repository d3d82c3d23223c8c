"""What every node's ``main`` shares: ``--help`` without ROS, and a spin that always ends."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

import rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args


def node_arguments(prog: str, description: str, args: Sequence[str] | None) -> list[str]:
    """Answer ``--help`` (usage and the node's documentation, exit 0) before ROS starts.

    Parameters
    ----------
    prog : str
        Executable name shown in the usage line.
    description : str
        The node's documentation (its module docstring: topics and parameters).
    args : sequence of str or None
        Full argument vector including the program name; ``sys.argv`` if None.

    Returns
    -------
    list of str
        The argument vector to hand to ``rclpy.init`` (ROS arguments untouched).
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog="ROS parameters are set with --ros-args -p name:=value "
               "or --ros-args --params-file FILE.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv)[1:])
    return argv


def spin_until_shutdown(node: Node, period: float = 0.2) -> None:
    """Spin ``node`` until its context shuts down (SIGINT/SIGTERM).

    A bounded wait instead of ``rclpy.spin``: rclpy 7.1's SIGTERM handler shuts the context down
    from another thread and the blocked wait can miss the wake-up; re-checking the context every
    ``period`` seconds makes shutdown certain.
    """
    while rclpy.ok(context=node.context):
        rclpy.spin_once(node, timeout_sec=period)
