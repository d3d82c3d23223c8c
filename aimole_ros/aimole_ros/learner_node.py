"""ROS 2 node ``learner``: a thin adapter around :class:`aimole_core.AIMOLE`.

Topics (names and QoS in :mod:`aimole_ros.topics`):

* subscribes ``/aimole/reference`` (``trajectory_msgs/JointTrajectory``, transient-local; the
  reference name is ``header.frame_id``, see :mod:`aimole_ros.conversions`). A reference with a
  new name starts a fresh ``AIMOLE`` and answers with the input for trial 0;
* subscribes ``/aimole/trial_result`` (``aimole_msgs/TrialResult``): observed, then answered
  with ``/aimole/progress`` and the next ``/aimole/input_trajectory``;
* publishes ``/aimole/learner_config`` once (JSON of mode, seed and torque limits) so that a
  bag holds everything an offline re-run needs.

Every message is checked before it touches the learner: names are matched by name, lengths,
finite values, the reference name and the trial index (must be the next one expected). A bad
message is answered with a logged error; the learner is not updated and the node keeps running.
Aborted trials are logged and not learned from.

Parameters
----------
joint_names : string[]      joints (inputs and outputs), default ``["joint1", "joint2"]``
mode : string               ``AIMOLE`` mode, empty for the library default
seed : int                  ``AIMOLE`` seed
torque_limits : double[]    symmetric limit per joint [N m]; empty for none
link_lengths : double[]     SCARA link lengths [m] for the needle-tip error (kinematics are
                            known on a real arm, the dynamics are what is learned)
trials_per_reference : int  after this many observed trials the reference is done: progress
                            says PHASE_DONE and no further input is published; 0 for no limit
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from aimole_core import AIMOLE
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from scara_task import ArmSpec, tip_error_mm
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.conversions import (
    PHASE_CODES,
    InputTrajectoryData,
    LearnerConfig,
    MessageError,
    Reference,
    TrialData,
    input_trajectory_to_msg,
    joint_output_matrix,
    joint_state_names,
    learner_config_to_msg,
    reference_from_msg,
    trial_result_from_msg,
)
from aimole_ros.parameters import declare_optional_floats
from aimole_ros.node_main import node_arguments, spin_until_shutdown

NODE_NAME = "learner"


class LearnerNode(Node):
    """Holds one ``AIMOLE`` per reference and answers trial results with the next input."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.declare_parameter("joint_names", ["joint1", "joint2"])
        self.declare_parameter("mode", "")
        self.declare_parameter("seed", 0)
        limits = declare_optional_floats(self, "torque_limits")
        link_lengths = declare_optional_floats(self, "link_lengths")
        self.declare_parameter("trials_per_reference", 0)
        self._joint_names = tuple(self.get_parameter("joint_names").value)
        self._state_names = tuple(joint_state_names(self._joint_names))
        self._output_matrix = joint_output_matrix(self._joint_names)
        mode = self.get_parameter("mode").value
        if len(limits) not in (0, len(self._joint_names)) or any(v <= 0.0 for v in limits):
            raise ValueError(f"torque_limits {limits} must be one positive value per joint or empty")
        self._config = LearnerConfig(
            mode=mode or None,
            seed=int(self.get_parameter("seed").value),
            input_limits=None if not limits else (tuple(-v for v in limits), tuple(limits)),
            input_names=self._joint_names,
        )
        self._arm = ArmSpec(link_lengths=tuple(link_lengths)) if link_lengths else ArmSpec()
        self._trials_per_reference = int(self.get_parameter("trials_per_reference").value)

        self._reference: Reference | None = None
        self._learner: AIMOLE | None = None
        self._pending_input: InputTrajectoryData | None = None

        self._input_pub = self.create_publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        self._progress_pub = self.create_publisher(LearningProgress, topics.PROGRESS, topics.PROGRESS_QOS)
        config_pub = self.create_publisher(String, topics.LEARNER_CONFIG, topics.LATCHED_QOS)
        config_pub.publish(learner_config_to_msg(self._config))
        self._config_pub = config_pub  # kept alive: transient-local needs the publisher
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference, topics.LATCHED_QOS)
        self.create_subscription(TrialResult, topics.TRIAL_RESULT, self._on_trial_result, topics.RESULT_QOS)
        self.get_logger().info(
            f"learner ready: joints {list(self._joint_names)}, mode {self._config.mode or 'default'}, "
            f"seed {self._config.seed}, torque limits {limits or 'none'}"
        )

    # ----------------------------------------------------------------------------------------
    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            reference = reference_from_msg(msg, self._joint_names)
        except MessageError as error:
            self.get_logger().error(f"rejected reference: {error}")
            return
        if self._reference is not None and reference.name == self._reference.name:
            if not (
                reference.sample_time == self._reference.sample_time
                and np.array_equal(reference.positions, self._reference.positions)
            ):
                self.get_logger().error(
                    f"rejected reference {reference.name!r}: it differs from the one being "
                    "learned under that name (a new motion needs a new name)"
                )
            return  # the same reference again (e.g. re-delivered): nothing to do
        try:
            learner = AIMOLE(
                reference.positions,
                self._output_matrix,
                reference.sample_time,
                input_limits=self._config.limits_array(),
                mode=self._config.mode,
                seed=self._config.seed,
            )
        except ValueError as error:  # a well-formed message the algorithm still cannot use
            self.get_logger().error(f"rejected reference {reference.name!r}: {error}")
            return
        self._learner, self._reference = learner, reference
        self.get_logger().info(
            f"new reference {reference.name!r}: {reference.num_samples} samples at "
            f"{reference.sample_time} s, mode {self._learner.mode}"
        )
        self._publish_input(0, self._learner.next_input())

    def _on_trial_result(self, msg: TrialResult) -> None:
        try:
            trial = self._check_trial(msg)
        except MessageError as error:
            self.get_logger().error(f"rejected trial result: {error}")
            return
        if trial.aborted:
            self.get_logger().warning(
                f"trial {trial.trial_index} of {trial.reference_name!r} was aborted "
                f"({trial.abort_reason}); not learning from it"
            )
            return
        started = time.perf_counter()
        try:
            self._learner.observe(np.array(trial.inputs), np.array(trial.states))
        except ValueError as error:  # observe() leaves the learner unchanged on bad data
            self.get_logger().error(f"rejected trial result: {error}")
            return
        self._pending_input = None
        done = 0 < self._trials_per_reference <= self._learner.num_trials
        if not done:
            next_input = self._learner.next_input()
        compute_time = time.perf_counter() - started
        rms_mm, max_mm = tip_error_mm(
            self._reference.positions, trial.states[1:] @ self._output_matrix.T, self._arm)
        progress = LearningProgress(
            trial_index=trial.trial_index,
            reference_name=trial.reference_name,
            normalized_error=float(self._learner.normalized_errors[-1]),
            tip_rms_mm=rms_mm,
            tip_max_mm=max_mm,
            compute_time=compute_time,
            mode=self._learner.mode,
            phase=PHASE_CODES["done"] if done else PHASE_CODES[self._learner.phase],
        )
        progress.header.stamp = self.get_clock().now().to_msg()
        self._progress_pub.publish(progress)
        self.get_logger().info(
            f"{trial.reference_name} trial {trial.trial_index}: eps {progress.normalized_error:.4f}, "
            f"tip rms {rms_mm:.3f} mm max {max_mm:.3f} mm, {compute_time:.2f} s"
        )
        if not done:
            self._publish_input(trial.trial_index + 1, next_input)

    def _check_trial(self, msg: TrialResult) -> TrialData:
        """Decode a trial result and check it belongs to the trial the learner waits for."""
        trial = trial_result_from_msg(msg, self._joint_names, self._state_names)
        if self._reference is None or self._learner is None:
            raise MessageError("no reference received yet")
        if trial.reference_name != self._reference.name:
            raise MessageError(
                f"result is for reference {trial.reference_name!r}, learning {self._reference.name!r}"
            )
        expected = self._learner.num_trials
        if trial.trial_index != expected:
            raise MessageError(f"trial index {trial.trial_index} out of sequence, expected {expected}")
        if trial.num_samples != self._reference.num_samples:
            raise MessageError(
                f"result has {trial.num_samples} samples, reference has {self._reference.num_samples}"
            )
        if trial.sample_time != self._reference.sample_time:
            raise MessageError(
                f"result sample time {trial.sample_time} differs from the reference's "
                f"{self._reference.sample_time}"
            )
        if not trial.aborted and self._pending_input is not None and not np.array_equal(
            trial.inputs, self._pending_input.inputs
        ):
            # Learning from an input other than the one sent is allowed by observe(), but on
            # this rig it means the trial manager altered the input: say so.
            self.get_logger().warning(
                f"trial {trial.trial_index} applied an input that differs from the one sent"
            )
        return trial

    def _publish_input(self, trial_index: int, inputs: np.ndarray) -> None:
        data = InputTrajectoryData(
            trial_index=trial_index,
            reference_name=self._reference.name,
            input_names=self._joint_names,
            sample_time=self._reference.sample_time,
            inputs=inputs,
            mode=self._learner.mode,
            phase=PHASE_CODES[self._learner.phase],
        )
        self._pending_input = data
        self._input_pub.publish(input_trajectory_to_msg(data, self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> None:
    """Run the learner node until shut down (Ctrl-C / SIGINT / SIGTERM)."""
    rclpy.init(args=node_arguments("learner", __doc__, args))
    node = None
    try:
        node = LearnerNode()
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:
        print(f"learner: invalid parameter: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
