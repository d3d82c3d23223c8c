"""Checked conversions between the AI-MOLE ROS messages and numpy arrays.

Every node, the recorder's tools and the replay use these functions, so a message is checked
the same way wherever it is read. A message that fails a check raises :class:`MessageError`
(a ``ValueError``) with a sentence that says what is wrong; nothing half-converted escapes.

Conventions (documented here because several programs rely on them):

* Trajectories are time-major: ``data[n * K + k]`` is channel ``k`` at sample ``n``.
* Channels are matched **by name**: ``*_from_msg(msg, names=...)`` returns the columns in the
  order of ``names`` whatever order the sender used, and rejects missing, extra or duplicated
  names.
* The state of a joint-space robot is ``[<j>_position for j in joints] + [<j>_velocity ...]``
  (:func:`joint_state_names`); the outputs are the joint positions, so the output matrix is
  ``C = [I 0]`` (:func:`joint_output_matrix`).
* The reference motion travels as a ``trajectory_msgs/JointTrajectory`` on
  ``/aimole/reference``: ``header.frame_id`` carries the **reference name** (the message has no
  other string field; the reference is a joint-space trajectory, so no coordinate frame is
  lost), ``points[n].positions`` is ``r[n]`` in the order of ``joint_names``, and
  ``points[n].time_from_start`` is ``(n + 1) * sample_time`` because output sample ``n`` is the
  state reached after input sample ``n``.
* A trial's feedback law (time-varying LQR gains and the predicted states they regulate to)
  travels in the ``feedback_*`` fields of the trial's ``InputTrajectory`` (:mod:`.feedback`);
  empty fields mean feedforward only.
* The learner publishes its configuration once, transient-local, on ``/aimole/learner_config``
  as a ``std_msgs/String`` holding JSON (:class:`LearnerConfig`): with the reference, the trial
  results and the mode in every input trajectory this is everything an offline re-run of the
  learner needs to reproduce the recorded inputs from a bag.
"""

from .checks import (MessageError, duration_from_seconds, joint_output_matrix, joint_state_names,
                     reorder_columns, seconds_from_duration)
from .feedback import check_law_fits, feedback_fields, feedback_from_fields
from .learner_config import LearnerConfig, learner_config_from_msg, learner_config_to_msg
from .reference import Reference, reference_from_msg, reference_to_msg
from .streaming import effort_command_msg, joint_state_sample
from .trials import (PHASE_CODES, InputTrajectoryData, TrialData, input_trajectory_from_msg,
                     input_trajectory_to_msg, trial_result_from_msg, trial_result_to_msg)

__all__ = [
    "PHASE_CODES", "InputTrajectoryData", "LearnerConfig", "MessageError", "Reference",
    "TrialData", "check_law_fits", "duration_from_seconds", "effort_command_msg",
    "feedback_fields", "feedback_from_fields", "input_trajectory_from_msg",
    "input_trajectory_to_msg", "joint_output_matrix", "joint_state_names", "joint_state_sample",
    "learner_config_from_msg", "learner_config_to_msg", "reference_from_msg", "reference_to_msg",
    "reorder_columns", "seconds_from_duration", "trial_result_from_msg", "trial_result_to_msg",
]
