"""What ``aimole execute`` gives back of a motion learned with feedback, through ROS.

A motion is learned with ``aimole experiment --feedback`` on the simulator with the
non-repeating disturbance of the feedback rows (``learning.HEARTBEAT`` and ``learning.DRIFT``:
a heartbeat at the tip whose phase and rate change from trial to trial, and torque noise), then
played ``--repeat`` times by ``aimole execute``, once with the learned trial's feedback law (the
default) and once ``--open-loop`` (the torques that trial applied, as they were). Printed: the
needle-tip RMS error of the learned trial and of every repetition [mm].

Run::

    PYTHONPATH=benchmarks python benchmarks/execute_learned.py [--trials 10] [--repeat 5]

with the ROS environment sourced (``scripts/ros_env.sh``); each ``aimole`` command keeps DDS on
loopback in a domain of its own (:func:`aimole_ros.rig.experiment_environment`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from aimole_ros.rig import default_parameter_file, experiment_environment
from learning import DRIFT, HEARTBEAT


def disturbed_parameter_file(folder: Path) -> Path:
    """The project's node parameter file with the simulator's non-repeating disturbance on."""
    parameters = yaml.safe_load(default_parameter_file().read_text())
    simulator = parameters["scara_sim"]["ros__parameters"]
    simulator.update({key: list(value) if isinstance(value, tuple) else value
                      for key, value in {**HEARTBEAT, **DRIFT}.items()})
    path = folder / "disturbed.yaml"
    path.write_text(yaml.safe_dump(parameters))
    return path


def aimole(*arguments: str) -> None:
    """Run an ``aimole`` command; stop with its output if it fails."""
    done = subprocess.run([sys.executable, "-m", "aimole_ros.cli", *arguments],
                          env=experiment_environment(), capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"aimole {' '.join(arguments)} failed:\n{done.stdout}\n{done.stderr}")


def tip_rms(run_dir: Path, motion: str) -> list[float]:
    """Tip RMS error of every trial of a run [mm] (its ``summary.json``)."""
    return json.loads((run_dir / "summary.json").read_text())[motion]["tip_rms_mm"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--motion", default="reach_and_inject", help="built-in motion to learn")
    parser.add_argument("--trials", type=int, default=10, help="trials of the learning run")
    parser.add_argument("--repeat", type=int, default=5, help="repetitions of each execution")
    arguments = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="execute_learned_") as folder:
        folder = Path(folder)
        parameter_file = disturbed_parameter_file(folder)
        common = ("--params-file", str(parameter_file))
        aimole("experiment", "--feedback", "--references", arguments.motion, "--trials",
               str(arguments.trials), *common, "--output", str(folder / "learn"))
        learned = tip_rms(folder / "learn", arguments.motion)
        print(f"learning run, {arguments.trials} trials: smallest tip RMS {min(learned):.3f} mm "
              f"(trial {int(np.argmin(learned)) + 1})")
        for name, option in (("with its law", ()), ("--open-loop", ("--open-loop",))):
            aimole("execute", str(folder / "learn"), "--motion", arguments.motion, "--repeat",
                   str(arguments.repeat), *option, *common, "--output", str(folder / name))
            played = tip_rms(folder / name, arguments.motion)
            print(f"execute {name:12s}: tip RMS {', '.join(f'{v:.3f}' for v in played)} mm "
                  f"(median {np.median(played):.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
