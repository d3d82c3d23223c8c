"""The learner's own sample rate: inputs held over blocks of a faster controller's samples."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import AIMOLE, learn
from aimole_core.sample_hold import LEARNING_SAMPLE_TIME, SampleHold, hold_for
from core_plants import FeedbackLinearPlant, LinearPlant, one_blas_thread  # noqa: F401
from test_core_learning import smooth_reference


@pytest.mark.parametrize("sample_time, num_samples, hold", [
    (0.001, 3000, 10), (0.002, 1000, 5), (0.003, 1000, 3), (0.0005, 1000, 20),
    (LEARNING_SAMPLE_TIME, 300, 1), (0.05, 40, 1), (0.001, 6, 3), (0.001, 2, 1)])
def test_the_hold_makes_the_learning_period_ten_milliseconds_or_the_nearest_below(
        sample_time, num_samples, hold):
    assert hold_for(sample_time, num_samples) == hold


def test_the_maps_between_the_rates_on_blocks_that_do_not_divide_the_trial():
    blocks = SampleHold(25, 10)  # blocks [0, 10), [10, 20), [20, 25)
    assert blocks.num_blocks == 3
    np.testing.assert_array_equal(blocks.knots, [0, 10, 20, 25])
    per_sample = np.arange(25.0)[:, None] * [1.0, -2.0]
    np.testing.assert_array_equal(blocks.outputs(per_sample), per_sample[[9, 19, 24]])
    states = np.arange(26.0)[:, None] * [1.0, 3.0, -1.0]
    np.testing.assert_array_equal(blocks.states(states), states[[0, 10, 20, 25]])
    np.testing.assert_allclose(blocks.block_means(per_sample),
                               [[4.5, -9.0], [14.5, -29.0], [22.0, -44.0]], rtol=1e-15)
    held = blocks.expand(np.array([[0.1, 0.7], [1.0 / 3.0, -2.9], [5.3, 1e-17]]))
    assert held.shape == (25, 2)
    # the mean of a held (constant) block is its value exactly, not to a rounding
    np.testing.assert_array_equal(blocks.block_means(held), held[[0, 10, 20]])
    # linear between the knots, through them
    at_knots = np.array([[0.0, 1.0], [1.0, 3.0], [3.0, 3.0], [4.0, 0.0]])
    path = blocks.interpolate_states(at_knots)
    assert path.shape == (26, 2)
    np.testing.assert_allclose(path[[0, 10, 20, 25]], at_knots, rtol=0, atol=1e-15)
    np.testing.assert_allclose(path[5], [0.5, 2.0])
    np.testing.assert_allclose(path[22], [3.4, 1.8])
    one = SampleHold(25, 1)
    assert one.block_means(per_sample) is per_sample and one.states(states) is states
    with pytest.raises(ValueError, match="hold must be"):
        SampleHold(25, 26)


@pytest.mark.parametrize("num_samples", [250, 253])
def test_the_held_learner_is_the_learner_at_its_own_rate(num_samples):
    # a controller five times faster than the learner: the learner at 0.01 s with hold 5 must
    # propose exactly what a learner at 0.05 s proposes from the same trials seen at its rate
    # (the plant is discretised exactly, so through the hold it is the 0.05 s plant of the
    # other core tests)
    plant = LinearPlant(sample_time=0.01)
    reference = smooth_reference(num_samples, [0.3, -0.2], plant.c @ plant.x0)
    held = AIMOLE(reference, plant.c, 0.01, hold=5)
    blocks = SampleHold(num_samples, 5)
    slow = AIMOLE(blocks.outputs(reference), plant.c, 0.05)
    assert held.hold == 5 and slow.hold == 1 and blocks.num_blocks == (num_samples + 4) // 5
    for _ in range(10):
        u = held.next_input()
        assert u.shape == (num_samples, 2)
        np.testing.assert_array_equal(u, blocks.expand(slow.next_input()))
        x = plant.run_trial(u)
        held.observe(u, x)
        slow.observe(blocks.block_means(u), blocks.states(x))
        assert held.phase == slow.phase
    assert held.phase == "learning"
    np.testing.assert_array_equal(held.next_input(), blocks.expand(slow.next_input()))
    # its errors (those of every controller sample) fall, and where the problem is the 0.05 s
    # one of the other core tests (250 = 5 x 50) it is solved
    eps = held.normalized_errors
    assert eps[-1] < 0.5 * eps[4], eps
    if num_samples == 250:
        assert eps[-1] < 0.01, eps


def test_a_controller_at_the_learning_rate_or_slower_is_not_held():
    plant = LinearPlant(sample_time=0.05)
    reference = smooth_reference(40, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05)
    assert learner.hold == 1
    assert learner.next_input().shape == (40, 2)


def test_with_feedback_the_law_runs_at_the_controllers_rate():
    plant = FeedbackLinearPlant(sample_time=0.01)
    reference = smooth_reference(250, [0.3, -0.2], plant.c @ plant.x0)
    result = learn(plant, reference, plant.c, 0.01, trials=10, feedback=True, hold=5)
    laws = [law for law in result.feedback if law is not None]
    assert laws
    for law in laws:
        assert law.gains.shape == (250, 2, 4) and law.states.shape == (251, 4)
        assert law.spectral_radius < 1.0
        # one gain and one feedforward per block of five samples
        blocks = law.gains.reshape(50, 5, 2, 4)
        np.testing.assert_array_equal(blocks, np.broadcast_to(blocks[:, :1], blocks.shape))
        feedforward = law.feedforward.reshape(50, 5, 2)
        np.testing.assert_array_equal(feedforward, np.broadcast_to(feedforward[:, :1],
                                                                   feedforward.shape))
    for law, u_ff, u in zip(result.feedback, result.feedforward, result.inputs):
        if law is not None:
            # the fallback (the anchor's block means) held per block like the feedforward
            fallback = law.fallback_input.reshape(50, 5, 2)
            np.testing.assert_array_equal(fallback, np.broadcast_to(fallback[:, :1], fallback.shape))
            assert np.all(u >= np.minimum(law.fallback_input, u_ff) - law.correction_limit - 1e-12)
            assert np.all(u <= np.maximum(law.fallback_input, u_ff) + law.correction_limit + 1e-12)
    eps = result.normalized_errors
    assert eps[-1] < 0.05 and max(eps) < 1.5, eps


@pytest.mark.parametrize("hold", [0, -1, True, 2.5, 51, "5"])
def test_a_hold_that_leaves_fewer_than_two_learned_samples_or_is_not_an_integer_is_refused(hold):
    reference = smooth_reference(100, [0.3, -0.2], np.zeros(2))
    with pytest.raises(ValueError, match="hold must be an integer in \\[1, 50\\]"):
        AIMOLE(reference, LinearPlant().c, 0.01, hold=hold)
