"""What the trial manager runs: its parameters, the built-in references, input checks.

Pure functions (no ROS graph), so the trial manager's choices can be tested directly.
"""

from __future__ import annotations

from rclpy.parameter import Parameter
from scara_task import JOINT_NAMES, REFERENCE_NAMES, ArmSpec, check_reference, reference_motions

from aimole_ros import topics
from aimole_ros.conversions import InputTrajectoryData, MessageError, Reference
from aimole_ros.parameters import Param
from aimole_ros.safety import SafetyLimits

_ARM = ArmSpec()
_STRINGS = Parameter.Type.STRING_ARRAY
PARAMETERS = (
    Param("serve", False, "serve LearnMotion goals on /aimole/learn_motion as a managed node "
          "(configure and activate it); false: configure and activate itself, run `references` "
          "and exit"),
    Param("references", list(REFERENCE_NAMES), "reference motions (scara_task.reference_motions) "
          "run when not serving", kind=_STRINGS),
    Param("trials_per_reference", 15, "trials per reference when not serving, probes included",
          1),
    Param("duration", 0.0, "trial length [s], 0 for the motions' own length", 0.0),
    Param("sample_time", 0.01, "sample time [s]", 1e-4, 1.0),
    Param("timing", "lockstep", "lockstep (simulator) or realtime (hardware)"),
    Param("joint_names", list(JOINT_NAMES), "joints, in the effort controller's command order",
          kind=_STRINGS),
    Param("torque_limits", list(_ARM.torque_limits), "largest torque per joint [N m]"),
    Param("joint_lower_limits", list(_ARM.joint_lower), "allowed joint range, low end [rad]"),
    Param("joint_upper_limits", list(_ARM.joint_upper), "allowed joint range, high end [rad]"),
    Param("tracking_error_margin", 0.5, "tolerated beyond the reference's excursion [rad]", 1e-6),
    Param("robot_timeout", 2.0, "longest silence of the arm (joint states, reset) [s]", 0.01),
    Param("learner_timeout", 600.0, "longest wait for an input trajectory [s]; a killed learner "
          "is noticed sooner, when DDS drops its publisher", 0.01),
    Param("startup_timeout", 30.0, "longest wait for the peers before the first trial [s]", 0.0),
    Param("reset_service", topics.RESET_SERVICE, "std_srvs/Trigger that homes the arm"),
    Param("recorder_node", "", "node that must record every topic first (empty: do not wait)"),
)


def experiment_references(names: list[str], sample_time: float, duration: float,
                          joint_names: tuple[str, ...], limits: SafetyLimits) -> list[Reference]:
    """The named reference motions for this experiment, checked against the joint range.

    Parameters
    ----------
    names : list of str
        Reference motion names (:data:`scara_task.REFERENCE_NAMES`).
    sample_time : float
        Sample time [s].
    duration : float
        Trial length [s]; 0 for the motions' own length.
    joint_names : tuple of str
        Output joint names.
    limits : SafetyLimits
        Joint range the references must stay in.

    Returns
    -------
    list of Reference
    """
    motions = reference_motions(sample_time, duration if duration > 0.0 else None)
    unknown = [name for name in names if name not in motions]
    if unknown:
        raise ValueError(f"unknown references {unknown}; known: {sorted(motions)}")
    arm = ArmSpec(joint_lower=tuple(limits.joint_lower), joint_upper=tuple(limits.joint_upper))
    return [Reference(name, joint_names, sample_time, check_reference(motions[name], arm, name))
            for name in names]


def check_input(data: InputTrajectoryData, reference: Reference | None, trials: int) -> None:
    """Raise :class:`MessageError` unless ``data`` fits the motion being learned and its trials.

    Parameters
    ----------
    data : InputTrajectoryData
        A decoded input trajectory.
    reference : Reference or None
        The motion being learned (None while none is).
    trials : int
        Trials of that motion.
    """
    if reference is None or data.reference_name != reference.name:
        raise MessageError(f"input is for reference {data.reference_name!r}, not the motion "
                           "being learned")
    if data.trial_index >= trials:
        raise MessageError(f"trial index {data.trial_index} beyond the {trials} trials run")
    reference.check_sampling(data, "input")
