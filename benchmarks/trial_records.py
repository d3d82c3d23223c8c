"""Per-trial figures the targets need, computed from a run's outputs on the simulated SCARA.

The benchmark's summary keeps the tip error of the last trial only; the targets of issue 10
ask when the tip error first met its bounds, so every trial's tip RMS and maximum is recorded,
with the run's noise floor (the ``eps`` a noise-only error would have) and whether the trial
left the joint range in which the ROS trial manager lets a trial run: the simulator has no end
stops, a rig aborts such a trial (zero torque), so it counts as a wild trial whatever its eps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from scara_task import tip_distance_mm
from sim_scara import ScaraParams
from targets import noise_floor

#: The rig's parameter file: the trial manager's joint range is the one a trial must stay in.
RIG_PARAMETERS = Path(__file__).resolve().parents[1] / "aimole_ros" / "config" / "aimole.yaml"


def rig_joint_range(parameter_file: Path = RIG_PARAMETERS) -> tuple[np.ndarray, np.ndarray]:
    """The joint range outside which the ROS trial manager aborts a trial [rad].

    Parameters
    ----------
    parameter_file : pathlib.Path
        The node parameter file (the trial manager's ``joint_lower_limits`` and
        ``joint_upper_limits``).

    Returns
    -------
    (ndarray, ndarray)
        Lower and upper limit per joint.
    """
    manager = yaml.safe_load(parameter_file.read_text())["trial_manager"]["ros__parameters"]
    return (np.asarray(manager["joint_lower_limits"], dtype=float),
            np.asarray(manager["joint_upper_limits"], dtype=float))


def trial_records(outputs: Sequence[np.ndarray], reference: np.ndarray, params: ScaraParams,
                  noise_std: np.ndarray, normaliser: float,
                  joint_range: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Tip RMS and maximum per trial (mm), range exits per trial and the noise floor of one run.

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
    joint_range : (ndarray, ndarray), optional
        Lower and upper joint limits a trial must stay in; the rig's (:func:`rig_joint_range`)
        if omitted.

    Returns
    -------
    dict
        ``tip_rms_mm_per_trial``, ``tip_max_mm_per_trial``, ``range_exit_per_trial`` (lists, one
        entry per trial; the last True where a measured angle left ``joint_range``) and
        ``noise_floor`` (float).
    """
    low, high = rig_joint_range() if joint_range is None else joint_range
    rms, peak, exits = [], [], []
    for output in outputs:
        tip = tip_distance_mm(reference, output, params)
        rms.append(float(np.sqrt(np.mean(tip ** 2))))
        peak.append(float(tip.max()))
        exits.append(bool(np.any((output < low) | (output > high))))
    floor = noise_floor(np.asarray(noise_std)[:2], params.encoder_resolution, reference.shape[0],
                        normaliser)
    return {"tip_rms_mm_per_trial": rms, "tip_max_mm_per_trial": peak,
            "range_exit_per_trial": exits, "noise_floor": floor}
