"""``aimole experiment``: the whole learning experiment through ROS 2, in one command.

It is ``aimole serve`` plus a client: it starts the rig (:mod:`aimole_ros.rig`: recorder,
simulator, learner, trial manager), sends one ``LearnMotion`` goal per motion to
``/aimole/learn_motion``, shows the learner's progress live, stops every process it started
(also on Ctrl-C or a failure) and writes the run folder::

    <output>/bag/          rosbag2 bag of every topic (metadata.yaml, one .mcap per trial)
    <output>/summary.json  per reference: normalized_errors, tip_rms_mm, tip_max_mm, mode
    <output>/report.md     the learning table and plots
    <output>/*.png         learning curve, joint tracking, tip path, tip error
    <output>/logs/         one log file per process
    <output>/references/   the motion files learned (--reference), which the nodes read

The exit code is 0 when every goal succeeded, 130 after Ctrl-C, and non-zero when a node failed
or a goal was aborted (a trial aborted for safety: the remaining motions are not started).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from pathlib import Path

from aimole_core import MODES
from aimole_msgs.action import LearnMotion
from aimole_msgs.msg import LearningProgress, TrialResult
from rich import box
from rich.console import Console
from rich.live import Live
from rich.table import Table
from scara_task import REFERENCE_NAMES

from aimole_ros import motion_files, topics
from aimole_ros.conversions import PHASE_CODES, Reference, reference_to_msg
from aimole_ros.domain import OtherExperiment
from aimole_ros.rig import (STARTUP_TIMEOUT_S, ExperimentSettings, NodeFailed,  # noqa: F401
                            NodeProcesses, Rig, experiment_environment, write_report_into)
from aimole_ros.serve import EXIT_INTERRUPTED, EXIT_OTHER_EXPERIMENT

_PHASE_NAMES = {code: name for name, code in PHASE_CODES.items()}
# How long to wait for the watchdog's record of a trial cut by the trial manager's death [s].
_WATCHDOG_WAIT_S = 10.0


class ProgressTable:
    """Live table of the learner's progress, one row per trial."""

    def __init__(self) -> None:
        self.rows: list[LearningProgress] = []
        self.aborts: list[TrialResult] = []
        self._printed = 0  # rows printed as lines (when not on a terminal)

    def on_result(self, msg: TrialResult) -> None:
        if msg.aborted:
            self.aborts.append(msg)

    def show_new(self, shown: int, live: Live | None, console: Console) -> int:
        """Show what arrived after the first ``shown`` entries; return the new count."""
        count = len(self.rows) + len(self.aborts)
        if count != shown and live is not None:
            live.update(self.render())
        elif count != shown:  # aborts are printed in full when the experiment ends
            for row in self.rows[self._printed:]:
                name, trial, eps, rms, peak, seconds, phase = _cells(row)
                console.print(f"{name} trial {trial}: eps {eps}, tip RMS {rms} mm, max {peak} mm, "
                              f"learner {seconds} s ({phase})", soft_wrap=True, highlight=False)
            self._printed = len(self.rows)
        return count

    def render(self) -> Table:
        table = Table(title="AI-MOLE: eps normalised error, tip error (mm), learner (s)", box=box.SIMPLE_HEAD)
        for column in ("reference", "trial", "eps", "tip RMS", "tip max", "learner", "phase"):
            table.add_column(column, justify="left" if column == "reference" else "right", no_wrap=True)
        for row in self.rows:
            table.add_row(*_cells(row))
        for msg in self.aborts:
            table.add_row(msg.reference_name, str(msg.trial_index + 1), "[red]ABORTED", "", "", "", "aborted")
        return table


def _cells(row: LearningProgress) -> tuple[str, ...]:
    return (row.reference_name, str(row.trial_index + 1), f"{row.normalized_error:.4f}",
            f"{row.tip_rms_mm:.3f}", f"{row.tip_max_mm:.3f}", f"{row.compute_time:.2f}",
            _PHASE_NAMES.get(row.phase, "?"))


def run_experiment(settings: ExperimentSettings, console: Console | None = None) -> int:
    """Run the experiment; return the process exit code (0 when every goal succeeded, or without
    ``settings.serve`` when the trial manager ran every trial).

    Parameters
    ----------
    settings : ExperimentSettings
    console : rich.console.Console, optional
        Where the live table goes (default: standard output).
    """
    console = console or Console()
    # checked as the trial manager checks them, before anything starts
    motions = motion_files.check_motions(settings.references, settings.parameter_file,
                                         settings.duration, settings.sample_time)
    started = time.monotonic()
    rig = Rig(settings)
    # the run folder keeps the motion files; a trial manager running them reads these copies
    settings.references = motion_files.keep_motion_files(settings.references, settings.output)
    progress = ProgressTable()
    progress_sub = rig.node.create_subscription(LearningProgress, topics.PROGRESS,
                                                progress.rows.append, topics.PROGRESS_QOS)
    rig.node.create_subscription(TrialResult, topics.TRIAL_RESULT, progress.on_result, topics.RESULT_QOS)
    failure: tuple[str, int] | None = None
    refused: list[str] = []
    try:
        # Volatile progress messages sent before our subscription matched would be lost: let
        # discovery pair us with the learner before the first trial can start.
        rig.start(before_manager=lambda: rig.spin_until(
            lambda: progress_sub.get_publisher_count() > 0, STARTUP_TIMEOUT_S))
        # A terminal gets a live table; a log file or pipe one line per trial as it happens.
        live = Live(progress.render(), console=console, refresh_per_second=4) if console.is_terminal else None
        with live or contextlib.nullcontext():
            shown = 0

            def show() -> bool:
                nonlocal shown
                shown = progress.show_new(shown, live, console)
                return False

            if not settings.serve:  # the trial manager runs the motions and exits
                rig.spin_until(lambda: show() or rig.nodes.processes["trial_manager"].poll() == 0,
                               float("inf"), finished_ok=("trial_manager",))
                # the learner's report on the last trial may trail a little
                rig.spin_until(lambda: show() or len(progress.rows) >= len(motions) * settings.trials,
                               1.0, finished_ok=("trial_manager",))
            for motion in motions if settings.serve else ():
                before = len(progress.rows)
                result = _learn(rig, motion, settings, show)
                # the learner's report on the last trial may trail the result a little
                rig.spin_until(lambda: show() or len(progress.rows) - before >= len(
                    result.normalized_errors), 5.0)
                show()
                if not result.success:
                    refused.append(f"{motion.name}: {result.message}")
                    failure = (f"the goal for {motion.name} failed", 1)
                    break
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: stopping the nodes")
        failure = ("the experiment was interrupted", EXIT_INTERRUPTED)
    except OtherExperiment as error:
        console.print(f"[red]{error}: not starting", soft_wrap=True, highlight=False)
        failure = ("the experiment (another one in this domain)", EXIT_OTHER_EXPERIMENT)
    except NodeFailed as error:
        failure = (str(error), 1)
        if rig.nodes.processes["trial_manager"].returncode not in (None, 0, 1):
            # a dead streamer: the watchdog's zero comes within its lease, its record one more later
            deadline = time.monotonic() + _WATCHDOG_WAIT_S
            while not progress.aborts and not rig.interrupted and time.monotonic() < deadline:
                rig.executor.spin_once(timeout_sec=0.1)
    finally:
        rig.stop()
    if rig.interrupted and failure is None:  # arrived while the nodes were being stopped
        failure = ("the experiment was interrupted", EXIT_INTERRUPTED)
    console.print()
    if not console.is_terminal:
        console.print(progress.render())  # the whole table once, for logs
    for msg in progress.aborts:
        console.print(f"[red]{msg.reference_name} trial {msg.trial_index + 1} aborted:[/red] {msg.abort_reason}",
                      soft_wrap=True)
    for line in refused:
        console.print(f"[red]{line}", soft_wrap=True, highlight=False)
    if failure is not None:
        console.print(f"[red]{failure[0]} after {time.monotonic() - started:.1f} s", highlight=False)
        for name, process in rig.nodes.processes.items():
            if process.returncode not in (0, None) and failure[1] != EXIT_INTERRUPTED:
                console.print(f"{name} (exit code {process.returncode}):", highlight=False)
                console.print(rig.nodes.log_tail(name), markup=False, highlight=False, soft_wrap=True)
    if not write_report_into(rig.bag_dir, settings.output, console):
        failure = failure or ("the report failed", 1)
    console.print(f"run folder: {settings.output.resolve()}  (wall time {time.monotonic() - started:.1f} s)")
    return 0 if failure is None else failure[1]


def _learn(rig: Rig, motion: Reference, settings: ExperimentSettings, show) -> LearnMotion.Result:
    """Send the goal for one motion and wait for its result, showing progress meanwhile."""
    goal = LearnMotion.Goal(motion_name=motion.name, reference=reference_to_msg(motion),
                            trial_budget=settings.trials, target_tip_rms=settings.target_tip_rms)
    sent = rig.action.send_goal_async(goal)
    if not rig.spin_until(sent.done, STARTUP_TIMEOUT_S) or not sent.result().accepted:
        raise NodeFailed(f"the trial manager did not accept the goal for {motion.name}")
    answer = sent.result().get_result_async()
    rig.spin_until(lambda: show() or answer.done(), float("inf"))
    return answer.result().result


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``experiment`` subcommand on an ``aimole`` argument parser."""
    parser = subparsers.add_parser(
        "experiment", help="run the learning experiment through ROS 2 and write a run folder",
        description=__doc__.split("\n\n")[1], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--references", nargs="+", default=[], metavar="NAME",
                        choices=REFERENCE_NAMES,
                        help=f"built-in reference motions to learn, from "
                             f"{', '.join(REFERENCE_NAMES)} (default: all, unless --reference)")
    parser.add_argument("--reference", nargs="+", default=[], type=Path, metavar="FILE",
                        help="motion files to learn (CSV with a header): joint space t,"
                             "joint1,joint2 (s, rad) or needle-tip path t,x,y (s, m, base "
                             "frame); each named after its file, checked before anything starts")
    parser.add_argument("--trials", type=int, default=15, help="trials per reference, probes included")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="trial length in seconds (0: each motion's own length)")
    parser.add_argument("--sample-time", type=float, default=0.0, metavar="S",
                        help="sample time of the built-in motions, the trial manager and the "
                             "simulator in seconds, e.g. 0.001 for a 1 kHz controller (0: the "
                             "parameter file's; motion files bring their own)")
    parser.add_argument("--mode", choices=MODES, default=None,
                        help="learner mode (default: the library's best-measured one)")
    parser.add_argument("--timing", choices=("lockstep", "realtime"), default="lockstep",
                        help="lockstep (simulator steps on each command: deterministic, fast) or "
                             "realtime (sample-rate streaming, as on hardware)")
    parser.add_argument("--seed", type=int, default=0, help="learner seed")
    parser.add_argument("--feedback", action="store_true",
                        help="learned feedforward plus the autonomous time-varying LQR feedback: "
                             "the learner designs a law with every learning trial's input, the "
                             "trial manager applies it from each joint state, within the torque "
                             "limits")
    parser.add_argument("--target-tip-rms", type=float, default=0.0, metavar="M",
                        help="stop learning a motion once a trial's tip RMS error is at most M "
                             "metres (0: run every trial)")
    parser.add_argument("--output", type=Path, default=None,
                        help="run folder (default: runs/<timestamp>)")
    parser.add_argument("--params-file", type=Path, default=None,
                        help="node parameter file (default: the package's config/aimole.yaml), "
                             "e.g. with the safety limits of another arm")
    parser.add_argument("--resume", type=Path, default=None, metavar="RUN",
                        help="continue learning every unfinished motion of the run folder RUN "
                             "from its recorded trials (up to --trials each), with its learner "
                             "mode and seed; recorded in a new run folder")
    parser.set_defaults(func=_run_from_arguments)
    return parser


def _run_from_arguments(arguments: argparse.Namespace) -> int:
    # checked before anything starts: a bad value must not start four nodes or leave a folder
    if arguments.trials < 1:
        raise SystemExit("aimole experiment: --trials must be at least 1")
    if not (math.isfinite(arguments.duration) and arguments.duration >= 0.0):
        raise SystemExit(f"aimole experiment: --duration must be a finite number of seconds >= 0 "
                         f"(0: each motion's own length), got {arguments.duration}")
    if not (math.isfinite(arguments.target_tip_rms) and arguments.target_tip_rms >= 0.0):
        raise SystemExit(f"aimole experiment: --target-tip-rms must be a finite number of metres "
                         f">= 0, got {arguments.target_tip_rms}")
    if not (math.isfinite(arguments.sample_time) and 0.0 <= arguments.sample_time <= 1.0):
        raise SystemExit(f"aimole experiment: --sample-time must be a number of seconds in "
                         f"(0, 1] (0: the parameter file's), got {arguments.sample_time}")
    if arguments.params_file is not None and not arguments.params_file.is_file():
        raise SystemExit(f"aimole experiment: no parameter file {arguments.params_file}")
    missing = [str(path) for path in arguments.reference if not path.is_file()]
    if missing:
        raise SystemExit(f"aimole experiment: no motion file {', '.join(missing)}")
    entries = list(arguments.references) + [str(path.resolve()) for path in arguments.reference]
    settings = ExperimentSettings(entries, arguments.trials, arguments.duration,
                                  arguments.timing, arguments.seed, arguments.mode or "")
    settings.feedback = arguments.feedback
    settings.target_tip_rms = arguments.target_tip_rms
    settings.output = arguments.output or settings.output
    settings.parameter_file = (arguments.params_file or settings.parameter_file).resolve()
    try:  # run_experiment checks the motions as the trial manager does, before any node starts
        if arguments.resume is not None:
            return _resume(settings, arguments)
        settings.sample_time = arguments.sample_time
        if arguments.reference:
            step = motion_files.file_sample_time(arguments.reference, settings.parameter_file)
            if arguments.sample_time > 0.0 and abs(step - arguments.sample_time) > 1e-12:
                raise ValueError(f"the motion files are sampled at {step:g} s, not at "
                                 f"--sample-time {arguments.sample_time:g} s")
            settings.sample_time = step
        return run_experiment(settings)
    except ValueError as error:  # a motion refused, the run folder holds a bag already, ...
        raise SystemExit(f"aimole experiment: {error}") from None


def _resume(settings: ExperimentSettings, arguments: argparse.Namespace) -> int:
    """``--resume``: the run's unfinished motions, continued (see :mod:`aimole_ros.resume`)."""
    from aimole_ros.resume import resume_settings

    if settings.references:
        raise ValueError("--resume continues the run's own motions: give no --references or "
                         "--reference with it")
    plan = resume_settings(settings, arguments.resume)
    console = Console()
    if plan.finished:
        console.print(f"already done ({settings.trials} trials): {', '.join(plan.finished)}")
    if not plan.entries:
        console.print("nothing to resume")
        return 0
    console.print("resuming " + ", ".join(
        f"{Path(entry).stem} at trial {first + 1}"
        for entry, first in zip(plan.entries, plan.first_trials)), soft_wrap=True)
    return run_experiment(settings)
