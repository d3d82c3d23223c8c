"""ROS 2 node ``trial_manager``: runs the experiment as a sequence of trials on the arm.

For every reference (parameter ``references``: built-in motion names or paths of CSV motion
files, :func:`aimole_ros.trial_plan.experiment_references`) it publishes the reference on
``/aimole/reference`` and runs its trials ``first_trials[i] .. trials_per_reference - 1`` (from 0
unless a resumed run says otherwise). One trial:

1. wait for the learner's ``/aimole/input_trajectory`` for this reference and trial index;
2. reset the arm through the ``std_srvs/Trigger`` service ``reset_service`` (``/scara/reset`` in
   the simulator; on a real arm the same service is offered by a homing routine that drives the
   arm to its home pose and waits until it is at rest);
3. stream one torque per sample on ``/effort_controller/commands`` (ros2_control
   ``forward_command_controller``, joint order ``joint_names``): the input's feedforward, or,
   when the input carries a feedback law, the law applied to the joint state just received,
   within the torque limits (:mod:`aimole_ros.feedback_streaming`). ``timing: lockstep`` waits for
   the joint state that answers each command (simulator); ``timing: realtime`` sends at the
   sample rate and samples the latest joint state at every tick (hardware);
4. collect ``/joint_states`` by joint name into the state ``[positions, velocities]``;
5. publish ``/aimole/trial_result``.

Safety (:mod:`aimole_ros.safety`): an input above the torque limits, a feedback law with
non-finite or implausibly large gains (refused before the trial), a joint outside its range,
a tracking error above the reference's excursion plus ``tracking_error_margin``, a non-finite state, a robot silent for
``robot_timeout`` or a learner silent for ``learner_timeout`` (or gone from the graph) ends the
trial: zero torque is commanded, the reason is logged and sent as ``TrialResult.abort_reason``
(what was applied and measured is kept, later samples are padded as that reason says), and the
experiment stops with exit code 1 so that an operator looks at the rig before it moves again.

Before the first trial it waits until the simulator/arm, the learner and (if
``recorder_node`` is set) the recorder are matched, because DDS discovery is not instant and a
publisher's first messages would otherwise be lost.

Exit code of :func:`main`: 0 all trials done, 1 a trial was aborted (or the node was
interrupted), 2 the peers never appeared, 3 a parameter is invalid.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Callable

import numpy as np
import rclpy
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.conversions import (InputTrajectoryData, MessageError, Reference, TrialData,
                                    effort_command_msg, input_trajectory_from_msg,
                                    joint_state_names, joint_state_sample, reference_to_msg,
                                    trial_result_to_msg)
from aimole_ros.feedback_streaming import TrialTorques, feedback_refusal
from aimole_ros.node_main import node_arguments, raise_keyboard_interrupt
from aimole_ros.parameters import declare_parameters
from aimole_ros.trial_plan import PARAMETERS, check_input, experiment_references, planning_arm
from aimole_ros.safety import SafetyLimits, padded_inputs, padded_states

NODE_NAME = "trial_manager"
TIMING_MODES = ("lockstep", "realtime")

EXIT_DONE = 0
EXIT_ABORTED = 1
EXIT_NO_PEERS = 2
EXIT_BAD_PARAMETERS = 3

# How long the learner may be absent from the graph before it counts as gone [s]: a short
# gap is discovery noise, a longer one a dead process.
_LEARNER_GONE_GRACE_S = 2.0


class TrialAborted(Exception):
    """A trial ended for safety; the message is the reason."""


class TrialManagerNode(Node):
    """Sequences the trials of an experiment and enforces the safety envelope."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_parameters(self, PARAMETERS)
        self._joint_names = tuple(values["joint_names"])
        self._state_names = tuple(joint_state_names(self._joint_names))
        self._limits = SafetyLimits(
            self._joint_names, np.array(values["torque_limits"]),
            np.array(values["joint_lower_limits"]), np.array(values["joint_upper_limits"]),
            float(values["tracking_error_margin"]))
        self._timing = values["timing"]
        if self._timing not in TIMING_MODES:
            raise ValueError(f"timing {self._timing!r} must be one of {TIMING_MODES}")
        self._trials = int(values["trials_per_reference"])
        self._sample_time = float(values["sample_time"])
        self._references = experiment_references(
            list(values["references"]), self._sample_time, float(values["duration"]),
            self._joint_names, self._limits, planning_arm(values))
        self._first_trials = [int(v) for v in values["first_trials"]] or [0] * len(self._references)
        if len(self._first_trials) != len(self._references) or any(v < 0 for v in self._first_trials):
            raise ValueError(f"first_trials {self._first_trials} must be one index >= 0 per reference")
        self._robot_timeout = float(values["robot_timeout"])
        self._learner_timeout = float(values["learner_timeout"])
        self._startup_timeout = float(values["startup_timeout"])
        self._recorder_node = values["recorder_node"]

        self._received_states: list[np.ndarray] = []  # joint states since the last reset
        self._inputs: dict[tuple[str, int], InputTrajectoryData] = {}
        self._progress: set[tuple[str, int]] = set()
        self._bounds: np.ndarray | None = None  # tracking-error bounds of the running trial

        self._command_pub = self.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        self._reference_pub = self.create_publisher(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        self._result_pub = self.create_publisher(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        self._state_sub = self.create_subscription(JointState, topics.JOINT_STATES,
                                                   self._on_joint_state, topics.STREAM_QOS)
        self._input_sub = self.create_subscription(InputTrajectory, topics.INPUT_TRAJECTORY,
                                                   self._on_input, topics.LATCHED_QOS)
        self.create_subscription(LearningProgress, topics.PROGRESS, self._on_progress, topics.PROGRESS_QOS)
        self._reset_client = self.create_client(Trigger, values["reset_service"])
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self)

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            state = joint_state_sample(msg, self._joint_names)
        except MessageError as error:
            self.get_logger().error(f"rejected joint state: {error}")
            return
        # A non-finite state is kept: inside a trial it is a safety event the trial must see.
        self._received_states.append(state)

    def _on_input(self, msg: InputTrajectory) -> None:
        try:
            data = input_trajectory_from_msg(msg, self._joint_names, self._state_names)
            check_input(data, self._references, self._trials)
        except MessageError as error:
            self.get_logger().error(f"rejected input trajectory: {error}")
            return
        self._inputs[(data.reference_name, data.trial_index)] = data

    def _on_progress(self, msg: LearningProgress) -> None:
        self._progress.add((msg.reference_name, int(msg.trial_index)))

    def _spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``done()`` or ``timeout`` seconds; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            self._executor.spin_once(timeout_sec=min(remaining, 0.05))
        return True

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        self._spin_until(lambda: False, seconds)

    def command_zero(self) -> None:
        """Command zero torque on every joint."""
        self._command_pub.publish(effort_command_msg(np.zeros(len(self._joint_names))))

    def _wait_for_peers(self) -> str | None:
        """Wait until arm, learner and recorder are matched; return what is missing, or None."""
        checks: dict[str, Callable[[], bool]] = {
            "reset service": self._reset_client.service_is_ready,
            "joint state publisher": lambda: self._state_sub.get_publisher_count() > 0,
            "command subscriber": lambda: self._command_pub.get_subscription_count() > 0,
            "learner (reference subscriber)": lambda: self._reference_pub.get_subscription_count() > 0,
            "learner (trial result subscriber)": lambda: self._result_pub.get_subscription_count() > 0,
            "learner (input trajectory publisher)": lambda: self._input_sub.get_publisher_count() > 0,
        }
        if self._recorder_node:
            checks[f"recorder node {self._recorder_node!r}"] = self._recorder_subscribed
        deadline = time.monotonic() + self._startup_timeout
        for what, check in checks.items():
            if not self._spin_until(check, max(0.0, deadline - time.monotonic())):
                return what
        return None

    def _recorder_subscribed(self) -> bool:
        """True once the recorder node subscribes to every topic of the experiment."""
        for topic in topics.EXPERIMENT_TOPICS:
            nodes = {info.node_name for info in self.get_subscriptions_info_by_topic(topic)}
            if self._recorder_node.lstrip("/") not in nodes:
                return False
        return True

    def run(self) -> int:
        """Run every trial of every reference; return the exit code (``EXIT_*``)."""
        missing = self._wait_for_peers()
        if missing is not None:
            self.get_logger().error(f"no {missing} after {self._startup_timeout} s: not starting")
            return EXIT_NO_PEERS
        self.get_logger().info(f"starting {self._trials} trials x "
                               f"{[ref.name for ref in self._references]} ({self._timing})")
        for reference, first in zip(self._references, self._first_trials):
            self._reference_pub.publish(reference_to_msg(reference, self.get_clock().now().to_msg()))
            for trial_index in range(first, self._trials):
                try:
                    self._run_trial(reference, trial_index)
                except TrialAborted as abort:
                    self.get_logger().error(f"{reference.name} trial {trial_index} ABORTED: "
                                            f"{abort}; zero torque commanded, experiment stopped")
                    return EXIT_ABORTED
            # The learner reports the last trial too; waiting for it lets the recorder get it.
            if not self._spin_until(
                lambda: (reference.name, self._trials - 1) in self._progress, self._learner_timeout
            ):
                self.get_logger().warning(f"no learner progress for the last trial of {reference.name}")
        self.get_logger().info("all trials done")
        return EXIT_DONE

    def _wait_for_input(self, reference: Reference, trial_index: int) -> InputTrajectoryData:
        """The learner's input for this trial; :class:`TrialAborted` if it is silent or gone."""
        key = (reference.name, trial_index)
        deadline = time.monotonic() + self._learner_timeout
        absent_since: float | None = None
        while key not in self._inputs:
            now = time.monotonic()
            if now >= deadline:
                raise TrialAborted(f"learner silent: no input for this trial within {self._learner_timeout} s")
            if self._input_sub.get_publisher_count() == 0:
                absent_since = absent_since or now
                if now - absent_since > _LEARNER_GONE_GRACE_S:
                    raise TrialAborted(f"learner gone: no publisher on {topics.INPUT_TRAJECTORY}")
            else:
                absent_since = None
            self._executor.spin_once(timeout_sec=0.05)
        return self._inputs.pop(key)

    def _reset_arm(self) -> np.ndarray:
        """Reset (home) the arm and return its initial state."""
        self._received_states.clear()
        future = self._reset_client.call_async(Trigger.Request())
        if not self._spin_until(future.done, self._robot_timeout) or future.result() is None:
            raise TrialAborted(f"robot silent: reset service gave no answer within {self._robot_timeout} s")
        if not future.result().success:
            raise TrialAborted(f"reset refused: {future.result().message}")
        # The reset's joint state may overtake or trail the service answer: take the newest one
        # after a short settle (in lockstep nothing else arrives until the first command).
        if not self._spin_until(lambda: len(self._received_states) > 0, self._robot_timeout):
            raise TrialAborted(f"robot silent: no joint state within {self._robot_timeout} s of the reset")
        self.spin_for(max(0.02, 2.0 * self._sample_time))
        return self._received_states[-1]

    def _run_trial(self, reference: Reference, trial_index: int) -> None:
        """Run one trial and publish its result.

        Raises
        ------
        TrialAborted
            After a safety abort (zero torque commanded, aborted result published).
        KeyboardInterrupt
            After SIGINT/SIGTERM, likewise handled first.
        """
        count = reference.num_samples
        applied: list[np.ndarray] = []
        measured: list[np.ndarray] = []
        try:
            data = self._wait_for_input(reference, trial_index)
            reason = (self._limits.check_inputs(data.inputs)
                      or feedback_refusal(data.feedback, self._limits, self._sample_time))
            if reason is not None:
                raise TrialAborted(reason)
            torques = TrialTorques.of(data, self._limits.torque_limits)
            initial = self._reset_arm()
            measured.append(initial)
            self._raise_if_unsafe(0, initial)
            self._bounds = self._limits.tracking_bounds(reference.positions, initial[: len(self._joint_names)])
            self._stream(reference, torques, applied, measured)
        except (TrialAborted, KeyboardInterrupt) as abort:
            self.command_zero()
            cause = "interrupted (SIGINT/SIGTERM)" if isinstance(abort, KeyboardInterrupt) else str(abort)
            reason = (f"{cause}; applied {len(applied)} of {count} input samples and measured "
                      f"{len(measured)} of {count + 1} states, the rest padded with zero torque "
                      "and the last finite state")
            self._publish_result(reference, trial_index, applied, measured, reason)
            if isinstance(abort, KeyboardInterrupt):
                raise
            raise TrialAborted(reason) from None
        if self._timing == "realtime":
            self.command_zero()  # the controller holds the last command: stop pushing
        self._publish_result(reference, trial_index, applied, measured, "")

    def _raise_if_unsafe(self, sample: int, state: np.ndarray, target: np.ndarray | None = None) -> None:
        reason = self._limits.check_state(sample, state, target, self._bounds)
        if reason is not None:
            raise TrialAborted(reason)

    def _stream(self, reference: Reference, torques: TrialTorques, applied: list, measured: list) -> None:
        """Lockstep: wait for the state answering each command; realtime: sample at each tick.
        Each torque is the feedforward, or the feedback law at the state just measured."""
        start = time.monotonic()
        last_count, last_time = len(self._received_states), start
        for n in range(torques.num_samples):
            torque = torques.at(n, measured[-1])
            before = len(self._received_states)
            self._command_pub.publish(effort_command_msg(torque))
            applied.append(torque)
            silent = f"robot silent: no joint state for {self._robot_timeout} s at sample {n + 1}"
            if self._timing == "lockstep":
                if not self._spin_until(lambda: len(self._received_states) > before, self._robot_timeout):
                    raise TrialAborted(silent)
                state = self._received_states[before]
            else:
                tick = start + (n + 1) * self._sample_time
                while (now := time.monotonic()) < tick:  # wake at the tick, not a poll period later
                    self._executor.spin_once(timeout_sec=tick - now)
                if len(self._received_states) > last_count:
                    last_count, last_time = len(self._received_states), now
                elif now - last_time > self._robot_timeout:
                    raise TrialAborted(silent)
                state = self._received_states[-1]
            measured.append(state)
            self._raise_if_unsafe(n + 1, state, reference.positions[n])

    def _publish_result(self, reference: Reference, trial_index: int, applied: list, measured: list, reason: str) -> None:
        # A completed trial is complete and finite: padding changes only an aborted one.
        inputs = padded_inputs(applied, reference.num_samples, len(self._joint_names))
        states = padded_states(measured, reference.num_samples, len(self._state_names))
        trial = TrialData(trial_index, reference.name, reference.sample_time, self._joint_names,
                          inputs, self._state_names, states, aborted=bool(reason),
                          abort_reason=reason)
        self._result_pub.publish(trial_result_to_msg(trial, self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> None:
    """Run the experiment and exit with its code (see the module docstring).

    rclpy's own signal handlers are off: they would shut the context down before zero torque
    and the aborted trial result could be sent. SIGINT and SIGTERM raise ``KeyboardInterrupt``.
    """
    rclpy.init(args=node_arguments(NODE_NAME, __doc__, args, PARAMETERS),
               signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, raise_keyboard_interrupt)
    code = EXIT_ABORTED
    node = None
    try:
        node = TrialManagerNode()
        code = node.run()
    except ValueError as error:
        print(f"trial_manager: invalid parameter: {error}", file=sys.stderr)
        code = EXIT_BAD_PARAMETERS
    except KeyboardInterrupt:
        if node is not None:
            node.get_logger().warning("interrupted: trial aborted, zero torque commanded")
    finally:
        if node is not None:
            node.command_zero()
            node.spin_for(0.2)  # let the zero command and the last result go out
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
