"""Per-trial figures the targets need, computed from a run's outputs on the simulated SCARA.

The benchmark's summary keeps the tip error of the last trial only; the targets of issue 10
ask when the tip error first met its bounds, so every trial's tip RMS and maximum is recorded,
with the run's noise floor (the ``eps`` a noise-only error would have).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from scara_task import tip_distance_mm
from sim_scara import ScaraParams
from targets import noise_floor


def trial_records(outputs: Sequence[np.ndarray], reference: np.ndarray, params: ScaraParams,
                  noise_std: np.ndarray, normaliser: float) -> dict:
    """Tip RMS and maximum per trial (mm) and the noise floor of one run.

    Parameters
    ----------
    outputs : sequence of ndarray, shape (N, 2)
        Measured joint angles of every trial, trial 1 first.
    reference : ndarray, shape (N, 2)
    params : ScaraParams
        The arm (link lengths for the tip, encoder resolution for the floor).
    noise_std : ndarray, shape (4,)
        The arm's per-state noise levels (:attr:`sim_scara.ScaraArm.noise_std`); the first two
        are the angles'.
    normaliser : float
        The denominator of the run's ``eps`` (``||r - y_1||``; ``||r - r[0]||`` for feedback).

    Returns
    -------
    dict
        ``tip_rms_mm_per_trial``, ``tip_max_mm_per_trial`` (lists, one entry per trial) and
        ``noise_floor`` (float).
    """
    rms, peak = [], []
    for output in outputs:
        tip = tip_distance_mm(reference, output, params)
        rms.append(float(np.sqrt(np.mean(tip ** 2))))
        peak.append(float(tip.max()))
    floor = noise_floor(np.asarray(noise_std)[:2], params.encoder_resolution, reference.shape[0],
                        normaliser)
    return {"tip_rms_mm_per_trial": rms, "tip_max_mm_per_trial": peak, "noise_floor": floor}
