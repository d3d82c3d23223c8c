"""A randomised family of SCARA plants and reference motions (issue 10, target 6).

A *member* is drawn from one integer seed: the arm's parameters (:class:`sim_scara.ScaraParams`),
a measurement-noise scale, a smooth reachable motion and its duration. The ranges are those of
issue 10:

* payload mass uniform in 0-1 kg;
* Coulomb friction of each joint uniform in 0-3 times the default, its velocity scale
  ``friction_velocity`` log-uniform in 0.005-0.2 rad/s (one scale for both joints, as in the
  simulator);
* each link length and each gear ratio uniform within +-20 % of the default; a link's centre of
  mass moves with its length (it stays at the same fraction of the link), and a joint's
  link-side torque limit scales with its gear ratio (the motor is the same);
* measurement noise uniform in 1-5 times the default;
* backlash (:data:`BACKLASH` rad in the joint-2 gear) and the elastic payload each on with
  probability one half.

The motion lasts 1-6 s (uniform, whole samples) and is joint-space: minimum-jerk segments from the
home pose through 1-3 random waypoints back home (rest at each waypoint), plus, with probability
one half, a sinusoid of 0.5-3 Hz faded in and out by minimum-jerk ramps. Both parts have zero
velocity and acceleration at the start and the end, so the motion starts and ends at the home
pose at rest. A draw is kept only if the motion stays :data:`JOINT_MARGIN` inside the joint
limits, keeps the elbow bent by at least :data:`ELBOW_MIN` on the home pose's side (the tip
stays reachable, away from the stretched-out singularity), and its rigid-arm inverse-dynamics
torques (friction included, sampled at :data:`CHECK_SAMPLE_TIME`) stay within
:data:`TORQUE_FRACTION` of the member's torque limits; otherwise the motion is redrawn from the
same seed's stream, so a seed always gives the same member. The parameters are drawn once per
seed and never redrawn, so their distribution is exactly the stated one.

The split is fixed: seeds :data:`TUNING_SEEDS` (0-19) are the tuning members, on which design
constants and baseline gains may be chosen; seeds :data:`HELD_OUT_SEEDS` (1000-1039) are the
held-out members the benchmark reports on (its tables use the first 10 or 20; all 40 are there
to decide between two learners, whose paired comparison 20 members resolve only for large
effects, ``paired_runs.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sim_scara import HOME_POSE, ScaraParams, forward_kinematics, reference_torques

#: Tuning members (design constants and baseline gains may be chosen on these only).
TUNING_SEEDS: tuple = tuple(range(0, 20))
#: Held-out members (reported on, never tuned on).
HELD_OUT_SEEDS: tuple = tuple(range(1000, 1040))
#: Mixed into every seed so the family's streams differ from any other use of the same seed.
FAMILY_KEY = 10
SAMPLE_TIME = 0.01
#: Sample time of the inverse-dynamics feasibility check (finer than the trial's).
CHECK_SAMPLE_TIME = 0.001
#: Distance (rad) the motion keeps from every joint limit.
JOINT_MARGIN = 0.15
#: Smallest elbow angle ``beta`` (rad): the tip stays on the home side, off the singularity.
ELBOW_MIN = 0.2
#: Largest fraction of the torque limits the inverse-dynamics torques may use.
TORQUE_FRACTION = 0.5
#: Backlash half-width (rad) when backlash is on (the robustness sweep's value).
BACKLASH = 5e-4
PAYLOAD_RANGE = (0.0, 1.0)
COULOMB_FACTOR_RANGE = (0.0, 3.0)
FRICTION_VELOCITY_RANGE = (0.005, 0.2)
GEOMETRY_FACTOR_RANGE = (0.8, 1.2)
NOISE_SCALE_RANGE = (1.0, 5.0)
DURATION_RANGE = (1.0, 6.0)
#: Waypoint spread (rad, log-uniform): from small fast motions to sweeps of the workspace.
AMPLITUDE_RANGE = (0.05, 1.5)
OSCILLATION_AMPLITUDE_MAX = 0.03  # rad per joint
OSCILLATION_FREQUENCY_RANGE = (0.5, 3.0)  # Hz
#: Draws of the motion before a seed is declared infeasible (none needed that many).
MAX_ATTEMPTS = 2000
#: Name prefixes of members (their benchmark "variant" names) and their groups.
GROUPS = {"tuning": "tuning family", "held-out": "held-out family"}
#: The name under which a member's own motion appears as the benchmark's "reference".
REFERENCE_NAME = "random motion"


def _blend(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5``, clamped to 0 below 0 and 1 above 1."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass(frozen=True)
class Motion:
    """A family motion as a function of time (see :meth:`at`).

    Attributes
    ----------
    duration : float
        Trial length (s), a whole number of samples.
    waypoints : tuple of (float, float)
        Poses (rad) the path visits, home first and last.
    times : tuple of float
        Arrival time (s) at each waypoint (0 for the first, ``duration`` for the last).
    oscillation : tuple of float
        ``(amplitude_joint1, amplitude_joint2, frequency_hz, phase1, phase2)``; zero amplitudes
        for none.
    """

    duration: float
    waypoints: tuple
    times: tuple
    oscillation: tuple

    def at(self, t: np.ndarray) -> np.ndarray:
        """Joint angles (rad), shape ``t.shape + (2,)``, at times ``t`` (s); home outside the trial."""
        t = np.asarray(t, dtype=float)
        points = np.asarray(self.waypoints)
        q = np.broadcast_to(points[0], t.shape + (2,)).copy()
        for i in range(len(self.times) - 1):
            start, span = self.times[i], self.times[i + 1] - self.times[i]
            q += _blend((t - start) / span)[..., None] * (points[i + 1] - points[i])
        amp1, amp2, frequency, phase1, phase2 = self.oscillation
        if amp1 or amp2:
            ramp = 0.2 * self.duration
            # min-jerk ramps: the product keeps zero velocity and acceleration at both ends
            envelope = _blend(t / ramp) - _blend((t - (self.duration - ramp)) / ramp)
            arg = 2.0 * math.pi * frequency * t
            q += envelope[..., None] * np.stack([amp1 * np.sin(arg + phase1),
                                                 amp2 * np.sin(arg + phase2)], axis=-1)
        return q


@dataclass(frozen=True)
class FamilyMember:
    """One plant and motion of the family; usable wherever the benchmark takes a variant.

    Attributes
    ----------
    seed : int
    name : str
        ``"tuning <seed>"`` or ``"held-out <seed>"`` (the benchmark's variant name).
    params : ScaraParams
    noise_scale : float
        Measurement noise in multiples of :data:`sim_scara.DEFAULT_ANGLE_NOISE`.
    duration : float
        Trial length (s).
    motion : Motion
    reference : ndarray, shape (N, 2)
        ``motion.at`` at ``(n + 1) * SAMPLE_TIME``: row ``n`` is the target of ``y[n] = C x[n+1]``.
    attempts : int
        Motions drawn until one was feasible.
    """

    seed: int
    name: str
    params: ScaraParams
    noise_scale: float
    duration: float
    motion: Motion
    reference: np.ndarray
    attempts: int

    @property
    def seeds(self) -> tuple:
        """The noise and learner seed of the member's run: its own seed."""
        return (self.seed,)

    def describe(self) -> str:
        """One line with the drawn parameters."""
        p, default = self.params, ScaraParams()
        coulomb = [c / d for c, d in zip(p.coulomb_friction, default.coulomb_friction)]
        lengths = [x / d for x, d in zip(p.link_lengths, default.link_lengths)]
        gears = [x / d for x, d in zip(p.gear_ratios, default.gear_ratios)]
        swing = np.ptp(self.reference, axis=0)
        return (f"{self.name}: {self.duration:.2f} s, swing {swing[0]:.2f} / {swing[1]:.2f} rad, "
                f"oscillation {self.motion.oscillation[2]:.2f} Hz x "
                f"{max(abs(self.motion.oscillation[0]), abs(self.motion.oscillation[1])):.3f} rad; "
                f"payload {p.payload_mass:.2f} kg, Coulomb x{coulomb[0]:.2f} / x{coulomb[1]:.2f}, "
                f"v_s {p.friction_velocity:.3f} rad/s, lengths x{lengths[0]:.2f} / "
                f"x{lengths[1]:.2f}, gears x{gears[0]:.2f} / x{gears[1]:.2f}, noise "
                f"x{self.noise_scale:.2f}, backlash {'on' if p.backlash else 'off'}, elastic "
                f"payload {'on' if p.elastic_payload else 'off'}; {self.attempts} draw(s)")


def _uniform(rng: np.random.Generator, bounds: tuple, size: Optional[int] = None):
    return rng.uniform(bounds[0], bounds[1], size)


def _log_uniform(rng: np.random.Generator, bounds: tuple) -> float:
    return float(math.exp(rng.uniform(math.log(bounds[0]), math.log(bounds[1]))))


def draw_params(rng: np.random.Generator) -> tuple:
    """Arm parameters and noise scale of one member (the ranges of the module docstring).

    Returns
    -------
    params : ScaraParams
    noise_scale : float
    """
    base = ScaraParams()
    payload = float(_uniform(rng, PAYLOAD_RANGE))
    coulomb = _uniform(rng, COULOMB_FACTOR_RANGE, 2) * np.asarray(base.coulomb_friction)
    friction_velocity = _log_uniform(rng, FRICTION_VELOCITY_RANGE)
    length_factor = _uniform(rng, GEOMETRY_FACTOR_RANGE, 2)
    gear_factor = _uniform(rng, GEOMETRY_FACTOR_RANGE, 2)
    noise_scale = float(_uniform(rng, NOISE_SCALE_RANGE))
    backlash = BACKLASH if rng.random() < 0.5 else 0.0
    elastic = bool(rng.random() < 0.5)
    params = base.replace(
        payload_mass=payload, coulomb_friction=tuple(coulomb), friction_velocity=friction_velocity,
        link_lengths=tuple(length_factor * np.asarray(base.link_lengths)),
        link_com=tuple(length_factor * np.asarray(base.link_com)),
        gear_ratios=tuple(gear_factor * np.asarray(base.gear_ratios)),
        torque_limits=tuple(gear_factor * np.asarray(base.torque_limits)),
        backlash=backlash,
        # the elastic mount needs a mass on it; a payload of exactly 0 kg has probability 0
        elastic_payload=elastic and payload > 0.0)
    return params, noise_scale


def draw_motion(rng: np.random.Generator) -> Motion:
    """One candidate motion (not yet checked for feasibility)."""
    samples = int(round(_uniform(rng, DURATION_RANGE) / SAMPLE_TIME))
    duration = samples * SAMPLE_TIME
    amplitude = _log_uniform(rng, AMPLITUDE_RANGE)
    count = int(rng.integers(1, 4))
    home = np.asarray(HOME_POSE)
    inner = home + amplitude * rng.uniform(-1.0, 1.0, (count, 2))
    waypoints = tuple(map(tuple, np.vstack([home, inner, home])))
    fractions = rng.dirichlet(np.full(count + 1, 2.0))
    times = tuple(np.concatenate([[0.0], np.cumsum(fractions)[:-1] * duration, [duration]]))
    if rng.random() < 0.5:
        amps = rng.uniform(0.0, OSCILLATION_AMPLITUDE_MAX, 2)
        oscillation = (float(amps[0]), float(amps[1]),
                       float(_uniform(rng, OSCILLATION_FREQUENCY_RANGE)),
                       *map(float, rng.uniform(0.0, 2.0 * math.pi, 2)))
    else:
        oscillation = (0.0, 0.0, 0.0, 0.0, 0.0)
    return Motion(duration, waypoints, times, oscillation)


def infeasibility(motion: Motion, params: ScaraParams) -> Optional[str]:
    """Why a motion is not acceptable on an arm, or ``None`` if it is.

    Checks, on a grid of :data:`CHECK_SAMPLE_TIME`: the joint limits with :data:`JOINT_MARGIN`,
    the elbow angle at least :data:`ELBOW_MIN`, the tip inside the workspace, and the
    inverse-dynamics torques within :data:`TORQUE_FRACTION` of the torque limits.
    """
    steps = int(round(motion.duration / CHECK_SAMPLE_TIME))
    q = motion.at(np.arange(1, steps + 1) * CHECK_SAMPLE_TIME)
    lower = np.asarray(params.joint_lower) + JOINT_MARGIN
    upper = np.asarray(params.joint_upper) - JOINT_MARGIN
    if np.any(q < lower) or np.any(q > upper):
        return "joint limits"
    if np.any(q[:, 1] < ELBOW_MIN):
        return "elbow"
    radius = np.linalg.norm(forward_kinematics(q, params), axis=1)
    if np.any(radius > sum(params.link_lengths)):
        return "reach"
    torques = reference_torques(q, CHECK_SAMPLE_TIME, params)
    if np.any(np.abs(torques) > TORQUE_FRACTION * np.asarray(params.torque_limits)):
        return "torque"
    return None


def member(seed: int) -> FamilyMember:
    """The family member of ``seed`` (deterministic: the same seed gives the same member).

    Raises
    ------
    ValueError
        If ``seed`` is negative or no feasible motion was drawn in :data:`MAX_ATTEMPTS` tries.
    """
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    params_stream, motion_stream = np.random.SeedSequence([FAMILY_KEY, int(seed)]).spawn(2)
    params, noise_scale = draw_params(np.random.default_rng(params_stream))
    rng = np.random.default_rng(motion_stream)
    for attempt in range(1, MAX_ATTEMPTS + 1):
        motion = draw_motion(rng)
        if infeasibility(motion, params) is None:
            break
    else:
        raise ValueError(f"no feasible motion for family seed {seed} in {MAX_ATTEMPTS} draws")
    samples = int(round(motion.duration / SAMPLE_TIME))
    reference = motion.at(np.arange(1, samples + 1) * SAMPLE_TIME)
    reference.setflags(write=False)
    prefix = "held-out" if seed in HELD_OUT_SEEDS else "tuning" if seed in TUNING_SEEDS else "extra"
    return FamilyMember(int(seed), f"{prefix} {seed}", params, noise_scale, motion.duration,
                        motion, reference, attempt)


def members(seeds: Sequence[int]) -> list:
    """The members of ``seeds``, in order."""
    return [member(seed) for seed in seeds]


def held_out_members(count: int) -> list:
    """The first ``count`` held-out members (at most ``len(HELD_OUT_SEEDS)``)."""
    if not 0 < count <= len(HELD_OUT_SEEDS):
        raise ValueError(f"count must be in 1..{len(HELD_OUT_SEEDS)}, got {count!r}")
    return members(HELD_OUT_SEEDS[:count])


def tuning_members(count: int) -> list:
    """The first ``count`` tuning members (at most ``len(TUNING_SEEDS)``)."""
    if not 0 < count <= len(TUNING_SEEDS):
        raise ValueError(f"count must be in 1..{len(TUNING_SEEDS)}, got {count!r}")
    return members(TUNING_SEEDS[:count])


def family_group(variant_name: str) -> Optional[str]:
    """The targets-table group of a benchmark variant name, ``None`` for non-members."""
    prefix = variant_name.rsplit(" ", 1)[0]
    return GROUPS.get(prefix) if variant_name.rsplit(" ", 1)[-1].isdigit() else None
