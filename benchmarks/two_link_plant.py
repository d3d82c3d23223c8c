"""A planar two-link arm (horizontal, no gravity) as a nonlinear 2-DOF test plant for benchmarks.

State ``x = [q1, q2, dq1, dq2]`` (rad, rad/s), input joint torques ``u`` (N m), zero-order hold,
RK4 integration with substeps; measurement noise on every state. Deliberately independent of
``sim_scara``: it only serves to exercise and time ``aimole_core``.

    M(q) ddq + c(q, dq) + D dq = u
    M = [[a + 2 b cos q2, d + b cos q2], [d + b cos q2, d]]
    c = b sin q2 [-dq2 (2 dq1 + dq2), dq1^2]
"""

from __future__ import annotations

import numpy as np

#: Inertia parameters a, b, d (kg m^2) and viscous friction (N m s / rad) per joint.
INERTIA = (0.35, 0.1, 0.08)
FRICTION = np.array([0.6, 0.3])


def arm_derivative(state: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Time derivative of ``[q, dq]`` for batched states ``(..., 4)`` and torques ``(..., 2)``."""
    a, b, d = INERTIA
    q2, dq1, dq2 = state[..., 1], state[..., 2], state[..., 3]
    c2, s2 = np.cos(q2), np.sin(q2)
    m11, m12, m22 = a + 2 * b * c2, d + b * c2, d
    coriolis = np.stack([-b * s2 * dq2 * (2 * dq1 + dq2), b * s2 * dq1**2], -1)
    rhs = torque - coriolis - FRICTION * state[..., 2:]
    det = m11 * m22 - m12 * m12
    ddq1 = (m22 * rhs[..., 0] - m12 * rhs[..., 1]) / det
    ddq2 = (-m12 * rhs[..., 0] + m11 * rhs[..., 1]) / det
    return np.concatenate([state[..., 2:], np.stack([ddq1, ddq2], -1)], -1)


class TwoLinkArm:
    """Trial-based plant with ``run_trial(u) -> x`` for ``aimole_core.learn``.

    Parameters
    ----------
    sample_time : float
    noise_std : float
        Standard deviation of the white measurement noise on every state.
    seed : int
    substeps : int
        RK4 steps per sample.
    """

    output_matrix = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    initial_state = np.array([0.3, 0.6, 0.0, 0.0])

    def __init__(self, sample_time: float = 0.01, noise_std: float = 0.0, seed: int = 0,
                 substeps: int = 4) -> None:
        self.sample_time = sample_time
        self.noise_std = noise_std
        self.substeps = substeps
        self.rng = np.random.default_rng(seed)

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Noise-free state trajectory ``(N+1, 4)`` under ``u`` of shape ``(N, 2)``."""
        h = self.sample_time / self.substeps
        x = np.empty((u.shape[0] + 1, 4))
        x[0] = self.initial_state
        state = self.initial_state.copy()
        for n, torque in enumerate(u):
            for _ in range(self.substeps):
                k1 = arm_derivative(state, torque)
                k2 = arm_derivative(state + 0.5 * h * k1, torque)
                k3 = arm_derivative(state + 0.5 * h * k2, torque)
                k4 = arm_derivative(state + h * k3, torque)
                state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[n + 1] = state
        return x

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        """Measured states: simulation plus white noise."""
        x = self.simulate(np.asarray(u, dtype=np.float64))
        return x + self.noise_std * self.rng.standard_normal(x.shape)


def reference_motion(num_samples: int, sample_time: float) -> np.ndarray:
    """Smooth rest-to-rest joint motion starting at the arm's initial angles, shape ``(N, 2)``."""
    t = np.arange(1, num_samples + 1) * sample_time
    duration = num_samples * sample_time
    s = t / duration
    bump = np.sin(np.pi * s) ** 2  # zero value and slope at both ends
    q0 = TwoLinkArm.initial_state[:2]
    return q0 + np.stack([0.8 * bump, -0.6 * np.sin(2 * np.pi * s) * bump], 1)
