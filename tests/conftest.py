"""Test-session isolation: DDS stays on loopback and every session gets its own domain.

Set before any test imports rclpy, so every node and every subprocess a test starts inherits it.
``AIMOLE_TEST_DOMAIN_ID`` pins the domain (parallel runs on one machine pick distinct ones);
otherwise it is derived from the process id within 1-41, a range nothing else of the project
uses: ``aimole experiment`` and ``make demo`` pick 60-99, ROS's own default is 0 and
``scripts/ros_env.sh`` sets none. A session that shares a domain with an experiment anyway is
refused by the experiment's check for another experiment on the graph.

The CPU kernels of OpenBLAS and numpy are pinned too, before numpy loads (the benchmarks'
:mod:`pinned_kernels`): tests that run whole learning runs assert on chaotic trajectories, and
a machine whose libraries picked wider kernels would round differently and take another path.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import warnings
from pathlib import Path

#: Domains a test session may use (1-41: clear of 0, of the experiments' 60-99 and of 42).
TEST_DOMAINS = range(1, 42)


def _pin_kernels() -> None:
    """Pin the kernels (benchmarks/pinned_kernels.py, loaded by path: the test session's import
    path stays its own); every node process a test starts inherits the environment."""
    if "numpy" in sys.modules:  # too late to pin: say so rather than pretend
        warnings.warn("numpy was imported before tests/conftest.py could pin its CPU kernels; "
                      "this session runs on the kernels its libraries picked")
        return
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "pinned_kernels.py"
    spec = importlib.util.spec_from_file_location("_pinned_kernels", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.pin()


_pin_kernels()
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get(
    "AIMOLE_TEST_DOMAIN_ID", str(TEST_DOMAINS[os.getpid() % len(TEST_DOMAINS)])
)


def pytest_terminal_summary(terminalreporter) -> None:
    """Print the failure behind every rerun (pytest-rerunfailures shows only the last attempt's),
    so a test that failed once under load says why in the CI log."""
    reruns = [report for report in terminalreporter.stats.get("rerun", []) if report.longrepr]
    if reruns:
        terminalreporter.write_sep("=", "failures that were rerun")
        for report in reruns:
            terminalreporter.write_sep("_", report.nodeid)
            terminalreporter.write_line(report.longreprtext)
            for name, content in report.sections:  # captured output and logs of the attempt
                terminalreporter.write_sep("-", name)
                terminalreporter.write_line(content)
