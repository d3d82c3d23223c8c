"""Faults: malformed messages are rejected, unsafe states stop a trial, a dead learner is survived.

First the checks themselves (:mod:`aimole_ros.conversions`, :mod:`aimole_ros.safety`) on
messages built by hand; then the running nodes, fed malformed messages on each of their input
topics, must log an error and neither crash nor update (the next good message gives exactly
the answer an undisturbed run gives); finally a learner killed mid-experiment must make the
trial manager abort safely while the recorder keeps an intact bag.
"""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from aimole_core import AIMOLE
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from sim_scara import OUTPUT_MATRIX, ScaraArm, ScaraParams
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.conversions import (
    InputTrajectoryData,
    MessageError,
    Reference,
    TrialData,
    duration_from_seconds,
    input_trajectory_from_msg,
    input_trajectory_to_msg,
    joint_state_sample,
    reference_from_msg,
    reference_to_msg,
    trial_result_from_msg,
    trial_result_to_msg,
)
from aimole_ros.safety import SafetyLimits, padded_states
from aimole_ros.watchdog import parse_zero_notice, zero_notice
from ros_harness import (
    COUNT,
    DURATION,
    JOINTS,
    SAMPLE_TIME,
    STATES,
    NodeProcesses,
    Probe,
    arm_trial,
    learner_counterpart,
    short_reference,
    wait_for_subscriber,
)
from ros_harness import TORQUE_LIMITS as LIMITS

pytestmark = pytest.mark.timeout(120)


def _reference(name: str = "sweep") -> Reference:
    return short_reference(name)


def _trial(index: int = 0, name: str = "sweep", inputs: np.ndarray | None = None) -> TrialData:
    return arm_trial(index, name, np.zeros((COUNT, 2)) if inputs is None else inputs)


def _input(index: int = 0, name: str = "sweep", inputs: np.ndarray | None = None) -> InputTrajectoryData:
    inputs = np.full((COUNT, 2), 0.5) if inputs is None else inputs
    return InputTrajectoryData(index, name, JOINTS, SAMPLE_TIME, inputs, "test", 0)


# ---------------------------------------------------------------------- malformed messages
def malformed_references() -> dict[str, JointTrajectory]:
    good = reference_to_msg(_reference())
    cases = {}
    msg = reference_to_msg(_reference()); msg.points[3].positions[1] = math.nan
    cases["nan position"] = msg
    msg = reference_to_msg(_reference()); msg.joint_names = ["joint1", "elbow"]
    cases["wrong joint name"] = msg
    msg = reference_to_msg(_reference()); msg.points[7].positions = [0.1]
    cases["short point"] = msg
    msg = reference_to_msg(_reference()); msg.points[9].time_from_start = duration_from_seconds(0.5)
    cases["uneven time stamps"] = msg
    msg = reference_to_msg(_reference()); msg.header.frame_id = ""
    cases["no name"] = msg
    msg = reference_to_msg(_reference()); msg.points = []
    cases["no points"] = msg
    assert reference_from_msg(good, JOINTS).num_samples == COUNT
    return cases


def malformed_trial_results() -> dict[str, TrialResult]:
    cases = {}
    msg = trial_result_to_msg(_trial()); msg.states = msg.states[:-1]
    cases["states too short"] = msg
    msg = trial_result_to_msg(_trial()); msg.input = msg.input[:-2]
    cases["input too short"] = msg
    msg = trial_result_to_msg(_trial()); msg.states[17] = math.nan
    cases["nan state"] = msg
    msg = trial_result_to_msg(_trial()); msg.input[4] = math.inf
    cases["infinite input"] = msg
    msg = trial_result_to_msg(_trial()); msg.state_names = ["a", "b", "c", "d"]
    cases["wrong state names"] = msg
    msg = trial_result_to_msg(_trial()); msg.input_names = ["joint1", "joint1"]
    cases["duplicate input names"] = msg
    return cases


def malformed_inputs() -> dict[str, InputTrajectory]:
    cases = {}
    msg = input_trajectory_to_msg(_input()); msg.data = msg.data[:-1]
    cases["data too short"] = msg
    msg = input_trajectory_to_msg(_input()); msg.num_samples = COUNT + 1
    cases["num_samples disagrees"] = msg
    msg = input_trajectory_to_msg(_input()); msg.data[8] = math.nan
    cases["nan torque"] = msg
    msg = input_trajectory_to_msg(_input()); msg.input_names = ["joint1", "wrist"]
    cases["wrong joint name"] = msg
    msg = input_trajectory_to_msg(_input()); msg.sample_time = -0.01
    cases["negative sample time"] = msg
    return cases


@pytest.mark.parametrize("case", sorted(malformed_references()))
def test_malformed_reference_is_rejected(case):
    with pytest.raises(MessageError):
        reference_from_msg(malformed_references()[case], JOINTS)


@pytest.mark.parametrize("case", sorted(malformed_trial_results()))
def test_malformed_trial_result_is_rejected(case):
    with pytest.raises(MessageError):
        trial_result_from_msg(malformed_trial_results()[case], JOINTS, STATES)


@pytest.mark.parametrize("case", sorted(malformed_inputs()))
def test_malformed_input_trajectory_is_rejected(case):
    with pytest.raises(MessageError):
        input_trajectory_from_msg(malformed_inputs()[case], JOINTS)


def test_channels_are_matched_by_name_not_order():
    trial = _trial(inputs=np.column_stack([np.arange(COUNT), -np.arange(COUNT)]).astype(float))
    shuffled = TrialData(0, "sweep", SAMPLE_TIME, JOINTS[::-1], trial.inputs[:, ::-1],
                         (STATES[2], STATES[0], STATES[3], STATES[1]), trial.states[:, [2, 0, 3, 1]])
    decoded = trial_result_from_msg(trial_result_to_msg(shuffled), JOINTS, STATES)
    np.testing.assert_array_equal(decoded.inputs, trial.inputs)
    np.testing.assert_array_equal(decoded.states, trial.states)
    msg = JointState(name=["joint2", "extra", "joint1"], position=[2.0, 9.0, 1.0], velocity=[20.0, 90.0, 10.0])
    np.testing.assert_array_equal(joint_state_sample(msg, JOINTS), [1.0, 2.0, 10.0, 20.0])
    with pytest.raises(MessageError):
        joint_state_sample(JointState(name=["joint1"], position=[1.0], velocity=[0.0]), JOINTS)
    with pytest.raises(MessageError):
        joint_state_sample(JointState(name=["joint1", "joint2"], position=[1.0], velocity=[0.0, 0.0]), JOINTS)


def test_safety_limits_name_the_violation():
    limits = SafetyLimits(JOINTS, LIMITS, np.array([-2.0, -2.0]), np.array([2.0, 2.0]), 0.1)
    inputs = np.zeros((COUNT, 2)); inputs[12, 1] = -25.5
    assert "joint2 at sample 12" in limits.check_inputs(inputs)
    assert limits.check_inputs(np.clip(inputs, -25.0, 25.0)) is None
    reference = np.array([[0.0, 1.0], [0.5, 1.0]])
    bounds = limits.tracking_bounds(reference, np.array([0.0, 1.0]))
    np.testing.assert_allclose(bounds, [0.6, 0.1])
    assert limits.check_state(1, np.array([0.45, 1.05, 0, 0]), reference[1], bounds) is None
    assert "tracking error" in limits.check_state(1, np.array([-0.2, 1.0, 0, 0]), reference[1], bounds)
    assert "left its range" in limits.check_state(3, np.array([2.1, 1.0, 0, 0]))
    assert "non-finite" in limits.check_state(3, np.array([0.0, math.nan, 0, 0]))
    states = padded_states([np.ones(4), np.array([2.0, math.nan, 0, 0])], 3, 4)
    np.testing.assert_array_equal(states, np.ones((4, 4)))


# ---------------------------------------------------------------------- running nodes
def _wait_for_log(probe: Probe, nodes: NodeProcesses, name: str, text: str, count: int) -> None:
    """Wait until ``text`` appears ``count`` times in a node's log; fail if it appears more."""
    probe.spin_until(lambda: nodes.log(name).count(text) >= count, 20.0)
    assert nodes.log(name).count(text) == count, nodes.log(name)


def test_learner_node_rejects_malformed_messages_without_an_update(tmp_path):
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("learner", "aimole_ros.learner_node")
        inputs, progress, reference_pub, result_pub = learner_counterpart(probe)

        bad_references = malformed_references()
        for count, msg in enumerate(bad_references.values(), start=1):
            reference_pub.publish(msg)
            # Transient-local keeps only the latest sample: send the next once this one is in.
            _wait_for_log(probe, nodes, "learner", "rejected reference", count)
        bad_results = malformed_trial_results()
        for msg in bad_results.values():
            result_pub.publish(msg)  # before any reference: rejected too
        _wait_for_log(probe, nodes, "learner", "rejected trial result", len(bad_results))
        assert inputs == [] and progress == []

        reference = _reference()
        reference_pub.publish(reference_to_msg(reference))
        assert probe.spin_until(lambda: len(inputs) == 1, 30.0), nodes.log("learner")
        first = input_trajectory_from_msg(inputs[0], JOINTS)
        trial = _trial(0, inputs=np.array(first.inputs))
        out_of_sequence = trial_result_to_msg(_trial(1, inputs=np.array(first.inputs)))
        other_reference = trial_result_to_msg(_trial(0, "other", inputs=np.array(first.inputs)))
        short = Reference("sweep", JOINTS, SAMPLE_TIME, reference.positions[:20])
        too_short = trial_result_to_msg(_trial(0, inputs=np.array(first.inputs)[:20]))
        for msg in [*bad_results.values(), out_of_sequence, other_reference, too_short]:
            result_pub.publish(msg)
        reference_pub.publish(reference_to_msg(short))  # a changed motion under a known name
        _wait_for_log(probe, nodes, "learner", "rejected trial result", 2 * len(bad_results) + 3)
        _wait_for_log(probe, nodes, "learner", "rejected reference", len(bad_references) + 1)
        probe.spin_for(0.5)
        assert len(inputs) == 1 and progress == []
        log = nodes.log("learner")
        assert "out of sequence" in log and "'other'" in log
        assert nodes.processes["learner"].poll() is None

        result_pub.publish(trial_result_to_msg(trial))
        assert probe.spin_until(lambda: len(progress) == 1 and len(inputs) == 2, 60.0), nodes.log("learner")
        offline = AIMOLE(reference.positions, OUTPUT_MATRIX, SAMPLE_TIME, input_limits=(-LIMITS, LIMITS))
        offline.observe(offline.next_input(), trial.states)
        assert progress[0].normalized_error == offline.normalized_errors[-1]
        np.testing.assert_array_equal(input_trajectory_from_msg(inputs[1], JOINTS).inputs, offline.next_input())


def test_trial_manager_rejects_malformed_inputs_and_joint_states(tmp_path):
    with NodeProcesses(tmp_path) as nodes, Probe("fake_learner") as probe:
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node", noise_std=0.0)
        references = probe.record(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        input_pub = probe.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        state_pub = probe.publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        progress_pub = probe.publisher(LearningProgress, topics.PROGRESS, topics.PROGRESS_QOS)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node", references=["workspace_sweep"],
                    trials_per_reference=1, duration=DURATION)
        assert probe.spin_until(lambda: len(references) == 1, 30.0), nodes.log("trial_manager")
        wait_for_subscriber(probe, input_pub)
        name = references[0].header.frame_id
        bad_inputs = {
            **malformed_inputs(),
            "unknown reference": input_trajectory_to_msg(_input(0, "nonexistent")),
            "index beyond the trials": input_trajectory_to_msg(_input(4, name)),
            "wrong length for the reference": input_trajectory_to_msg(_input(0, name, np.zeros((30, 2)))),
        }
        for count, (case, msg) in enumerate(bad_inputs.items(), start=1):
            if case in malformed_inputs():
                msg.reference_name = name
            input_pub.publish(msg)
            _wait_for_log(probe, nodes, "trial_manager", "rejected input trajectory", count)
        bad_states = [
            JointState(name=["joint1", "wrist"], position=[0.0, 0.0], velocity=[0.0, 0.0]),
            JointState(name=["joint1", "joint2"], position=[0.0], velocity=[0.0, 0.0]),
            JointState(name=["joint1", "joint1"], position=[0.0, 0.0], velocity=[0.0, 0.0]),
        ]
        wait_for_subscriber(probe, state_pub)
        for msg in bad_states:
            state_pub.publish(msg)
        _wait_for_log(probe, nodes, "trial_manager", "rejected joint state", len(bad_states))
        probe.spin_for(0.5)
        assert results == [] and nodes.processes["trial_manager"].poll() is None
        log = nodes.log("trial_manager")
        assert log.count("rejected input trajectory") == len(bad_inputs)
        assert log.count("rejected joint state") == len(bad_states)

        inputs = 2.0 * np.column_stack([np.sin(np.linspace(0, 3, COUNT)), np.zeros(COUNT)])
        input_pub.publish(input_trajectory_to_msg(_input(0, name, inputs)))
        assert probe.spin_until(lambda: len(results) == 1, 30.0), nodes.log("trial_manager")
        progress_pub.publish(LearningProgress(trial_index=0, reference_name=name))
        trial = trial_result_from_msg(results[0], JOINTS, STATES)
        expected = ScaraArm(ScaraParams(), sample_time=SAMPLE_TIME, noise_std=0.0).run_trial(inputs)
        assert not trial.aborted
        np.testing.assert_allclose(trial.states, expected, rtol=0, atol=1e-12)
        assert nodes.wait("trial_manager", 30.0) == 0


# ---------------------------------------------------------------------- a dead learner
def _read_bag(bag_dir):
    """Messages per topic, decoded by mcap-ros2-support, after checking rosbags opens the bag."""
    with AnyReader([bag_dir]) as reader:
        counts = {connection.topic: connection.msgcount for connection in reader.connections}
    decoded: dict[str, list] = {}
    for path in sorted(bag_dir.glob("*.mcap")):
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, _, message in reader.iter_decoded_messages():
                decoded.setdefault(channel.topic, []).append(message)
    assert {topic: len(messages) for topic, messages in decoded.items()} == {
        topic: count for topic, count in counts.items() if count
    }
    return decoded


def test_killed_learner_makes_the_trial_manager_abort_safely(tmp_path):
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("watcher") as probe:
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir))
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        learner = nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=6)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node", references=["fast_small_circles"],
                    trials_per_reference=6, duration=DURATION, learner_timeout=6.0, recorder_node="recorder")
        # Kill the learner as soon as it has learned from trial 0 (a cheap probe trial), so no
        # slow GP update is ever waited for: the abort can only come from the dead learner.
        assert probe.spin_until(lambda: "trial 0: eps" in nodes.log("learner"), 60.0), nodes.log("learner")
        learner.send_signal(signal.SIGKILL)
        # Whichever comes first ends the wait: learner_timeout (silent) or DDS dropping the dead
        # participant (gone); the abort is what is asserted, not a race between the two.
        assert nodes.wait("trial_manager", 30.0) == 1
        log = nodes.log("trial_manager")
        reason = "learner silent" if "ABORTED: learner silent" in log else "learner gone"
        assert f"ABORTED: {reason}" in log and "zero torque commanded" in log, log
        probe.spin_for(0.5)
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        nodes.wait("recorder", 10.0)

    bag = _read_bag(bag_dir)
    recorded = bag[topics.TRIAL_RESULT]
    # [0, 1] or, if the learner sent the input for trial 1 before it died, [0, 1, 2].
    assert [m.trial_index for m in recorded] == list(range(len(recorded))) and len(recorded) in (2, 3)
    assert [m.aborted for m in recorded] == [False] * (len(recorded) - 1) + [True]
    assert reason in recorded[-1].abort_reason
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    completed = len(recorded) - 1
    commands = bag[topics.EFFORT_COMMANDS]
    # The completed trials' samples, then zero torque (at the abort, and again on exit).
    assert completed * COUNT < len(commands) <= completed * COUNT + 2
    assert all(list(c.data) == [0.0, 0.0] for c in commands[completed * COUNT:])
    assert len(bag[topics.JOINT_STATES]) >= completed * (COUNT + 1)


def test_silent_robot_makes_the_trial_manager_abort(tmp_path):
    with NodeProcesses(tmp_path) as nodes, Probe("fake_learner") as probe:
        sim = nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        references = probe.record(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        input_pub = probe.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node", references=["workspace_sweep"],
                         trials_per_reference=1, duration=DURATION, robot_timeout=1.0)
        assert probe.spin_until(lambda: len(references) == 1, 30.0), nodes.log("trial_manager")
        sim.kill()  # the arm's controller dies before the trial
        sim.wait(timeout=10.0)
        input_pub.publish(input_trajectory_to_msg(_input(0, references[0].header.frame_id)))
        assert probe.spin_until(lambda: len(results) == 1, 30.0), nodes.log("trial_manager")
        assert nodes.wait("trial_manager", 10.0) == 1
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert trial.aborted and trial.abort_reason.startswith("robot silent")
    assert "ABORTED: robot silent" in nodes.log("trial_manager")


def test_a_realtime_tick_needs_a_state_newer_than_the_last_one_used():
    from aimole_ros.freshness import newest_fresh, stale_reason

    assert newest_fresh([], None) is None
    assert newest_fresh([5], None) == 0
    assert newest_fresh([5, 7], 5) == 1
    assert newest_fresh([5, 7], 7) is None  # the same state again: stale
    assert newest_fresh([5, 7, 6], 6) is None  # a stamp that went back is not fresh either
    reason = stale_reason(42, 1_500_000_000, 0.03)
    assert reason.startswith("stale joint state") and "sample 42" in reason and "1.500 s" in reason


def test_a_matched_publishers_report_lists_each_publisher_of_each_topic_once():
    from aimole_ros.matched_publishers import endpoint_id, lists, report_text

    first, second = endpoint_id([1, 15, 255]), endpoint_id([1, 15, 254])
    assert first == "01.0f.ff"
    report = report_text([("/b", first), ("/a", second), ("/b", first), ("/a", first)])
    assert report.splitlines() == [f"/a {second}", f"/a {first}", f"/b {first}"]  # sorted
    assert lists(report, "/a", first) and lists(report, "/a", second) and lists(report, "/b", first)
    assert not lists(report, "/b", second) and not lists(report, "/a", endpoint_id([1, 15]))
    assert not lists(report, "/a", "") and report_text([]) == "" and not lists("", "/a", first)


def test_a_publisher_the_graph_does_not_show_yet_is_not_taken_as_listed():
    """The trial manager's graph may not show the learner's input publisher although DDS has
    matched it (graph and matching are discovered apart): a required topic without a publisher
    on the graph must not pass as "every publisher listed", or the recorder could miss inputs."""
    from aimole_ros.matched_publishers import endpoint_id, lists_every, report_text

    mine, learner = endpoint_id([1, 2]), endpoint_id([3, 4])
    report = report_text([("/commands", mine), ("/inputs", learner)])
    assert lists_every(report, {"/commands": [mine], "/inputs": [learner]})
    assert not lists_every(report, {"/commands": [mine], "/inputs": []})  # not on the graph yet
    assert not lists_every(report, {"/commands": [mine, endpoint_id([5, 6])]})  # one not listed
    assert not lists_every("", {"/commands": [mine]}) and lists_every("", {})


def test_the_graph_guard_names_intruders_forgers_and_a_second_experiment():
    from aimole_ros.guard import foreign_nodes, input_refusal, intruder_reason, other_experiment

    publishers = [("trial_manager", "/"), ("watchdog", "/"), ("intruder", "/"), ("x", "/rig2")]
    assert foreign_nodes(publishers, ["trial_manager", "watchdog"]) == ["/intruder", "/rig2/x"]
    assert foreign_nodes(publishers[:2], ["trial_manager", "watchdog"]) == []
    not_yet_known = [("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_")]
    assert foreign_nodes(not_yet_known, ["trial_manager"]) == []
    assert "/intruder" in intruder_reason("/effort_controller/commands", ["/intruder"])
    key = ("sweep", 1)
    assert input_refusal("id", "id", key, key) is None
    assert input_refusal("", "", key, key) is None  # no id set: only the sequence is checked
    assert "not this experiment's" in input_refusal("other", "id", key, key)
    assert "out of sequence" in input_refusal("id", "id", ("sweep", 2), key)
    assert "out of sequence" in input_refusal("id", "id", key, None)
    own = ("trial_manager", "/")
    alone = [own, ("learner", "/"), ("recorder", "/")]
    assert other_experiment(alone, own, "learner", [("learner", "/")]) is None
    assert "another trial manager" in other_experiment(alone + [own], own, "learner", [])
    two_learners = [("learner", "/"), ("learner", "/")]
    assert "2 learners" in other_experiment(alone, own, "learner", two_learners)


def test_the_watchdogs_zero_notice_names_the_trial_it_voids():
    assert parse_zero_notice(zero_notice(3, "needle path")) == ("needle path", 3)
    for text in ("", "3", "x workspace_sweep", "-1 workspace_sweep", "3 "):
        assert parse_zero_notice(text) is None, text
