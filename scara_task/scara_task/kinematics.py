"""Planar kinematics of the two-joint SCARA: joint angles <-> needle-tip position.

``alpha`` is the angle of link 1 from the base x axis, ``beta`` the angle of link 2 relative to
link 1 (both counter-clockwise positive); the tip is at the end of link 2.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

from .arm import ArmSpec, Geometry
from .validation import as_finite_array


def tip_position(alpha, beta, lengths: tuple[float, float], xp: ModuleType = np):
    """Tip position ``(x, y)`` for scalars (``xp=math``) or arrays (``xp=numpy``) of angles."""
    l1, l2 = lengths
    return (l1 * xp.cos(alpha) + l2 * xp.cos(alpha + beta),
            l1 * xp.sin(alpha) + l2 * xp.sin(alpha + beta))


def tip_jacobian_entries(alpha, beta, lengths: tuple[float, float], xp: ModuleType = np):
    """Entries ``(j11, j12, j21, j22)`` of ``d tip / d q`` for scalars (``xp=math``) or arrays."""
    l1, l2 = lengths
    s12, c12 = xp.sin(alpha + beta), xp.cos(alpha + beta)
    return (-l1 * xp.sin(alpha) - l2 * s12, -l2 * s12, l1 * xp.cos(alpha) + l2 * c12, l2 * c12)


def forward_kinematics(q: np.ndarray, params: Geometry | None = None) -> np.ndarray:
    """Needle-tip position in the base frame.

    Parameters
    ----------
    q : ndarray, shape (N, 2) or (2,)
        Joint angles ``[alpha, beta]`` in radians.
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry (its ``link_lengths``); the default arm if omitted.

    Returns
    -------
    ndarray, same leading shape as ``q``, last axis ``(x, y)``
        Tip position in metres.
    """
    params = params or ArmSpec()
    q = as_finite_array(q, "q", last_dim=2)
    x, y = tip_position(q[..., 0], q[..., 1], params.link_lengths)
    return np.stack([x, y], axis=-1)


def tip_jacobian(q: np.ndarray, params: Geometry | None = None) -> np.ndarray:
    """Jacobian ``d tip / d q`` of the tip position, shape ``q.shape[:-1] + (2, 2)``.

    Parameters
    ----------
    q : ndarray, shape (..., 2)
        Joint angles ``[alpha, beta]`` [rad].
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry; the default arm if omitted.
    """
    params = params or ArmSpec()
    q = as_finite_array(q, "q", last_dim=2)
    j11, j12, j21, j22 = tip_jacobian_entries(q[..., 0], q[..., 1], params.link_lengths)
    return np.stack([np.stack([j11, j12], axis=-1), np.stack([j21, j22], axis=-1)], axis=-2)


def inverse_kinematics(tip: np.ndarray, params: Geometry | None = None,
                       elbow: int = 1) -> np.ndarray:
    """Joint angles that put the tip at a given position (closed form).

    Parameters
    ----------
    tip : ndarray, shape (N, 2) or (2,)
        Tip positions ``(x, y)`` in metres.
    params : ArmSpec or sim_scara.ScaraParams, optional
        Arm geometry (its ``link_lengths``); the default arm if omitted.
    elbow : {1, -1}
        Sign of ``beta``: ``1`` (default) is the branch of the home pose.

    Returns
    -------
    ndarray, same shape as ``tip``
        Joint angles ``[alpha, beta]`` with ``beta`` in ``[0, pi]`` (``elbow=1``) or
        ``[-pi, 0]`` (``elbow=-1``), ``alpha`` in ``(-pi, pi]``.

    Raises
    ------
    ValueError
        If a point is outside the annulus the arm can reach, or ``elbow`` is not +-1.
    """
    if elbow not in (1, -1):
        raise ValueError(f"elbow must be 1 or -1, got {elbow!r}")
    params = params or ArmSpec()
    tip = as_finite_array(tip, "tip", last_dim=2)
    l1, l2 = params.link_lengths
    x, y = tip[..., 0], tip[..., 1]
    cos_beta = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    # A tiny tolerance keeps points exactly on the boundary (round-off) reachable.
    if np.any(np.abs(cos_beta) > 1.0 + 1e-12):
        raise ValueError(
            f"tip position out of reach: radius must lie in [{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m")
    beta = elbow * np.arccos(np.clip(cos_beta, -1.0, 1.0))
    alpha = np.arctan2(y, x) - np.arctan2(l2 * np.sin(beta), l1 + l2 * np.cos(beta))
    alpha = np.angle(np.exp(1j * alpha))  # wrap to (-pi, pi]
    return np.stack([alpha, beta], axis=-1)


def workspace_radius(params: ArmSpec | None = None) -> tuple[float, float]:
    """Smallest and largest tip distance from the base axis the joint limits allow (m).

    Parameters
    ----------
    params : ArmSpec, optional
        Geometry and joint range; the default arm if omitted.
    """
    params = params or ArmSpec()
    l1, l2 = params.link_lengths
    beta_max = min(max(abs(params.joint_lower[1]), abs(params.joint_upper[1])), math.pi)
    inner = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * math.cos(beta_max))
    return inner, l1 + l2
