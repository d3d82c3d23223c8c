"""What a user could run instead of AI-MOLE, on the same plant protocol.

* :func:`true_model_ilc`: norm-optimal ILC with the plant's *true* linearisation along the current
  trajectory and the same autonomous weights: the limit that a perfect model would reach.
* :func:`pd_type_ilc`: model-free PD-type ILC with a zero-phase Q-filter; its gains must be tuned
  (:func:`tune_pd_type_ilc` grid-searches them per reference, which AI-MOLE never needs).
* :func:`pd_feedback`: the feedback controller a ros2_control user would run (the
  joint_trajectory_controller in effort mode: PD on position and velocity error), best gains by
  grid search, no learning.

All of them report per-trial outputs so the benchmark computes every metric the same way.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfiltfilt

from aimole_core.norm_optimal import autonomous_weights, norm_optimal_step


@dataclass
class Run:
    """Per-trial record of one learning run (one entry per trial, trial 1 first)."""

    inputs: list[np.ndarray] = field(default_factory=list)
    outputs: list[np.ndarray] = field(default_factory=list)

    def add(self, u: np.ndarray, x: np.ndarray, output_matrix: np.ndarray) -> np.ndarray:
        """Record one trial and return its output ``y[n] = C x[n+1]``."""
        y = x[1:] @ output_matrix.T
        self.inputs.append(np.array(u))
        self.outputs.append(y)
        return y


def normalized_errors(run: Run, reference: np.ndarray) -> np.ndarray:
    """``eps_j = ||r - y_j|| / ||r - y_1||`` for every trial of a run."""
    norms = np.array([np.linalg.norm(reference - y) for y in run.outputs])
    return norms / norms[0]


def true_model_ilc(arm, reference: np.ndarray, trials: int,
                   input_limits: tuple[np.ndarray, np.ndarray] | None = None,
                   initial_input: np.ndarray | None = None) -> Run:
    """Norm-optimal ILC with the true lifted Jacobian of the noise-free plant at each ``u_j``.

    Starts from ``initial_input`` (zero torque if omitted), then ``u_{j+1} = u_j + L_j e_j``
    with ``P_j = arm.true_jacobian(u_j)`` and the autonomous weights of DESIGN.md. At rest the
    linearisation sees static friction as a near-zero gain, so a start with some motion (such as
    AI-MOLE's first probe) is the fair comparison.
    """
    num_samples, num_outputs = reference.shape
    u = np.zeros((num_samples, num_outputs)) if initial_input is None else np.array(initial_input)
    run = Run()
    for _ in range(trials):
        y = run.add(u, arm.run_trial(u), arm.output_matrix)
        p = arm.true_jacobian(u)
        w_bar, s_bar = autonomous_weights(p, num_outputs, u.shape[1])
        u = norm_optimal_step(p, reference - y, u, w_bar, s_bar, input_limits)
    return run


def zero_phase_lowpass(signal: np.ndarray, cutoff_hz: float, sample_time: float) -> np.ndarray:
    """Second-order Butterworth low-pass applied forward and backward along axis 0."""
    nyquist = 0.5 / sample_time
    if cutoff_hz >= nyquist:
        return signal
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    return sosfiltfilt(sos, signal, axis=0)


def pd_type_ilc(arm, reference: np.ndarray, trials: int, gain: np.ndarray, derivative_time: float,
                cutoff_hz: float) -> Run:
    """PD-type ILC ``u_{j+1} = Q(u_j + K (e_j + T_d de_j/dt))`` with a zero-phase Q-filter.

    ``e_j[n] = r[n] - y_j[n]`` already belongs to the state one sample after input ``n``, so the
    update is the usual one-step-ahead (phase-lead 1) law. ``gain`` is per joint (N m / rad).
    """
    num_samples = reference.shape[0]
    u = np.zeros((num_samples, reference.shape[1]))
    run = Run()
    for _ in range(trials):
        y = run.add(u, arm.run_trial(u), arm.output_matrix)
        error = reference - y
        rate = np.gradient(error, arm.sample_time, axis=0)
        u = zero_phase_lowpass(u + (error + derivative_time * rate) * gain, cutoff_hz,
                               arm.sample_time)
        if not np.all(np.isfinite(u)):
            break  # diverged: the trials so far are the result
    return run


@dataclass(frozen=True)
class PdIlcGains:
    """One point of the PD-type ILC grid."""

    gain_scale: float        # K = gain_scale * torque limits per radian
    derivative_time: float   # T_d (s)
    cutoff_hz: float         # Q-filter cut-off (Hz)


PD_ILC_GRID = tuple(
    PdIlcGains(*point) for point in itertools.product(
        (0.25, 0.5, 1.0, 2.0, 4.0, 8.0), (0.0, 0.02, 0.05), (3.0, 6.0, 12.0))
)


def tune_pd_type_ilc(make_arm, reference: np.ndarray, trials: int,
                     grid: tuple[PdIlcGains, ...] = PD_ILC_GRID) -> tuple[PdIlcGains, float]:
    """Grid search of the PD-type ILC gains: the point with the lowest final ``eps``.

    ``make_arm()`` gives a fresh plant; gains are scaled by the motor torque limits, the one
    plant figure a user knows without a model. Divergent points score ``inf``.
    """
    best, best_score = grid[0], np.inf
    for point in grid:
        arm = make_arm()
        gain = point.gain_scale * np.asarray(arm.params.torque_limits)
        run = pd_type_ilc(arm, reference, trials, gain, point.derivative_time, point.cutoff_hz)
        eps = normalized_errors(run, reference)
        score = eps[-1] if len(eps) == trials and np.isfinite(eps[-1]) else np.inf
        if score < best_score:
            best, best_score = point, float(score)
    return best, best_score


def pd_feedback(arm, reference: np.ndarray, stiffness: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """Closed-loop PD tracking ``u = K_p (r - q) + K_d (r_dot - q_dot)`` on measured states.

    The command for sample ``n`` is computed from the measurement at ``n`` and aims at
    ``r[n]`` (the output one sample later), as the joint_trajectory_controller does with its
    desired state. Returns the output ``y`` with shape ``(N, 2)``.
    """
    reference_rate = np.gradient(reference, arm.sample_time, axis=0)
    measured = arm.reset()
    outputs = np.empty_like(reference)
    for n in range(reference.shape[0]):
        q, q_dot = measured[:2], measured[2:4]
        u = stiffness * (reference[n] - q) + damping * (reference_rate[n] - q_dot)
        measured = arm.step(u)
        outputs[n] = measured[:2]
    return outputs


PD_FEEDBACK_GRID = tuple(itertools.product((10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0),
                                           (0.02, 0.05, 0.1, 0.2)))


def tune_pd_feedback(make_arm, reference: np.ndarray,
                     grid=PD_FEEDBACK_GRID) -> tuple[tuple[float, float], np.ndarray]:
    """Grid search of PD gains: ``K_p = k * limits / limit_1``, ``K_d = K_p * T_d``.

    Returns the best ``(k, T_d)`` and its output trajectory (lowest tracking-error norm).
    """
    best, best_output, best_norm = grid[0], None, np.inf
    for stiffness_scale, derivative_time in grid:
        arm = make_arm()
        limits = np.asarray(arm.params.torque_limits)
        stiffness = stiffness_scale * limits / limits[0]
        with np.errstate(all="ignore"):
            try:
                output = pd_feedback(arm, reference, stiffness, derivative_time * stiffness)
            except ValueError:  # the simulated state left the finite range: unstable gains
                continue
        norm = np.linalg.norm(reference - output)
        if np.isfinite(norm) and norm < best_norm:
            best, best_output, best_norm = (stiffness_scale, derivative_time), output, norm
    return best, best_output
