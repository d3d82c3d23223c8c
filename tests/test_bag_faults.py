"""What is left of a bag after a fault opens, and says what it lacks; a broken bag is one line.

A recorder killed mid-split leaves its staging folder; one that ran out of space abandons the
open split. Either way every split listed in ``metadata.yaml`` opens. ``aimole replay`` of a bag
whose metadata is garbage or not YAML at all ends with one line and exit code 2.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from sensor_msgs.msg import JointState

from aimole_ros import topics
from aimole_ros.bag import Bag, BagWriter
from aimole_ros.experiment import experiment_environment


def _state(position: float) -> JointState:
    return JointState(name=["joint1", "joint2"], position=[position, 0.0], velocity=[0.0, 0.0])


def test_a_bag_whose_recorder_was_killed_mid_split_opens_and_says_it_is_unfinished(tmp_path):
    writer = BagWriter(tmp_path / "bag", topics.EXPERIMENT_TOPICS)
    writer.write(topics.JOINT_STATES, _state(1.0), log_time_ns=1)
    writer.split()
    writer.write(topics.JOINT_STATES, _state(2.0), log_time_ns=2)  # never closed: a SIGKILL
    bag = Bag(tmp_path / "bag")
    assert bag.unfinished and bag.message_count == 1
    assert [m.position[0] for m in bag.decoded(topics.JOINT_STATES)] == [1.0]
    completed = _replay(tmp_path / "bag")
    assert "did not close" in completed.stdout and "Traceback" not in completed.stdout + completed.stderr


def test_an_abandoned_split_leaves_the_closed_ones_and_nothing_half_written(tmp_path):
    writer = BagWriter(tmp_path / "bag", topics.EXPERIMENT_TOPICS)
    writer.write(topics.JOINT_STATES, _state(1.0), log_time_ns=1)
    writer.split()
    writer.write(topics.JOINT_STATES, _state(2.0), log_time_ns=2)
    writer.abandon()  # as after a write error on a full disk
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    bag = Bag(tmp_path / "bag")
    assert not bag.unfinished and [m.position[0] for m in bag.decoded(topics.JOINT_STATES)] == [1.0]
    with pytest.raises(ValueError, match="closed"):
        writer.write(topics.JOINT_STATES, _state(3.0), log_time_ns=3)


def _replay(bag_dir) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aimole_ros.cli", "replay", str(bag_dir),
                           "--output", str(bag_dir.parent / "report")],
                          env=experiment_environment(), capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("metadata", ["garbage: [\n", "hello: world\n", "\x00\x01 binary"])
def test_replay_of_a_bag_with_broken_metadata_is_one_line_and_exit_2(tmp_path, metadata):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text(metadata)
    completed = _replay(tmp_path / "bag")
    assert completed.returncode == 2
    assert "Traceback" not in completed.stdout + completed.stderr
    lines = [line for line in completed.stdout.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"cannot open {tmp_path / 'bag'}")
