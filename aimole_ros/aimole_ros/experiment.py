"""``aimole experiment``: the whole learning experiment through ROS 2, in one command.

It starts the simulator, the learner, the trial manager and the recorder as separate processes
(as the launch file ``aimole.launch.py`` does on a robot controller, with the same parameter
file ``config/aimole.yaml``), shows the learner's progress live, stops every process it started
(also on Ctrl-C or a failure) and writes the run folder::

    <output>/bag/          rosbag2 bag of every topic (metadata.yaml, one .mcap per trial)
    <output>/summary.json  per reference: normalized_errors, tip_rms_mm, tip_max_mm, mode
    <output>/report.md     the learning table and plots
    <output>/*.png         learning curve, joint tracking, tip path, tip error
    <output>/logs/         one log file per process
    <output>/references/   the motion files learned (--reference), which the nodes read

The exit code is 0 when every trial ran, and non-zero when a node failed or a trial aborted.

DDS stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID``
of its own are set unless the user has set them (a real rig sets its own).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO, Sequence

import rclpy
from aimole_core import MODES
from aimole_msgs.msg import LearningProgress, TrialResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rich import box
from rich.console import Console
from rich.live import Live
from rich.table import Table
from scara_task import REFERENCE_NAMES

from aimole_ros import motion_files, topics
from aimole_ros.conversions import PHASE_CODES
from aimole_ros.node_main import raise_keyboard_interrupt

#: The processes of an experiment, in start order: (name, module run with ``python -m``).
NODES: tuple[tuple[str, str], ...] = (
    ("recorder", "aimole_ros.recorder_node"),
    ("scara_sim", "sim_scara.scara_sim_node"),
    ("learner", "aimole_ros.learner_node"),
    ("trial_manager", "aimole_ros.trial_manager_node"),
)
#: Stop order: the trial manager first (it commands zero torque), the recorder last but one so
#: that it still sees that command, the simulator last.
STOP_ORDER = ("trial_manager", "learner", "learned_input", "recorder", "scara_sim")

_PHASE_NAMES = {code: name for name, code in PHASE_CODES.items()}
# How long a process may take to exit after SIGINT before it gets SIGTERM, then SIGKILL [s].
_STOP_GRACE_S = 10.0
# How long to wait for the learner to be discovered before starting the trial manager [s].
_STARTUP_TIMEOUT_S = 30.0


def default_parameter_file() -> Path:
    """The package's ``config/aimole.yaml`` (installed share directory, else the source tree)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        installed = Path(get_package_share_directory("aimole_ros")) / "config" / "aimole.yaml"
        if installed.is_file():
            return installed
    except (ImportError, PackageNotFoundError, KeyError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / "config" / "aimole.yaml"


def experiment_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for the node processes: loopback DDS, an own domain, the packages on the path.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and ``ROS_DOMAIN_ID`` are only set when absent, so a
    user's (or a test session's) choice wins.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # Domains above 101 collide with Linux ephemeral ports; 60-99 keeps clear of 0 and of 42.
    env.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 40))
    roots = []
    for package in ("aimole_ros", "scara_task", "sim_scara", "aimole_core"):
        spec = importlib.util.find_spec(package)  # located, not imported: no simulator needed
        if spec is not None and spec.origin:
            roots.append(str(Path(spec.origin).resolve().parents[1]))
    existing = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = os.pathsep.join(roots + ([existing] if existing else []))
    env.setdefault("MPLBACKEND", "Agg")
    env["PYTHONUNBUFFERED"] = "1"  # logs reach the files as they happen
    return env


@dataclass
class ExperimentSettings:
    """What ``aimole experiment`` runs (see ``--help`` for each field)."""

    references: list[str]
    trials: int = 15
    duration: float = 0.0
    timing: str = "lockstep"
    seed: int = 0
    mode: str = ""
    feedback: bool = False
    output: Path = field(default_factory=lambda: Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    parameter_file: Path = field(default_factory=default_parameter_file)
    sample_time: float = 0.0  # 0: the parameter file's; else the motion files'
    nodes: tuple[tuple[str, str], ...] = NODES  # the processes to start, in order
    extra_parameters: dict[str, dict[str, str]] = field(default_factory=dict)  # per node

    def node_arguments(self, name: str, bag_dir: Path) -> list[str]:
        """``--ros-args`` of one node: the parameter file, then this run's overrides."""
        overrides: dict[str, str] = {}
        if name == "learner":
            overrides = {"seed": str(self.seed), "mode": self.mode or "''",
                         "trials_per_reference": str(self.trials),
                         "feedback": "true" if self.feedback else "false"}
        elif name == "trial_manager":
            overrides = {"trials_per_reference": str(self.trials), "duration": repr(float(self.duration)),
                         "timing": self.timing, "recorder_node": "recorder"}
            if self.references:
                overrides["references"] = json.dumps(self.references)  # YAML: paths quoted
        elif name == "recorder":
            overrides = {"bag_dir": str(bag_dir)}
        elif name == "scara_sim":
            overrides = {"mode": self.timing}
        if self.sample_time > 0.0 and name in ("trial_manager", "scara_sim"):
            overrides["sample_time"] = repr(float(self.sample_time))
        overrides.update(self.extra_parameters.get(name, {}))
        arguments = ["--ros-args", "--params-file", str(self.parameter_file)]
        for key, value in overrides.items():
            arguments += ["-p", f"{key}:={value}"]
        return arguments


class NodeProcesses:
    """The node processes of one experiment; stops them all, in order, whatever happens."""

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir = log_dir
        self._env = env
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, IO[bytes]] = {}

    def start(self, name: str, module: str, arguments: Sequence[str]) -> None:
        """Start ``python -m module arguments`` in its own session, logging to ``<name>.log``."""
        log = open(self.log_dir / f"{name}.log", "wb")
        self._logs[name] = log
        # A session of its own: Ctrl-C reaches us only, and we stop the nodes in order.
        self.processes[name] = subprocess.Popen([sys.executable, "-m", module, *arguments],
                                                env=self._env, stdout=log,
                                                stderr=subprocess.STDOUT, start_new_session=True)

    def failed(self, finished_ok: Sequence[str] = ()) -> tuple[str, int] | None:
        """(name, exit code) of a process that has exited, unless it is in ``finished_ok``
        with exit code 0; None while everything runs."""
        for name, process in self.processes.items():
            code = process.poll()
            if code is not None and not (name in finished_ok and code == 0):
                return name, code
        return None

    def stop(self, order: Sequence[str]) -> None:
        """SIGINT each process in ``order``, escalating to SIGTERM and SIGKILL if it lingers."""
        for name in order:
            process = self.processes.get(name)
            if process is None or process.poll() is not None:
                continue
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                process.send_signal(sig)
                try:
                    process.wait(timeout=_STOP_GRACE_S)
                    break
                except subprocess.TimeoutExpired:
                    continue
        for log in self._logs.values():
            log.close()

    def log_tail(self, name: str, lines: int = 15) -> str:
        """The last lines of a process's log."""
        path = self.log_dir / f"{name}.log"
        text = path.read_text(errors="replace") if path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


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
    """Run the experiment; return the process exit code (0 when every trial ran).

    Parameters
    ----------
    settings : ExperimentSettings
    console : rich.console.Console, optional
        Where the live table goes (default: standard output).
    """
    console = console or Console()
    run_dir = settings.output
    bag_dir = run_dir / "bag"
    log_dir = run_dir / "logs"
    if bag_dir.exists():
        raise ValueError(f"{bag_dir} exists already: choose a new --output folder")
    log_dir.mkdir(parents=True, exist_ok=True)
    settings.references = motion_files.keep_motion_files(settings.references, run_dir)
    env = experiment_environment()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]  # our own progress node joins the same domain
    started = time.monotonic()
    nodes = NodeProcesses(log_dir, env)
    progress = ProgressTable()
    context = rclpy.Context()
    # Our own handlers: Ctrl-C and SIGTERM must reach the cleanup below, which stops the nodes
    # (they run in their own sessions, so nobody else would).
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    previous_sigterm = signal.signal(signal.SIGTERM, raise_keyboard_interrupt)
    watcher = rclpy.create_node("aimole_experiment", context=context)
    progress_sub = watcher.create_subscription(LearningProgress, topics.PROGRESS,
                                               progress.rows.append, topics.PROGRESS_QOS)
    watcher.create_subscription(TrialResult, topics.TRIAL_RESULT, progress.on_result, topics.RESULT_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(watcher)
    failure: tuple[str, int] | None = None
    try:
        for name, module in settings.nodes:
            if name == "trial_manager":
                # Volatile progress messages sent before our subscription matched would be lost:
                # let discovery pair us with the learner before the first trial can start.
                deadline = time.monotonic() + _STARTUP_TIMEOUT_S
                while progress_sub.get_publisher_count() == 0 and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.1)
            nodes.start(name, module, settings.node_arguments(name, bag_dir))
        # A terminal gets a live table; a log file or pipe one line per trial as it happens.
        live = Live(progress.render(), console=console, refresh_per_second=4) if console.is_terminal else None
        with live or contextlib.nullcontext():
            shown = 0
            while True:
                executor.spin_once(timeout_sec=0.1)
                shown = progress.show_new(shown, live, console)
                failure = nodes.failed(finished_ok=("trial_manager",))
                if failure is not None or nodes.processes["trial_manager"].poll() == 0:
                    break
            executor.spin_once(timeout_sec=0.5)  # the last progress message
            progress.show_new(shown, live, console)
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: stopping the nodes")
        failure = ("the experiment (interrupted)", 130)
    finally:
        nodes.stop(STOP_ORDER)
        executor.shutdown()
        watcher.destroy_node()
        rclpy.try_shutdown(context=context)
        signal.signal(signal.SIGTERM, previous_sigterm)
    wall_time = time.monotonic() - started
    console.print()
    if not console.is_terminal:
        console.print(progress.render())  # the whole table once, for logs
    for msg in progress.aborts:
        console.print(f"[red]{msg.reference_name} trial {msg.trial_index + 1} aborted:[/red] {msg.abort_reason}",
                      soft_wrap=True)
    if failure is not None:
        name, code = failure
        console.print(f"[red]{name} failed (exit code {code}) after {wall_time:.1f} s")
        if name in nodes.processes:
            console.print(nodes.log_tail(name), markup=False, highlight=False, soft_wrap=True)
    if bag_dir.exists():
        from aimole_ros.report import write_run_report  # matplotlib: loaded only when needed

        try:
            write_run_report(bag_dir, run_dir)
        except (ValueError, OSError) as error:
            console.print(f"[red]could not write the report: {error}")
            failure = failure or ("report", 1)
    console.print(f"run folder: {run_dir.resolve()}  (wall time {time.monotonic() - started:.1f} s)")
    return 0 if failure is None else (failure[1] if failure[1] > 0 else 1)  # killed: -signal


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
    if arguments.params_file is not None and not arguments.params_file.is_file():
        raise SystemExit(f"aimole experiment: no parameter file {arguments.params_file}")
    missing = [str(path) for path in arguments.reference if not path.is_file()]
    if missing:
        raise SystemExit(f"aimole experiment: no motion file {', '.join(missing)}")
    entries = list(arguments.references) + [str(path.resolve()) for path in arguments.reference]
    settings = ExperimentSettings(entries, arguments.trials, arguments.duration,
                                  arguments.timing, arguments.seed, arguments.mode or "")
    settings.feedback = arguments.feedback
    settings.output = arguments.output or settings.output
    settings.parameter_file = (arguments.params_file or settings.parameter_file).resolve()
    try:  # the trial manager's own checks, before any node starts or a folder is made
        if arguments.resume is not None:
            return _resume(settings, arguments)
        if arguments.reference:
            settings.sample_time = motion_files.file_sample_time(arguments.reference,
                                                                 settings.parameter_file)
        if entries:
            motion_files.check_motions(entries, settings.parameter_file, arguments.duration,
                                       settings.sample_time)
    except ValueError as error:
        raise SystemExit(f"aimole experiment: {error}") from None
    try:
        return run_experiment(settings)
    except ValueError as error:  # e.g. the run folder holds a bag already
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
