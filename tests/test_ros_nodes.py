"""The learner and trial-manager nodes, each as a real process talking DDS on loopback.

The independent truths: an ``AIMOLE`` run offline on the same data (the node must be a thin
adapter: the same numbers), the simulated arm run offline (``ScaraArm.run_trial``) and the
forward kinematics for the needle-tip error.
"""

from __future__ import annotations

import numpy as np
import pytest
from aimole_core import AIMOLE
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from scara_task import forward_kinematics, reference_motions
from sim_scara import OUTPUT_MATRIX, ScaraArm, ScaraParams
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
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
from ros_harness import (
    DURATION,
    JOINTS,
    SAMPLE_TIME,
    STATES,
    NodeProcesses,
    Probe,
    arm_trial,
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
        inputs = probe.record(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        progress = probe.record(LearningProgress, topics.PROGRESS, topics.PROGRESS_QOS)
        configs = probe.record(String, topics.LEARNER_CONFIG, topics.LATCHED_QOS)
        reference_pub = probe.publisher(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        result_pub = probe.publisher(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        wait_for_subscriber(probe, reference_pub)
        wait_for_subscriber(probe, result_pub)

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

        # The same reference again changes nothing; a new name starts a fresh learner.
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


def _run_manager(tmp_path, inputs_for_trials, trials, timing="lockstep", laws=None, **manager_parameters):
    """Sim + trial manager, the probe playing the learner; returns (exit code, probe records, log).
    ``laws``: a feedback law (or None) per trial, sent with its input."""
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


def test_trial_manager_refuses_an_input_above_the_torque_limit(tmp_path):
    count = int(round(DURATION / SAMPLE_TIME))
    too_strong = _smooth_input(2.0, count)
    too_strong[10, 1] = 30.0  # joint 2 can deliver 25 N m
    code, reference, results, commands, log = _run_manager(tmp_path, [too_strong], trials=1)
    assert code == 1
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert trial.aborted and "exceeds the limit" in trial.abort_reason and "joint2" in trial.abort_reason
    assert all(list(c.data) == [0.0, 0.0] for c in commands)  # nothing but zero torque was sent
