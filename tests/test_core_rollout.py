"""Roll-out Jacobians against central finite differences and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core.dynamics_model import GPDynamicsModel
from aimole_core.rollout import (anchored_rollout, lifted_jacobian, measured_linearisation,
                                 output_variance, rollout, rollout_with_jacobian)
from core_plants import NonlinearPlant3, one_blas_thread, single_blas_thread  # noqa: F401 (autouse fixture)


@pytest.fixture(scope="module")
def fitted_model():
    plant = NonlinearPlant3()
    rng = np.random.default_rng(0)
    trials = []
    for _ in range(2):
        u = 0.5 * rng.standard_normal((25, 3))
        trials.append((u, plant.run_trial(u)))
    with single_blas_thread():
        model = GPDynamicsModel(6, 3, seed=0).fit(trials)
    return model, plant, trials


def test_step_jacobians_match_central_differences(fitted_model):
    model, _, trials = fitted_model
    u, x = trials[0]
    xs, us = x[3:6] + 0.01, u[3:6] - 0.02
    _, a, b = model.step(xs, us)
    h = 1e-4  # large enough that rounding in the GP sum does not swamp the difference
    fd_a = np.stack([(model.step(xs + h * e, us)[0] - model.step(xs - h * e, us)[0]) / (2 * h)
                     for e in np.eye(6)], axis=2)
    fd_b = np.stack([(model.step(xs, us + h * e)[0] - model.step(xs, us - h * e)[0]) / (2 * h)
                     for e in np.eye(3)], axis=2)
    np.testing.assert_allclose(a, fd_a, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(b, fd_b, rtol=1e-5, atol=1e-8)


def test_lifted_jacobian_matches_central_differences_of_the_rollout(fitted_model):
    model, plant, trials = fitted_model
    u, x = trials[-1]
    y_hat, p = rollout_with_jacobian(model, x[0], u, plant.c)
    n, r = u.shape
    assert p.shape == (3 * n, 3 * n)
    h = 1e-4  # large enough that rounding in the GP sum does not swamp the difference
    columns = []
    for j in range(n * r):
        e = np.zeros(n * r)
        e[j] = h
        plus = rollout(model, x[0], (u + e.reshape(n, r))[None])[0][0, 1:] @ plant.c.T
        minus = rollout(model, x[0], (u - e.reshape(n, r))[None])[0][0, 1:] @ plant.c.T
        columns.append(((plus - minus) / (2 * h)).ravel())
    fd = np.array(columns).T
    np.testing.assert_allclose(p, fd, rtol=1e-5, atol=1e-7)
    # causality: input u(k) never acts on outputs y(n) with n < k
    for step in range(n):
        assert not np.any(p[3 * step:3 * step + 3, 3 * (step + 1):])
    np.testing.assert_allclose(y_hat, rollout(model, x[0], u[None])[0][0, 1:] @ plant.c.T)


class LinearGaussianModel:
    """Known linear dynamics with constant per-step variance (closed-form covariance)."""

    num_states = 2

    def __init__(self):
        self.a = np.array([[1.0, 0.1], [-0.2, 0.9]])
        self.b = np.array([[0.0], [0.1]])
        self.var = np.array([1e-4, 4e-4])

    def step(self, x, u):
        k = x.shape[0]
        return (x @ self.a.T + u @ self.b.T, np.broadcast_to(self.a, (k, 2, 2)).copy(),
                np.broadcast_to(self.b, (k, 2, 1)).copy())

    def latent_variance(self, x, u):
        return np.broadcast_to(self.var, (x.shape[0], 2)).copy()


def test_output_variance_follows_the_linear_covariance_recursion():
    model = LinearGaussianModel()
    c = np.array([[1.0, 0.0], [0.0, 1.0]])
    u = np.sin(np.arange(300) * 0.05)[None, :, None]
    states, a, _ = rollout(model, np.zeros(2), u)
    out = output_variance(model, states, u, a, c)
    sigma = np.zeros((2, 2))
    expected = []
    for _ in range(300):
        sigma = model.a @ sigma @ model.a.T + np.diag(model.var)
        expected.append(np.diag(c @ sigma @ c.T))
    np.testing.assert_allclose(out[0], np.array(expected), rtol=1e-12)


def test_lifted_jacobian_of_linear_dynamics_is_the_markov_matrix():
    model = LinearGaussianModel()
    c = np.array([[1.0, 0.0]])
    n = 12
    _, a, b = rollout(model, np.zeros(2), np.zeros((1, n, 1)))
    p = lifted_jacobian(a[0], b[0], c)
    for i in range(n):
        for k in range(n):
            expected = (c @ np.linalg.matrix_power(model.a, i - k) @ model.b)[0, 0] if k <= i else 0.0
            assert p[i, k] == pytest.approx(expected, abs=1e-14)


def test_anchored_prediction_reproduces_the_trial_and_its_jacobian_is_the_measured_linearisation(
        fitted_model):
    model, plant, trials = fitted_model
    u, x = trials[-1]
    n, r = u.shape
    states, _, _ = anchored_rollout(model, x, u, np.zeros((1, n, r)))
    np.testing.assert_allclose(states[0], x, rtol=0, atol=1e-12)
    p = measured_linearisation(model, x, u, plant.c)
    h = 1e-4
    columns = []
    for j in range(n * r):
        e = np.zeros((1, n * r))
        e[0, j] = h
        plus = anchored_rollout(model, x, u, e.reshape(1, n, r))[0][0, 1:] @ plant.c.T
        minus = anchored_rollout(model, x, u, -e.reshape(1, n, r))[0][0, 1:] @ plant.c.T
        columns.append(((plus - minus) / (2 * h)).ravel())
    np.testing.assert_allclose(p, np.array(columns).T, rtol=1e-5, atol=1e-7)
