"""``aimole replay --publish`` never moves an arm by accident: through DDS on loopback, a replay
leaves out the torque commands and the input trajectories unless ``--include-commands``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aimole_msgs.msg import InputTrajectory
from ros_harness import Probe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from aimole_ros import topics
from aimole_ros.bag import BagWriter
from aimole_ros.conversions import InputTrajectoryData, effort_command_msg, input_trajectory_to_msg
from aimole_ros.experiment import experiment_environment

COUNT = 20  # joint states and commands in the bag
pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def rig_bag(tmp_path_factory) -> Path:
    """A bag of what moves an arm (commands, an input trajectory) and what does not."""
    bag_dir = tmp_path_factory.mktemp("replay") / "bag"
    wanted = (topics.JOINT_STATES, topics.EFFORT_COMMANDS, topics.INPUT_TRAJECTORY)
    with BagWriter(bag_dir, {name: topics.EXPERIMENT_TOPICS[name] for name in wanted}) as bag:
        start = 10**18
        inputs = InputTrajectoryData(0, "wave", ("joint1", "joint2"), 0.01, np.ones((COUNT, 2)),
                                     "predictive", 0)
        bag.write(topics.INPUT_TRAJECTORY, input_trajectory_to_msg(inputs), start)
        for n in range(COUNT):
            t = start + (n + 1) * 10_000_000
            bag.write(topics.EFFORT_COMMANDS, effort_command_msg(np.array([5.0, -3.0])), t)
            bag.write(topics.JOINT_STATES, JointState(name=["joint1", "joint2"],
                                                      position=[0.01 * n, 1.5],
                                                      velocity=[0.0, 0.0]), t + 1000)
    return bag_dir


def _replay(bag_dir: Path, *extra: str) -> tuple[str, dict[str, int], int]:
    """Play the bag in another process; return its output, the messages a subscriber got per
    topic, and the most publishers seen on the command topics while it played."""
    with Probe("replay_watcher") as probe:
        received = {name: probe.record(message_type, name, topics.EXPERIMENT_TOPICS[name][1])
                    for name, message_type in ((topics.JOINT_STATES, JointState),
                                               (topics.EFFORT_COMMANDS, Float64MultiArray),
                                               (topics.INPUT_TRAJECTORY, InputTrajectory))}
        player = subprocess.Popen(
            [sys.executable, "-m", "aimole_ros.replay", str(bag_dir), "--publish-only",
             "--rate", "5", "--delay", "0.5", "--wait-for-subscribers", "30", *extra],
            env=experiment_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        command_publishers = 0
        try:
            def finished() -> bool:
                nonlocal command_publishers
                command_publishers = max([command_publishers] + [
                    probe.node.count_publishers(name) for name in topics.COMMAND_TOPICS])
                return player.poll() is not None
            probe.spin_until(finished, 90)
            output, _ = player.communicate(timeout=10)
            # what the player sent before it exited is delivered by now or never (reliable QoS)
            probe.spin_until(lambda: len(received[topics.JOINT_STATES]) >= COUNT, 10)
        finally:
            if player.poll() is None:
                player.kill()
        assert player.returncode == 0, output
        return output, {name: len(messages) for name, messages in received.items()}, \
            command_publishers


def test_publish_leaves_out_every_command_topic_and_says_so(rig_bag):
    output, counts, command_publishers = _replay(rig_bag)
    assert counts[topics.JOINT_STATES] == COUNT
    assert counts[topics.EFFORT_COMMANDS] == 0 and counts[topics.INPUT_TRAJECTORY] == 0
    assert command_publishers == 0
    assert f"not publishing {topics.EFFORT_COMMANDS}, {topics.INPUT_TRAJECTORY}: they move an " \
           "arm" in " ".join(output.split())
    assert f"published {COUNT} messages" in output


def test_include_commands_publishes_them_too(rig_bag):
    output, counts, _ = _replay(rig_bag, "--include-commands")
    assert counts == {topics.JOINT_STATES: COUNT, topics.EFFORT_COMMANDS: COUNT,
                      topics.INPUT_TRAJECTORY: 1}
    assert "not publishing" not in output and f"published {2 * COUNT + 1} messages" in output
