"""The scara_sim ROS node over real rclpy on loopback: lockstep, reset, rejection, saturation."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sim_scara import JOINT_NAMES, ScaraArm, ScaraParams
from sim_scara.scara_sim_node import (COMMAND_TOPIC, JOINT_STATES_TOPIC, RESET_SERVICE,
                                      STREAM_QOS, ScaraSimNode)

REPO = Path(__file__).resolve().parents[1]
EXACT = [Parameter("noise_std", value=0.0), Parameter("encoder_counts_per_rev", value=0)]


class Rig:
    """The simulator node and a client node (publisher, subscriber, service client) in one executor."""

    def __init__(self, context: rclpy.Context, overrides: list[Parameter]) -> None:
        self.sim = ScaraSimNode(context=context, parameter_overrides=overrides)
        self.client = rclpy.create_node("sim_test_client", context=context)
        self.states: list[JointState] = []
        self.errors: list[str] = []
        self.client.create_subscription(JointState, JOINT_STATES_TOPIC, self.states.append,
                                        STREAM_QOS)
        self.client.create_subscription(Log, "/rosout", self._on_log, 100)
        self.commands = self.client.create_publisher(Float64MultiArray, COMMAND_TOPIC, STREAM_QOS)
        self.reset_client = self.client.create_client(Trigger, RESET_SERVICE)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.client)
        assert self.spin_until(lambda: self.commands.get_subscription_count() > 0
                               and self.sim.count_subscribers(JOINT_STATES_TOPIC) > 0
                               and self.reset_client.service_is_ready())

    def _on_log(self, msg: Log) -> None:
        if msg.name == "scara_sim" and msg.level >= Log.ERROR:
            self.errors.append(msg.msg)

    def spin_until(self, condition, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def send(self, values) -> None:
        self.commands.publish(Float64MultiArray(data=[float(v) for v in values]))

    def reset(self) -> Trigger.Response:
        count = len(self.states)
        future = self.reset_client.call_async(Trigger.Request())
        assert self.spin_until(lambda: future.done() and len(self.states) > count)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.sim.destroy_node()
        self.client.destroy_node()


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture
def rig(context):
    rig = Rig(context, EXACT)
    yield rig
    rig.close()


def state_vector(msg: JointState) -> np.ndarray:
    assert list(msg.name) == list(JOINT_NAMES)
    return np.array([*msg.position, *msg.velocity])


def test_lockstep_answers_every_command_with_exactly_one_state(rig: Rig) -> None:
    rig.reset()
    start = len(rig.states)
    rng = np.random.default_rng(2)
    torques = rng.uniform(-8.0, 8.0, (40, 2))
    for torque in torques:
        rig.send(torque)
    assert rig.spin_until(lambda: len(rig.states) - start >= len(torques))
    rig.spin_for(0.3)  # nothing more may arrive
    received = rig.states[start:]
    assert len(received) == len(torques)
    # One integration step per command, in order: the same as stepping the arm directly.
    arm = ScaraArm(ScaraParams(encoder_counts_per_rev=0), noise_std=0.0)
    expected = np.array([arm.step(torque) for torque in torques])
    np.testing.assert_allclose(np.array([state_vector(m) for m in received]), expected,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.effort for m in received], torques, rtol=0, atol=0)


def test_reset_returns_the_initial_state(rig: Rig) -> None:
    initial = rig.sim.arm.initial_state
    for _ in range(20):
        rig.send([10.0, 4.0])
    assert rig.spin_until(lambda: len(rig.states) >= 20)
    assert np.abs(state_vector(rig.states[-1])[:2] - initial[:2]).max() > 0.01
    response = rig.reset()
    assert response.success and "reset" in response.message
    np.testing.assert_array_equal(state_vector(rig.states[-1]), initial)
    rig.send([0.0, 0.0])  # from rest at home with zero torque the arm stays exactly there
    count = len(rig.states)
    assert rig.spin_until(lambda: len(rig.states) > count)
    np.testing.assert_array_equal(state_vector(rig.states[-1]), initial)


def test_malformed_commands_are_rejected_logged_and_never_applied(rig: Rig) -> None:
    rig.reset()
    count = len(rig.states)
    for bad in ([20.0], [20.0, 10.0, 5.0], [], [math.nan, 10.0], [20.0, math.inf]):
        rig.send(bad)
    assert rig.spin_until(lambda: len(rig.errors) >= 5)
    rig.spin_for(0.2)
    assert len(rig.states) == count, "a rejected command must not produce a step"
    assert any("expected 2" in e for e in rig.errors) and any("non-finite" in e for e in rig.errors)
    rig.send([0.0, 0.0])
    assert rig.spin_until(lambda: len(rig.states) > count)
    np.testing.assert_array_equal(state_vector(rig.states[-1]), rig.sim.arm.initial_state)


def test_beyond_limit_torques_are_saturated_and_reported_as_applied(rig: Rig) -> None:
    rig.reset()
    count = len(rig.states)
    rig.send([1000.0, -1000.0])
    assert rig.spin_until(lambda: len(rig.states) > count)
    np.testing.assert_array_equal(rig.states[-1].effort, [60.0, -25.0])


def test_realtime_holds_the_command_and_drops_to_zero_when_commands_stop(context) -> None:
    rig = Rig(context, EXACT + [Parameter("mode", value="realtime"),
                                Parameter("sample_time", value=0.02),
                                Parameter("command_timeout", value=3)])
    try:
        assert rig.spin_until(lambda: len(rig.states) >= 3), "the timer publishes without commands"
        assert all(list(m.effort) == [0.0, 0.0] for m in rig.states)
        rig.send([3.0, -1.5])
        assert rig.spin_until(lambda: rig.states and list(rig.states[-1].effort) == [3.0, -1.5])
        held = len(rig.states)
        assert rig.spin_until(lambda: list(rig.states[-1].effort) == [0.0, 0.0])
        assert len(rig.states) - held >= 2, "the latest command is held for several ticks"
    finally:
        rig.close()


def test_physical_parameters_come_from_ros_parameters(context) -> None:
    node = ScaraSimNode(context=context, parameter_overrides=[
        Parameter("payload_mass", value=0.8), Parameter("torque_limits", value=[30.0, 10.0]),
        Parameter("elastic_payload", value=True), Parameter("noise_std", value=0),
        Parameter("sample_time", value=0.005)])
    try:
        params = node.arm.params
        assert params.payload_mass == 0.8 and params.torque_limits == (30.0, 10.0)
        assert params.elastic_payload and node.arm.sample_time == 0.005
        np.testing.assert_array_equal(node.arm.noise_std, np.zeros(4))
    finally:
        node.destroy_node()


def test_invalid_mode_parameter_is_rejected(context) -> None:
    with pytest.raises(ValueError, match="mode"):
        ScaraSimNode(context=context, parameter_overrides=[Parameter("mode", value="turbo")])


def _node_environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "scara_task"), str(REPO / "sim_scara"), env.get("PYTHONPATH", "")])
    return env


def test_help_prints_usage_and_exits_zero() -> None:
    result = subprocess.run([sys.executable, "-m", "sim_scara.scara_sim_node", "--help"],
                            capture_output=True, text=True, timeout=60, env=_node_environment())
    assert result.returncode == 0, result.stderr
    assert "usage: scara_sim" in result.stdout and "payload_mass" in result.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_node_process_shuts_down_cleanly_on_signal(sig: signal.Signals) -> None:
    process = subprocess.Popen([sys.executable, "-m", "sim_scara.scara_sim_node"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env=_node_environment())
    try:
        lines = []
        for line in process.stdout:
            lines.append(line)
            if "scara_sim ready" in line:
                break
        assert any("scara_sim ready" in line for line in lines), "".join(lines)
        time.sleep(0.5)  # let it spin
        process.send_signal(sig)
        output, _ = process.communicate(timeout=20)
        assert process.returncode == 0, "".join(lines) + output
        assert "Traceback" not in output
    finally:
        if process.poll() is None:
            process.kill()
