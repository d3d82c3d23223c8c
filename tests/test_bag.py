"""Bags: rosbag2 layout, two readers, splitting, crash safety of the recorder.

The bag is written with ``rosbags``; ``mcap-ros2-support`` (Foxglove's decoder of
``ros2msg``/``cdr`` MCAP) is the independent reader, and every value is compared with the rclpy
message it came from.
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

# Required dependencies, imported plainly: in CI a missing one must fail, not skip.
import mcap.reader as mcap_reader  # noqa: E402
import mcap_ros2.decoder as mcap_ros2_decoder  # noqa: E402
import rclpy  # noqa: E402,F401
import rosbags.rosbag2 as rosbags_rosbag2  # noqa: E402
import rosbags.typesys as rosbags_typesys  # noqa: E402

from aimole_msgs.msg import LearningProgress  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from aimole_ros import conversions, topics  # noqa: E402
from aimole_ros.bag import Bag, BagWriter, cdr_bytes, typestore  # noqa: E402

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
    with BagWriter(bag_dir, topics.EXPERIMENT_TOPICS) as bag:
        for i, (topic, message) in enumerate(messages):
            bag.write(topic, message, log_time_ns=1_700_000_000_000_000_000 + 1_000_000 * i)


def _listed_files(bag_dir: Path) -> list[Path]:
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return [bag_dir / name for name in info["relative_file_paths"]]


def _mcap_decoded(bag_dir: Path) -> list[tuple[str, object]]:
    """(topic, message) of every listed file, decoded by mcap-ros2-support with CRC checks."""
    decoded = []
    for path in _listed_files(bag_dir):
        with open(path, "rb") as stream:
            reader = mcap_reader.make_reader(
                stream, validate_crcs=True,
                decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
            decoded += [(channel.topic, message)
                        for _, channel, _, message in reader.iter_decoded_messages()]
    return decoded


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
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == (
                "reliable")


def test_custom_schemas_come_from_the_installed_msg_files(written_bag):
    """The aimole_msgs schemas carry every field of the installed .msg and its nested types."""
    from ament_index_python.packages import get_package_share_directory

    bag_dir, _ = written_bag
    with open(bag_dir / "experiment_0.mcap", "rb") as stream:
        schemas = {s.name: s.data.decode() for s in
                   mcap_reader.make_reader(stream).get_summary().schemas.values()}
    share = Path(get_package_share_directory("aimole_msgs")) / "msg"
    for name in ("InputTrajectory", "TrialResult", "LearningProgress"):
        text = schemas[f"aimole_msgs/msg/{name}"]
        assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
        for line in (share / f"{name}.msg").read_text().splitlines():
            field = line.split("#")[0].split()
            if len(field) >= 2 and "=" not in line.split("#")[0]:
                assert f"{field[0].split('/')[-1]} {field[1]}" in text, (name, field)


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
    decoded = _mcap_decoded(bag_dir)
    assert len(decoded) == len(messages)
    for (topic, ours), (their_topic, theirs) in zip(messages, decoded):
        assert topic == their_topic
        _fields_equal(ours, theirs)


def test_payloads_are_rclpy_bytes_as_long_as_an_independent_encoding(written_bag):
    """Each payload decodes in rclpy to the message written and is exactly as long as rosbags'
    own encoding of it (rclpy's buffer can be longer than its encoding)."""
    from rclpy.serialization import deserialize_message

    bag_dir, messages = written_bag
    store = typestore()
    raws = list(Bag(bag_dir).raw_messages())
    assert len(raws) == len(messages)
    for raw, (_, message) in zip(raws, messages):
        assert deserialize_message(raw.data, type(message)) == message
        decoded = store.deserialize_cdr(raw.data, raw.msg_type)
        assert len(store.serialize_cdr(decoded, raw.msg_type)) == len(raw.data)
    assert len(cdr_bytes(JointState(), "sensor_msgs/msg/JointState")) == len(
        store.serialize_cdr(store.types["sensor_msgs/msg/JointState"](
            header=store.types["std_msgs/msg/Header"](
                stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
            name=[], position=np.zeros(0), velocity=np.zeros(0), effort=np.zeros(0)),
            "sensor_msgs/msg/JointState"))


def test_a_killed_writer_leaves_every_closed_split(tmp_path):
    """A copy taken while a split is open lists only the closed files; both readers read them
    completely, with exactly the messages written before the last split."""
    messages = _experiment_messages(trials=3)
    results = [i for i, (t, _) in enumerate(messages) if t == topics.TRIAL_RESULT]
    bag = BagWriter(tmp_path / "live", topics.EXPERIMENT_TOPICS)
    for i, (topic, message) in enumerate(messages[: results[1] + 3]):
        bag.write(topic, message, log_time_ns=1000 + i)
        if topic == topics.TRIAL_RESULT:
            bag.split()
    assert bag.pending_messages == 2
    shutil.copytree(tmp_path / "live", tmp_path / "snapshot")  # as if killed right now
    bag.close()

    snapshot = tmp_path / "snapshot"
    assert [p.name for p in _listed_files(snapshot)] == ["live_0.mcap", "live_1.mcap"]
    kept = messages[: results[1] + 1]
    with rosbags_rosbag2.Reader(snapshot) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == _counts(kept)
    assert [r.topic for r in Bag(snapshot).raw_messages()] == [t for t, _ in kept]
    decoded = _mcap_decoded(snapshot)
    assert [t for t, _ in decoded] == [t for t, _ in kept]
    for (_, ours), (_, theirs) in zip(kept, decoded):
        _fields_equal(ours, theirs)
    assert [p.name for p in _listed_files(tmp_path / "live")][-1] == "live_2.mcap"
    assert Bag(tmp_path / "live").message_count == results[1] + 3


# -- the recorder process -------------------------------------------------------------------


def _subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT / p) for p in ("aimole_core", "scara_task", "sim_scara", "aimole_ros")]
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
         "-p", f"bag_dir:={bag_dir}", "-p", "split_period:=0.1"],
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
    recorded = bag.decoded(topics.TRIAL_RESULT)
    assert [r.trial_index for r in recorded] == [r.trial_index for r in results]
    positions = [m.position[0] for m in bag.decoded(topics.JOINT_STATES)]
    assert trials * samples <= len(positions) <= trials * samples + samples // 2
    assert positions == [float(i) for i in range(len(positions))]  # in order, none missing
    with rosbags_rosbag2.Reader(bag_dir) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts[topics.TRIAL_RESULT] == trials
        assert counts[topics.JOINT_STATES] == len(positions)
    assert len(_mcap_decoded(bag_dir)) == len(positions) + trials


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
    assert len(_mcap_decoded(bag_dir)) == trials * samples + trials


def test_writer_refuses_misuse(tmp_path):
    """A bag directory with content, an unknown topic and a closed bag are errors, not data."""
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "full", topics.EXPERIMENT_TOPICS)
    bag = BagWriter(tmp_path / "bag", topics.EXPERIMENT_TOPICS)
    with pytest.raises(ValueError, match="not one of"):
        bag.write("/elsewhere", b"\x00\x01\x00\x00", 1)
    bag.close()
    with pytest.raises(ValueError, match="closed"):
        bag.write(topics.PROGRESS, LearningProgress(), 2)
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["metadata.yaml"]


def test_a_bag_without_messages_opens_and_reads_empty(tmp_path):
    # a node that fails before the first message leaves such a bag; the report and replay
    # must still open it (rosbags refuses a bag without type definitions unless given a store)
    with BagWriter(tmp_path / "empty", topics.EXPERIMENT_TOPICS):
        pass
    bag = Bag(tmp_path / "empty")
    assert bag.message_count == 0
    assert list(bag.raw_messages()) == []
