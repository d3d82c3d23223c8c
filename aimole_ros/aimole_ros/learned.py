"""The learned input of each motion, kept in the run folder as ``learned/<motion>.csv``.

What an experiment learned for a motion is the input of its best completed trial: the one with
the smallest tracking error ``||r - y_j||`` (the learner's objective; the latest of equals).
On a run that improves monotonically it is the last trial's. The file has the header
``t,<joint>_torque,...`` and one row per input sample: ``t = n * sample_time`` [s], the time
from which sample ``n`` is applied, and one torque per joint [N m], written with full precision
so that reading it back gives the recorded input bit for bit.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from aimole_core.metrics import error_norm
from scara_task import ReferenceFileError, read_csv_rows, uniform_sample_time

from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord
from aimole_ros.report import measured_outputs

#: Folder of a run folder with one learned input per motion.
LEARNED_DIR = "learned"
_SUFFIX = "_torque"


@dataclass(frozen=True)
class LearnedInput:
    """A motion's learned input.

    Attributes
    ----------
    name : str
        Motion (reference) name.
    trial_index : int
        The trial whose input it is (-1 when read from a file).
    sample_time : float
        Sample time [s].
    joint_names : tuple of str
        One per column of ``inputs``.
    inputs : ndarray, shape (N, J)
        Torques [N m].
    """

    name: str
    trial_index: int
    sample_time: float
    joint_names: tuple[str, ...]
    inputs: np.ndarray


def learned_input(record: ReferenceRecord, joint_names: tuple[str, ...]) -> LearnedInput | None:
    """The input of the best completed trial of one motion (None without one).

    Parameters
    ----------
    record : ReferenceRecord
        What was recorded for the motion.
    joint_names : tuple of str
        Joint order of the recorded trials.
    """
    if record.reference is None or not record.completed_trials:
        return None
    errors = [error_norm(record.reference.positions, measured_outputs(trial, joint_names))
              for trial in record.completed_trials]
    best = record.completed_trials[len(errors) - 1 - int(np.argmin(errors[::-1]))]
    return LearnedInput(record.name, best.trial_index, best.sample_time, tuple(best.input_names),
                        np.array(best.inputs))


def write_learned_input(learned: LearnedInput, folder: str | os.PathLike[str]) -> Path:
    """Write ``<folder>/<motion>.csv``; return its path.

    Parameters
    ----------
    learned : LearnedInput
        The input to keep.
    folder : str or os.PathLike
        Where (created if needed).
    """
    path = Path(folder) / f"{learned.name}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(["t"] + [f"{joint}{_SUFFIX}" for joint in learned.joint_names])
    rows = [",".join([repr(n * learned.sample_time)] + [repr(float(v)) for v in row])
            for n, row in enumerate(learned.inputs)]
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    return path


def write_learned_inputs(experiment: RecordedExperiment,
                         run_dir: str | os.PathLike[str]) -> list[LearnedInput]:
    """Write ``run_dir/learned/<motion>.csv`` for every motion with a completed trial.

    Parameters
    ----------
    experiment : RecordedExperiment
        The recorded experiment.
    run_dir : str or os.PathLike
        The run folder.

    Returns
    -------
    list of LearnedInput
        What was written, in recording order.
    """
    joint_names = experiment.joint_names
    written = []
    for record in experiment.references.values():
        names = joint_names or (record.reference.joint_names if record.reference else None)
        learned = learned_input(record, names) if names else None
        if learned is not None:
            write_learned_input(learned, Path(run_dir) / LEARNED_DIR)
            written.append(learned)
    return written


def read_learned_input(path: str | os.PathLike[str],
                       joint_names: Sequence[str]) -> LearnedInput:
    """Read a learned input file, its columns in the order of ``joint_names``.

    Parameters
    ----------
    path : str or os.PathLike
        ``learned/<motion>.csv``; the motion is named after its stem.
    joint_names : sequence of str
        The arm's joints; the file must have one ``<joint>_torque`` column for each.

    Returns
    -------
    LearnedInput

    Raises
    ------
    ReferenceFileError
        If the file is not such a table, with the line and the reason.
    """
    path = Path(path)
    header, lines, rows = read_csv_rows(path)
    wanted = [f"{joint}{_SUFFIX}" for joint in joint_names]
    if not header or header[0] != "t" or sorted(header[1:]) != sorted(wanted):
        raise ReferenceFileError(path, 1, f"header {','.join(header)!r} must be t,"
                                 f"{','.join(wanted)}")
    if len(rows) < 2:
        raise ReferenceFileError(path, None, f"{len(rows)} rows: an input needs at least two")
    if abs(rows[0, 0]) > 1e-12:
        raise ReferenceFileError(path, lines[0], f"t starts at {rows[0, 0]:g} s, not 0")
    sample_time = uniform_sample_time(path, rows[:, 0], lines)
    inputs = rows[:, [header.index(column) for column in wanted]]
    return LearnedInput(path.stem, -1, sample_time, tuple(joint_names), inputs)
