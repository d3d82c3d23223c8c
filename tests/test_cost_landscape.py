"""The measures of benchmarks/cost_landscape.py on cases with known answers.

A convex cost along a line has no barrier, a double well has the height of its hump; probes of
a linear plant have response ratios equal to their input ratios; the noise-free judge gives
eps 1 to the arm left at rest and 0 to the input that produced the reference. No learning run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import cost_landscape as cl  # noqa: E402
from sim_scara import ScaraArm, ScaraParams  # noqa: E402


def test_line_errors_visit_the_points_between_start_and_end():
    start, end = np.zeros((4, 2)), np.ones((4, 2))
    errors = cl.line_errors(lambda u: float(u.mean()), start, end, [0.0, 0.25, 1.0])
    np.testing.assert_allclose(errors, [0.0, 0.25, 1.0])


def test_barrier_is_zero_for_a_descent_and_the_hump_of_a_double_well():
    points = np.linspace(0.0, 1.0, 11)
    assert cl.barrier(1.0 - points) == 0.0
    assert cl.barrier(np.array([0.2, 0.25, 0.3, 0.1, 0.05])) == pytest.approx(0.1)
    # the straight line from the learner's best input to the inverse-dynamics input: a barrier
    # above zero means the best input is a local minimum along it
    assert cl.barrier(np.array([0.65, 0.66, 0.79, 0.38, 0.09])) == pytest.approx(0.14)


def test_response_ratios_of_a_linear_plant_equal_the_input_ratios():
    scales = [0.1, 0.2, 0.4]
    excursions = [3.0 * s for s in scales]
    assert cl.response_ratios(excursions, scales) == [pytest.approx((2.0, 2.0))] * 2
    assert cl.response_ratios([0.0, 1.0], [1.0, 2.0]) == [(float("inf"), 2.0)]
    assert cl.response_ratios([1.0], [1.0]) == []


def test_eps_judge_scores_rest_as_one_and_the_generating_input_as_zero():
    arm = ScaraArm(ScaraParams(), 0.01, noise_std=0.0)
    rng = np.random.default_rng(3)
    u = 0.5 * rng.standard_normal((60, 2))
    reference = arm.simulate(u)[1:] @ arm.output_matrix.T
    judge = cl.eps_judge(arm, reference)
    assert judge(np.zeros_like(u)) == pytest.approx(1.0)
    assert judge(u) == pytest.approx(0.0, abs=1e-12)
