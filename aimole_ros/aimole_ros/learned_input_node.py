"""ROS 2 node ``learned_input``: plays a learned input, answering the trial manager as the
learner does, but without learning.

It reads ``input_file`` (``learned/<motion>.csv``, :mod:`aimole_ros.learned`; the motion is the
file's stem), and with ``feedback_file`` set (``learned/<motion>.feedback.npz``) sends that
feedback law's feedforward with the law instead of the file's torques, so that the trial manager
applies the law at every state it measures. On the topics of the learner
(:mod:`aimole_ros.topics`) it

* on ``/aimole/reference`` for that motion (same samples and sample time, else it logs an error
  and sends nothing), publishes the input as ``/aimole/input_trajectory`` for trial 0;
* on every ``/aimole/trial_result`` of that motion, in sequence, publishes
  ``/aimole/progress`` (normalised error against the first trial, needle-tip RMS and maximum)
  and, until ``trials_per_reference`` trials ran, the same input for the next trial.

An aborted trial is logged and ends the playback (the trial manager stops the run).
"""

from __future__ import annotations

from aimole_core.metrics import error_norm, normalized_error
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from scara_task import JOINT_NAMES, ArmSpec, tip_error_mm
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.conversions import (PHASE_CODES, InputTrajectoryData, MessageError,
                                    joint_state_names, input_trajectory_to_msg,
                                    reference_from_msg, trial_result_from_msg)
from aimole_ros.learned import read_learned_input, read_learned_law
from aimole_ros.learner_node import check_trial
from aimole_ros.node_main import run_node
from aimole_ros.parameters import Param, declare_parameters
from aimole_ros.report import measured_outputs

NODE_NAME = "learned_input"
#: The mode the inputs and progress messages carry.
MODE = "learned"
PARAMETERS = (
    Param("input_file", "", "learned input to play (learned/<motion>.csv)"),
    Param("feedback_file", "", "its feedback law (learned/<motion>.feedback.npz), applied at "
          "every measured state; empty: the input file's torques open loop"),
    Param("joint_names", list(JOINT_NAMES), "joints (inputs and outputs)",
          kind=Parameter.Type.STRING_ARRAY),
    Param("link_lengths", None, "link lengths [m] for the needle-tip error; unset: the task's "
          "arm", kind=Parameter.Type.DOUBLE_ARRAY),
    Param("trials_per_reference", 1, "trials to play it for", 1),
    Param("experiment_id", "", "id written to every input trajectory (header.frame_id) so that "
          "the trial manager knows them from this node"),
)


class LearnedInputNode(Node):
    """Answers each trial of one motion with the same learned input."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_parameters(self, PARAMETERS)
        if not values["input_file"]:
            raise ValueError("input_file must name a learned input file")
        self._joint_names = tuple(values["joint_names"])
        self._state_names = tuple(joint_state_names(self._joint_names))
        self._learned = read_learned_input(values["input_file"], self._joint_names)
        self._law, self._law_states = None, ()
        if values["feedback_file"]:
            self._law, self._law_states = read_learned_law(
                values["feedback_file"], self._joint_names, self._learned.sample_time,
                self._learned.inputs.shape[0])
        lengths = values["link_lengths"]
        self._arm = ArmSpec(link_lengths=tuple(lengths)) if lengths else ArmSpec()
        self._trials = int(values["trials_per_reference"])
        self._experiment_id = values["experiment_id"]
        self._reference = None
        self._first_error: float | None = None
        self._next_index = 0
        self._input_pub = self.create_publisher(InputTrajectory, topics.INPUT_TRAJECTORY,
                                                topics.INPUT_QOS)
        self._progress_pub = self.create_publisher(LearningProgress, topics.PROGRESS,
                                                   topics.PROGRESS_QOS)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 topics.LATCHED_QOS)
        self.create_subscription(TrialResult, topics.TRIAL_RESULT, self._on_trial_result,
                                 topics.RESULT_QOS)
        self.get_logger().info(f"playing {values['input_file']} ({self._learned.inputs.shape[0]} "
                               f"samples at {self._learned.sample_time} s) for {self._trials} "
                               "trials" + (f", with the feedback law of {values['feedback_file']}"
                                           if self._law is not None else ", open loop"))

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            reference = reference_from_msg(msg, self._joint_names)
            if reference.name != self._learned.name:
                raise MessageError(f"reference {reference.name!r}, the learned input is for "
                                   f"{self._learned.name!r}")
            reference.check_sampling(InputTrajectoryData(
                0, reference.name, self._joint_names, self._learned.sample_time,
                self._learned.inputs, MODE, PHASE_CODES["done"]), "learned input")
        except ValueError as error:
            self.get_logger().error(f"rejected reference: {error}")
            return
        if self._reference is None:
            self._reference = reference
            self._publish_input(0)

    def _on_trial_result(self, msg: TrialResult) -> None:
        try:
            trial = trial_result_from_msg(msg, self._joint_names, self._state_names)
            check_trial(trial, self._reference, self._next_index)
        except ValueError as error:
            self.get_logger().error(f"rejected trial result: {error}")
            return
        if trial.aborted:
            self.get_logger().warning(f"trial {trial.trial_index} aborted ({trial.abort_reason})")
            return
        outputs = measured_outputs(trial, self._joint_names)
        norm = error_norm(self._reference.positions, outputs)
        self._first_error = norm if self._first_error is None else self._first_error
        rms_mm, max_mm = tip_error_mm(self._reference.positions, outputs, self._arm)
        self._next_index = trial.trial_index + 1
        done = self._next_index >= self._trials
        progress = LearningProgress(
            trial_index=trial.trial_index, reference_name=trial.reference_name,
            normalized_error=normalized_error(norm, self._first_error), tip_rms_mm=rms_mm,
            tip_max_mm=max_mm, compute_time=0.0, mode=MODE, phase=PHASE_CODES["done"])
        progress.header.stamp = self.get_clock().now().to_msg()
        self._progress_pub.publish(progress)
        self.get_logger().info(f"{trial.reference_name} trial {trial.trial_index}: tip rms "
                               f"{rms_mm:.3f} mm max {max_mm:.3f} mm")
        if not done:
            self._publish_input(self._next_index)

    def _publish_input(self, trial_index: int) -> None:
        inputs = self._learned.inputs if self._law is None else self._law.feedforward
        data = InputTrajectoryData(trial_index, self._reference.name, self._joint_names,
                                   self._learned.sample_time, inputs, MODE, PHASE_CODES["done"],
                                   self._law, self._law_states)
        msg = input_trajectory_to_msg(data, self.get_clock().now().to_msg())
        msg.header.frame_id = self._experiment_id
        self._input_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    """Run the node until shut down (Ctrl-C / SIGINT / SIGTERM)."""
    run_node(NODE_NAME, __doc__, args, PARAMETERS, LearnedInputNode)


if __name__ == "__main__":
    main()
