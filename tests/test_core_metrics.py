"""The normalised error norm eps_j = ||r - y_j|| / ||r - y_1||."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import error_norm, normalized_errors


def test_normalized_errors_scale_by_the_first_trial():
    reference = np.ones((5, 2))
    outputs = [np.zeros((5, 2)), 0.5 * np.ones((5, 2)), reference]
    assert error_norm(reference, outputs[0]) == pytest.approx(np.sqrt(10))
    assert normalized_errors(reference, outputs) == pytest.approx([1.0, 0.5, 0.0])
    assert normalized_errors(reference, []) == []


def test_a_perfect_first_trial_gives_zero_or_infinity():
    reference = np.ones((3, 1))
    assert normalized_errors(reference, [reference, reference]) == [0.0, 0.0]
    assert normalized_errors(reference, [reference, np.zeros((3, 1))]) == [0.0, float("inf")]
