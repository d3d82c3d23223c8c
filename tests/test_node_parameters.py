"""Node parameters: declared with descriptors and ranges, listed by --help, checked at start."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import rclpy  # noqa: E402  (required: a missing one must fail, not skip)

from aimole_ros import learner_node, recorder_node, trial_plan  # noqa: E402
from aimole_ros.parameters import Param, declare_parameters  # noqa: E402
from aimole_ros.safety import SafetyLimits  # noqa: E402
from scara_task import REFERENCE_NAMES, ArmSpec  # noqa: E402


def _run(module: str, *ros_args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *ros_args], capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("module,table", [
    ("aimole_ros.learner_node", learner_node.PARAMETERS),
    ("aimole_ros.trial_manager_node", trial_plan.PARAMETERS),
    ("aimole_ros.recorder_node", recorder_node.PARAMETERS),
])
def test_help_lists_every_parameter_with_its_range(module, table):
    done = _run(module, "--help")
    assert done.returncode == 0, done.stderr
    for param in table:
        assert f"  {param.name} (" in done.stdout, param.name
    ranged = [p for p in table if p.low is not None]
    assert ranged and all(f"[{p.low}, {p.high}]" in done.stdout for p in ranged)


def test_out_of_range_parameters_stop_the_nodes_with_a_message():
    learner = _run("aimole_ros.learner_node", "--ros-args", "-p", "seed:=-1")
    assert learner.returncode == 2 and "invalid parameter: parameter seed" in learner.stderr
    manager = _run("aimole_ros.trial_manager_node", "--ros-args", "-p", "sample_time:=0.0")
    assert manager.returncode == 3 and "sample_time" in manager.stderr


def test_declared_descriptors_carry_description_and_range():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("parameter_probe", context=context)
        values = declare_parameters(node, (
            Param("gain", 2.0, "a gain [1]", 0.0, 10.0),
            Param("count", 3, "a count", 1),
            Param("names", None, "optional names", kind=rclpy.parameter.Parameter.Type.STRING_ARRAY),
        ))
        assert values == {"gain": 2.0, "count": 3, "names": []}
        gain = node.describe_parameter("gain")
        assert gain.description == "a gain [1]"
        assert (gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value) == (
            0.0, 10.0)
        assert node.describe_parameter("count").integer_range[0].from_value == 1
        with pytest.raises(ValueError, match="gain2"):
            declare_parameters(node, (Param("gain2", 20.0, "out of range", 0.0, 10.0),))
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_references_outside_the_joint_range_are_refused():
    narrow = SafetyLimits(("joint1", "joint2"), np.array([60.0, 25.0]), np.array([-0.1, 0.0]),
                          np.array([0.1, 3.0]), 0.5)
    with pytest.raises(ValueError, match="workspace_sweep leaves the range of joint 1"):
        trial_plan.experiment_references(["workspace_sweep"], 0.01, 0.0, ("joint1", "joint2"),
                                         narrow)
    with pytest.raises(ValueError, match="unknown references"):
        trial_plan.experiment_references(["nope"], 0.01, 0.0, ("joint1", "joint2"), narrow)


def test_built_in_references_beyond_the_speed_and_acceleration_limits_are_refused():
    arm = ArmSpec()
    limits = SafetyLimits(("joint1", "joint2"), np.array(arm.torque_limits), np.array(arm.joint_lower),
                          np.array(arm.joint_upper), 0.5)
    references = trial_plan.experiment_references(REFERENCE_NAMES, 0.01, 0.5, ("joint1", "joint2"),
                                                  limits, arm)
    assert [reference.name for reference in references] == list(REFERENCE_NAMES)
    gentle = ArmSpec(acceleration_limits=(10.0, 200.0))  # the 3 s sweep needs 14.8 rad/s^2
    with pytest.raises(ValueError, match=r"workspace_sweep at sample \d+: joint 1 acceleration "
                       r"[\d.]+ rad/s\^2 is above the arm's limit 10 rad/s\^2"):
        trial_plan.experiment_references(["workspace_sweep"], 0.01, 3.0, ("joint1", "joint2"),
                                         limits, gentle)
