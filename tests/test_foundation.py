"""Foundation: the core runs without ROS, messages serialise, DDS works on loopback, and every
declared executable is installed where ``ros2 run`` looks and starts."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = ("aimole_core", "scara_task", "sim_scara", "aimole_ros")

import rclpy  # noqa: E402  (required: a missing one must fail, not skip)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult  # noqa: E402


def test_core_imports_and_runs_without_ros():
    """aimole_core (every submodule) imports and learns in an interpreter where ROS is blocked."""
    script = textwrap.dedent(
        """
        import importlib, pkgutil, sys
        import ros_blocker  # makes every ROS module unimportable
        import numpy as np
        import aimole_core
        for info in pkgutil.walk_packages(aimole_core.__path__, "aimole_core."):
            importlib.import_module(info.name)
        from aimole_core import AIMOLE
        ref = np.sin(np.linspace(0, np.pi, 20))[:, None] * np.ones((1, 2))
        learner = AIMOLE(ref, np.hstack([np.eye(2), np.zeros((2, 2))]), 0.01)
        assert learner.next_input().shape == (20, 2)
        leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosidl_runtime_py"))
        assert not leaked, leaked
        print("core-ok")
        """
    )
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "CMAKE_PREFIX_PATH")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "aimole_core"), str(ROOT / "tests")])
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "core-ok" in proc.stdout


def _input_trajectory(num_samples: int = 500, names=("joint1", "joint2")) -> InputTrajectory:
    rng = np.random.default_rng(1)
    msg = InputTrajectory()
    msg.trial_index = 7
    msg.reference_name = "reach_and_inject"
    msg.input_names = list(names)
    msg.sample_time = 0.01
    msg.num_samples = num_samples
    msg.data = rng.normal(size=num_samples * len(names)).tolist()
    msg.mode = "paper"
    msg.phase = LearningProgress.PHASE_LEARNING
    return msg


def _trial_result(num_samples: int = 500) -> TrialResult:
    rng = np.random.default_rng(2)
    msg = TrialResult()
    msg.trial_index = 3
    msg.reference_name = "reach_and_inject"
    msg.sample_time = 0.01
    msg.num_samples = num_samples
    msg.input_names = ["joint1", "joint2"]
    msg.input = rng.normal(size=2 * num_samples).tolist()
    msg.state_names = ["joint1_position", "joint2_position", "joint1_velocity", "joint2_velocity"]
    msg.states = rng.normal(size=4 * (num_samples + 1)).tolist()
    msg.aborted = True
    msg.abort_reason = "tracking error 0.31 rad exceeds the 0.3 rad bound at sample 211"
    return msg


def _progress() -> LearningProgress:
    msg = LearningProgress()
    msg.trial_index = 4
    msg.reference_name = "fast_tremor"
    msg.normalized_error = 0.0123
    msg.tip_rms_mm = 0.08
    msg.tip_max_mm = 0.41
    msg.compute_time = 0.37
    msg.mode = "trust_region"
    msg.phase = LearningProgress.PHASE_DONE
    return msg


def _assert_same(a, b) -> None:
    for field in a.get_fields_and_field_types():
        va, vb = getattr(a, field), getattr(b, field)
        if hasattr(va, "get_fields_and_field_types"):
            _assert_same(va, vb)
        elif isinstance(va, (list, tuple)) or hasattr(va, "__array__") and not isinstance(va, str):
            assert list(va) == list(vb), field
        else:
            assert va == vb, field


@pytest.mark.parametrize("make", [_input_trajectory, _trial_result, _progress],
                         ids=["InputTrajectory", "TrialResult", "LearningProgress"])
def test_message_serialization_round_trip(make):
    msg = make()
    msg.header.stamp.sec = 1_765_000_000
    msg.header.stamp.nanosec = 123_456_789
    msg.header.frame_id = "scara_base"
    back = deserialize_message(serialize_message(msg), type(msg))
    _assert_same(msg, back)
    if isinstance(msg, InputTrajectory):
        assert len(back.data) == 2 * 500
    if isinstance(msg, TrialResult):
        assert len(back.input) == 2 * 500 and len(back.states) == 4 * 501


PUBLISHER_SCRIPT = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import rclpy
    from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
    from aimole_msgs.msg import InputTrajectory
    rclpy.init()
    node = rclpy.create_node("foundation_test_publisher")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(InputTrajectory, "/aimole/input_trajectory", qos)
    msg = InputTrajectory()
    msg.trial_index = 5
    msg.input_names = ["joint1", "joint2"]
    msg.sample_time = 0.01
    msg.num_samples = 500
    msg.data = np.arange(1000, dtype=float).tolist()
    msg.mode = "paper"
    pub.publish(msg)
    # Transient-local keeps the message for a late subscriber; stay up until the test ends
    # this process, bounded in time so it can never outlive a failed test for long.
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    """
)


def test_input_trajectory_between_two_processes_on_loopback():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    publisher = subprocess.Popen([sys.executable, "-c", PUBLISHER_SCRIPT], env=os.environ.copy())
    context = rclpy.context.Context()
    rclpy.init(context=context)
    received: list[InputTrajectory] = []
    try:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        node = rclpy.create_node("foundation_test_subscriber", context=context)
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(InputTrajectory, "/aimole/input_trajectory",
                                 received.append, qos)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30.0
        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        publisher.kill()
        publisher.wait(timeout=20)
    assert received, "no InputTrajectory arrived from the other process within 30 s"
    msg = received[0]
    assert msg.trial_index == 5 and msg.num_samples == 500
    assert list(msg.input_names) == ["joint1", "joint2"]
    np.testing.assert_array_equal(np.asarray(msg.data), np.arange(1000, dtype=float))


def _declared_executables() -> list[tuple[str, str]]:
    """(package, executable) for every console script declared in the packages' setup.py."""
    found = []
    for package in PYTHON_PACKAGES:
        tree = ast.parse((ROOT / package / "setup.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values):
                    if isinstance(key, ast.Constant) and key.value == "console_scripts":
                        for entry in ast.literal_eval(value):
                            found.append((package, entry.split("=")[0].strip()))
    return found


def test_every_package_declares_its_executables():
    declared = set(_declared_executables())
    assert {("sim_scara", "scara_sim"), ("aimole_ros", "learner"), ("aimole_ros", "trial_manager"),
            ("aimole_ros", "recorder"), ("aimole_ros", "aimole")} <= declared


@pytest.mark.parametrize("package,executable", _declared_executables())
def test_executable_installed_where_ros2_run_looks_and_starts(package, executable):
    path = ROOT / "ros_ws" / "install" / package / "lib" / package / executable
    assert path.is_file() and os.access(path, os.X_OK), f"{path} missing: run `make build`"
    proc = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "usage" in proc.stdout.lower()
