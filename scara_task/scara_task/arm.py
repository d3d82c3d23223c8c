"""What the task knows about the arm: joint names, home pose, link lengths and limits.

These are the facts a controller of the real arm has from its datasheet (the dynamics are what
AI-MOLE learns). The defaults describe a SCARA of the 400 mm reach class (Epson LS3-401S /
T3-401S, Yamaha YK400XE): ``sim_scara/README.md`` gives the source of every value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

#: Names of the two joints, in the order of every array and on the ROS topics.
JOINT_NAMES: tuple[str, str] = ("joint1", "joint2")

#: Home pose (alpha, beta) [rad]: every trial starts here at rest, every reference starts and
#: ends here. The elbow bent by 90 degrees puts the tip mid-workspace, 285 mm from the base axis.
HOME_POSE: tuple[float, float] = (0.0, 0.5 * math.pi)


class Geometry(Protocol):
    """Anything with the two link lengths [m] (an :class:`ArmSpec`, ``sim_scara.ScaraParams``)."""

    link_lengths: tuple[float, float]


@dataclass(frozen=True)
class ArmSpec:
    """Geometry and limits of the two-joint SCARA (per-joint values are ``(joint1, joint2)``).

    Attributes
    ----------
    link_lengths : tuple of float
        Joint-1-to-joint-2 and joint-2-to-tip distances [m].
    torque_limits : tuple of float
        Largest torque magnitude each motor delivers at the link [N m].
    joint_lower, joint_upper : tuple of float
        Mechanical end stops of each joint [rad].
    """

    link_lengths: tuple[float, float] = (0.225, 0.175)
    torque_limits: tuple[float, float] = (60.0, 25.0)
    joint_lower: tuple[float, float] = (math.radians(-132.0), math.radians(-141.0))
    joint_upper: tuple[float, float] = (math.radians(132.0), math.radians(141.0))

    def __post_init__(self) -> None:
        for name in ("link_lengths", "torque_limits", "joint_lower", "joint_upper"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(float(v)) for v in value):
                raise ValueError(f"{name} must be two finite numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for name in ("link_lengths", "torque_limits"):
            if min(getattr(self, name)) <= 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError("joint_lower must be below joint_upper for both joints")
