"""Run report of an experiment: ``summary.json``, ``report.md`` and PNG plots.

Every figure is recomputed from the recorded trial data (not from what the learner reported):

- normalised error ``eps_j = ||r - y_j|| / ||r - y_1||`` over the completed trials, ``y_1`` the
  first completed trial, ``y_j[n] = C x_j[n+1]`` the measured joint positions;
- needle-tip error: distance between the tip positions (forward kinematics of the SCARA,
  :func:`scara_task.tip_distance_mm`) of ``y_j`` and of ``r``, RMS and maximum in mm.

Plots (matplotlib, Agg backend): ``learning_curve.png`` (eps per trial, log axis),
``joint_tracking.png`` (final trial against the reference, per joint), ``tip_path.png``
(needle-tip path in the task plane with the reference) and ``tip_error.png`` (tip error of
the final trial over time, mm).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from aimole_core.metrics import normalized_errors
from matplotlib.figure import Figure
from scara_task import ArmSpec, forward_kinematics, tip_distance_mm, tip_error_mm

from aimole_ros.conversions import TrialData, joint_output_matrix
from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord

PLOT_FILES = ("learning_curve.png", "joint_tracking.png", "tip_path.png", "tip_error.png")


@dataclass(frozen=True)
class ReferenceMetrics:
    """Per completed trial of one reference (lists aligned with ``trial_indices``)."""

    name: str
    mode: str
    trial_indices: list[int]
    normalized_errors: list[float]
    tip_rms_mm: list[float]
    tip_max_mm: list[float]
    aborted_trials: list[int]


def measured_outputs(trial: TrialData, joint_names: tuple[str, ...]) -> np.ndarray:
    """``y[n] = C x[n+1]``: the measured joint positions of a trial, shape ``(N, J)``."""
    return trial.states[1:] @ joint_output_matrix(joint_names).T


def reference_metrics(record: ReferenceRecord, joint_names: tuple[str, ...],
                      arm: ArmSpec) -> ReferenceMetrics:
    """Normalised and tip errors of every completed trial of one reference.

    Raises
    ------
    ValueError
        If the reference trajectory was not recorded.
    """
    if record.reference is None:
        raise ValueError(f"the bag holds trials of {record.name!r} but not its reference")
    r = record.reference.positions
    outputs = [measured_outputs(trial, joint_names) for trial in record.completed_trials]
    tip = [tip_error_mm(r, y, arm) for y in outputs]
    return ReferenceMetrics(
        record.name, record.mode, [trial.trial_index for trial in record.completed_trials],
        normalized_errors(r, outputs), [rms for rms, _ in tip], [peak for _, peak in tip],
        [trial.trial_index for trial in record.trials if trial.aborted])


def experiment_metrics(experiment: RecordedExperiment,
                       arm: ArmSpec | None = None) -> list[ReferenceMetrics]:
    """:func:`reference_metrics` for every reference that has trials, in recording order."""
    joint_names = _joint_names(experiment)
    return [reference_metrics(record, joint_names, arm or ArmSpec())
            for record in experiment.references.values() if record.trials]


def _joint_names(experiment: RecordedExperiment) -> tuple[str, ...]:
    if experiment.joint_names is not None:
        return experiment.joint_names
    for record in experiment.references.values():
        if record.reference is not None:
            return record.reference.joint_names
    raise ValueError("the bag holds neither the learner configuration nor a reference")


def summary_dict(metrics: list[ReferenceMetrics]) -> dict[str, Any]:
    """The ``summary.json`` content: per reference its error lists and learner mode."""
    return {m.name: {key: value for key, value in asdict(m).items() if key != "name"}
            for m in metrics}


def _finished(fig: Figure, title: str | None = None) -> Figure:
    """Title and tight layout: the last touch every figure gets."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _final_trials(experiment: RecordedExperiment, metrics: list[ReferenceMetrics]):
    """(name, reference, final completed trial, its outputs) per reference with trials."""
    joint_names = _joint_names(experiment)
    records = [(m.name, experiment.references[m.name]) for m in metrics]
    return [(name, record.reference, record.completed_trials[-1],
             measured_outputs(record.completed_trials[-1], joint_names))
            for name, record in records if record.completed_trials]


def learning_curve_figure(metrics: list[ReferenceMetrics]):
    """Normalised error per completed trial, one line per reference, logarithmic axis."""
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    for m in metrics:
        ax.semilogy(np.arange(1, len(m.normalized_errors) + 1), m.normalized_errors, "o-",
                    label=f"{m.name} ({m.mode})")
    ax.set(xlabel="completed trial", ylabel=r"normalised error $\|r-y_j\| / \|r-y_1\|$",
           title="Learning curve")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return _finished(fig)


def joint_tracking_figure(experiment: RecordedExperiment, metrics: list[ReferenceMetrics]):
    """Final trial against the reference: one row per reference, one column per joint."""
    joint_names = _joint_names(experiment)
    finals = _final_trials(experiment, metrics)
    rows = max(len(finals), 1)
    fig = Figure(figsize=(4.2 * len(joint_names), 2.6 * rows))
    axes = fig.subplots(rows, len(joint_names), squeeze=False)
    for row, (name, reference, trial, y) in enumerate(finals):
        t = (np.arange(reference.num_samples) + 1) * reference.sample_time
        for col, joint in enumerate(joint_names):
            ax = axes[row][col]
            ax.plot(t, reference.positions[:, col], "k--", label="reference")
            ax.plot(t, y[:, col], label=f"trial {trial.trial_index + 1}")
            ax.set(title=f"{name}: {joint}", xlabel="time [s]", ylabel="angle [rad]")
            ax.legend(fontsize="small")
    return _finished(fig, "Joint tracking of the final trial")


def tip_path_figure(experiment: RecordedExperiment, metrics: list[ReferenceMetrics],
                    arm: ArmSpec):
    """Needle-tip path of the final trial and of the reference in the task plane [mm]."""
    finals = _final_trials(experiment, metrics)
    fig = Figure(figsize=(4.4 * max(len(finals), 1), 4.2))
    axes = fig.subplots(1, max(len(finals), 1), squeeze=False)
    for col, (name, reference, trial, y) in enumerate(finals):
        ax = axes[0][col]
        ref_tip = 1e3 * forward_kinematics(reference.positions, arm)
        tip = 1e3 * forward_kinematics(y, arm)
        ax.plot(ref_tip[:, 0], ref_tip[:, 1], "k--", label="reference")
        ax.plot(tip[:, 0], tip[:, 1], label=f"trial {trial.trial_index + 1}")
        ax.set(title=name, xlabel="x [mm]", ylabel="y [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize="small")
    return _finished(fig, "Needle-tip path in the task plane")


def tip_error_figure(experiment: RecordedExperiment, metrics: list[ReferenceMetrics],
                     arm: ArmSpec):
    """Needle-tip error of the final trial over time [mm], one line per reference."""
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    for name, reference, trial, y in _final_trials(experiment, metrics):
        t = (np.arange(reference.num_samples) + 1) * reference.sample_time
        ax.plot(t, tip_distance_mm(reference.positions, y, arm),
                label=f"{name}, trial {trial.trial_index + 1}")
    ax.set(xlabel="time [s]", ylabel="tip error [mm]", title="Needle-tip error of the final trial")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return _finished(fig)


def write_plots(experiment: RecordedExperiment, metrics: list[ReferenceMetrics],
                out_dir: Path, arm: ArmSpec | None = None) -> list[Path]:
    """Write the four PNG plots (see the module docstring); return their paths."""
    arm = arm or ArmSpec()
    figures = (learning_curve_figure(metrics), joint_tracking_figure(experiment, metrics),
               tip_path_figure(experiment, metrics, arm),
               tip_error_figure(experiment, metrics, arm))
    paths = [Path(out_dir) / name for name in PLOT_FILES]
    for fig, path in zip(figures, paths):
        fig.savefig(path, dpi=120)
    return paths


def report_markdown(metrics: list[ReferenceMetrics], source: str, rejected: list[str]) -> str:
    """The ``report.md`` text: per reference a table of every completed trial, then the plots."""
    lines = ["# AI-MOLE run report", "", f"Recomputed from the recorded trials in `{source}`.", ""]
    for m in metrics:
        lines += [f"## {m.name}", "", f"Learner mode: `{m.mode or 'unknown'}`.", ""]
        if m.normalized_errors:
            lines += [f"Final normalised error {m.normalized_errors[-1]:.4f}, tip error RMS "
                      f"{m.tip_rms_mm[-1]:.3f} mm, max {m.tip_max_mm[-1]:.3f} mm.", ""]
        lines += ["| trial | normalised error | tip RMS [mm] | tip max [mm] |",
                  "|---:|---:|---:|---:|"]
        for index, eps, rms, peak in zip(m.trial_indices, m.normalized_errors, m.tip_rms_mm,
                                         m.tip_max_mm):
            lines.append(f"| {index + 1} | {eps:.4f} | {rms:.3f} | {peak:.3f} |")
        if m.aborted_trials:
            lines += ["", "Aborted trials: " + ", ".join(str(i + 1) for i in m.aborted_trials)]
        lines.append("")
    if rejected:
        lines += ["## Rejected messages", ""] + [f"- {line}" for line in rejected] + [""]
    lines += ["## Plots", ""] + [f"![{name[:-4]}]({name})" for name in PLOT_FILES] + [""]
    return "\n".join(lines)


def write_report(experiment: RecordedExperiment, out_dir: str | os.PathLike[str],
                 source: str = "the bag",
                 arm: ArmSpec | None = None) -> dict[str, Any]:
    """Write ``summary.json``, ``report.md`` and the plots into ``out_dir``; return the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = experiment_metrics(experiment, arm)
    summary = summary_dict(metrics)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    write_plots(experiment, metrics, out_dir, arm)
    (out_dir / "report.md").write_text(
        report_markdown(metrics, source, experiment.rejected), encoding="utf-8")
    return summary


def write_run_report(bag_dir: str | os.PathLike[str],
                     run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Report of a recorded experiment: decode ``bag_dir``, write the files into ``run_dir``.

    Besides the report, ``run_dir/learned/<motion>.csv`` keeps each motion's learned input
    (:mod:`aimole_ros.learned`).

    Returns
    -------
    dict
        The ``summary.json`` content.

    Raises
    ------
    ValueError
        If the bag holds no experiment (no AI-MOLE topic, or trials without their reference).
    """
    from aimole_ros.learned import write_learned_inputs  # it builds on this module

    experiment = RecordedExperiment.from_bag(bag_dir)
    summary = write_report(experiment, run_dir, source=str(bag_dir))
    write_learned_inputs(experiment, run_dir)
    return summary
