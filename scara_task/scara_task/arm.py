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
    speed_limits : tuple of float
        Largest joint speed a planned motion may ask for [rad/s]: the motors' rated link speeds
        (7.9 and 12.6 rad/s, see ``sim_scara/README.md``).
    acceleration_limits : tuple of float
        Largest joint acceleration a planned motion may ask for [rad/s^2]. The defaults are
        below half of what the torque limit gives each joint alone at its largest inertia on
        the default arm (about 130 and 480 rad/s^2), which leaves torque for friction, the
        coupling between the links and the learner's corrections.
    joint_margin : float
        How far inside ``[joint_lower, joint_upper]`` a planned motion must stay [rad], so
        that a tracking error does not reach the limit.
    """

    link_lengths: tuple[float, float] = (0.225, 0.175)
    torque_limits: tuple[float, float] = (60.0, 25.0)
    joint_lower: tuple[float, float] = (math.radians(-132.0), math.radians(-141.0))
    joint_upper: tuple[float, float] = (math.radians(132.0), math.radians(141.0))
    speed_limits: tuple[float, float] = (7.9, 12.6)
    acceleration_limits: tuple[float, float] = (50.0, 200.0)
    joint_margin: float = 0.05

    def __post_init__(self) -> None:
        for name in ("link_lengths", "torque_limits", "joint_lower", "joint_upper",
                     "speed_limits", "acceleration_limits"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(float(v)) for v in value):
                raise ValueError(f"{name} must be two finite numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for name in ("link_lengths", "torque_limits", "speed_limits", "acceleration_limits"):
            if min(getattr(self, name)) <= 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError("joint_lower must be below joint_upper for both joints")
        margin = float(self.joint_margin)
        if not (math.isfinite(margin) and margin >= 0.0) or any(
                hi - lo <= 2.0 * margin for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError(f"joint_margin must be >= 0 and leave part of each joint's range, "
                             f"got {self.joint_margin!r}")
        object.__setattr__(self, "joint_margin", margin)
