"""A run of the rig: its node processes, their settings and environment, and their teardown.

``aimole serve`` and ``aimole experiment`` both run one: the recorder, the simulator (unless a
real arm is driven), the learner and the trial manager as separate processes (as the launch
file ``aimole.launch.py`` does on a robot controller, with the same parameter file
``config/aimole.yaml``), each logging to ``<run folder>/logs/<name>.log``, and a client node in
a context of our own that brings the trial manager through its lifecycle and talks to its
action ``/aimole/learn_motion``.

DDS stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID``
of its own are set unless the user has set them (a real rig sets its own).
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO, Callable, Sequence

import rclpy
from aimole_msgs.action import LearnMotion
from lifecycle_msgs.msg import Transition
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rich.console import Console

from aimole_ros.topics import LEARN_MOTION
from aimole_ros.domain import refuse_if_other_experiment
from aimole_ros.lifecycle_client import LifecycleClient, LifecycleError
from aimole_ros.node_main import StopRequest

#: The processes of a rig, in start order: (name, module run with ``python -m``).
NODES: tuple[tuple[str, str], ...] = (
    ("recorder", "aimole_ros.recorder_node"),
    ("scara_sim", "sim_scara.scara_sim_node"),
    ("learner", "aimole_ros.learner_node"),
    ("watchdog", "aimole_ros.watchdog_node"),
    ("trial_manager", "aimole_ros.trial_manager_node"),
)
#: Stop order: the trial manager first (it commands zero torque), then the watchdog (which
#: commands it if the trial manager could not), the recorder last but one so that it still sees
#: those commands, the simulator last.
STOP_ORDER = ("trial_manager", "watchdog", "learner", "learned_input", "recorder", "scara_sim")
#: How long the nodes may take to appear (discovery, imports on a loaded machine) [s].
STARTUP_TIMEOUT_S = 60.0


# How long a process may take to exit after SIGINT before it gets SIGTERM, then SIGKILL [s].
_STOP_GRACE_S = 10.0
#: File of a resumed run's folder: the absolute path of the run folder it continues, one line.
RESUMED_FROM = "resumed_from"
# How long to look for another experiment's nodes before starting ours [s].
_DISCOVERY_S = 3.0
# How long nodes seen then may take to leave the graph (a killed one stays for DDS's lease) [s].
_GHOST_S = 25.0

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
    # Domains above 101 collide with Linux ephemeral ports; 60-99 keeps clear of 0 and of the
    # tests' 1-41. Two experiments that meet anyway: the second refuses to start (domain.py).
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
    """What ``aimole experiment``, ``aimole serve`` and ``aimole execute`` run (see their
    ``--help`` for each field).

    ``trials`` is the learner's trial limit per motion (0: none, the goals' budgets decide).
    With ``serve`` the trial manager serves ``LearnMotion`` goals; without, it runs
    ``references`` itself (from ``first_trials`` in ``extra_parameters``, a resumed run) and
    exits when they are done.
    """

    references: list[str]
    trials: int = 15
    duration: float = 0.0
    timing: str = "lockstep"
    seed: int = 0
    mode: str = ""
    target_tip_rms: float = 0.0
    feedback: bool = False
    output: Path = field(default_factory=lambda: Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    parameter_file: Path = field(default_factory=default_parameter_file)
    sample_time: float = 0.0  # 0: the parameter file's; else the motion files'
    serve: bool = True
    nodes: tuple[tuple[str, str], ...] = NODES  # the processes to start, in order
    extra_parameters: dict[str, dict[str, str]] = field(default_factory=dict)  # per node
    resumed_from: Path | None = None  # the run folder a resumed run continues
    experiment_id: str = field(default_factory=lambda: uuid.uuid4().hex)  # the learner's inputs carry it

    def node_arguments(self, name: str, bag_dir: Path) -> list[str]:
        """``--ros-args`` of one node: the parameter file, then this run's overrides."""
        overrides: dict[str, str] = {}
        if name == "learner":
            overrides = {"seed": str(self.seed), "mode": self.mode or "''",
                         "trials_per_reference": str(self.trials),
                         "feedback": "true" if self.feedback else "false",
                         "experiment_id": self.experiment_id}
        elif name == "trial_manager":
            overrides = {"serve": "true" if self.serve else "false", "timing": self.timing,
                         "recorder_node": "recorder", "experiment_id": self.experiment_id}
            if any(node == "watchdog" for node, _ in self.nodes):
                overrides["watchdog_node"] = "watchdog"
            if not self.serve:
                overrides.update({"trials_per_reference": str(self.trials),
                                  "duration": repr(float(self.duration))})
                if self.references:
                    overrides["references"] = json.dumps(self.references)  # YAML: paths quoted
        elif name in ("watchdog", "learned_input"):
            overrides = {"experiment_id": self.experiment_id}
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


class NodeFailed(RuntimeError):
    """A node process exited while the rig was serving; the message names it and its code."""


class Rig:
    """The node processes of a run, a client node in our own context, and their teardown.

    Parameters
    ----------
    settings : ExperimentSettings
        Run folder, parameter file and node overrides.
    simulate : bool
        Start the simulator.
    """

    def __init__(self, settings: ExperimentSettings, simulate: bool = True) -> None:
        self.settings = settings
        self.bag_dir = settings.output / "bag"
        if self.bag_dir.exists():
            raise ValueError(f"{self.bag_dir} exists already: choose a new --output folder")
        log_dir = settings.output / "logs"
        log_dir.mkdir(parents=True, exist_ok=True)
        if settings.resumed_from is not None:  # named, so that this run can be resumed in turn
            (settings.output / RESUMED_FROM).write_text(f"{settings.resumed_from}\n", encoding="utf-8")
        log_dir.mkdir(parents=True, exist_ok=True)
        env = experiment_environment()
        # our own client node joins the nodes' domain, on loopback
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
        self.nodes = NodeProcesses(log_dir, env)
        self._nodes = [(name, module) for name, module in settings.nodes
                       if simulate or name != "scara_sim"]
        self.context = rclpy.Context()
        # Our own handlers: Ctrl-C and SIGTERM must reach the cleanup, which stops the nodes
        # (they run in their own sessions, so nobody else would).
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self._stop = StopRequest()
        self.node = rclpy.create_node("aimole_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.action = ActionClient(self.node, LearnMotion, LEARN_MOTION)

    def spin_until(self, done: Callable[[], bool], timeout: float,
                   finished_ok: Sequence[str] = ()) -> bool:
        """Process callbacks until ``done()`` or ``timeout``; :class:`NodeFailed` if a node died
        (one of ``finished_ok`` may also exit with code 0)."""
        deadline = time.monotonic() + timeout
        while not done():
            self._stop.check()
            failed = self.nodes.failed(finished_ok)
            if failed is not None:
                raise NodeFailed(f"{failed[0]} failed (exit code {failed[1]})")
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.1)
        return True

    def start(self, before_manager: Callable[[], None] = lambda: None) -> None:
        """Start the nodes; when serving, configure and activate the trial manager and wait for
        the action (else the trial manager runs its references by itself).

        Parameters
        ----------
        before_manager : callable
            Run before the trial manager starts (e.g. wait for a subscription to match).
        """
        # another experiment's nodes in this domain: raises OtherExperiment before any starts
        refuse_if_other_experiment(self.node, self.executor, [name for name, _ in self._nodes],
                                   _DISCOVERY_S, _GHOST_S, lambda: self._stop.requested)
        for name, module in self._nodes:
            self._stop.check()
            if name == "trial_manager":
                before_manager()
            self.nodes.start(name, module, self.settings.node_arguments(name, self.bag_dir))
        if not self.settings.serve:
            return
        lifecycle = LifecycleClient(self.node, self.spin_until, "trial_manager")
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            try:
                lifecycle.transition(transition, STARTUP_TIMEOUT_S)
            except LifecycleError as error:
                raise NodeFailed(str(error)) from None
        if not self.spin_until(self.action.server_is_ready, STARTUP_TIMEOUT_S):
            raise NodeFailed(f"no action server {LEARN_MOTION} within {STARTUP_TIMEOUT_S} s")

    @property
    def interrupted(self) -> bool:
        """True once SIGINT or SIGTERM arrived (also while the nodes were being stopped)."""
        return self._stop.requested

    def stop(self) -> None:
        """Stop every process in :data:`STOP_ORDER` and leave our context."""
        self.nodes.stop(STOP_ORDER)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._stop.restore()


def write_report_into(bag_dir: Path, run_dir: Path, console: Console) -> bool:
    """Write the run's report and plots from its bag, if there is one; False if that failed."""
    if not bag_dir.exists():
        return True
    from aimole_ros.report import write_run_report  # matplotlib: loaded only when needed

    try:
        write_run_report(bag_dir, run_dir)
    except (ValueError, OSError) as error:
        console.print(f"[red]could not write the report: {error}")
        return False
    return True
