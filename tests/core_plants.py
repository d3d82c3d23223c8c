"""Test plants with known truth for the aimole_core tests (pure numpy, no ROS)."""

from __future__ import annotations

import numpy as np
import pytest


class LinearPlant:
    """``x(n+1) = A x(n) + B u(n)`` from a fixed start, with known lifted matrix.

    A lightly damped 2-mass chain: ``M = 4`` states, ``R = 2`` inputs, ``O = 2`` outputs.
    """

    def __init__(self, sample_time: float = 0.05) -> None:
        ts = sample_time
        k, c = 4.0, 0.8  # spring and damper between the masses and to ground
        stiffness = np.array([[-2 * k, k], [k, -2 * k]])
        damping = np.array([[-2 * c, c], [c, -2 * c]])
        continuous = np.block([[np.zeros((2, 2)), np.eye(2)], [stiffness, damping]])
        # exact zero-order-hold discretisation via the augmented matrix exponential
        from scipy.linalg import expm

        aug = np.zeros((6, 6))
        aug[:4, :4] = continuous * ts
        aug[2:4, 4:6] = np.eye(2) * ts
        phi = expm(aug)
        self.a, self.b = phi[:4, :4], phi[:4, 4:]
        self.c = np.hstack([np.eye(2), np.zeros((2, 2))])
        self.x0 = np.array([0.1, -0.05, 0.0, 0.0])

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        x = np.empty((u.shape[0] + 1, 4))
        x[0] = self.x0
        for n in range(u.shape[0]):
            x[n + 1] = self.a @ x[n] + self.b @ u[n]
        return x

    def lifted_matrix(self, num_samples: int) -> np.ndarray:
        """``G[n O + o, k R + r] = (C A^(n-k) B)_or`` for ``k <= n``."""
        o, r = self.c.shape[0], self.b.shape[1]
        g = np.zeros((o * num_samples, r * num_samples))
        markov = [self.c @ self.b]
        power = np.eye(4)
        for _ in range(1, num_samples):
            power = power @ self.a
            markov.append(self.c @ power @ self.b)
        for n in range(num_samples):
            for k in range(n + 1):
                g[n * o:(n + 1) * o, k * r:(k + 1) * r] = markov[n - k]
        return g


class NonlinearPlant3:
    """Three coupled damped pendulum-like joints: ``M = 6``, ``R = 3``, ``O = 3``.

    ``ddq = -K sin(q) - D dq + 1.5 u + 0.5 sin(u) + coupling (monotone in u)``, semi-implicit Euler with substeps.
    """

    def __init__(self, sample_time: float = 0.05) -> None:
        self.ts = sample_time
        self.c = np.hstack([np.eye(3), np.zeros((3, 3))])
        self.x0 = np.array([0.2, -0.1, 0.05, 0.0, 0.0, 0.0])
        self.coupling = np.array([[0.0, 0.6, 0.0], [0.4, 0.0, 0.5], [0.0, 0.3, 0.0]])

    def advance(self, x: np.ndarray, u_sample: np.ndarray) -> np.ndarray:
        """The state one sample after ``x`` under the held input ``u_sample``."""
        q, dq = x[:3].copy(), x[3:].copy()
        h = self.ts / 5
        for _ in range(5):
            ddq = (-3.0 * np.sin(q) - 1.2 * dq + 1.5 * u_sample + 0.5 * np.sin(u_sample)
                   + self.coupling @ np.sin(q - np.roll(q, 1)))
            dq = dq + h * ddq
            q = q + h * dq
        return np.concatenate([q, dq])

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        x = np.empty((u.shape[0] + 1, 6))
        x[0] = self.x0
        for n in range(u.shape[0]):
            x[n + 1] = self.advance(x[n], u[n])
        return x


def single_blas_thread():
    """Context limiting BLAS to one thread: on a loaded 2-core machine threads only contend."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


@pytest.fixture(autouse=True)
def one_blas_thread():
    """Autouse fixture (import it into a test module) running each test with one BLAS thread."""
    with single_blas_thread():
        yield


class StictionPlant:
    """Two uncoupled joints with steep Coulomb friction and stiff end stops: ``M = 4``, ``R = O = 2``.

    ``J ddq = u - b dq - tau_c tanh(dq / v_s) - k_stop (|q| - q_max)_+ sign(q)``: below the
    break-away torque ``tau_c`` the joints barely creep, above it they accelerate freely, so the
    response to the input amplitude is strongly super-linear (like a geared robot joint).
    """

    stop = 1.0  # end-stop position [rad]

    def __init__(self, sample_time: float = 0.02) -> None:
        self.ts = sample_time
        self.c = np.hstack([np.eye(2), np.zeros((2, 2))])
        self.x0 = np.zeros(4)
        self.inertia, self.viscous = np.array([0.5, 0.2]), np.array([0.2, 0.1])
        self.coulomb, self.creep = np.array([2.0, 1.0]), 0.005
        self.noise = np.random.default_rng(5)

    def advance(self, q: np.ndarray, dq: np.ndarray, u_sample: np.ndarray):
        """Angles and velocities one sample later under the held input ``u_sample``."""
        substeps = 20
        h = self.ts / substeps
        for _ in range(substeps):
            penetration = np.maximum(np.abs(q) - self.stop, 0.0) * np.sign(q)
            torque = (u_sample - self.viscous * dq - self.coulomb * np.tanh(dq / self.creep)
                      - 2e3 * penetration)
            dq = dq + h * torque / self.inertia
            q = q + h * dq
        return q, dq

    def simulate(self, u: np.ndarray, feedback=None):
        """States measured over a trial (the angles carry the noise) and the input applied:
        ``u`` itself, or with a feedback law its input at every measured state."""
        x = np.empty((u.shape[0] + 1, 4))
        noise = np.concatenate([1e-4 * self.noise.standard_normal((x.shape[0], 2)),
                                np.zeros((x.shape[0], 2))], axis=1)
        q, dq = self.x0[:2].copy(), self.x0[2:].copy()
        x[0] = self.x0 + noise[0]
        applied = np.empty_like(u)
        for n in range(u.shape[0]):
            applied[n] = u[n] if feedback is None else feedback.applied_input(n, x[n])
            q, dq = self.advance(q, dq, applied[n])
            x[n + 1] = np.concatenate([q, dq]) + noise[n + 1]
        return x, applied

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        # no feedback argument: ``learn`` runs this plant open loop
        return self.simulate(u)[0]


class FeedbackStictionPlant(StictionPlant):
    """:class:`StictionPlant` that applies a feedback law at every measured state (the angles
    carry the plant's noise) and records what it applied."""

    def __init__(self, sample_time: float = 0.02) -> None:
        super().__init__(sample_time)
        self.last_applied_input = None

    def run_trial(self, u: np.ndarray, feedback=None) -> np.ndarray:
        x, self.last_applied_input = self.simulate(u, feedback)
        return x


class LinearModel:
    """A known linear model ``x(n+1) = A x(n) + B u(n)`` with the roll-out interface of
    :class:`aimole_core.GPDynamicsModel` (``step`` gives the next state and its Jacobians)."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        self.num_states = self.a.shape[0]

    def step(self, x: np.ndarray, u: np.ndarray):
        count = x.shape[0]
        return (x @ self.a.T + u @ self.b.T, np.broadcast_to(self.a, (count,) + self.a.shape).copy(),
                np.broadcast_to(self.b, (count,) + self.b.shape).copy())


class FeedbackLinearPlant(LinearPlant):
    """:class:`LinearPlant` that applies a feedback law and records what it applied; an
    optional input disturbance that differs every trial (seeded)."""

    def __init__(self, sample_time: float = 0.05, disturbance: float = 0.0, seed: int = 0) -> None:
        super().__init__(sample_time)
        self.disturbance = disturbance
        self.rng = np.random.default_rng(seed)
        self.last_applied_input = None

    def run_trial(self, u: np.ndarray, feedback=None) -> np.ndarray:
        x = np.empty((u.shape[0] + 1, 4))
        x[0] = self.x0
        applied = np.empty_like(u)
        push = self.disturbance * self.rng.standard_normal(u.shape)
        for n in range(u.shape[0]):
            applied[n] = u[n] if feedback is None else feedback.applied_input(n, x[n])
            x[n + 1] = self.a @ x[n] + self.b @ (applied[n] + push[n])
        self.last_applied_input = applied
        return x


class LoopedPlant(LinearPlant):
    """:class:`LinearPlant` inside a PD loop of its own that the learner does not know: the
    applied input is the learner's plus ``K_p (r(n) - q) - K_d dq`` towards a reference."""

    def __init__(self, reference: np.ndarray, sample_time: float = 0.05) -> None:
        super().__init__(sample_time)
        self.reference = reference
        self.applied = []

    def run_trial(self, u: np.ndarray) -> np.ndarray:
        x = np.empty((u.shape[0] + 1, 4))
        x[0] = self.x0
        applied = np.empty_like(u)
        for n in range(u.shape[0]):
            applied[n] = u[n] + 8.0 * (self.reference[n] - x[n, :2]) - 2.0 * x[n, 2:]
            x[n + 1] = self.a @ x[n] + self.b @ applied[n]
        self.applied.append(applied)
        return x
