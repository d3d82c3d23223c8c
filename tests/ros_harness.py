"""Test harness for the ROS 2 nodes: real node processes and a probe node on loopback DDS.

The session's ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` come from
``tests/conftest.py``; every process started here inherits them. Everything is bounded: every
wait has a timeout and every process is stopped when its context manager exits.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import rclpy
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.executors import SingleThreadedExecutor
from scara_task import ArmSpec, reference_motions
from sim_scara import ScaraArm, ScaraParams
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import experiment, topics
from aimole_ros.conversions import Reference, TrialData, joint_state_names

PARAMETER_FILE = Path(__file__).resolve().parents[1] / "aimole_ros" / "config" / "aimole.yaml"

JOINTS = ("joint1", "joint2")
STATES = tuple(joint_state_names(JOINTS))
SAMPLE_TIME = 0.01
DURATION = 0.5  # the shortest trial the reference motions allow
COUNT = 50  # samples of such a trial
TORQUE_LIMITS = np.array(ArmSpec().torque_limits)
#: ``stale_state_limit`` of realtime trials in tests that are not about stale states: on a
#: loaded 2-core machine the simulator's wall-clock timer can miss the default 3 sample periods
#: (a trial then aborted "stale joint state" before the fault a test injects; once in CI even
#: 50 samples, 0.5 s, at a trial's first tick). 200 samples (2 s at 10 ms) is the trial
#: manager's ``robot_timeout``, the silence every trial tolerates anyway, and leaves the
#: ending of a trial to the fault under test.
LOADED_STALE_LIMIT = 200


def short_reference(name: str, motion: str = "workspace_sweep") -> Reference:
    """A short reference motion under a name of the test's choosing."""
    return Reference(name, JOINTS, SAMPLE_TIME, reference_motions(SAMPLE_TIME, DURATION)[motion])


def arm_trial(index: int, name: str, inputs: np.ndarray) -> TrialData:
    """What the simulated arm, run offline (noise seeded by ``index``), measures under ``inputs``."""
    states = ScaraArm(ScaraParams(), sample_time=SAMPLE_TIME, seed=index).run_trial(inputs)
    return TrialData(index, name, SAMPLE_TIME, JOINTS, inputs, STATES, states)


class NodeProcesses(experiment.NodeProcesses):
    """Node processes started as ``aimole experiment`` starts them; stopped on exit."""

    def __init__(self, log_dir: Path) -> None:
        super().__init__(log_dir, experiment.experiment_environment())

    def start_node(self, name: str, module: str, **parameters: Any) -> subprocess.Popen:
        """Start a node with the project's parameter file and ``-p name:=value`` overrides."""
        arguments = ["--ros-args", "--params-file", str(PARAMETER_FILE)]
        for key, value in parameters.items():
            if isinstance(value, (list, tuple)):
                value = "[" + ",".join(str(v) for v in value) + "]"
            arguments += ["-p", f"{key}:={value}"]
        self.start(name, module, arguments)
        return self.processes[name]

    def log(self, name: str) -> str:
        """Everything a node has logged so far."""
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def wait(self, name: str, timeout: float) -> int:
        """Exit code of a node that is expected to finish within ``timeout`` seconds."""
        return self.processes[name].wait(timeout=timeout)

    def __enter__(self) -> "NodeProcesses":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop(list(self.processes))


class Probe:
    """A test-side node in its own rclpy context: publishes, records and waits."""

    def __init__(self, name: str = "probe") -> None:
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def publisher(self, msg_type: type, topic: str, qos) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def record(self, msg_type: type, topic: str, qos) -> list:
        """Subscribe and keep every message of ``topic`` in ``received[topic]``."""
        messages = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, messages.append, qos)
        return messages

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``done()`` or the timeout; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "Probe":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def wait_for_subscriber(probe: Probe, publisher: Any, timeout: float = 20.0) -> None:
    """Block until ``publisher`` is matched (discovery loses messages sent before)."""
    assert probe.spin_until(lambda: publisher.get_subscription_count() > 0, timeout), (
        f"nobody subscribed to {publisher.topic_name} within {timeout} s"
    )


def run_aimole(*arguments: str, timeout: float) -> subprocess.CompletedProcess:
    """Run the ``aimole`` command as a user does (``python -m aimole_ros.cli``), to its end."""
    import sys

    return subprocess.run([sys.executable, "-m", "aimole_ros.cli", *arguments],
                          env=experiment.experiment_environment(), capture_output=True,
                          text=True, timeout=timeout)


def learner_counterpart(probe: Probe) -> tuple:
    """The probe as the learner node's counterpart: records of its inputs and progress, and
    matched publishers of the reference and the trial results.

    Returns
    -------
    tuple
        ``(inputs, progress, reference_pub, result_pub)``.
    """
    inputs = probe.record(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
    progress = probe.record(LearningProgress, topics.PROGRESS, topics.PROGRESS_QOS)
    reference_pub = probe.publisher(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
    result_pub = probe.publisher(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
    wait_for_subscriber(probe, reference_pub)
    wait_for_subscriber(probe, result_pub)
    return inputs, progress, reference_pub, result_pub
