"""Matrix-free lifted Jacobian against the dense ``lifted_jacobian`` (independent construction)."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import lifted_operator as lifted_module
from aimole_core.lifted_operator import LiftedJacobian, finite_part, lifted_operator
from aimole_core.norm_optimal import (autonomous_weights, bounded_norm_optimal_delta,
                                      norm_optimal_deltas, norm_optimal_step, within_limits)
from aimole_core.rollout import lifted_jacobian
from core_plants import one_blas_thread  # noqa: F401 (autouse fixture)


def random_jacobians(num_samples: int, m: int, r: int, seed: int = 0):
    """Random time-varying one-step Jacobians, each ``A_n`` of spectral radius below 1."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(num_samples, m, m))
    a *= 0.97 / np.abs(np.linalg.eigvals(a)).max(axis=1)[:, None, None]
    a += 0.02 * np.eye(m)  # not exactly normalised: tests must not rely on a special radius
    b = rng.normal(size=(num_samples, m, r))
    return a, b


@pytest.mark.parametrize("num_samples, m, r, o, chunk", [
    (300, 4, 2, 2, 64),    # the learner's shape, last chunk partial
    (257, 6, 3, 2, 64),    # O != R, N one past a chunk boundary
    (90, 3, 1, 3, 7),      # small chunk, many chunks
    (40, 4, 2, 2, 200),    # one chunk only
])
def test_products_equal_the_dense_lifted_jacobian(num_samples, m, r, o, chunk):
    a, b = random_jacobians(num_samples, m, r, seed=num_samples)
    c = np.random.default_rng(1).normal(size=(o, m))
    dense = lifted_jacobian(a, b, c)
    operator = LiftedJacobian.from_state_space(a, b, c, chunk=chunk)
    assert operator.shape == dense.shape and not operator.is_dense
    rng = np.random.default_rng(2)
    for _ in range(3):
        v, w = rng.normal(size=dense.shape[1]), rng.normal(size=dense.shape[0])
        np.testing.assert_allclose(operator.matvec(v), dense @ v, rtol=1e-11, atol=1e-11 * np.abs(dense).max())
        np.testing.assert_allclose(operator.rmatvec(w), dense.T @ w, rtol=1e-11, atol=1e-11 * np.abs(dense).max())
        np.testing.assert_allclose(operator @ v, dense @ v, rtol=1e-11, atol=1e-11 * np.abs(dense).max())
    # every column: the operator is the dense matrix, causal zeros included
    basis = np.eye(dense.shape[1])[:, :: max(1, dense.shape[1] // 25)]
    np.testing.assert_allclose(operator @ basis, dense[:, :: max(1, dense.shape[1] // 25)],
                               rtol=0, atol=1e-12 * np.abs(dense).max())
    np.testing.assert_allclose(operator.to_dense(), dense, rtol=0, atol=0)


def test_dense_and_state_space_representations_agree_and_the_threshold_chooses():
    a, b = random_jacobians(120, 4, 2, seed=5)
    c = np.hstack([np.eye(2), np.zeros((2, 2))])
    small = lifted_operator(a, b, c, dense_max_samples=200)
    large = lifted_operator(a, b, c, dense_max_samples=100)
    assert small.is_dense and not large.is_dense
    assert large.nbytes < small.nbytes
    v = np.random.default_rng(0).normal(size=240)
    np.testing.assert_allclose(large @ v, small @ v, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(large.rmatvec(v), small.rmatvec(v), rtol=1e-12, atol=1e-13)


def test_state_space_memory_is_linear_in_n():
    sizes = {}
    for n in (1000, 4000):
        a, b = random_jacobians(n, 4, 2, seed=1)
        sizes[n] = LiftedJacobian.from_state_space(a, b, np.eye(2, 4)).nbytes
    assert sizes[4000] / sizes[1000] == pytest.approx(4.0, rel=0.05)
    assert sizes[4000] < 0.02 * (2 * 4000) ** 2 * 8  # far below the dense P's 256 MB


@pytest.mark.parametrize("o, r", [(2, 2), (3, 1), (1, 3)])
def test_block_spectral_norms_equal_numpy(o, r):
    a, b = random_jacobians(150, 5, r, seed=o + 10 * r)
    c = np.random.default_rng(3).normal(size=(o, 5))
    dense = lifted_jacobian(a, b, c)
    rows, cols = LiftedJacobian.from_state_space(a, b, c, chunk=32).block_norms()
    for k in range(o):
        assert rows[k] == pytest.approx(np.linalg.norm(dense[k::o, :], 2), rel=1e-9)
    for k in range(r):
        assert cols[k] == pytest.approx(np.linalg.norm(dense[:, k::r], 2), rel=1e-9)
    # and the weights built from them equal the dense path's
    w_dense, s_dense = autonomous_weights(dense, o, r)
    w_op, s_op = autonomous_weights(LiftedJacobian.from_state_space(a, b, c), o, r)
    np.testing.assert_allclose(w_op, w_dense, rtol=1e-9)
    np.testing.assert_allclose(s_op, s_dense, rtol=1e-9)


def test_block_norms_of_an_unaffected_output_and_a_diverged_operator():
    a, b = random_jacobians(100, 4, 2, seed=7)
    c = np.vstack([np.eye(4)[:1], np.zeros((1, 4))])  # output 1 sees nothing
    rows, cols = LiftedJacobian.from_state_space(a, b, c).block_norms()
    assert rows[1] == 0.0 and rows[0] > 0.0 and np.all(cols > 0.0)
    # an exploding model: products overflow, the norms say so instead of a number
    huge = np.broadcast_to(40.0 * np.eye(4), (300, 4, 4)).copy()
    rows, cols = LiftedJacobian.from_state_space(huge, np.ones((300, 4, 2)), np.eye(2, 4)).block_norms()
    assert np.all(np.isnan(rows)) and np.all(np.isnan(cols))


def test_finite_part_zeroes_what_is_not_finite():
    a, b = random_jacobians(80, 4, 2, seed=8)
    c = np.eye(2, 4)
    dense = lifted_jacobian(a, b, c)
    dense[5, 3] = np.inf
    cleaned = finite_part(LiftedJacobian.from_dense(dense, 2, 2))
    assert np.all(np.isfinite(cleaned.dense)) and cleaned.dense[5, 3] == 0.0
    a[10, 1, 2] = np.nan
    operator = finite_part(LiftedJacobian.from_state_space(a, b, c))
    assert operator.all_finite()
    a[10, 1, 2] = 0.0
    np.testing.assert_allclose(operator.to_dense(), lifted_jacobian(a, b, c))


@pytest.fixture(scope="module")
def step_problem():
    num_samples = 300
    a, b = random_jacobians(num_samples, 4, 2, seed=11)
    c = np.hstack([np.eye(2), np.zeros((2, 2))])
    t = np.arange(num_samples) / num_samples
    error = np.stack([np.sin(2 * np.pi * t), 0.5 * np.cos(3 * np.pi * t) - 0.2], 1)
    u = 0.3 * np.stack([np.sin(5 * t), np.cos(4 * t)], 1)
    return lifted_jacobian(a, b, c), LiftedJacobian.from_state_space(a, b, c), error, u


def test_matrix_free_norm_optimal_steps_equal_the_dense_ones(step_problem):
    dense, operator, error, _ = step_problem
    w_bar, s_bar = autonomous_weights(dense, 2, 2)
    dampings = [1e-4, 1e-2, 1.0, 10.0]
    free_dense = norm_optimal_deltas(dense, error, w_bar, s_bar, dampings)
    free_operator = norm_optimal_deltas(operator, error, w_bar, s_bar, dampings)
    for k, lam in enumerate(dampings):
        # independent truth: the normal equations solved densely
        weights, inputs = np.tile(w_bar, 300), np.tile(s_bar, 300)
        truth = np.linalg.solve(dense.T @ (weights[:, None] * dense) + lam * np.diag(inputs),
                                dense.T @ (weights * error.ravel()))
        scale = np.linalg.norm(truth)
        assert np.linalg.norm(free_dense[k].ravel() - truth) <= 1e-6 * scale
        assert np.linalg.norm(free_operator[k].ravel() - truth) <= 1e-6 * scale
        assert np.linalg.norm(free_operator[k] - free_dense[k]) <= 1e-8 * scale


def test_matrix_free_bounded_step_equals_the_dense_one(step_problem):
    dense, operator, error, u = step_problem
    w_bar, s_bar = autonomous_weights(dense, 2, 2)
    free = norm_optimal_deltas(dense, error, w_bar, s_bar, [1e-2])[0]
    # limits that cut the free step: the bounded solution is not its clipped version
    span = np.abs(u + free).max(axis=0)
    limits = (-0.6 * span, 0.6 * span)
    bounded_dense = bounded_norm_optimal_delta(dense, error, u, w_bar, s_bar, limits, 1e-2)
    bounded_operator = bounded_norm_optimal_delta(operator, error, u, w_bar, s_bar, limits, 1e-2)
    assert within_limits(u + bounded_operator, limits)
    assert np.linalg.norm(bounded_operator - bounded_dense) <= 1e-6 * np.linalg.norm(bounded_dense)
    step_dense = norm_optimal_step(dense, error, u, w_bar, s_bar, limits, 1e-2)
    step_operator = norm_optimal_step(operator, error, u, w_bar, s_bar, limits, 1e-2)
    assert np.linalg.norm(step_operator - step_dense) <= 1e-6 * np.linalg.norm(step_dense)


def test_the_default_threshold_is_what_lifted_operator_reads(monkeypatch):
    a, b = random_jacobians(50, 4, 2)
    monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 10)
    assert not lifted_operator(a, b, np.eye(2, 4)).is_dense
    monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 100)
    assert lifted_operator(a, b, np.eye(2, 4)).is_dense
