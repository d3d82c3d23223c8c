"""ScaraArm with a feedback law and with disturbances: limits, applied-torque record, heartbeat."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import FeedbackLaw, can_apply_feedback, learn
from sim_scara import ScaraArm, ScaraParams, reference_motions, tip_jacobian
from sim_scara.disturbance import Disturbance, heartbeat_pulse

EXACT = ScaraParams(encoder_counts_per_rev=0)


def pd_law(arm: ScaraArm, target: np.ndarray, feedforward: np.ndarray, stiffness: float,
           damping: float, limits=None) -> FeedbackLaw:
    """A PD law ``u = u_ff - K (x - target)`` on both joints."""
    gains = np.zeros((feedforward.shape[0], 2, 4))
    gains[:, [0, 1], [0, 1]] = stiffness
    gains[:, [0, 1], [2, 3]] = damping
    return FeedbackLaw(gains, target, feedforward, limits)


def reference_states(name: str = "reach_and_inject") -> np.ndarray:
    """States ``[q, q']`` along a reference motion, row 0 the home pose at rest."""
    q = reference_motions(0.01)[name]
    arm = ScaraArm()
    states = np.zeros((q.shape[0] + 1, 4))
    states[0] = arm.initial_state
    states[1:, :2] = q
    states[1:, 2:] = np.gradient(q, 0.01, axis=0)
    return states


def test_feedback_torques_stay_within_the_limits_and_saturation_is_counted():
    arm = ScaraArm(EXACT, noise_std=0.0)
    target = reference_states()
    target[1:, :2] += 0.3  # far off: a stiff law demands far more than the motors give
    feedforward = np.zeros((target.shape[0] - 1, 2))
    x = arm.run_trial(feedforward, feedback=pd_law(arm, target, feedforward, 3000.0, 60.0))
    limits = np.array(EXACT.torque_limits)
    applied = arm.last_applied_input
    assert applied.shape == feedforward.shape and np.all(np.isfinite(x))
    assert np.all(np.abs(applied) <= limits)
    assert np.any(np.isclose(np.abs(applied), limits)) and arm.saturation_count > 0


def test_the_applied_torque_record_is_what_the_simulator_integrated():
    arm = ScaraArm(EXACT, noise_std=0.0)
    target = reference_states()
    feedforward = 0.5 * np.ones((target.shape[0] - 1, 2))
    law = pd_law(arm, target, feedforward, 300.0, 20.0)
    x = arm.run_trial(feedforward, feedback=law)
    applied = arm.last_applied_input
    # the same torques open loop give the same trajectory: the record is what was integrated
    np.testing.assert_allclose(ScaraArm(EXACT, noise_std=0.0).simulate(applied)[:, :4], x,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.state, x[-1], atol=1e-12)
    # and each sample is the law at the state measured just before it, saturated
    limits = np.array(EXACT.torque_limits)
    for n in (0, 1, 57, 299):
        np.testing.assert_array_equal(applied[n], np.clip(law.applied_input(n, x[n]), -limits, limits))
    assert np.abs(applied - feedforward).max() > 1.0  # the feedback did act


def test_with_measurement_noise_the_law_sees_the_measured_state():
    arm = ScaraArm(seed=3)
    target = reference_states()
    feedforward = np.zeros((target.shape[0] - 1, 2))
    law = pd_law(arm, target, feedforward, 300.0, 20.0, (-np.array(arm.params.torque_limits),
                                                          np.array(arm.params.torque_limits)))
    x = arm.run_trial(feedforward, feedback=law)
    expected = np.array([law.applied_input(n, x[n]) for n in range(feedforward.shape[0])])
    np.testing.assert_array_equal(arm.last_applied_input, expected)


def test_a_refused_law_leaves_the_arm_and_its_noise_untouched():
    arm, fresh = ScaraArm(seed=5), ScaraArm(seed=5)
    target = reference_states()
    feedforward = np.zeros((target.shape[0] - 1, 2))
    bad = pd_law(arm, target, feedforward, 300.0, 20.0)
    gains = np.array(bad.gains)
    gains[10, 0, 0] = np.inf
    with pytest.raises(ValueError, match="not all finite"):
        arm.run_trial(feedforward, feedback=FeedbackLaw(gains, target, feedforward))
    # a gain whose response to one noise sigma spans the torque range is refused too
    with pytest.raises(ValueError, match="implausibly large"):
        arm.run_trial(feedforward, feedback=pd_law(arm, target, feedforward, 1e8, 0.0))
    with pytest.raises(ValueError, match="another feedforward"):
        arm.run_trial(feedforward + 1.0, feedback=pd_law(arm, target, feedforward, 300.0, 20.0))
    np.testing.assert_array_equal(arm.run_trial(feedforward), fresh.run_trial(feedforward))


def test_disturbances_are_off_by_default():
    params = ScaraParams()
    assert params.heartbeat_force == 0.0 and params.torque_noise == (0.0, 0.0)
    u = 0.3 * np.ones((100, 2))
    arm = ScaraArm(seed=1)
    x = arm.run_trial(u)
    np.testing.assert_array_equal(arm.last_disturbance_torque, 0.0)
    np.testing.assert_array_equal(arm.last_applied_input, u)
    np.testing.assert_array_equal(x, ScaraArm(seed=1).run_trial(u, feedback=None))


def test_the_heartbeat_enters_through_the_tip_jacobian():
    params = ScaraParams(heartbeat_force=3.0, heartbeat_direction=(0.6, 0.8))
    disturbance = Disturbance(params, 0.01, seed=0)
    disturbance.start_trial()
    q = np.array([0.3, 1.1])
    for n in (0, 21, 42, 60):
        force = disturbance.tip_force(n)
        np.testing.assert_allclose(np.linalg.norm(force),
                                   3.0 * heartbeat_pulse(1.2 * n * 0.01), rtol=1e-12)
        np.testing.assert_allclose(disturbance.torque(n, q), tip_jacobian(q, params).T @ force,
                                   rtol=1e-12, atol=1e-15)
    # a pulse peaks at the force's amplitude once per beat
    t = np.arange(0, 1 / 1.2, 1e-4)
    assert heartbeat_pulse(1.2 * t).max() == pytest.approx(1.0, abs=1e-6)


def test_a_repeating_heartbeat_repeats_and_a_drifting_one_does_not():
    u = 0.5 * np.ones((200, 2))
    quiet = ScaraArm(EXACT, noise_std=0.0).run_trial(u)
    repeating = ScaraArm(EXACT.replace(heartbeat_force=3.0), noise_std=0.0)
    first, second = repeating.run_trial(u), repeating.run_trial(u)
    np.testing.assert_array_equal(first, second)
    assert np.abs(first - quiet)[:, :2].max() > 1e-4  # it moves the arm
    drifting = EXACT.replace(heartbeat_force=3.0, heartbeat_phase_jitter=0.25,
                             heartbeat_rate_jitter=0.1, torque_noise=(0.2, 0.1))
    arm = ScaraArm(drifting, noise_std=0.0, seed=2)
    a, b = arm.run_trial(u), arm.run_trial(u)
    assert np.abs(a - b)[:, :2].max() > 1e-4
    # seeded: a new arm with the same seed meets the same disturbances
    again = ScaraArm(drifting, noise_std=0.0, seed=2)
    np.testing.assert_array_equal(again.run_trial(u), a)
    np.testing.assert_array_equal(again.run_trial(u), b)


def test_disturbances_act_in_single_steps_as_in_trials():
    params = EXACT.replace(heartbeat_force=3.0)
    u = 0.5 * np.ones((50, 2))
    trial = ScaraArm(params, noise_std=0.0).run_trial(u)
    arm = ScaraArm(params, noise_std=0.0)
    stepped = [arm.reset()] + [arm.step(sample) for sample in u]
    np.testing.assert_allclose(np.array(stepped), trial, atol=1e-15)


def test_disturbance_parameters_are_validated():
    with pytest.raises(ValueError):
        ScaraParams(heartbeat_force=-1.0)
    with pytest.raises(ValueError):
        ScaraParams(torque_noise=(0.1, -0.1))
    with pytest.raises(ValueError):
        ScaraParams(heartbeat_direction=(0.0, 0.0))
    with pytest.raises(ValueError):
        ScaraParams(heartbeat_rate=0.0)


def test_learn_runs_the_simulated_arm_with_feedback_by_default():
    arm = ScaraArm(seed=2)
    assert can_apply_feedback(arm)
    reference = reference_motions(0.01, 1.0)["reach_and_inject"]
    limits = np.array(arm.params.torque_limits)
    result = learn(arm, reference, arm.output_matrix, 0.01, trials=4, input_limits=(-limits, limits))
    assert result.with_feedback
    laws = [(law, u) for law, u in zip(result.feedback, result.inputs) if law is not None]
    assert laws, result.phases  # the learning trials ran under a law
    np.testing.assert_array_equal(result.inputs[-1], arm.last_applied_input)
    assert all(np.all(np.abs(u) <= limits) for _, u in laws)
