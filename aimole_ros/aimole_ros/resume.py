"""``aimole experiment --resume RUN``: continue learning from a run folder's recorded trials.

For every motion of the run (those in its bag, then the run's motion files not started yet)
the learner learned from its completed trials ``0 .. k-1`` (:func:`aimole_ros.replay.
learnable_trials`); a motion with fewer than the trial budget is unfinished. The resumed
experiment runs each unfinished motion from trial ``k`` on: the trial manager starts there
(parameter ``first_trials``), and the learner, given the run's bags (parameter
``resume_bags``), rebuilds its ``AIMOLE`` from the recorded trials exactly as
``aimole replay --verify`` does (:func:`aimole_ros.replay.rebuild_learner`), so its first input
is the one it would have sent after the last recorded trial. The learner's recorded mode and
seed are kept. The resumed run is recorded in a run folder of its own, whose file
:data:`aimole_ros.rig.RESUMED_FROM` names the run folder it continues; resuming it reads the
whole chain of run folders, oldest first (:func:`run_parts`,
:meth:`~aimole_ros.recorded_experiment.RecordedExperiment.from_bags`), so a run interrupted any
number of times continues from all its recorded trials.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scara_task import REFERENCE_NAMES

from aimole_ros.conversions import LearnerConfig, Reference
from aimole_ros.motion_files import REFERENCES_DIR, check_motions
from aimole_ros.recorded_experiment import RecordedExperiment
from aimole_ros.replay import learnable_trials, rebuild_learner
from aimole_ros.rig import RESUMED_FROM


def run_parts(run_dir: str | os.PathLike[str]) -> list[Path]:
    """The run folders of an experiment recorded in parts, oldest first.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The latest part; each part's :data:`RESUMED_FROM` file names the part before it.

    Returns
    -------
    list of pathlib.Path
        Absolute paths, the first part first, ``run_dir`` last.

    Raises
    ------
    ValueError
        If a part names a folder without a recorded bag, or the chain loops.
    """
    parts = [Path(run_dir).resolve()]
    while (link := parts[-1] / RESUMED_FROM).is_file():
        earlier = Path(link.read_text(encoding="utf-8").strip())
        if not (earlier / "bag" / "metadata.yaml").is_file():
            raise ValueError(f"{parts[-1]} continues {earlier} ({link}), which holds no "
                             "recorded bag")
        if earlier in parts:
            raise ValueError(f"{link} closes a loop of resumed runs at {earlier}")
        parts.append(earlier)
    return parts[::-1]


@dataclass
class ResumePlan:
    """What a resumed experiment runs.

    Attributes
    ----------
    run_dir : pathlib.Path
        The run folder resumed (absolute).
    bags : list of pathlib.Path
        The recorded bags the learner rebuilds from: those of :func:`run_parts`, oldest first.
    config : LearnerConfig
        The learner's recorded configuration.
    entries : list of str
        The unfinished motions (built-in names, motion file paths), in order.
    first_trials : list of int
        The trial each of them continues from.
    duration : float
        Trial length of the built-in motions [s] (0 if there is none).
    sample_time : float
        Sample time of the motions [s].
    finished : list of str
        Motions that already ran their budget.
    """

    run_dir: Path
    bags: list[Path]
    config: LearnerConfig
    entries: list[str] = field(default_factory=list)
    first_trials: list[int] = field(default_factory=list)
    duration: float = 0.0
    sample_time: float = 0.0
    finished: list[str] = field(default_factory=list)


def resume_plan(run_dir: str | os.PathLike[str], trials: int,
                parameter_file: str | os.PathLike[str]) -> ResumePlan:
    """The unfinished motions of a run folder and where each continues.

    Parameters
    ----------
    run_dir : str or os.PathLike
        A run folder of ``aimole experiment``.
    trials : int
        Trial budget per motion, probes included.
    parameter_file : str or os.PathLike
        The node parameter file the resumed run starts with.

    Returns
    -------
    ResumePlan

    Raises
    ------
    ValueError
        If the run folder has no readable experiment bag, or a motion cannot be rebuilt as it
        was recorded.
    """
    run_dir = Path(run_dir)
    if not (run_dir / "bag" / "metadata.yaml").is_file():
        raise ValueError(f"{run_dir} holds no recorded bag ({run_dir / 'bag'}/metadata.yaml)")
    bags = [part / "bag" for part in run_parts(run_dir)]
    experiment = RecordedExperiment.from_bags(bags)
    if experiment.config is None:
        raise ValueError(f"{run_dir / 'bag'} holds no learner configuration: cannot rebuild the "
                         "learner")
    plan = ResumePlan(run_dir.resolve(), bags, experiment.config)
    recorded: dict[str, Reference] = {}
    for name, record in experiment.references.items():
        if record.reference is None:
            raise ValueError(f"{run_dir / 'bag'} holds trials of {name!r} but not its reference")
        if record.trials and record.trials[0].trial_index > 0:
            raise ValueError(f"{name!r} is recorded from trial {record.trials[0].trial_index + 1}"
                             f" on only: the run folder with its first trials is not among "
                             f"{[str(bag.parent) for bag in bags]} (each resumed run names the "
                             f"one it continues in its file {RESUMED_FROM!r})")
        done = len(learnable_trials(record))
        if done >= trials:
            plan.finished.append(name)
            continue
        recorded[name] = record.reference
        plan.entries.append(_entry(run_dir, name))
        plan.first_trials.append(done)
    started = set(experiment.references)
    for path in sorted((run_dir / REFERENCES_DIR).glob("*.csv")):
        if path.stem not in started:
            plan.entries.append(str(path.resolve()))
            plan.first_trials.append(0)
    if not plan.entries:
        return plan
    durations = {ref.num_samples * ref.sample_time for name, ref in recorded.items()
                 if name in REFERENCE_NAMES}
    times = {ref.sample_time for ref in recorded.values()}
    if len(durations) > 1 or len(times) > 1:
        raise ValueError("the recorded motions differ in length or sample time, which one run "
                         "cannot have")
    plan.duration = durations.pop() if durations else 0.0
    plan.sample_time = times.pop() if times else 0.0
    for reference in check_motions(plan.entries, parameter_file, plan.duration, plan.sample_time):
        original = recorded.get(reference.name)
        if original is not None and not (
                reference.sample_time == original.sample_time
                and np.array_equal(reference.positions, original.positions)):
            raise ValueError(f"the motion {reference.name!r} differs from the one recorded in "
                             f"{run_dir / 'bag'}")
    return plan


def _entry(run_dir: Path, name: str) -> str:
    """The ``references`` entry of a recorded motion: its kept file, or its built-in name."""
    path = run_dir / REFERENCES_DIR / f"{name}.csv"
    if path.is_file():
        return str(path.resolve())
    if name in REFERENCE_NAMES:
        return name
    raise ValueError(f"the motion {name!r} is neither in {path.parent} nor built in")


def resumed_learner(experiment: RecordedExperiment, config: LearnerConfig, reference: Reference):
    """The learner of a recorded motion after its recorded trials, and its next input.

    Parameters
    ----------
    experiment : RecordedExperiment
        The recorded run.
    config : LearnerConfig
        The learner's configuration now; it must be the recorded one.
    reference : Reference
        The motion to continue (the recorded reference, same name).

    Returns
    -------
    tuple of (aimole_core.AIMOLE, int, ndarray) or None
        The learner, the next trial's index and its input; None if the motion was not recorded.

    Raises
    ------
    ValueError
        If the configuration or the reference differs from the recorded one.
    """
    record = experiment.references.get(reference.name)
    if record is None or record.reference is None:
        return None
    if config != experiment.config:
        raise ValueError(f"learner configuration {config} differs from the recorded "
                         f"{experiment.config}")
    if not (record.reference.sample_time == reference.sample_time
            and np.array_equal(record.reference.positions, reference.positions)):
        raise ValueError(f"{reference.name!r} differs from the recorded reference")
    learner, proposed = rebuild_learner(record, config)
    return learner, learner.num_trials, proposed[learner.num_trials][0]


def resume_settings(settings, run_dir: str | os.PathLike[str]) -> ResumePlan:
    """Turn experiment settings into those of the resumed run of ``run_dir``.

    Parameters
    ----------
    settings : aimole_ros.experiment.ExperimentSettings
        Settings with the trial budget and the parameter file; its motions, length, sample
        time, learner mode and seed, and the nodes' resume parameters are set here (the trial
        manager runs the motions itself, ``serve`` off).
    run_dir : str or os.PathLike
        The run folder to continue.

    Returns
    -------
    ResumePlan
        The plan the settings now follow (no entries: nothing left to learn).
    """
    plan = resume_plan(run_dir, settings.trials, settings.parameter_file)
    settings.references = list(plan.entries)
    settings.duration, settings.sample_time = plan.duration, plan.sample_time
    settings.mode, settings.seed = plan.config.mode or "", plan.config.seed
    settings.serve = False  # the trial manager runs the motions from their first trials itself
    settings.resumed_from = plan.run_dir
    settings.extra_parameters = {
        "learner": {"resume_bags": json.dumps([str(bag) for bag in plan.bags])},  # YAML flow
        "trial_manager": {"first_trials": "[" + ",".join(map(str, plan.first_trials)) + "]"}}
    return plan
