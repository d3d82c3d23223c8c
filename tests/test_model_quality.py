"""The model-quality measures of benchmarks/model_quality.py on synthetic data with known answers.

A prediction equal to the measurement has whole-trial ratio 0, one that predicts "no change"
ratio 1; a model that steps exactly has one-step error 0 on every state; the near / away split
follows the friction velocity scale. No learning run, no ROS.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import model_quality as mq  # noqa: E402


class LinearModel:
    """``x(n+1) = A x(n) + B u(n)``, with the batch ``step`` of a dynamics model."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = a, b

    def step(self, x: np.ndarray, u: np.ndarray):
        count = x.shape[0]
        return (x @ self.a.T + u @ self.b.T, np.broadcast_to(self.a, (count, *self.a.shape)),
                np.broadcast_to(self.b, (count, *self.b.shape)))


def simulate(model: LinearModel, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    x = [x0]
    for row in u:
        x.append(model.step(x[-1][None], row[None])[0][0])
    return np.array(x)


@pytest.fixture()
def plant():
    dt = 0.01
    a = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 0.98, 0], [0, 0, 0, 0.95]])
    b = np.array([[0, 0], [0, 0], [dt, 0], [0, 2 * dt]])
    return LinearModel(a, b)


def test_whole_trial_ratio_known_cases():
    rng = np.random.default_rng(0)
    measured = rng.normal(size=(40, 2))
    anchor = measured + rng.normal(size=(40, 2))
    assert mq.whole_trial_ratio(measured, measured, anchor) == 0.0
    assert mq.whole_trial_ratio(measured, anchor, anchor) == pytest.approx(1.0)
    halfway = anchor + 0.5 * (measured - anchor)
    assert mq.whole_trial_ratio(measured, halfway, anchor) == pytest.approx(0.5)
    # the wrong sign of the change is twice as bad as no change
    assert mq.whole_trial_ratio(measured, 2 * anchor - measured, anchor) == pytest.approx(2.0)
    assert mq.whole_trial_ratio(anchor, measured, anchor) == float("inf")
    assert np.isnan(mq.whole_trial_ratio(anchor, anchor, anchor))


def test_relative_rms_per_column_and_mask():
    errors = np.array([[1.0, 3.0], [1.0, 3.0], [3.0, 3.0], [3.0, 3.0]])
    increments = np.full((4, 2), 2.0)
    np.testing.assert_allclose(mq.relative_rms(errors, increments), [np.sqrt(5) / 2, 1.5])
    mask = np.array([[True, False], [True, False], [False, False], [False, False]])
    result = mq.relative_rms(errors, increments, mask)
    assert result[0] == pytest.approx(0.5) and np.isnan(result[1])
    assert np.isnan(mq.relative_rms(errors, np.zeros((4, 2)))).all()


def test_near_zero_speed_threshold():
    velocities = np.array([[0.0, 0.039], [0.041, -0.01], [-0.05, 0.2]])
    near = mq.near_zero_speed(velocities, 0.02)
    np.testing.assert_array_equal(near, [[True, True], [False, True], [False, False]])


def test_exact_model_has_zero_one_step_error(plant):
    rng = np.random.default_rng(1)
    u = rng.normal(size=(200, 2))
    x = simulate(plant, np.zeros(4), u)
    np.testing.assert_allclose(mq.one_step_prediction(plant, x, u), x[1:], atol=1e-14)
    figures = mq.one_step_figures(plant, x, u, 0.02, np.zeros(4))
    np.testing.assert_allclose(figures["all"], 0.0, atol=1e-10)
    for part in ("velocity_near", "velocity_away"):
        finite = np.asarray(figures[part])[np.isfinite(figures[part])]
        np.testing.assert_allclose(finite, 0.0, atol=1e-10)
    np.testing.assert_allclose(figures["noise"], 0.0)
    share = np.mean(np.abs(x[:-1, 2:]) < 0.04, axis=0)
    np.testing.assert_allclose(figures["near_share"], share)


def test_no_change_model_has_one_step_error_one(plant):
    """A model that predicts ``x(n+1) = x(n)`` misses exactly the increments."""
    rng = np.random.default_rng(2)
    u = rng.normal(size=(200, 2))
    x = simulate(plant, np.zeros(4), u)
    frozen = LinearModel(np.eye(4), np.zeros((4, 2)))
    figures = mq.one_step_figures(frozen, x, u, 0.02, np.full(4, 1e-3))
    np.testing.assert_allclose(figures["all"], 1.0)
    split = np.array(figures["velocity_near"] + figures["velocity_away"])
    np.testing.assert_allclose(split[np.isfinite(split)], 1.0)
    increment_rms = np.sqrt(np.mean(np.diff(x, axis=0) ** 2, axis=0))
    np.testing.assert_allclose(figures["noise"], 1e-3 / increment_rms)


def test_windows_and_table_row():
    def run(ratios, eps15):
        steps = [{"trial": t, "whole_trial_ratio": r, "rho": 0.5, "linear_only": t == 4,
                  "one_step": {"all": [0.1, 0.2, 0.3, 0.4], "velocity_near": [0.5, float("nan")],
                               "velocity_away": [0.2, 0.3], "noise": [0, 0, 0.01, 0.02]}}
                 for t, r in zip(range(3, 16), ratios)]
        return {"eps": [1.0] * 14 + [eps15], "steps": steps}

    runs = [run(np.linspace(0.1, 1.3, 13), 0.01), run(np.full(13, 0.2), 0.03)]
    early = mq.window_values(runs, "whole_trial_ratio", mq.EARLY)
    assert early.size == 8  # trials 3-6 of both runs
    np.testing.assert_allclose(mq.window_values(runs[:1], "whole_trial_ratio", (3, 3)), [0.1])
    row = dict(zip(mq.HEADER, mq.table_row("v", "m", runs)))
    assert row["runs"] == "2" and row["eps@15"] == "0.02" and row["rho"] == "0.5"
    assert row["1-step vel near 0 j1 / j2"] == "0.5 / -"
    assert row["linear-only steps"] == "2"
    late = mq.window_values(runs, "whole_trial_ratio", mq.LATE)
    assert late.size == 12 and row[mq.HEADER[4]] == mq.median_text(late)


def test_variants_and_jobs():
    names = [v.name for v in mq.plant_variants()]
    assert names[0] == "default"
    base, frictionless, smooth = (v.params for v in mq.plant_variants())
    assert frictionless.coulomb_friction == (0.0, 0.0)
    assert frictionless.replace(coulomb_friction=base.coulomb_friction) == base
    assert smooth.friction_velocity == 0.2
    assert smooth.replace(friction_velocity=base.friction_velocity) == base
    todo = mq.jobs(names[:2], ["reach_and_inject"], [20, 21], [0])
    assert [(v.name, r, s) for v, r, s in todo] == [
        ("default", "reach_and_inject", 20), ("default", "reach_and_inject", 21),
        (names[1], "reach_and_inject", 20), (names[1], "reach_and_inject", 21),
        ("tuning 0", mq.REFERENCE_NAME, 0)]
    with pytest.raises(ValueError):
        mq.jobs(["no such plant"], [], [], [])
