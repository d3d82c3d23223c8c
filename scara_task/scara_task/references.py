"""Three reference motions of the injection task, in joint space.

All three start and end at rest at the home pose (the arm's default initial state), so one arm
serves every motion, and they differ by an order of magnitude in amplitude and speed:

``workspace_sweep``
    Large and slow: link 1 swings about +-1.6 rad while the elbow opens to near full reach
    (0.40 m) and closes again; one period over the trial (0.33 Hz at 3 s). Covers the outer
    workspace on both sides.
``reach_and_inject``
    Medium: a point-to-point reach to an injection site near the inner workspace (0.19 m from
    the base axis), a slow 10 mm straight-line needle advance in task space, a dwell while the
    cells are injected, withdrawal along the same line and return home.
``fast_small_circles``
    Small and fast: the tip draws 8 mm radius circles at 2.5 Hz next to the home position, the
    radius faded in and out smoothly.

The sweep and the reach take the whole trial; in trials shorter than the default 3 s they cover
the part ``(duration / 3 s)^2`` of their distances (the sweep its angles, the reach every tip
distance from the home position), so that their accelerations stay about those of the 3 s
motion, within the arm's planning limits (:class:`ArmSpec`) at every duration.
The circles keep their radius and frequency at every duration.

Every segment uses the minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5`` or a product of sines
with zero velocity and acceleration at its ends, so the torques needed are continuous.
Sample ``n`` of a reference is the target for the output ``y[n] = C x[n+1]``, i.e. the pose at
time ``(n + 1) * sample_time``; the last sample is the home pose at the end of the trial.
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics import forward_kinematics, inverse_kinematics
from .motion_limits import motion_limit_violation
from .validation import as_finite_array
from .arm import HOME_POSE, ArmSpec, Geometry

REFERENCE_NAMES: tuple[str, str, str] = ("workspace_sweep", "reach_and_inject", "fast_small_circles")
DEFAULT_DURATION = 3.0

_SWEEP_SHOULDER = 1.6            # rad, peak swing of link 1
_SWEEP_ELBOW = 1.25              # rad, how far the elbow opens from the home pose
_INJECTION_SITE = (0.19, -0.03)  # m, tip position of the injection
_INJECTION_DEPTH = 0.010         # m, needle advance, radially outward
_CIRCLE_RADIUS = 0.008           # m
_CIRCLE_FREQUENCY = 2.5          # Hz
# Phase boundaries of reach_and_inject as fractions of the trial:
# reach, insert, dwell, withdraw, return.
_INJECT_PHASES = (0.0, 0.3, 0.5, 0.6, 0.7, 1.0)


def _blend(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend from 0 to 1 over ``s`` in [0, 1] (clamped outside)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _short_trial_scale(duration: float) -> float:
    """How much of its distance a motion covers in a trial of ``duration``: all of it from
    the default duration on, below it ``(duration / DEFAULT_DURATION)^2``, so that the
    accelerations (distance / duration^2) stay those of the default-duration motion."""
    return min(1.0, (duration / DEFAULT_DURATION) ** 2)


def _workspace_sweep(tau: np.ndarray, home: np.ndarray, duration: float) -> np.ndarray:
    scale = _short_trial_scale(duration)
    # sin(2 pi tau) sin^2(pi tau) swings one way then the other and peaks at 3 sqrt(3) / 8.
    swing = np.sin(2.0 * math.pi * tau) * np.sin(math.pi * tau) ** 2 / (3.0 * math.sqrt(3.0) / 8.0)
    opening = _blend(4.0 * tau) - _blend(4.0 * tau - 3.0)  # open over the middle half
    return np.stack([home[0] + scale * _SWEEP_SHOULDER * swing,
                     home[1] - scale * _SWEEP_ELBOW * opening], axis=-1)


def _reach_and_inject(tau: np.ndarray, home: np.ndarray, params: Geometry,
                      duration: float) -> np.ndarray:
    full_site = np.asarray(_INJECTION_SITE)
    full_approach = full_site * (1.0 - _INJECTION_DEPTH / np.linalg.norm(full_site))
    # Shorter trials move the tip a scaled part of the way along every segment.
    home_tip = forward_kinematics(home, params)
    scale = _short_trial_scale(duration)
    site = home_tip + scale * (full_site - home_tip)
    approach = home_tip + scale * (full_approach - home_tip)
    q_approach = inverse_kinematics(approach, params)
    t0, t1, t2, t3, t4, t5 = _INJECT_PHASES
    q = np.empty(tau.shape + (2,))
    reach = tau < t1
    q[reach] = home + _blend(tau[reach, None] / t1) * (q_approach - home)
    line = (tau >= t1) & (tau < t4)
    # Along the needle line: advance during [t1, t2], dwell at the site, withdraw in [t3, t4].
    depth = (_blend((tau[line] - t1) / (t2 - t1)) - _blend((tau[line] - t3) / (t4 - t3)))[:, None]
    q[line] = inverse_kinematics(approach + depth * (site - approach), params)
    back = tau >= t4
    q[back] = q_approach + _blend((tau[back, None] - t4) / (t5 - t4)) * (home - q_approach)
    return q


def _fast_small_circles(tau: np.ndarray, home: np.ndarray, params: Geometry,
                        duration: float) -> np.ndarray:
    envelope = _blend(tau / 0.2) - _blend((tau - 0.8) / 0.2)
    phase = 2.0 * math.pi * _CIRCLE_FREQUENCY * duration * tau
    offset = _CIRCLE_RADIUS * envelope[:, None] * np.stack([np.sin(phase), 1.0 - np.cos(phase)], -1)
    return inverse_kinematics(forward_kinematics(home, params) + offset, params)


def reference_motions(sample_time: float = 0.01, duration: float | None = None,
                      params: Geometry | None = None) -> dict[str, np.ndarray]:
    """The three reference motions, sampled for the outputs of one trial.

    Parameters
    ----------
    sample_time : float
        Sample time of the trial (s).
    duration : float, optional
        Trial length (s), 3 s by default; at least 0.5 s. The sweep and the reach scale their
        timing with it and, below 3 s, their distances with its square (module notes); the
        circles keep their radius and frequency.
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry (for the task-space segments); the default arm if omitted.

    Returns
    -------
    dict of str to ndarray, shape (N, 2)
        Joint-angle references ``[alpha, beta]`` (rad) keyed by :data:`REFERENCE_NAMES`, with
        ``N = round(duration / sample_time)``; row ``n`` is the pose at ``(n + 1) * sample_time``.
    """
    params = params or ArmSpec()
    duration = DEFAULT_DURATION if duration is None else duration
    if not (math.isfinite(sample_time) and sample_time > 0.0):
        raise ValueError(f"sample_time must be a positive number of seconds, got {sample_time!r}")
    if not (math.isfinite(duration) and duration >= 0.5):
        raise ValueError(f"duration must be at least 0.5 s, got {duration!r}")
    n_samples = int(round(duration / sample_time))
    if n_samples < 10:
        raise ValueError(f"a trial needs at least 10 samples, got {n_samples}")
    duration = n_samples * sample_time
    tau = np.arange(1, n_samples + 1) / n_samples
    home = np.asarray(HOME_POSE)
    return {
        "workspace_sweep": _workspace_sweep(tau, home, duration),
        "reach_and_inject": _reach_and_inject(tau, home, params, duration),
        "fast_small_circles": _fast_small_circles(tau, home, params, duration),
    }


def check_reference(reference: np.ndarray, spec: ArmSpec | None = None,
                    name: str = "reference", sample_time: float | None = None) -> np.ndarray:
    """Check that a joint-space reference is one the arm can be asked to follow.

    Parameters
    ----------
    reference : array_like, shape (N, 2)
        Joint angles [rad], row ``n`` the pose at ``(n + 1) * sample_time``.
    spec : ArmSpec, optional
        Joint range, speed and acceleration limits to respect; the default arm's if omitted.
    name : str
        What the reference is called, for the error message.
    sample_time : float, optional
        Sample time [s]. If given, the motion from rest at the home pose must also stay within
        the speed and acceleration limits (:func:`scara_task.motion_limit_violation`).

    Returns
    -------
    ndarray, shape (N, 2)
        The reference as a float array.

    Raises
    ------
    ValueError
        If it is not finite, not ``(N, 2)`` with ``N >= 1``, leaves the joint range or, with a
        sample time, does not start at rest at the home pose or is too fast for the arm.
    """
    spec = spec or ArmSpec()
    reference = as_finite_array(reference, name, last_dim=2, ndim=2)
    if reference.shape[0] == 0:
        raise ValueError(f"{name} has no samples")
    low, high = np.asarray(spec.joint_lower), np.asarray(spec.joint_upper)
    outside = np.argwhere((reference < low) | (reference > high))
    if outside.size:
        n, joint = outside[0]
        raise ValueError(f"{name} leaves the range of joint {joint + 1} at sample {n}: "
                         f"{reference[n, joint]:.4f} rad not in [{low[joint]:.4f}, "
                         f"{high[joint]:.4f}]")
    if sample_time is not None:
        path = np.vstack([HOME_POSE, reference])
        violation = motion_limit_violation(path, sample_time, spec,
                                           [f"joint {j + 1}" for j in range(2)])
        if violation is not None:
            raise ValueError(f"{name} at sample {violation[0] - 1}: {violation[1]}")
    return reference
