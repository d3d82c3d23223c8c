"""Run report: figures recomputed from trial data, checked against closed forms.

The synthetic experiment holds the elbow at 90 degrees and offsets joint 1 by ``delta_j`` in
trial ``j``. Rotating joint 1 rotates the whole arm about the base, so the needle tip moves by
the chord ``2 R sin(delta_j / 2)`` with ``R = sqrt(l1^2 + l2^2)`` at every sample, and
``eps_j = |delta_j| / |delta_1|``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import matplotlib.image as matplotlib_image  # noqa: E402  (required: fail, not skip)
import rclpy  # noqa: E402,F401

from scara_task import ArmSpec  # noqa: E402

from aimole_ros import conversions, topics  # noqa: E402
from aimole_ros.bag import BagWriter  # noqa: E402
from aimole_ros.recorded_experiment import RecordedExperiment  # noqa: E402
from aimole_ros.report import (  # noqa: E402
    PLOT_FILES,
    experiment_metrics,
    learning_curve_figure,
    tip_path_figure,
    write_report,
    write_run_report,
)

JOINTS = ("joint1", "joint2")
N, TS = 30, 0.02
DELTAS = (0.02, 0.01, 0.004, 0.001)  # rad, joint-1 offset per completed trial
ABORTED_DELTA = 0.5


def _reference() -> conversions.Reference:
    alpha = 0.3 * np.sin(np.linspace(0.0, math.pi, N))
    positions = np.column_stack([alpha, np.full(N, math.pi / 2)])
    return conversions.Reference("arc", JOINTS, TS, positions)


def _trial(index: int, delta: float, aborted: bool = False) -> conversions.TrialData:
    reference = _reference().positions
    states = np.zeros((N + 1, 4))
    states[0, :2] = (0.0, math.pi / 2)
    states[1:, :2] = reference + np.array([delta, 0.0])
    return conversions.TrialData(index, "arc", TS, JOINTS, np.zeros((N, 2)),
                                 tuple(conversions.joint_state_names(JOINTS)), states,
                                 aborted, "tracking error bound" if aborted else "")


def _experiment_messages():
    """(topic, message) of the synthetic experiment: trial 2 aborted, five trials in all."""
    config = conversions.LearnerConfig("paper", 0, None, JOINTS)
    messages = [(topics.LEARNER_CONFIG, conversions.learner_config_to_msg(config)),
                (topics.REFERENCE, conversions.reference_to_msg(_reference()))]
    deltas = list(DELTAS[:2]) + [ABORTED_DELTA] + list(DELTAS[2:])
    completed = 0
    for index, delta in enumerate(deltas):
        aborted = delta == ABORTED_DELTA
        messages.append((topics.INPUT_TRAJECTORY, conversions.input_trajectory_to_msg(
            conversions.InputTrajectoryData(completed, "arc", JOINTS, TS, np.zeros((N, 2)),
                                            "paper", 1))))
        messages.append((topics.TRIAL_RESULT,
                         conversions.trial_result_to_msg(_trial(completed, delta, aborted))))
        completed += 0 if aborted else 1
    return messages


def _chord_mm(delta: float) -> float:
    l1, l2 = ArmSpec().link_lengths
    return 1e3 * 2.0 * math.hypot(l1, l2) * math.sin(abs(delta) / 2.0)


def _experiment() -> RecordedExperiment:
    experiment = RecordedExperiment()
    for topic, message in _experiment_messages():
        experiment._add(topic, message)
    return experiment


def test_metrics_match_the_closed_form():
    """eps_j = delta_j / delta_1 and tip RMS = max = the chord, aborted trial left out."""
    (metrics,) = experiment_metrics(_experiment())
    assert metrics.name == "arc" and metrics.mode == "paper"
    assert metrics.trial_indices == [0, 1, 2, 3]
    assert metrics.aborted_trials == [2]
    np.testing.assert_allclose(metrics.normalized_errors, np.array(DELTAS) / DELTAS[0],
                               rtol=1e-12)
    chords = [_chord_mm(d) for d in DELTAS]
    np.testing.assert_allclose(metrics.tip_rms_mm, chords, rtol=1e-9)
    np.testing.assert_allclose(metrics.tip_max_mm, chords, rtol=1e-9)


def test_figures_use_a_log_axis_and_forward_kinematics():
    """The learning curve is on a log axis; the tip path is the closed-form SCARA tip in mm."""
    experiment = _experiment()
    metrics = experiment_metrics(experiment)
    figure = learning_curve_figure(metrics)
    assert figure.axes[0].get_yscale() == "log"
    np.testing.assert_allclose(figure.axes[0].lines[0].get_ydata(),
                               np.array(DELTAS) / DELTAS[0], rtol=1e-12)
    l1, l2 = ArmSpec().link_lengths
    figure = tip_path_figure(experiment, metrics, ArmSpec())
    reference_line = figure.axes[0].lines[0]
    alpha, beta = _reference().positions.T
    np.testing.assert_allclose(reference_line.get_xdata(),
                               1e3 * (l1 * np.cos(alpha) + l2 * np.cos(alpha + beta)), atol=1e-9)
    np.testing.assert_allclose(reference_line.get_ydata(),
                               1e3 * (l1 * np.sin(alpha) + l2 * np.sin(alpha + beta)), atol=1e-9)


def test_write_run_report_from_a_bag(tmp_path):
    """From a bag: summary.json (returned too), report.md with the table, four real PNGs."""
    bag_dir, run_dir = tmp_path / "bag", tmp_path / "run"
    with BagWriter(bag_dir, topics.EXPERIMENT_TOPICS) as bag:
        for i, (topic, message) in enumerate(_experiment_messages()):
            bag.write(topic, message, log_time_ns=10**18 + 10**6 * i)
    summary = write_run_report(bag_dir, run_dir)

    assert json.loads((run_dir / "summary.json").read_text()) == summary
    arc = summary["arc"]
    assert set(arc) >= {"normalized_errors", "tip_rms_mm", "tip_max_mm", "mode"}
    assert arc["mode"] == "paper" and arc["aborted_trials"] == [2]
    np.testing.assert_allclose(arc["tip_max_mm"], [_chord_mm(d) for d in DELTAS], rtol=1e-9)
    report = (run_dir / "report.md").read_text()
    assert f"| 4 | {DELTAS[3] / DELTAS[0]:.4f} | {_chord_mm(DELTAS[3]):.3f} |" in report
    assert "Aborted trials: 3" in report
    for name in PLOT_FILES:
        assert f"]({name})" in report
        image = matplotlib_image.imread(run_dir / name)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
        assert np.ptp(image[..., :3]) > 0.5  # something is drawn, not a blank canvas


def test_report_rejects_a_bag_without_the_reference(tmp_path):
    """Trials whose reference was never recorded cannot be reported: a clear ValueError."""
    experiment = RecordedExperiment()
    for topic, message in _experiment_messages():
        if topic != topics.REFERENCE:
            experiment._add(topic, message)
    with pytest.raises(ValueError, match="not its reference"):
        write_report(experiment, tmp_path / "out")
