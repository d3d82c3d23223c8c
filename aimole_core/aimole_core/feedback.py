"""Time-varying LQR feedback around the learned feedforward, designed from the GP model.

After each feedforward update the model is linearised along the trajectory it predicts for the
next trial, ``x_pred`` (the states the proposed feedforward ``u_ff`` should produce), giving
``A_n = df/dx`` and ``B_n = df/du`` at ``(x_pred(n), u_ff(n))``. For the deviation
``dx(n) = x(n) - x_pred(n)`` and the feedback input ``du(n) = u(n) - u_ff(n)`` the model says
``dx(n+1) = A_n dx(n) + B_n du(n)``. The trial applies::

    u(n) = clip(u_ff(n) - K_n (x(n) - x_pred(n)), limits)

with ``K_n`` minimising the deviation cost (:func:`riccati_gains`)::

    J = sum_{n=0}^{N-1} dx(n+1)^T Q dx(n+1) + du(n)^T R du(n),
    Q = C^T diag(w_bar) C,   R = diag(s_bar).

Weights. ``w_bar`` and ``s_bar`` are the norm-optimal ILC's autonomous weights
(:func:`.norm_optimal.autonomous_weights`): ``1 / ||row block o||`` and ``||column block r||``
of a lifted map of the linearised model. Their unit is right for a per-sample cost:
``W = I kron diag(w_bar)`` and ``S = I kron diag(s_bar)`` put the same weight on every sample,
so a lifted cost ``e^T W e + delta^T S delta`` *is* the per-sample sum
``sum_n e(n)^T diag(w_bar) e(n) + delta(n)^T diag(s_bar) delta(n)``, both terms in
(output x input). What needs choosing is the lifted map whose norms set them, i.e. its
horizon (:func:`windowed_weights`). The block norms of a mechanical plant's lifted map grow
like the square of the horizon (a double integrator's response to a constant torque), so the
ratio ``Q / R`` falls like its fourth power: with the whole trial (the ILC's weights, as in the
method's authors' code) the LQR is far too soft to reject anything (measured on the simulated
SCARA: position gains of 1.2-32 N m/rad, where a tuned PD loop uses 300-1000;
docs/BENCHMARKS.md). The ILC acts once per trial through the whole trial's map; a feedback acts
once per sample through the map of one sample, ``C B_n``. The default ``horizon = 1`` therefore
takes the block norms of ``C B_n`` (the worst case over ``n``): the ILC's rule applied to the
feedback's own action, no constant picked. Scaling ``Q`` and ``R`` together leaves ``K_n``
unchanged, so only this ratio matters.

Model. :class:`.AIMOLE` designs the law on the model's stable linear part where the model has
one (``GPDynamicsModel.linear_only``), linearised along the full model's prediction: the
residual GPs' one-step Jacobians are fitted to noise (module notes of :mod:`.dynamics_model`),
and with them the design gave closed loops unstable on the model itself on some trials.

Target. The law regulates to the predicted trajectory, not to the reference: when the model is
right the feedback is zero and the trial is the one the step rule predicted, so the rules'
judgement of their own steps stays valid. A law regulating to the reference instead corrects
the same error every trial; the learner, which steps from the applied input, then freezes
(measured: the same trial repeated from trial 4 on).

Stability. A finite-horizon LQR with ``R > 0`` gives finite gains whatever the model; the design
also checks the closed loop on the model: :func:`closed_loop_report` gives the largest spectral
radius of ``A_n - B_n K_n`` over the trial and the largest gain of the closed-loop state
transition ``Phi(n, k) = (A_{n-1} - B_{n-1} K_{n-1}) .. (A_k - B_k K_k)`` (how much a deviation at
``k`` can grow by ``n``); :meth:`FeedbackLaw.check` refuses non-finite or implausibly large gains
before a trial.

Terminal weight. The trial ends, the arm does not: it is held at the reference's end point,
still under the law's last gain. The cost therefore ends with the infinite-horizon cost-to-go
of the last sample's linearisation (:func:`stationary_cost`, the stabilising solution of the
discrete algebraic Riccati equation), not with the stage weight ``Q``. A position-only ``Q`` as
terminal leaves the velocities free at the last samples, and their gains lose what the earlier
ones have: on held-out family member 1004 (docs/BENCHMARKS.md) that design has
``rho(A_n - B_n K_n)`` 1.021 at the last two of 131 samples and at most 0.95 before, so it is
refused and the trial runs without feedback. With the stationary terminal a time-invariant
model's gains are the infinite-horizon LQR's at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np
from scipy.linalg import solve_discrete_are

from .norm_optimal import autonomous_weights_or_ones
from .rollout import SteppableModel, lifted_jacobian

InputLimits = Optional[Tuple[np.ndarray, np.ndarray]]


def riccati_gains(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
                  terminal: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Finite-horizon discrete LQR gains by the backward Riccati recursion.

    Minimises ``sum_{n=0}^{N-1} (x_n^T Q_n x_n + u_n^T R u_n) + x_N^T Q_N x_N`` subject to
    ``x_{n+1} = A_n x_n + B_n u_n``; the minimiser is ``u_n = -K_n x_n``::

        P_N = Q_N,   K_n = (R + B_n^T P_{n+1} B_n)^-1 B_n^T P_{n+1} A_n,
        P_n = Q_n + K_n^T R K_n + (A_n - B_n K_n)^T P_{n+1} (A_n - B_n K_n)

    (the Joseph form of the update: symmetric and positive semi-definite by construction).

    Parameters
    ----------
    a : ndarray, shape (N, M, M)
    b : ndarray, shape (N, M, R)
    q : ndarray, shape (M, M) or (N, M, M)
        Stage state weights ``Q_n`` (symmetric positive semi-definite); ``Q_0`` does not change
        any gain.
    r : ndarray, shape (R, R) or (N, R, R)
        Input weights (symmetric positive definite).
    terminal : ndarray, shape (M, M), optional
        ``Q_N``; ``Q_{N-1}`` (the last stage weight) if omitted.

    Returns
    -------
    gains : ndarray, shape (N, R, M)
        ``K_n``.
    cost_to_go : ndarray, shape (N+1, M, M)
        ``P_n``.

    Raises
    ------
    ValueError
        On inconsistent shapes or non-finite entries.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[1:] != (a.shape[1],) * 2 \
            or b.shape[1] != a.shape[1]:
        raise ValueError(f"a (N, M, M) and b (N, M, R) do not fit: {a.shape}, {b.shape}")
    num_samples, m, num_inputs = b.shape
    q = np.broadcast_to(np.asarray(q, dtype=float), (num_samples, m, m))
    r = np.broadcast_to(np.asarray(r, dtype=float), (num_samples, num_inputs, num_inputs))
    terminal = q[-1] if terminal is None else np.asarray(terminal, dtype=float)
    if terminal.shape != (m, m):
        raise ValueError(f"terminal must have shape {(m, m)}, got {terminal.shape}")
    for name, value in (("a", a), ("b", b), ("q", q), ("r", r), ("terminal", terminal)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} has non-finite entries")
    gains = np.empty((num_samples, num_inputs, m))
    cost = np.empty((num_samples + 1, m, m))
    cost[-1] = 0.5 * (terminal + terminal.T)
    for n in range(num_samples - 1, -1, -1):
        p_next, a_n, b_n = cost[n + 1], a[n], b[n]
        pb = p_next @ b_n
        gains[n] = np.linalg.solve(r[n] + b_n.T @ pb, pb.T @ a_n)
        closed = a_n - b_n @ gains[n]
        p = q[n] + gains[n].T @ r[n] @ gains[n] + closed.T @ p_next @ closed
        cost[n] = 0.5 * (p + p.T)
    return gains, cost


def closed_loop_report(a: np.ndarray, b: np.ndarray, gains: np.ndarray) -> Tuple[float, float]:
    """Stability figures of ``dx(n+1) = (A_n - B_n K_n) dx(n)`` over one trial.

    Parameters
    ----------
    a : ndarray, shape (N, M, M)
    b : ndarray, shape (N, M, R)
    gains : ndarray, shape (N, R, M)

    Returns
    -------
    spectral_radius : float
        ``max_n rho(A_n - B_n K_n)``.
    transient_gain : float
        ``max_{k <= n} ||Phi(n, k)||_2``, the largest growth of a deviation over the trial
        (1 for a closed loop that never amplifies a deviation; the spectral radius of the
        lifted closed-loop map from deviations to states is 1 by causality, so this is the
        figure that tells growth from decay over a finite horizon).
    """
    closed = a - b @ gains
    radius = float(np.max(np.abs(np.linalg.eigvals(closed))))
    num_samples, m, _ = closed.shape
    # Phi(n, k) for all k at once: start every k with the identity and multiply forward
    worst = 1.0
    phi = np.zeros((num_samples, m, m))
    for n in range(num_samples):
        phi[n] = np.eye(m)
        phi[:n + 1] = closed[n] @ phi[:n + 1]
        worst = max(worst, float(np.max(np.linalg.norm(phi[:n + 1], ord=2, axis=(1, 2)))))
        if not np.isfinite(worst):
            break
    return radius, worst


@dataclass(frozen=True)
class FeedbackLaw:
    """``u(n) = clip(u_ff(n) + clip(-K_n (x(n) - x_pred(n)), lo_n, hi_n), limits)``: what a plant
    applies per sample.

    The correction's window is ``lo_n = min(0, a_n - u_ff(n)) - c`` and ``hi_n = max(0, a_n -
    u_ff(n)) + c`` with ``c`` the optional bound per input and ``a_n`` the optional fallback
    input: the law may always take the input back to ``a_n`` (the input of the trial the model
    was last verified on) and beyond either end by at most ``c``. Without a fallback the window
    is ``+-c``; without ``c`` it is unbounded.

    Attributes
    ----------
    gains : ndarray, shape (N, R, M)
        ``K_n``.
    states : ndarray, shape (N+1, M)
        ``x_pred``: the predicted trajectory the law regulates to (``states[0]`` the start).
    feedforward : ndarray, shape (N, R)
        ``u_ff``.
    input_limits : (low, high) or None
        Arrays of shape ``(R,)``; every applied input is clipped into them.
    spectral_radius, transient_gain : float
        :func:`closed_loop_report` on the model the law was designed with (``nan`` if unknown).
    weights : (w_bar, s_bar) or None
        The weights of the design.
    horizon : int
        Window of the lifted maps the weights came from (0 if unknown).
    margin : float
        :func:`margin_ratio` of the design (``nan`` if unknown).
    correction_limit : ndarray, shape (R,), or None
        Largest feedback correction per input and sample (``None``: unbounded). The learner
        sets it from its step rule's trust region (:meth:`.StepRule.feedback_bound`: the
        correction is an input change the model has not vetted, like a step) and from the
        deviations earlier trials measured (:mod:`.correction_bound`).
    fallback_input : ndarray, shape (N, R), or None
        ``a_n``: an input the correction may always move the feedforward back to, whatever
        ``correction_limit`` (the step rule's :meth:`.StepRule.feedback_fallback`: its anchor).
        A step the model predicted well can still fail on the plant; the law then regulates
        the arm back towards the prediction, which on a trial the model got wrong can need the
        whole step undone, far beyond a bound shared over the trial, while a law pushing
        *beyond* both inputs stays within ``c``. Ignored without ``correction_limit``.
    """

    gains: np.ndarray
    states: np.ndarray
    feedforward: np.ndarray
    input_limits: InputLimits = None
    spectral_radius: float = float("nan")
    transient_gain: float = float("nan")
    weights: Optional[Tuple[np.ndarray, np.ndarray]] = field(default=None, compare=False)
    horizon: int = 0
    margin: float = float("nan")
    correction_limit: Optional[np.ndarray] = None
    fallback_input: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        gains = np.array(self.gains, dtype=float)
        states = np.array(self.states, dtype=float)
        feedforward = np.array(self.feedforward, dtype=float)
        if feedforward.ndim != 2 or gains.shape != (feedforward.shape[0], feedforward.shape[1],
                                                    states.shape[-1]) \
                or states.shape != (feedforward.shape[0] + 1, gains.shape[-1]):
            raise ValueError(f"gains (N, R, M) {gains.shape}, states (N+1, M) {states.shape} and "
                             f"feedforward (N, R) {feedforward.shape} do not fit")
        for array in (gains, states, feedforward):
            array.setflags(write=False)
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "feedforward", feedforward)
        if self.input_limits is not None:
            low, high = (np.array(np.broadcast_to(v, (feedforward.shape[1],)), dtype=float)
                         for v in self.input_limits)
            object.__setattr__(self, "input_limits", (low, high))
        if self.correction_limit is not None:
            limit = np.array(np.broadcast_to(self.correction_limit, (feedforward.shape[1],)),
                             dtype=float)
            if np.any(limit < 0.0) or np.any(np.isnan(limit)):
                raise ValueError(f"correction_limit must be >= 0, got {self.correction_limit!r}")
            object.__setattr__(self, "correction_limit", limit)
        if self.fallback_input is not None:
            fallback = np.array(self.fallback_input, dtype=float)
            if fallback.shape != feedforward.shape:
                raise ValueError(f"fallback_input must have the feedforward's shape "
                                 f"{feedforward.shape}, got {fallback.shape}")
            fallback.setflags(write=False)
            object.__setattr__(self, "fallback_input", fallback)

    @property
    def num_samples(self) -> int:
        """``N``."""
        return self.feedforward.shape[0]

    def applied_input(self, n: int, x_n: np.ndarray) -> np.ndarray:
        """The input of sample ``n`` for the measured state ``x_n`` (shape ``(R,)``)."""
        correction = -self.gains[n] @ (np.asarray(x_n, dtype=float) - self.states[n])
        if self.correction_limit is not None:
            low, high = self.correction_window(n)
            correction = np.clip(correction, low, high)
        u = self.feedforward[n] + correction
        if self.input_limits is not None:
            u = np.clip(u, self.input_limits[0], self.input_limits[1])
        return u

    def correction_window(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """``(lo_n, hi_n)``: the bounds of the correction at sample ``n`` (class notes).

        Parameters
        ----------
        n : int

        Returns
        -------
        (ndarray, ndarray), each shape (R,)
            ``(-inf, inf)`` without :attr:`correction_limit`.
        """
        if self.correction_limit is None:
            inf = np.full(self.feedforward.shape[1], np.inf)
            return -inf, inf
        if self.fallback_input is None:
            return -self.correction_limit, self.correction_limit
        back = self.fallback_input[n] - self.feedforward[n]
        return (np.minimum(back, 0.0) - self.correction_limit,
                np.maximum(back, 0.0) + self.correction_limit)

    def check(self, state_noise: Optional[np.ndarray] = None,
              input_limits: InputLimits = None) -> None:
        """Refuse a law that must not run on a plant.

        Parameters
        ----------
        state_noise : ndarray, shape (M,), optional
            Measurement-noise standard deviation per state.
        input_limits : (low, high), optional
            The plant's input limits (the law's own if omitted).

        Raises
        ------
        ValueError
            If a gain, state or feedforward sample is not finite, or if the gains are
            implausibly large: with ``state_noise`` and limits known, a law whose response to a
            deviation of one noise standard deviation in every state (signs aligned, the worst
            case) already spans the whole input range only feeds measurement noise to the
            motors.
        """
        arrays = [("gains", self.gains), ("states", self.states), ("feedforward", self.feedforward)]
        if self.fallback_input is not None:
            arrays.append(("fallback input", self.fallback_input))
        for name, array in arrays:
            if not np.all(np.isfinite(array)):
                raise ValueError(f"feedback law refused: its {name} are not all finite")
        limits = input_limits if input_limits is not None else self.input_limits
        if state_noise is None or limits is None:
            return
        noise = np.asarray(state_noise, dtype=float)
        if noise.shape != (self.states.shape[1],):
            raise ValueError(f"state_noise must have shape ({self.states.shape[1]},), got {noise.shape}")
        span = np.asarray(limits[1], dtype=float) - np.asarray(limits[0], dtype=float)
        response = np.abs(self.gains) @ noise  # (N, R): worst-case torque of a 1-sigma error
        worst = np.max(response / span, axis=0)
        if np.any(worst >= 1.0):
            n = int(np.argmax(np.max(response / span, axis=1)))
            raise ValueError(
                f"feedback law refused: its gains are implausibly large (at sample {n} a "
                f"one-sigma measurement error demands {np.max(response[n]):.3g}, "
                f"{100 * float(np.max(worst)):.0f} % of the input range)")


def stationary_cost(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cost-to-go of the infinite-horizon LQR of ``(A, B, Q, R)``: the terminal weight of a
    finite horizon that goes on as the last sample does (module notes).

    Parameters
    ----------
    a : ndarray, shape (M, M)
    b : ndarray, shape (M, R)
    q : ndarray, shape (M, M)
        Symmetric positive semi-definite.
    r : ndarray, shape (R, R)
        Symmetric positive definite.

    Returns
    -------
    ndarray, shape (M, M)
        The stabilising solution of the discrete algebraic Riccati equation
        (``scipy.linalg.solve_discrete_are``), symmetrised; ``q`` itself where there is none
        (``(A, B)`` not stabilisable, or the solver fails).
    """
    q = np.asarray(q, dtype=float)
    try:
        with np.errstate(all="ignore"):
            p = solve_discrete_are(a, b, q, r)
            p = 0.5 * (p + p.T)
            gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
            closed = np.max(np.abs(np.linalg.eigvals(a - b @ gain)))
    except (ValueError, np.linalg.LinAlgError):
        return q
    # the solver can return a non-stabilising "solution" without raising (seen with B = 0)
    if not (np.all(np.isfinite(p)) and closed < 1.0):
        return q
    if np.min(np.linalg.eigvalsh(p)) < -1e-9 * max(1.0, float(np.max(np.abs(p)))):
        return q
    return p


def windowed_weights(a: np.ndarray, b: np.ndarray, output_matrix: np.ndarray,
                     horizon: int) -> Tuple[np.ndarray, np.ndarray]:
    """Autonomous weights of the lifted maps over consecutive windows of ``horizon`` samples.

    Each window ``[k, k + horizon)`` has its own lifted map (deviations start at zero at ``k``),
    whose block norms give ``w_bar`` and ``s_bar`` as in
    :func:`.norm_optimal.autonomous_weights`; the result takes the worst case over the windows
    (largest block norm), as the spectral norm itself takes the worst case over directions.
    ``horizon = N`` gives the ILC's own weights.

    Parameters
    ----------
    a : ndarray, shape (N, M, M)
    b : ndarray, shape (N, M, R)
    output_matrix : ndarray, shape (O, M)
    horizon : int
        Window length in samples, ``1 <= horizon``.

    Returns
    -------
    w_bar : ndarray, shape (O,)
    s_bar : ndarray, shape (R,)
    """
    num_samples, num_inputs = b.shape[0], b.shape[2]
    num_outputs = output_matrix.shape[0]
    horizon = int(min(max(horizon, 1), num_samples))
    w_bar, s_bar = np.full(num_outputs, np.inf), np.zeros(num_inputs)
    for start in range(0, num_samples - horizon + 1, horizon):
        window = slice(start, start + horizon)
        w_k, s_k = autonomous_weights_or_ones(lifted_jacobian(a[window], b[window], output_matrix),
                                              num_outputs, num_inputs, every_output=True)
        w_bar, s_bar = np.minimum(w_bar, w_k), np.maximum(s_bar, s_k)
    return w_bar, s_bar


def margin_ratio(b: np.ndarray, cost_to_go: np.ndarray, r: np.ndarray) -> float:
    """``max_n || R^-1/2 B_n^T P_{n+1} B_n R^-1/2 ||``: below 1 the LQR keeps its margins.

    The discrete-time return-difference identity
    ``(I + L)^H (R + B^T P B) (I + L) = R + (..)^H Q (..) >= R`` (``L`` the loop gain broken at
    the input) gives ``sigma_min(I + L) >= (1 + ||R^-1/2 B^T P B R^-1/2||)^-1/2``; a ratio of at
    most 1 guarantees ``|1 + L| >= 1/sqrt(2)``, i.e. every input channel tolerates a gain error
    in ``[0.59, 3.4]`` and a phase error of 41 degrees. Cheap control (ratio >> 1) approaches
    dead-beat and loses every margin.
    """
    r_inv_sqrt = np.diag(1.0 / np.sqrt(np.diag(r)))
    btpb = np.einsum("nmr,nmk,nks->nrs", b, cost_to_go[1:], b)
    return float(np.max(np.linalg.norm(r_inv_sqrt @ btpb @ r_inv_sqrt, ord=2, axis=(1, 2))))


def design_feedback(model: SteppableModel, states: np.ndarray, feedforward: np.ndarray,
                    output_matrix: np.ndarray, input_limits: InputLimits = None,
                    horizon: Optional[int] = None, weight_ratio: float = 1.0,
                    correction_limit: Optional[np.ndarray] = None) -> FeedbackLaw:
    """The LTV-LQR law around a predicted trial, with the autonomous weights (module notes).

    Parameters
    ----------
    model : SteppableModel
        The model the feedforward was computed with.
    states : ndarray, shape (N+1, M)
        The model's predicted states under ``feedforward`` (``states[0]`` the measured start).
    feedforward : ndarray, shape (N, R)
    output_matrix : ndarray, shape (O, M)
    input_limits : (low, high), optional
    horizon : int, optional
        Window (samples) of the lifted maps whose block norms give the weights
        (:func:`windowed_weights`); ``N`` gives the ILC's own weights. If omitted, the shortest
        of ``1, 2, 4, ..`` (then ``N``) whose design keeps the LQR's margins
        (:func:`margin_ratio` at most 1; module notes).
    weight_ratio : float
        Multiplies ``Q`` against ``R``; 1 is the autonomous design.
    correction_limit : ndarray, shape (R,), optional
        :attr:`FeedbackLaw.correction_limit`.

    Returns
    -------
    FeedbackLaw

    Raises
    ------
    ValueError
        If the model's linearisation along the prediction is not finite.
    """
    states, feedforward = np.asarray(states, dtype=float), np.asarray(feedforward, dtype=float)
    output_matrix = np.asarray(output_matrix, dtype=float)
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(feedforward))):
        raise ValueError("the predicted trajectory or the feedforward is not finite")
    _, a, b = model.step(states[:-1], feedforward)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("the model's linearisation along the predicted trial is not finite")
    num_samples = feedforward.shape[0]
    if horizon is None:
        candidates = [h for h in 2 ** np.arange(int(np.log2(num_samples)) + 1)] + [num_samples]
    else:
        candidates = [int(horizon)]
    for h in candidates:
        w_bar, s_bar = windowed_weights(a, b, output_matrix, h)
        q = weight_ratio * output_matrix.T @ np.diag(w_bar) @ output_matrix
        r = np.diag(s_bar)
        gains, cost = riccati_gains(a, b, q, r, terminal=stationary_cost(a[-1], b[-1], q, r))
        margin = margin_ratio(b, cost, r)
        if margin <= 1.0:
            break
    radius, transient = closed_loop_report(a, b, gains)
    return FeedbackLaw(gains, states, feedforward, input_limits, radius, transient, (w_bar, s_bar),
                       int(h), margin, correction_limit)

