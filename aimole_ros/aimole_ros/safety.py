"""Safety envelope of a trial: the checks that end a trial and command zero torque.

Pure functions of numbers (no ROS), so that the trial manager's decisions can be tested
directly. Each check returns ``None`` when the value is safe and otherwise a sentence saying
why the trial must stop, which goes to the log and to ``TrialResult.abort_reason``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class SafetyLimits:
    """Limits a trial must respect.

    Attributes
    ----------
    joint_names : tuple of str
        Joint order of every array below.
    torque_limits : ndarray, shape (J,)
        Largest commanded torque magnitude per joint [N m].
    joint_lower, joint_upper : ndarray, shape (J,)
        Allowed joint position range [rad] (inside the mechanical end stops).
    tracking_error_margin : float
        How much further from its target than the reference's own excursion a joint may be
        [rad] (see :meth:`tracking_bounds`).
    """

    joint_names: tuple[str, ...]
    torque_limits: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    tracking_error_margin: float

    def __post_init__(self) -> None:
        count = len(self.joint_names)
        for name in ("torque_limits", "joint_lower", "joint_upper"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (count,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be {count} finite values, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        if np.any(self.torque_limits <= 0.0):
            raise ValueError(f"torque_limits must be positive, got {self.torque_limits}")
        if np.any(self.joint_lower >= self.joint_upper):
            raise ValueError(f"joint_lower {self.joint_lower} must be below joint_upper {self.joint_upper}")
        if not (np.isfinite(self.tracking_error_margin) and self.tracking_error_margin > 0.0):
            raise ValueError(f"tracking_error_margin must be positive, got {self.tracking_error_margin}")

    def tracking_bounds(self, reference: np.ndarray, initial_position: np.ndarray) -> np.ndarray:
        """Largest allowed tracking error ``|r(n) - q(n + 1)|`` per joint for one trial [rad].

        An arm that has not learned anything yet stays near its start, so its error is as large
        as the reference's excursion from the start; the bound is that excursion plus
        ``tracking_error_margin``. Exceeding it means the joint went the wrong way.
        """
        excursion = np.max(np.abs(np.asarray(reference) - np.asarray(initial_position)), axis=0)
        return excursion + self.tracking_error_margin

    def check_inputs(self, inputs: np.ndarray) -> str | None:
        """Reason to refuse an input trajectory ``(N, J)`` before it is applied, or None."""
        excess = np.abs(inputs) > self.torque_limits
        if np.any(excess):
            n, j = np.argwhere(excess)[0]
            return (f"input torque {inputs[n, j]:.3f} N m of {self.joint_names[j]} at sample {n} "
                    f"exceeds the limit {self.torque_limits[j]:.3f} N m")
        return None

    def check_state(
        self,
        sample: int,
        state: np.ndarray,
        target: np.ndarray | None = None,
        bounds: np.ndarray | None = None,
    ) -> str | None:
        """Reason to stop at a measured state, or None.

        Parameters
        ----------
        sample : int
            Index of the state in the trial (0 is the initial state).
        state : ndarray, shape (2 J,)
            Joint positions then velocities.
        target : ndarray, shape (J,), optional
            Reference joint positions this state should reach (None: no tracking check).
        bounds : ndarray, shape (J,), optional
            Tracking-error bounds from :meth:`tracking_bounds` (needed with ``target``).
        """
        count = len(self.joint_names)
        if not np.all(np.isfinite(state)):
            return f"non-finite joint state {state.tolist()} at sample {sample}"
        position = state[:count]
        outside = (position < self.joint_lower) | (position > self.joint_upper)
        if np.any(outside):
            j = int(np.argmax(outside))
            return (f"{self.joint_names[j]} at {position[j]:.4f} rad left its range "
                    f"[{self.joint_lower[j]:.4f}, {self.joint_upper[j]:.4f}] at sample {sample}")
        if target is not None:
            error = np.abs(np.asarray(target) - position)
            if np.any(error > bounds):
                j = int(np.argmax(error - bounds))
                return (f"tracking error {error[j]:.4f} rad of {self.joint_names[j]} at sample "
                        f"{sample} exceeds the bound {bounds[j]:.4f} rad")
        return None


def padded_states(measured: Sequence[np.ndarray], num_samples: int, width: int) -> np.ndarray:
    """State trajectory ``(num_samples + 1, width)`` of a trial cut short.

    The finite measured states are kept; every later sample (and a non-finite one) repeats the
    last finite state, or zeros if none was measured, so the record stays finite and decodable.
    """
    states = np.zeros((num_samples + 1, width))
    last = np.zeros(width)
    for n in range(num_samples + 1):
        if n < len(measured) and np.all(np.isfinite(measured[n])):
            last = np.asarray(measured[n], dtype=float)
        states[n] = last
    return states


def padded_inputs(applied: Sequence[np.ndarray], num_samples: int, width: int) -> np.ndarray:
    """Input trajectory ``(num_samples, width)`` of a trial cut short: zero torque after the cut."""
    inputs = np.zeros((num_samples, width))
    if len(applied):
        inputs[: len(applied)] = np.asarray(applied, dtype=float)
    return inputs
