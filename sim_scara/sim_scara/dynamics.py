"""Equations of motion of the two-joint horizontal SCARA (Lagrange formalism).

Rigid model. With generalised coordinates ``q = (alpha, beta)`` (link 1 absolute, link 2
relative) the kinetic energy of the links, the rigidly mounted payload and the motor rotors
gives ``M(q) qddot + c(q, qdot) = tau`` with

* ``M11 = a + 2 k cos(beta)``, ``M12 = M21 = d + k cos(beta)``, ``M22 = d + J_r2``,
* ``c = k sin(beta) * (-(2 alpha_dot beta_dot + beta_dot^2), alpha_dot^2)``,

where ``d = I2 + m2 lc2^2 + I_p + m_p l2^2`` is the inertia of link 2 and payload about joint 2,
``k = l1 (m2 lc2 + m_p l2)`` the coupling inertia, ``a = I1 + m1 lc1^2 + d + (m2 + m_p) l1^2 +
J_r1`` and ``J_ri = rotor_inertia_i * gear_ratio_i^2`` the reflected rotor inertias. The arm moves in
the horizontal plane, so gravity does no work. ``tau`` is the motor torque minus friction
``b_i qdot_i + tau_ci tanh(qdot_i / v_s)`` plus the end-stop torque (a one-sided Hunt-Crossley
spring-damper ``-pen * max(0, k_s + c_s * qdot)`` beyond each limit: stiff, continuous, never
pulling).

Optional effects (``ScaraParams``): *backlash* splits joint 2 into a motor inertia ``J_r2`` and
the link, coupled by ``k_g * deadzone(theta - beta) + damping`` (two more states ``theta``,
``theta_dot``; motor friction acts on the motor side); an *elastic payload* replaces the rigid tip
mass by a point mass on a planar spring-damper to the moving tip (four more states: position and
velocity), whose force enters the links through ``J(q)^T``.

Every function here runs unchanged on Python floats (``xp=math``, fast single trials) and on
numpy arrays (``xp=numpy``, a batch of trajectories at once, used for finite differences).
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np
from scara_task.kinematics import tip_jacobian_entries, tip_position
from scara_task.validation import as_finite_array

from .params import ScaraParams

#: Largest ``step * rate`` accepted when the number of RK4 substeps is chosen automatically:
#: RK4's real stability bound is 2.79; 0.5 keeps the stiffest mode (friction near zero speed,
#: end stops, gear) accurate, not just stable: joint angles converge to below 1e-8 rad.
MAX_STEP_RATE = 0.5
#: Overlap (rad) over which the backlash contact damping fades in, so it stays continuous.
_CONTACT_SMOOTHING = 1e-5


def _relu(x):
    """``max(x, 0)`` for floats and arrays alike."""
    return 0.5 * (x + abs(x))


class ArmDynamics:
    """State derivative, energy and inertia terms of one parameter set.

    The full (true) state is ``[alpha, beta, alpha_dot, beta_dot]`` followed, when switched on,
    by ``[theta, theta_dot]`` of the joint-2 motor (backlash) and ``[px, py, vx, vy]`` of the
    elastic payload. Coefficients are computed once here; :meth:`derivative` is the hot loop.

    Parameters
    ----------
    params : ScaraParams
        Physical parameters.
    """

    def __init__(self, params: ScaraParams) -> None:
        self.params = params
        l1, l2 = params.link_lengths
        m1, m2 = params.link_masses
        c1, c2 = params.link_com
        i1, i2 = params.link_inertias
        self.has_backlash = params.backlash > 0.0
        self.has_elastic_payload = bool(params.elastic_payload)
        rigid_payload = 0.0 if self.has_elastic_payload else params.payload_mass
        inertia2 = i2 + m2 * c2 * c2 + params.payload_inertia + rigid_payload * l2 * l2
        jr1, jr2 = params.reflected_rotor_inertias
        self._coupling = l1 * (m2 * c2 + rigid_payload * l2)
        self._m11 = i1 + m1 * c1 * c1 + inertia2 + (m2 + rigid_payload) * l1 * l1 + jr1
        self._m12 = inertia2
        self._m22 = inertia2 + (0.0 if self.has_backlash else jr2)
        self._motor2_inertia = jr2
        self.n_states = 4 + 2 * self.has_backlash + 4 * self.has_elastic_payload
        self.motor_index = 4 if self.has_backlash else None
        self.payload_index = 4 + 2 * self.has_backlash if self.has_elastic_payload else None
        # Plain floats for the hot loop (attribute and tuple look-ups of params cost time there).
        self._viscous = params.viscous_friction
        self._coulomb = params.coulomb_friction
        self._inverse_friction_velocity = 1.0 / params.friction_velocity
        self._limits = tuple(zip(params.joint_lower, params.joint_upper))
        self._stop = (params.stop_stiffness, params.stop_damping)
        omega = 2.0 * math.pi * params.payload_frequency
        self._payload_stiffness = params.payload_mass * omega * omega
        self._payload_damping = 2.0 * params.payload_damping_ratio * params.payload_mass * omega

    # ----------------------------------------------------------------- building blocks
    def inertia_terms(self, beta, xp: ModuleType = np):
        """``(M11, M12, M22, k sin(beta))`` of the link inertia matrix at ``beta``.

        Parameters
        ----------
        beta
            Elbow angle(s) [rad].
        xp : module
            ``math`` for scalars, ``numpy`` for arrays.
        """
        k_cos = self._coupling * xp.cos(beta)
        return (self._m11 + 2.0 * k_cos, self._m12 + k_cos, self._m22,
                self._coupling * xp.sin(beta))

    def friction(self, velocity, joint: int, xp: ModuleType = np):
        """Viscous plus smooth Coulomb friction torque of ``joint`` (0 or 1) at ``velocity``.

        Parameters
        ----------
        velocity
            Joint velocity [rad/s], scalar or array.
        joint : int
            0 or 1.
        xp : module
            ``math`` for scalars, ``numpy`` for arrays.
        """
        return (self._viscous[joint] * velocity
                + self._coulomb[joint] * xp.tanh(velocity * self._inverse_friction_velocity))

    def end_stop(self, angle, velocity, joint: int):
        """Torque of the end stops of ``joint`` (zero inside the joint range).

        Parameters
        ----------
        angle, velocity
            Joint angle [rad] and velocity [rad/s].
        joint : int
            0 or 1.
        """
        lower, upper = self._limits[joint]
        if isinstance(angle, float) and lower <= angle <= upper:
            return 0.0  # fast path of the hot scalar loop: inside the range there is no stop
        k, c = self._stop
        return (_relu(lower - angle) * _relu(k - c * velocity)
                - _relu(angle - upper) * _relu(k + c * velocity))

    def _transmission(self, twist, twist_rate):
        """Torque of the joint-2 gear with backlash, for motor-minus-link angle ``twist``."""
        p = self.params
        dead = _relu(twist - p.backlash) - _relu(-twist - p.backlash)
        contact = abs(dead) / (abs(dead) + _CONTACT_SMOOTHING)
        return p.gear_stiffness * dead + p.gear_damping * contact * twist_rate, dead

    def _payload_force(self, z, xp: ModuleType):
        """Force of the elastic payload mount on the tip, and the Jacobian entries used."""
        i = self.payload_index
        jac = tip_jacobian_entries(z[0], z[1], self.params.link_lengths, xp)
        tip_x, tip_y = tip_position(z[0], z[1], self.params.link_lengths, xp)
        tip_vx = jac[0] * z[2] + jac[1] * z[3]
        tip_vy = jac[2] * z[2] + jac[3] * z[3]
        k, c = self._payload_stiffness, self._payload_damping
        force_x = k * (z[i] - tip_x) + c * (z[i + 2] - tip_vx)
        force_y = k * (z[i + 1] - tip_y) + c * (z[i + 3] - tip_vy)
        return force_x, force_y, jac, (z[i] - tip_x, z[i + 1] - tip_y)

    def fastest_rate(self) -> float:
        """Upper estimate (1/s) of the fastest mode: friction near zero speed, stops, gear, mount.

        The integrator picks its substep so that ``step * fastest_rate() <= MAX_STEP_RATE``.
        """
        p = self.params
        betas = np.linspace(p.joint_lower[1], p.joint_upper[1], 64)
        m11, m12, m22, _ = self.inertia_terms(betas, np)
        m22 = np.full_like(m11, m22)
        inverse = np.linalg.inv(np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2))

        def largest_rate(diagonal: tuple[float, float]) -> float:
            # Largest eigenvalue of M^-1 diag(...) over the joint range (a positive real).
            return float(np.max(np.abs(np.linalg.eigvals(inverse * np.asarray(diagonal)))))

        slopes = [c / p.friction_velocity + b for c, b in zip(p.coulomb_friction, p.viscous_friction)]
        rates = [math.sqrt(largest_rate((p.stop_stiffness, p.stop_stiffness)))]
        if self.has_backlash:
            jm = self._motor2_inertia
            rates += [largest_rate((slopes[0], 0.0)), slopes[1] / jm, p.gear_damping / jm,
                      math.sqrt(p.gear_stiffness / jm
                                + largest_rate((0.0, p.gear_stiffness)))]
        else:
            rates.append(largest_rate((slopes[0], slopes[1])))
        if self.has_elastic_payload:
            reach = sum(p.link_lengths)
            omega = 2.0 * math.pi * p.payload_frequency
            stiffness = self._payload_stiffness * reach * reach
            rates.append(math.sqrt(omega * omega + largest_rate((stiffness, stiffness))))
        return max(rates)

    # ----------------------------------------------------------------- equations of motion
    def derivative(self, z, u1, u2, xp: ModuleType = math, external=None) -> list:
        """Time derivative of the full state.

        Parameters
        ----------
        z : sequence
            Full state components (floats, or equally shaped arrays for a batch).
        u1, u2 : float or ndarray
            Motor torques at the link side (already saturated).
        xp : module
            ``math`` for floats, ``numpy`` for arrays.
        external : (float, float), optional
            Disturbance torques on the links (N m), e.g. ``J(q)^T F`` of a tip force; they act
            on the link side even with backlash.

        Returns
        -------
        list
            Derivative components, same types as ``z``.
        """
        alpha, beta, alpha_dot, beta_dot = z[0], z[1], z[2], z[3]
        m11, m12, m22, k_sin = self.inertia_terms(beta, xp)
        tau1 = (u1 - self.friction(alpha_dot, 0, xp) + self.end_stop(alpha, alpha_dot, 0)
                + k_sin * (2.0 * alpha_dot * beta_dot + beta_dot * beta_dot))
        tau2 = self.end_stop(beta, beta_dot, 1) - k_sin * alpha_dot * alpha_dot
        if external is not None:
            tau1, tau2 = tau1 + external[0], tau2 + external[1]
        extra = []
        if self.has_backlash:
            theta, theta_dot = z[4], z[5]
            gear_torque, _ = self._transmission(theta - beta, theta_dot - beta_dot)
            tau2 = tau2 + gear_torque
            extra += [theta_dot,
                      (u2 - self.friction(theta_dot, 1, xp) - gear_torque) / self._motor2_inertia]
        else:
            tau2 = tau2 + u2 - self.friction(beta_dot, 1, xp)
        if self.has_elastic_payload:
            force_x, force_y, (j11, j12, j21, j22), _ = self._payload_force(z, xp)
            tau1 = tau1 + j11 * force_x + j21 * force_y
            tau2 = tau2 + j12 * force_x + j22 * force_y
            i, mass = self.payload_index, self.params.payload_mass
            extra += [z[i + 2], z[i + 3], -force_x / mass, -force_y / mass]
        det = m11 * m22 - m12 * m12
        return [alpha_dot, beta_dot, (m22 * tau1 - m12 * tau2) / det,
                (m11 * tau2 - m12 * tau1) / det] + extra

    def kinetic_energy(self, z: np.ndarray) -> np.ndarray:
        """Kinetic energy (J) of full states ``z`` (..., n_states): links, rotors, payload.

        Parameters
        ----------
        z : ndarray, shape (..., n_states)
            Full states.
        """
        comps = np.moveaxis(np.asarray(z, dtype=float), -1, 0)
        m11, m12, m22, _ = self.inertia_terms(comps[1], np)
        wa, wb = comps[2], comps[3]
        energy = 0.5 * (m11 * wa * wa + 2.0 * m12 * wa * wb + m22 * wb * wb)
        if self.has_backlash:
            energy = energy + 0.5 * self._motor2_inertia * comps[5] ** 2
        if self.has_elastic_payload:
            i = self.payload_index
            energy = energy + 0.5 * self.params.payload_mass * (comps[i + 2] ** 2 + comps[i + 3] ** 2)
        return energy

    def potential_energy(self, z: np.ndarray) -> np.ndarray:
        """Energy (J) stored in the end stops, the backlash gear and the payload mount.

        Parameters
        ----------
        z : ndarray, shape (..., n_states)
            Full states; only the angles, the motor angle and the payload offset matter.
        """
        comps = np.moveaxis(np.asarray(z, dtype=float), -1, 0)
        p = self.params
        energy = np.zeros(comps.shape[1:])
        for joint in (0, 1):
            angle = comps[joint]
            pen = _relu(angle - p.joint_upper[joint]) + _relu(p.joint_lower[joint] - angle)
            energy = energy + 0.5 * p.stop_stiffness * pen * pen
        if self.has_backlash:
            _, dead = self._transmission(comps[4] - comps[1], 0.0)
            energy = energy + 0.5 * p.gear_stiffness * dead * dead
        if self.has_elastic_payload:
            _, _, _, (dx, dy) = self._payload_force(comps, np)
            energy = energy + 0.5 * self._payload_stiffness * (dx * dx + dy * dy)
        return energy

    def full_state(self, state: np.ndarray) -> np.ndarray:
        """Full state at rest-consistent values for a measured-style state ``[q, qdot]`` (4,).

        The backlash motor starts centred in the dead zone moving with the link; the elastic
        payload starts at the tip with the tip's velocity (spring relaxed).

        Parameters
        ----------
        state : ndarray, shape (4,)
            Joint angles and velocities ``[q, qdot]``.
        """
        state = as_finite_array(state, "state", last_dim=4, ndim=1)
        extra = []
        if self.has_backlash:
            extra += [state[1], state[3]]
        if self.has_elastic_payload:
            j11, j12, j21, j22 = tip_jacobian_entries(state[0], state[1], self.params.link_lengths)
            extra += list(tip_position(state[0], state[1], self.params.link_lengths))
            extra += [j11 * state[2] + j12 * state[3], j21 * state[2] + j22 * state[3]]
        return np.concatenate([state, np.asarray(extra, dtype=float)])


def inverse_dynamics(q: np.ndarray, q_dot: np.ndarray, q_ddot: np.ndarray,
                     params: ScaraParams | None = None) -> np.ndarray:
    """Motor torques that produce a joint motion on the rigid arm (friction included).

    Backlash and the elastic payload are treated as rigid (payload fixed at the tip, motor 2
    rigidly geared), which is the torque needed to first order; end stops are not modelled.

    Parameters
    ----------
    q, q_dot, q_ddot : ndarray, shape (N, 2)
        Joint angles (rad), velocities (rad/s) and accelerations (rad/s^2).
    params : ScaraParams, optional
        Physical parameters; the default arm if omitted.

    Returns
    -------
    ndarray, shape (N, 2)
        Link-side motor torques (N m).
    """
    params = (params or ScaraParams()).replace(backlash=0.0, elastic_payload=False)
    q = as_finite_array(q, "q", last_dim=2)
    q_dot = as_finite_array(q_dot, "q_dot", last_dim=2)
    q_ddot = as_finite_array(q_ddot, "q_ddot", last_dim=2)
    if not q.shape == q_dot.shape == q_ddot.shape:
        raise ValueError(f"q, q_dot and q_ddot must have the same shape, got "
                         f"{q.shape}, {q_dot.shape}, {q_ddot.shape}")
    dyn = ArmDynamics(params)
    m11, m12, m22, k_sin = dyn.inertia_terms(q[..., 1], np)
    wa, wb = q_dot[..., 0], q_dot[..., 1]
    aa, ab = q_ddot[..., 0], q_ddot[..., 1]
    tau1 = (m11 * aa + m12 * ab - k_sin * (2.0 * wa * wb + wb * wb) + dyn.friction(wa, 0))
    tau2 = m12 * aa + m22 * ab + k_sin * wa * wa + dyn.friction(wb, 1)
    return np.stack([tau1, tau2], axis=-1)


def kinetic_energy(state: np.ndarray, params: ScaraParams | None = None) -> np.ndarray:
    """Kinetic energy ``qdot^T M(q) qdot / 2`` (J) of rigid-arm states ``[q, qdot]`` (..., 4).

    Parameters
    ----------
    state : ndarray, shape (..., 4)
        Joint angles and velocities.
    params : ScaraParams, optional
        Physical parameters (backlash and elastic payload ignored); the default arm if omitted.
    """
    state = as_finite_array(state, "state", last_dim=4)
    rigid = (params or ScaraParams()).replace(backlash=0.0, elastic_payload=False)
    return ArmDynamics(rigid).kinetic_energy(state)
