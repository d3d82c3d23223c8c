"""``aimole execute RUN --motion NAME``: play a motion's learned input on the arm, no learning.

The input is the run folder's ``learned/<motion>.csv`` (:mod:`aimole_ros.learned`) and the
motion the run's own (its ``references/<motion>.csv``, or the built-in motion of that name and
length). It runs as ``aimole experiment`` does, with the same trial manager and its safety
checks, the recorder and (unless ``--no-sim``) the simulator, but the ``learned_input`` node in
place of the learner: it answers every trial with the same input. A motion learned with a
feedback law (``learned/<motion>.feedback.npz``) is played with that law, corrected at every
state measured (``--open-loop``: the torques the learned trial applied, as they were). Each
repetition (``--repeat``) is a trial of the new run folder, and its needle-tip error is printed
as it happens.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scara_task import JOINT_NAMES, REFERENCE_NAMES, ReferenceFileError

from aimole_ros import motion_files
from aimole_ros.experiment import run_experiment
from aimole_ros.rig import NODES, ExperimentSettings, default_parameter_file
from aimole_ros.learned import LAW_SUFFIX, LEARNED_DIR, read_learned_input, read_learned_law

#: The node that stands in for the learner: (name, module).
LEARNED_INPUT_NODE = ("learned_input", "aimole_ros.learned_input_node")


def execution_settings(run_dir: Path, motion: str, repeat: int, parameter_file: Path,
                       with_simulator: bool = True, open_loop: bool = False) -> ExperimentSettings:
    """What ``aimole execute`` runs: checked like an experiment, before anything starts.

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder that learned the motion.
    motion : str
        Motion name.
    repeat : int
        How many times to play it.
    parameter_file : pathlib.Path
        Node parameter file.
    with_simulator : bool
        Start the simulator (False: a real arm answers).
    open_loop : bool
        Play the applied torques even if the motion was learned with a feedback law.

    Returns
    -------
    ExperimentSettings
        Ready for :func:`aimole_ros.experiment.run_experiment` (its ``output`` left to set).

    Raises
    ------
    ValueError
        With the reason, if there is no such learned motion or it does not fit its reference.
    """
    path = run_dir / LEARNED_DIR / f"{motion}.csv"
    if not path.is_file():
        known = sorted(p.stem for p in (run_dir / LEARNED_DIR).glob("*.csv"))
        raise ValueError(f"no learned input {path}; learned motions there: {known or 'none'}")
    joints = tuple(motion_files.trial_manager_values(parameter_file).get("joint_names",
                                                                         JOINT_NAMES))
    learned = read_learned_input(path, joints)
    motion_file = run_dir / motion_files.REFERENCES_DIR / f"{motion}.csv"
    if motion_file.is_file():
        entry = str(motion_file.resolve())
    elif motion in REFERENCE_NAMES:
        entry = motion
    else:
        raise ValueError(f"the motion {motion!r} is neither in {motion_file.parent} nor built in")
    samples = learned.inputs.shape[0]
    duration = 0.0 if motion_file.is_file() else samples * learned.sample_time
    reference, = motion_files.check_motions([entry], parameter_file, duration,
                                            learned.sample_time)
    if reference.num_samples != samples:
        raise ValueError(f"{path.name} has {samples} samples, the motion {motion!r} "
                         f"{reference.num_samples}")
    nodes = tuple(LEARNED_INPUT_NODE if name == "learner" else (name, module)
                  for name, module in NODES if with_simulator or name != "scara_sim")
    settings = ExperimentSettings([entry], trials=repeat, duration=duration, nodes=nodes,
                                  parameter_file=parameter_file, sample_time=learned.sample_time,
                                  serve=False)
    parameters = {"input_file": str(path.resolve()), "trials_per_reference": str(repeat)}
    law_path = path.with_name(f"{motion}{LAW_SUFFIX}")
    if law_path.is_file() and not open_loop:
        read_learned_law(law_path, joints, learned.sample_time, samples)  # refused here, not in a node
        parameters["feedback_file"] = str(law_path.resolve())
    lengths = motion_files.node_parameters(parameter_file, "learner").get("link_lengths")
    if lengths:
        parameters["link_lengths"] = "[" + ",".join(repr(float(v)) for v in lengths) + "]"
    # the trial manager finds the node answering its trials by name (its recorder check too)
    settings.extra_parameters = {"learned_input": parameters,
                                 "trial_manager": {"learner_node": LEARNED_INPUT_NODE[0]}}
    return settings


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``execute`` subcommand on an ``aimole`` argument parser (sets ``func``)."""
    parser = subparsers.add_parser(
        "execute", help="play a learned motion on the arm (no learning) and record it",
        description=__doc__.split("\n\n")[1], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("run", type=Path, help="run folder that learned the motion")
    parser.add_argument("--motion", required=True, help="motion name (learned/<motion>.csv)")
    parser.add_argument("--repeat", type=int, default=1, help="how many times to play it")
    parser.add_argument("--open-loop", action="store_true",
                        help="play the torques the learned trial applied, without its feedback "
                        "law (if it had one)")
    parser.add_argument("--no-sim", action="store_true",
                        help="do not start the simulator: a real arm answers")
    parser.add_argument("--timing", choices=("lockstep", "realtime"), default="lockstep",
                        help="lockstep (simulator) or realtime (hardware)")
    parser.add_argument("--output", type=Path, default=None,
                        help="run folder of the execution (default: runs/<timestamp>)")
    parser.add_argument("--params-file", type=Path, default=None,
                        help="node parameter file (default: the package's config/aimole.yaml)")
    parser.set_defaults(func=_run_from_arguments)
    return parser


def _run_from_arguments(arguments: argparse.Namespace) -> int:
    if arguments.repeat < 1:
        raise SystemExit("aimole execute: --repeat must be at least 1")
    parameter_file = (arguments.params_file or default_parameter_file()).resolve()
    if not parameter_file.is_file():
        raise SystemExit(f"aimole execute: no parameter file {parameter_file}")
    try:
        settings = execution_settings(arguments.run, arguments.motion, arguments.repeat,
                                      parameter_file, not arguments.no_sim, arguments.open_loop)
        settings.timing = arguments.timing
        settings.output = arguments.output or settings.output
        played = settings.extra_parameters["learned_input"]
        print(f"playing {arguments.run / LEARNED_DIR / arguments.motion}.csv "
              + (f"with its feedback law ({Path(played['feedback_file']).name})"
                 if "feedback_file" in played else "open loop"), flush=True)
        return run_experiment(settings)
    except (ReferenceFileError, ValueError) as error:
        raise SystemExit(f"aimole execute: {error}") from None
