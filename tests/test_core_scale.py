"""The matrix-free learner update gives the dense path's next input (issue 11), every mode."""

from __future__ import annotations

import numpy as np
import pytest

import aimole_core.lifted_operator as lifted_module
from aimole_core import AIMOLE, MODES
from core_plants import NonlinearPlant3, one_blas_thread  # noqa: F401 (autouse fixture)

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
        monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 10**9)
        dense_learner.observe(u, x)
        monkeypatch.setattr(lifted_module, "DENSE_MAX_SAMPLES", 0)
        free_learner.observe(u, x)
        if dense_learner.phase == "learning":
            expected, got = dense_learner.next_input(), free_learner.next_input()
            assert np.linalg.norm(got - expected) <= 1e-6 * np.linalg.norm(expected), (mode, compared)
            # and the step itself, not only the (much larger) input, agrees closely
            anchor = dense_learner._trials[-1][0] if mode != "predictive" else dense_learner._trust.anchor_input
            step = np.linalg.norm(expected - anchor)
            if step > 0.0:
                assert np.linalg.norm(got - expected) <= 1e-5 * step, (mode, compared)
            compared += 1
    assert dense_learner.normalized_errors == free_learner.normalized_errors
