"""``aimole replay BAG``: the learning table, plots, an offline re-run and playback, from a bag.

Without any node running, the bag alone gives:

- the learning table (printed with rich) and the run report files (:mod:`aimole_ros.report`)
  in ``--output`` (default: ``<bag>_replay`` next to the bag);
- ``--verify``: the learner re-run offline. A fresh :class:`aimole_core.AIMOLE` per reference,
  built from the recorded reference and learner configuration, observes the recorded trial
  results in order (skipping aborted ones and ones the learner node rejects, as it does), and
  each input it proposes is compared with the recorded ``InputTrajectory`` for that trial. It
  passes when every recorded input is reproduced within ``--tolerance`` (N m, max abs) and,
  for a feedback experiment, every recorded law and every trial's applied torques
  (:mod:`aimole_ros.feedback_verify`; the learner observes what was applied). Run it
  with the learner's BLAS threading (``OPENBLAS_NUM_THREADS``): see :data:`DEFAULT_TOLERANCE`;
- ``--publish``: every recorded message republished on its topic with its recorded QoS at the
  recorded pace (``--rate`` scales it), like ``ros2 bag play``; DDS discovery stays on the
  loopback interface unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise. The topics that
  move an arm (:data:`aimole_ros.topics.COMMAND_TOPICS`: the torque commands and the input
  trajectory) are left out, and the output says so, unless ``--include-commands`` is given.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from aimole_core import AIMOLE
from rosbags.highlevel import AnyReaderError

from aimole_ros import topics
from aimole_ros.bag import Bag, message_class, qos_from_rosbags
from aimole_ros.conversions import LearnerConfig
from aimole_ros.feedback_verify import feedback_problems
from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord

#: Default verification tolerance [N m]. The re-run is the same computation on the same data
#: and reproduces the recording bit for bit (measured deviation 0) when it runs with the
#: learner's BLAS threading (same machine, same ``OPENBLAS_NUM_THREADS``). With another
#: setting, rounding differences are amplified by the learning update (measured: 3e-7 N m
#: after one update, up to 1e2 N m after two), so no looser tolerance would be meaningful.
DEFAULT_TOLERANCE = 1e-9


@dataclass
class ReferenceVerification:
    """Outcome of re-running the learner on one reference."""

    name: str
    compared: int = 0
    max_deviation: float = 0.0
    problems: list[str] = field(default_factory=list)
    laws: int = 0  # compared inputs that carried a feedback law

    def passed(self, tolerance: float) -> bool:
        """True if every recorded input was compared and within ``tolerance``."""
        return not self.problems and self.compared > 0 and self.max_deviation <= tolerance


def learnable_trials(record: ReferenceRecord, until: int | None = None) -> list:
    """The recorded trials the learner node learned from, in order.

    It learns only from the trial it waits for (the next index), run to the end, with the
    reference's samples; an aborted trial ends the run, so these are trials ``0, 1, ...``.

    Parameters
    ----------
    record : ReferenceRecord
        What was recorded for the reference.
    until : int, optional
        Only trials with a smaller index.

    Returns
    -------
    list of TrialData
    """
    learned = []
    for trial in record.trials:
        if until is not None and trial.trial_index >= until:
            break
        if (trial.aborted or trial.trial_index != len(learned) or record.reference is None
                or trial.num_samples != record.reference.num_samples):
            continue
        learned.append(trial)
    return learned


def rebuild_learner(record: ReferenceRecord, config: LearnerConfig,
                    until: int | None = None) -> tuple[AIMOLE, dict[int, tuple[np.ndarray, str, Any]]]:
    """A fresh ``AIMOLE`` that observes the recorded trials as the learner node did.

    Parameters
    ----------
    record : ReferenceRecord
        What was recorded for the reference (its reference must be recorded).
    config : LearnerConfig
        The learner's recorded configuration.
    until : int, optional
        Observe only trials with a smaller index.

    Returns
    -------
    learner : aimole_core.AIMOLE
        After the last observed trial; ``learner.num_trials`` is the next trial's index.
    proposed : dict of int to (ndarray, str, FeedbackLaw or None)
        The input, mode and feedback law it proposes for each trial index, the next one
        included.
    """
    reference = record.reference
    learner = config.learner(reference.positions, reference.sample_time)
    proposed = {0: (learner.next_input(), learner.mode, learner.feedback_law)}
    for trial in learnable_trials(record, until):
        try:
            learner.observe(np.array(trial.inputs), np.array(trial.states))
        except ValueError:
            break  # the learner node rejects it too; what it recorded later is not its learning
        proposed[trial.trial_index + 1] = (learner.next_input(), learner.mode, learner.feedback_law)
    return learner, proposed


def verify_reference(record: ReferenceRecord, experiment: RecordedExperiment,
                     tolerance: float) -> ReferenceVerification:
    """Re-run ``AIMOLE`` on one reference's recorded trials; compare its inputs with the bag's."""
    result = ReferenceVerification(record.name)
    if record.reference is None or experiment.config is None:
        result.problems.append("reference or learner configuration not recorded")
        return result
    last_recorded = max((data.trial_index for data in record.inputs), default=0)
    # what it would propose after the last recorded input was not recorded: nothing to compare
    learner, proposed = rebuild_learner(record, experiment.config, until=last_recorded)
    limits = None if learner.input_limits is None else learner.input_limits[1]
    for recorded in record.inputs:
        if recorded.trial_index not in proposed:
            result.problems.append(f"trial {recorded.trial_index}: recorded input has no "
                                   "counterpart in the re-run")
            continue
        inputs, mode, law = proposed[recorded.trial_index]
        result.problems += [f"trial {recorded.trial_index}: {problem}" for problem in
                            feedback_problems(recorded, law, record.trials, limits, tolerance)]
        if recorded.mode != mode:
            result.problems.append(f"trial {recorded.trial_index}: mode {recorded.mode!r} "
                                   f"recorded, {mode!r} re-run")
        if recorded.inputs.shape != inputs.shape:
            result.problems.append(f"trial {recorded.trial_index}: shape {recorded.inputs.shape}"
                                   f" recorded, {inputs.shape} re-run")
            continue
        deviation = float(np.max(np.abs(recorded.inputs - inputs)))
        result.compared += 1
        result.laws += recorded.feedback is not None
        result.max_deviation = max(result.max_deviation, deviation)
        if deviation > tolerance:
            result.problems.append(f"trial {recorded.trial_index}: input differs by "
                                   f"{deviation:.3e} N m")
    if not record.inputs:
        result.problems.append("no input trajectory recorded")
    return result


def verify_experiment(experiment: RecordedExperiment,
                      tolerance: float = DEFAULT_TOLERANCE) -> list[ReferenceVerification]:
    """:func:`verify_reference` for every reference of the experiment, in recording order."""
    if not tolerance >= 0.0:
        raise ValueError(f"tolerance must be non-negative, got {tolerance}")
    return [verify_reference(record, experiment, tolerance)
            for record in experiment.references.values()]


def left_out_topics(bag: Bag, include_commands: bool) -> list[str]:
    """The bag's topics a playback leaves out: those that move an arm, unless included."""
    return [] if include_commands else [name for name in bag.topics if name in topics.COMMAND_TOPICS]


def publish_bag(bag: Bag, rate: float = 1.0, delay: float = 1.0,
                wait_for_subscribers: float = 0.0, include_commands: bool = False) -> int:
    """Republish the messages of ``bag`` at their recorded pace (``rate`` x); return the count.

    Parameters
    ----------
    bag
        The bag to play.
    rate
        Playback speed factor (2.0: twice as fast).
    delay
        Seconds to wait after creating the publishers, so subscribers can discover them.
    wait_for_subscribers
        If positive: first wait up to this many seconds until every topic has a subscriber
        (discovery is not instant, and a volatile message sent before it is lost).
    include_commands
        Also publish the topics that move an arm (:func:`left_out_topics`); without it, no
        publisher on them is even created.
    """
    if not rate > 0.0:
        raise ValueError(f"rate must be positive, got {rate}")
    # Network rule: DDS stays on this machine unless the user chose otherwise (a real rig).
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node("aimole_replay", context=context)
    try:
        publishers = {}
        left_out = set(left_out_topics(bag, include_commands))
        for name, info in bag.topics.items():
            if name in left_out:
                continue
            qos = qos_from_rosbags(info.offered_qos_profiles[0]) if info.offered_qos_profiles \
                else 10
            publishers[name] = node.create_publisher(message_class(info.msg_type), name, qos)
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.05)
        time.sleep(delay)
        count, start_wall, start_log = 0, None, None
        for raw in (bag.raw_messages(list(publishers)) if publishers else ()):
            if start_wall is None:
                start_wall, start_log = time.monotonic(), raw.log_time_ns
            due = start_wall + (raw.log_time_ns - start_log) * 1e-9 / rate
            pause = due - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            publishers[raw.topic].publish(raw.data)  # CDR bytes, published unchanged
            count += 1
        time.sleep(min(delay, 1.0))  # let reliable samples reach late readers before leaving
        return count
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def learning_table(experiment: RecordedExperiment, metrics):
    """A rich table with one row per completed trial (errors recomputed, learner's time)."""
    from rich.table import Table

    table = Table(title="AI-MOLE learning table (from the bag)")
    for column in ("reference", "trial", "eps", "tip rms (mm)", "tip max (mm)", "mode",
                   "learner (s)"):
        table.add_column(column, justify="left" if column in ("reference", "mode") else "right")
    for m in metrics:
        compute = {p.trial_index: p.compute_time
                   for p in experiment.references[m.name].progress}
        for index, eps, rms, peak in zip(m.trial_indices, m.normalized_errors, m.tip_rms_mm,
                                         m.tip_max_mm):
            seconds = compute.get(index)
            table.add_row(m.name, str(index + 1), f"{eps:.4f}", f"{rms:.3f}", f"{peak:.3f}",
                          m.mode, "" if seconds is None else f"{seconds:.2f}")
        for index in m.aborted_trials:
            table.add_row(m.name, str(index + 1), "[red]aborted", "", "", m.mode, "")
    return table


def run(arguments: argparse.Namespace) -> int:
    """Carry out ``aimole replay`` for parsed arguments; return the exit code."""
    from rich.console import Console

    from aimole_ros.report import experiment_metrics, write_report

    console = Console()
    bag_path = Path(arguments.bag)
    try:
        bag = Bag(bag_path)
    except (FileNotFoundError, ValueError, AnyReaderError) as error:
        console.print(f"[red]cannot open {bag_path}: {error}")
        return 2
    status = 0
    if not arguments.publish_only:
        try:
            experiment = RecordedExperiment.from_bag(bag)
            metrics = experiment_metrics(experiment)
        except ValueError as error:  # not an experiment bag, or trials without a reference
            console.print(f"[red]{error}")
            return 2
        for line in experiment.rejected:
            console.print(f"[yellow]rejected: {line}")
        console.print(learning_table(experiment, metrics))
        output = arguments.output or bag_path.resolve().parent / f"{bag_path.resolve().name}_replay"
        write_report(experiment, output, source=str(bag_path))
        console.print(f"report and plots: {output}")
        if arguments.verify:
            started = time.monotonic()
            results = verify_experiment(experiment, arguments.tolerance)
            for result in results:
                ok = result.passed(arguments.tolerance)
                laws = f" ({result.laws} with a feedback law)" if result.laws else ""
                console.print(
                    f"verify {result.name}: {'[green]PASS' if ok else '[red]FAIL'}[/] "
                    f"{result.compared} inputs compared{laws}, max deviation "
                    f"{result.max_deviation:.3e} N m (tolerance {arguments.tolerance:.1e})",
                    soft_wrap=True)
                for problem in result.problems:
                    console.print(f"  - {problem}")
                status = status or (0 if ok else 1)
            if not results:
                console.print("[red]verify: no reference in the bag")
                status = 1
            console.print(f"verification took {time.monotonic() - started:.1f} s")
    if arguments.publish or arguments.publish_only:
        left_out = left_out_topics(bag, arguments.include_commands)
        if left_out:
            console.print(f"not publishing {', '.join(left_out)}: they move an arm "
                          "(--include-commands publishes them too)", soft_wrap=True)
        count = publish_bag(bag, rate=arguments.rate, delay=arguments.delay,
                            wait_for_subscribers=arguments.wait_for_subscribers,
                            include_commands=arguments.include_commands)
        console.print(f"published {count} messages at {arguments.rate:g}x")
    return status


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``replay`` subcommand on an ``aimole`` argument parser (sets ``func``)."""
    parser = subparsers.add_parser(
        "replay", help="rebuild the learning table and plots from a bag; verify or republish it",
        description=__doc__.split("\n\n")[0] + " Everything comes from the bag alone.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("bag", help="bag directory (metadata.yaml and its .mcap files)")
    parser.add_argument("--output", type=Path, default=None,
                        help="folder for summary.json, report.md and the plots "
                             "(default: <bag>_replay next to the bag)")
    parser.add_argument("--verify", action="store_true",
                        help="re-run the learner offline and check every recorded input")
    parser.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                        help="largest accepted input deviation in --verify [N m]")
    parser.add_argument("--publish", action="store_true",
                        help="republish the recorded messages at their recorded pace")
    parser.add_argument("--publish-only", action="store_true",
                        help="only republish (no table, report or verification)")
    parser.add_argument("--include-commands", action="store_true",
                        help="with --publish: also publish the topics that move an arm "
                             f"({', '.join(topics.COMMAND_TOPICS)}); only with no arm, or "
                             "one that is meant to move")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--delay", type=float, default=1.0,
                        help="seconds between creating the publishers and the first message")
    parser.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="SECONDS",
                        help="before playing, wait up to this long for a subscriber on every "
                             "topic")
    parser.set_defaults(func=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m aimole_ros.replay BAG [...]`` (same as ``aimole replay``)."""
    from aimole_ros import cli

    return cli.main(["replay", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
