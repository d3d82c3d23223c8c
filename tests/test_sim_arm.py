"""ScaraArm plant protocol, measurement, true linearisation, kinematics and reference motions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_scara import (HOME_POSE, JOINT_NAMES, OUTPUT_MATRIX, REFERENCE_NAMES, STATE_NAMES,
                       ScaraArm, ScaraParams, forward_kinematics, inverse_dynamics,
                       inverse_kinematics, reference_motions, tip_jacobian, workspace_radius)
from sim_scara.references import reference_torques

PARAMS = ScaraParams()
COUNT = PARAMS.encoder_resolution


def test_public_constants() -> None:
    assert JOINT_NAMES == ("joint1", "joint2")
    assert STATE_NAMES == ("alpha", "beta", "alpha_dot", "beta_dot")
    np.testing.assert_array_equal(OUTPUT_MATRIX, np.hstack([np.eye(2), np.zeros((2, 2))]))


# ---------------------------------------------------------------------------- kinematics
def test_forward_kinematics_closed_form_poses() -> None:
    l1, l2 = PARAMS.link_lengths
    q = np.array([[0.0, 0.0], [math.pi / 2, 0.0], [0.0, math.pi / 2], [math.pi, -math.pi / 2]])
    expected = np.array([[l1 + l2, 0.0], [0.0, l1 + l2], [l1, l2], [-l1, l2]])
    np.testing.assert_allclose(forward_kinematics(q, PARAMS), expected, atol=1e-15)


def test_inverse_kinematics_round_trip_on_both_elbows() -> None:
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(-2.3, 2.3, 200), rng.uniform(0.05, 2.4, 200)])
    for elbow in (1, -1):
        q_branch = q * np.array([1.0, elbow])
        back = inverse_kinematics(forward_kinematics(q_branch, PARAMS), PARAMS, elbow=elbow)
        np.testing.assert_allclose(back, q_branch, atol=1e-10)


def test_inverse_kinematics_rejects_unreachable_points_and_bad_elbow() -> None:
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics(np.array([[0.41, 0.0]]), PARAMS)
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics(np.array([0.01, 0.0]), PARAMS)
    with pytest.raises(ValueError, match="elbow"):
        inverse_kinematics(np.array([0.3, 0.0]), PARAMS, elbow=0)
    with pytest.raises(ValueError, match="finite"):
        forward_kinematics(np.array([[np.nan, 0.0]]), PARAMS)


def test_tip_jacobian_matches_finite_differences() -> None:
    q = np.array([[0.3, 1.1], [-1.2, -0.4]])
    h = 1e-6
    for i in range(2):
        dq = np.zeros(2)
        dq[i] = h
        numeric = (forward_kinematics(q + dq, PARAMS) - forward_kinematics(q - dq, PARAMS)) / (2 * h)
        np.testing.assert_allclose(tip_jacobian(q, PARAMS)[:, :, i], numeric, atol=1e-9)


# ---------------------------------------------------------------------------- run_trial
def test_run_trial_shape_start_and_determinism() -> None:
    u = np.tile([3.0, -1.5], (40, 1))
    first = ScaraArm(PARAMS, seed=7)
    x1, x2 = first.run_trial(u), first.run_trial(u)
    assert x1.shape == (41, 4)
    again = ScaraArm(PARAMS, seed=7).run_trial(u)
    np.testing.assert_array_equal(x1, again)  # same seed reproduces exactly
    assert not np.array_equal(x1, x2)  # but each trial gets fresh noise
    # ... around the same true trajectory from the same initial state.
    truth = first.simulate(u)[:, :4]
    np.testing.assert_allclose(truth[0], first.initial_state)
    levels = first.noise_std
    assert np.all(np.abs(x1 - truth) < 6 * levels + COUNT)
    assert np.all(np.abs(x2 - truth) < 6 * levels + COUNT)
    np.testing.assert_allclose(first.state, truth[-1])


def test_run_trial_rejects_bad_inputs() -> None:
    arm = ScaraArm(PARAMS)
    for bad in (np.zeros((10, 3)), np.zeros(10), np.zeros((0, 2)), [[1.0, np.nan]],
                [[np.inf, 0.0]], "torque"):
        with pytest.raises(ValueError):
            arm.run_trial(bad)
    with pytest.raises(ValueError):
        arm.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        ScaraArm(PARAMS, sample_time=0.0)
    with pytest.raises(ValueError):
        ScaraArm(PARAMS, initial_pose=(0.0, 3.0))
    with pytest.raises(ValueError):
        ScaraParams(link_masses=(1.0, -1.0))


def test_step_sequence_equals_run_trial_and_reset_restarts() -> None:
    u = np.random.default_rng(1).uniform(-5, 5, (30, 2))
    exact = ScaraParams(encoder_counts_per_rev=0)
    arm = ScaraArm(exact, noise_std=0.0)
    trial = arm.run_trial(u)
    np.testing.assert_array_equal(arm.reset(), arm.initial_state)
    stepped = np.array([arm.step(row) for row in u])
    np.testing.assert_allclose(stepped, trial[1:], rtol=0, atol=1e-15)


def test_saturation_clips_to_the_motor_limits() -> None:
    arm = ScaraArm(PARAMS, noise_std=0.0)
    limits = np.array(PARAMS.torque_limits)
    excessive = np.tile(3.0 * limits * [1.0, -1.0], (20, 1))
    at_limit = np.tile(limits * [1.0, -1.0], (20, 1))
    np.testing.assert_array_equal(arm.simulate(excessive), arm.simulate(at_limit))
    arm.run_trial(excessive)
    assert arm.saturation_count == 20


def test_measurement_noise_level_and_encoder_quantisation() -> None:
    arm = ScaraArm(PARAMS, noise_std=2e-5, seed=3)
    rest = arm.run_trial(np.zeros((2000, 2)))  # zero torque at rest: the arm does not move
    np.testing.assert_allclose(arm.state, arm.initial_state, atol=0)
    counts = rest[:, :2] / COUNT
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    # Quantising adds a uniform error of variance count^2 / 12 to the Gaussian noise.
    expected = math.sqrt(2e-5**2 + COUNT**2 / 12)
    np.testing.assert_allclose(rest[:, :2].std(axis=0), expected, rtol=0.1)
    np.testing.assert_allclose(rest[:, 2:].std(axis=0), 50 * 2e-5, rtol=0.1)
    assert np.all(np.abs(rest[:, 2:].mean(axis=0)) < 1e-4)


def test_default_noise_allows_sub_tenth_millimetre_tip_accuracy() -> None:
    arm = ScaraArm(PARAMS, seed=0)
    rest = arm.run_trial(np.zeros((500, 2)))
    tip_error = forward_kinematics(rest[:, :2], PARAMS) - forward_kinematics(arm.initial_state[:2], PARAMS)
    rms_mm = 1e3 * math.sqrt(np.mean(np.sum(tip_error**2, axis=1)))
    assert 0.001 < rms_mm < 0.03


# ---------------------------------------------------------------------------- true Jacobian
def test_true_jacobian_is_causal_and_matches_direct_differences() -> None:
    n = 25
    rng = np.random.default_rng(4)
    u = rng.uniform(-6, 6, (n, 2))
    arm = ScaraArm(PARAMS, noise_std=0.0)
    jacobian = arm.true_jacobian(u)
    assert jacobian.shape == (2 * n, 2 * n)
    for k in range(n):  # outputs before an input sample do not depend on it
        assert np.all(jacobian[:2 * k, 2 * k:2 * k + 2] == 0.0)
    h = 1e-2  # an independent, larger step on the plain simulation
    for k, r in [(0, 0), (7, 1), (24, 0)]:
        up, down = u.copy(), u.copy()
        up[k, r] += h
        down[k, r] -= h
        column = (arm.simulate(up)[1:, :2] - arm.simulate(down)[1:, :2]).reshape(-1) / (2 * h)
        np.testing.assert_allclose(jacobian[:, 2 * k + r], column, rtol=2e-3,
                                   atol=2e-3 * np.abs(column).max())
    # The first response to a torque is (dt^2 / 2) M^-1 at the first sample, to first order.
    assert np.all(np.diag(jacobian)[0::2] > 0) and np.all(np.diag(jacobian)[1::2] > 0)


def test_the_arm_at_1_khz_behind_a_ten_sample_hold_is_the_arm_at_100_hz() -> None:
    """What the learner relies on when it holds its inputs (aimole_core.sample_hold): seen at the
    block starts, the 1 kHz arm with each torque held for 10 samples is the 100 Hz arm."""
    torques = np.cumsum(np.random.default_rng(1).normal(0.0, 0.15, (300, 2)), axis=0)
    at_100_hz = ScaraArm(PARAMS, sample_time=0.01, noise_std=0.0).simulate(torques)[:, :4]
    at_1_khz = ScaraArm(PARAMS, sample_time=0.001, noise_std=0.0).simulate(
        np.repeat(torques, 10, axis=0))[::10, :4]
    assert np.abs(at_100_hz).max() > 0.5  # the arm moved (with friction, end stops aside)
    # the integrators' own error (RK4 substeps of either rate), far below the encoder's count
    np.testing.assert_allclose(at_1_khz, at_100_hz, rtol=0.0, atol=1e-7)


# ---------------------------------------------------------------------------- references
@pytest.mark.parametrize("duration", [1.0, 3.0, 6.0])
def test_references_start_and_end_at_rest_at_home_within_limits(duration: float) -> None:
    sample_time = 0.001
    refs = reference_motions(sample_time, duration=duration)
    assert tuple(refs) == REFERENCE_NAMES
    for name, ref in refs.items():
        assert ref.shape == (round(duration / sample_time), 2), name
        np.testing.assert_allclose(ref[-1], HOME_POSE, atol=1e-12, err_msg=name)
        path = np.vstack([HOME_POSE, ref])
        speed = np.abs(np.diff(path, axis=0)) / sample_time
        # Velocity grows from zero (jerk-limited): the first and last 1 ms steps are tiny.
        assert np.all(speed[[0, -1]] < 1e-4 * speed.max()), name
        margin = np.radians(5.0)
        assert np.all(ref > np.array(PARAMS.joint_lower) + margin), name
        assert np.all(ref < np.array(PARAMS.joint_upper) - margin), name


@pytest.mark.parametrize("duration", [1.0, 3.0, 6.0])
def test_references_are_feasible_within_the_torque_limits(duration: float) -> None:
    """Inverse dynamics with friction: every motion needs at most 60 % of each motor's torque."""
    sample_time = 0.001
    for name, ref in reference_motions(sample_time, duration=duration).items():
        torque = reference_torques(ref, sample_time, PARAMS)
        assert np.all(np.isfinite(torque))
        assert np.all(np.abs(torque).max(axis=0) < 0.6 * np.array(PARAMS.torque_limits)), name


def test_reference_torques_agree_with_the_simulator() -> None:
    """Feeding the inverse-dynamics torques forward reproduces the reference (open loop, 0.5 s)."""
    sample_time = 0.001
    ref = reference_motions(sample_time, duration=3.0)["reach_and_inject"][:500]
    torque = reference_torques(ref, sample_time, PARAMS)
    arm = ScaraArm(PARAMS, sample_time=sample_time, noise_std=0.0)
    # Hold the torque of each sample's midpoint for the sample (second-order accurate ZOH).
    simulated = arm.simulate(0.5 * (torque[:-1] + torque[1:]))[1:, :2]
    assert np.max(np.abs(simulated - ref)) < 2e-4


def test_references_differ_in_amplitude_and_frequency_and_cover_the_workspace() -> None:
    refs = reference_motions(0.01)
    amplitude = {name: np.ptp(ref, axis=0).max() for name, ref in refs.items()}
    speed = {name: np.abs(np.diff(ref, axis=0)).max() / 0.01 for name, ref in refs.items()}
    # Dominant frequency from the spectrum of the tip motion.
    frequency = {}
    for name, ref in refs.items():
        tip = forward_kinematics(ref, PARAMS)
        spectrum = np.abs(np.fft.rfft(tip - tip.mean(axis=0), n=4096, axis=0)).sum(axis=1)
        frequency[name] = np.fft.rfftfreq(4096, 0.01)[np.argmax(spectrum)]
    assert amplitude["workspace_sweep"] > 10 * amplitude["fast_small_circles"]
    assert frequency["fast_small_circles"] > 5 * frequency["workspace_sweep"]
    assert frequency["fast_small_circles"] == pytest.approx(2.5, abs=0.1)
    assert speed["workspace_sweep"] > speed["reach_and_inject"] / 10
    tips = np.vstack([forward_kinematics(ref, PARAMS) for ref in refs.values()])
    radius = np.hypot(tips[:, 0], tips[:, 1])
    inner, outer = workspace_radius(PARAMS)
    assert radius.min() < inner + 0.5 * (outer - inner) - 0.04
    assert radius.max() > outer - 0.01
    angles = np.arctan2(tips[:, 1], tips[:, 0])
    assert np.ptp(angles) > math.radians(150)


def test_reach_and_inject_advances_the_needle_along_a_straight_line() -> None:
    ref = reference_motions(0.01)["reach_and_inject"]
    tip = forward_kinematics(ref, PARAMS)
    insertion = tip[90:150]  # 0.9 s to 1.5 s: the needle advance
    direction = insertion[-1] - insertion[0]
    assert np.linalg.norm(direction) == pytest.approx(0.010, abs=1e-4)
    unit = direction / np.linalg.norm(direction)
    along = insertion - insertion[0]
    offsets = along[:, 0] * unit[1] - along[:, 1] * unit[0]  # distance from the line
    assert np.max(np.abs(offsets)) < 1e-9
    np.testing.assert_allclose(tip[150:180], np.tile(tip[150], (30, 1)), atol=1e-12)  # dwell


def test_reference_motions_reject_bad_arguments() -> None:
    with pytest.raises(ValueError):
        reference_motions(0.0)
    with pytest.raises(ValueError):
        reference_motions(0.01, duration=0.1)
    with pytest.raises(ValueError):
        reference_motions(0.2, duration=1.0)


def test_inverse_dynamics_of_a_rest_pose_is_zero_and_checks_shapes() -> None:
    q = np.tile(HOME_POSE, (3, 1))
    np.testing.assert_array_equal(inverse_dynamics(q, 0 * q, 0 * q, PARAMS), 0 * q)
    with pytest.raises(ValueError):
        inverse_dynamics(q, np.zeros((2, 2)), 0 * q, PARAMS)
