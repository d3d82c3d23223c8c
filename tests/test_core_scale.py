"""The matrix-free learner update gives the dense path's next input (issue 11), every mode."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

lifted_module = importlib.import_module("aimole_core.lifted_operator")
rollout_module = importlib.import_module("aimole_core.rollout")  # the package exports a function of that name
from aimole_core import AIMOLE, MODES
from core_plants import NonlinearPlant3, one_blas_thread, single_blas_thread  # noqa: F401 (autouse fixture)

N = 300
LEARNING_UPDATES = 3


def reference_for(plant, num_samples):
    s = np.arange(1, num_samples + 1) / num_samples
    bump = np.sin(np.pi * s) ** 2
    return plant.c @ plant.x0 + np.stack([0.5 * bump, -0.4 * bump * np.cos(np.pi * s), 0.3 * bump], 1)


@pytest.mark.parametrize("mode", MODES)
def test_matrix_free_update_equals_the_dense_one_at_n_300(mode, monkeypatch):
    plant = NonlinearPlant3(sample_time=0.01)
    reference = reference_for(plant, N)
    # limits the paper step would leave, so the bounded solve is exercised as well
    limits = (np.full(3, -1.2), np.full(3, 1.2))
    dense_learner = AIMOLE(reference, plant.c, 0.01, input_limits=limits, mode=mode, seed=0)
    free_learner = AIMOLE(reference, plant.c, 0.01, input_limits=limits, mode=mode, seed=0)
    compared = 0
    while compared < LEARNING_UPDATES:
        u = dense_learner.next_input()
        x = plant.run_trial(u)
        # the dense path: dense P and the batched model step in every roll-out
        monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 10**9)
        monkeypatch.setattr(rollout_module, "FUSED_MIN_SAMPLES", 10**9)
        dense_learner.observe(u, x)
        # the long-trial path: matrix-free P and the fused single-point step
        monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 0)
        monkeypatch.setattr(rollout_module, "FUSED_MIN_SAMPLES", 0)
        free_learner.observe(u, x)
        if dense_learner.phase == "learning":
            expected, got = dense_learner.next_input(), free_learner.next_input()
            assert np.linalg.norm(got - expected) <= 1e-6 * np.linalg.norm(expected), (mode, compared)
            # and the step itself, not only the (much larger) input, agrees closely
            anchor = (dense_learner.rule.state.anchor_input if mode == "predictive"
                      else dense_learner._trials[-1].u)
            step = np.linalg.norm(expected - anchor)
            if step > 0.0:
                assert np.linalg.norm(got - expected) <= 1e-5 * step, (mode, compared)
            compared += 1
    assert dense_learner.normalized_errors == free_learner.normalized_errors


@pytest.fixture(scope="module")
def long_trial_model():
    from aimole_core.dynamics_model import GPDynamicsModel

    plant = NonlinearPlant3(sample_time=0.01)
    rng = np.random.default_rng(3)
    trials = []
    for k in range(3):
        t = np.arange(150)[:, None]
        u = 0.5 * np.sin(t * np.array([0.05, 0.08, 0.12]) + k) + 0.05 * rng.standard_normal((150, 3))
        trials.append((u, plant.run_trial(u)))
    # DTC predictor (450 points, 100 centres), as on long trials
    with single_blas_thread():  # module fixtures run outside the autouse one-thread fixture
        model = GPDynamicsModel(6, 3, max_hyper_points=100, max_centres=100, linear_mean=True).fit(trials)
    return model, plant, trials


def test_fused_single_point_step_equals_the_batched_step_and_finite_differences(long_trial_model):
    model, _, trials = long_trial_model
    u, x = trials[1]
    assert model.gps[0].sparse
    xs, us = x[10:14] + 0.01, u[10:14] - 0.02
    out, a, b = model.step(xs, us)
    for k in range(4):
        jac = np.empty((6, 9))
        np.testing.assert_allclose(model.step_one(xs[k], us[k], jac), out[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(jac[:, :6], a[k], rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(jac[:, 6:], b[k], rtol=1e-8, atol=1e-10)
        # independent truth: central differences of the fused mean itself
        h = 1e-4  # the DTC sum rounds at ~1e-10 of the state: no smaller step
        v = np.concatenate([xs[k], us[k]])
        fd = np.column_stack([
            (model.step_one((v + h * e)[:6], (v + h * e)[6:], np.empty((6, 9)))
             - model.step_one((v - h * e)[:6], (v - h * e)[6:], np.empty((6, 9)))) / (2 * h)
            for e in np.eye(9)])
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(jac).max())
    # the linear part alone (zero GP weights) is its own fused model
    linear = model.linear_only()
    jac = np.empty((6, 9))
    np.testing.assert_allclose(linear.step_one(xs[0], us[0], jac), linear.step(xs[:1], us[:1])[0][0],
                               rtol=1e-12, atol=1e-14)


def test_fused_anchored_rollout_reproduces_the_trial_and_matches_the_batched_one(long_trial_model, monkeypatch):
    from aimole_core.rollout import anchored_rollout

    model, _, trials = long_trial_model
    u, x = trials[-1]
    monkeypatch.setattr(rollout_module, "FUSED_MIN_SAMPLES", 0)
    states, a0, b0 = anchored_rollout(model, x, u, np.zeros((1,) + u.shape))
    assert np.array_equal(states[0], x)  # exactly: the base comes from the same arithmetic
    # the shortcut for delta = 0 is what the loop gives for a step that rounds away
    tiny = np.full((1,) + u.shape, 1e-300)
    states_tiny, a_tiny, b_tiny = anchored_rollout(model, x, u, tiny)
    assert np.array_equal(states_tiny, states) and np.array_equal(a_tiny, a0) and np.array_equal(b_tiny, b0)
    delta = 0.05 * np.sin(np.arange(u.shape[0])[:, None] * np.array([0.05, 0.02, 0.04]))[None]
    fused = anchored_rollout(model, x, u, delta)
    monkeypatch.setattr(rollout_module, "FUSED_MIN_SAMPLES", 10**9)
    batched = anchored_rollout(model, x, u, delta)
    for got, expected in zip(fused, batched):
        np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("mode", ["trust_region", "paper"])
def test_an_overflowing_matrix_free_jacobian_never_lets_a_non_finite_step_out(mode, monkeypatch):
    import aimole_core.paper_rule as paper_module
    import aimole_core.trust_region as trust_region_module
    from aimole_core.learner import learning_update
    from aimole_core.lifted_operator import LiftedJacobian
    from core_plants import LinearPlant

    plant = LinearPlant()
    t = np.arange(1, 41)[:, None] / 40
    reference = plant.c @ plant.x0 + np.sin(np.pi * t) ** 2 * np.array([0.3, -0.2])
    u = 0.1 * np.sin(np.arange(40)[:, None] * np.array([0.2, 0.3]))
    trials = [(u, plant.run_trial(u)), (2 * u, plant.run_trial(2 * u))]

    def exploding(model, x, u_applied, c):
        # an unstable contact-stiff model over a long trial: finite A_n whose products overflow
        num_samples = u_applied.shape[0]
        a = np.broadcast_to(1e30 * np.eye(4), (num_samples, 4, 4)).copy()
        a[5, 0, 1] = np.nan
        return LiftedJacobian.from_state_space(a, np.ones((num_samples, 4, 2)), c)

    def exploding_rollout(model, x0, inputs, c):
        return np.zeros((inputs.shape[0], 2)), exploding(model, None, inputs, c)

    monkeypatch.setattr(trust_region_module, "measured_linear_operator", exploding)
    for module in (paper_module, trust_region_module):
        monkeypatch.setattr(module, "rollout_with_operator", exploding_rollout)
    for limits in (None, (np.full(2, -0.15), np.full(2, 0.15))):
        with np.errstate(all="ignore"):
            u_next, _, report = learning_update(trials, reference, plant.c, limits, mode, 0)
        assert np.all(np.isfinite(u_next))
        assert np.isfinite(report.damping)
