"""End-to-end learning with GP models: convergence, limits, replay, public attributes."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import AIMOLE, MODES, learn
from core_plants import LinearPlant, NonlinearPlant3, one_blas_thread  # noqa: F401 (autouse fixture)


def smooth_reference(num_samples, amplitudes, start):
    s = np.arange(1, num_samples + 1) / num_samples
    bump = np.sin(np.pi * s) ** 2
    columns = [a * bump * np.cos(2 * np.pi * k * s / 2) for k, a in enumerate(amplitudes)]
    return start + np.stack(columns, 1)


@pytest.mark.parametrize("mode", MODES)
def test_learning_with_gp_models_converges_on_a_linear_mimo_plant(mode):
    plant = LinearPlant()
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=10, mode=mode)
    eps = result.normalized_errors
    assert len(eps) == len(result.inputs) == len(result.outputs) == len(result.states) == 10
    assert eps[0] == 1.0
    limit = 0.05 if mode == "trust_region" else 0.5
    assert eps[-1] < limit, eps
    assert result.outputs[-1].shape == (50, 2) and result.states[-1].shape == (51, 4)


def test_learning_converges_on_a_nonlinear_plant_with_three_inputs_and_outputs():
    plant = NonlinearPlant3()
    reference = smooth_reference(40, [0.5, -0.4, 0.3], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=9, num_inputs=3)
    eps = result.normalized_errors
    assert result.inputs[0].shape == (40, 3)
    assert eps[-1] < 0.05, eps
    learning = [e for e, phase in zip(eps, result.phases) if phase == "learning"]
    assert learning and min(learning) < 0.05


def test_input_limits_are_never_exceeded():
    plant = NonlinearPlant3()
    reference = smooth_reference(30, [0.8, -0.6, 0.5], plant.c @ plant.x0)
    low, high = np.array([-0.6, -0.5, -1.0]), np.array([0.6, 0.7, 0.2])
    result = learn(plant, reference, plant.c, 0.05, trials=7, input_limits=(low, high))
    stacked = np.array(result.inputs)
    assert np.all(stacked >= low) and np.all(stacked <= high)
    # the limits matter: the unconstrained task needs more input than they allow
    assert np.isclose(stacked[-1], low).any() or np.isclose(stacked[-1], high).any()
    assert result.normalized_errors[-1] < result.normalized_errors[0]


def test_offline_replay_reproduces_every_proposed_input():
    plant = NonlinearPlant3()
    reference = smooth_reference(30, [0.4, -0.3, 0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.05, trials=5, seed=3, num_inputs=3)
    replay = AIMOLE(reference, plant.c, 0.05, seed=3, num_inputs=3)
    for u, x in zip(result.inputs, result.states):
        np.testing.assert_allclose(replay.next_input(), u, rtol=1e-12, atol=1e-14)
        replay.observe(u, x)
    np.testing.assert_allclose(replay.normalized_errors, result.normalized_errors, rtol=1e-12)


def test_the_update_starts_from_the_applied_input_not_the_proposal():
    plant = NonlinearPlant3()
    t = np.arange(30)
    reference = smooth_reference(30, [0.4, -0.3, 0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, num_inputs=3)
    while learner.phase == "probing":
        u = learner.next_input()
        learner.observe(u, plant.run_trial(u))
    # apply something else whose outcome is exactly the reference: nothing left to learn
    applied = 0.2 * np.stack([np.sin(t / 5.0), np.cos(t / 7.0), np.sin(t / 3.0)], 1)
    x = plant.run_trial(applied)
    learner.reference = x[1:] @ plant.c.T
    learner.observe(applied, x)
    np.testing.assert_allclose(learner.next_input(), applied, atol=1e-12)


def test_public_attributes_describe_the_learner():
    plant = LinearPlant()
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, mode="paper")
    assert learner.mode == "paper" and learner.phase == "probing" and learner.num_trials == 0
    assert AIMOLE(reference, plant.c, 0.05).mode == MODES[0]
    assert learner.next_input().shape == (30, 2)
    for _ in range(4):
        u = learner.next_input()
        learner.observe(u, plant.run_trial(u))
    assert learner.num_trials == 4 == len(learner.normalized_errors)
    assert learner.phase == "learning" and learner.last_update_seconds > 0.0
    assert learner.noise_std.shape == (2,)


@pytest.mark.parametrize("mode", ["predictive", "trust_region"])
def test_improved_modes_on_a_stiction_plant_stay_finite_and_off_the_end_stops(mode):
    from core_plants import StictionPlant

    plant = StictionPlant()
    t = np.arange(1, 61) / 60
    reference = np.stack([0.5 * np.sin(np.pi * t) ** 2, -0.3 * np.sin(np.pi * t) ** 2], 1)
    limits = (np.array([-20.0, -10.0]), np.array([20.0, 10.0]))
    result = learn(plant, reference, plant.c, plant.ts, trials=9, input_limits=limits, mode=mode)
    assert all(np.all(np.isfinite(u)) for u in result.inputs)
    # every learned trial stays clear of the end stops (at twice the reference's excursion)
    assert max(np.abs(x[:, :2]).max() for x in result.states) < plant.stop
    learning = [e for e, phase in zip(result.normalized_errors, result.phases) if phase == "learning"]
    assert learning and min(learning) < 1.0


def test_a_degenerate_jacobian_never_lets_a_non_finite_step_out(monkeypatch):
    from aimole_core.learner import learning_update
    import aimole_core.trust_region as trust_region_module

    plant = LinearPlant()
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    u = 0.1 * np.sin(np.arange(30)[:, None] * np.array([0.2, 0.3]))
    trials = [(u, plant.run_trial(u)), (2 * u, plant.run_trial(2 * u))]
    from aimole_core.lifted_operator import LiftedJacobian
    from aimole_core.rollout import measured_linearisation

    def exploding(*args):
        p = measured_linearisation(*args)
        p[-2:, :2] = np.inf  # what an unstable contact-stiff model produces over a long trial
        return LiftedJacobian.from_dense(p * 1e300, 2, 2)

    monkeypatch.setattr(trust_region_module, "measured_linear_operator", exploding)
    u_next, _, report = learning_update(trials, reference, plant.c, None, "trust_region", 0)
    assert np.all(np.isfinite(u_next))
    assert np.isfinite(report.damping) and 0.0 < report.step_scale <= 1.0
