"""``aimole replay --verify`` for feedback trials: the recorded laws and the applied torques.

Two checks per recorded input trajectory, beside the feedforward comparison of
:mod:`aimole_ros.replay`:

* the law the learner sent (``InputTrajectory.feedback_*``) is the law the offline re-run
  designs for that trial: both absent, or gains, predicted states and correction limit within
  the tolerance (the re-run is bit for bit the same computation, so the same tolerance bounds
  every number);
* the torques the trial recorded as applied (``TrialResult.input``) are the law applied to the
  trial's recorded states, clipped to the learner's torque limits
  (:class:`aimole_ros.feedback_streaming.TrialTorques`, the streaming node's own arithmetic):
  what the learner learned from is what the law commanded. An arm whose trial manager has
  other torque limits than the learner fails here (and its learner warns on every trial).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from aimole_core import FeedbackLaw

from aimole_ros.conversions import InputTrajectoryData, TrialData
from aimole_ros.feedback_streaming import TrialTorques


def law_problems(recorded: FeedbackLaw | None, rerun: FeedbackLaw | None,
                 tolerance: float) -> list[str]:
    """How the recorded law differs from the re-run's (empty: the same law).

    Parameters
    ----------
    recorded, rerun : aimole_core.FeedbackLaw or None
        The law of the bag and the one the offline learner designed (None: no law).
    tolerance : float
        Largest accepted absolute difference of any gain, state, correction limit or fallback
        input.

    Returns
    -------
    list of str
    """
    if recorded is None and rerun is None:
        return []
    if recorded is None or rerun is None:
        return [f"feedback law {'not ' if recorded is None else ''}recorded, "
                f"{'none' if rerun is None else 'one'} in the re-run"]
    problems = []
    for what in ("gains", "states", "correction_limit", "fallback_input"):
        mine, theirs = getattr(recorded, what), getattr(rerun, what)
        if (mine is None) != (theirs is None) or (mine is not None and mine.shape != theirs.shape):
            problems.append(f"feedback {what} recorded and re-run do not have the same shape")
        elif mine is not None:
            deviation = float(np.max(np.abs(mine - theirs), initial=0.0))
            if not deviation <= tolerance:
                problems.append(f"feedback {what} differ by {deviation:.3e}")
    return problems


def applied_deviation(recorded: InputTrajectoryData, trial: TrialData,
                      torque_limits: np.ndarray | None) -> float:
    """Largest difference [N m] between the trial's applied torques and its law's torques at
    the trial's recorded states (0 for an input without a law that was applied unaltered).

    Parameters
    ----------
    recorded : InputTrajectoryData
        The trial's input, with its law.
    trial : TrialData
        The trial result (applied torques and measured states).
    torque_limits : ndarray, shape (R,), or None
        The learner's symmetric torque limits.

    Returns
    -------
    float
    """
    expected = TrialTorques.of(recorded, torque_limits).along(np.asarray(trial.states))
    return float(np.max(np.abs(np.asarray(trial.inputs) - expected)))


def feedback_problems(recorded: InputTrajectoryData, rerun: FeedbackLaw | None,
                      trials: Sequence[TrialData], torque_limits: np.ndarray | None,
                      tolerance: float) -> list[str]:
    """Both checks of the module notes for one recorded input trajectory.

    Parameters
    ----------
    recorded : InputTrajectoryData
        The recorded input and its law.
    rerun : aimole_core.FeedbackLaw or None
        The law the offline learner designed for the same trial.
    trials : sequence of TrialData
        The reference's recorded trial results; the completed one of the same index is checked.
    torque_limits : ndarray, shape (R,), or None
        The learner's symmetric torque limits.
    tolerance : float
        Largest accepted difference (law numbers, and torques in N m).

    Returns
    -------
    list of str
        One sentence per difference (empty: both checks pass).
    """
    problems = law_problems(recorded.feedback, rerun, tolerance)
    trial = next((t for t in trials if t.trial_index == recorded.trial_index and not t.aborted),
                 None)
    if recorded.feedback is not None and trial is not None:
        deviation = applied_deviation(recorded, trial, torque_limits)
        if not deviation <= tolerance:
            problems.append(f"applied torques differ by {deviation:.3e} N m from the recorded "
                            "law at the recorded states")
    return problems
