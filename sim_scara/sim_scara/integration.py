"""Fixed-step Runge-Kutta integration of one sample under a zero-order-held input."""

from __future__ import annotations

import math
from types import ModuleType
from typing import Callable, Sequence

from .dynamics import MAX_STEP_RATE, ArmDynamics

Derivative = Callable[[Sequence, object, object, ModuleType], list]


def substeps_for(dynamics: ArmDynamics, sample_time: float, minimum: int = 4) -> int:
    """Number of RK4 substeps per sample so the stiffest mode stays accurately resolved."""
    return max(minimum, math.ceil(sample_time * dynamics.fastest_rate() / MAX_STEP_RATE))


def rk4_zero_order_hold(derivative: Derivative, z: Sequence, u1, u2, sample_time: float,
                        substeps: int, xp: ModuleType = math) -> list:
    """Advance the state over one sample with the input held constant (classic RK4).

    Parameters
    ----------
    derivative : callable
        ``derivative(z, u1, u2, xp) -> list`` of state derivatives.
    z : sequence
        State components (floats, or arrays of one batch shape).
    u1, u2 : float or ndarray
        Inputs held over the whole sample.
    sample_time : float
        Length of the sample (s).
    substeps : int
        Number of RK4 steps within the sample.
    xp : module
        ``math`` for floats, ``numpy`` for arrays.

    Returns
    -------
    list
        State components at the end of the sample.
    """
    h = sample_time / substeps
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(substeps):
        k1 = derivative(z, u1, u2, xp)
        k2 = derivative([a + half * b for a, b in zip(z, k1)], u1, u2, xp)
        k3 = derivative([a + half * b for a, b in zip(z, k2)], u1, u2, xp)
        k4 = derivative([a + h * b for a, b in zip(z, k3)], u1, u2, xp)
        z = [a + sixth * (b1 + 2.0 * (b2 + b3) + b4)
             for a, b1, b2, b3, b4 in zip(z, k1, k2, k3, k4)]
    return z
