"""Predictive mode: the GP with a stable linear mean, the trial-level trust region, learning."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import AIMOLE, Trial, learn, learning_update
from aimole_core.dynamics_model import GPDynamicsModel, stable_linear_fit
from aimole_core.predictive_step import (GROW_FACTOR, SHRINK_FACTOR, after_trial, initial_state,
                                         model_trials, step_norm)
from core_plants import LinearPlant, NonlinearPlant3, one_blas_thread  # noqa: F401 (autouse fixture)
from test_core_learning import smooth_reference


def random_trials(plant, count, num_samples, amplitude, seed):
    rng = np.random.default_rng(seed)
    trials = []
    for _ in range(count):
        u = amplitude * rng.standard_normal((num_samples, plant.b.shape[1]))
        trials.append((u, plant.run_trial(u)))
    return trials


def test_stable_linear_fit_recovers_a_stable_linear_plant_exactly():
    plant = LinearPlant()
    regressors, targets = GPDynamicsModel.training_data(random_trials(plant, 2, 80, 1.0, 0), True)
    gain, offset = stable_linear_fit(regressors, targets, 4, increments=True)
    np.testing.assert_allclose(np.eye(4) + gain[:4].T, plant.a, atol=1e-5)
    np.testing.assert_allclose(gain[4:].T, plant.b, atol=1e-5)
    np.testing.assert_allclose(offset, 0.0, atol=1e-6)


def test_stable_linear_fit_projects_unstable_modes_onto_the_unit_circle():
    # x(n+1) = A x(n) + b u with one mode at -1.6 (as steep friction read as a gain) and one
    # stable mode at 0.5: the fit keeps the stable mode, moves the other to modulus 1
    vectors = np.array([[1.0, 0.4], [0.3, 1.0]])
    a = vectors @ np.diag([-1.6, 0.5]) @ np.linalg.inv(vectors)
    rng = np.random.default_rng(1)
    x = rng.standard_normal((200, 2))
    u = rng.standard_normal((200, 1))
    targets = x @ a.T + u @ np.array([[1.0, 0.5]])
    gain, _ = stable_linear_fit(np.hstack([x, u]), targets, 2, increments=False)
    eigenvalues = np.sort(np.linalg.eigvals(gain[:2].T).real)
    np.testing.assert_allclose(eigenvalues, [-1.0, 0.5], atol=1e-6)
    np.testing.assert_allclose(gain[2:], [[1.0, 0.5]], atol=1e-5)  # input part kept (ridge 1e-6)


def test_linear_mean_lets_the_model_extrapolate_beyond_the_trained_inputs():
    plant = LinearPlant()
    trials = random_trials(plant, 3, 60, 0.2, 2)
    far = random_trials(plant, 1, 60, 2.0, 3)[0]  # ten times the trained amplitude
    x, u = far[1][:-1], far[0]
    truth = x @ plant.a.T + u @ plant.b.T
    with_mean = GPDynamicsModel(4, 2, seed=0, linear_mean=True).fit(trials)
    plain = GPDynamicsModel(4, 2, seed=0).fit(trials)
    scale = np.abs(truth - x).max()
    error_with = np.abs(with_mean.step(x, u)[0] - truth).max() / scale
    error_plain = np.abs(plain.step(x, u)[0] - truth).max() / scale
    assert error_with < 1e-3, error_with
    assert error_plain > 10 * error_with  # the SE-only GP falls back to its prior there


def test_linear_mean_model_jacobians_match_finite_differences():
    plant = NonlinearPlant3()
    rng = np.random.default_rng(4)
    trials = [(u, plant.run_trial(u)) for u in 0.4 * rng.standard_normal((2, 30, 3))]
    model = GPDynamicsModel(6, 3, seed=0, linear_mean=True).fit(trials)
    x, u = trials[0][1][5:8], trials[0][0][5:8]
    _, a, b = model.step(x, u)
    # steps well inside each regressor's shortest length scale (original units)
    shortest = model.x_std / np.sqrt(model.inv_sq_lengths.max(axis=0))
    for j in range(6):
        h = 1e-4 * shortest[j]
        dx = np.zeros(6)
        dx[j] = h
        fd = (model.step(x + dx, u)[0] - model.step(x - dx, u)[0]) / (2 * h)
        np.testing.assert_allclose(a[:, :, j], fd, rtol=1e-5, atol=1e-7)
    for j in range(3):
        h = 1e-4 * shortest[6 + j]
        du = np.zeros(3)
        du[j] = h
        fd = (model.step(x, u + du)[0] - model.step(x, u - du)[0]) / (2 * h)
        np.testing.assert_allclose(b[:, :, j], fd, rtol=1e-5, atol=1e-7)


def test_linear_only_model_predicts_with_the_linear_map_alone():
    plant = NonlinearPlant3()
    rng = np.random.default_rng(5)
    trials = [(u, plant.run_trial(u)) for u in 0.4 * rng.standard_normal((2, 30, 3))]
    model = GPDynamicsModel(6, 3, seed=0, linear_mean=True).fit(trials)
    linear = model.linear_only()
    x, u = trials[1][1][:-1], trials[1][0]
    x_next, a, b = linear.step(x, u)
    np.testing.assert_allclose(x_next, x + model.linear_part(np.hstack([x, u])), atol=1e-12)
    np.testing.assert_allclose(a, np.broadcast_to(np.eye(6) + model.linear_gain[:6].T, a.shape))
    np.testing.assert_allclose(b, np.broadcast_to(model.linear_gain[6:].T, b.shape))
    # the fitted model itself is untouched (the residual still shapes its prediction)
    assert np.abs(model.step(x, u)[0] - x_next).max() > 1e-6
    with pytest.raises(ValueError, match="linear_mean"):
        GPDynamicsModel(6, 3, seed=0).fit(trials).linear_only()


def closed_loop_trials(plant, gain, feedforward, count, noise, seed):
    """Trials under ``u = u_ff - K x_measured`` with measurement noise: torques nearly a
    function of the measured states, as on learning trials with a feedback law."""
    rng = np.random.default_rng(seed)
    trials = []
    for _ in range(count):
        x = plant.x0.copy()
        measured, inputs = [x + noise * rng.standard_normal(4)], []
        for u_ff in feedforward:
            u = u_ff - gain @ measured[-1]
            x = plant.a @ x + plant.b @ u
            inputs.append(u)
            measured.append(x + noise * rng.standard_normal(4))
        trials.append((np.array(inputs), np.array(measured)))
    return trials


def test_probes_identify_the_input_gain_that_closed_loop_trials_alone_get_wrong():
    from scipy.linalg import solve_discrete_are

    plant = LinearPlant()
    weight, effort = np.diag([100.0, 100.0, 1.0, 1.0]), 0.01 * np.eye(2)
    riccati = solve_discrete_are(plant.a, plant.b, weight, effort)
    gain = np.linalg.solve(effort + plant.b.T @ riccati @ plant.b, plant.b.T @ riccati @ plant.a)
    times = 0.05 * np.arange(80)
    feedforward = np.stack([np.sin(times), np.cos(0.7 * times)], axis=1)
    trials = closed_loop_trials(plant, gain, feedforward, 3, 1e-3, 0)
    rng = np.random.default_rng(10)
    probes = []
    for u in rng.standard_normal((3, 80, 2)):
        x = plant.run_trial(u)
        probes.append((u, x + 1e-3 * rng.standard_normal(x.shape)))

    def input_gain_error(model):
        return np.linalg.norm(model.linear_gain[4:].T - plant.b) / np.linalg.norm(plant.b)

    alone = GPDynamicsModel(4, 2, seed=0, linear_mean=True).fit(trials)
    with_probes = GPDynamicsModel(4, 2, seed=0, linear_mean=True).fit(trials, linear_trials=probes)
    assert input_gain_error(alone) > 0.1, input_gain_error(alone)  # the closed-loop bias
    assert input_gain_error(with_probes) < 0.02, input_gain_error(with_probes)
    # the residual GPs still learn from the trials alone
    regressors, _ = GPDynamicsModel.training_data(trials, True)
    for gp in with_probes.gps:
        np.testing.assert_allclose(gp.x_mean, regressors.mean(axis=0))


@pytest.mark.parametrize("feedback", [True, False])
def test_feedback_learner_fits_the_linear_part_on_its_probes_too(feedback):
    from core_plants import FeedbackLinearPlant

    plant = FeedbackLinearPlant()
    reference = smooth_reference(40, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, feedback=feedback)
    trials, num_probes, probes = [], 0, []
    while not probes and learner.num_trials < 12:  # until a probe has left the GPs' data
        u, law = learner.next_input(), learner.feedback_law
        x = plant.run_trial(u, feedback=law)
        applied = plant.last_applied_input
        trials.append(Trial(len(trials), applied, x))
        if learner.phase == "probing":
            num_probes = len(trials)
        learner.observe(applied, x)
        if learner.phase == "learning" and len(trials) > num_probes:
            training = learner.rule.training_trials(None, trials)
            chosen = {t.index for t in training}
            probes = [(t.u, t.x) for t in trials[:num_probes] if t.index not in chosen]
    assert probes
    with_probes = GPDynamicsModel(4, 2, seed=0, linear_mean=True).fit(
        [(t.u, t.x) for t in training], linear_trials=probes)
    without = GPDynamicsModel(4, 2, seed=0, linear_mean=True).fit([(t.u, t.x) for t in training])
    assert np.abs(without.linear_gain - with_probes.linear_gain).max() > 1e-6
    # with a feedback law the probes feed the linear part; feedforward trials alone otherwise
    expected = with_probes if feedback else without
    np.testing.assert_allclose(learner.model.linear_gain, expected.linear_gain, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("shrink", [0.0, 1e-9])
def test_predictive_rule_falls_back_to_the_linear_part_when_the_gp_step_is_unmeasurable(
        monkeypatch, shrink):
    import aimole_core.predictive_step as predictive_module

    plant = NonlinearPlant3()
    rng = np.random.default_rng(6)
    trials = [(u, plant.run_trial(u)) for u in 0.4 * rng.standard_normal((3, 30, 3))]
    reference = 0.3 * np.ones((30, 3))
    noise_std = np.full(3, 1e-4)
    real_delta = predictive_module.predictive_delta
    seen = []

    def degenerate_for_the_gp(model, *args):
        # stands in for a GP model whose roll-out explodes along the anchor: no step, or one
        # far too small to show above the measurement noise
        seen.append(bool(np.any(model.weights)))
        delta, cost, damping, output = real_delta(model, *args)
        return (shrink * delta if seen[-1] else delta), cost, damping, output

    monkeypatch.setattr(predictive_module, "predictive_delta", degenerate_for_the_gp)
    u_next, model, report = learning_update(trials, reference, plant.c, None, "predictive",
                                            seed=0, noise_std=noise_std)
    assert seen == [True, False]  # the GP model first, then its linear part
    assert not np.any(model.weights) and report.linear_only
    anchor_u = trials[-1][0]
    # a real step (the radius is sqrt(90) probe units)
    assert step_norm(u_next - anchor_u, np.sqrt(np.mean(anchor_u**2, axis=0))) > 0.1


def test_predictive_rule_keeps_a_measurable_gp_step():
    plant = NonlinearPlant3()
    rng = np.random.default_rng(6)
    trials = [(u, plant.run_trial(u)) for u in 0.4 * rng.standard_normal((3, 30, 3))]
    u_next, model, report = learning_update(trials, 0.3 * np.ones((30, 3)), plant.c, None,
                                            "predictive", seed=0, noise_std=np.full(3, 1e-4))
    anchor_u = trials[-1][0]
    assert np.any(model.weights) and not report.linear_only
    assert step_norm(u_next - anchor_u, np.sqrt(np.mean(anchor_u**2, axis=0))) > 0.1


def _state_after_step(reference, anchor_output, radius, predicted_cost, step_length):
    u = np.ones((len(reference), 1))
    x = np.vstack([np.zeros((1, 1)), anchor_output])
    state = initial_state(0, u, x)
    from dataclasses import replace
    return replace(state, radius=radius, output_weights=np.ones(1), predicted_cost=predicted_cost,
                   step_length=step_length)


def test_trust_region_grows_on_a_good_trial_and_moves_the_anchor():
    reference = np.zeros((4, 1))
    c = np.eye(1)
    state = _state_after_step(reference, np.ones((4, 1)), 2.0, predicted_cost=1.0, step_length=2.0)
    better = np.vstack([np.zeros((1, 1)), 0.5 * np.ones((4, 1))])  # cost 1.0: as predicted
    new, rho = after_trial(state, 3, 2 * np.ones((4, 1)), better, reference, c)
    assert rho == pytest.approx(1.0)
    assert new.radius == pytest.approx(GROW_FACTOR * 2.0)
    assert new.anchor == 3 and np.array_equal(new.anchor_states, better)


def test_trust_region_shrinks_and_keeps_the_anchor_after_a_worse_trial():
    reference = np.zeros((4, 1))
    c = np.eye(1)
    state = _state_after_step(reference, np.ones((4, 1)), 2.0, predicted_cost=1.0, step_length=2.0)
    worse = np.vstack([np.zeros((1, 1)), 2 * np.ones((4, 1))])
    new, rho = after_trial(state, 3, 2 * np.ones((4, 1)), worse, reference, c)
    assert rho < 0.0
    assert new.radius == pytest.approx(SHRINK_FACTOR * 2.0)
    assert new.anchor == 0 and np.array_equal(new.anchor_input, state.anchor_input)


def test_model_leaves_out_a_failed_long_step_but_learns_from_a_failed_short_one():
    anchor_u = np.ones((10, 1))
    state = initial_state(4, anchor_u, np.zeros((11, 1)))  # input scale 1, radius sqrt(10)

    def trial(index, offset):
        return Trial(index, anchor_u + offset, np.full((11, 1), float(index)))

    improving = [trial(2, 0.5), trial(3, 0.2), trial(4, 0.0)]
    long_failure, short_failure = trial(5, 3.0), trial(6, 0.3)  # norms 9.5 and 0.95
    chosen = model_trials(improving, [long_failure, short_failure], state, 3)
    assert [t.x[0, 0] for t in chosen] == [3.0, 4.0, 6.0]  # newest inside the radius, in order
    # a young model (one improving trial) learns from whatever there is, newest first
    young = model_trials([trial(4, 0.0)], [long_failure], state, 3)
    assert [t.x[0, 0] for t in young] == [4.0, 5.0]


def test_step_norm_is_in_units_of_the_probe_and_a_silent_probe_is_rejected():
    probe = np.column_stack([np.full(10, 2.0), np.full(10, -0.5)])
    state = initial_state(0, probe, np.zeros((11, 2)))
    assert step_norm(probe, state.input_scale) == pytest.approx(np.sqrt(20))
    with pytest.raises(ValueError):
        initial_state(0, np.column_stack([np.ones(10), np.zeros(10)]), np.zeros((11, 2)))


def test_predictive_mode_solves_a_linear_mimo_plant_exactly_once_the_radius_allows():
    plant = LinearPlant()
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=10, mode="predictive")
    eps = result.normalized_errors
    # the radius doubles from the probe's size while the model predicts exactly; then the
    # linear-mean model is the plant and one step reaches the reference
    assert all(later < earlier for earlier, later in zip(eps[2:], eps[3:])), eps
    assert eps[-1] < 1e-6, eps


def test_predictive_mode_converges_on_a_nonlinear_plant_within_input_limits():
    plant = NonlinearPlant3()
    reference = smooth_reference(40, [0.5, -0.4, 0.3], plant.c @ plant.x0)
    low, high = np.full(3, -2.0), np.full(3, 2.0)
    result = learn(plant, reference, plant.c, 0.05, trials=9, input_limits=(low, high),
                   mode="predictive")
    stacked = np.array(result.inputs)
    assert np.all(stacked >= low) and np.all(stacked <= high)
    assert result.normalized_errors[-1] < 0.02, result.normalized_errors


def test_predictive_mode_replay_reproduces_every_input():
    plant = NonlinearPlant3()
    reference = smooth_reference(30, [0.4, -0.3, 0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=6, seed=3, num_inputs=3, mode="predictive")
    replay = AIMOLE(reference, plant.c, 0.05, seed=3, num_inputs=3, mode="predictive")
    for u, x in zip(result.inputs, result.states):
        np.testing.assert_allclose(replay.next_input(), u, rtol=0, atol=1e-12)
        replay.observe(u, x)
    assert replay.last_report.anchor is not None and replay.last_report.trust_radius > 0


@pytest.mark.parametrize("feedback", [False, True])
def test_predictive_step_solves_the_model_longer_when_a_law_keeps_the_trial_on_the_prediction(
        monkeypatch, feedback):
    """Under a feedback law the trial follows the prediction, and the step solves the model's
    problem further (:data:`FEEDBACK_SOLVER_ITERATIONS`): on a friction plant the lifted map is
    badly conditioned and a short solve stops far above the model's optimum; open loop the
    shorter solve stays (a longer one steps further into where the model is wrong)."""
    import aimole_core.predictive_step as predictive_module
    from core_plants import FeedbackStictionPlant

    plant = FeedbackStictionPlant()
    t = np.arange(1, 61) / 60
    reference = np.stack([0.5 * np.sin(np.pi * t) ** 2, -0.3 * np.sin(np.pi * t) ** 2], 1)
    limits = (np.array([-20.0, -10.0]), np.array([20.0, 10.0]))
    solve = predictive_module.predictive_delta
    used, gains = [], []

    def compared(model, state, ref, output_matrix, w_bar, s_bar, input_limits, count):
        result = solve(model, state, ref, output_matrix, w_bar, s_bar, input_limits, count)
        short = solve(model, state, ref, output_matrix, w_bar, s_bar, input_limits,
                      predictive_module.SOLVER_ITERATIONS)
        used.append(count)
        gains.append(short[1] / result[1])  # the same iterates: the longer solve only goes on
        return result

    monkeypatch.setattr(predictive_module, "predictive_delta", compared)
    learner = AIMOLE(reference, plant.c, plant.ts, input_limits=limits, mode="predictive", seed=0,
                     feedback=feedback)
    for _ in range(7):
        u = learner.next_input()
        x = plant.run_trial(u, feedback=learner.feedback_law)
        learner.observe(plant.last_applied_input, x)
    assert len(used) >= 3, used
    if not feedback:
        assert set(used) == {predictive_module.SOLVER_ITERATIONS} and set(gains) == {1.0}
        return
    assert set(used) == {predictive_module.FEEDBACK_SOLVER_ITERATIONS}
    assert min(gains) >= 1.0, gains
    assert max(gains) > 2.0, gains  # the short solve stopped at more than twice the cost
