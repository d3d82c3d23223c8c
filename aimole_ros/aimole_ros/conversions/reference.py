"""The reference motion as a ``trajectory_msgs/JointTrajectory``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .checks import (_TIME_TOLERANCE_S, MessageError, _check_matrix, _check_names,
                     _check_reference_name, _check_sample_time, _freeze, _header, _to_float_array,
                     duration_from_seconds, reorder_columns, seconds_from_duration)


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
        name, joints = _check_reference_name(self.name), _check_names(self.joint_names, "joint names")
        _freeze(self, name=name, joint_names=tuple(joints),
                sample_time=_check_sample_time(self.sample_time),
                positions=_check_matrix(self.positions, None, len(joints), f"reference {name!r}"))

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.positions.shape[0]

    def check_sampling(self, data, what: str) -> None:
        """Raise :class:`MessageError` unless ``data`` has this reference's samples and spacing."""
        if data.num_samples != self.num_samples or data.sample_time != self.sample_time:
            raise MessageError(f"{what} has {data.num_samples} samples at {data.sample_time} s, "
                               f"reference {self.name!r} {self.num_samples} at {self.sample_time} s")


def reference_to_msg(reference: Reference, stamp: Time | None = None) -> JointTrajectory:
    """Encode a :class:`Reference` as a ``JointTrajectory`` (name in ``header.frame_id``)."""
    return JointTrajectory(header=_header(stamp, reference.name), joint_names=list(reference.joint_names), points=[
        JointTrajectoryPoint(positions=_to_float_array(row),
                             time_from_start=duration_from_seconds((n + 1) * reference.sample_time))
        for n, row in enumerate(reference.positions)])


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
            raise MessageError(f"reference {name!r} point {n} has {len(point.positions)} "
                               f"positions for {len(sent_names)} joints")
        rows.append(np.asarray(point.positions, dtype=np.float64))
    sample_time = _check_sample_time(seconds_from_duration(msg.points[0].time_from_start))
    times = np.array([seconds_from_duration(point.time_from_start) for point in msg.points])
    expected = sample_time * np.arange(1, len(msg.points) + 1)
    if np.max(np.abs(times - expected)) > _TIME_TOLERANCE_S:
        raise MessageError(f"reference {name!r} points are not evenly spaced at (n + 1) * "
                           f"{sample_time} s")
    positions = np.vstack(rows)
    wanted = sent_names if joint_names is None else list(joint_names)
    positions = reorder_columns(positions, sent_names, wanted, f"reference {name!r} joint names")
    return Reference(name, tuple(wanted), sample_time, positions)
