"""Physical parameters of the simulated SCARA arm (first two rotational joints).

The values describe a commercial SCARA of the 400 mm reach class (arm lengths, joint ranges and
payload class of the Epson LS3-401S / T3-401S and Yamaha YK400XE datasheets) driven by 200 W and
100 W AC servo motors (MINAS A6 / Sigma-7 class) through strain-wave gears. Masses, inertias and
friction are engineering estimates for such an arm, not datasheet values; ``sim_scara/README.md``
lists every field with its source and says which ones are estimates.

Angles are in radians, lengths in metres, masses in kilograms, torques in newton metres, all on
the link (output) side of the gears unless a name says otherwise.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from scara_task import ArmSpec

_TASK = ArmSpec()  # geometry and limits: the task's values, shared with a real arm's controller

#: Names of the measured state ``x = [alpha, beta, alpha_dot, beta_dot]``.
STATE_NAMES: tuple[str, str, str, str] = ("alpha", "beta", "alpha_dot", "beta_dot")


@dataclass(frozen=True)
class ScaraParams:
    """Parameters of the two-joint horizontal SCARA model.

    Per-joint quantities are ``(joint1, joint2)`` tuples. See ``sim_scara/README.md`` for the
    source of every default.

    Attributes
    ----------
    link_lengths : tuple of float
        Joint-1-to-joint-2 and joint-2-to-tip distances (m).
    link_masses : tuple of float
        Mass of link 1 (including the joint-2 motor and gear it carries) and of link 2
        (including the joint-3/4 spline shaft and motors), kg.
    link_com : tuple of float
        Distance of each link's centre of mass from its joint axis, along the link (m).
    link_inertias : tuple of float
        Moment of inertia of each link about the vertical axis through its centre of mass (kg m^2).
    payload_mass : float
        Syringe, needle and holder at the tip (kg), a point mass on the tip axis.
    payload_inertia : float
        Moment of inertia of the syringe holder about the tip axis (kg m^2); it turns with link 2.
    gear_ratios : tuple of float
        Strain-wave gear reduction of each joint (motor turns per link turn).
    rotor_inertias : tuple of float
        Motor rotor plus wave-generator inertia on the motor side (kg m^2). The model reflects it
        to the link side as ``rotor_inertia * gear_ratio**2`` on the diagonal of the inertia
        matrix (the gyroscopic coupling of the joint-2 rotor, below 1 % of the coupling inertia,
        is neglected, as in the standard reduced model of geared arms).
    viscous_friction : tuple of float
        Viscous friction coefficient of each joint (N m s / rad).
    coulomb_friction : tuple of float
        Coulomb friction torque of each joint (N m).
    friction_velocity : float
        Velocity scale of the smooth Coulomb law ``tau_c * tanh(qdot / friction_velocity)``
        (rad/s): friction reaches 76 % of its level at this speed.
    torque_limits : tuple of float
        Largest torque magnitude each motor can deliver at the link (N m); inputs are saturated.
    joint_lower, joint_upper : tuple of float
        Mechanical end stops of each joint (rad).
    stop_stiffness : float
        Stiffness of the end stops (N m / rad), active only beyond a limit.
    stop_damping : float
        Hunt-Crossley damping of the end stops (N m s / rad^2): the damping torque is
        ``stop_damping * penetration * velocity``, so contact forces stay continuous.
    encoder_counts_per_rev : int
        Link-side encoder resolution (counts per revolution); 0 means an ideal encoder.
    backlash : float
        Half-width of the dead zone in the joint-2 transmission (rad, link side); 0 switches
        backlash off. When on, the joint-2 motor becomes its own inertia, coupled to link 2 by a
        stiff, damped spring with this dead zone.
    gear_stiffness : float
        Torsional stiffness of the joint-2 transmission outside the dead zone (N m / rad).
    gear_damping : float
        Damping of the joint-2 transmission in contact (N m s / rad).
    elastic_payload : bool
        If true, the payload is not rigidly fixed to the tip but hangs on a planar spring-damper
        (flexible syringe holder and fluid-filled tube), adding a resonance.
    payload_frequency : float
        Natural frequency of the elastic payload on its mount (Hz).
    payload_damping_ratio : float
        Damping ratio of the elastic payload mount.
    heartbeat_force : float
        Peak of the heartbeat-like force on the needle tip (N); 0 switches it off. See
        :mod:`sim_scara.disturbance`.
    heartbeat_rate : float
        Beats per second of that force (Hz).
    heartbeat_direction : tuple of float
        Direction of the force in the base frame (normalised).
    heartbeat_phase_jitter : float
        Standard deviation (cycles) of the heartbeat's phase, drawn anew every trial; 0 makes
        the force repeat exactly from trial to trial.
    heartbeat_rate_jitter : float
        Relative standard deviation of the heartbeat's rate, drawn anew every trial.
    torque_noise : tuple of float
        Standard deviation (N m) of white torque noise on each link, drawn every sample.
    """

    link_lengths: tuple[float, float] = _TASK.link_lengths
    link_masses: tuple[float, float] = (3.5, 2.0)
    link_com: tuple[float, float] = (0.13, 0.085)
    link_inertias: tuple[float, float] = (0.016, 0.007)
    payload_mass: float = 0.5
    payload_inertia: float = 2.0e-4
    gear_ratios: tuple[float, float] = (80.0, 50.0)
    rotor_inertias: tuple[float, float] = (1.6e-5, 6.0e-6)
    viscous_friction: tuple[float, float] = (1.2, 0.5)
    coulomb_friction: tuple[float, float] = (2.0, 1.0)
    friction_velocity: float = 0.02
    torque_limits: tuple[float, float] = _TASK.torque_limits
    joint_lower: tuple[float, float] = _TASK.joint_lower
    joint_upper: tuple[float, float] = _TASK.joint_upper
    stop_stiffness: float = 2.0e4
    stop_damping: float = 1.5e4
    encoder_counts_per_rev: int = 2**17
    backlash: float = 0.0
    gear_stiffness: float = 5000.0
    gear_damping: float = 2.0
    elastic_payload: bool = False
    payload_frequency: float = 25.0
    payload_damping_ratio: float = 0.05
    heartbeat_force: float = 0.0
    heartbeat_rate: float = 1.2
    heartbeat_direction: tuple[float, float] = (0.0, 1.0)
    heartbeat_phase_jitter: float = 0.0
    heartbeat_rate_jitter: float = 0.0
    torque_noise: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("link_lengths", "link_masses", "link_com", "link_inertias", "gear_ratios",
                     "rotor_inertias", "viscous_friction", "coulomb_friction", "torque_limits",
                     "joint_lower", "joint_upper", "heartbeat_direction", "torque_noise"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(float(v)) for v in value):
                raise ValueError(f"ScaraParams.{name} must be two finite numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        positive = ("link_lengths", "link_masses", "link_inertias", "gear_ratios", "torque_limits")
        for name in positive:
            if min(getattr(self, name)) <= 0.0:
                raise ValueError(f"ScaraParams.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("link_com", "rotor_inertias", "viscous_friction", "coulomb_friction"):
            if min(getattr(self, name)) < 0.0:
                raise ValueError(f"ScaraParams.{name} must be non-negative, got {getattr(self, name)!r}")
        for name in ("payload_mass", "payload_inertia", "stop_damping", "backlash", "gear_damping",
                     "payload_damping_ratio", "heartbeat_force", "heartbeat_phase_jitter",
                     "heartbeat_rate_jitter"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise ValueError(f"ScaraParams.{name} must be finite and >= 0, got {getattr(self, name)!r}")
        for name in ("friction_velocity", "stop_stiffness", "gear_stiffness", "payload_frequency",
                     "heartbeat_rate"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f"ScaraParams.{name} must be finite and > 0, got {getattr(self, name)!r}")
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError("ScaraParams.joint_lower must be below joint_upper for both joints")
        if int(self.encoder_counts_per_rev) != self.encoder_counts_per_rev or self.encoder_counts_per_rev < 0:
            raise ValueError("ScaraParams.encoder_counts_per_rev must be a non-negative integer")
        if min(self.torque_noise) < 0.0:
            raise ValueError(f"ScaraParams.torque_noise must be non-negative, got {self.torque_noise!r}")
        if not any(self.heartbeat_direction):
            raise ValueError("ScaraParams.heartbeat_direction must not be the zero vector")
        if self.elastic_payload and self.payload_mass <= 0.0:
            raise ValueError("ScaraParams.elastic_payload needs a positive payload_mass")

    @property
    def reflected_rotor_inertias(self) -> tuple[float, float]:
        """Rotor inertia seen at each link, ``rotor_inertia * gear_ratio**2`` (kg m^2)."""
        return tuple(j * g * g for j, g in zip(self.rotor_inertias, self.gear_ratios))

    @property
    def encoder_resolution(self) -> float:
        """Angle of one encoder count (rad), 0 for an ideal encoder."""
        counts = self.encoder_counts_per_rev
        return 2.0 * math.pi / counts if counts else 0.0

    def replace(self, **changes: object) -> "ScaraParams":
        """Return a copy with some fields changed (validated like a new instance).

        Parameters
        ----------
        **changes
            New values of fields, by name.
        """
        return dataclasses.replace(self, **changes)
