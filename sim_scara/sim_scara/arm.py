"""The simulated SCARA arm as a plant: trials, single steps, measurement, true linearisation."""

from __future__ import annotations

import math

import numpy as np
from scara_task import HOME_POSE
from scara_task.validation import as_finite_array

from .disturbance import Disturbance
from .dynamics import ArmDynamics
from .integration import rk4_zero_order_hold, substeps_for
from .measurement import DEFAULT_ANGLE_NOISE, JointSensors
from .params import ScaraParams

#: Output matrix ``C = [I 0]``: the learner tracks the two joint angles.
OUTPUT_MATRIX = np.hstack([np.eye(2), np.zeros((2, 2))])
OUTPUT_MATRIX.setflags(write=False)

#: Torque perturbation (N m) of the central differences in :meth:`ScaraArm.true_jacobian`:
#: small against friction (1-2 N m) so the response is linear, large against round-off.
JACOBIAN_STEP = 1e-3


class ScaraArm:
    """Two-joint SCARA in the horizontal plane, sampled with a zero-order hold.

    Implements the plant protocol of the learner: :meth:`run_trial` applies a whole input
    trajectory from the same initial state every time and returns the measured states; with a
    feedback law (``run_trial(u, feedback=law)``) it applies the law at every sample from the
    state it has just measured and records what it applied in :attr:`last_applied_input`. The
    ROS node drives it one sample at a time with :meth:`reset` and :meth:`step`. Disturbances
    (``ScaraParams.heartbeat_*``, ``torque_noise``; :mod:`sim_scara.disturbance`) act in both.

    Parameters
    ----------
    params : ScaraParams, optional
        Physical parameters; the default arm if omitted.
    sample_time : float
        Input hold and measurement period (s).
    noise_std : float or array_like of shape (4,)
        Measurement noise, see :func:`sim_scara.measurement.noise_levels`; 0 with
        ``params.encoder_counts_per_rev = 0`` gives exact measurements.
    seed : int or None
        Seed of the measurement noise and of the disturbances' variation: a new arm with the
        same seed reproduces every trial.
    initial_pose : tuple of float
        Joint angles (rad) of the initial state (at rest); the home pose by default.
    substeps : int, optional
        RK4 steps per sample; by default chosen from the stiffest mode of the model.

    Attributes
    ----------
    saturation_count : int
        Input samples clipped to the torque limits since the last reset or trial start.
    last_applied_input : ndarray, shape (N, 2), or None
        The torques the last :meth:`run_trial` integrated (after saturation; with feedback the
        feedforward plus the law's correction).
    last_disturbance_torque : ndarray, shape (N, 2), or None
        The link-side disturbance torques of the last :meth:`run_trial` (zeros without
        disturbances).
    """

    def __init__(self, params: ScaraParams | None = None, sample_time: float = 0.01,
                 noise_std: float | np.ndarray = DEFAULT_ANGLE_NOISE, seed: int | None = 0,
                 initial_pose: tuple[float, float] = HOME_POSE, substeps: int | None = None) -> None:
        self.params = params or ScaraParams()
        if not (math.isfinite(sample_time) and sample_time > 0.0):
            raise ValueError(f"sample_time must be a positive number of seconds, got {sample_time!r}")
        self.sample_time = float(sample_time)
        self._dynamics = ArmDynamics(self.params)
        if substeps is None:
            substeps = substeps_for(self._dynamics, self.sample_time)
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.substeps = int(substeps)
        pose = as_finite_array(initial_pose, "initial_pose", last_dim=2, ndim=1)
        lower, upper = np.array(self.params.joint_lower), np.array(self.params.joint_upper)
        if np.any(pose < lower) or np.any(pose > upper):
            raise ValueError(f"initial_pose {tuple(pose)} is outside the joint limits")
        self._initial_full = self._dynamics.full_state(np.concatenate([pose, np.zeros(2)]))
        self._initial_full.setflags(write=False)
        self._sensors = JointSensors(noise_std, self.params.encoder_resolution, seed)
        self._limits = np.array(self.params.torque_limits)
        self._full = self._initial_full.tolist()
        self.saturation_count = 0
        self._disturbance = Disturbance(self.params, self.sample_time, seed)
        self._disturbance.start_trial()
        self._sample_index = 0
        self.last_applied_input: np.ndarray | None = None
        self.last_disturbance_torque: np.ndarray | None = None
        self._last_external = (0.0, 0.0)

    # ------------------------------------------------------------------ properties
    @property
    def initial_state(self) -> np.ndarray:
        """True initial state ``[alpha, beta, alpha_dot, beta_dot]`` (4,) of every trial."""
        return self._initial_full[:4].copy()

    @property
    def state(self) -> np.ndarray:
        """Current true (noise-free) state ``[alpha, beta, alpha_dot, beta_dot]`` (4,)."""
        return np.array(self._full[:4])

    @property
    def full_state(self) -> np.ndarray:
        """Current true state including backlash-motor and elastic-payload states."""
        return np.array(self._full)

    @property
    def output_matrix(self) -> np.ndarray:
        """``C = [I 0]`` with shape (2, 4)."""
        return OUTPUT_MATRIX

    @property
    def noise_std(self) -> np.ndarray:
        """Per-state measurement noise standard deviations (4,)."""
        return self._sensors.levels.copy()

    # ------------------------------------------------------------------ inputs
    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clip torques to the motor limits.

        Parameters
        ----------
        u : ndarray, shape (..., 2)
            Requested torques (N m), finite.

        Returns
        -------
        clipped : ndarray, same shape
        saturated : ndarray of bool, same shape
            Where a request exceeded its limit.
        """
        u = np.asarray(u, dtype=float)
        clipped = np.clip(u, -self._limits, self._limits)
        return clipped, clipped != u

    def _checked_inputs(self, u: np.ndarray) -> np.ndarray:
        u = as_finite_array(u, "u", last_dim=2, ndim=2)
        if u.shape[0] == 0:
            raise ValueError("u must hold at least one sample, got shape (0, 2)")
        return u

    # ------------------------------------------------------------------ simulation
    def _advance(self, full: list, u1: float, u2: float, external=None) -> list:
        if external is None:
            return rk4_zero_order_hold(self._dynamics.derivative, full, u1, u2, self.sample_time,
                                       self.substeps)
        derivative = self._dynamics.derivative
        return rk4_zero_order_hold(lambda z, a, b, xp: derivative(z, a, b, xp, external), full,
                                   u1, u2, self.sample_time, self.substeps)

    def reset(self) -> np.ndarray:
        """Return to the initial state; give its measurement ``(4,)``. A new trial starts: the
        disturbances draw their realisation for it."""
        self._full = self._initial_full.tolist()
        self.saturation_count = 0
        self._disturbance.start_trial()
        self._sample_index = 0
        return self._sensors.measure(self.state)

    def step(self, u_sample: np.ndarray) -> np.ndarray:
        """Hold one torque sample for one sample time; give the measured state ``(4,)`` after it.

        Parameters
        ----------
        u_sample : ndarray, shape (2,)
            Joint torques [N m], saturated at the torque limits.

        Raises
        ------
        ValueError
            If ``u_sample`` is not two finite numbers.
        """
        u = as_finite_array(u_sample, "u_sample", last_dim=2, ndim=1)
        u, saturated = self.saturate(u)
        self.saturation_count += int(np.any(saturated))
        external = None
        if self._disturbance.active:
            external = self._disturbance.torque(self._sample_index, self._full[:2])
        self._last_external = external or (0.0, 0.0)
        self._full = self._advance(self._full, float(u[0]), float(u[1]), external)
        self._sample_index += 1
        return self._sensors.measure(self.state)

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Noise-free full-state trajectory ``(N+1, n_full)`` from the initial state under ``u``.

        Does not change the arm's current state or its noise generator.

        Parameters
        ----------
        u : ndarray, shape (N, 2)
            Joint torques [N m], saturated at the torque limits.
        """
        u, _ = self.saturate(self._checked_inputs(u))
        trajectory = [self._initial_full.tolist()]
        for u1, u2 in u.tolist():
            trajectory.append(self._advance(trajectory[-1], u1, u2))
        return np.array(trajectory)

    def run_trial(self, u: np.ndarray, feedback=None) -> np.ndarray:
        """Apply a torque trajectory from the initial state and measure the states.

        Parameters
        ----------
        u : ndarray, shape (N, 2)
            Link-side motor torques (N m), one row per sample; beyond-limit values are saturated.
            With ``feedback`` the feedforward the law was designed around.
        feedback : aimole_core.FeedbackLaw, optional
            Applied at every sample ``n`` as ``feedback.applied_input(n, x_n)`` from the state
            ``x_n`` just measured (row ``n`` of the result), then saturated. Checked before the
            trial (finite, designed around ``u``, gains plausible for this arm's sensor noise
            and torque limits: :meth:`aimole_core.FeedbackLaw.check`).

        Returns
        -------
        ndarray, shape (N+1, 4)
            Measured ``[alpha, beta, alpha_dot, beta_dot]``; row 0 is the initial state, row
            ``n+1`` the state one sample after input row ``n``. What was applied is in
            :attr:`last_applied_input`.

        Raises
        ------
        ValueError
            If ``u`` is not a finite (N, 2) array with N >= 1, or the feedback law is refused
            (then the arm has not moved).
        """
        u = self._checked_inputs(u)
        if feedback is not None:
            if feedback.feedforward.shape != u.shape or not np.array_equal(feedback.feedforward, u):
                raise ValueError("feedback law refused: it was designed around another feedforward")
            feedback.check(self.noise_std, (-self._limits, self._limits))
        elif not self._disturbance.active:
            # the open-loop trial without disturbances: one noise-free integration, then sensors
            trajectory = self.simulate(u)
            self._full = trajectory[-1].tolist()
            self.saturation_count = int(np.count_nonzero(np.any(self.saturate(u)[1], axis=1)))
            self.last_applied_input = self.saturate(u)[0]
            self.last_disturbance_torque = np.zeros_like(u)
            return self._sensors.measure(trajectory[:, :4])
        measured = [self.reset()]
        applied, disturbance = np.empty_like(u), np.empty_like(u)
        saturated_samples = 0
        for n in range(u.shape[0]):
            command = u[n] if feedback is None else feedback.applied_input(n, measured[-1])
            applied[n], saturated = self.saturate(command)
            saturated_samples += int(np.any(saturated))
            measured.append(self.step(applied[n]))
            disturbance[n] = self._last_external
        self.saturation_count = saturated_samples
        self.last_applied_input, self.last_disturbance_torque = applied, disturbance
        return np.array(measured)

    def true_jacobian(self, u: np.ndarray, step: float = JACOBIAN_STEP) -> np.ndarray:
        """Linearisation ``d y / d u`` of the noise-free trial at ``u`` (lifted, time-major).

        ``y[n] = C x[n+1]``; entry ``[2 n + o, 2 k + r]`` is the sensitivity of output ``o`` at
        sample ``n`` to input ``r`` at sample ``k`` (zero for ``k > n``: causal). Computed by
        central differences of the deterministic simulation, all perturbations integrated
        together as one numpy batch; a perturbation of sample ``k`` joins the batch at sample
        ``k``, because before that it equals the nominal trajectory.

        Parameters
        ----------
        u : ndarray, shape (N, 2)
            Input trajectory to linearise at.
        step : float
            Torque perturbation (N m).

        Returns
        -------
        ndarray, shape (2N, 2N)
            Block lower-triangular lifted Jacobian.
        """
        u = self._checked_inputs(u)
        if not (math.isfinite(step) and step > 0.0):
            raise ValueError(f"step must be a positive torque, got {step!r}")
        nominal = self.simulate(u)
        n_samples, n_full = u.shape[0], nominal.shape[1]
        # Run 4k + 2r + s perturbs input r at sample k by +step (s = 0) or -step (s = 1).
        batch = np.empty((n_full, 4 * n_samples))
        signs = np.array([step, -step, 0.0, 0.0]), np.array([0.0, 0.0, step, -step])
        jacobian = np.zeros((2 * n_samples, 2 * n_samples))
        for n in range(n_samples):
            active = 4 * (n + 1)
            batch[:, 4 * n:active] = nominal[n][:, None]
            u_batch = np.repeat(u[n][:, None], active, axis=1)
            u_batch[0, 4 * n:] += signs[0]
            u_batch[1, 4 * n:] += signs[1]
            u_batch, _ = self.saturate(u_batch.T)
            new = rk4_zero_order_hold(self._dynamics.derivative, list(batch[:, :active]),
                                      u_batch[:, 0], u_batch[:, 1], self.sample_time,
                                      self.substeps, np)
            batch[:, :active] = new
            angles = batch[:2, :active]
            jacobian[2 * n:2 * n + 2, :2 * (n + 1)] = (angles[:, 0::2] - angles[:, 1::2]) / (2 * step)
        return jacobian
