"""The time-varying LQR feedback: Riccati recursion, closed-loop stability, laws, learning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from aimole_core import (AIMOLE, FeedbackLaw, LearningProblem, can_apply_feedback, closed_loop_report,
                         design_feedback, learn, riccati_gains)
from aimole_core.correction_bound import (best_trial_bound, correction_bound, demanded_correction,
                                          diverged, measured_bound, recorded_bounds)
from aimole_core.feedback import stationary_cost, windowed_weights
from core_plants import (FeedbackLinearPlant, LinearModel, LinearPlant, LoopedPlant,  # noqa: F401
                         NonlinearPlant3, one_blas_thread)
from test_core_learning import smooth_reference


def double_integrators(ts: float = 0.01):
    """Two unstable-free but marginally stable double integrators (a hard case for LQR)."""
    a = np.eye(4)
    a[0, 2] = a[1, 3] = ts
    b = np.zeros((4, 2))
    b[0, 0], b[1, 1], b[2, 0], b[3, 1] = 0.5 * ts**2 / 0.3, 0.5 * ts**2 / 0.1, ts / 0.3, ts / 0.1
    return a, b


def test_riccati_recursion_converges_to_the_dare_solution_over_a_long_horizon():
    a, b = double_integrators()
    q = np.diag([1e4, 5e3, 1.0, 2.0])
    r = np.diag([0.1, 0.3])
    horizon = 4000
    gains, cost = riccati_gains(np.repeat(a[None], horizon, 0), np.repeat(b[None], horizon, 0),
                                q, r, terminal=np.zeros((4, 4)))
    x = solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a)
    np.testing.assert_allclose(cost[0], x, rtol=1e-8)
    np.testing.assert_allclose(gains[0], k, rtol=1e-8)
    # the last gain sees only one step to go: the one-step optimum with terminal weight 0 is 0
    np.testing.assert_allclose(gains[-1], 0.0, atol=1e-12)


def unstable_double_integrators(ts: float = 0.01):
    """:func:`double_integrators` with a destabilising stiffness (a toppling load): open loop
    spectral radius 1.02."""
    a, b = double_integrators(ts)
    a[2, 0] = a[3, 1] = 4.0 * ts
    return a, b


def test_a_stationary_terminal_weight_makes_every_gain_the_infinite_horizon_gain():
    a, b = unstable_double_integrators()
    c = np.hstack([np.eye(2), np.zeros((2, 2))])
    q, r = c.T @ c, np.diag([1e-2, 1e-2])  # position-only Q, as the autonomous design has
    horizon = 200
    a_n, b_n = np.repeat(a[None], horizon, 0), np.repeat(b[None], horizon, 0)
    x = solve_discrete_are(a, b, q, r)
    np.testing.assert_allclose(stationary_cost(a, b, q, r), x, rtol=1e-10)
    k = np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a)
    gains, _ = riccati_gains(a_n, b_n, q, r, terminal=stationary_cost(a, b, q, r))
    np.testing.assert_allclose(gains, np.broadcast_to(k, gains.shape), rtol=1e-8, atol=1e-10)
    radii = np.max(np.abs(np.linalg.eigvals(a_n - b_n @ gains)), axis=1)
    assert np.all(radii < 0.96)
    # ending with the stage weight Q instead leaves the last samples unstable on this plant
    ends_at_q, _ = riccati_gains(a_n, b_n, q, r, terminal=q)
    assert np.max(np.abs(np.linalg.eigvals(a[None] - b[None] @ ends_at_q[-3:]))) > 1.0


def test_a_plant_no_input_can_stabilise_keeps_the_stage_weight_as_terminal():
    a, _ = unstable_double_integrators()
    q = np.eye(4)
    np.testing.assert_array_equal(stationary_cost(a, np.zeros((4, 2)), q, np.eye(2)), q)


def test_the_designed_law_is_stable_to_the_last_sample_on_an_unstable_plant():
    a, b = unstable_double_integrators()
    c = np.hstack([np.eye(2), np.zeros((2, 2))])
    num_samples = 150
    u_ff = np.zeros((num_samples, 2))
    states = np.zeros((num_samples + 1, 4))  # at rest at the unstable equilibrium
    for horizon in (1, 4, 16, None):
        law = design_feedback(LinearModel(a, b), states, u_ff, c, horizon=horizon)
        radii = np.max(np.abs(np.linalg.eigvals(a - b @ law.gains)), axis=1)
        assert law.spectral_radius < 1.0 and radii[-1] < 1.0, (horizon, radii[-5:])


def test_riccati_recursion_is_the_exact_minimiser_on_a_short_time_varying_problem():
    rng = np.random.default_rng(1)
    n, m, r_dim = 6, 3, 2
    a = rng.standard_normal((n, m, m)) * 0.6
    b = rng.standard_normal((n, m, r_dim))
    q, r, terminal = np.eye(m), 0.5 * np.eye(r_dim), 2.0 * np.eye(m)
    gains, cost = riccati_gains(a, b, q, r, terminal)
    x0 = rng.standard_normal(m)

    def total_cost(inputs):
        x, total = x0, 0.0
        for k in range(n):
            total += x @ q @ x + inputs[k] @ r @ inputs[k]
            x = a[k] @ x + b[k] @ inputs[k]
        return total + x @ terminal @ x

    x, inputs = x0, []
    for k in range(n):
        inputs.append(-gains[k] @ x)
        x = a[k] @ x + b[k] @ inputs[-1]
    inputs = np.array(inputs)
    best = total_cost(inputs)
    assert best == pytest.approx(x0 @ cost[0] @ x0, rel=1e-10)
    for _ in range(20):  # any other input sequence costs more
        assert total_cost(inputs + 1e-2 * rng.standard_normal(inputs.shape)) > best


def test_the_autonomous_design_stabilises_a_known_linear_plant():
    plant = LinearPlant()
    num_samples = 60
    model = LinearModel(plant.a, plant.b)
    u_ff = 0.3 * np.sin(np.linspace(0, 3, num_samples))[:, None] * np.ones(2)
    states = np.empty((num_samples + 1, 4))
    states[0] = plant.x0
    for n in range(num_samples):
        states[n + 1] = plant.a @ states[n] + plant.b @ u_ff[n]
    law = design_feedback(model, states, u_ff, plant.c, horizon=1)
    closed = plant.a - plant.b @ law.gains
    radii = np.max(np.abs(np.linalg.eigvals(closed)), axis=1)
    assert np.all(radii < 1.0) and law.spectral_radius == pytest.approx(radii.max())
    # the open loop is lightly damped: the feedback must make it decay faster
    assert radii.max() < np.max(np.abs(np.linalg.eigvals(plant.a)))
    radius, transient = closed_loop_report(np.repeat(plant.a[None], num_samples, 0),
                                           np.repeat(plant.b[None], num_samples, 0), law.gains)
    assert radius == pytest.approx(law.spectral_radius) and np.isfinite(transient)
    # lifted closed loop from an input disturbance to the outputs is smaller than the open loop's
    push = 0.2 * np.random.default_rng(0).standard_normal((num_samples, 2))
    x_open, x_closed = states[0].copy(), states[0].copy()
    open_error, closed_error = [], []
    for n in range(num_samples):
        x_open = plant.a @ x_open + plant.b @ (u_ff[n] + push[n])
        x_closed = plant.a @ x_closed + plant.b @ (law.applied_input(n, x_closed) + push[n])
        open_error.append(plant.c @ (x_open - states[n + 1]))
        closed_error.append(plant.c @ (x_closed - states[n + 1]))
    assert np.linalg.norm(closed_error) < 0.5 * np.linalg.norm(open_error)


def test_windowed_weights_of_the_whole_trial_are_the_ilc_weights():
    from aimole_core import autonomous_weights, lifted_jacobian

    plant = LinearPlant()
    a = np.repeat(plant.a[None], 40, 0)
    b = np.repeat(plant.b[None], 40, 0)
    w_ilc, s_ilc = autonomous_weights(lifted_jacobian(a, b, plant.c), 2, 2)
    w, s = windowed_weights(a, b, plant.c, 40)
    np.testing.assert_allclose(w, w_ilc)
    np.testing.assert_allclose(s, s_ilc)
    # one sample: the block norms of C B
    w1, s1 = windowed_weights(a, b, plant.c, 1)
    cb = plant.c @ plant.b
    np.testing.assert_allclose(w1, 1.0 / np.linalg.norm(cb, axis=1))
    np.testing.assert_allclose(s1, np.linalg.norm(cb, axis=0))


def test_a_law_applies_its_gains_within_the_limits_and_refuses_bad_gains():
    gains = np.zeros((3, 2, 4))
    gains[:, 0, 0] = 100.0
    states = np.zeros((4, 4))
    feedforward = np.full((3, 2), 0.5)
    law = FeedbackLaw(gains, states, feedforward, (np.array([-1.0, -1.0]), np.array([1.0, 1.0])))
    np.testing.assert_allclose(law.applied_input(1, np.array([0.001, 0, 0, 0])), [0.4, 0.5])
    np.testing.assert_allclose(law.applied_input(1, np.array([-1.0, 0, 0, 0])), [1.0, 0.5])
    bounded = FeedbackLaw(gains, states, feedforward, correction_limit=np.array([0.05, 0.05]))
    np.testing.assert_allclose(bounded.applied_input(0, np.array([0.01, 0, 0, 0])), [0.45, 0.5])
    np.testing.assert_allclose(bounded.applied_input(0, np.array([-0.01, 0, 0, 0])), [0.55, 0.5])
    # with a fallback input the correction may also go back to it, and beyond only by c
    fallback = np.array([[0.5, 0.5], [0.2, 0.9], [0.5, 0.5]])
    boxed = FeedbackLaw(gains, states, feedforward, correction_limit=np.array([0.05, 0.05]),
                        fallback_input=fallback)
    np.testing.assert_allclose(boxed.correction_window(1), ([-0.35, -0.05], [0.05, 0.45]))
    np.testing.assert_allclose(boxed.applied_input(1, np.array([0.002, 0, 0, 0])), [0.3, 0.5])
    np.testing.assert_allclose(boxed.applied_input(1, np.array([0.01, 0, 0, 0])), [0.15, 0.5])
    np.testing.assert_allclose(boxed.applied_input(1, np.array([-0.01, 0, 0, 0])), [0.55, 0.5])
    np.testing.assert_allclose(boxed.applied_input(0, np.array([0.01, 0, 0, 0])), [0.45, 0.5])
    free = FeedbackLaw(gains, states, feedforward, fallback_input=fallback)  # no limit: unbounded
    np.testing.assert_allclose(free.applied_input(1, np.array([0.01, 0, 0, 0])), [-0.5, 0.5])
    with pytest.raises(ValueError, match="fallback_input must have"):
        FeedbackLaw(gains, states, feedforward, fallback_input=fallback[:2])
    with pytest.raises(ValueError, match="fallback input are not all finite"):
        FeedbackLaw(gains, states, feedforward, fallback_input=np.full((3, 2), np.inf)).check()
    law.check(np.full(4, 1e-3))  # 0.1 of a range of 2: plausible
    with pytest.raises(ValueError, match="implausibly large"):
        law.check(np.full(4, 0.05))  # one sigma would demand 5 of a range of 2
    bad = gains.copy()
    bad[1, 1, 2] = np.nan
    with pytest.raises(ValueError, match="not all finite"):
        FeedbackLaw(bad, states, feedforward).check()
    with pytest.raises(ValueError, match="do not fit"):
        FeedbackLaw(gains, states[:-1], feedforward)


def test_a_plant_without_feedback_support_is_refused_before_any_trial():
    plant = LinearPlant()
    calls = []
    plant.run_trial = lambda u: calls.append(u) or LinearPlant.run_trial(plant, u)
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    with pytest.raises(ValueError, match="takes no feedback argument"):
        learn(plant, reference, plant.c, 0.05, trials=3, feedback=True)
    assert calls == []


def test_a_plant_that_does_not_tell_what_it_applied_is_refused():
    class Silent(LinearPlant):
        def run_trial(self, u, feedback=None):
            return LinearPlant.run_trial(self, u)

    plant = Silent()
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    with pytest.raises(ValueError, match="last_applied_input"):
        learn(plant, reference, plant.c, 0.05, trials=8, feedback=True)


def test_learn_designs_feedback_by_default_when_the_plant_can_apply_it():
    reference = smooth_reference(30, [0.3, -0.2], LinearPlant().c @ LinearPlant().x0)
    default = learn(FeedbackLinearPlant(), reference, LinearPlant().c, 0.05, trials=6)
    asked = learn(FeedbackLinearPlant(), reference, LinearPlant().c, 0.05, trials=6, feedback=True)
    assert default.with_feedback and asked.with_feedback
    assert any(law is not None for law in default.feedback)
    assert default.normalized_errors == asked.normalized_errors
    declined = learn(FeedbackLinearPlant(), reference, LinearPlant().c, 0.05, trials=6, feedback=False)
    assert not declined.with_feedback and all(law is None for law in declined.feedback)
    assert declined.normalized_errors != default.normalized_errors


def test_learn_stays_feedforward_by_default_on_a_plant_that_cannot_apply_a_law_or_tell_it():
    class Silent(LinearPlant):  # takes a law but never says what it applied
        def run_trial(self, u, feedback=None):
            return LinearPlant.run_trial(self, u)

    class Swallowing(FeedbackLinearPlant):  # any keyword: a law could vanish unapplied
        def run_trial(self, u, **options):
            return FeedbackLinearPlant.run_trial(self, u)

    reference = smooth_reference(30, [0.3, -0.2], LinearPlant().c @ LinearPlant().x0)
    plain = learn(LinearPlant(), reference, LinearPlant().c, 0.05, trials=5)
    for plant in (LinearPlant(), Silent(), Swallowing()):
        assert not can_apply_feedback(plant)
        result = learn(plant, reference, plant.c, 0.05, trials=5)
        assert not result.with_feedback and all(law is None for law in result.feedback)
        assert result.normalized_errors == plain.normalized_errors
    assert can_apply_feedback(FeedbackLinearPlant())


def test_learning_with_feedback_converges_and_learns_from_the_applied_input():
    plant = FeedbackLinearPlant()
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=10, feedback=True)
    eps = result.normalized_errors
    assert eps[-1] < 0.05, eps
    laws = [law for law in result.feedback if law is not None]
    assert laws and all(law.spectral_radius < 1.0 for law in laws)
    # the predictive rule bounds every correction by its trust region's share per sample,
    # beyond the window between the feedforward and its anchor: an earlier trial's input
    assert all(law.correction_limit is not None and np.all(law.correction_limit > 0) for law in laws)
    for j, (law, u_ff, u) in enumerate(zip(result.feedback, result.feedforward, result.inputs)):
        if law is not None:
            anchor = law.fallback_input
            assert any(np.array_equal(anchor, earlier) for earlier in result.inputs[:j])
            assert np.all(u >= np.minimum(anchor, u_ff) - law.correction_limit - 1e-12)
            assert np.all(u <= np.maximum(anchor, u_ff) + law.correction_limit + 1e-12)
    assert all(np.all(np.isfinite(law.gains)) for law in laws)
    for law, u_ff, u in zip(result.feedback, result.feedforward, result.inputs):
        if law is not None:
            np.testing.assert_array_equal(law.feedforward, u_ff)
    # the recorded inputs are what the plant applied (feedforward plus feedback)
    np.testing.assert_array_equal(result.inputs[-1], plant.last_applied_input)


def test_feedback_under_a_non_repeating_disturbance_is_no_worse_than_feedforward_alone():
    # the correction bounded by the trust region alone gains little here (measured: eps 0.848
    # against 0.990 on trial 10); bounded also by the deviation the trials measured (growing
    # like a trust radius), the feedback rejects much of it (measured: eps 0.597; 0.308 with
    # the 12-iteration inner solve of open-loop trials, docs/BENCHMARKS.md "The inner solve")
    reference = smooth_reference(50, [0.3, -0.2], LinearPlant().c @ LinearPlant().x0)
    final = {}
    for feedback in (False, True):
        plant = FeedbackLinearPlant(disturbance=0.02, seed=4)
        result = learn(plant, reference, plant.c, 0.05, trials=10, feedback=feedback)
        final[feedback] = result.normalized_errors[-1]
        assert max(result.normalized_errors) < 1.5, result.normalized_errors
    assert final[True] < 0.75 * final[False], final


def test_learning_with_feedback_on_a_nonlinear_plant():
    class Plant(NonlinearPlant3):
        def run_trial(self, u, feedback=None):
            x = np.empty((u.shape[0] + 1, 6))
            x[0] = self.x0
            applied = np.empty_like(u)
            for n in range(u.shape[0]):
                applied[n] = u[n] if feedback is None else feedback.applied_input(n, x[n])
                x[n + 1] = self.advance(x[n], applied[n])
            self.last_applied_input = applied
            return x

    plant = Plant()
    reference = smooth_reference(40, [0.5, -0.4, 0.3], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=9, num_inputs=3, feedback=True)
    assert result.normalized_errors[-1] < 0.05, result.normalized_errors
    assert max(result.normalized_errors) < 1.5


def test_an_unknown_feedback_loop_around_the_plant_is_refused_not_frozen():
    start = LinearPlant()
    reference = smooth_reference(40, [0.3, -0.2], start.c @ start.x0)
    plant = LoopedPlant(reference)
    learner = AIMOLE(reference, plant.c, 0.05)
    with pytest.raises(ValueError, match="alters its inputs"):
        for _ in range(6):
            u = learner.next_input()
            x = plant.run_trial(u)
            learner.observe(plant.applied[-1], x)
    # refused once two trials in a row did not apply the learner's step (here: the probe,
    # then from the third trial on the loop's own torque), the learner left as it was
    assert learner.num_trials <= 4
    assert learner.num_trials == len(learner.normalized_errors)


def test_feedback_is_a_boolean_option():
    plant = LinearPlant()
    reference = smooth_reference(20, [0.3, -0.2], plant.c @ plant.x0)
    with pytest.raises(ValueError, match="feedback must be True or False"):
        AIMOLE(reference, plant.c, 0.05, feedback="yes")
    assert AIMOLE(reference, plant.c, 0.05, feedback=True).feedback_law is None  # probing


def test_the_demanded_correction_is_what_the_law_applies_when_nothing_clips():
    rng = np.random.default_rng(3)
    num_samples, m, r_dim = 12, 4, 2
    gains = rng.standard_normal((num_samples, r_dim, m))
    states = rng.standard_normal((num_samples + 1, m))
    u_ff = rng.standard_normal((num_samples, r_dim))
    law = FeedbackLaw(gains, states, u_ff)
    x = states + 0.1 * rng.standard_normal(states.shape)
    demand = demanded_correction(law, x)
    applied = np.array([law.applied_input(n, x[n]) for n in range(num_samples)])
    np.testing.assert_allclose(demand, applied - u_ff, atol=1e-12)
    # a bounded law applies less, but the demand is the unbounded one
    bounded = FeedbackLaw(gains, states, u_ff, correction_limit=np.full(r_dim, 0.01))
    np.testing.assert_allclose(demanded_correction(bounded, x), demand)
    assert np.abs(demand).max() > 0.01
    with pytest.raises(ValueError, match="shape"):
        demanded_correction(law, x[:-1])


def test_the_measured_bound_covers_three_standard_deviations_and_only_raises_the_trust_bound():
    demand = np.array([[1.0, 0.0], [-1.0, 2.0], [1.0, np.nan], [-1.0, 0.0]])
    np.testing.assert_allclose(measured_bound(demand), [3.0, 3.0])  # nan left out (as 0)
    trust = np.array([0.5, 4.0])
    np.testing.assert_allclose(correction_bound(trust, measured_bound(demand)), [3.0, 4.0])
    np.testing.assert_allclose(correction_bound(trust, None), trust)
    assert correction_bound(None, measured_bound(demand)) is None  # a rule that bounds nothing
    # a demand far beyond the bound the trial ran with was never tried: at most double it
    np.testing.assert_allclose(measured_bound(demand, limit=np.array([0.25, 10.0])), [0.5, 3.0])


def test_a_worse_trial_cannot_raise_the_feedbacks_authority():
    # a loop that diverges on the plant demands more and more correction, but its trials are
    # worse: the bound comes from the best trial's record
    bounds = {2: np.array([0.1, 0.1]), 3: np.array([5.0, 5.0]), 4: np.array([50.0, 50.0])}
    errors = [1.0, 0.9, 0.4, 0.8, 2.0]
    np.testing.assert_allclose(best_trial_bound(bounds, errors), [0.1, 0.1])
    assert best_trial_bound({}, errors) is None
    # the only trials with a law were worse than one without: no record to keep
    assert best_trial_bound({3: np.array([5.0, 5.0]), 4: np.array([50.0, 50.0])}, errors) is None


def test_a_law_that_diverged_on_a_worse_trial_loses_the_authority_earned_before():
    earned = {2: np.array([0.5, 0.5])}
    limit, half_range = np.array([0.5, 0.5]), np.array([10.0, 10.0])
    beyond_bound = np.full((10, 2), 2.0)  # beyond the bound, within the range: a disturbance
    runaway = np.column_stack([np.full(10, 0.2), np.full(10, 60.0)])  # one input beyond any
    assert not diverged(beyond_bound, half_range) and diverged(runaway, half_range)
    assert not diverged(runaway, None)  # without input limits there is no range to exceed
    assert not diverged(runaway, np.array([np.inf, np.inf]))
    assert diverged(np.column_stack([np.full(10, 0.2), np.full(10, np.nan)]), half_range)
    kept = recorded_bounds(earned, 3, beyond_bound, limit, half_range, failed=True)
    assert sorted(kept) == [2, 3] and sorted(earned) == [2]  # the record passed in is unchanged
    np.testing.assert_allclose(kept[3], [1.0, 1.0])  # 3 x RMS, at most twice the bound
    assert recorded_bounds(earned, 3, runaway, limit, half_range, failed=True) == {}
    # a runaway demand on a trial that still improved is a record like any other (capped at 2x)
    record = recorded_bounds(earned, 3, runaway, limit, half_range, failed=False)
    np.testing.assert_allclose(record[3], [0.6, 1.0])


def test_after_a_law_diverged_on_the_plant_the_next_runs_within_the_trust_bound_alone():
    # the input gain flips sign for one trial (a drive wired the wrong way round): the law made
    # for the learned gain pushes the arm away, asks for more than any admissible input and the
    # trial is worse than the best; the authority that earlier laws earned is not kept
    plant = FeedbackLinearPlant(disturbance=0.02, seed=4)
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    limits = (np.full(2, -1.5), np.full(2, 1.5))
    learner = AIMOLE(reference, plant.c, 0.05, input_limits=limits, feedback=True)
    problem = LearningProblem(reference, plant.c, limits, None, 0)
    for _ in range(4):
        x = plant.run_trial(learner.next_input(), feedback=learner.feedback_law)
        learner.observe(plant.last_applied_input, x)
    assert np.any(learner.feedback_law.correction_limit > learner.rule.feedback_bound(problem))
    plant.b = -plant.b
    x = plant.run_trial(learner.next_input(), feedback=learner.feedback_law)
    learner.observe(plant.last_applied_input, x)
    assert learner.normalized_errors[-1] > min(learner.normalized_errors[:-1])
    trust = learner.rule.feedback_bound(problem)
    np.testing.assert_allclose(learner.feedback_law.correction_limit, trust)


def test_the_learner_bounds_the_correction_by_the_best_trials_measured_deviation():
    # the expected bound written out from its definition, sample by sample: per input, 3 times
    # the RMS of -K_n (x(n) - x_pred(n)) on the best trial so far (first of equals) if it ran a
    # law, at most twice the limit it ran with; the larger of that and the trust region's share
    plant = FeedbackLinearPlant(disturbance=0.02, seed=4)
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, feedback=True)
    records, raised = {}, 0
    for _ in range(8):
        u, law = learner.next_input(), learner.feedback_law
        x = plant.run_trial(u, feedback=law)
        if law is not None:
            demand = np.array([-law.gains[n] @ (x[n] - law.states[n])
                               for n in range(u.shape[0])])
            records[learner.num_trials] = np.minimum(3.0 * np.sqrt((demand**2).mean(axis=0)),
                                                     2.0 * law.correction_limit)
        learner.observe(plant.last_applied_input, x)
        problem = LearningProblem(learner.reference, learner.output_matrix, learner.input_limits,
                                  learner.noise_std, learner.seed)
        if learner.feedback_law is not None:
            trust = learner.rule.feedback_bound(problem)
            best = int(np.argmin(learner.normalized_errors))
            expected = np.maximum(trust, records[best]) if best in records else trust
            np.testing.assert_allclose(learner.feedback_law.correction_limit, expected)
            # the disturbance needs more than the trust region lets through (early on)
            raised += bool(np.any(expected > trust))
    assert records and learner.feedback_law is not None and raised > 0
