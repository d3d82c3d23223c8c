"""Norm-optimal update and autonomous weights against closed forms on a known linear plant."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from aimole_core import autonomous_weights, norm_optimal_deltas, norm_optimal_step
from aimole_core.norm_optimal import spectral_norm
from core_plants import LinearPlant, one_blas_thread  # noqa: F401 (autouse fixture)

N = 40


@pytest.fixture(scope="module")
def problem():
    plant = LinearPlant()
    g = plant.lifted_matrix(N)
    t = np.arange(N)
    reference = np.stack([0.3 * np.sin(t / 6.0), 0.2 * (1 - np.cos(t / 5.0))], 1)
    u = 0.1 * np.stack([np.cos(t / 4.0), np.sin(t / 7.0)], 1)
    y = plant.run_trial(u)[1:] @ plant.c.T
    return plant, g, reference, u, reference - y


def closed_form_weights(g, num_outputs, num_inputs):
    """Weights from explicitly assembled block rows/columns [P^{o1} .. P^{oR}], [P^{1r}; ..]."""
    blocks = [[g[o::num_outputs, r::num_inputs] for r in range(num_inputs)] for o in range(num_outputs)]
    w = np.array([1.0 / np.linalg.norm(np.hstack(blocks[o]), 2) for o in range(num_outputs)])
    s = np.array([np.linalg.norm(np.vstack([blocks[o][r] for o in range(num_outputs)]), 2)
                  for r in range(num_inputs)])
    return w, s


def test_spectral_norm_equals_dense_svd():
    matrix = np.tril(np.random.default_rng(0).normal(size=(150, 260)))
    assert spectral_norm(matrix) == pytest.approx(np.linalg.norm(matrix, 2), rel=1e-9)
    causal = np.kron(np.tril(np.ones((100, 100))), np.ones((2, 3))) * np.random.default_rng(1).normal(size=(200, 300))
    assert spectral_norm(causal, (2, 3)) == pytest.approx(np.linalg.norm(causal, 2), rel=1e-9)


def test_spectral_norm_falls_back_to_the_dense_svd_when_lanczos_fails(monkeypatch):
    from scipy.sparse.linalg import ArpackNoConvergence

    import aimole_core.norm_optimal as norm_optimal

    def failing_svds(*args, **kwargs):
        raise ArpackNoConvergence("no convergence", np.array([]), np.array([]))

    monkeypatch.setattr(norm_optimal, "svds", failing_svds)
    matrix = np.tril(np.random.default_rng(2).normal(size=(120, 200)))
    assert spectral_norm(matrix) == pytest.approx(np.linalg.norm(matrix, 2), rel=1e-12)


def test_spectral_norm_rejects_non_finite_matrices():
    matrix = np.ones((100, 100))
    matrix[3, 7] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        spectral_norm(matrix)
    with pytest.raises(ValueError, match="non-finite"):
        autonomous_weights(np.full((4, 4), np.inf), 2, 2)


def test_autonomous_weights_are_the_block_spectral_norms(problem):
    _, g, *_ = problem
    w_bar, s_bar = autonomous_weights(g, 2, 2)
    w_ref, s_ref = closed_form_weights(g, 2, 2)
    np.testing.assert_allclose(w_bar, w_ref, rtol=1e-9)
    np.testing.assert_allclose(s_bar, s_ref, rtol=1e-9)


@pytest.mark.parametrize("damping", [1.0, 1e-2, 1e-5])
def test_step_with_true_lifted_matrix_is_the_closed_form_norm_optimal_step(problem, damping):
    _, g, _, u, error = problem
    w_bar, s_bar = autonomous_weights(g, 2, 2)
    big_w = np.kron(np.eye(N), np.diag(w_bar))
    big_s = np.kron(np.eye(N), np.diag(s_bar))
    learning_matrix = np.linalg.solve(g.T @ big_w @ g + damping * big_s, g.T @ big_w)
    expected = u + (learning_matrix @ error.ravel()).reshape(N, 2)
    actual = norm_optimal_step(g, error, u, w_bar, s_bar, damping=damping)
    np.testing.assert_allclose(actual, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_several_dampings_at_once_equal_separate_solves(problem):
    _, g, _, u, error = problem
    w_bar, s_bar = autonomous_weights(g, 2, 2)
    together = norm_optimal_deltas(g, error, w_bar, s_bar, [1e-4, 1e-1, 3.0])
    for delta, lam in zip(together, [1e-4, 1e-1, 3.0]):
        single = norm_optimal_step(g, error, u, w_bar, s_bar, damping=lam) - u
        np.testing.assert_allclose(delta, single, rtol=1e-7, atol=1e-10)


def test_the_golub_kahan_solver_equals_the_closed_form_over_many_iterations():
    """The bidiagonalisation keeps its bases in buffers that grow past their first size
    (32 rows): a problem needing well over 32 iterations must still give the closed form."""
    from aimole_core.norm_optimal import damped_least_squares

    rng = np.random.default_rng(5)
    a = rng.standard_normal((200, 150)) * np.logspace(0, -4, 150)  # ill-conditioned columns
    b = rng.standard_normal(200)
    iterations = []

    def matvec(z):
        iterations.append(1)
        return a @ z

    dampings = [1e-6, 1e-2]
    got = damped_least_squares(matvec, lambda w: a.T @ w, b, 150, dampings)
    assert len(iterations) > 64
    for solution, lam in zip(got, dampings):
        expected = np.linalg.solve(a.T @ a + lam * np.eye(150), a.T @ b)
        np.testing.assert_allclose(solution, expected, rtol=1e-6, atol=1e-8 * np.abs(expected).max())


def test_paper_step_on_the_true_plant_reduces_the_error(problem):
    plant, g, reference, u, error = problem
    w_bar, s_bar = autonomous_weights(g, 2, 2)
    u_next = norm_optimal_step(g, error, u, w_bar, s_bar)
    new_error = reference - plant.run_trial(u_next)[1:] @ plant.c.T
    assert np.linalg.norm(new_error) < 0.9 * np.linalg.norm(error)


def test_limited_step_is_the_constrained_minimiser_of_the_same_cost(problem):
    _, g, _, u, error = problem
    w_bar, s_bar = autonomous_weights(g, 2, 2)
    free = norm_optimal_step(g, error, u, w_bar, s_bar, damping=1e-3)
    low = np.array([-0.2, -0.15])
    high = np.array([0.25, 0.15])
    assert np.any(free < low) or np.any(free > high)  # the limits are active
    limited = norm_optimal_step(g, error, u, w_bar, s_bar, (low, high), damping=1e-3)
    assert np.all(limited >= low) and np.all(limited <= high)
    # independent dense bounded least squares of || W^1/2 (e - G d) ||^2 + lambda || S^1/2 d ||^2
    sw = np.sqrt(np.tile(w_bar, N))
    ss = np.sqrt(np.tile(s_bar, N) * 1e-3)
    matrix = np.vstack([sw[:, None] * g, np.diag(ss)])
    rhs = np.concatenate([sw * error.ravel(), np.zeros(2 * N)])
    dense = lsq_linear(matrix, rhs, bounds=((np.tile(low, N) - u.ravel()), (np.tile(high, N) - u.ravel())),
                       method="bvls", tol=1e-14)
    np.testing.assert_allclose((limited - u).ravel(), dense.x, atol=1e-6)
    assert not np.allclose(limited, np.clip(free, low, high), atol=1e-4)  # not a clipped step
