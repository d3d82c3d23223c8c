"""What the trial manager runs: its parameters, the built-in references, input checks.

Pure functions (no ROS graph), so the trial manager's choices can be tested directly.
"""

from __future__ import annotations

from pathlib import Path

from rclpy.parameter import Parameter
from scara_task import (JOINT_NAMES, REFERENCE_NAMES, ArmSpec, check_reference,
                        load_reference_file, reference_motions)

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
    Param("references", list(REFERENCE_NAMES), "reference motions run when not serving: built-in "
          "names (scara_task.reference_motions) or paths of CSV files "
          "(scara_task.load_reference_file)", kind=_STRINGS),
    Param("trials_per_reference", 15, "trials per reference when not serving, probes included",
          1),
    Param("first_trials", None, "trial index each reference starts at (a resumed run); unset: 0",
          kind=Parameter.Type.INTEGER_ARRAY),
    Param("duration", 0.0, "trial length [s], 0 for the motions' own length", 0.0),
    Param("sample_time", 0.01, "sample time [s]", 1e-4, 1.0),
    Param("timing", "lockstep", "lockstep (simulator) or realtime (hardware)"),
    Param("joint_names", list(JOINT_NAMES), "joints, in the effort controller's command order",
          kind=_STRINGS),
    Param("torque_limits", list(_ARM.torque_limits), "largest torque per joint [N m]"),
    Param("joint_lower_limits", list(_ARM.joint_lower), "allowed joint range, low end [rad]"),
    Param("joint_upper_limits", list(_ARM.joint_upper), "allowed joint range, high end [rad]"),
    Param("joint_speed_limits", list(_ARM.speed_limits), "largest joint speed a motion "
          "(built-in, file or goal) may ask for [rad/s]"),
    Param("joint_acceleration_limits", list(_ARM.acceleration_limits), "largest joint "
          "acceleration a motion (built-in, file or goal) may ask for [rad/s^2]"),
    Param("reference_joint_margin", _ARM.joint_margin, "how far inside the joint range a motion "
          "file must stay [rad]", 0.0),
    Param("tracking_error_margin", 0.5, "tolerated beyond the reference's excursion [rad]", 1e-6),
    Param("robot_timeout", 2.0, "longest silence of the arm (joint states, reset) [s]", 0.01),
    Param("stale_state_limit", 3, "realtime: sample periods after a tick within which a joint "
          "state newer than the previous tick's must arrive", 1),
    Param("learner_timeout", 600.0, "longest wait for an input trajectory [s]; a killed learner "
          "is noticed sooner, when DDS drops its publisher", 0.01),
    Param("startup_timeout", 60.0, "longest wait for the peers before the first trial [s]", 0.0),
    Param("reset_service", topics.RESET_SERVICE, "std_srvs/Trigger that homes the arm"),
    Param("recorder_node", "", "node that must record every topic first (empty: do not wait)"),
    Param("watchdog_node", "", "watchdog that must report its liveliness watch matched with the "
          f"command publisher ({topics.WATCHDOG_WATCHING}) before a trial streams (empty: do not "
          "wait)"),
    Param("experiment_id", "", "id the learner's inputs must carry (its experiment_id); empty: "
          "not checked"),
    Param("learner_node", "learner", "name of the learner node of this experiment (with "
          "recorder_node: the recorder must be matched with its input publisher)"),
    Param("command_peers", ["watchdog"], "nodes besides the trial manager that may publish on "
          "the command topic", kind=_STRINGS),
)


def is_motion_file(entry: str) -> bool:
    """True if a ``references`` entry is the path of a CSV file, not a built-in motion name."""
    return entry.lower().endswith(".csv")


def planning_arm(values: dict) -> ArmSpec:
    """The limits a motion file is checked against, from the trial manager's parameter values.

    Parameters
    ----------
    values : dict
        Parameter values by name (:data:`PARAMETERS`).

    Returns
    -------
    ArmSpec
        Joint range, speed and acceleration limits and margin of the parameters.
    """
    return ArmSpec(joint_lower=tuple(values["joint_lower_limits"]),
                   joint_upper=tuple(values["joint_upper_limits"]),
                   speed_limits=tuple(values["joint_speed_limits"]),
                   acceleration_limits=tuple(values["joint_acceleration_limits"]),
                   joint_margin=float(values["reference_joint_margin"]))


def experiment_references(names: list[str], sample_time: float, duration: float,
                          joint_names: tuple[str, ...], limits: SafetyLimits,
                          arm: ArmSpec | None = None) -> list[Reference]:
    """The reference motions for this experiment, checked against the joint range and limits.

    Parameters
    ----------
    names : list of str
        Built-in reference motion names (:data:`scara_task.REFERENCE_NAMES`) or paths of
        motion files (``.csv``, :func:`scara_task.load_reference_file`; named after the stem).
    sample_time : float
        Sample time [s].
    duration : float
        Trial length [s]; 0 for the motions' own length.
    joint_names : tuple of str
        Output joint names.
    limits : SafetyLimits
        Joint range the references must stay in.
    arm : ArmSpec, optional
        Speed and acceleration limits of every motion and joint margin of motion files
        (:func:`planning_arm`); the task's defaults if omitted. The joint range is always that
        of ``limits``.

    Returns
    -------
    list of Reference

    Raises
    ------
    ValueError
        On an unknown name, two motions of one name, a built-in motion outside the joint range
        or the speed and acceleration limits (:func:`scara_task.check_reference`), or a motion
        file that fails its checks (:class:`scara_task.ReferenceFileError`) or has another
        sample time.
    """
    motions = reference_motions(sample_time, duration if duration > 0.0 else None)
    unknown = [name for name in names if not is_motion_file(name) and name not in motions]
    if unknown:
        raise ValueError(f"unknown references {unknown}; known: {sorted(motions)} or .csv files")
    base = arm or ArmSpec()
    arm = ArmSpec(joint_lower=tuple(limits.joint_lower), joint_upper=tuple(limits.joint_upper),
                  speed_limits=base.speed_limits, acceleration_limits=base.acceleration_limits,
                  joint_margin=base.joint_margin)
    references = []
    for entry in names:
        if is_motion_file(entry):
            loaded = load_reference_file(entry, arm, joint_names)
            if loaded.sample_time != sample_time:
                raise ValueError(f"{Path(entry).name}: sample time {loaded.sample_time:g} s, the "
                                 f"trial manager runs at {sample_time:g} s (sample_time)")
            name, positions = loaded.name, loaded.positions
        else:
            name, positions = entry, check_reference(motions[entry], arm, entry, sample_time)
        if name in (ref.name for ref in references):
            raise ValueError(f"two reference motions are named {name!r}")
        references.append(Reference(name, joint_names, sample_time, positions))
    return references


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
