"""The benchmark's baselines (benchmarks/baselines.py) against closed forms on linear plants.

The learning benchmark compares AI-MOLE with these controllers, so each must do what its name
says: the true-model ILC is the exact norm-optimal update, the PD-type ILC converges where
classical ILC theory says it must, and the PD feedback tracks a slow motion.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from aimole_core import normalized_errors  # noqa: E402
from baselines import (PdIlcGains, error_derivatives, pd_feedback,  # noqa: E402
                       pd_type_ilc, true_model_ilc, tune_pd_feedback, tune_pd_type_ilc,
                       zero_phase_lowpass)


class LinearPlant:
    """``x[n+1] = A x[n] + B u[n]`` from ``x[0] = 0``, exact measurements, ``y[n] = C x[n+1]``."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, sample_time: float) -> None:
        self.a, self.b, self.output_matrix, self.sample_time = a, b, c, sample_time
        self.state = np.zeros(a.shape[0])

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        x = [np.zeros(self.a.shape[0])]
        for row in u:
            x.append(self.a @ x[-1] + self.b @ row)
        return np.array(x)

    def true_jacobian(self, u: np.ndarray) -> np.ndarray:
        """Lifted ``P`` from the Markov parameters ``C A^(n-k) B`` (time-major)."""
        n, (o, r) = u.shape[0], (self.output_matrix.shape[0], self.b.shape[1])
        p = np.zeros((o * n, r * n))
        for lag in range(n):
            markov = self.output_matrix @ np.linalg.matrix_power(self.a, lag) @ self.b
            for k in range(n - lag):
                p[(k + lag) * o:(k + lag + 1) * o, k * r:(k + 1) * r] = markov
        return p

    def reset(self) -> np.ndarray:
        self.state = np.zeros(self.a.shape[0])
        return self.state.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        self.state = self.a @ self.state + self.b @ np.asarray(u)
        return self.state.copy()


def coupled_plant() -> LinearPlant:
    """A stable, coupled 2-input 2-output plant (two damped modes), sampled at 0.05 s."""
    a = np.array([[0.9, 0.1, 0.0, 0.0], [-0.2, 0.7, 0.05, 0.0],
                  [0.0, 0.0, 0.8, 0.15], [0.1, 0.0, -0.15, 0.75]])
    b = np.array([[1.0, 0.2], [0.3, 0.0], [0.0, 1.0], [0.1, 0.4]])
    c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return LinearPlant(a, b, c, 0.05)


def mass_spring_damper(stiffness: float = 0.0, damping: float = 0.0,
                       sample_time: float = 0.01) -> LinearPlant:
    """Two unit masses ``q'' = u - damping q' - stiffness q`` (state ``[q1, q2, v1, v2]``),
    exact zero-order-hold discretisation; the defaults give a double integrator."""
    continuous = np.zeros((6, 6))
    continuous[0:2, 2:4] = np.eye(2)
    continuous[2:4, 0:2] = -stiffness * np.eye(2)
    continuous[2:4, 2:4] = -damping * np.eye(2)
    continuous[2:4, 4:6] = np.eye(2)
    discrete = expm(continuous * sample_time)
    return LinearPlant(discrete[:4, :4], discrete[:4, 4:], np.hstack([np.eye(2), np.zeros((2, 2))]),
                       sample_time)


def smooth_reference(num_samples: int, sample_time: float, amplitude: float = 1.0) -> np.ndarray:
    t = sample_time * np.arange(1, num_samples + 1)
    duration = sample_time * num_samples
    bump = np.sin(np.pi * t / duration) ** 2
    return amplitude * np.column_stack([bump, -0.5 * bump * np.cos(np.pi * t / duration)])


def test_lifted_jacobian_of_the_test_plant_is_its_response():
    plant = coupled_plant()
    u = np.random.default_rng(0).standard_normal((12, 2))
    y = plant.run_trial(u)[1:] @ plant.output_matrix.T
    np.testing.assert_allclose(plant.true_jacobian(u) @ u.ravel(), y.ravel(), atol=1e-12)


def test_true_model_ilc_first_step_is_the_closed_form_norm_optimal_update():
    plant = coupled_plant()
    reference = smooth_reference(20, plant.sample_time)
    u0 = np.full((20, 2), 0.1)
    run = true_model_ilc(plant, reference, 2, initial_input=u0)
    p = plant.true_jacobian(u0)
    # weights of DESIGN.md section 1 step 4, from dense spectral norms of the blocks
    w_bar = [1.0 / np.linalg.norm(np.hstack([p[o::2, r::2] for r in range(2)]), 2) for o in range(2)]
    s_bar = [np.linalg.norm(np.vstack([p[o::2, r::2] for o in range(2)]), 2) for r in range(2)]
    w, s = np.kron(np.eye(20), np.diag(w_bar)), np.kron(np.eye(20), np.diag(s_bar))
    error = (reference - run.outputs[0]).ravel()
    expected = u0.ravel() + np.linalg.solve(p.T @ w @ p + s, p.T @ w @ error)
    np.testing.assert_allclose(run.inputs[1].ravel(), expected, rtol=1e-8, atol=1e-10)


def test_true_model_ilc_follows_the_closed_form_error_recursion():
    # linear plant: e_{j+1} = (I - P L) e_j with the fixed L = (P^T W P + S)^-1 P^T W
    plant = coupled_plant()
    reference = smooth_reference(20, plant.sample_time)
    run = true_model_ilc(plant, reference, 15)
    p = plant.true_jacobian(run.inputs[0])
    w_bar = [1.0 / np.linalg.norm(p[o::2], 2) for o in range(2)]
    s_bar = [np.linalg.norm(p[:, r::2], 2) for r in range(2)]
    w, s = np.kron(np.eye(20), np.diag(w_bar)), np.kron(np.eye(20), np.diag(s_bar))
    learning = np.linalg.solve(p.T @ w @ p + s, p.T @ w)
    expected = np.linalg.matrix_power(np.eye(40) - p @ learning, 14) @ reference.ravel()
    np.testing.assert_allclose((reference - run.outputs[-1]).ravel(), expected, atol=1e-9)
    eps = normalized_errors(reference, run.outputs)
    assert np.all(np.diff(eps) < 0.0)  # norm-optimal ILC with the true model is monotone
    assert eps[-1] < 0.2


def test_true_model_ilc_respects_input_limits():
    plant = coupled_plant()
    reference = smooth_reference(20, plant.sample_time, amplitude=5.0)
    limits = (np.array([-0.4, -0.4]), np.array([0.4, 0.4]))
    run = true_model_ilc(plant, reference, 4, input_limits=limits)
    for u in run.inputs:
        assert np.all(np.abs(u) <= 0.4 + 1e-9)


def test_p_type_ilc_converges_on_a_first_order_plant():
    # y[n] = x[n+1], x[n+1] = 0.5 x[n] + u[n]: |1 - K G(e^jw)| <= 2/3 for K = 0.5 (monotone)
    plant = LinearPlant(np.diag([0.5, 0.5]), np.eye(2), np.eye(2), 0.01)
    reference = smooth_reference(50, plant.sample_time)
    gains = PdIlcGains(gain_scale=0.5, derivative_time=0.0, acceleration_time=0.0, cutoff_hz=1e3)
    run = pd_type_ilc(plant, reference, 25, np.array([0.5, 0.5]), gains)
    eps = normalized_errors(reference, run.outputs)
    assert eps[-1] < 1e-3
    assert np.all(np.diff(eps) < 0.0)
    # the learned input is the plant inverse: u[n] = r[n] - 0.5 r[n-1]
    inverse = reference - 0.5 * np.vstack([np.zeros((1, 2)), reference[:-1]])
    np.testing.assert_allclose(run.inputs[-1], inverse, atol=1e-3)


def test_pd_type_ilc_with_half_the_inverse_gains_learns_a_stable_second_order_plant():
    # q'' + 2 zeta w q' + w^2 q = u: with K (e + T_d e' + T_a^2 e'') = 0.5 (inverse model) e,
    # every error component inside the Q-filter band halves per trial
    omega, zeta = 2.0 * np.pi, 0.3
    plant = mass_spring_damper(omega**2, 2 * zeta * omega)
    reference = smooth_reference(150, plant.sample_time, amplitude=0.2)
    gains = PdIlcGains(gain_scale=0.5 * omega**2, derivative_time=2 * zeta / omega,
                       acceleration_time=1.0 / omega, cutoff_hz=10.0)
    run = pd_type_ilc(plant, reference, 12, np.full(2, gains.gain_scale), gains)
    eps = normalized_errors(reference, run.outputs)
    assert np.all(np.diff(eps) < 0.0)
    assert 0.35 < eps[1] < 0.65  # the first update halves the error
    assert eps[-1] < 0.02  # floor: the zero-order hold's half-sample delay and the ends


def test_tuning_picks_the_best_grid_point():
    plant = LinearPlant(np.diag([0.5, 0.5]), np.eye(2), np.eye(2), 0.01)
    reference = smooth_reference(40, plant.sample_time)
    grid = [PdIlcGains(k, 0.0, 0.0, 1e3) for k in (0.05, 0.5, 2.5)]  # 2.5 diverges
    best, score = tune_pd_type_ilc(lambda: plant, reference, 10, np.ones(2), grid)
    assert best.gain_scale == 0.5
    run = pd_type_ilc(plant, reference, 10, 0.5 * np.ones(2), best)
    assert score == pytest.approx(normalized_errors(reference, run.outputs)[-1])


def test_error_derivatives_are_exact_on_a_quadratic():
    t = 0.1 * np.arange(20)
    error = np.column_stack([3.0 * t**2 - t, -t**2])
    rate, curvature = error_derivatives(error, 0.1)
    np.testing.assert_allclose(rate[1:-1], np.column_stack([6.0 * t - 1, -2.0 * t])[1:-1], atol=1e-12)
    np.testing.assert_allclose(curvature[1:-1], np.tile([6.0, -2.0], (18, 1)), atol=1e-9)


def test_q_filter_has_no_phase_lag_and_cuts_high_frequencies():
    sample_time = 0.01
    t = sample_time * np.arange(400)
    slow = np.sin(2 * np.pi * 0.5 * t)
    fast = np.sin(2 * np.pi * 30.0 * t)
    filtered = zero_phase_lowpass(np.column_stack([slow, slow + fast]), 5.0, sample_time)
    inner = slice(50, 350)  # away from the edge transients
    np.testing.assert_allclose(filtered[inner, 0], slow[inner], atol=2e-3)  # no lag, no gain
    np.testing.assert_allclose(filtered[inner, 1], slow[inner], atol=0.05)  # 30 Hz removed
    with pytest.raises(ValueError):
        zero_phase_lowpass(slow[:, None], 0.0, sample_time)


def test_pd_feedback_tracks_a_slow_motion_on_a_double_integrator():
    plant = mass_spring_damper()
    reference = smooth_reference(300, plant.sample_time, amplitude=0.1)
    output = pd_feedback(plant, reference, np.array([400.0, 400.0]), np.array([40.0, 40.0]))
    # lag of a critically damped loop: e ~ r'' / K_p, far below the motion
    assert np.max(np.abs(reference - output)) < 0.02 * np.max(np.abs(reference))


def test_pd_feedback_tuning_prefers_stable_stiff_gains():
    plant = mass_spring_damper()
    reference = smooth_reference(200, plant.sample_time, amplitude=0.1)
    stiffness, damping, output = tune_pd_feedback(lambda: plant, reference,
                                                  stiffnesses=(10.0, 300.0, 1e5),
                                                  derivative_times=(0.05, 0.1), sweeps=1)
    # 1e5 N m/rad on a unit mass at 100 Hz is unstable; 10 lags far behind
    np.testing.assert_allclose(stiffness, [300.0, 300.0])
    np.testing.assert_allclose(output, pd_feedback(plant, reference, stiffness, damping))
