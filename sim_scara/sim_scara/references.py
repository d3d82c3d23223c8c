"""Torques the simulated arm needs to follow a reference exactly (inverse dynamics).

The reference motions themselves are task knowledge and live in :mod:`scara_task.references`.
"""

from __future__ import annotations

import numpy as np
from scara_task import HOME_POSE
from scara_task.validation import as_finite_array

from .dynamics import inverse_dynamics
from .params import ScaraParams


def reference_torques(reference: np.ndarray, sample_time: float,
                      params: ScaraParams | None = None) -> np.ndarray:
    """Torques the rigid arm needs to follow a reference exactly (inverse dynamics).

    Velocities and accelerations come from second-order central differences of the samples,
    with the home pose at rest prepended as the pose at time 0; accurate when the sample time
    is small against the motion (use a fine ``sample_time`` for a feasibility check).

    Parameters
    ----------
    reference : ndarray, shape (N, 2)
        Joint angles at times ``sample_time, 2 sample_time, ...`` (as from :func:`reference_motions`).
    sample_time : float
        Their spacing (s).
    params : ScaraParams, optional
        Physical parameters; the default arm if omitted.

    Returns
    -------
    ndarray, shape (N + 1, 2)
        Torques (N m) at times ``0, sample_time, ..., N sample_time``.
    """
    reference = as_finite_array(reference, "reference", last_dim=2, ndim=2)
    q = np.vstack([np.asarray(HOME_POSE), reference])
    q_dot = np.gradient(q, sample_time, axis=0, edge_order=2)
    q_ddot = np.gradient(q_dot, sample_time, axis=0, edge_order=2)
    return inverse_dynamics(q, q_dot, q_ddot, params)
