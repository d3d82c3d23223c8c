"""Bags: rosbag2 layout, two independent readers, crash safety of the recorder.

The independent readers are ``rosbags`` (pure-Python rosbag2 reader with its own CDR decoder
and ``.msg`` parser) and ``mcap-ros2-support`` (Foxglove's decoder of ``ros2msg``/``cdr``
MCAP); neither shares code with this project's writer.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from aimole_msgs.msg import LearningProgress  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from aimole_ros import conversions, topics  # noqa: E402
from aimole_ros.bag_reader import Bag  # noqa: E402
from aimole_ros.bag_writer import BagWriter  # noqa: E402
from aimole_ros.cdr_length import cdr_length  # noqa: E402
from aimole_ros.message_definitions import full_message_definition  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
JOINTS = ("joint1", "joint2")
N = 12


def _experiment_messages(trials: int = 2) -> list[tuple[str, object]]:
    """One of every experiment message kind, in the order an experiment sends them."""
    rng = np.random.default_rng(4)
    reference = conversions.Reference("circle", JOINTS, 0.01, rng.normal(size=(N, 2)))
    config = conversions.LearnerConfig("paper", 3, ((-5.0, -5.0), (5.0, 5.0)), JOINTS)
    messages: list[tuple[str, object]] = [
        (topics.LEARNER_CONFIG, conversions.learner_config_to_msg(config)),
        (topics.REFERENCE, conversions.reference_to_msg(reference)),
    ]
    for trial in range(trials):
        inputs = rng.normal(size=(N, 2))
        messages.append((
            topics.INPUT_TRAJECTORY,
            conversions.input_trajectory_to_msg(conversions.InputTrajectoryData(
                trial, "circle", JOINTS, 0.01, inputs, "paper", 0)),
        ))
        states = rng.normal(size=(N + 1, 4))
        for n in range(N):
            messages.append((topics.EFFORT_COMMANDS, conversions.effort_command_msg(inputs[n])))
            messages.append((topics.JOINT_STATES, JointState(
                name=list(JOINTS), position=list(states[n + 1, :2]),
                velocity=list(states[n + 1, 2:]), effort=list(inputs[n]))))
        messages.append((
            topics.TRIAL_RESULT,
            conversions.trial_result_to_msg(conversions.TrialData(
                trial, "circle", 0.01, JOINTS, inputs,
                tuple(conversions.joint_state_names(JOINTS)), states)),
        ))
        messages.append((topics.PROGRESS, LearningProgress(
            trial_index=trial, reference_name="circle", normalized_error=1.0 / (trial + 1),
            tip_rms_mm=0.5, tip_max_mm=1.5, compute_time=0.1, mode="paper", phase=1)))
    return messages


def _write_bag(bag_dir: Path, messages) -> None:
    with BagWriter(bag_dir) as bag:
        for topic, (msg_type, qos) in topics.EXPERIMENT_TOPICS.items():
            bag.add_topic(topic, msg_type, qos)
        for i, (topic, message) in enumerate(messages):
            bag.write(topic, message, log_time_ns=1_700_000_000_000_000_000 + 1_000_000 * i)


def _counts(messages) -> dict[str, int]:
    counts = {topic: 0 for topic in topics.EXPERIMENT_TOPICS}
    for topic, _ in messages:
        counts[topic] += 1
    return counts


def _fields_equal(ours, theirs) -> None:
    """Recursively compare an rclpy message with a decoded message of another library."""
    for name in ours.get_fields_and_field_types():
        mine, other = getattr(ours, name), getattr(theirs, name)
        if hasattr(mine, "get_fields_and_field_types"):
            _fields_equal(mine, other)
        elif isinstance(mine, list) and mine and hasattr(mine[0], "get_fields_and_field_types"):
            assert len(mine) == len(other)
            for a, b in zip(mine, other):
                _fields_equal(a, b)
        elif isinstance(mine, str) or isinstance(mine, bool) or np.isscalar(mine):
            assert mine == other, name
        else:
            np.testing.assert_array_equal(np.asarray(mine), np.asarray(other), err_msg=name)


@pytest.fixture(scope="module")
def written_bag(tmp_path_factory):
    messages = _experiment_messages()
    bag_dir = tmp_path_factory.mktemp("bags") / "experiment"
    _write_bag(bag_dir, messages)
    return bag_dir, messages


def test_rosbag2_layout_and_metadata(written_bag):
    """Directory, metadata.yaml (version 9) and MCAP header/schemas/channels as rosbag2 writes."""
    bag_dir, messages = written_bag
    assert sorted(p.name for p in bag_dir.iterdir()) == ["experiment_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["experiment_0.mcap"]
    assert info["message_count"] == len(messages) == info["files"][0]["message_count"]
    assert info["duration"]["nanoseconds"] == 1_000_000 * (len(messages) - 1)
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_700_000_000_000_000_000
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == _counts(messages)
    latched = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
               for t in info["topics_with_message_count"]}
    assert latched[topics.INPUT_TRAJECTORY]["durability"] == "transient_local"
    assert latched[topics.JOINT_STATES]["durability"] == "volatile"

    with open(bag_dir / "experiment_0.mcap", "rb") as stream:
        reader = mcap_reader.make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(messages)
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == full_message_definition(schema.name)
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == (
                "reliable")
        assert [m.name for m in reader.iter_metadata()] == ["rosbag2", "rosbag2"]


def test_schema_holds_every_nested_definition(written_bag):
    """The schema lists exactly the nested types rosbags' own type store finds for the type."""
    typestore = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    for msg_type in ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory",
                     "std_msgs/msg/Float64MultiArray"):
        ours = full_message_definition(msg_type)
        theirs, _ = typestore.generate_msgdef(msg_type, ros_version=2)
        sections = lambda text: {line.split()[1].replace("/msg/", "/") for line in
                                 text.splitlines() if line.startswith("MSG: ")}
        assert sections(ours) == sections(theirs) and sections(ours)
    text = full_message_definition("aimole_msgs/msg/TrialResult")
    assert "MSG: std_msgs/msg/Header" in text and "MSG: builtin_interfaces/msg/Time" in text
    assert "bool aborted" in text  # the installed .msg text, comments and all


def test_rosbags_opens_and_decodes_every_message(written_bag):
    """rosbags reads the bag, its counts and QoS, and decodes each message to the same values."""
    bag_dir, messages = written_bag
    typestore = rosbags_typesys.get_typestore(rosbags_typesys.Stores.EMPTY)
    with rosbags_rosbag2.Reader(bag_dir) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == _counts(messages)
        types = {}
        for connection in reader.connections:
            types.update(rosbags_typesys.get_types_from_msg(
                connection.msgdef.data, connection.msgtype))
            qos = connection.ext.offered_qos_profiles[0]
            expected = topics.EXPERIMENT_TOPICS[connection.topic][1]
            assert qos.depth == expected.depth
            assert qos.durability.name == expected.durability.name
        typestore.register(types)
        decoded = [(c.topic, typestore.deserialize_cdr(raw, c.msgtype))
                   for c, _, raw in reader.messages()]
    assert [t for t, _ in decoded] == [t for t, _ in messages]
    for (_, ours), (_, theirs) in zip(messages, decoded):
        _fields_equal(ours, theirs)


def test_mcap_ros2_support_decodes_every_message(written_bag):
    """mcap-ros2-support decodes every message from the bag's own schemas to the same values."""
    bag_dir, messages = written_bag
    with open(bag_dir / "experiment_0.mcap", "rb") as stream:
        reader = mcap_reader.make_reader(
            stream, validate_crcs=True, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        decoded = [(channel.topic, message)
                   for _, channel, _, message in reader.iter_decoded_messages()]
    assert len(decoded) == len(messages)
    for (topic, ours), (their_topic, theirs) in zip(messages, decoded):
        assert topic == their_topic
        _fields_equal(ours, theirs)


def test_payload_length_matches_an_independent_cdr_encoder():
    """Payloads are exactly as long as rosbags' CDR encoding (rclpy over-reports some)."""
    typestore = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    probes = [JointState(), Float64MultiArray(), JointState(name=["a"], position=[1.0])]
    for _, message in _experiment_messages(trials=1)[:6] + [(None, p) for p in probes]:
        module, name = type(message).__module__.split(".")[0], type(message).__name__
        msg_type = f"{module}/msg/{name}"
        if msg_type not in typestore.fielddefs:
            continue  # aimole_msgs are not in rosbags' built-in store; covered via the bag above
        from rclpy.serialization import serialize_message
        theirs = typestore.deserialize_cdr(serialize_message(message)[:cdr_length(message)],
                                           msg_type)
        assert len(typestore.serialize_cdr(theirs, msg_type)) == cdr_length(message)


def test_checkpoint_leaves_a_complete_bag_and_reader_tolerates_a_cut_file(tmp_path):
    """A copy taken between checkpoints is a complete bag with exactly the checkpointed messages;
    a file cut short (no summary, half a chunk) still yields every whole chunk to our reader."""
    messages = _experiment_messages(trials=3)
    first_result = [i for i, (t, _) in enumerate(messages) if t == topics.TRIAL_RESULT][0]
    bag = BagWriter(tmp_path / "live")
    for topic, (msg_type, qos) in topics.EXPERIMENT_TOPICS.items():
        bag.add_topic(topic, msg_type, qos)
    for i, (topic, message) in enumerate(messages):
        bag.write(topic, message, log_time_ns=1000 + i)
        if i == first_result:
            bag.checkpoint()
    shutil.copytree(tmp_path / "live", tmp_path / "snapshot")  # as if killed right now
    bag.close()

    with rosbags_rosbag2.Reader(tmp_path / "snapshot") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == _counts(messages[: first_result + 1])
    snapshot = Bag(tmp_path / "snapshot")
    assert snapshot.complete and snapshot.message_count == first_result + 1
    info = yaml.safe_load((tmp_path / "snapshot" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["message_count"] == first_result + 1

    mcap_file = tmp_path / "live" / "live_0.mcap"
    data = mcap_file.read_bytes()
    with open(mcap_file, "rb") as stream:
        chunk_indexes = mcap_reader.make_reader(stream).get_summary().chunk_indexes
    last = max(chunk_indexes, key=lambda c: c.chunk_start_offset)
    mcap_file.write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
    cut = Bag(tmp_path / "live")
    assert not cut.complete
    assert cut.message_count == first_result + 1
    assert [r.topic for r in cut.raw_messages()] == [t for t, _ in messages[: first_result + 1]]


# -- the recorder process -------------------------------------------------------------------


def _subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT / p) for p in ("aimole_core", "sim_scara", "aimole_ros")]
        + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def _metadata_counts(bag_dir: Path) -> dict[str, int]:
    try:
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return {t["topic_metadata"]["name"]: t["message_count"]
            for t in (info or {}).get("rosbag2_bagfile_information", {}).get(
                "topics_with_message_count", [])}


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def ros_publisher():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bag_test_publisher", context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def _run_trials(node, bag_dir: Path, recorder, trials: int, samples: int) -> list:
    """Publish ``trials`` trials (joint states, then a result), each acknowledged on disk."""
    joint_pub = node.create_publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
    result_pub = node.create_publisher(
        type(_experiment_messages(1)[-2][1]), topics.TRIAL_RESULT, topics.RESULT_QOS)
    _wait_for(lambda: (joint_pub.get_subscription_count() and result_pub.get_subscription_count()
                       ) or recorder.poll() is not None, 20, "the recorder to subscribe")
    assert recorder.poll() is None, recorder.stderr.read()
    results = [m for t, m in _experiment_messages(trials) if t == topics.TRIAL_RESULT]
    for trial, result in enumerate(results):
        for n in range(samples):
            joint_pub.publish(JointState(name=list(JOINTS), position=[float(trial * samples + n),
                                                                       0.0], velocity=[0.0, 0.0]))
        _wait_for(lambda: _metadata_counts(bag_dir).get(topics.JOINT_STATES) == (trial + 1) *
                  samples, 20, f"joint states of trial {trial} on disk")
        result_pub.publish(result)
        _wait_for(lambda: _metadata_counts(bag_dir).get(topics.TRIAL_RESULT) == trial + 1, 20,
                  f"trial result {trial} on disk")
    return [joint_pub, results]


def _start_recorder(bag_dir: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "aimole_ros.recorder_node", "--ros-args",
         "-p", f"bag_dir:={bag_dir}", "-p", "flush_period:=0.1"],
        env=_subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_recorder_killed_with_sigkill_leaves_every_completed_trial(tmp_path, ros_publisher):
    """SIGKILL in the middle of a trial: the bag opens in both readers with every completed
    trial (results and their joint states) and nothing half-written."""
    bag_dir, trials, samples = tmp_path / "killed", 3, 40
    recorder = _start_recorder(bag_dir)
    try:
        joint_pub, results = _run_trials(ros_publisher, bag_dir, recorder, trials, samples)
        for n in range(samples // 2):  # the trial in progress when the recorder dies
            joint_pub.publish(JointState(name=list(JOINTS), position=[float(
                trials * samples + n), 0.0], velocity=[0.0, 0.0]))
        time.sleep(0.05)
    finally:
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    assert recorder.returncode == -signal.SIGKILL

    bag = Bag(bag_dir)
    assert bag.complete
    recorded = bag.decoded(topics.TRIAL_RESULT)
    assert [r.trial_index for r in recorded] == [r.trial_index for r in results]
    positions = [m.position[0] for m in bag.decoded(topics.JOINT_STATES)]
    assert trials * samples <= len(positions) <= trials * samples + samples // 2
    assert positions == [float(i) for i in range(len(positions))]  # in order, none missing
    with rosbags_rosbag2.Reader(bag_dir) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts[topics.TRIAL_RESULT] == trials
        # metadata.yaml is rewritten just after the MCAP file: at most one checkpoint behind.
        assert trials * samples <= counts[topics.JOINT_STATES] <= len(positions)
    with open(next(bag_dir.glob("*.mcap")), "rb") as stream:
        reader = mcap_reader.make_reader(
            stream, validate_crcs=True, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        assert sum(1 for _ in reader.iter_decoded_messages()) == len(positions) + trials


def test_recorder_closes_cleanly_on_sigterm(tmp_path, ros_publisher):
    """SIGTERM: the recorder exits 0 and the bag holds exactly what was published."""
    bag_dir, trials, samples = tmp_path / "stopped", 2, 25
    recorder = _start_recorder(bag_dir)
    try:
        _run_trials(ros_publisher, bag_dir, recorder, trials, samples)
    finally:
        recorder.send_signal(signal.SIGTERM)
        _, stderr = recorder.communicate(timeout=20)
    assert recorder.returncode == 0, stderr
    assert f"{trials} trial results recorded" in stderr
    counts = _metadata_counts(bag_dir)
    assert counts[topics.JOINT_STATES] == trials * samples
    assert counts[topics.TRIAL_RESULT] == trials
    assert Bag(bag_dir).complete
