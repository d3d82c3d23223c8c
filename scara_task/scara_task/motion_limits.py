"""How fast a planned motion may move the arm: the speed and acceleration checks that every
reference passes before it reaches the arm (built-in motions, motion files, action goals).

A trial starts with the arm at rest at the home pose. From rest, the arm covers at most
``a t^2 / 2`` in the first sample at its acceleration limit ``a``; after that, the joint speeds
(first differences over the sample time) must stay within the arm's ``speed_limits`` and the
accelerations (second differences) within its ``acceleration_limits``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .arm import JOINT_NAMES, ArmSpec


def motion_limit_violation(path: np.ndarray, sample_time: float, spec: ArmSpec,
                           joint_names: Sequence[str] = JOINT_NAMES) -> tuple[int, str] | None:
    """The first row of a joint path that asks more of the arm than its limits allow, and why.

    Parameters
    ----------
    path : ndarray, shape (N + 1, 2)
        Joint angles [rad]; row 0 the start of the trial (at rest), row ``n`` the pose at
        ``n * sample_time``.
    sample_time : float
        Sample time [s].
    spec : ArmSpec
        Speed and acceleration limits.
    joint_names : sequence of str
        How the reason names the two joints.

    Returns
    -------
    tuple of (int, str) or None
        The row of ``path`` where the first limit is exceeded (for a speed or an acceleration,
        the last row of the difference) and a one-line reason; None if the path is within
        every limit. Checked in order: the start at rest, the speeds, the accelerations.
    """
    step = np.abs(path[1] - path[0])
    reach = 0.5 * np.asarray(spec.acceleration_limits) * sample_time**2
    joint = int(np.argmax(step / reach))
    if step[joint] > reach[joint]:
        return 1, (f"the path does not start at rest: {joint_names[joint]} moves "
                   f"{step[joint]:.4g} rad in the first {sample_time:g} s, from rest it moves at "
                   f"most {reach[joint]:.4g} rad (acceleration limit "
                   f"{spec.acceleration_limits[joint]:g} rad/s^2)")
    for order, limits, what, unit in ((1, spec.speed_limits, "speed", "rad/s"),
                                      (2, spec.acceleration_limits, "acceleration", "rad/s^2")):
        rate = np.diff(path, n=order, axis=0) / sample_time**order
        over = np.argwhere(np.abs(rate) > np.asarray(limits))
        if over.size:
            n, joint = over[0]
            return int(n) + order, (f"{joint_names[joint]} {what} {abs(rate[n, joint]):.3f} "
                                    f"{unit} is above the arm's limit {limits[joint]:g} {unit}")
    return None
