"""The ``aimole_msgs/action/LearnMotion`` goal, feedback and result.

A goal carries the motion's name apart from its ``JointTrajectory`` reference; decoded, the name
goes where :func:`reference_from_msg` expects it (``header.frame_id``), so the reference on
``/aimole/reference`` and in the bag is the same message the topic flow has always used.
Tip errors travel in metres in the action (the goal's target is in metres) and in millimetres
in ``LearningProgress``; the conversion is here only.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from aimole_msgs.action import LearnMotion
from aimole_msgs.msg import LearningProgress
from scara_task import ArmSpec, check_reference

from .checks import MessageError
from .reference import Reference, reference_from_msg
from .trials import PHASE_CODES, InputTrajectoryData, input_trajectory_to_msg

_PHASE_NAMES = {code: name for name, code in PHASE_CODES.items()}


@dataclass(frozen=True)
class MotionGoal:
    """A checked ``LearnMotion`` goal.

    Attributes
    ----------
    reference : Reference
        The motion, named by the goal's ``motion_name``, in the receiver's joint order.
    trial_budget : int
        Trials to run (>= 1).
    target_tip_rms : float
        Tip RMS error [m] at which learning stops early; 0 for none.
    """

    reference: Reference
    trial_budget: int
    target_tip_rms: float = 0.0

    def target_met(self, tip_rms: float) -> bool:
        """True if a target is set and a trial's tip RMS error [m] reaches it."""
        return self.target_tip_rms > 0.0 and tip_rms <= self.target_tip_rms


def motion_goal_from_msg(goal: LearnMotion.Goal, joint_names: tuple[str, ...],
                         sample_time: float, arm: ArmSpec) -> MotionGoal:
    """Decode and check a ``LearnMotion`` goal against the rig.

    Parameters
    ----------
    goal : aimole_msgs.action.LearnMotion.Goal
        The goal as sent.
    joint_names : tuple of str
        The rig's joints; the reference's columns are matched to them by name.
    sample_time : float
        The rig's sample time [s]; the reference's points must be spaced by it.
    arm : scara_task.ArmSpec
        The joint range the reference must stay in, and the speed and acceleration limits its
        motion from rest at the home pose must respect.

    Returns
    -------
    MotionGoal

    Raises
    ------
    ValueError
        With one sentence saying what is wrong (a :class:`MessageError` for a malformed
        message, a ``ValueError`` of :func:`scara_task.check_reference` for a motion the arm
        cannot be asked to follow).
    """
    name = str(goal.motion_name)
    if not name:
        raise MessageError("motion_name is empty")
    if int(goal.trial_budget) < 1:
        raise MessageError(f"trial_budget must be at least 1, got {goal.trial_budget}")
    target = float(goal.target_tip_rms)
    if not (math.isfinite(target) and target >= 0.0):
        raise MessageError(f"target_tip_rms must be finite and >= 0 m (0: none), got {target}")
    trajectory = copy.copy(goal.reference)
    trajectory.header = copy.copy(goal.reference.header)
    trajectory.header.frame_id = name
    reference = reference_from_msg(trajectory, joint_names)
    if abs(reference.sample_time - sample_time) > 1e-9:
        raise MessageError(f"reference {name!r} is sampled at {reference.sample_time} s, the "
                           f"rig at {sample_time} s")
    positions = check_reference(reference.positions, arm, f"reference {name!r}", sample_time)
    return MotionGoal(Reference(name, joint_names, sample_time, positions),
                      int(goal.trial_budget), target)


def feedback_from_progress(progress: LearningProgress, last_trial: bool) -> LearnMotion.Feedback:
    """The action feedback of one trial from the learner's ``LearningProgress``.

    Parameters
    ----------
    progress : aimole_msgs.msg.LearningProgress
        The learner's report on the trial.
    last_trial : bool
        True for the goal's last trial: its phase is reported as ``"done"``.

    Returns
    -------
    aimole_msgs.action.LearnMotion.Feedback
    """
    phase = "done" if last_trial else _PHASE_NAMES.get(progress.phase, "learning")
    return LearnMotion.Feedback(
        trial_index=progress.trial_index, phase=phase,
        normalized_error=progress.normalized_error, tip_rms=progress.tip_rms_mm * 1e-3,
        tip_max=progress.tip_max_mm * 1e-3, compute_time=progress.compute_time)


@dataclass
class MotionOutcome:
    """What one goal produced, trial by trial; becomes the ``LearnMotion`` result.

    Attributes
    ----------
    feedback : list of LearnMotion.Feedback
        One per completed trial.
    learned : InputTrajectoryData or None
        The input of the last completed trial.
    """

    feedback: list = field(default_factory=list)
    learned: InputTrajectoryData | None = None

    def add_trial(self, feedback: LearnMotion.Feedback, applied: InputTrajectoryData) -> None:
        """Record a completed trial: its feedback and the input it applied."""
        self.feedback.append(feedback)
        self.learned = applied

    def result(self, success: bool, message: str) -> LearnMotion.Result:
        """The action result: the per-trial errors and the last applied input."""
        result = LearnMotion.Result(success=success, message=message)
        result.normalized_errors = [float(f.normalized_error) for f in self.feedback]
        result.tip_rms = [float(f.tip_rms) for f in self.feedback]
        result.tip_max = [float(f.tip_max) for f in self.feedback]
        if self.learned is not None:
            result.learned_input = input_trajectory_to_msg(self.learned)
        return result


def refused_result(reason: str) -> LearnMotion.Result:
    """The result of a goal the rig refuses: no trial ran, ``success`` false, the reason."""
    return LearnMotion.Result(success=False, message=f"refused: {reason}")

