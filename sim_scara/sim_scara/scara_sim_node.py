"""ROS 2 node ``scara_sim``: the simulated SCARA behind the interfaces of a ros2_control arm.

Topics and service (names as on a real arm with ``joint_state_broadcaster`` and an effort
``forward_command_controller``):

* subscribes ``/effort_controller/commands`` (``std_msgs/msg/Float64MultiArray``): one link-side
  torque (N m) per joint, in the order of :data:`sim_scara.JOINT_NAMES`;
* publishes ``/joint_states`` (``sensor_msgs/msg/JointState``): measured position and velocity,
  and as effort the torque actually applied (after saturation);
* serves ``/scara/reset`` (``std_srvs/srv/Trigger``): back to the initial state.

Modes (parameter ``mode``):

``lockstep`` (default)
    Every accepted command advances the arm by exactly one sample and publishes exactly one
    joint state: deterministic and as fast as the manager sends. The initial state is published
    once on start and once after every reset, so a trial manager calls ``/scara/reset`` and takes
    the next joint state as ``x[0]``, then sends the ``N`` commands of the trial and receives the
    ``N`` states ``x[1..N]``.
``realtime``
    A wall-clock timer at ``sample_time`` advances the arm and publishes every tick, holding the
    latest command (zero-order hold), like hardware. If no command arrives for longer than
    ``command_timeout`` samples, the arm gets zero torque until commands resume.

Commands with the wrong number of values or non-finite values are rejected with a logged error
and never applied. Torques beyond the motor limits are saturated, and the saturation is logged
(throttled to once a second). Streams use reliable QoS with a 1000-deep queue, so a lockstep
manager can send a whole trial without losing a sample.

ROS parameters (read once at start, so declared read-only, each with its range):
``sample_time``, ``noise_std``, ``mode``, ``seed``,
``command_timeout``, ``initial_pose`` and every field of :class:`sim_scara.ScaraParams` under
its own name (e.g. ``payload_mass``, ``torque_limits``, ``backlash``, ``elastic_payload``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from typing import Sequence

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from scara_task import HOME_POSE, JOINT_NAMES
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .arm import ScaraArm
from .measurement import DEFAULT_ANGLE_NOISE
from .params import ScaraParams

JOINT_STATES_TOPIC = "/joint_states"
COMMAND_TOPIC = "/effort_controller/commands"
RESET_SERVICE = "/scara/reset"
MODES = ("lockstep", "realtime")

#: Same profile as ``aimole_ros.topics.STREAM_QOS`` (this package must not depend on aimole_ros).
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

#: name -> (default, description, (low, high) or None for no range).
_NODE_PARAMETERS = {
    "sample_time": (0.01, "input hold and measurement period (s)", (1e-4, 1.0)),
    "noise_std": (DEFAULT_ANGLE_NOISE, "angle noise std (rad); velocity noise is 50/s times it",
                  (0.0, math.inf)),
    "mode": ("lockstep", "lockstep (one command, one step, one state) or realtime (timer, ZOH)",
             None),
    "seed": (0, "seed of the measurement noise", (0, 2**31 - 1)),
    "command_timeout": (5, "realtime: samples without a command before torque drops to zero",
                        (1, 1_000_000)),
    "initial_pose": (list(HOME_POSE), "joint angles (rad) of the initial state, at rest", None),
}


def _descriptor(default: object, text: str, bounds: tuple | None) -> ParameterDescriptor:
    """Read-only descriptor (the node reads its parameters once) with the range of a number.

    Dynamic typing lets "-p noise_std:=0" (an integer literal) set a float parameter; the
    values are converted and validated by the node and by ScaraParams.
    """
    descriptor = ParameterDescriptor(description=text, dynamic_typing=True, read_only=True)
    if bounds is not None and isinstance(default, int) and not isinstance(default, bool):
        descriptor.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                                 step=1)]
    elif bounds is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    return descriptor


def _physics_bounds(default: object) -> tuple | None:
    """Every scalar physical parameter of :class:`ScaraParams` is >= 0 (None: no range)."""
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        return None
    return (0, 2**62) if isinstance(default, int) else (0.0, math.inf)


def _parameter_default(value: object) -> object:
    """ROS parameter default for a ScaraParams field value (tuples become double arrays)."""
    return [float(v) for v in value] if isinstance(value, tuple) else value


class ScaraSimNode(Node):
    """Simulated SCARA arm node; see the module docstring for its interfaces.

    Parameters
    ----------
    **node_options
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).

    Raises
    ------
    ValueError
        If a parameter is invalid (unknown mode, non-positive sample time, bad physics).
    """

    def __init__(self, **node_options: object) -> None:
        super().__init__("scara_sim", **node_options)
        values = {name: self._declare(name, default, _descriptor(default, text, bounds))
                  for name, (default, text, bounds) in _NODE_PARAMETERS.items()}
        defaults = ScaraParams()
        physics = {}
        for field in dataclasses.fields(ScaraParams):
            default = _parameter_default(getattr(defaults, field.name))
            physics[field.name] = self._declare(field.name, default, _descriptor(
                default, f"ScaraParams.{field.name}, see sim_scara/README.md",
                _physics_bounds(default)))
        self.mode = str(values["mode"])
        if self.mode not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {self.mode!r}")
        timeout = int(values["command_timeout"])
        if timeout < 1:
            raise ValueError(f"parameter command_timeout must be >= 1 sample, got {timeout}")
        self.arm = ScaraArm(ScaraParams(**physics), sample_time=float(values["sample_time"]),
                            noise_std=float(values["noise_std"]), seed=int(values["seed"]),
                            initial_pose=tuple(values["initial_pose"]))
        self._command_timeout = timeout * self.arm.sample_time
        self._latest_command: np.ndarray | None = None
        self._latest_command_time = -math.inf
        self._timed_out = False

        self._publisher = self.create_publisher(JointState, JOINT_STATES_TOPIC, STREAM_QOS)
        self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command, STREAM_QOS)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        if self.mode == "realtime":
            self.create_timer(self.arm.sample_time, self._on_tick)
        self._publish(self.arm.reset(), np.zeros(2))
        self.get_logger().info(
            f"scara_sim ready: mode={self.mode}, sample_time={self.arm.sample_time} s, "
            f"{self.arm.substeps} RK4 substeps, torque limits {self.arm.params.torque_limits} N m")

    # ------------------------------------------------------------------ helpers
    def _declare(self, name: str, default: object, descriptor: ParameterDescriptor) -> object:
        """Declare one parameter; a value outside its range is a ``ValueError`` naming it."""
        try:
            return self.declare_parameter(name, default, descriptor).value
        except InvalidParameterValueException as error:
            raise ValueError(f"parameter {name}: {error}") from None

    def _publish(self, measured: np.ndarray, effort: np.ndarray) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        msg.position = [float(v) for v in measured[:2]]
        msg.velocity = [float(v) for v in measured[2:4]]
        msg.effort = [float(v) for v in effort]
        self._publisher.publish(msg)

    def _validated(self, data: Sequence[float]) -> np.ndarray | None:
        """The command as a (2,) array, or None (after logging why) if it must be rejected."""
        if len(data) != len(JOINT_NAMES):
            self.get_logger().error(
                f"rejected command with {len(data)} values: expected {len(JOINT_NAMES)} "
                f"torques for {list(JOINT_NAMES)}")
            return None
        torque = np.asarray(data, dtype=float)
        if not np.all(np.isfinite(torque)):
            self.get_logger().error(f"rejected non-finite command {torque.tolist()}")
            return None
        return torque

    def _apply(self, torque: np.ndarray) -> None:
        applied, saturated = self.arm.saturate(torque)
        if np.any(saturated):
            self.get_logger().warning(
                f"torque {torque.tolist()} N m saturated to {applied.tolist()} "
                f"(limits {list(self.arm.params.torque_limits)})", throttle_duration_sec=1.0)
        self._publish(self.arm.step(applied), applied)

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: Float64MultiArray) -> None:
        torque = self._validated(msg.data)
        if torque is None:
            return
        if self.mode == "lockstep":
            self._apply(torque)
        else:
            self._latest_command = torque
            self._latest_command_time = time.monotonic()

    def _on_tick(self) -> None:
        fresh = time.monotonic() - self._latest_command_time <= self._command_timeout
        if not fresh and self._latest_command is not None and not self._timed_out:
            self.get_logger().warning(
                f"no command for more than {self._command_timeout:.3f} s: applying zero torque")
        self._timed_out = not fresh
        self._apply(self._latest_command if fresh else np.zeros(2))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._latest_command, self._latest_command_time = None, -math.inf
        self._publish(self.arm.reset(), np.zeros(2))
        state = self.arm.initial_state
        response.success = True
        response.message = (f"reset to initial state alpha={state[0]:.6f} rad, "
                            f"beta={state[1]:.6f} rad, at rest")
        return response


def _argument_parser() -> argparse.ArgumentParser:
    lines = [f"  {name:<24} {help_text} (default {default!r})"
             + ("" if bounds is None else f" [{bounds[0]}, {bounds[1]}]")
             for name, (default, help_text, bounds) in _NODE_PARAMETERS.items()]
    defaults = ScaraParams()
    lines += [f"  {field.name:<24} physical parameter (default "
              f"{_parameter_default(getattr(defaults, field.name))!r})"
              for field in dataclasses.fields(ScaraParams)]
    return argparse.ArgumentParser(
        prog="scara_sim",
        description=("Simulated SCARA arm: subscribes /effort_controller/commands "
                     "(Float64MultiArray, torques in N m for joint1, joint2), publishes "
                     "/joint_states, serves /scara/reset. Lockstep by default: one command, "
                     "one sample, one joint state."),
        epilog=("ROS parameters (set with --ros-args -p name:=value), see sim_scara/README.md:\n"
                + "\n".join(lines)),
        formatter_class=argparse.RawDescriptionHelpFormatter)


def main(args: Sequence[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM.

    Parameters
    ----------
    args : sequence of str, optional
        Command-line arguments without the program name (``sys.argv[1:]`` by default); ROS
        arguments after ``--ros-args`` are passed to rclpy. ``--help`` prints the usage and the
        parameters and exits without starting ROS.
    """
    argv = list(sys.argv[1:] if args is None else args)
    _argument_parser().parse_args(remove_ros_args(["scara_sim", *argv])[1:])
    rclpy.init(args=["scara_sim", *argv])
    node = None
    try:
        executor = SingleThreadedExecutor()
        node = ScaraSimNode()
        executor.add_node(node)
        # A bounded wait instead of executor.spin(): rclpy's SIGTERM handler shuts the context
        # down from another thread and, rarely, the blocked wait misses the wake-up (seen here
        # with rclpy 7.1); re-checking the context every 0.2 s makes shutdown certain.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:
        print(f"scara_sim: invalid parameter: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except RuntimeError:
        # A signal during start-up shuts the context down under the constructor: a clean exit.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

if __name__ == "__main__":
    main()
