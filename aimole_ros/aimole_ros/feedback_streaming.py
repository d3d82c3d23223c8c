"""The torques a trial streams when its input carries a feedback law, and the laws refused.

Pure functions of numbers (no ROS), called by the trial manager. At sample ``n``, from the
state ``x(n)`` it has just received, the streaming node commands::

    u(n) = clip(u_ff(n) + clip(-K_n (x(n) - x_pred(n)), lo(n), hi(n)), -torque_limits, torque_limits)

(the window ``lo(n), hi(n)`` from the law's correction limit and fallback input, if any:
:meth:`aimole_core.FeedbackLaw.correction_window`), computed by
:meth:`aimole_core.FeedbackLaw.applied_input`, the same arithmetic the learner expects and the
simulator applies, with the node's own torque limits. ``TrialResult.input`` records ``u``.

A law is refused before the trial (:func:`feedback_refusal`) when it would not be safe to run:

* a gain, a predicted state or a fallback input is not finite, or the gains do not fit the
  arm's joints (a negative or NaN correction limit is refused when the message is decoded);
* its predicted trajectory leaves the allowed joint range (the law would pull the arm there);
* its gains are implausibly large: a deviation of :data:`PLAUSIBLE_RESOLUTION` of each joint's
  allowed range in every position, and that deviation per sample time in every velocity (the
  smallest error a position sensor and its difference quotient can be trusted to tell from
  noise), signs aligned, already demands the whole torque span ``2 * torque_limit`` of a joint.
  Such a law only feeds measurement noise to the motors. On the task's arm (ranges 4.43 and
  4.75 rad, 60 and 25 N m, 10 ms) a position gain alone reaches the bound at 2.7e5 (joint1) and
  1.1e5 N m/rad (joint2), a velocity gain alone at 2.7e3 and 1.1e3 N m s/rad. The learner's
  laws through the whole stack demanded at most 3.9 % of the span at this deviation (measured
  from the bags of ``aimole experiment --feedback --references reach_and_inject`` with
  ``--trials 5 --duration 0.5`` and ``--trials 10 --duration 1``: gains up to 3.7e3 N m/rad and
  65 N m s/rad).

The state variables are those of :func:`aimole_ros.conversions.joint_state_names`: the joint
positions, then the joint velocities, in the order of :attr:`SafetyLimits.joint_names`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from aimole_core import FeedbackLaw

from aimole_ros.safety import SafetyLimits

if TYPE_CHECKING:  # only the type: this module needs no message package
    from aimole_ros.conversions import InputTrajectoryData

#: Fraction of a joint's allowed range below which a position error is not trusted (module notes).
PLAUSIBLE_RESOLUTION = 1e-4


def deviation_scale(limits: SafetyLimits, sample_time: float) -> np.ndarray:
    """Smallest trusted deviation per state variable (module notes), shape ``(2 J,)``.

    Parameters
    ----------
    limits : SafetyLimits
        The joint ranges.
    sample_time : float
        Sample time [s].

    Returns
    -------
    ndarray, shape (2 J,)
        Positions [rad] then velocities [rad/s].
    """
    position = PLAUSIBLE_RESOLUTION * (limits.joint_upper - limits.joint_lower)
    return np.concatenate([position, position / sample_time])


def feedback_refusal(law: FeedbackLaw | None, limits: SafetyLimits,
                     sample_time: float) -> str | None:
    """Why ``law`` must not run on the arm, or None (module notes; None for no law).

    Parameters
    ----------
    law : aimole_core.FeedbackLaw or None
        The law of the trial, states in the order of :func:`joint_state_names`.
    limits : SafetyLimits
        The arm's torque limits and joint ranges.
    sample_time : float
        Sample time [s].

    Returns
    -------
    str or None
        A sentence for the log and ``TrialResult.abort_reason``.
    """
    if law is None:
        return None
    joints = len(limits.joint_names)
    if law.gains.shape[1:] != (joints, 2 * joints):
        return (f"feedback law refused: gains of shape {law.gains.shape[1:]} per sample, expected "
                f"({joints}, {2 * joints}) for joints {list(limits.joint_names)}")
    checked = [("gains", law.gains), ("predicted states", law.states)]
    if law.fallback_input is not None:
        checked.append(("fallback inputs", law.fallback_input))
    for what, values in checked:
        if not np.all(np.isfinite(values)):
            n = int(np.argwhere(~np.isfinite(values))[0][0])
            return f"feedback law refused: its {what} are not finite (sample {n})"
    position = law.states[:, :joints]
    outside = (position < limits.joint_lower) | (position > limits.joint_upper)
    if np.any(outside):
        n, j = (int(v) for v in np.argwhere(outside)[0])
        return (f"feedback law refused: it regulates {limits.joint_names[j]} to "
                f"{position[n, j]:.4f} rad at sample {n}, outside its range "
                f"[{limits.joint_lower[j]:.4f}, {limits.joint_upper[j]:.4f}]")
    demand = np.abs(law.gains) @ deviation_scale(limits, sample_time)  # (N, J) [N m]
    ratio = demand / (2.0 * limits.torque_limits)
    if np.any(ratio >= 1.0):
        n, j = (int(v) for v in np.unravel_index(np.argmax(ratio), ratio.shape))
        return (f"feedback law refused: its gains are implausibly large (at sample {n} a deviation "
                f"of {PLAUSIBLE_RESOLUTION:g} of the joint ranges demands {demand[n, j]:.3g} N m of "
                f"{limits.joint_names[j]}, more than its torque span "
                f"{2.0 * limits.torque_limits[j]:.3g} N m)")
    return None


@dataclasses.dataclass(frozen=True)
class TrialTorques:
    """The torque of every sample of one trial: the feedforward, or the law at the measured state.

    Attributes
    ----------
    feedforward : ndarray, shape (N, J)
        The input trajectory's torques [N m].
    law : aimole_core.FeedbackLaw or None
        The trial's law, clipping into the arm's torque limits (None: feedforward only).
    """

    feedforward: np.ndarray
    law: FeedbackLaw | None

    @classmethod
    def of(cls, data: InputTrajectoryData, torque_limits: np.ndarray | None) -> "TrialTorques":
        """The torques of ``data`` on an arm with symmetric ``torque_limits`` (shape ``(J,)``;
        None: unclipped). A law must pass :func:`feedback_refusal` before it runs."""
        law = data.feedback
        if law is not None:
            limits = None if torque_limits is None else (-np.asarray(torque_limits, dtype=float),
                                                         np.asarray(torque_limits, dtype=float))
            law = dataclasses.replace(law, input_limits=limits)
        return cls(np.asarray(data.inputs), law)

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.feedforward.shape[0]

    def at(self, n: int, state: np.ndarray) -> np.ndarray:
        """The torque of sample ``n`` [N m] for the state ``x(n)`` just received."""
        if self.law is None:
            return self.feedforward[n]
        return self.law.applied_input(n, state)

    def along(self, states: np.ndarray) -> np.ndarray:
        """Every torque of the trial for the measured states ``x(0..N-1)`` (shape ``(N, J)``)."""
        return np.array([self.at(n, states[n]) for n in range(self.num_samples)])
