"""GP evidence, predictions and gradients against scikit-learn and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from aimole_core.gaussian_process import (DEFAULT_LENGTH_SCALE_BOUNDS, DEFAULT_NOISE_VARIANCE_BOUNDS,
                                          DEFAULT_SIGNAL_VARIANCE_BOUNDS, GaussianProcess,
                                          Hyperparameters)
from core_plants import one_blas_thread  # noqa: F401 (autouse fixture)


def dataset(seed: int = 1, n: int = 70):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3)) * [1.0, 2.0, 0.5] + [3.0, 0.0, 1.0]
    y = np.sin(x[:, 0]) + 0.3 * x[:, 1] ** 2 - x[:, 2] + 0.05 * rng.normal(size=n)
    return x, y


def sklearn_gp(hyp: Hyperparameters, fixed: bool = True) -> GaussianProcessRegressor:
    bounds = "fixed" if fixed else None
    kernel = (ConstantKernel(hyp.signal_variance, bounds or DEFAULT_SIGNAL_VARIANCE_BOUNDS)
              * RBF(hyp.length_scales, bounds or DEFAULT_LENGTH_SCALE_BOUNDS)
              + WhiteKernel(hyp.noise_variance, bounds or DEFAULT_NOISE_VARIANCE_BOUNDS))
    return GaussianProcessRegressor(kernel, optimizer=None if fixed else "fmin_l_bfgs_b",
                                    normalize_y=True, alpha=0.0, n_restarts_optimizer=0 if fixed else 4,
                                    random_state=0)


HYP = Hyperparameters(np.array([0.7, 1.3, 2.0]), 1.7, 0.02)


def test_evidence_and_predictions_equal_sklearn_at_fixed_hyperparameters():
    x, y = dataset()
    gp = GaussianProcess(HYP).fit(x, y)
    # same normalisation on both sides: sklearn gets our standardised inputs, normalises y itself
    reference = sklearn_gp(HYP).fit(gp.normalise_inputs(x), y)
    assert gp.log_marginal_likelihood()[0] == pytest.approx(reference.log_marginal_likelihood_value_, rel=1e-8)

    x_new = np.random.default_rng(5).normal(size=(25, 3)) * [1.0, 2.0, 0.5] + [3.0, 0.0, 1.0]
    mean, var = gp.predict(x_new, return_var=True, include_noise=True)
    ref_mean, ref_std = reference.predict(gp.normalise_inputs(x_new), return_std=True)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-8)
    np.testing.assert_allclose(var, ref_std**2, rtol=1e-8)


def test_optimised_evidence_at_least_sklearns():
    x, y = dataset(seed=3)
    gp = GaussianProcess(restarts=2, seed=0).fit(x, y)
    start = Hyperparameters(np.ones(3), 1.0, 1e-2)
    reference = sklearn_gp(start, fixed=False).fit(gp.normalise_inputs(x), y)
    assert gp.log_marginal_likelihood_value >= reference.log_marginal_likelihood_value_ - 1e-3
    # the reported optimum is the evidence of the stored hyperparameters
    assert gp.log_marginal_likelihood()[0] == pytest.approx(gp.log_marginal_likelihood_value, rel=1e-12)


def test_evidence_gradient_matches_central_differences():
    x, y = dataset(seed=4, n=40)
    gp = GaussianProcess(HYP).fit(x, y)
    theta = HYP.to_log() + np.array([0.1, -0.2, 0.3, 0.2, -0.5])
    _, grad = gp.log_marginal_likelihood(theta, gradient=True)
    step = 1e-6
    fd = [(gp.log_marginal_likelihood(theta + step * e)[0] - gp.log_marginal_likelihood(theta - step * e)[0])
          / (2 * step) for e in np.eye(theta.size)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("max_centres", [400, 30])
def test_mean_gradient_matches_central_differences(max_centres):
    x, y = dataset(seed=6, n=60)
    gp = GaussianProcess(HYP, max_centres=max_centres).fit(x, y)
    assert gp.sparse == (max_centres < 60)
    points = x[:5] + 0.1
    grad = gp.mean_gradient(points)
    step = 1e-6
    fd = np.stack([(gp.predict(points + step * e) - gp.predict(points - step * e)) / (2 * step)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_dtc_with_every_training_point_as_inducing_input_is_the_exact_gp():
    x, y = dataset(seed=8, n=40)
    exact = GaussianProcess(HYP, predictor="exact").fit(x, y)
    dtc = GaussianProcess(HYP, max_centres=40, predictor="sparse").fit(x, y)
    assert dtc.sparse and not exact.sparse
    probe = np.random.default_rng(2).normal(size=(10, 3)) + [3.0, 0.0, 1.0]
    m_exact, v_exact = exact.predict(probe, return_var=True)
    m_dtc, v_dtc = dtc.predict(probe, return_var=True)
    np.testing.assert_allclose(m_dtc, m_exact, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(v_dtc, v_exact, rtol=1e-5, atol=1e-9)


def test_duplicate_samples_at_rest_do_not_break_the_fit():
    x = np.zeros((40, 2))
    x[20:, 0] = np.linspace(0, 1, 20)
    y = np.zeros(40)
    y[20:] = x[20:, 0] ** 2
    gp = GaussianProcess(restarts=1).fit(x, y)
    mean = gp.predict(np.array([[0.0, 0.0], [0.5, 0.0]]))
    assert np.all(np.isfinite(mean))
    assert mean[1] == pytest.approx(0.25, abs=0.02)
