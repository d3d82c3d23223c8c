"""Motion files on the command line: checked before any node starts, kept in the run folder.

``aimole experiment --reference FILE ...`` hands the trial manager the paths of CSV motion files
(joint space or needle-tip path, :mod:`scara_task.reference_files`) among its ``references``.
Before anything starts, the files get exactly the checks the trial manager will apply, with the
limits of the parameter file the nodes are started with (:func:`check_motions`); a refused file
ends the command with one line and no run folder. The files are copied into the run folder
(``references/<motion>.csv``), and the nodes read the copies, so that a run folder holds
everything ``aimole execute`` and ``aimole experiment --resume`` need.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
from typing import Any, Sequence

import yaml
from scara_task import load_reference_file

from aimole_ros.conversions import Reference
from aimole_ros.safety import SafetyLimits
from aimole_ros.trial_plan import PARAMETERS, experiment_references, is_motion_file, planning_arm

#: Folder of a run folder that holds the motion files the run learned.
REFERENCES_DIR = "references"


def node_parameters(parameter_file: str | os.PathLike[str], node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of one node in a ROS 2 parameter file (empty if absent).

    Parameters
    ----------
    parameter_file : str or os.PathLike
        A YAML parameter file as ``--params-file`` takes it.
    node : str
        Node name (a ``/node`` or ``/**`` section counts too).

    Returns
    -------
    dict
        Parameter values by name.

    Raises
    ------
    ValueError
        If the file is not valid YAML.
    """
    try:
        content = yaml.safe_load(Path(parameter_file).read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read the parameter file {parameter_file}: "
                         f"{' '.join(str(error).split())}") from None
    values: dict[str, Any] = {}
    for section in ("/**", node, f"/{node}"):
        part = content.get(section) if isinstance(content, dict) else None
        if isinstance(part, dict) and isinstance(part.get("ros__parameters"), dict):
            values.update(part["ros__parameters"])
    return values


def trial_manager_values(parameter_file: str | os.PathLike[str]) -> dict[str, Any]:
    """The trial manager's parameter values: its defaults, overridden by the parameter file."""
    values = {param.name: param.default for param in PARAMETERS}
    values.update(node_parameters(parameter_file, "trial_manager"))
    return values


def file_sample_time(paths: Sequence[str | os.PathLike[str]],
                     parameter_file: str | os.PathLike[str]) -> float:
    """The one sample time of some motion files (each checked on its own first).

    Parameters
    ----------
    paths : sequence of path
        Motion files.
    parameter_file : str or os.PathLike
        Parameter file with the arm's limits (trial manager section).

    Returns
    -------
    float
        Their sample time [s].

    Raises
    ------
    ValueError
        If a file is refused (:class:`scara_task.ReferenceFileError`) or two files have
        different sample times.
    """
    values = trial_manager_values(parameter_file)
    arm, joints = planning_arm(values), tuple(values["joint_names"])
    loaded = [load_reference_file(path, arm, joints) for path in paths]
    times = {motion.sample_time for motion in loaded}
    if len(times) > 1:
        raise ValueError("the motion files have different sample times: " + ", ".join(
            f"{Path(p).name} {m.sample_time:g} s" for p, m in zip(paths, loaded)))
    return times.pop()


def check_motions(entries: Sequence[str] | None, parameter_file: str | os.PathLike[str],
                  duration: float = 0.0, sample_time: float = 0.0) -> list[Reference]:
    """The references the trial manager will build from ``entries``, with its checks.

    Joint names and limits are the trial manager's in the parameter file, the sample time too
    unless ``sample_time`` is given.

    Parameters
    ----------
    entries : sequence of str or None
        Built-in motion names and motion file paths (the ``references`` parameter); empty or
        None for the parameter file's ``references`` (by default every built-in motion).
    parameter_file : str or os.PathLike
        The parameter file the trial manager starts with.
    duration : float
        Trial length of the built-in motions [s]; 0 for their own.
    sample_time : float
        Sample time the trial manager is given [s]; 0 for the parameter file's.

    Returns
    -------
    list of Reference
        One per entry, in order, as the trial manager would publish them.

    Raises
    ------
    ValueError
        With the reason (one line) if the trial manager would refuse them, or if the parameter
        file cannot be read.
    """
    values = trial_manager_values(parameter_file)
    entries = list(entries or values["references"])
    joints = tuple(values["joint_names"])
    limits = SafetyLimits(joints, *(list(map(float, values[name])) for name in (
        "torque_limits", "joint_lower_limits", "joint_upper_limits")),
        float(values["tracking_error_margin"]))
    step = sample_time if sample_time > 0.0 else float(values["sample_time"])
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"sample_time must be a positive number of seconds, got {step}")
    return experiment_references(entries, step, duration, joints, limits, planning_arm(values))


def keep_motion_files(entries: Sequence[str], run_dir: str | os.PathLike[str]) -> list[str]:
    """Copy the motion files among ``entries`` into ``run_dir/references``.

    Parameters
    ----------
    entries : sequence of str
        Built-in motion names and motion file paths.
    run_dir : str or os.PathLike
        The run folder.

    Returns
    -------
    list of str
        ``entries`` with every file path replaced by the absolute path of its copy.
    """
    kept = []
    for entry in entries:
        if is_motion_file(entry):
            target = Path(run_dir).resolve() / REFERENCES_DIR / Path(entry).name
            target.parent.mkdir(parents=True, exist_ok=True)
            if Path(entry).resolve() != target:
                shutil.copyfile(entry, target)
            entry = str(target)
        kept.append(entry)
    return kept
