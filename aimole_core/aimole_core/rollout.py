"""Mean roll-out of a learned dynamics model and its lifted input-output Jacobian.

Roll-out from the measured initial state ``x_0`` under ``u``::

    x_hat(n+1) = f(x_hat(n), u(n)),   y_hat(n) = C x_hat(n+1),   n = 0 .. N-1

Chain rule with ``A_n = df/dx`` and ``B_n = df/du`` at ``(x_hat(n), u(n))``::

    d y_hat(n) / d u(k) = C A_n A_{n-1} .. A_{k+1} B_k   (k <= n),   0   (k > n)

stacked time-major into the block lower-triangular ``P`` of shape ``(O N, R N)``: row
``n O + o``, column ``k R + r``. The propagation keeps ``Phi_n = d x_hat(n+1) / d u(0..n)``
and updates it as ``Phi_n = [A_n Phi_{n-1}, B_n]``, one matrix product per time step.

Predictive uncertainty is propagated to first order along the mean roll-out::

    Sigma(n+1) = A_n Sigma(n) A_n^T + diag(var_f(x_hat(n), u(n))),   Sigma(0) = 0
"""

from __future__ import annotations

from typing import Optional, Protocol, Tuple

import numpy as np

from .lifted_operator import LiftedJacobian, lifted_operator

#: Steps per roll-out at which the GP variance is evaluated (interpolated in between).
VARIANCE_POINTS = 128
#: From this many samples on, single-trajectory roll-outs use the model's fused one-point step
#: (``step_one``), about 4x faster per step. It rounds differently from the batched ``step``
#: (relative 1e-11 on the simulated SCARA, where the DTC weights' sum cancels by 1e9), and the
#: predictive mode's path over trials is that sensitive (docs/BENCHMARKS.md, "Update time"),
#: so trials up to 3 s at 100 Hz keep the batched arithmetic and their measured results.
FUSED_MIN_SAMPLES = 301


class SteppableModel(Protocol):
    """What a roll-out needs from a dynamics model (see :class:`GPDynamicsModel`)."""

    num_states: int

    def step(self, x: np.ndarray, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batch mean next state, ``df/dx`` and ``df/du``."""
        ...

    def latent_variance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Batch predictive variance of the next state."""
        ...

    @property
    def prior_variances(self) -> np.ndarray:
        """Latent variance far from the data, per state."""
        ...

    # Optional, used when present (GPDynamicsModel has both): ``step_one(x, u, jacobian)``, one
    # point's mean next state with ``[df/dx, df/du]`` written to ``jacobian``, and
    # ``measured_step(x_measured, u)``, ``step`` at every measured sample from that same
    # arithmetic, remembered for the last trajectory.


def rollout(
    model: SteppableModel, x0: np.ndarray, inputs: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean roll-outs of a batch of input trajectories from one initial state.

    Parameters
    ----------
    model : SteppableModel
    x0 : ndarray, shape (M,)
        Measured initial state.
    inputs : ndarray, shape (K, N, R)
        ``K`` input trajectories.

    Returns
    -------
    states : ndarray, shape (K, N+1, M)
        ``states[:, 0] = x0``.
    a : ndarray, shape (K, N, M, M)
        ``A_n`` along each roll-out.
    b : ndarray, shape (K, N, M, R)
        ``B_n`` along each roll-out.
    """
    count, num_samples, num_inputs = inputs.shape
    m = x0.shape[0]
    states = np.empty((count, num_samples + 1, m))
    a = np.empty((count, num_samples, m, m))
    b = np.empty((count, num_samples, m, num_inputs))
    states[:, 0] = x0
    for n in range(num_samples):  # sequential in time by nature; batched over trajectories
        states[:, n + 1], a[:, n], b[:, n] = model.step(states[:, n], inputs[:, n])
    return states, a, b


def lifted_jacobian(a: np.ndarray, b: np.ndarray, output_matrix: np.ndarray) -> np.ndarray:
    """Lifted Jacobian ``P = d y_hat / d u`` from the per-step Jacobians.

    Parameters
    ----------
    a : ndarray, shape (N, M, M)
    b : ndarray, shape (N, M, R)
    output_matrix : ndarray, shape (O, M)

    Returns
    -------
    ndarray, shape (O N, R N)
        Block lower-triangular, time-major.
    """
    num_samples, m, num_inputs = b.shape
    num_outputs = output_matrix.shape[0]
    p = np.zeros((num_outputs * num_samples, num_inputs * num_samples))
    phi = np.zeros((m, num_inputs * num_samples))
    for n in range(num_samples):
        width = num_inputs * n
        phi[:, :width] = a[n] @ phi[:, :width]
        phi[:, width:width + num_inputs] = b[n]
        p[num_outputs * n:num_outputs * (n + 1), :width + num_inputs] = output_matrix @ phi[:, :width + num_inputs]
    return p


def rollout_with_jacobian(
    model: SteppableModel, x0: np.ndarray, inputs: np.ndarray, output_matrix: np.ndarray
) -> Tuple[np.ndarray, np.ndarray]:
    """Predicted output and lifted Jacobian for one input trajectory.

    Parameters
    ----------
    model : SteppableModel
    x0 : ndarray, shape (M,)
    inputs : ndarray, shape (N, R)
    output_matrix : ndarray, shape (O, M)

    Returns
    -------
    y_hat : ndarray, shape (N, O)
        ``y_hat(n) = C x_hat(n+1)``.
    p : ndarray, shape (O N, R N)
    """
    states, a, b = rollout(model, x0, inputs[None])
    return states[0, 1:] @ output_matrix.T, lifted_jacobian(a[0], b[0], output_matrix)


def rollout_with_operator(
    model: SteppableModel, x0: np.ndarray, inputs: np.ndarray, output_matrix: np.ndarray
) -> Tuple[np.ndarray, LiftedJacobian]:
    """As :func:`rollout_with_jacobian`, with ``P`` as a :class:`.LiftedJacobian` (dense only
    for short trials, :func:`.lifted_operator.lifted_operator`).

    Returns
    -------
    y_hat : ndarray, shape (N, O)
    p : LiftedJacobian
    """
    states, a, b = rollout(model, x0, inputs[None])
    return states[0, 1:] @ output_matrix.T, lifted_operator(a[0], b[0], output_matrix)


def anchored_rollout(
    model: SteppableModel, x_measured: np.ndarray, u: np.ndarray, deltas: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted state trajectories for input changes, anchored on the measured trial.

    Instead of simulating the model from ``x_0`` (where one-step model errors accumulate over
    ``N`` steps), the model propagates only the *deviation* from the measured trajectory::

        dx(0) = 0,   dx(n+1) = f(x_j(n) + dx(n), u_j(n) + delta(n)) - f(x_j(n), u_j(n))
        x_pred(n) = x_j(n) + dx(n)

    which reproduces the measured trial exactly for ``delta = 0`` and is nonlinear in
    ``delta``. Its Jacobian at ``delta = 0`` is :func:`lifted_jacobian` of ``A_n, B_n`` taken
    at the measured states (see :func:`measured_linearisation`).

    Parameters
    ----------
    model : SteppableModel
    x_measured : ndarray, shape (N+1, M)
    u : ndarray, shape (N, R)
        Applied input of the trial.
    deltas : ndarray, shape (K, N, R)
        Input changes.

    Returns
    -------
    states : ndarray, shape (K, N+1, M)
    a : ndarray, shape (K, N, M, M)
        ``A_n`` along each predicted trajectory.
    b : ndarray, shape (K, N, M, R)
    """
    count, num_samples, num_inputs = deltas.shape
    m = x_measured.shape[1]
    states = np.empty((count, num_samples + 1, m))
    states[:, 0] = x_measured[0]
    step_one = getattr(model, "step_one", None)
    if count == 1 and step_one is not None and num_samples >= FUSED_MIN_SAMPLES:
        # one trajectory (the predictive mode's iterations): the fused single-point step, and
        # its base from the same arithmetic (remembered over the update's roll-outs)
        base, a_measured, b_measured = model.measured_step(x_measured, u)
        if not np.any(deltas[0]):  # what the loop below would give, bit for bit
            states[0, 1:] = x_measured[1:]
            return states, a_measured[None].copy(), b_measured[None].copy()
        jacobians = np.empty((num_samples, m, m + num_inputs))
        inputs = u + deltas[0]
        trajectory = states[0]
        for n in range(num_samples):
            trajectory[n + 1] = x_measured[n + 1] + (step_one(trajectory[n], inputs[n], jacobians[n]) - base[n])
        return states, jacobians[None, :, :, :m], jacobians[None, :, :, m:]
    base, _, _ = model.step(x_measured[:-1], u)
    a = np.empty((count, num_samples, m, m))
    b = np.empty((count, num_samples, m, num_inputs))
    for n in range(num_samples):
        nxt, a[:, n], b[:, n] = model.step(states[:, n], u[n] + deltas[:, n])
        states[:, n + 1] = x_measured[n + 1] + (nxt - base[n])
    return states, a, b


def measured_linearisation(
    model: SteppableModel, x_measured: np.ndarray, u: np.ndarray, output_matrix: np.ndarray
) -> np.ndarray:
    """Lifted Jacobian of :func:`anchored_rollout` at ``delta = 0``: ``A_n, B_n`` at the
    measured ``(x_j(n), u_j(n))``, one vectorised model call for all ``n``.

    Returns
    -------
    ndarray, shape (O N, R N)
    """
    _, a, b = model.step(x_measured[:-1], u)
    return lifted_jacobian(a, b, output_matrix)


def measured_linear_operator(
    model: SteppableModel, x_measured: np.ndarray, u: np.ndarray, output_matrix: np.ndarray
) -> LiftedJacobian:
    """:func:`measured_linearisation` as a :class:`.LiftedJacobian` (matrix-free above
    :data:`.lifted_operator.DENSE_MAX_SAMPLES` samples).

    Returns
    -------
    LiftedJacobian
        Shape ``(O N, R N)``.
    """
    measured_step = getattr(model, "measured_step", None)
    if measured_step is not None and u.shape[0] >= FUSED_MIN_SAMPLES:
        _, a, b = measured_step(x_measured, u)  # the roll-outs' arithmetic, remembered
    else:
        _, a, b = model.step(x_measured[:-1], u)
    return lifted_operator(a, b, output_matrix)


def sampled_latent_variance(
    model: SteppableModel,
    states: np.ndarray,
    inputs: np.ndarray,
    max_variance_points: int = VARIANCE_POINTS,
) -> Tuple[np.ndarray, np.ndarray]:
    """GP latent variance at (at most) ``max_variance_points`` evenly spaced steps of roll-outs.

    Parameters
    ----------
    model : SteppableModel
    states : ndarray, shape (K, N+1, M)
    inputs : ndarray, shape (K, N, R)
    max_variance_points : int

    Returns
    -------
    steps : ndarray of int, shape (S,)
        The evaluated time steps.
    variance : ndarray, shape (K, S, M)
        ``var_f(x(n), u(n))`` at those steps.
    """
    count, num_samples, num_inputs = inputs.shape
    m = states.shape[2]
    steps = np.unique(np.round(np.linspace(0, num_samples - 1, min(num_samples, max_variance_points))).astype(int))
    at_steps = model.latent_variance(
        states[:, steps].reshape(-1, m), inputs[:, steps].reshape(-1, num_inputs)
    ).reshape(count, steps.size, m)
    return steps, at_steps


def output_variance(
    model: SteppableModel,
    states: np.ndarray,
    inputs: np.ndarray,
    a: np.ndarray,
    output_matrix: np.ndarray,
    max_variance_points: int = VARIANCE_POINTS,
    sampled: Optional[Tuple[np.ndarray, np.ndarray]] = None,
) -> np.ndarray:
    """First-order propagated predictive variance of the outputs along mean roll-outs.

    The per-step GP variance is smooth along a trajectory (length scales span many samples),
    so it is evaluated at most at ``max_variance_points`` evenly spaced steps and linearly
    interpolated in between; this bounds the ``O(p^2)``-per-point cost independently of ``N``.

    Parameters
    ----------
    model : SteppableModel
    states : ndarray, shape (K, N+1, M)
        Mean roll-outs from :func:`rollout`.
    inputs : ndarray, shape (K, N, R)
    a : ndarray, shape (K, N, M, M)
        ``A_n`` from :func:`rollout`.
    output_matrix : ndarray, shape (O, M)
    max_variance_points : int
        Steps at which the GP variance is evaluated exactly.
    sampled : (steps, variance), optional
        :func:`sampled_latent_variance` of the same roll-outs, if already computed.

    Returns
    -------
    ndarray, shape (K, N, O)
        Diagonal of ``C Sigma(n+1) C^T``.
    """
    count, num_samples, num_inputs = inputs.shape
    m = states.shape[2]
    if sampled is None:
        sampled = sampled_latent_variance(model, states, inputs, max_variance_points)
    steps, at_steps = sampled
    all_steps = np.arange(num_samples)
    step_var = np.empty((count, num_samples, m))
    for k in range(count):
        for i in range(m):
            step_var[k, :, i] = np.interp(all_steps, steps, at_steps[k, :, i])
    sigma = np.zeros((count, m, m))
    out = np.empty((count, num_samples, output_matrix.shape[0]))
    diag = np.arange(m)
    for n in range(num_samples):
        sigma = a[:, n] @ sigma @ np.swapaxes(a[:, n], 1, 2)
        sigma[:, diag, diag] += step_var[:, n]
        out[:, n] = np.einsum("om,kmp,op->ko", output_matrix, sigma, output_matrix)
    return out
