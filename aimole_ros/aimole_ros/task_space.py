"""Needle-tip tracking error in the task plane, from joint trajectories.

The SCARA's kinematics (link lengths) are known on a real arm even though its dynamics are
not, so the learner can report the error that matters for an injection: the distance between
the needle tip and where the reference puts it, in millimetres.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from sim_scara import ScaraParams, forward_kinematics


class TipErrorMeter:
    """Tip-position error of joint trajectories for an arm with given link lengths.

    Parameters
    ----------
    link_lengths : sequence of float
        The two link lengths [m] (joint 1 to joint 2, joint 2 to tip).
    """

    def __init__(self, link_lengths: Sequence[float]) -> None:
        self._params = ScaraParams(link_lengths=tuple(float(v) for v in link_lengths))

    @classmethod
    def default(cls) -> "TipErrorMeter":
        """Meter for the link lengths of the default ``ScaraParams``."""
        return cls(ScaraParams().link_lengths)

    @property
    def link_lengths(self) -> tuple[float, float]:
        """Link lengths [m] in use."""
        return self._params.link_lengths

    def errors_mm(self, reference: np.ndarray, measured: np.ndarray) -> tuple[float, float]:
        """RMS and maximum tip distance between two joint trajectories.

        Parameters
        ----------
        reference, measured : ndarray, shape (N, 2)
            Joint angles [rad] of the reference and of the measured motion.

        Returns
        -------
        rms_mm, max_mm : float
            Root-mean-square and largest Euclidean tip distance over the samples [mm].
        """
        reference = np.asarray(reference, dtype=float)
        measured = np.asarray(measured, dtype=float)
        if reference.shape != measured.shape or reference.ndim != 2 or reference.shape[1] != 2:
            raise ValueError(
                f"reference {reference.shape} and measured {measured.shape} must both be (N, 2)"
            )
        distance = np.linalg.norm(
            forward_kinematics(measured, self._params) - forward_kinematics(reference, self._params),
            axis=1,
        )
        return float(1e3 * np.sqrt(np.mean(distance**2))), float(1e3 * np.max(distance))
