"""ROS 2 node ``learner``: a thin adapter around :class:`aimole_core.AIMOLE`.

Topics (names and QoS in :mod:`aimole_ros.topics`):

* subscribes ``/aimole/reference`` (``trajectory_msgs/JointTrajectory``, transient-local; the
  reference name is ``header.frame_id``, see :mod:`aimole_ros.conversions`). Every reference
  message (a new name or a new ``header.stamp``: one per ``LearnMotion`` goal) starts a fresh
  ``AIMOLE`` and is answered with the input for trial 0; the same message delivered again is
  ignored;
* subscribes ``/aimole/trial_result`` (``aimole_msgs/TrialResult``): observed, then answered
  with ``/aimole/progress`` and the next ``/aimole/input_trajectory``. With the parameter
  ``feedback`` the learner is ``AIMOLE(feedback=True)``: each learning trial's input carries the
  LQR law designed for it (``InputTrajectory.feedback_*``), and the learner observes the torques
  the trial manager actually applied (``TrialResult.input``: feedforward plus feedback, clipped);
* every input trajectory carries the ``experiment_id`` parameter in ``header.frame_id``, by
  which the trial manager tells this learner's inputs from anybody else's;
* publishes ``/aimole/learner_config`` once (JSON of mode, seed and torque limits) so that a
  bag holds everything an offline re-run needs.

Every message is checked before it touches the learner: names are matched by name, lengths,
finite values, the reference name and the trial index (must be the next one expected). A bad
message is answered with a logged error; the learner is not updated and the node keeps running.
Aborted trials are logged and not learned from.

With ``resume_bags`` set (``aimole experiment --resume``: the bags of a run and of the runs
that resumed it, oldest first), a reference recorded in them continues from its recorded
trials (:func:`aimole_ros.resume.resumed_learner`): the first input is the one the learner
would have sent after the last of them, for the trial that follows.
"""

from __future__ import annotations

import time

import numpy as np
from aimole_core import AIMOLE
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from scara_task import JOINT_NAMES, ArmSpec, tip_error_mm
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.conversions import (PHASE_CODES, InputTrajectoryData, LearnerConfig, MessageError,
                                    Reference, TrialData, input_trajectory_to_msg,
                                    joint_output_matrix, joint_state_names,
                                    learner_config_to_msg, reference_from_msg,
                                    trial_result_from_msg)
from aimole_ros.node_main import run_node
from aimole_ros.parameters import Param, declare_parameters

NODE_NAME = "learner"
PARAMETERS = (
    Param("joint_names", list(JOINT_NAMES), "joints (inputs and outputs)",
          kind=Parameter.Type.STRING_ARRAY),
    Param("mode", "", "AIMOLE mode; empty for the library default"),
    Param("seed", 0, "AIMOLE seed", 0),
    Param("torque_limits", None, "symmetric limit per joint [N m]; unset for none",
          kind=Parameter.Type.DOUBLE_ARRAY),
    Param("link_lengths", None, "link lengths [m] for the needle-tip error; unset: the task's "
          "arm", kind=Parameter.Type.DOUBLE_ARRAY),
    Param("experiment_id", "", "id written to every input trajectory (header.frame_id) so that "
          "the trial manager knows them from this learner"),
    Param("feedback", False, "send a time-varying LQR feedback law with every learning trial's "
          "input (AIMOLE(feedback=True)); learned from the applied torques"),
    Param("trials_per_reference", 0, "observed trials after which a reference is done (no "
          "further input); 0 for no limit", 0),
    Param("resume_bags", None, "bags of a run to continue, oldest first (a run, then the runs "
          "that resumed it): its references start from their recorded trials (unset: every "
          "reference starts afresh)", kind=Parameter.Type.STRING_ARRAY),
)


def learner_config(values: dict) -> LearnerConfig:
    """The :class:`LearnerConfig` of the node's parameter values (checked).

    Parameters
    ----------
    values : dict
        Parameter values by name (see :data:`PARAMETERS`).

    Returns
    -------
    LearnerConfig
    """
    joints, limits = tuple(values["joint_names"]), [float(v) for v in values["torque_limits"]]
    if len(limits) not in (0, len(joints)) or any(v <= 0.0 for v in limits):
        raise ValueError(f"torque_limits {limits} must be one positive value per joint or empty")
    if values["feedback"] and not limits:
        # the trial manager clips the law's torques into the arm's limits; a learner without
        # them would expect other torques than were applied and refuse the trials
        raise ValueError("feedback needs torque_limits: the learner must know the limits the "
                         "feedback law's torques are clipped into")
    return LearnerConfig(mode=values["mode"] or None, seed=int(values["seed"]),
                         input_limits=(tuple(-v for v in limits), tuple(limits)) if limits else None,
                         input_names=joints, feedback=bool(values["feedback"]))


def check_trial(trial: TrialData, reference: Reference | None, expected_index: int) -> None:
    """Raise :class:`MessageError` unless ``trial`` is the next trial of ``reference``.

    Parameters
    ----------
    trial : TrialData
        The decoded trial result.
    reference : Reference or None
        The reference being learned (None before the first).
    expected_index : int
        The trial index the learner waits for.
    """
    if reference is None:
        raise MessageError("no reference received yet")
    if trial.reference_name != reference.name:
        raise MessageError(f"result is for reference {trial.reference_name!r}, learning "
                           f"{reference.name!r}")
    if trial.trial_index != expected_index:
        raise MessageError(f"trial index {trial.trial_index} out of sequence, expected "
                           f"{expected_index}")
    reference.check_sampling(trial, "result")


class LearnerNode(Node):
    """Holds one ``AIMOLE`` per reference and answers trial results with the next input."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_parameters(self, PARAMETERS)
        self._config = learner_config(values)
        self._joint_names = self._config.input_names
        self._state_names = tuple(joint_state_names(self._joint_names))
        self._output_matrix = joint_output_matrix(self._joint_names)
        lengths = values["link_lengths"]
        self._arm = ArmSpec(link_lengths=tuple(lengths)) if lengths else ArmSpec()
        self._trials_per_reference = int(values["trials_per_reference"])
        self._experiment_id = values["experiment_id"]
        self._reference: Reference | None = None
        self._reference_stamp = (0, 0)
        self._learner: AIMOLE | None = None
        self._pending_input: InputTrajectoryData | None = None
        self._resume = None
        if values["resume_bags"]:
            from aimole_ros.recorded_experiment import RecordedExperiment  # rosbags: only here

            self._resume = RecordedExperiment.from_bags(list(values["resume_bags"]))
            if self._resume.config != self._config:
                raise ValueError(f"resume_bags: recorded learner configuration "
                                 f"{self._resume.config} differs from this one {self._config}")

        self._input_pub = self.create_publisher(InputTrajectory, topics.INPUT_TRAJECTORY,
                                                topics.INPUT_QOS)
        self._progress_pub = self.create_publisher(LearningProgress, topics.PROGRESS,
                                                   topics.PROGRESS_QOS)
        # Kept as an attribute: transient-local delivery needs the publisher alive.
        self._config_pub = self.create_publisher(String, topics.LEARNER_CONFIG, topics.LATCHED_QOS)
        self._config_pub.publish(learner_config_to_msg(self._config))
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 topics.LATCHED_QOS)
        self.create_subscription(TrialResult, topics.TRIAL_RESULT, self._on_trial_result,
                                 topics.RESULT_QOS)
        self.get_logger().info(f"learner ready: {self._config}")

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            self._start(reference_from_msg(msg, self._joint_names), stamp)
        except ValueError as error:  # MessageError, or a reference AIMOLE cannot use
            self.get_logger().error(f"rejected reference: {error}")

    def _on_trial_result(self, msg: TrialResult) -> None:
        try:
            self._learn(trial_result_from_msg(msg, self._joint_names, self._state_names))
        except ValueError as error:  # observe() leaves the learner unchanged on bad data
            self.get_logger().error(f"rejected trial result: {error}")

    def _start(self, reference: Reference, stamp: tuple[int, int]) -> None:
        """Start learning a reference afresh (the same message again, same stamp, is ignored)."""
        if (self._reference is not None and reference.name == self._reference.name
                and stamp == self._reference_stamp):
            if not (reference.sample_time == self._reference.sample_time
                    and np.array_equal(reference.positions, self._reference.positions)):
                raise MessageError(f"{reference.name!r} differs from the reference being learned "
                                   "under that name (a new motion needs a new name)")
            return  # re-delivered
        resumed = None
        if self._resume is not None:
            from aimole_ros.resume import resumed_learner

            resumed = resumed_learner(self._resume, self._config, reference)
        if resumed is None:
            first, self._learner = 0, self._config.learner(reference.positions, reference.sample_time)
            inputs = self._learner.next_input()
        else:
            self._learner, first, inputs = resumed
        self._reference, self._reference_stamp = reference, stamp
        hold = self._learner.hold
        self.get_logger().info(f"new reference {reference.name!r}: {reference.num_samples} "
                               f"samples at {reference.sample_time} s, mode {self._learner.mode}"
                               + (f", each learned input held for {hold} samples" if hold > 1 else "")
                               + (f", resumed at trial {first}" if first else ""))
        self._publish_input(first, inputs)

    def _learn(self, trial: TrialData) -> None:
        """Observe one trial, report progress and publish the next input."""
        check_trial(trial, self._reference, self._learner.num_trials if self._learner else 0)
        if trial.aborted:
            self.get_logger().warning(f"trial {trial.trial_index} of {trial.reference_name!r} "
                                      f"aborted ({trial.abort_reason}); not learning from it")
            return
        expected = self._learner.expected_input(np.array(trial.states))
        # the law's torques are recomputed here in another memory layout: equal to rounding
        if self._pending_input is not None and not np.allclose(
                trial.inputs, expected, rtol=0.0, atol=1e-12 * max(1.0, np.max(np.abs(expected)))):
            # observe() allows it once, but on this rig it means the trial manager altered the
            # input (the feedforward, or the feedback law at the measured states).
            self.get_logger().warning(f"trial {trial.trial_index} applied another input than sent")
        started = time.perf_counter()
        self._learner.observe(np.array(trial.inputs), np.array(trial.states))
        self._pending_input = None
        done = 0 < self._trials_per_reference <= self._learner.num_trials
        next_input = None if done else self._learner.next_input()
        rms_mm, max_mm = tip_error_mm(self._reference.positions,
                                      trial.states[1:] @ self._output_matrix.T, self._arm)
        progress = LearningProgress(
            trial_index=trial.trial_index, reference_name=trial.reference_name,
            normalized_error=float(self._learner.normalized_errors[-1]), tip_rms_mm=rms_mm,
            tip_max_mm=max_mm, compute_time=time.perf_counter() - started, mode=self._learner.mode,
            phase=PHASE_CODES["done"] if done else PHASE_CODES[self._learner.phase])
        progress.header.stamp = self.get_clock().now().to_msg()
        self._progress_pub.publish(progress)
        self.get_logger().info(
            f"{trial.reference_name} trial {trial.trial_index}: eps {progress.normalized_error:.4f}"
            f", tip rms {rms_mm:.3f} mm max {max_mm:.3f} mm, {progress.compute_time:.2f} s")
        if next_input is not None:
            if self._learner.feedback_refusal is not None:
                self.get_logger().warning(f"trial {trial.trial_index + 1} runs without feedback: "
                                          f"{self._learner.feedback_refusal}")
            self._publish_input(trial.trial_index + 1, next_input)

    def _publish_input(self, trial_index: int, inputs: np.ndarray) -> None:
        law = self._learner.feedback_law
        self._pending_input = InputTrajectoryData(
            trial_index, self._reference.name, self._joint_names, self._reference.sample_time,
            inputs, self._learner.mode, PHASE_CODES[self._learner.phase], law,
            self._state_names if law is not None else ())
        msg = input_trajectory_to_msg(self._pending_input, self.get_clock().now().to_msg())
        msg.header.frame_id = self._experiment_id
        self._input_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    """Run the learner node until shut down (Ctrl-C / SIGINT / SIGTERM)."""
    run_node(NODE_NAME, __doc__, args, PARAMETERS, LearnerNode)


if __name__ == "__main__":
    main()
