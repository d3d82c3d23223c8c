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
* The learner publishes its configuration once, transient-local, on ``/aimole/learner_config``
  as a ``std_msgs/String`` holding JSON (:class:`LearnerConfig`): with the reference, the trial
  results and the mode in every input trajectory this is everything an offline re-run of the
  learner needs to reproduce the recorded inputs from a bag.
"""

from __future__ import annotations

import array
import json
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from builtin_interfaces.msg import Duration, Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

#: ``LearningProgress.PHASE_*`` / ``InputTrajectory.phase`` for the learner's phase strings.
PHASE_CODES = {
    "probing": LearningProgress.PHASE_PROBING,
    "learning": LearningProgress.PHASE_LEARNING,
    "done": LearningProgress.PHASE_DONE,
}

# Two time stamps closer than this are the same sample (Duration has nanosecond resolution).
_TIME_TOLERANCE_S = 1e-6


class MessageError(ValueError):
    """A message that fails validation: wrong lengths or names, non-finite values, bad index."""


# --------------------------------------------------------------------------------------------
# Names and channel order
# --------------------------------------------------------------------------------------------


def joint_state_names(joint_names: Sequence[str]) -> list[str]:
    """State variable names of a joint-space robot: positions first, then velocities.

    Parameters
    ----------
    joint_names : sequence of str
        Joint names, e.g. ``("joint1", "joint2")``.

    Returns
    -------
    list of str
        ``[j + "_position" ...] + [j + "_velocity" ...]``.
    """
    names = _check_names(joint_names, "joint names")
    return [f"{j}_position" for j in names] + [f"{j}_velocity" for j in names]


def joint_output_matrix(joint_names: Sequence[str]) -> np.ndarray:
    """Output matrix ``C`` (shape ``(J, 2 J)``) selecting joint positions from the state.

    Parameters
    ----------
    joint_names : sequence of str
        Joint names, in the order of the outputs.

    Returns
    -------
    ndarray, shape (J, 2 J)
        ``[I 0]`` for the state order of :func:`joint_state_names`.
    """
    count = len(_check_names(joint_names, "joint names"))
    return np.hstack([np.eye(count), np.zeros((count, count))])


def reorder_columns(
    values: np.ndarray, names: Sequence[str], wanted: Sequence[str], what: str
) -> np.ndarray:
    """Return the columns of ``values`` (labelled ``names``) in the order of ``wanted``.

    Parameters
    ----------
    values : ndarray, shape (N, K)
        Data whose column ``k`` is labelled ``names[k]``.
    names : sequence of str
        Column labels as sent.
    wanted : sequence of str
        The labels the receiver expects, in the order it expects them.
    what : str
        What the columns are, for the error message (e.g. ``"input names"``).

    Returns
    -------
    ndarray, shape (N, K)
        The same data with columns in the order of ``wanted``.

    Raises
    ------
    MessageError
        If the two name sets differ or either has duplicates.
    """
    sent = _check_names(names, what)
    expected = _check_names(wanted, f"expected {what}")
    if set(sent) != set(expected):
        missing = sorted(set(expected) - set(sent))
        extra = sorted(set(sent) - set(expected))
        raise MessageError(f"{what} {sent} do not match {expected} (missing {missing}, extra {extra})")
    return values[:, [sent.index(name) for name in expected]]


def _check_names(names: Sequence[str], what: str) -> list[str]:
    names = [str(name) for name in names]
    if not names:
        raise MessageError(f"{what} are empty")
    if any(not name for name in names):
        raise MessageError(f"{what} {names} contain an empty name")
    if len(set(names)) != len(names):
        raise MessageError(f"{what} {names} contain duplicates")
    return names


# --------------------------------------------------------------------------------------------
# Flat time-major arrays
# --------------------------------------------------------------------------------------------


def _to_float_array(values: np.ndarray) -> array.array:
    """Flatten (C order = time-major) into the ``array('d')`` rclpy uses for ``float64[]``."""
    flat = array.array("d")
    flat.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return flat


def _matrix_from_flat(flat: Sequence[float], rows: int, columns: int, what: str) -> np.ndarray:
    values = np.array(flat, dtype=np.float64)
    if values.size != rows * columns:
        raise MessageError(
            f"{what} has {values.size} values, expected {rows} samples x {columns} channels "
            f"= {rows * columns}"
        )
    return values.reshape(rows, columns)


def _check_matrix(values: np.ndarray, rows: int | None, columns: int, what: str) -> np.ndarray:
    values = np.array(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != columns or (rows is not None and values.shape[0] != rows):
        expected = f"({'N' if rows is None else rows}, {columns})"
        raise MessageError(f"{what} has shape {values.shape}, expected {expected}")
    if values.shape[0] == 0:
        raise MessageError(f"{what} has no samples")
    if not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        raise MessageError(f"{what} has a non-finite value at sample {bad[0]}, channel {bad[1]}")
    values.setflags(write=False)
    return values


def _check_sample_time(sample_time: float) -> float:
    sample_time = float(sample_time)
    if not math.isfinite(sample_time) or sample_time <= 0.0:
        raise MessageError(f"sample time {sample_time} must be finite and positive")
    return sample_time


def _check_index(index: int) -> int:
    index = int(index)
    if index < 0:
        raise MessageError(f"trial index {index} is negative")
    return index


def _check_reference_name(name: str) -> str:
    name = str(name)
    if not name:
        raise MessageError("reference name is empty")
    return name


def duration_from_seconds(seconds: float) -> Duration:
    """``builtin_interfaces/Duration`` for a non-negative time in seconds (ns resolution)."""
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def seconds_from_duration(duration: Duration) -> float:
    """Seconds of a ``builtin_interfaces/Duration``."""
    return duration.sec + duration.nanosec * 1e-9


# --------------------------------------------------------------------------------------------
# Reference: trajectory_msgs/JointTrajectory
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Reference:
    """A reference motion in joint space.

    Attributes
    ----------
    name : str
        Reference name, e.g. ``"figure_eight"``.
    joint_names : tuple of str
        Output (joint) names, one per column of ``positions``.
    sample_time : float
        Sample time [s].
    positions : ndarray, shape (N, O)
        ``positions[n]`` is the joint-position target after input sample ``n``.
    """

    name: str
    joint_names: tuple[str, ...]
    sample_time: float
    positions: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _check_reference_name(self.name))
        object.__setattr__(self, "joint_names", tuple(_check_names(self.joint_names, "joint names")))
        object.__setattr__(self, "sample_time", _check_sample_time(self.sample_time))
        object.__setattr__(
            self,
            "positions",
            _check_matrix(self.positions, None, len(self.joint_names), f"reference {self.name!r}"),
        )

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.positions.shape[0]


def reference_to_msg(reference: Reference, stamp: Time | None = None) -> JointTrajectory:
    """Encode a :class:`Reference` as a ``JointTrajectory`` (name in ``header.frame_id``)."""
    msg = JointTrajectory()
    msg.header.frame_id = reference.name
    if stamp is not None:
        msg.header.stamp = stamp
    msg.joint_names = list(reference.joint_names)
    msg.points = [
        JointTrajectoryPoint(
            positions=_to_float_array(row),
            time_from_start=duration_from_seconds((n + 1) * reference.sample_time),
        )
        for n, row in enumerate(reference.positions)
    ]
    return msg


def reference_from_msg(msg: JointTrajectory, joint_names: Sequence[str] | None = None) -> Reference:
    """Decode and check a reference ``JointTrajectory``.

    Parameters
    ----------
    msg : trajectory_msgs.msg.JointTrajectory
        Reference name in ``header.frame_id``; point ``n`` at ``(n + 1) * sample_time``.
    joint_names : sequence of str, optional
        Joint order the receiver wants; columns are matched by name. Default: as sent.

    Returns
    -------
    Reference

    Raises
    ------
    MessageError
        On an empty name, no points, a point with the wrong number of positions, non-finite
        positions, or time stamps that are not ``(n + 1) * sample_time``.
    """
    name = _check_reference_name(msg.header.frame_id)
    sent_names = _check_names(msg.joint_names, f"reference {name!r} joint names")
    if not msg.points:
        raise MessageError(f"reference {name!r} has no points")
    rows = []
    for n, point in enumerate(msg.points):
        if len(point.positions) != len(sent_names):
            raise MessageError(
                f"reference {name!r} point {n} has {len(point.positions)} positions "
                f"for {len(sent_names)} joints"
            )
        rows.append(np.asarray(point.positions, dtype=np.float64))
    sample_time = _check_sample_time(seconds_from_duration(msg.points[0].time_from_start))
    times = np.array([seconds_from_duration(point.time_from_start) for point in msg.points])
    expected = sample_time * np.arange(1, len(msg.points) + 1)
    if np.max(np.abs(times - expected)) > _TIME_TOLERANCE_S:
        raise MessageError(
            f"reference {name!r} points are not evenly spaced at (n + 1) * {sample_time} s"
        )
    positions = np.vstack(rows)
    wanted = sent_names if joint_names is None else list(joint_names)
    positions = reorder_columns(positions, sent_names, wanted, f"reference {name!r} joint names")
    return Reference(name, tuple(wanted), sample_time, positions)


# --------------------------------------------------------------------------------------------
# Input trajectory: aimole_msgs/InputTrajectory
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InputTrajectoryData:
    """The feedforward input for one trial, as the learner publishes it.

    Attributes
    ----------
    trial_index : int
        0-based trial index within the reference.
    reference_name : str
        Reference this input is for.
    input_names : tuple of str
        Joint names, one per column of ``inputs``.
    sample_time : float
        Sample time [s].
    inputs : ndarray, shape (N, R)
        Joint torques [N m].
    mode : str
        Learner mode that produced it.
    phase : int
        ``LearningProgress.PHASE_*`` code.
    """

    trial_index: int
    reference_name: str
    input_names: tuple[str, ...]
    sample_time: float
    inputs: np.ndarray
    mode: str
    phase: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "trial_index", _check_index(self.trial_index))
        object.__setattr__(self, "reference_name", _check_reference_name(self.reference_name))
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        object.__setattr__(self, "sample_time", _check_sample_time(self.sample_time))
        object.__setattr__(
            self, "inputs", _check_matrix(self.inputs, None, len(self.input_names), "input trajectory")
        )
        if int(self.phase) not in PHASE_CODES.values():
            raise MessageError(f"phase {self.phase} is not one of {sorted(PHASE_CODES.values())}")
        object.__setattr__(self, "phase", int(self.phase))

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.inputs.shape[0]


def input_trajectory_to_msg(data: InputTrajectoryData, stamp: Time | None = None) -> InputTrajectory:
    """Encode an :class:`InputTrajectoryData` as an ``aimole_msgs/InputTrajectory``."""
    msg = InputTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.trial_index = data.trial_index
    msg.reference_name = data.reference_name
    msg.input_names = list(data.input_names)
    msg.sample_time = data.sample_time
    msg.num_samples = data.num_samples
    msg.data = _to_float_array(data.inputs)
    msg.mode = data.mode
    msg.phase = data.phase
    return msg


def input_trajectory_from_msg(
    msg: InputTrajectory, input_names: Sequence[str] | None = None
) -> InputTrajectoryData:
    """Decode and check an ``InputTrajectory``.

    Parameters
    ----------
    msg : aimole_msgs.msg.InputTrajectory
    input_names : sequence of str, optional
        Input order the receiver wants (matched by name). Default: as sent.

    Returns
    -------
    InputTrajectoryData

    Raises
    ------
    MessageError
        If ``len(data) != num_samples * len(input_names)``, names do not match, a value is
        not finite, or the sample time is not positive.
    """
    sent_names = _check_names(msg.input_names, "input names")
    inputs = _matrix_from_flat(msg.data, msg.num_samples, len(sent_names), "input trajectory")
    wanted = sent_names if input_names is None else list(input_names)
    inputs = reorder_columns(inputs, sent_names, wanted, "input names")
    return InputTrajectoryData(
        msg.trial_index, msg.reference_name, tuple(wanted), msg.sample_time, inputs, msg.mode, msg.phase
    )


# --------------------------------------------------------------------------------------------
# Trial result: aimole_msgs/TrialResult
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialData:
    """What was applied and measured in one trial.

    Attributes
    ----------
    trial_index : int
        0-based trial index within the reference.
    reference_name : str
        Reference tracked.
    sample_time : float
        Sample time [s].
    input_names : tuple of str
        Joint names of the input columns.
    inputs : ndarray, shape (N, R)
        Applied joint torques [N m].
    state_names : tuple of str
        State variable names of the state columns.
    states : ndarray, shape (N + 1, M)
        Measured states; ``states[0]`` is the initial state.
    aborted : bool
        True if the trial was ended for safety (then it must not be learned from).
    abort_reason : str
        Why, and how the trajectories were padded after the abort.
    """

    trial_index: int
    reference_name: str
    sample_time: float
    input_names: tuple[str, ...]
    inputs: np.ndarray
    state_names: tuple[str, ...]
    states: np.ndarray
    aborted: bool = False
    abort_reason: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "trial_index", _check_index(self.trial_index))
        object.__setattr__(self, "reference_name", _check_reference_name(self.reference_name))
        object.__setattr__(self, "sample_time", _check_sample_time(self.sample_time))
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        object.__setattr__(self, "state_names", tuple(_check_names(self.state_names, "state names")))
        inputs = _check_matrix(self.inputs, None, len(self.input_names), "trial input")
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(
            self,
            "states",
            _check_matrix(self.states, inputs.shape[0] + 1, len(self.state_names), "trial states"),
        )
        object.__setattr__(self, "aborted", bool(self.aborted))
        if self.aborted and not self.abort_reason:
            raise MessageError("an aborted trial must state its abort reason")

    @property
    def num_samples(self) -> int:
        """Number of input samples ``N``."""
        return self.inputs.shape[0]


def trial_result_to_msg(data: TrialData, stamp: Time | None = None) -> TrialResult:
    """Encode a :class:`TrialData` as an ``aimole_msgs/TrialResult``."""
    msg = TrialResult()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.trial_index = data.trial_index
    msg.reference_name = data.reference_name
    msg.sample_time = data.sample_time
    msg.num_samples = data.num_samples
    msg.input_names = list(data.input_names)
    msg.input = _to_float_array(data.inputs)
    msg.state_names = list(data.state_names)
    msg.states = _to_float_array(data.states)
    msg.aborted = data.aborted
    msg.abort_reason = data.abort_reason
    return msg


def trial_result_from_msg(
    msg: TrialResult,
    input_names: Sequence[str] | None = None,
    state_names: Sequence[str] | None = None,
) -> TrialData:
    """Decode and check a ``TrialResult``.

    Parameters
    ----------
    msg : aimole_msgs.msg.TrialResult
    input_names, state_names : sequence of str, optional
        Column orders the receiver wants (matched by name). Default: as sent.

    Returns
    -------
    TrialData

    Raises
    ------
    MessageError
        If ``len(input) != N * R``, ``len(states) != (N + 1) * M``, names do not match, or a
        value is not finite.
    """
    sent_inputs = _check_names(msg.input_names, "input names")
    sent_states = _check_names(msg.state_names, "state names")
    inputs = _matrix_from_flat(msg.input, msg.num_samples, len(sent_inputs), "trial input")
    states = _matrix_from_flat(msg.states, msg.num_samples + 1, len(sent_states), "trial states")
    wanted_inputs = sent_inputs if input_names is None else list(input_names)
    wanted_states = sent_states if state_names is None else list(state_names)
    inputs = reorder_columns(inputs, sent_inputs, wanted_inputs, "input names")
    states = reorder_columns(states, sent_states, wanted_states, "state names")
    return TrialData(
        msg.trial_index,
        msg.reference_name,
        msg.sample_time,
        tuple(wanted_inputs),
        inputs,
        tuple(wanted_states),
        states,
        msg.aborted,
        msg.abort_reason,
    )


# --------------------------------------------------------------------------------------------
# ros2_control-style streaming: sensor_msgs/JointState and std_msgs/Float64MultiArray
# --------------------------------------------------------------------------------------------


def joint_state_sample(msg: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """State vector ``[positions, velocities]`` of the named joints from a ``JointState``.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        May list more joints than wanted, in any order.
    joint_names : sequence of str
        Joints to read, in the order of the returned state (see :func:`joint_state_names`).

    Returns
    -------
    ndarray, shape (2 J,)
        Positions [rad] then velocities [rad/s]. Values are NOT checked for finiteness: a
        non-finite state is a safety event the caller must see, not a malformed message.

    Raises
    ------
    MessageError
        If a joint is missing, names repeat, or position/velocity lengths differ from the names.
    """
    names = _check_names(msg.name, "joint state names")
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        raise MessageError(
            f"joint state has {len(names)} names but {len(msg.position)} positions and "
            f"{len(msg.velocity)} velocities"
        )
    missing = [joint for joint in joint_names if joint not in names]
    if missing:
        raise MessageError(f"joint state {names} lacks joints {missing}")
    order = [names.index(joint) for joint in joint_names]
    position = np.asarray(msg.position, dtype=np.float64)[order]
    velocity = np.asarray(msg.velocity, dtype=np.float64)[order]
    return np.concatenate([position, velocity])


def effort_command_msg(torques: np.ndarray) -> Float64MultiArray:
    """``Float64MultiArray`` with one finite torque per joint (controller joint order)."""
    torques = np.asarray(torques, dtype=np.float64).ravel()
    if not np.all(np.isfinite(torques)):
        raise MessageError(f"torque command {torques} is not finite")
    return Float64MultiArray(data=_to_float_array(torques))


# --------------------------------------------------------------------------------------------
# Learner configuration: std_msgs/String holding JSON on /aimole/learner_config
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LearnerConfig:
    """The learner settings that, with the recorded messages, determine every input it sends.

    Attributes
    ----------
    mode : str or None
        Requested ``AIMOLE`` mode (None: the library's best-measured default).
    seed : int
        ``AIMOLE`` seed.
    input_limits : tuple of two tuples of float, or None
        ``(low, high)`` per input, in the order of ``input_names``; None for unlimited.
    input_names : tuple of str
        Names of the inputs the limits refer to.
    """

    mode: str | None
    seed: int
    input_limits: tuple[tuple[float, ...], tuple[float, ...]] | None
    input_names: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        if self.input_limits is not None:
            low, high = (tuple(float(v) for v in side) for side in self.input_limits)
            count = len(self.input_names)
            if len(low) != count or len(high) != count:
                raise MessageError(f"input limits need {count} low and {count} high values")
            if not all(math.isfinite(v) for v in low + high) or any(l >= h for l, h in zip(low, high)):
                raise MessageError(f"input limits low {low} must be finite and below high {high}")
            object.__setattr__(self, "input_limits", (low, high))

    def limits_array(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``input_limits`` as the ``(low, high)`` arrays ``AIMOLE`` takes, or None."""
        if self.input_limits is None:
            return None
        return np.array(self.input_limits[0]), np.array(self.input_limits[1])


def learner_config_to_msg(config: LearnerConfig) -> String:
    """Encode a :class:`LearnerConfig` as JSON in a ``std_msgs/String``."""
    return String(
        data=json.dumps(
            {
                "mode": config.mode,
                "seed": config.seed,
                "input_limits": None if config.input_limits is None else list(map(list, config.input_limits)),
                "input_names": list(config.input_names),
            }
        )
    )


def learner_config_from_msg(msg: String) -> LearnerConfig:
    """Decode a :class:`LearnerConfig` from its JSON ``std_msgs/String``."""
    try:
        fields = json.loads(msg.data)
        return LearnerConfig(
            mode=fields["mode"],
            seed=int(fields["seed"]),
            input_limits=fields["input_limits"],
            input_names=tuple(fields["input_names"]),
        )
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise MessageError(f"learner configuration {msg.data!r} is not valid: {error}") from error
