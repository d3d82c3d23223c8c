"""Reference motions planned by the lab, read from CSV files and checked before anything moves.

Two layouts, told apart by the header (first line):

joint space, ``t,<joint name>,<joint name>``
    time [s] and joint angles [rad]; the joint columns in any order, named by the arm's joint
    names (``joint1,joint2``) or by the kinematic names ``alpha,beta``;
needle-tip path, ``t,x,y``
    time [s] and tip position [m] in the arm's base frame, converted to joint angles by inverse
    kinematics on the elbow branch that keeps the path continuous, starting on the branch of
    the home pose (:func:`continuous_inverse_kinematics`).

The first row is the start of the trial: the path must start at the home pose and at rest. The
rows after it are the reference, row ``n`` of :attr:`FileReference.positions` being the pose at
``(n + 1) * sample_time`` as in :func:`scara_task.reference_motions`. The motion is named after
the file's stem. Every check names the file line (the header is line 1) and the reason, as a
:class:`ReferenceFileError`:

- a header of one of the two layouts, numeric and finite values, one value per column;
- uniform sampling: the sample time is the first step of ``t``, every step equal to it;
- the start at the home pose (within :data:`HOME_TOLERANCE_RAD`, for a tip path within
  :data:`HOME_TOLERANCE_M` of the home tip position) and at rest (the first step no longer
  than the arm covers from rest at its acceleration limit, ``a t^2 / 2``);
- a tip path inside the arm's reach;
- the joint angles :attr:`~scara_task.ArmSpec.joint_margin` inside the joint range, and joint
  speeds and accelerations (finite differences) within the arm's ``speed_limits`` and
  ``acceleration_limits`` (:func:`scara_task.motion_limit_violation`, the check that built-in
  motions and action goals pass too).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .arm import HOME_POSE, JOINT_NAMES, ArmSpec
from .kinematics import forward_kinematics, inverse_kinematics
from .motion_limits import motion_limit_violation

#: Largest distance of the first row from the home pose, per joint [rad].
HOME_TOLERANCE_RAD = 1e-3
#: Largest distance of a tip path's first row from the home tip position [m].
HOME_TOLERANCE_M = 1e-4
#: Fewest reference samples (rows after the first) a motion needs.
MIN_SAMPLES = 10
#: Column names of a needle-tip path after ``t``.
TIP_COLUMNS = ("x", "y")
#: Kinematic names of the two joints (``alpha``, ``beta`` of :mod:`scara_task.kinematics`).
KINEMATIC_NAMES = ("alpha", "beta")

# Steps of t may differ by this much relative to the sample time (decimal rounding in a file).
_STEP_TOLERANCE = 1e-6


class ReferenceFileError(ValueError):
    """A motion file that is refused: one line naming the file, the line and the reason.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int or None
        File line the reason is about (the header is line 1); None for the file as a whole.
    reason : str
        What is wrong.
    """

    def __init__(self, path: str | os.PathLike[str], line: int | None, reason: str) -> None:
        self.path, self.line, self.reason = Path(path), line, reason
        where = f"{self.path.name}" if line is None else f"{self.path.name} line {line}"
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True)
class FileReference:
    """A checked reference motion read from a file.

    Attributes
    ----------
    name : str
        The file's stem.
    sample_time : float
        Step of the file's time column [s].
    positions : ndarray, shape (N, 2)
        Joint angles [rad] in the order of the arm's joint names; row ``n`` is the pose at
        ``(n + 1) * sample_time`` (the file's row ``n + 1``).
    space : str
        ``"joint"`` or ``"tip"``: the layout of the file.
    """

    name: str
    sample_time: float
    positions: np.ndarray
    space: str


def continuous_inverse_kinematics(tip: np.ndarray, spec: ArmSpec | None = None,
                                  start: Sequence[float] = HOME_POSE) -> np.ndarray:
    """Joint angles along a tip path, on the elbow branch that keeps the path continuous.

    Each point takes, of its two closed-form solutions (and the turns of ``alpha`` by
    ``2 pi``), the one nearest to the previous point's joint angles; the first point's
    nearest to ``start``.

    Parameters
    ----------
    tip : ndarray, shape (N, 2)
        Tip positions ``(x, y)`` [m].
    spec : ArmSpec, optional
        Arm geometry; the default arm if omitted.
    start : sequence of float
        Joint angles the path continues from [rad] (the home pose by default).

    Returns
    -------
    ndarray, shape (N, 2)
        Joint angles ``[alpha, beta]`` [rad].

    Raises
    ------
    ValueError
        If a point is out of the arm's reach.
    """
    spec = spec or ArmSpec()
    tip = np.asarray(tip, dtype=float)
    branches = np.stack([inverse_kinematics(tip, spec, elbow) for elbow in (1, -1)])  # (2, N, 2)
    q = np.empty_like(tip)
    previous = np.asarray(start, dtype=float)
    for n in range(tip.shape[0]):
        candidates = branches[:, n].copy()
        # alpha is defined modulo 2 pi: take the turn nearest to the previous point
        candidates[:, 0] += 2.0 * math.pi * np.round((previous[0] - candidates[:, 0]) / (2.0 * math.pi))
        previous = candidates[np.argmin(np.linalg.norm(candidates - previous, axis=1))]
        q[n] = previous
    return q


def read_csv_rows(path: str | os.PathLike[str]) -> tuple[list[str], list[int], np.ndarray]:
    """Header and numeric rows of a CSV file with a header line (blank lines skipped).

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    header : list of str
        Column names, stripped.
    lines : list of int
        File line of each row (the header is line 1).
    rows : ndarray, shape (rows, columns)
        The finite values.

    Raises
    ------
    ReferenceFileError
        If the file cannot be read or a row is not one finite number per column.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as stream:  # a spreadsheet BOM too
            lines = list(csv.reader(stream))
    except (OSError, UnicodeDecodeError) as error:
        raise ReferenceFileError(path, None, f"cannot read the file: {error}") from None
    if not lines:
        raise ReferenceFileError(path, 1, "empty file: a header line is needed")
    header = [name.strip() for name in lines[0]]
    rows = []
    for number, cells in enumerate(lines[1:], start=2):
        if not any(cell.strip() for cell in cells):
            continue  # a blank line (e.g. at the end)
        if len(cells) != len(header):
            raise ReferenceFileError(path, number, f"{len(cells)} values for the "
                                     f"{len(header)} columns {','.join(header)}")
        try:
            values = [float(cell) for cell in cells]
        except ValueError:
            raise ReferenceFileError(path, number, f"not a number in {','.join(cells)!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise ReferenceFileError(path, number, "values must be finite (no NaN or infinity)")
        rows.append((number, values))
    numbers = [number for number, _ in rows]
    return header, numbers, np.array([values for _, values in rows]).reshape(-1, len(header))


def _layout(path: Path, header: list[str], joint_names: Sequence[str]) -> tuple[str, list[int]]:
    """``("joint" | "tip", column of each joint or of x, y)`` from the header."""
    if not header or header[0] != "t":
        raise ReferenceFileError(path, 1, f"the first column must be t (time in s), got "
                                 f"{','.join(header)!r}")
    names = header[1:]
    if sorted(names) == sorted(TIP_COLUMNS):
        return "tip", [names.index(c) + 1 for c in TIP_COLUMNS]
    for known in (tuple(joint_names), KINEMATIC_NAMES):
        if sorted(names) == sorted(known):
            return "joint", [names.index(c) + 1 for c in known]
    raise ReferenceFileError(path, 1, f"header {','.join(header)!r} is neither t,"
                             f"{','.join(joint_names)} (joint angles, rad) nor t,x,y "
                             "(needle tip, m)")


def uniform_sample_time(path: str | os.PathLike[str], t: np.ndarray, lines: Sequence[int]) -> float:
    """The sample time of a time column that must be uniform.

    Parameters
    ----------
    path : str or os.PathLike
        The file, for the error message.
    t : ndarray, shape (rows,)
        Times [s], at least two.
    lines : sequence of int
        File line of each time.

    Returns
    -------
    float
        The first step, to 12 significant digits (decimal times carry rounding).

    Raises
    ------
    ReferenceFileError
        If ``t`` does not increase or a step differs from the first.
    """
    path = Path(path)
    steps = np.diff(t)
    step = steps[0]
    if not step > 0.0:
        raise ReferenceFileError(path, lines[1], "t must increase")
    bad = np.flatnonzero(np.abs(steps - step) > _STEP_TOLERANCE * step)
    if bad.size:
        n = bad[0]
        raise ReferenceFileError(path, lines[n + 1], f"t steps by {steps[n]:.6g} s from the row "
                                 f"before, the first step is {step:.6g} s: sampling must be "
                                 "uniform")
    return float(f"{step:.12g}")


def _check_start(path: Path, q: np.ndarray, tip: np.ndarray | None, lines: list[int],
                 joint_names: Sequence[str], spec: ArmSpec) -> None:
    home = np.asarray(HOME_POSE)
    if tip is not None:
        home_tip = forward_kinematics(home, spec)
        distance = float(np.linalg.norm(tip[0] - home_tip))
        if distance > HOME_TOLERANCE_M:
            raise ReferenceFileError(
                path, lines[0], f"the path starts {1e3 * distance:.3f} mm from the home tip "
                f"position ({home_tip[0]:.4f}, {home_tip[1]:.4f}) m; it must start there "
                f"(within {1e3 * HOME_TOLERANCE_M:.3f} mm)")
    offset = q[0] - home
    joint = int(np.argmax(np.abs(offset)))
    if abs(offset[joint]) > HOME_TOLERANCE_RAD:
        raise ReferenceFileError(
            path, lines[0], f"{joint_names[joint]} starts {offset[joint]:+.4f} rad from the home "
            f"pose {home[joint]:.4f} rad; the path must start there (within "
            f"{HOME_TOLERANCE_RAD:g} rad)")


def _check_limits(path: Path, q: np.ndarray, sample_time: float, lines: list[int],
                  joint_names: Sequence[str], spec: ArmSpec) -> None:
    low = np.asarray(spec.joint_lower) + spec.joint_margin
    high = np.asarray(spec.joint_upper) - spec.joint_margin
    outside = np.argwhere((q < low) | (q > high))
    if outside.size:
        n, j = outside[0]
        raise ReferenceFileError(
            path, lines[n], f"{joint_names[j]} at {q[n, j]:.4f} rad is outside [{low[j]:.4f}, "
            f"{high[j]:.4f}] rad (the joint range less a margin of {spec.joint_margin:g} rad)")
    violation = motion_limit_violation(q, sample_time, spec, joint_names)
    if violation is not None:
        raise ReferenceFileError(path, lines[violation[0]], violation[1])


def load_reference_file(path: str | os.PathLike[str], spec: ArmSpec | None = None,
                        joint_names: Sequence[str] = JOINT_NAMES) -> FileReference:
    """Read and check a reference motion file (see the module docstring for the layouts).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file; the motion is named after its stem.
    spec : ArmSpec, optional
        Geometry and limits to check against; the default arm if omitted.
    joint_names : sequence of str
        The arm's two joint names, in the order of the returned columns.

    Returns
    -------
    FileReference

    Raises
    ------
    ReferenceFileError
        On the first check that fails, naming the line and the reason.
    """
    path, spec = Path(path), spec or ArmSpec()
    if len(joint_names) != 2:
        raise ValueError(f"the arm has two joints, got joint names {list(joint_names)}")
    header, lines, rows = read_csv_rows(path)
    space, columns = _layout(path, header, joint_names)
    if len(rows) < MIN_SAMPLES + 1:
        raise ReferenceFileError(path, None, f"{len(rows)} rows: a motion needs the start row "
                                 f"and at least {MIN_SAMPLES} samples after it")
    sample_time = uniform_sample_time(path, rows[:, 0], lines)
    values = rows[:, columns]
    tip = values if space == "tip" else None
    if tip is not None:
        radius = np.linalg.norm(tip, axis=1)
        l1, l2 = spec.link_lengths
        outside = np.flatnonzero((radius > l1 + l2) | (radius < abs(l1 - l2)))
        if outside.size:
            n = outside[0]
            raise ReferenceFileError(
                path, lines[n], f"tip ({tip[n, 0]:.4f}, {tip[n, 1]:.4f}) m is out of reach: "
                f"{radius[n]:.4f} m from the base axis, the arm reaches [{abs(l1 - l2):.4f}, "
                f"{l1 + l2:.4f}] m")
        values = continuous_inverse_kinematics(tip, spec)
    _check_start(path, values, tip, lines, joint_names, spec)
    _check_limits(path, values, sample_time, lines, joint_names, spec)
    return FileReference(path.stem, sample_time, values[1:].copy(), space)
