"""What every node's ``main`` shares: ``--help`` without ROS, and a spin that always ends."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from aimole_ros.parameters import Param


def parameter_help(params: Sequence[Param]) -> str:
    """One line per parameter: name, default, description and range (for ``--help``).

    Parameters
    ----------
    params : sequence of Param
        The node's parameters.

    Returns
    -------
    str
        The lines, joined.
    """
    lines = []
    for p in params:
        bounds = "" if p.low is None and p.high is None else f" [{p.low}, {p.high}]"
        default = "unset" if p.default is None else repr(p.default)
        lines.append(f"  {p.name} ({default}){bounds}: {p.description}")
    return "\n".join(lines)


def node_arguments(prog: str, description: str, args: Sequence[str] | None,
                   params: Sequence[Param] = ()) -> list[str]:
    """Answer ``--help`` (usage, the node's documentation and parameters, exit 0) before ROS.

    Parameters
    ----------
    prog : str
        Executable name shown in the usage line.
    description : str
        The node's documentation (its module docstring: topics and behaviour).
    args : sequence of str or None
        Full argument vector including the program name; ``sys.argv`` if None.
    params : sequence of Param
        The node's parameters, listed after the description.

    Returns
    -------
    list of str
        The argument vector to hand to ``rclpy.init`` (ROS arguments untouched).
    """
    argv = list(sys.argv if args is None else args)
    epilog = ("ROS parameters (set with --ros-args -p name:=value or --params-file FILE):\n"
              + parameter_help(params)) if params else None
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv)[1:])
    return argv


class StopRequest:
    """SIGINT and SIGTERM noted as a request, raised as ``KeyboardInterrupt`` where it is safe.

    A ``KeyboardInterrupt`` raised by the signal itself can land inside rclpy's C++ message
    conversion, which turns it into a ``RuntimeError`` and skips the cleanup that commands zero
    torque. With this handler the signal only sets :attr:`requested`; the waiting loops call
    :meth:`check` between two spins.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous = {sig: signal.signal(sig, self._note) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _note(self, signum: int, frame: object) -> None:
        self.requested = True

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if a stop was requested."""
        if self.requested:
            raise KeyboardInterrupt

    def restore(self) -> None:
        """Put back the handlers that were installed before."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def spin_until_shutdown(node: Node, period: float = 0.2) -> None:
    """Spin ``node`` until its context shuts down (SIGINT/SIGTERM).

    A bounded wait instead of ``rclpy.spin``: rclpy 7.1's SIGTERM handler shuts the context down
    from another thread and the blocked wait can miss the wake-up; re-checking the context every
    ``period`` seconds makes shutdown certain.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to spin.
    period : float
        Longest wait per spin [s].
    """
    while rclpy.ok(context=node.context):
        rclpy.spin_once(node, timeout_sec=period)


def run_node(name: str, description: str, args: Sequence[str] | None, params: Sequence[Param],
             make_node: Callable[[], Node]) -> None:
    """``main`` of a node that spins until SIGINT or SIGTERM.

    A ``ValueError`` from the constructor (an invalid parameter) exits with code 2; a node with a
    ``close()`` method is closed before it is destroyed, whatever ended the spin.

    Parameters
    ----------
    name : str
        Node and executable name.
    description : str
        The node's documentation for ``--help``.
    args : sequence of str or None
        Full argument vector; ``sys.argv`` if None.
    params : sequence of Param
        The node's parameters, for ``--help``.
    make_node : callable
        Builds the node (after ``rclpy.init``).
    """
    rclpy.init(args=node_arguments(name, description, args, params))
    try:
        node = make_node()
    except (ValueError, KeyboardInterrupt) as error:
        rclpy.try_shutdown()
        if isinstance(error, KeyboardInterrupt):
            return
        print(f"{name}: invalid parameter: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGTERM shuts the context down from another thread, possibly inside a wait.
        if rclpy.ok():
            raise
    finally:
        if hasattr(node, "close"):
            node.close()
        node.destroy_node()
        rclpy.try_shutdown()
