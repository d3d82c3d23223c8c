"""``aimole serve``: the rig's nodes and the recorder, serving ``LearnMotion`` goals until Ctrl-C.

It starts the recorder, the simulator (unless ``--no-sim``: then a real arm's drivers provide
``/joint_states``, ``/effort_controller/commands`` and the homing service), the learner, the
watchdog and the trial manager as separate processes (as ``aimole experiment`` does), brings the trial manager
through its lifecycle (configure, activate) with the standard ``lifecycle_msgs`` services, and
waits. Any action client then learns motions on ``/aimole/learn_motion``::

    ros2 action send_goal --feedback /aimole/learn_motion aimole_msgs/action/LearnMotion "{...}"

Ctrl-C (or SIGTERM) stops every process, the trial manager first (it commands zero torque), and
exits with code 130 (4: another experiment's nodes are in the ROS domain, nothing started); the run folder then holds the bag and the report of every goal served.
"""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from aimole_core import MODES
from rich.console import Console

from aimole_ros.domain import OtherExperiment
from aimole_ros.rig import ExperimentSettings, NodeFailed, Rig, write_report_into
from aimole_ros.topics import LEARN_MOTION

#: Exit code after Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130
#: Exit code when another experiment runs in the ROS domain (nothing was started).
EXIT_OTHER_EXPERIMENT = 4


def serve(settings: ExperimentSettings, simulate: bool, console: Console | None = None) -> int:
    """Run the rig until Ctrl-C or a node fails; return the exit code.

    Parameters
    ----------
    settings : ExperimentSettings
        Run folder, parameter file and node overrides (the learner has no trial limit: the goals
        set the budget).
    simulate : bool
        Start the simulator.
    console : rich.console.Console, optional
        Where messages go (default: standard output).

    Returns
    -------
    int
        130 after Ctrl-C/SIGTERM, the failed node's code (or 1) otherwise.
    """
    console = console or Console()
    rig = Rig(settings, simulate)
    code = 1
    try:
        rig.start()
        console.print(f"serving {LEARN_MOTION} (aimole_msgs/action/LearnMotion); Ctrl-C to stop",
                      highlight=False)
        rig.spin_until(lambda: False, float("inf"))
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: stopping the nodes (zero torque)")
        code = EXIT_INTERRUPTED
    except OtherExperiment as error:
        console.print(f"[red]{error}: not starting", soft_wrap=True, highlight=False)
        code = EXIT_OTHER_EXPERIMENT
    except NodeFailed as error:
        console.print(f"[red]{error}", highlight=False)
    finally:
        rig.stop()
    if code != EXIT_INTERRUPTED:
        for name in rig.nodes.processes:
            if rig.nodes.processes[name].returncode not in (0, None, -signal.SIGINT):
                console.print(rig.nodes.log_tail(name), markup=False, highlight=False, soft_wrap=True)
    if not write_report_into(rig.bag_dir, settings.output, console):
        code = code if code != 0 else 1
    console.print(f"run folder: {settings.output.resolve()}")
    return code


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``serve`` subcommand on an ``aimole`` argument parser."""
    parser = subparsers.add_parser(
        "serve", help="start the nodes and the recorder and serve LearnMotion goals until Ctrl-C",
        description=__doc__.split("\n\n")[1], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--no-sim", action="store_true",
                        help="do not start the simulator (a real arm's drivers are running)")
    parser.add_argument("--timing", choices=("lockstep", "realtime"), default="lockstep",
                        help="lockstep (simulator steps on each command) or realtime (hardware)")
    parser.add_argument("--mode", choices=MODES, default=None,
                        help="learner mode (default: the library's best-measured one)")
    parser.add_argument("--seed", type=int, default=0, help="learner seed")
    parser.add_argument("--feedback", action="store_true",
                        help="learned feedforward plus the autonomous time-varying LQR feedback "
                             "(as aimole experiment --feedback)")
    parser.add_argument("--output", type=Path, default=None,
                        help="run folder (default: runs/<timestamp>)")
    parser.add_argument("--params-file", type=Path, default=None,
                        help="node parameter file (default: the package's config/aimole.yaml)")
    parser.set_defaults(func=_serve_from_arguments)
    return parser


def _serve_from_arguments(arguments: argparse.Namespace) -> int:
    if arguments.params_file is not None and not arguments.params_file.is_file():
        raise SystemExit(f"aimole serve: no parameter file {arguments.params_file}")
    settings = ExperimentSettings([], trials=0, timing=arguments.timing, seed=arguments.seed,
                                  mode=arguments.mode or "", feedback=arguments.feedback)
    settings.output = arguments.output or settings.output
    settings.parameter_file = (arguments.params_file or settings.parameter_file).resolve()
    try:
        return serve(settings, simulate=not arguments.no_sim)
    except ValueError as error:  # e.g. the run folder holds a bag already
        raise SystemExit(f"aimole serve: {error}") from None
