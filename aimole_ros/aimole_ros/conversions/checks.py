"""Checks shared by every message conversion: names, flat time-major arrays, times."""

from __future__ import annotations

import array
import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header

# Two time stamps closer than this are the same sample (Duration has nanosecond resolution).
_TIME_TOLERANCE_S = 1e-6


class MessageError(ValueError):
    """A message that fails validation: wrong lengths or names, non-finite values, bad index."""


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


def _to_float_array(values: np.ndarray) -> array.array:
    """Flatten (C order = time-major) into the ``array('d')`` rclpy uses for ``float64[]``."""
    flat = array.array("d")
    flat.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return flat


def _named_matrix(flat: Sequence[float], rows: int, sent: Sequence[str],
                  wanted: Sequence[str] | None, what: str) -> tuple[tuple[str, ...], np.ndarray]:
    """Decode a flat time-major ``float64[]`` with its channel names, in the ``wanted`` order."""
    names = _check_names(sent, f"{what} names")
    values = np.array(flat, dtype=np.float64)
    if values.size != rows * len(names):
        raise MessageError(f"{what} has {values.size} values, expected {rows} samples x "
                           f"{len(names)} channels = {rows * len(names)}")
    wanted = names if wanted is None else list(wanted)
    return tuple(wanted), reorder_columns(values.reshape(rows, len(names)), names, wanted,
                                          f"{what} names")


def _header(stamp: Time | None, frame_id: str = "") -> Header:
    return Header(frame_id=frame_id) if stamp is None else Header(frame_id=frame_id, stamp=stamp)


def _freeze(obj: object, **fields: object) -> None:
    """Store checked values on a frozen dataclass."""
    for name, value in fields.items():
        object.__setattr__(obj, name, value)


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
