"""Needle-tip tracking error in the task plane, in millimetres.

The kinematics of the arm are known even though its dynamics are not, so the error that matters
for an injection, the distance between the needle tip and where the reference puts it, is
computed from joint trajectories here, for the nodes, the run report and the benchmarks alike.
"""

from __future__ import annotations

import numpy as np

from .arm import Geometry
from .kinematics import forward_kinematics


def tip_distance_mm(reference: np.ndarray, measured: np.ndarray,
                    params: Geometry | None = None) -> np.ndarray:
    """Tip distance per sample between two joint trajectories.

    Parameters
    ----------
    reference, measured : ndarray, shape (N, 2)
        Joint angles [rad] of the reference and of the measured motion.
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry (its ``link_lengths``); the default arm if omitted.

    Returns
    -------
    ndarray, shape (N,)
        Euclidean distance of the two tip positions at each sample [mm].

    Raises
    ------
    ValueError
        If the trajectories are not both ``(N, 2)`` with the same ``N``.
    """
    reference, measured = np.asarray(reference, dtype=float), np.asarray(measured, dtype=float)
    if reference.shape != measured.shape or reference.ndim != 2 or reference.shape[1] != 2:
        raise ValueError(f"reference {reference.shape} and measured {measured.shape} must both "
                         "be (N, 2)")
    difference = forward_kinematics(measured, params) - forward_kinematics(reference, params)
    return 1e3 * np.linalg.norm(difference, axis=1)


def tip_error_mm(reference: np.ndarray, measured: np.ndarray,
                 params: Geometry | None = None) -> tuple[float, float]:
    """RMS and maximum of :func:`tip_distance_mm` over a trial.

    Parameters
    ----------
    reference, measured : ndarray, shape (N, 2)
        Joint angles [rad] of the reference and of the measured motion.
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry; the default arm if omitted.

    Returns
    -------
    rms_mm, max_mm : float
        Root-mean-square and largest tip distance [mm].
    """
    distance = tip_distance_mm(reference, measured, params)
    return float(np.sqrt(np.mean(distance**2))), float(np.max(distance))
