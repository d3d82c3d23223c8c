"""The learner and trial-manager nodes, each as a real process talking DDS on loopback.

The independent truths: an ``AIMOLE`` run offline on the same data (the node must be a thin
adapter: the same numbers), the simulated arm run offline (``ScaraArm.run_trial``) and the
forward kinematics for the needle-tip error.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest
from aimole_core import AIMOLE
from aimole_core.rollout import rollout
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from scara_task import forward_kinematics, reference_motions
from sim_scara import OUTPUT_MATRIX, ScaraArm, ScaraParams
from std_msgs.msg import Empty, Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import peers, topics
from aimole_ros.recorded_experiment import RecordedExperiment
from aimole_ros.conversions import (
    InputTrajectoryData,
    Reference,
    TrialData,
    input_trajectory_from_msg,
    input_trajectory_to_msg,
    learner_config_from_msg,
    reference_from_msg,
    reference_to_msg,
    trial_result_from_msg,
    trial_result_to_msg,
)
from aimole_ros.bag import message_class
from aimole_ros.matched_publishers import endpoint_id, lists, node_publishers
from ros_harness import (
    COUNT,
    DURATION,
    LOADED_STALE_LIMIT,
    JOINTS,
    SAMPLE_TIME,
    STATES,
    NodeProcesses,
    Probe,
    arm_trial,
    learner_counterpart,
    wait_for_subscriber,
)
from ros_harness import TORQUE_LIMITS as LIMITS
from ros_harness import short_reference as _reference

pytestmark = pytest.mark.timeout(120)


def _offline_learner(reference: Reference, seed: int = 0) -> AIMOLE:
    return AIMOLE(reference.positions, OUTPUT_MATRIX, SAMPLE_TIME, input_limits=(-LIMITS, LIMITS), seed=seed)


def _trial(reference: Reference, index: int, inputs: np.ndarray) -> TrialData:
    """A trial on the offline arm, reported with reversed name order (receivers match names)."""
    trial = arm_trial(index, reference.name, inputs)
    return TrialData(
        index, reference.name, SAMPLE_TIME, JOINTS[::-1], inputs[:, ::-1], STATES[::-1], trial.states[:, ::-1]
    )


def test_learner_node_answers_like_aimole_offline(tmp_path):
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("learner", "aimole_ros.learner_node", seed=3)
        configs = probe.record(String, topics.LEARNER_CONFIG, topics.LATCHED_QOS)
        inputs, progress, reference_pub, result_pub = learner_counterpart(probe)

        reference = _reference("sweep_a")
        reference_pub.publish(reference_to_msg(reference))
        assert probe.spin_until(lambda: len(inputs) >= 1, 30.0), nodes.log("learner")
        first = input_trajectory_from_msg(inputs[0], JOINTS)
        offline = _offline_learner(reference, seed=3)
        np.testing.assert_array_equal(first.inputs, offline.next_input())
        assert (first.trial_index, first.reference_name, first.mode) == (0, "sweep_a", offline.mode)

        trial = _trial(reference, 0, first.inputs)
        result_pub.publish(trial_result_to_msg(trial))
        assert probe.spin_until(lambda: len(progress) >= 1 and len(inputs) >= 2, 60.0), nodes.log("learner")
        offline.observe(np.asarray(first.inputs), trial_result_from_msg(trial_result_to_msg(trial), JOINTS, STATES).states)
        report = progress[0]
        assert (report.trial_index, report.reference_name) == (0, "sweep_a")
        assert report.normalized_error == pytest.approx(offline.normalized_errors[-1], abs=0.0)
        measured_q = trial_result_from_msg(trial_result_to_msg(trial), JOINTS, STATES).states[1:, :2]
        tip_error = np.linalg.norm(
            forward_kinematics(measured_q) - forward_kinematics(reference.positions), axis=1
        )
        assert report.tip_rms_mm == pytest.approx(1e3 * np.sqrt(np.mean(tip_error**2)), rel=1e-12)
        assert report.tip_max_mm == pytest.approx(1e3 * tip_error.max(), rel=1e-12)
        assert report.compute_time >= 0.0
        second = input_trajectory_from_msg(inputs[1], JOINTS)
        assert second.trial_index == 1
        np.testing.assert_array_equal(second.inputs, offline.next_input())

        # The configuration needed to re-run the learner offline is on the bag topics.
        assert probe.spin_until(lambda: len(configs) >= 1, 10.0)
        config = learner_config_from_msg(configs[-1])
        assert config.seed == 3 and config.input_limits == (tuple(-LIMITS), tuple(LIMITS))

        # The same reference message again changes nothing; a new name starts a fresh learner.
        reference_pub.publish(reference_to_msg(reference))
        probe.spin_for(1.0)
        assert len(inputs) == 2
        circles = _reference("circles_b", "fast_small_circles")
        reference_pub.publish(reference_to_msg(circles))
        assert probe.spin_until(lambda: len(inputs) >= 3, 30.0), nodes.log("learner")
        fresh = input_trajectory_from_msg(inputs[2], JOINTS)
        assert (fresh.reference_name, fresh.trial_index) == ("circles_b", 0)
        np.testing.assert_array_equal(fresh.inputs, _offline_learner(circles, seed=3).next_input())
        assert nodes.processes["learner"].poll() is None


def _sent_input(probe: Probe, nodes: NodeProcesses, inputs: list, index: int) -> np.ndarray:
    """The learner node's input for trial ``index``, once it arrived."""
    assert probe.spin_until(lambda: len(inputs) > index, 60.0), nodes.log("learner")
    sent = input_trajectory_from_msg(inputs[index], JOINTS)
    assert sent.trial_index == index
    return np.asarray(sent.inputs)


LEARNING_TRIALS = 5  # one probe, then four updates


def test_learner_node_skips_an_aborted_trial_like_an_offline_aimole_that_never_saw_it(tmp_path):
    aborted_index = 2  # a learning trial: the step from it would differ
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("learner", "aimole_ros.learner_node", seed=3)
        inputs, progress, reference_pub, result_pub = learner_counterpart(probe)
        reference = _reference("sweep_a")
        reference_pub.publish(reference_to_msg(reference))
        offline = _offline_learner(reference, seed=3)
        for index in range(LEARNING_TRIALS):
            sent = _sent_input(probe, nodes, inputs, index)
            np.testing.assert_array_equal(sent, offline.next_input())
            if index == aborted_index:  # first a run of this input that the trial manager cut
                # the previous trial's progress travels on another topic than this input and
                # may arrive after it: counted first, so that the count below means "nothing new"
                assert probe.spin_until(lambda: len(progress) == index, 30.0), nodes.log("learner")
                cut = arm_trial(index + 100, reference.name, sent)  # other noise than the rerun's
                result_pub.publish(trial_result_to_msg(TrialData(
                    index, reference.name, SAMPLE_TIME, JOINTS, cut.inputs, STATES, cut.states,
                    aborted=True, abort_reason="tracking error (test); padded with the last state")))
                assert probe.spin_until(lambda: "not learning from it" in nodes.log("learner"), 30.0), \
                    nodes.log("learner")
                assert len(inputs) == index + 1 and len(progress) == index  # it answered nothing
            trial = arm_trial(index, reference.name, sent)
            result_pub.publish(trial_result_to_msg(trial))
            offline.observe(sent, trial_result_from_msg(trial_result_to_msg(trial), JOINTS, STATES).states)
        assert probe.spin_until(lambda: len(progress) >= LEARNING_TRIALS, 60.0), nodes.log("learner")
        assert [m.trial_index for m in progress] == list(range(LEARNING_TRIALS))
        assert [m.normalized_error for m in progress] == offline.normalized_errors
        np.testing.assert_array_equal(_sent_input(probe, nodes, inputs, LEARNING_TRIALS), offline.next_input())
        assert offline.phase == "learning" and nodes.processes["learner"].poll() is None


def _finite_difference_operator(model, x0: np.ndarray, u: np.ndarray, step: float = 1e-4) -> np.ndarray:
    """``P = d y_hat / d u`` of the model's open-loop roll-out by central differences (one batch),
    rows and columns in time-major order (sample, output) and (sample, input).

    The roll-out rounds at about 1e-11 relative (aimole_core.rollout), so a 1e-6 N m step would
    leave 1e-5 of noise in ``P``; 1e-4 N m keeps both rounding and truncation below 1e-6 here."""
    count, num_inputs = u.shape
    directions = np.eye(count * num_inputs).reshape(-1, count, num_inputs)
    batch = np.concatenate([u + step * directions, u - step * directions])
    states = rollout(model, x0, batch)[0]
    outputs = states[:, 1:] @ OUTPUT_MATRIX.T
    half = len(directions)
    return ((outputs[:half] - outputs[half:]) / (2 * step)).reshape(half, -1).T


def _block_norm_weights(p: np.ndarray, num_outputs: int, num_inputs: int) -> tuple[np.ndarray, np.ndarray]:
    """The paper's autonomous weights from dense block rows and columns of ``P``."""
    w = np.array([1.0 / np.linalg.norm(p[o::num_outputs], 2) for o in range(num_outputs)])
    s = np.array([np.linalg.norm(p[:, r::num_inputs], 2) for r in range(num_inputs)])
    return w, s


def test_learner_node_in_paper_mode_takes_the_closed_form_norm_optimal_step(tmp_path):
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("learner", "aimole_ros.learner_node", seed=3, mode="paper")
        inputs, progress, reference_pub, result_pub = learner_counterpart(probe)
        reference = _reference("sweep_a")
        reference_pub.publish(reference_to_msg(reference))
        offline = AIMOLE(reference.positions, OUTPUT_MATRIX, SAMPLE_TIME, input_limits=(-LIMITS, LIMITS),
                         mode="paper", seed=3)
        steps = 0
        for index in range(LEARNING_TRIALS):
            sent = _sent_input(probe, nodes, inputs, index)
            trial = arm_trial(index, reference.name, sent)
            states = trial_result_from_msg(trial_result_to_msg(trial), JOINTS, STATES).states
            result_pub.publish(trial_result_to_msg(trial))
            offline.observe(sent, states)  # the model the node fits from the same trials
            if offline.phase != "learning" or offline.last_report.constrained:
                continue
            # u_(j+1) = u_j + (P^T W P + S)^-1 P^T W e_j: lambda 1, P of the model's roll-out
            p = _finite_difference_operator(offline.model, states[0], sent)
            w, s = _block_norm_weights(p, 2, 2)
            big_w, big_s = np.kron(np.eye(COUNT), np.diag(w)), np.kron(np.eye(COUNT), np.diag(s))
            error = (reference.positions - states[1:] @ OUTPUT_MATRIX.T).ravel()
            step = np.linalg.solve(p.T @ big_w @ p + big_s, p.T @ big_w @ error).reshape(COUNT, 2)
            np.testing.assert_allclose(_sent_input(probe, nodes, inputs, index + 1), sent + step,
                                       rtol=0, atol=1e-4 * np.abs(step).max())
            steps += 1
        assert steps >= 2, "the closed form was compared on fewer than two unconstrained steps"


def _recorded_inputs(bag_dir) -> list[int]:
    """Trial indices of the inputs in the closed splits of a bag being recorded."""
    try:
        experiment = RecordedExperiment.from_bag(bag_dir)
    except (FileNotFoundError, ValueError):  # no split closed yet, or none with an input
        return []
    record = experiment.references.get("sweep_a")
    return [] if record is None else [data.trial_index for data in record.inputs]


def test_a_recorder_matched_late_still_records_every_input_of_the_learner(tmp_path):
    """DDS pairs the learner with the recorder on its own schedule: a recorder that matches only
    after the learner sent two inputs (here: started then) records both."""
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("learner", "aimole_ros.learner_node", seed=3)
        inputs, progress, reference_pub, result_pub = learner_counterpart(probe)
        reference = _reference("sweep_a")
        reference_pub.publish(reference_to_msg(reference))
        first = _sent_input(probe, nodes, inputs, 0)
        result_pub.publish(trial_result_to_msg(arm_trial(0, reference.name, first)))
        _sent_input(probe, nodes, inputs, 1)
        # short splits: the bag on disk shows what the recorder received so far
        recorder = nodes.start_node("recorder", "aimole_ros.recorder_node",
                                    bag_dir=str(tmp_path / "bag"), split_period=0.1)
        assert probe.spin_until(lambda: _recorded_inputs(tmp_path / "bag") == [0, 1], 60.0), \
            (_recorded_inputs(tmp_path / "bag"), nodes.log("recorder"))
        recorder.send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0, nodes.log("recorder")
    recorded = RecordedExperiment.from_bag(tmp_path / "bag").references["sweep_a"].inputs
    assert [data.trial_index for data in recorded] == [0, 1]
    np.testing.assert_array_equal(recorded[0].inputs, first)


def _run_manager(tmp_path, inputs_for_trials, trials, timing="lockstep", laws=None, refused=None,
                 **manager_parameters):
    """Sim + trial manager, the probe playing the learner; returns (exit code, probe records, log).

    ``laws``: a feedback law (or None) per trial, sent with its input. ``refused``: an input for
    trial 0 sent first, which the trial manager must ignore.
    """
    if timing == "realtime":
        manager_parameters.setdefault("stale_state_limit", LOADED_STALE_LIMIT)
    with NodeProcesses(tmp_path) as nodes, Probe("fake_learner") as probe:
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node", noise_std=0.0, mode=timing)
        references = probe.record(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        commands = probe.record(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        input_pub = probe.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        progress_pub = probe.publisher(LearningProgress, topics.PROGRESS, topics.PROGRESS_QOS)
        nodes.start_node(
            "trial_manager", "aimole_ros.trial_manager_node", references=["workspace_sweep"],
            trials_per_reference=trials, duration=DURATION, timing=timing, **manager_parameters,
        )
        assert probe.spin_until(lambda: len(references) >= 1, 30.0), nodes.log("trial_manager")
        reference = reference_from_msg(references[0], JOINTS)
        if refused is not None:
            wait_for_subscriber(probe, input_pub)
            input_pub.publish(input_trajectory_to_msg(
                InputTrajectoryData(0, reference.name, JOINTS, SAMPLE_TIME, refused, "test", 0)))
            assert probe.spin_until(lambda: "ignored input trajectory" in nodes.log("trial_manager"),
                                    30.0), nodes.log("trial_manager")
        for index, inputs in enumerate(inputs_for_trials):
            law = None if laws is None else laws[index]
            input_pub.publish(input_trajectory_to_msg(
                InputTrajectoryData(index, reference.name, JOINTS, SAMPLE_TIME, inputs, "test", 0,
                                    law, STATES if law is not None else ())
            ))
            if not probe.spin_until(lambda: len(results) > index, 30.0):
                break
            progress_pub.publish(LearningProgress(trial_index=index, reference_name=reference.name))
        code = nodes.wait("trial_manager", 30.0)
        probe.spin_for(0.5)
        return code, reference, results, commands, nodes.log("trial_manager")


def _smooth_input(scale: float, count: int) -> np.ndarray:
    t = np.arange(count) * SAMPLE_TIME
    return scale * np.column_stack([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t)])


def test_trial_manager_runs_lockstep_trials_exactly_like_the_arm(tmp_path):
    count = int(round(DURATION / SAMPLE_TIME))
    trial_inputs = [_smooth_input(2.0, count), _smooth_input(-3.0, count)]
    code, reference, results, commands, log = _run_manager(tmp_path, trial_inputs, trials=2)
    assert code == 0, log
    np.testing.assert_array_equal(reference.positions, reference_motions(SAMPLE_TIME, DURATION)["workspace_sweep"])
    assert len(results) == 2
    for index, inputs in enumerate(trial_inputs):
        trial = trial_result_from_msg(results[index], JOINTS, STATES)
        assert not trial.aborted and trial.trial_index == index
        np.testing.assert_array_equal(trial.inputs, inputs)
        expected = ScaraArm(ScaraParams(), sample_time=SAMPLE_TIME, noise_std=0.0).run_trial(inputs)
        np.testing.assert_allclose(trial.states, expected, rtol=0, atol=1e-12)
    assert len(commands) >= 2 * count  # one command per sample (plus zero torque at the end)
    assert list(commands[-1].data) == [0.0, 0.0]


def test_a_realtime_trial_manager_waits_for_joint_states_not_only_for_a_publisher(tmp_path):
    """A matched joint-state publisher that sends nothing (on a rig a killed driver's publisher,
    which stays on the graph for DDS's lease; here a lockstep simulator, which sends a state
    only when commanded or reset) is no arm streaming: a realtime trial manager does not start."""
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node", mode="lockstep")
        # its one unsolicited state goes out at start-up, before the trial manager exists
        assert probe.spin_until(lambda: "scara_sim ready" in nodes.log("scara_sim"), 60.0)
        nodes.start_node("learner", "aimole_ros.learner_node")
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                         references=["workspace_sweep"], trials_per_reference=1, duration=DURATION,
                         timing="realtime", startup_timeout=5.0)
        assert nodes.wait("trial_manager", 60.0) == 2, nodes.log("trial_manager")
        assert "no joint state publisher after 5.0 s: not starting" in nodes.log("trial_manager")


def _refused_start(nodes: NodeProcesses, peer: Probe, **manager_parameters) -> str:
    """Start the arm, the learner and a trial manager that must wait for ``peer`` (a probe in
    the part of the recorder or the watchdog, reporting no matched publisher); return the trial
    manager's log once it exited with code 2 (the peers never became ready), having commanded
    no torque."""
    commands = peer.record(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
    nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
    nodes.start_node("learner", "aimole_ros.learner_node")
    nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                     references=["workspace_sweep"], trials_per_reference=1, duration=DURATION,
                     startup_timeout=5.0, **manager_parameters)
    manager = nodes.processes["trial_manager"]
    peer.spin_until(lambda: manager.poll() is not None, 60.0)  # collects any command
    assert nodes.wait("trial_manager", 1.0) == 2, nodes.log("trial_manager")
    assert not any(any(c.data) for c in commands)
    return nodes.log("trial_manager")


def test_a_trial_manager_streams_nothing_before_its_watchdog_watches_its_command_publisher(tmp_path):
    """A watchdog that DDS has not matched with the trial manager's command publisher (here a
    probe named ``watchdog`` whose report lists no publisher) would never hear of its death:
    with ``watchdog_node`` set the trial manager does not start, and commands nothing."""
    with NodeProcesses(tmp_path) as nodes, Probe("watchdog") as watchdog:
        watchdog.publisher(String, topics.WATCHDOG_WATCHING, topics.LATCHED_QOS).publish(String(data=""))
        log = _refused_start(nodes, watchdog, watchdog_node="watchdog")
    assert "no watchdog node 'watchdog' watching the command publisher after 5.0 s: not starting" in log


def test_the_watchdog_reports_the_command_publishers_its_watch_is_matched_with(tmp_path):
    """Its report lists a publisher with the trial manager's QoS, not one whose QoS its watch
    cannot match (no liveliness lease offered), nor its own."""
    with NodeProcesses(tmp_path) as nodes, Probe("streamer") as probe:
        reports = probe.record(String, topics.WATCHDOG_WATCHING, topics.LATCHED_QOS)
        streamer = probe.publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.COMMAND_QOS)
        probe.publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)  # no lease
        nodes.start_node("watchdog", "aimole_ros.watchdog_node")
        # the watchdog's subscription matched: the streamer's endpoint is on the probe's graph
        wait_for_subscriber(probe, streamer, 60.0)
        mine = [endpoint_id(info.endpoint_gid) for info in
                probe.node.get_publishers_info_by_topic(topics.EFFORT_COMMANDS)
                if info.node_name == "streamer" and info.qos_profile.liveliness_lease_duration
                == topics.COMMAND_QOS.liveliness_lease_duration]
        assert len(mine) == 1
        assert probe.spin_until(lambda: reports and lists(reports[-1].data, topics.EFFORT_COMMANDS, mine[0]),
                                30.0), \
            nodes.log("watchdog")
        assert reports[-1].data.splitlines() == [f"{topics.EFFORT_COMMANDS} {mine[0]}"], nodes.log("watchdog")


def test_a_trial_manager_streams_nothing_before_the_recorder_is_matched_with_its_publishers(tmp_path):
    """A recorder that subscribes to every topic but is not matched with the trial manager's and
    the learner's publishers (here a probe named ``recorder`` whose report lists none) would
    miss their messages: with ``recorder_node`` set the trial manager does not start."""
    with NodeProcesses(tmp_path) as nodes, Probe("recorder") as recorder:
        for topic, (msg_type, qos) in topics.EXPERIMENT_TOPICS.items():
            if topic != topics.EFFORT_COMMANDS:  # recorded by _refused_start
                recorder.record(message_class(msg_type), topic, qos)
        recorder.publisher(Empty, topics.RECORDER_ALIVE, topics.RECORDER_ALIVE_QOS)  # alive
        recorder.publisher(String, topics.RECORDER_MATCHED, topics.LATCHED_QOS).publish(String(data=""))
        log = _refused_start(nodes, recorder, recorder_node="recorder")
    # the refusal says what is missing: the report lists none of the publishers that matter
    assert (f"no recorder node 'recorder' (its report on {topics.RECORDER_MATCHED} does not list the "
            f"publishers on ") in log and "after 5.0 s: not starting" in log
    for topic in (topics.EFFORT_COMMANDS, topics.INPUT_TRAJECTORY, topics.REFERENCE, topics.TRIAL_RESULT):
        assert topic in log.split("does not list the publishers on ", 1)[1].splitlines()[0]


class _Waiting(peers.PeerChecks):
    """The peer wait of a trial manager on a clock of its own: each spin takes a second, and
    ``missing`` says what is missing until ``ready_after`` seconds have passed."""

    def __init__(self, ready_after: float, startup_timeout: float) -> None:
        self.now, self.ready_after, self.startup_timeout = 0.0, ready_after, startup_timeout
        self.logged: list[str] = []

    def missing_peer(self) -> str | None:
        return "recorder node 'recorder' (no live heartbeat)" if self.now < self.ready_after else None

    def spin_until(self, done, timeout: float) -> bool:
        deadline = self.now + timeout
        while not done():
            if self.now >= deadline:
                return False
            self.now += 1.0
        return True

    def get_logger(self):
        return type("Logger", (), {"info": lambda _, text: self.logged.append(text)})()


@pytest.mark.parametrize("ready_after, missing, logs", [
    (25.0, None, 2),  # at 10 and 20 s, then ready
    (1e9, "recorder node 'recorder' (no live heartbeat)", 6)])  # at 10 .. 60 s, then given up
def test_the_peer_wait_logs_what_is_missing_every_ten_seconds(monkeypatch, ready_after, missing, logs):
    node = _Waiting(ready_after, startup_timeout=60.0)
    monkeypatch.setattr(peers.time, "monotonic", lambda: node.now)
    assert node.wait_for_peers() == missing
    assert len(node.logged) == logs
    assert node.logged[0] == ("waiting for the recorder node 'recorder' (no live heartbeat) "
                              "(10 s of startup_timeout 60.0 s)")


def test_a_trial_manager_with_a_recorder_refuses_a_learner_name_it_cannot_find(tmp_path):
    """With ``recorder_node`` set the recorder must be matched with the learner's inputs, and the
    learner is found by ``learner_node``: a wrong name is refused, naming the parameter, rather
    than a bag recorded without the learner's inputs."""
    with NodeProcesses(tmp_path) as nodes, Probe() as probe:
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(tmp_path / "bag"))
        log = _refused_start(nodes, probe, recorder_node="recorder", learner_node="other_learner")
    assert (f"no learner node 'other_learner' publishing {topics.INPUT_TRAJECTORY} (parameter "
            "learner_node) after 5.0 s: not starting") in log


def test_the_recorder_reports_the_publishers_its_subscriptions_are_matched_with(tmp_path):
    """Its report lists, per topic, the publishers of other nodes it is matched with."""
    with NodeProcesses(tmp_path) as nodes, Probe("publisher") as probe:
        reports = probe.record(String, topics.RECORDER_MATCHED, topics.LATCHED_QOS)
        inputs = probe.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.INPUT_QOS)
        references = probe.publisher(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(tmp_path / "bag"))
        for publisher in (inputs, references):
            wait_for_subscriber(probe, publisher, 60.0)
        expected = sorted(f"{topic} {endpoint}" for topic in (topics.INPUT_TRAJECTORY, topics.REFERENCE)
                          for endpoint in node_publishers(probe.node, topic, "publisher"))
        assert len(expected) == 2
        assert probe.spin_until(lambda: reports and reports[-1].data.splitlines() == expected, 30.0), \
            (reports[-1].data if reports else "no report", nodes.log("recorder"))
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0


def test_trial_manager_runs_realtime_trials_at_the_sample_rate(tmp_path):
    count = int(round(DURATION / SAMPLE_TIME))
    inputs = _smooth_input(2.0, count)
    code, reference, results, commands, log = _run_manager(tmp_path, [inputs], trials=1, timing="realtime")
    assert code == 0, log
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert not trial.aborted and trial.states.shape == (count + 1, 4)
    expected = ScaraArm(ScaraParams(), sample_time=SAMPLE_TIME, noise_std=0.0).run_trial(inputs)
    # Wall-clock sampling jitters by a sample or two; the motion must still be the same one.
    assert np.max(np.abs(trial.states[:, :2] - expected[:, :2])) < 0.2 * np.ptp(expected[:, :2]) + 1e-3
    assert list(commands[-1].data) == [0.0, 0.0]


def test_trial_manager_aborts_an_unsafe_trial_with_zero_torque(tmp_path):
    count = int(round(DURATION / SAMPLE_TIME))
    shove = np.column_stack([np.full(count, 60.0), np.full(count, -25.0)])  # full torque, no brake
    code, reference, results, commands, log = _run_manager(tmp_path, [shove], trials=2, tracking_error_margin=0.05)
    assert code == 1
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    cause = "tracking error" if "tracking error" in trial.abort_reason else "left its range"
    assert trial.aborted and cause in trial.abort_reason
    assert "ABORTED" in log and cause in log
    applied = int(trial.abort_reason.split("applied ")[1].split(" of")[0])
    assert 0 < applied < count
    np.testing.assert_array_equal(trial.inputs[applied:], 0.0)  # padded as the reason says
    assert list(commands[-1].data) == [0.0, 0.0]
    assert len(results) == 1  # the experiment stopped


def test_trial_manager_ignores_an_input_above_the_torque_limit_and_runs_the_next(tmp_path):
    count = int(round(DURATION / SAMPLE_TIME))
    good = _smooth_input(2.0, count)
    too_strong = good.copy()
    too_strong[10, 1] = 30.0  # joint 2 can deliver 25 N m
    code, reference, results, commands, log = _run_manager(tmp_path, [good], trials=1, refused=too_strong)
    assert code == 0, log
    assert "ignored input trajectory" in log and "exceeds the limit" in log and "joint2" in log
    assert len(results) == 1
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert not trial.aborted
    np.testing.assert_array_equal(trial.inputs, good)  # the refused one was never applied
    assert not any(np.array_equal(c.data, too_strong[10]) for c in commands)
