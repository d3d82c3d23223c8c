"""The learned input of each motion, kept in the run folder as ``learned/<motion>.csv``.

What an experiment learned for a motion is the input of its best completed trial: the one with
the smallest tracking error ``||r - y_j||`` (the learner's objective; the latest of equals).
On a run that improves monotonically it is the last trial's. The file has the header
``t,<joint>_torque,...`` and one row per input sample: ``t = n * sample_time`` [s], the time
from which sample ``n`` is applied, and one torque per joint [N m], written with full precision
so that reading it back gives the recorded input bit for bit.

A trial that ran with a feedback law (``aimole experiment --feedback``) applied
``u_ff + clip(-K_n (x - x_pred))`` at the states it measured: the file keeps those applied
torques (an open-loop replay of them reproduces the trial only where no disturbance differs), and
``learned/<motion>.feedback.npz`` keeps the law itself (feedforward, gains, predicted states,
correction limit, input and state names; :func:`write_learned_law`), which ``aimole execute``
plays by default.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from aimole_core import FeedbackLaw
from aimole_core.metrics import error_norm
from scara_task import ReferenceFileError, read_csv_rows, uniform_sample_time

from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord
from aimole_ros.report import measured_outputs

#: Folder of a run folder with one learned input per motion.
LEARNED_DIR = "learned"
#: File name ending of a motion's learned feedback law, beside its ``<motion>.csv``.
LAW_SUFFIX = ".feedback.npz"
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
        Torques [N m]: those the trial applied.
    feedback : aimole_core.FeedbackLaw or None
        The feedback law the trial ran with (None: it ran open loop).
    state_names : tuple of str
        Names of the law's state variables (empty without a law).
    """

    name: str
    trial_index: int
    sample_time: float
    joint_names: tuple[str, ...]
    inputs: np.ndarray
    feedback: FeedbackLaw | None = None
    state_names: tuple[str, ...] = ()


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
    # the input sent for that trial (the last one, should a resumed run have sent it again)
    sent = next((data for data in reversed(record.inputs) if data.trial_index == best.trial_index),
                None)
    law = None if sent is None else sent.feedback
    return LearnedInput(record.name, best.trial_index, best.sample_time, tuple(best.input_names),
                        np.array(best.inputs), law, sent.state_names if law is not None else ())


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
    if learned.feedback is not None:
        write_learned_law(learned, path.with_name(f"{learned.name}{LAW_SUFFIX}"))
    return path


def write_learned_law(learned: LearnedInput, path: str | os.PathLike[str]) -> None:
    """Write the feedback law of ``learned`` to an ``.npz`` file (exact values, no pickles).

    Parameters
    ----------
    learned : LearnedInput
        With a feedback law.
    path : str or os.PathLike
        The file (``learned/<motion>.feedback.npz``).
    """
    law = learned.feedback
    limit = np.empty(0) if law.correction_limit is None else law.correction_limit
    fallback = np.empty((0, law.feedforward.shape[1])) if law.fallback_input is None \
        else law.fallback_input
    with open(path, "wb") as file:  # a file object: np.savez would append ".npz" to a name
        np.savez(file, feedforward=law.feedforward, gains=law.gains, states=law.states,
                 correction_limit=limit, fallback_input=fallback,
                 sample_time=np.float64(learned.sample_time),
                 input_names=np.array(learned.joint_names), state_names=np.array(learned.state_names))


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


def read_learned_law(path: str | os.PathLike[str], joint_names: Sequence[str],
                     sample_time: float, num_samples: int) -> tuple[FeedbackLaw, tuple[str, ...]]:
    """Read a learned feedback law, its inputs in the order of ``joint_names``.

    Parameters
    ----------
    path : str or os.PathLike
        ``learned/<motion>.feedback.npz`` (:func:`write_learned_law`).
    joint_names : sequence of str
        The arm's joints; the law must have one input for each.
    sample_time : float
        The learned input's sample time [s]; the law's must equal it.
    num_samples : int
        The learned input's samples; the law must have as many.

    Returns
    -------
    law : aimole_core.FeedbackLaw
        Without input limits (the node that applies it adds its own).
    state_names : tuple of str
        Names of its state variables, in the order of the gains' columns.

    Raises
    ------
    ReferenceFileError
        If the file is not such a law or does not fit the joints, the sample time or the
        number of samples.
    """
    path = Path(path)
    keys = {"feedforward", "gains", "states", "correction_limit", "fallback_input",
            "sample_time", "input_names", "state_names"}
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError) as error:
        raise ReferenceFileError(path, None, f"not a feedback law file ({error})") from None
    # a law without a fallback input may leave that array out
    if not keys - {"fallback_input"} <= set(arrays) <= keys:
        raise ReferenceFileError(path, None, f"arrays {sorted(arrays)}, expected {sorted(keys)}")
    names = [str(name) for name in arrays["input_names"]]
    states = tuple(str(name) for name in arrays["state_names"])
    if sorted(names) != sorted(joint_names):
        raise ReferenceFileError(path, None, f"inputs {names}, the arm's joints are "
                                 f"{list(joint_names)}")
    if float(arrays["sample_time"]) != float(sample_time):
        raise ReferenceFileError(path, None, f"sample time {float(arrays['sample_time'])} s, the "
                                 f"learned input's {sample_time} s")
    order = [names.index(joint) for joint in joint_names]
    limit, fallback = arrays["correction_limit"], arrays.get("fallback_input", np.empty(0))
    try:
        law = FeedbackLaw(arrays["gains"][:, order, :], arrays["states"],
                          arrays["feedforward"][:, order],
                          correction_limit=limit[order] if limit.size else None,
                          fallback_input=fallback[:, order] if fallback.size else None)
    except (ValueError, IndexError) as error:
        raise ReferenceFileError(path, None, str(error)) from None
    if len(states) != law.states.shape[1]:
        raise ReferenceFileError(path, None, f"{len(states)} state names for the law's "
                                 f"{law.states.shape[1]} states")
    if law.num_samples != num_samples:
        raise ReferenceFileError(path, None, f"{law.num_samples} samples, the learned input "
                                 f"{num_samples}")
    return law, states
