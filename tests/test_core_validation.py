"""Every bad input raises ValueError with a clear message and leaves the learner unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import AIMOLE, learn
from core_plants import LinearPlant, one_blas_thread  # noqa: F401 (autouse fixture)

N = 20
C = np.hstack([np.eye(2), np.zeros((2, 2))])
REF = np.stack([np.linspace(0, 0.2, N), np.linspace(0, -0.1, N)], 1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(reference=REF[:1]), "at least 2 samples"),
        (dict(reference=REF[:, 0]), "2 dimensions"),
        (dict(reference=np.where(np.eye(N, 2) > 0, np.nan, REF)), "NaN or infinite"),
        (dict(reference=np.where(np.eye(N, 2) > 0, np.inf, REF)), "NaN or infinite"),
        (dict(output_matrix=C[:1]), "2 rows"),
        (dict(output_matrix=np.array([[1.0, np.nan], [0, 1]])), "NaN or infinite"),
        (dict(sample_time=0.0), "positive"),
        (dict(sample_time=float("nan")), "finite"),
        (dict(input_limits=(np.array([1.0, 0.0]), np.array([0.0, 1.0]))), "low > high"),
        (dict(input_limits=(np.array([0.0, np.nan]), np.array([1.0, 1.0]))), "NaN"),
        (dict(input_limits=(np.zeros(2), np.ones(3))), "equal length"),
        (dict(input_limits=(np.zeros(2), np.ones(2)), num_inputs=3), "3 entries"),
        (dict(input_limits=np.zeros(3)), "pair"),
        (dict(mode="fast"), "mode must be one of"),
        (dict(num_inputs=0), "num_inputs"),
        (dict(seed=-1), "seed"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, message):
    args = dict(reference=REF, output_matrix=C, sample_time=0.05)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        AIMOLE(**args)


def observed_learner():
    plant = LinearPlant()
    learner = AIMOLE(REF + plant.c @ plant.x0, C, 0.05)
    u = learner.next_input()
    learner.observe(u, plant.run_trial(u))
    return plant, learner


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda u, x: (u[:-1], x), r"u_applied must have shape \(20, 2\)"),
        (lambda u, x: (u[:, :1], x), r"u_applied must have shape"),
        (lambda u, x: (u.ravel(), x), "u_applied must have 2 dimensions"),
        (lambda u, x: (np.where(u == u[3, 1], np.nan, u), x), "u_applied contains 1 NaN"),
        (lambda u, x: (u, x[:-1]), r"x_measured must have shape \(21, 4\)"),
        (lambda u, x: (u, x[:, :3]), r"x_measured must have shape \(21, 4\)"),
        (lambda u, x: (u, np.hstack([x, x[:, :1]])), "x_measured must have shape"),
        (lambda u, x: (u, np.where(x == x[0, 0], np.inf, x)), "x_measured contains"),
        (lambda u, x: (u, x[0]), "x_measured must have 2 dimensions"),
        (lambda u, x: ("abc", x), "numeric"),
    ],
)
def test_bad_observations_raise_and_leave_the_learner_unchanged(change, message):
    plant, learner = observed_learner()
    before = (learner.next_input(), list(learner.normalized_errors), learner.phase, learner.num_trials)
    u = learner.next_input()
    bad_u, bad_x = change(u, plant.run_trial(u))
    with pytest.raises(ValueError, match=message):
        learner.observe(bad_u, bad_x)
    after = (learner.next_input(), list(learner.normalized_errors), learner.phase, learner.num_trials)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1:] == after[1:]
    # and it still works afterwards
    learner.observe(u, plant.run_trial(u))
    assert learner.num_trials == 2


def test_learn_rejects_bad_plants_and_trial_counts():
    with pytest.raises(ValueError, match="run_trial"):
        learn(object(), REF, C, 0.05)
    with pytest.raises(ValueError, match="trials"):
        learn(LinearPlant(), REF, C, 0.05, trials=0)


def test_a_plant_returning_a_wrong_state_dimension_is_rejected():
    class WrongPlant:
        def run_trial(self, u):
            return np.zeros((u.shape[0] + 1, 5))

    with pytest.raises(ValueError, match=r"x_measured must have shape \(21, 4\)"):
        learn(WrongPlant(), REF, C, 0.05, trials=2)
