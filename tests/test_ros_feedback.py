"""Feedback AI-MOLE through ROS 2: the law in the input message, its application by the trial
manager, ``aimole experiment --feedback`` and ``aimole replay --verify`` of its bag.

Independent truths: the law written out by hand here (``u = clip(u_ff + clip(-K dx, +-c),
+-limits)`` in numpy), the simulated arm run offline with the same law
(``ScaraArm.run_trial(u, feedback=law)``), and the bag read back with ``rosbags``.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import numpy as np
import pytest
from aimole_core import FeedbackLaw
from aimole_msgs.msg import InputTrajectory
from rosbags.highlevel import AnyReader
from scara_task import ArmSpec, ReferenceFileError, reference_motions
from sim_scara import ScaraArm, ScaraParams
from std_msgs.msg import String

from aimole_ros.conversions import (InputTrajectoryData, LearnerConfig, MessageError,
                                    input_trajectory_from_msg, input_trajectory_to_msg,
                                    learner_config_from_msg, learner_config_to_msg,
                                    trial_result_from_msg)
from aimole_ros.execute import execution_settings
from aimole_ros.experiment import ExperimentSettings, experiment_environment
from aimole_ros.feedback_streaming import PLAUSIBLE_RESOLUTION, TrialTorques, feedback_refusal
from aimole_ros.learned import (LAW_SUFFIX, LearnedInput, learned_input, read_learned_input,
                                read_learned_law, write_learned_input, write_learned_law)
from aimole_ros.learner_node import learner_config
from aimole_ros.recorded_experiment import RecordedExperiment
from aimole_ros.replay import verify_experiment
from aimole_ros.rig import default_parameter_file
from aimole_ros.safety import SafetyLimits
from ros_harness import COUNT, DURATION, JOINTS, SAMPLE_TIME, STATES, TORQUE_LIMITS
from test_ros_nodes import _run_manager

ARM = ArmSpec()
LIMITS = SafetyLimits(JOINTS, TORQUE_LIMITS, np.array(ARM.joint_lower), np.array(ARM.joint_upper), 0.5)
MOTION = "workspace_sweep"  # what the trial manager runs in _run_manager


def _reference_states(offset=(0.0, 0.0)) -> np.ndarray:
    """``[q, q']`` along the trial manager's motion (row 0 the home pose), positions shifted."""
    q = reference_motions(SAMPLE_TIME, DURATION)[MOTION] + np.asarray(offset)
    states = np.zeros((q.shape[0] + 1, 4))
    states[0] = ScaraArm().initial_state
    states[1:, :2] = q
    states[1:, 2:] = np.gradient(q, SAMPLE_TIME, axis=0)
    return states


def _pd_law(stiffness, damping, target, feedforward, correction_limit=None, limits=None) -> FeedbackLaw:
    gains = np.zeros((feedforward.shape[0], 2, 4))
    gains[:, [0, 1], [0, 1]] = stiffness
    gains[:, [0, 1], [2, 3]] = damping
    return FeedbackLaw(gains, target, feedforward, limits, correction_limit=correction_limit)


def _by_hand(law: FeedbackLaw, states: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """``clip(u_ff + clip(-K_n (x_n - x_pred_n), lo_n, hi_n), +-limits)`` for every sample: the
    window ``+-c`` widened to reach the fallback input ``a_n`` if the law has one."""
    correction = -np.einsum("nrm,nm->nr", law.gains, states[:-1] - law.states[:-1])
    if law.correction_limit is not None:
        back = (np.zeros_like(law.feedforward) if law.fallback_input is None
                else law.fallback_input - law.feedforward)
        correction = np.clip(correction, np.minimum(back, 0.0) - law.correction_limit,
                             np.maximum(back, 0.0) + law.correction_limit)
    return np.clip(law.feedforward + correction, -limits, limits)


def _law_of(msg, count: int, gains: np.ndarray, feedforward: np.ndarray) -> FeedbackLaw:
    """The law of a recorded ``InputTrajectory``, decoded by hand from its flat fields."""
    limit, fallback = (np.array(msg.feedback_correction_limit), np.array(msg.feedback_fallback))
    return FeedbackLaw(gains, np.array(msg.feedback_states).reshape(count + 1, 4), feedforward,
                       correction_limit=limit if limit.size else None,
                       fallback_input=fallback.reshape(count, 2) if fallback.size else None)


# -- the law in the message ------------------------------------------------------------------

def _distinct_law(count: int = 3) -> FeedbackLaw:
    """A law whose every number is different, so a wrong reordering shows."""
    gains = np.arange(count * 2 * 4, dtype=float).reshape(count, 2, 4) + 0.5
    states = 100.0 + np.arange((count + 1) * 4, dtype=float).reshape(count + 1, 4)
    return FeedbackLaw(gains, states, np.arange(count * 2, dtype=float).reshape(count, 2),
                       correction_limit=np.array([3.0, 4.0]),
                       fallback_input=-np.arange(count * 2, dtype=float).reshape(count, 2) - 7.0)


def test_the_law_travels_in_the_input_message_matched_by_name():
    law = _distinct_law()
    sent = InputTrajectoryData(2, "motion", JOINTS, SAMPLE_TIME, law.feedforward, "predictive", 1,
                               law, STATES)
    msg = input_trajectory_to_msg(sent)
    assert list(msg.feedback_state_names) == list(STATES) and len(msg.feedback_gains) == 3 * 2 * 4
    # a receiver with the joints the other way round gets every number in its own order
    joints, states = JOINTS[::-1], STATES[1::-1] + STATES[:1:-1]
    got = input_trajectory_from_msg(msg, joints, states)
    assert got.state_names == states
    for n in range(3):
        for r, joint in enumerate(joints):
            for m, state in enumerate(states):
                assert got.feedback.gains[n, r, m] == law.gains[n, JOINTS.index(joint), STATES.index(state)]
    np.testing.assert_array_equal(got.feedback.states, law.states[:, [STATES.index(s) for s in states]])
    np.testing.assert_array_equal(got.feedback.correction_limit, [4.0, 3.0])
    np.testing.assert_array_equal(got.feedback.fallback_input, law.fallback_input[:, ::-1])
    np.testing.assert_array_equal(got.feedback.feedforward, got.inputs)


def test_an_input_without_a_law_has_empty_feedback_fields_and_stays_feedforward_only():
    inputs = np.ones((4, 2))
    msg = input_trajectory_to_msg(InputTrajectoryData(0, "m", JOINTS, SAMPLE_TIME, inputs, "x", 0))
    assert not (msg.feedback_state_names or len(msg.feedback_gains) or len(msg.feedback_states)
                or len(msg.feedback_correction_limit) or len(msg.feedback_fallback))
    data = input_trajectory_from_msg(msg, JOINTS, STATES)
    assert data.feedback is None and data.state_names == ()
    np.testing.assert_array_equal(TrialTorques.of(data, TORQUE_LIMITS).along(np.zeros((5, 4))), inputs)


def _message(**changes) -> InputTrajectory:
    law = _distinct_law()
    msg = input_trajectory_to_msg(InputTrajectoryData(1, "m", JOINTS, SAMPLE_TIME, law.feedforward,
                                                      "x", 1, law, STATES))
    for field, value in changes.items():
        setattr(msg, field, value)
    return msg


@pytest.mark.parametrize("changes, message", [
    ({"feedback_gains": [1.0] * 23}, "feedback gains have 23 values, expected 3 samples x 2 inputs x 4 states"),
    ({"feedback_states": [1.0] * 12}, "feedback states have 12 values, expected 4 samples x 4 states"),
    ({"feedback_correction_limit": [1.0]}, "feedback correction limit has 1 values, expected 0 or 2"),
    ({"feedback_correction_limit": [1.0, -2.0]}, "correction_limit must be >= 0"),
    ({"feedback_fallback": [1.0] * 5}, "feedback fallback has 5 values, expected 0 or 3 samples x 2 inputs"),
    ({"feedback_state_names": []}, "feedback state names are empty"),
    ({"feedback_state_names": ["a", "b", "c", "d"]}, "feedback state names"),
])
def test_a_malformed_law_is_rejected_with_its_reason(changes, message):
    with pytest.raises(MessageError, match=message):
        input_trajectory_from_msg(_message(**changes), JOINTS, STATES)


def test_a_law_designed_around_another_feedforward_is_not_sent():
    law = _distinct_law()
    with pytest.raises(MessageError, match="designed around another feedforward"):
        InputTrajectoryData(1, "m", JOINTS, SAMPLE_TIME, law.feedforward + 1.0, "x", 1, law, STATES)


def test_the_learner_configuration_records_the_feedback_switch():
    config = LearnerConfig(None, 0, None, JOINTS, feedback=True)
    assert learner_config_from_msg(learner_config_to_msg(config)).feedback is True
    assert config.learner(np.zeros((50, 2)), SAMPLE_TIME).feedback is True
    # a configuration recorded without the field is a feedforward-only learner
    old = String(data='{"mode": null, "seed": 0, "input_limits": null, "input_names": ["joint1", "joint2"]}')
    assert learner_config_from_msg(old).feedback is False


def test_a_feedback_learner_needs_the_torque_limits():
    values = {"joint_names": list(JOINTS), "mode": "", "seed": 0, "feedback": True}
    assert learner_config({**values, "torque_limits": [60.0, 25.0]}).feedback is True
    with pytest.raises(ValueError, match="feedback needs torque_limits"):
        learner_config({**values, "torque_limits": []})


# -- the trial manager's checks and torques (pure) -------------------------------------------

def test_plausible_gains_pass_and_the_documented_bound_refuses_larger_ones():
    feedforward = np.zeros((COUNT, 2))
    target = _reference_states()
    assert feedback_refusal(_pd_law(3000.0, 50.0, target, feedforward), LIMITS, SAMPLE_TIME) is None
    # the bound: a position error of PLAUSIBLE_RESOLUTION of joint1's range demands 2 x 60 N m
    bound = 2.0 * TORQUE_LIMITS[0] / (PLAUSIBLE_RESOLUTION * (ARM.joint_upper[0] - ARM.joint_lower[0]))
    assert 2.6e5 < bound < 2.8e5
    below, above = (_pd_law(np.array([f * bound, 0.0]), 0.0, target, feedforward) for f in (0.99, 1.01))
    assert feedback_refusal(below, LIMITS, SAMPLE_TIME) is None
    reason = feedback_refusal(above, LIMITS, SAMPLE_TIME)
    assert reason.startswith("feedback law refused: its gains are implausibly large") and "joint1" in reason


@pytest.mark.parametrize("spoil, message", [
    (lambda g, s: g.__setitem__((7, 1, 2), np.nan), "its gains are not finite (sample 7)"),
    (lambda g, s: g.__setitem__((3, 0, 0), np.inf), "its gains are not finite (sample 3)"),
    (lambda g, s: s.__setitem__((12, 3), np.nan), "its predicted states are not finite (sample 12)"),
    (lambda g, s: s.__setitem__((20, 1), 3.0), "regulates joint2 to 3.0000 rad at sample 20, outside its range"),
])
def test_a_non_finite_or_unsafe_law_is_refused(spoil, message):
    law = _pd_law(300.0, 20.0, _reference_states(), np.zeros((COUNT, 2)))
    gains, states = np.array(law.gains), np.array(law.states)
    spoil(gains, states)
    reason = feedback_refusal(FeedbackLaw(gains, states, law.feedforward), LIMITS, SAMPLE_TIME)
    assert reason is not None and message in reason


def test_streamed_torques_are_the_law_at_each_state_within_the_torque_limits():
    target = _reference_states(offset=(0.3, 0.3))
    feedforward = np.full((COUNT, 2), 2.0)
    law = _pd_law(300.0, 20.0, target, feedforward, correction_limit=np.array([40.0, 30.0]))
    data = InputTrajectoryData(0, "m", JOINTS, SAMPLE_TIME, feedforward, "x", 1, law, STATES)
    states = _reference_states() + np.random.default_rng(0).normal(0.0, 0.05, (COUNT + 1, 4))
    torques = TrialTorques.of(data, TORQUE_LIMITS).along(states)
    np.testing.assert_allclose(torques, _by_hand(law, states, TORQUE_LIMITS), rtol=0, atol=1e-12)
    assert np.all(np.abs(torques) <= TORQUE_LIMITS)
    assert np.isclose(torques[:, 0].max(), 42.0) and np.isclose(np.abs(torques[:, 1]).max(), 25.0)


# -- the trial manager node with a law ---------------------------------------------------------

def test_trial_manager_applies_the_law_from_each_joint_state_within_the_limits(tmp_path):
    feedforward = np.column_stack([np.full(COUNT, 1.0), np.full(COUNT, -0.5)])
    law = _pd_law(300.0, 20.0, _reference_states(offset=(0.3, 0.3)), feedforward,
                  correction_limit=np.array([40.0, 30.0]))
    code, _, results, commands, log = _run_manager(tmp_path, [feedforward], trials=1, laws=[law])
    assert code == 0, log
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert not trial.aborted
    applied = np.array(trial.inputs)
    np.testing.assert_allclose(applied, _by_hand(law, np.array(trial.states), TORQUE_LIMITS), rtol=0, atol=1e-12)
    assert np.all(np.abs(applied) <= TORQUE_LIMITS)
    assert np.isclose(applied[:, 1].max(), TORQUE_LIMITS[1])  # joint2 saturated at its limit
    assert np.isclose(applied[:, 0].max(), 41.0)  # joint1 at feedforward + correction limit
    np.testing.assert_array_equal([list(c.data) for c in commands[:COUNT]], applied)
    # the simulator integrated exactly what was recorded: the arm run offline with the same law
    offline = ScaraArm(ScaraParams(), sample_time=SAMPLE_TIME, noise_std=0.0)
    expected = offline.run_trial(feedforward, feedback=dataclasses.replace(
        law, input_limits=(-TORQUE_LIMITS, TORQUE_LIMITS)))
    np.testing.assert_allclose(trial.states, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(applied, offline.last_applied_input, rtol=0, atol=1e-9)


def test_in_realtime_the_law_acts_on_the_latest_joint_state_at_each_tick(tmp_path):
    feedforward = np.zeros((COUNT, 2))
    # gentle gains: on a loaded machine the state a tick sees can be a sample or two old
    law = _pd_law(100.0, 10.0, _reference_states(offset=(0.3, 0.3)), feedforward,
                  correction_limit=np.array([40.0, 30.0]))
    code, _, results, commands, log = _run_manager(tmp_path, [feedforward], trials=1, laws=[law],
                                                   timing="realtime")
    assert code == 0, log
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    applied = np.array(trial.inputs)
    # each sample's torque is the law at the state the manager recorded for that tick
    np.testing.assert_allclose(applied, _by_hand(law, np.array(trial.states), TORQUE_LIMITS), rtol=0, atol=1e-12)
    assert np.all(np.abs(applied) <= TORQUE_LIMITS) and np.isclose(applied[:, 1].max(), TORQUE_LIMITS[1])
    assert list(commands[-1].data) == [0.0, 0.0]  # the controller is left unpowered


def test_trial_manager_refuses_an_implausible_law_before_the_trial(tmp_path):
    feedforward = np.zeros((COUNT, 2))
    law = _pd_law(300.0, 20.0, _reference_states(), feedforward)
    gains = np.array(law.gains)
    gains[17, 1, 1] = 1e7
    code, _, results, commands, log = _run_manager(
        tmp_path, [feedforward], trials=1, laws=[FeedbackLaw(gains, law.states, feedforward)])
    assert code == 1
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert trial.aborted and "implausibly large (at sample 17" in trial.abort_reason
    assert "applied 0 of" in trial.abort_reason and "implausibly large" in log
    assert commands and all(list(c.data) == [0.0, 0.0] for c in commands)  # no torque but zero


def test_an_abort_mid_trial_with_feedback_ends_at_zero_torque(tmp_path):
    feedforward = np.zeros((COUNT, 2))
    law = _pd_law(300.0, 20.0, _reference_states(offset=(1.0, -1.0)), feedforward)
    code, _, results, commands, log = _run_manager(tmp_path, [feedforward], trials=1, laws=[law],
                                                   tracking_error_margin=0.05)
    assert code == 1, log
    trial = trial_result_from_msg(results[0], JOINTS, STATES)
    assert trial.aborted and "tracking error" in trial.abort_reason
    applied = int(trial.abort_reason.split("applied ")[1].split(" of")[0])
    assert 0 < applied < COUNT
    np.testing.assert_allclose(trial.inputs[:applied],
                               _by_hand(law, np.array(trial.states), TORQUE_LIMITS)[:applied], atol=1e-12)
    assert np.abs(trial.inputs[:applied]).max() > 1.0  # the law was pushing when it stopped
    assert list(commands[-1].data) == [0.0, 0.0]


# -- aimole experiment --feedback, end to end ------------------------------------------------

def test_the_feedback_option_reaches_the_learner_node_only(tmp_path):
    assert "--feedback" in subprocess.run(
        [sys.executable, "-m", "aimole_ros.cli", "experiment", "--help"],
        env=experiment_environment(), capture_output=True, text=True, timeout=60).stdout
    on, off = (ExperimentSettings(["reach_and_inject"], feedback=flag) for flag in (True, False))
    assert "feedback:=true" in on.node_arguments("learner", tmp_path)
    assert "feedback:=false" in off.node_arguments("learner", tmp_path)
    assert not any(a.startswith("feedback:=") for a in on.node_arguments("trial_manager", tmp_path))


FEEDBACK_TRIALS = 5  # one probe, one first update, then three trials with a law


def _feedback_experiment(tmp_path_factory, name: str, *options: str):
    """``aimole experiment --feedback`` on reach_and_inject, as a user runs it."""
    run_dir = tmp_path_factory.mktemp(name) / "run"
    completed = subprocess.run(
        [sys.executable, "-m", "aimole_ros.cli", "experiment", "--feedback", "--references",
         "reach_and_inject", "--trials", str(FEEDBACK_TRIALS), "--duration", str(DURATION),
         *options, "--output", str(run_dir)],
        env=experiment_environment(), capture_output=True, text=True, timeout=280)
    return run_dir, completed


def _verified(run_dir) -> str:
    """What ``aimole replay --verify`` printed on the run's bag (it must succeed)."""
    replay = subprocess.run(
        [sys.executable, "-m", "aimole_ros.cli", "replay", str(run_dir / "bag"), "--verify",
         "--output", str(run_dir / "replay")],
        env=experiment_environment(), capture_output=True, text=True, timeout=280)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    return replay.stdout


@pytest.fixture(scope="module")
def feedback_run(tmp_path_factory):
    return _feedback_experiment(tmp_path_factory, "feedback")


@pytest.mark.timeout(600)
def test_feedback_experiment_runs_through_ros_and_its_bag_verifies(feedback_run):
    run_dir, completed = feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert f"reach_and_inject trial {FEEDBACK_TRIALS}: eps" in completed.stdout
    assert "applied another input than sent" not in (run_dir / "logs" / "learner.log").read_text()
    printed = _verified(run_dir)
    assert f"verify reach_and_inject: PASS {FEEDBACK_TRIALS} inputs compared (" in printed
    assert "with a feedback law), max deviation 0.000e+00 N m" in printed


@pytest.mark.timeout(600)
def test_the_recorded_applied_torques_are_the_law_at_the_recorded_states(feedback_run):
    run_dir, completed = feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    with AnyReader([run_dir / "bag"]) as reader:
        messages = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    laws, results, commands = {}, {}, []
    for topic, msg in messages:
        if topic == "/aimole/input_trajectory" and len(msg.feedback_gains):
            assert list(msg.input_names) == list(JOINTS) and list(msg.feedback_state_names) == list(STATES)
            laws[msg.trial_index] = _law_of(msg, COUNT, np.array(msg.feedback_gains).reshape(COUNT, 2, 4),
                                            np.array(msg.data).reshape(COUNT, 2))
        elif topic == "/aimole/trial_result":
            results[msg.trial_index] = msg
        elif topic == "/effort_controller/commands":
            commands.append(np.array(msg.data))
    # the probe and the first update's trial have no model-designed law; later ones do (one
    # the learner refuses would be sent without: measured, none is on this run)
    assert len(laws) >= 2 and set(laws) <= set(range(2, FEEDBACK_TRIALS)), sorted(laws)
    for index, law in laws.items():
        # the predictive rule's law may take the input back to its anchor: an earlier trial's
        assert any(np.array_equal(law.fallback_input, np.array(results[k].input).reshape(COUNT, 2))
                   for k in results if k < index)
        msg = results[index]
        applied = np.array(msg.input).reshape(COUNT, 2)
        states = np.array(msg.states).reshape(COUNT + 1, 4)
        np.testing.assert_allclose(applied, _by_hand(law, states, TORQUE_LIMITS), rtol=0, atol=1e-12)
        assert np.all(np.abs(applied) <= TORQUE_LIMITS)
        assert np.abs(applied - law.feedforward).max() > 1e-3  # the feedback acted
        # what the effort controller received, sample by sample, in one run of commands (the
        # recorder's receive times interleave topics, so the run is found by its content)
        sent = np.array(commands)
        assert any(np.array_equal(sent[i:i + COUNT], applied) for i in range(len(sent) - COUNT + 1))


@pytest.fixture(scope="module")
def held_feedback_run(tmp_path_factory):
    """The feedback experiment on a controller twice the learner's rate (200 Hz: hold 2)."""
    return _feedback_experiment(tmp_path_factory, "held_feedback", "--sample-time", "0.005")


@pytest.mark.timeout(600)
def test_a_law_learned_at_the_learners_rate_runs_every_controller_sample_and_verifies(
        held_feedback_run):
    run_dir, completed = held_feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    count = 2 * COUNT
    with AnyReader([run_dir / "bag"]) as reader:
        messages = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    laws = {msg.trial_index: msg for topic, msg in messages
            if topic == "/aimole/input_trajectory" and len(msg.feedback_gains)}
    results = {msg.trial_index: msg for topic, msg in messages if topic == "/aimole/trial_result"}
    assert laws, "no trial ran a law"
    for index, msg in laws.items():
        gains = np.array(msg.feedback_gains).reshape(count // 2, 2, 2, 4)
        feedforward = np.array(msg.data).reshape(count // 2, 2, 2)
        # one gain and one feedforward per pair of samples (the learner's 10 ms), applied at
        # every sample from the state just measured
        np.testing.assert_array_equal(gains[:, 0], gains[:, 1])
        np.testing.assert_array_equal(feedforward[:, 0], feedforward[:, 1])
        law = _law_of(msg, count, gains.reshape(count, 2, 4), feedforward.reshape(count, 2))
        result = results[index]
        applied = np.array(result.input).reshape(count, 2)
        np.testing.assert_allclose(applied, _by_hand(law, np.array(result.states).reshape(count + 1, 4),
                                                     TORQUE_LIMITS), rtol=0, atol=1e-12)
        # within a pair the torques differ: the correction follows each measured state
        assert np.abs(applied[1::2] - applied[0::2]).max() > 0.0
    assert f"verify reach_and_inject: PASS {FEEDBACK_TRIALS} inputs compared (" in _verified(run_dir)


@pytest.mark.timeout(600)
def test_verify_catches_a_changed_law_or_changed_applied_torques(feedback_run):
    run_dir, completed = feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    genuine = RecordedExperiment.from_bag(run_dir / "bag")

    def spoiled(change_input=None, change_trial=None):
        experiment = RecordedExperiment.from_bag(run_dir / "bag")
        record = experiment.references["reach_and_inject"]
        if change_input:
            record.inputs[3] = change_input(record.inputs[3])
        if change_trial:
            record.trials[3] = change_trial(record.trials[3])
        (result,) = verify_experiment(experiment)
        return result.problems

    (result,) = verify_experiment(genuine)
    assert not result.problems and result.compared == FEEDBACK_TRIALS and result.laws >= 2

    def gain_changed(data):
        gains = np.array(data.feedback.gains)
        gains[5, 0, 1] += 1e-3
        return dataclasses.replace(data, feedback=dataclasses.replace(data.feedback, gains=gains))

    def applied_changed(trial):
        inputs = np.array(trial.inputs)
        inputs[9, 1] += 1e-3
        return dataclasses.replace(trial, inputs=inputs)

    assert "trial 3: feedback gains differ by 1.000e-03" in spoiled(change_input=gain_changed)
    assert any(p.startswith("trial 3: applied torques differ by 1.000e-03 N m")
               for p in spoiled(change_trial=applied_changed))
    dropped = spoiled(change_input=lambda d: dataclasses.replace(d, feedback=None, state_names=()))
    assert "trial 3: feedback law not recorded, one in the re-run" in dropped


@pytest.mark.timeout(600)
def test_verify_reports_trials_the_learner_refuses_instead_of_failing(feedback_run):
    """Two trials in a row that applied the previous trial's torques instead of the law's: the
    learner refuses the second (as the node would) and verify says what it could not re-run."""
    run_dir, completed = feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    experiment = RecordedExperiment.from_bag(run_dir / "bag")
    trials = experiment.references["reach_and_inject"].trials
    for index in (2, 3):
        trials[index] = dataclasses.replace(trials[index], inputs=trials[index - 1].inputs)
    (result,) = verify_experiment(experiment)
    assert not result.passed(1e-9)
    assert "trial 4: recorded input has no counterpart in the re-run" in result.problems


# -- a motion learned with feedback, kept and executed -------------------------------------

def test_a_learned_law_is_kept_exactly_and_read_back_in_the_arms_joint_order(tmp_path):
    law = _distinct_law()
    applied = law.feedforward + 0.25  # what the trial applied: feedforward plus the corrections
    write_learned_input(LearnedInput("motion", 4, SAMPLE_TIME, JOINTS, applied, law, STATES), tmp_path)
    np.testing.assert_array_equal(read_learned_input(tmp_path / "motion.csv", JOINTS).inputs, applied)
    path = tmp_path / f"motion{LAW_SUFFIX}"
    read, states = read_learned_law(path, JOINTS, SAMPLE_TIME, 3)
    assert states == STATES
    for name in ("gains", "states", "feedforward", "correction_limit", "fallback_input"):
        np.testing.assert_array_equal(getattr(read, name), getattr(law, name))
    swapped, _ = read_learned_law(path, JOINTS[::-1], SAMPLE_TIME, 3)
    np.testing.assert_array_equal(swapped.gains, law.gains[:, ::-1, :])
    np.testing.assert_array_equal(swapped.feedforward, law.feedforward[:, ::-1])
    np.testing.assert_array_equal(swapped.correction_limit, law.correction_limit[::-1])
    np.testing.assert_array_equal(swapped.fallback_input, law.fallback_input[:, ::-1])
    unbounded = dataclasses.replace(law, correction_limit=None, fallback_input=None)
    write_learned_law(LearnedInput("free", 0, SAMPLE_TIME, JOINTS, applied, unbounded, STATES),
                      tmp_path / "free.npz")
    free = read_learned_law(tmp_path / "free.npz", JOINTS, SAMPLE_TIME, 3)[0]
    assert free.correction_limit is None and free.fallback_input is None


@pytest.mark.parametrize("spoil, message", [
    (lambda path: path.write_text("t,joint1_torque\n"), "not a feedback law file"),
    (lambda path: np.savez(path, gains=np.zeros((3, 2, 4))), "arrays ['gains'], expected"),
])
def test_a_file_that_is_not_a_learned_law_is_refused_naming_it(tmp_path, spoil, message):
    path = tmp_path / f"motion{LAW_SUFFIX}"
    spoil(path)
    with pytest.raises(ReferenceFileError, match=re.escape(message)) as refused:
        read_learned_law(path, JOINTS, SAMPLE_TIME, 3)
    assert path.name in str(refused.value)


def test_a_learned_law_for_other_joints_or_another_sample_time_is_refused(tmp_path):
    law = _distinct_law()
    path = tmp_path / "law.npz"
    write_learned_law(LearnedInput("motion", 0, SAMPLE_TIME, JOINTS, law.feedforward, law, STATES), path)
    with pytest.raises(ReferenceFileError, match=r"inputs \['joint1', 'joint2'\], the arm's joints"):
        read_learned_law(path, ("joint1", "joint3"), SAMPLE_TIME, 3)
    with pytest.raises(ReferenceFileError, match="sample time 0.01 s, the learned input's 0.005 s"):
        read_learned_law(path, JOINTS, 0.005, 3)
    with pytest.raises(ReferenceFileError, match="3 samples, the learned input 4"):
        read_learned_law(path, JOINTS, SAMPLE_TIME, 4)


@pytest.mark.timeout(600)
def test_execute_plays_a_motion_learned_with_feedback_with_its_law(feedback_run, tmp_path):
    """``aimole execute`` sends the best trial's law with its feedforward, and the trial manager
    applies it at every state the execution measures; ``--open-loop`` would send the applied
    torques of the learned trial instead."""
    run_dir, completed = feedback_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    record = RecordedExperiment.from_bag(run_dir / "bag").references["reach_and_inject"]
    best = learned_input(record, JOINTS)
    # 3 of the 5 trials ran a law, and the law's trials track best (measured on this run)
    assert best.feedback is not None, best.trial_index
    kept, _ = read_learned_law(run_dir / "learned" / f"reach_and_inject{LAW_SUFFIX}", JOINTS,
                               best.sample_time, COUNT)
    np.testing.assert_array_equal(kept.gains, best.feedback.gains)
    parameter_file = default_parameter_file()
    open_loop = execution_settings(run_dir, "reach_and_inject", 1, parameter_file, open_loop=True)
    assert "feedback_file" not in open_loop.extra_parameters["learned_input"]
    execution = tmp_path / "execution"
    done = subprocess.run(
        [sys.executable, "-m", "aimole_ros.cli", "execute", str(run_dir), "--motion",
         "reach_and_inject", "--output", str(execution)],
        env=experiment_environment(), capture_output=True, text=True, timeout=280)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"reach_and_inject.csv with its feedback law (reach_and_inject{LAW_SUFFIX})" in done.stdout
    played = RecordedExperiment.from_bag(execution / "bag").references["reach_and_inject"]
    (sent,), (trial,) = played.inputs, played.trials
    assert not trial.aborted
    np.testing.assert_array_equal(sent.inputs, best.feedback.feedforward)
    np.testing.assert_array_equal(sent.feedback.gains, best.feedback.gains)
    np.testing.assert_allclose(trial.inputs, _by_hand(kept, np.array(trial.states), TORQUE_LIMITS),
                               rtol=0, atol=1e-12)
    assert np.abs(np.array(trial.inputs) - kept.feedforward).max() > 1e-3  # the law corrected
