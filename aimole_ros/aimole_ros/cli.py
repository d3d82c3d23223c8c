"""The ``aimole`` command: ``aimole experiment``, ``aimole execute RUN`` and ``aimole replay BAG``
(see ``--help``)."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from aimole_ros import execute, experiment, replay


def build_parser() -> argparse.ArgumentParser:
    """The ``aimole`` parser with one subcommand per tool (each sets ``func``)."""
    parser = argparse.ArgumentParser(prog="aimole", description="AI-MOLE: autonomous iterative "
                                     "motion learning on a SCARA arm through ROS 2.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    experiment.add_parser(subparsers)
    execute.add_parser(subparsers)
    replay.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line), run the chosen tool, return its exit code."""
    arguments = build_parser().parse_args(argv)
    return int(arguments.func(arguments) or 0)


if __name__ == "__main__":
    sys.exit(main())
