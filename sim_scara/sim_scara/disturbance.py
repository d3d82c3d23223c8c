"""Disturbances of the simulated arm: a heartbeat-like force at the needle tip and torque noise.

The needle of the injection rig touches a beating heart. Its force on the tip is modelled as
a train of short pushes along a fixed direction of the base frame::

    F(t) = F_peak * d * sin(pi * (f_j t + phi_j))^8

(period ``1 / f_j``; the eighth power makes a narrow systolic-like pulse of peak ``F_peak``),
which enters the joints through the tip Jacobian as ``J(q)^T F``. With
``heartbeat_phase_jitter`` and ``heartbeat_rate_jitter`` at 0 every trial meets the same force
(a *repeating* disturbance, which a learned feedforward can cancel); otherwise each trial draws
its own phase ``phi_j`` (cycles) and rate ``f_j`` (a *non-repeating* one: heart rate and the
moment of contact vary from trial to trial). ``torque_noise`` adds white torque noise on the
links, drawn anew every sample. The force and the Jacobian are evaluated at the start of each
sample and held over it, like the motor torque (the pulse changes little in 10 ms).
"""

from __future__ import annotations

import math

import numpy as np

from scara_task.kinematics import tip_jacobian_entries
from .params import ScaraParams


def heartbeat_pulse(phase: np.ndarray | float) -> np.ndarray | float:
    """Normalised pulse ``sin(pi * phase)^8`` (period 1, peak 1 at phase 0.5)."""
    return np.sin(np.pi * np.asarray(phase)) ** 8


class Disturbance:
    """Per-trial realisation of the disturbances of one parameter set.

    Parameters
    ----------
    params : ScaraParams
    sample_time : float
    seed : int or None
        Seeds the trial-to-trial variation and the torque noise (independent of the
        measurement noise, so switching disturbances on does not change the sensor noise).
    """

    def __init__(self, params: ScaraParams, sample_time: float, seed: int | None) -> None:
        self.params = params
        self.sample_time = float(sample_time)
        direction = np.asarray(params.heartbeat_direction, dtype=float)
        self.direction = direction / np.linalg.norm(direction)
        self.torque_noise = np.asarray(params.torque_noise, dtype=float)
        self.active = params.heartbeat_force > 0.0 or bool(np.any(self.torque_noise > 0.0))
        self._rng = np.random.default_rng(None if seed is None else [int(seed), 0x48])
        self.rate = params.heartbeat_rate
        self.phase = 0.0

    def start_trial(self) -> None:
        """Draw the heartbeat of the next trial (rate and phase; fixed without jitter)."""
        p = self.params
        rate_factor = 1.0 + p.heartbeat_rate_jitter * float(self._rng.standard_normal())
        # a heart never stops or runs backwards: keep the drawn rate positive
        self.rate = p.heartbeat_rate * max(rate_factor, 0.1)
        self.phase = p.heartbeat_phase_jitter * float(self._rng.standard_normal())

    def tip_force(self, n: int) -> np.ndarray:
        """Heartbeat force at the tip (N, base frame) during sample ``n``, shape (2,)."""
        t = n * self.sample_time
        return self.params.heartbeat_force * heartbeat_pulse(self.rate * t + self.phase) * self.direction

    def torque(self, n: int, q: np.ndarray) -> tuple[float, float]:
        """Link-side disturbance torques (N m) during sample ``n`` at joint angles ``q``."""
        force = self.tip_force(n)
        j11, j12, j21, j22 = tip_jacobian_entries(float(q[0]), float(q[1]),
                                                  self.params.link_lengths, math)
        tau = np.array([j11 * force[0] + j21 * force[1], j12 * force[0] + j22 * force[1]])
        if np.any(self.torque_noise > 0.0):
            tau = tau + self.torque_noise * self._rng.standard_normal(2)
        return float(tau[0]), float(tau[1])
