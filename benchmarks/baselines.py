"""What a user could run instead of AI-MOLE, on the same plant protocol.

* :func:`true_model_ilc`: norm-optimal ILC with the plant's *true* linearisation along the current
  trajectory and the same autonomous weights (``lambda = 1``): what a perfect model would give.
* :func:`pd_type_ilc`: model-free PD-type ILC (optionally with an acceleration-error term, which
  a mechanical plant with torque input and position output needs for fast learning) and a
  zero-phase Q-filter; its gains must be tuned (:func:`tune_pd_type_ilc` grid-searches them per
  reference, which AI-MOLE never needs).
* :func:`pd_feedback`: the feedback controller a ros2_control user would run (the
  joint_trajectory_controller in effort mode: PD on position and velocity error), gains tuned
  joint by joint on a grid (:func:`tune_pd_feedback`), no learning.

The plants only need ``run_trial(u)``, ``output_matrix`` and ``sample_time`` (and, for the
true model, ``true_jacobian(u)``; for feedback, ``reset()`` and ``step(u)``), so the tests can
check every baseline on linear plants with known solutions.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
from scipy.signal import butter, sosfiltfilt

from aimole_core import autonomous_weights, norm_optimal_step, normalized_errors

InputLimits = Optional[Tuple[np.ndarray, np.ndarray]]


@dataclass
class Run:
    """Per-trial record of one learning run (one entry per trial, trial 1 first)."""

    inputs: list = field(default_factory=list)
    outputs: list = field(default_factory=list)

    def add(self, u: np.ndarray, x: np.ndarray, output_matrix: np.ndarray) -> np.ndarray:
        """Record one trial and return its output ``y[n] = C x[n+1]``, shape ``(N, O)``."""
        y = np.asarray(x)[1:] @ np.asarray(output_matrix).T
        self.inputs.append(np.array(u))
        self.outputs.append(y)
        return y


def true_model_ilc(plant, reference: np.ndarray, trials: int, input_limits: InputLimits = None,
                   initial_input: Optional[np.ndarray] = None) -> Run:
    """Norm-optimal ILC with the true lifted Jacobian of the noise-free plant at each ``u_j``.

    ``u_{j+1} = u_j + (P^T W P + S)^-1 P^T W e_j`` (minimised inside ``input_limits`` when the
    free step leaves them), ``P_j = plant.true_jacobian(u_j)`` and the autonomous weights of
    DESIGN.md, i.e. the paper's update with a perfect model.

    Parameters
    ----------
    plant : object
        ``run_trial``, ``true_jacobian``, ``output_matrix``.
    reference : ndarray, shape (N, O)
    trials : int
        Trials to run (the first one applies ``initial_input``).
    input_limits : (low, high), optional
    initial_input : ndarray, shape (N, R), optional
        Zero torque if omitted. Linearised at rest, static friction looks like a near-zero
        gain and the first Gauss-Newton step saturates, so the benchmark starts from AI-MOLE's
        first probe (a small motion), the same start AI-MOLE has.

    Returns
    -------
    Run
    """
    num_samples, num_outputs = reference.shape
    u = np.zeros((num_samples, num_outputs)) if initial_input is None else np.array(initial_input)
    run = Run()
    for trial in range(trials):
        y = run.add(u, plant.run_trial(u), plant.output_matrix)
        if trial == trials - 1:
            break  # the last trial's update would never be applied
        p = plant.true_jacobian(u)
        w_bar, s_bar = autonomous_weights(p, num_outputs, u.shape[1])
        u = norm_optimal_step(p, reference - y, u, w_bar, s_bar, input_limits)
    return run


def zero_phase_lowpass(signal: np.ndarray, cutoff_hz: float, sample_time: float) -> np.ndarray:
    """Second-order Butterworth low-pass run forward and backward along axis 0 (no phase lag).

    A cut-off at or above the Nyquist frequency returns the signal unchanged.
    """
    if cutoff_hz <= 0.0:
        raise ValueError(f"cutoff_hz must be positive, got {cutoff_hz!r}")
    nyquist = 0.5 / sample_time
    if cutoff_hz >= nyquist:
        return np.array(signal)
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    return sosfiltfilt(sos, signal, axis=0, padlen=min(9, signal.shape[0] - 1))


def error_derivatives(error: np.ndarray, sample_time: float) -> Tuple[np.ndarray, np.ndarray]:
    """Central first and second differences of the error along time (zero curvature at the ends).

    ILC may look ahead inside the recorded trial, so both stencils are centred (no phase lag).
    """
    rate = np.gradient(error, sample_time, axis=0)
    curvature = np.zeros_like(error)
    curvature[1:-1] = (error[2:] - 2.0 * error[1:-1] + error[:-2]) / sample_time**2
    return rate, curvature


@dataclass(frozen=True)
class PdIlcGains:
    """Gains of the PD-type ILC ``u <- Q(u + K (e + T_d e' + T_a^2 e''))``.

    Attributes
    ----------
    gain_scale : float
        ``K = gain_scale * torque_limits`` per radian (the one plant figure a user knows).
    derivative_time : float
        ``T_d`` (s), weight of the velocity error.
    acceleration_time : float
        ``T_a`` (s), weight of the acceleration error (0: plain PD-type).
    cutoff_hz : float
        Q-filter cut-off (Hz).
    """

    gain_scale: float
    derivative_time: float
    acceleration_time: float
    cutoff_hz: float


def pd_type_ilc(plant, reference: np.ndarray, trials: int, gain: np.ndarray, gains: PdIlcGains,
                input_limits: InputLimits = None) -> Run:
    """PD-type ILC with a zero-phase Q-filter, from zero input.

    ``u_{j+1} = Q(u_j + K (e_j + T_d de_j/dt + T_a^2 d^2e_j/dt^2))``, with ``e_j[n] = r[n] - y_j[n]``.
    Because ``y[n] = C x[n+1]``, ``e[n]`` is the first output sample input ``u[n]`` moves: the
    update is already the one-step-ahead (phase-lead 1) law. The learned input is clipped to
    ``input_limits`` (anti-windup: the plant would clip it anyway).

    Parameters
    ----------
    plant : object
        Offers ``run_trial``, ``output_matrix`` and ``sample_time``.
    reference : ndarray, shape (N, O)
    trials : int
    gain : ndarray, shape (O,)
        ``K`` per output/input pair (square plants, input ``r`` drives output ``r``).
    gains : PdIlcGains
        ``derivative_time``, ``acceleration_time`` and ``cutoff_hz`` are used from it.
    input_limits : (low, high), optional

    Returns
    -------
    Run
        Stops early (fewer trials) if the input became non-finite.
    """
    u = np.zeros(reference.shape)
    run = Run()
    for _ in range(trials):
        y = run.add(u, plant.run_trial(u), plant.output_matrix)
        error = reference - y
        rate, curvature = error_derivatives(error, plant.sample_time)
        correction = (error + gains.derivative_time * rate
                      + gains.acceleration_time**2 * curvature) * gain
        u = zero_phase_lowpass(u + correction, gains.cutoff_hz, plant.sample_time)
        if input_limits is not None:
            u = np.clip(u, input_limits[0], input_limits[1])
        if not np.all(np.isfinite(u)):
            break
    return run


#: The grid a user would search: gains over two decades, plain PD and with acceleration term.
PD_ILC_GRID = tuple(
    PdIlcGains(*point) for point in itertools.product(
        (0.01, 0.02, 0.04, 0.08), (0.0, 0.3, 1.0), (0.0, 0.15, 0.3), (3.0, 12.0))
)


def tune_pd_type_ilc(make_plant: Callable, reference: np.ndarray, trials: int,
                     limits: np.ndarray, grid: Sequence[PdIlcGains] = PD_ILC_GRID,
                     input_limits: InputLimits = None) -> Tuple[PdIlcGains, float]:
    """Grid search of the PD-type ILC gains: the point with the lowest ``eps`` at the last trial.

    Parameters
    ----------
    make_plant : callable
        ``make_plant()`` gives a fresh plant.
    reference : ndarray, shape (N, O)
    trials : int
    limits : ndarray, shape (O,)
        Torque limits that scale ``K``.
    grid : sequence of PdIlcGains
    input_limits : (low, high), optional

    Returns
    -------
    best : PdIlcGains
    score : float
        Its final ``eps`` (``inf`` if every point diverged).
    """
    best, best_score = grid[0], np.inf
    for point in grid:
        with np.errstate(all="ignore"):
            run = pd_type_ilc(make_plant(), reference, trials, point.gain_scale * limits, point,
                              input_limits)
        eps = normalized_errors(reference, run.outputs)
        score = eps[-1] if len(eps) == trials and np.isfinite(eps[-1]) else np.inf
        if score < best_score:
            best, best_score = point, float(score)
    return best, best_score


def pd_feedback(plant, reference: np.ndarray, stiffness: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """Closed-loop PD tracking ``u = K_p (r - q) + K_d (r' - q')`` on the measured states.

    The command for sample ``n`` is computed from the measurement at time ``n`` and aims at
    ``r[n]``, the pose due at the end of that sample (the desired state one sample ahead, which
    is slightly *better* than a controller that samples its trajectory at the current time).
    The plant state is ``[q, q']`` with ``R`` positions first.

    Returns
    -------
    ndarray, shape (N, R)
        Measured positions ``y[n] = q[n+1]``.
    """
    num_joints = reference.shape[1]
    reference_rate = np.gradient(reference, plant.sample_time, axis=0)
    measured = plant.reset()
    outputs = np.empty_like(reference)
    for n in range(reference.shape[0]):
        q, q_dot = measured[:num_joints], measured[num_joints:2 * num_joints]
        u = stiffness * (reference[n] - q) + damping * (reference_rate[n] - q_dot)
        measured = plant.step(u)
        outputs[n] = measured[:num_joints]
    return outputs


#: Per-joint candidates: stiffness (N m/rad) and derivative time ``K_d / K_p`` (s).
PD_STIFFNESS = (30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0)
PD_DERIVATIVE_TIME = (0.005, 0.01, 0.02, 0.05, 0.1)


def _tracking_norm(make_plant, reference, stiffness, damping) -> Tuple[float, Optional[np.ndarray]]:
    with np.errstate(all="ignore"):
        try:
            output = pd_feedback(make_plant(), reference, stiffness, damping)
        except ValueError:  # the simulated state left the finite range: unstable gains
            return np.inf, None
        norm = float(np.linalg.norm(reference - output))
    return (norm, output) if np.isfinite(norm) else (np.inf, None)


def tune_pd_feedback(make_plant: Callable, reference: np.ndarray,
                     stiffnesses: Sequence[float] = PD_STIFFNESS,
                     derivative_times: Sequence[float] = PD_DERIVATIVE_TIME,
                     sweeps: int = 2) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint-by-joint grid search of PD gains, the way a user tunes a ros2_control controller.

    Starting from the middle of the grid on every joint, each sweep tries every
    ``(K_p, T_d)`` on one joint with the others fixed and keeps the lowest tracking-error norm
    ``||r - y||``; ``sweeps`` passes over all joints.

    Returns
    -------
    stiffness, damping : ndarray, shape (R,)
        Best ``K_p`` and ``K_d = T_d K_p`` per joint.
    output : ndarray, shape (N, R)
        Measured positions with those gains.
    """
    num_joints = reference.shape[1]
    pairs = list(itertools.product(stiffnesses, derivative_times))
    choice = [pairs[len(pairs) // 2]] * num_joints

    def gains_of(selection):
        stiffness = np.array([k for k, _ in selection])
        return stiffness, stiffness * np.array([t for _, t in selection])

    best_norm, best_output = _tracking_norm(make_plant, reference, *gains_of(choice))
    for _ in range(sweeps):
        for joint in range(num_joints):
            for pair in pairs:
                trial = list(choice)
                trial[joint] = pair
                norm, output = _tracking_norm(make_plant, reference, *gains_of(trial))
                if norm < best_norm:
                    choice, best_norm, best_output = trial, norm, output
    if best_output is None:
        raise ValueError("no PD gains on the grid kept the plant stable")
    stiffness, damping = gains_of(choice)
    return stiffness, damping, best_output
