"""``aimole replay``: table and plots from a bag, ``--verify`` and ``--publish``.

The learning bag is genuine: ``aimole_core`` learned on the simulated arm and every message was
recorded as the nodes send it (``offline_learning_bag``). ``--verify`` must reproduce it, and must
fail once a single recorded input sample is altered.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: E402  (required: a missing one must fail, not skip)

from aimole_msgs.msg import LearningProgress  # noqa: E402
from offline_learning_bag import write_learning_bag  # noqa: E402

from aimole_ros import cli, topics  # noqa: E402
from aimole_ros.bag import (Bag, BagWriter, message_class, qos_from_rosbags,  # noqa: E402
                            qos_to_rosbags, typestore)
from aimole_ros.recorded_experiment import RecordedExperiment  # noqa: E402
from aimole_ros.replay import DEFAULT_TOLERANCE, verify_experiment  # noqa: E402
from aimole_ros.report import PLOT_FILES  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TRIALS = 3
TAMPER = 0.01  # N m added to one sample of one recorded input


@pytest.fixture(scope="module", autouse=True)
def single_threaded_blas():
    """One BLAS thread for the learning here: on a loaded 2-core machine multi-threaded
    OpenBLAS makes each GP fit ~10x slower; the results do not depend on it (recording and
    re-run share this process)."""
    import threadpoolctl  # pinned in requirements.lock

    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def learning_bag(tmp_path_factory, single_threaded_blas):
    bag_dir = tmp_path_factory.mktemp("replay") / "learning"
    errors = write_learning_bag(bag_dir, references=("reach_and_inject",), trials=TRIALS)
    return bag_dir, errors["reach_and_inject"]


def _copy_bag(source: Path, target: Path, edit) -> None:
    """Rewrite a bag message by message; ``edit(topic, message)`` may change a message in
    place and returns False to end the copy after it."""
    bag = Bag(source)
    recorded = {name: (info.msg_type, qos_from_rosbags(info.offered_qos_profiles[0]))
                for name, info in bag.topics.items()}
    with BagWriter(target, recorded) as out:
        for raw, message in bag.messages():
            keep_going = edit(raw.topic, message)
            out.write(raw.topic, typestore().serialize_cdr(message, raw.msg_type),
                      raw.log_time_ns)
            if keep_going is False:
                break


def test_replay_rebuilds_the_learning_table_and_plots(learning_bag, tmp_path, capsys):
    """From the bag alone: the table shows the learner's own normalised errors, the report
    files and plots are written."""
    bag_dir, learner_errors = learning_bag
    record = RecordedExperiment.from_bag(bag_dir).references["reach_and_inject"]
    # A learning record: inputs from the model-based update, not only excitation probes.
    assert [i.phase for i in record.inputs][-1] == LearningProgress.PHASE_LEARNING
    output = tmp_path / "replayed"
    assert cli.main(["replay", str(bag_dir), "--output", str(output)]) == 0
    printed = capsys.readouterr().out
    for trial, eps in enumerate(learner_errors, start=1):
        assert f"{eps:.4f}" in printed, (trial, printed)
    summary = json.loads((output / "summary.json").read_text())
    np.testing.assert_allclose(summary["reach_and_inject"]["normalized_errors"], learner_errors,
                               rtol=1e-12)
    progress = record.progress
    np.testing.assert_allclose(summary["reach_and_inject"]["tip_rms_mm"],
                               [p.tip_rms_mm for p in progress], rtol=1e-9)
    assert summary["reach_and_inject"]["mode"] == progress[-1].mode
    for name in PLOT_FILES:
        assert (output / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_verify_passes_on_the_genuine_bag_and_fails_on_a_tampered_one(learning_bag, tmp_path,
                                                                       capsys):
    """The offline re-run reproduces every recorded input; one altered sample is caught."""
    bag_dir, _ = learning_bag
    (result,) = verify_experiment(RecordedExperiment.from_bag(bag_dir))
    assert result.compared == TRIALS and not result.problems, result
    assert result.max_deviation <= DEFAULT_TOLERANCE

    def tamper(topic, message):
        # Alter one sample of the first model-based input; end the copy there (cheaper re-run).
        if topic == topics.INPUT_TRAJECTORY and message.trial_index == 1:
            message.data = message.data.copy()  # decoded arrays are views of the bag's bytes
            message.data[7] += TAMPER
            return False
        return True

    tampered = tmp_path / "tampered"
    _copy_bag(bag_dir, tampered, tamper)
    assert cli.main(["replay", str(tampered), "--verify", "--output", str(tmp_path / "t")]) == 1
    printed = capsys.readouterr().out
    assert "FAIL" in printed and "trial 1: input differs by 1.000e-02" in printed


def test_publish_emits_every_message_on_loopback_at_the_recorded_pace(tmp_path):
    """``--publish`` (another process) sends each recorded message, bytes unchanged, in order and
    no faster than the recorded pace divided by ``--rate``."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    bag_dir, gap_ns, rate, count = tmp_path / "paced", 200_000_000, 2.0, 6
    qos = topics.EXPERIMENT_TOPICS[topics.LEARNER_CONFIG][1]
    bag_topics = {"/replay_test/chatter": ("std_msgs/msg/String", topics.RESULT_QOS),
                  topics.LEARNER_CONFIG: ("std_msgs/msg/String", qos)}
    with BagWriter(bag_dir, bag_topics) as bag:
        for i in range(count):
            bag.write("/replay_test/chatter", String(data=f"message {i}"), 10**18 + i * gap_ns)
        bag.write(topics.LEARNER_CONFIG, String(data="{}"), 10**18 + count * gap_ns)
    recorded = [raw.data for raw in Bag(bag_dir).raw_messages("/replay_test/chatter")]

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("replay_listener", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received, latched = [], []
    node.create_subscription(String, "/replay_test/chatter",
                             lambda data: received.append((time.monotonic(), data)),
                             topics.RESULT_QOS, raw=True)
    node.create_subscription(String, topics.LEARNER_CONFIG, latched.append, qos)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT / p) for p in ("aimole_core", "scara_task", "sim_scara", "aimole_ros")]
        + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    player = subprocess.Popen(
        [sys.executable, "-m", "aimole_ros.replay", str(bag_dir), "--publish-only",
         "--rate", str(rate), "--delay", "0.5", "--wait-for-subscribers", "20"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 40
        while (len(received) < count or not latched) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        output, _ = player.communicate(timeout=30)
    finally:
        if player.poll() is None:
            player.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert player.returncode == 0, output
    assert f"published {count + 1} messages" in output
    assert len(received) == count
    for (_, data), original in zip(received, recorded):
        # On the wire DDS pads a payload to a multiple of 4 bytes; the content is unchanged.
        assert data[: len(original)] == original and data[len(original):] == bytes(
            len(data) - len(original)) and len(data) - len(original) < 4
    assert latched and latched[0].data == "{}"
    span = received[-1][0] - received[0][0]
    assert span >= 0.9 * (count - 1) * gap_ns * 1e-9 / rate


def test_replay_refuses_what_is_not_a_bag(tmp_path, capsys):
    """A missing bag is an error message and exit code 2, not a traceback."""
    assert cli.main(["replay", str(tmp_path / "nothing")]) == 2
    assert "cannot open" in capsys.readouterr().out


def test_publish_uses_the_recorded_qos():
    """Playback QoS: the profile in the bag, back as rclpy policies (transient-local kept)."""
    for _, (_, offered) in topics.EXPERIMENT_TOPICS.items():
        restored = qos_from_rosbags(qos_to_rosbags(offered))
        assert (restored.reliability, restored.durability, restored.history, restored.depth) == (
            offered.reliability, offered.durability, offered.history, offered.depth)
    assert message_class("std_msgs/msg/String").__name__ == "String"
