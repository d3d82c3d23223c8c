"""Predictive mode: the next input minimises the GP model's predicted error, in a trust region
that the measured trials adapt.

Why. A single norm-optimal step from one linearisation (paper and trust-region modes) is only
as good as the linearisation, and on a robot with Coulomb friction the plant linearised along
a trial that barely moves looks like a heavy damper: even the *true* Jacobian predicts a 10-20 %
error reduction per step on the simulated SCARA where the exact inverse-dynamics input is a
few newton-metres away (docs/BENCHMARKS.md). This mode therefore solves the nonlinear problem
the GP model poses, not its linearisation::

    min_delta  || W^1/2 (r - y_pred(delta)) ||^2   s.t.  ||delta||_q <= radius,  limits

``y_pred`` is the anchored GP roll-out (:func:`.rollout.anchored_rollout`: the measured trial
plus the model's predicted *change*, exact at ``delta = 0``), the model a GP with a stable
linear mean (:class:`.GPDynamicsModel` with ``linear_mean=True``) so that it extrapolates, and
the solver a projected Levenberg-Marquardt iteration whose every sub-step is the norm-optimal
step (:func:`.norm_optimal.norm_optimal_deltas`) of the model linearised at the current
iterate, with the paper's autonomous weights ``W, S``.

Trust region over trials. ``||delta||_q`` measures the step in units of the last probe's RMS
amplitude per input, so the first radius (the probe's own size) means "at most double what
was tried". After each trial the ratio of measured to predicted reduction,
``rho = (J_anchor - J_new) / (J_anchor - J_pred)``, updates the radius with the textbook rule
(Nocedal & Wright, Algorithm 4.1: a quarter below ``1/4``, ``x2`` above
``3/4`` when the step used the radius); a trial that made the error worse is not built upon:
the next step starts again from the best trial so far (the *anchor*), and the model leaves out
the data of a failed long step (see :func:`model_trials`).
None of these constants depends on the plant.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .dynamics_model import GPDynamicsModel
from .norm_optimal import autonomous_weights_or_ones, norm_optimal_deltas
from .lifted_operator import finite_part, lifted_operator
from .rollout import SteppableModel, anchored_rollout, measured_linear_operator
from .step_rule import HISTORY_LENGTH, LearningProblem, Proposal, StepRule, Trial, UpdateReport

#: Levenberg-Marquardt iterations on the model per trial, for trials that run open loop.
SOLVER_ITERATIONS = 12
#: ... and for trials under a feedback law that regulates to the predicted states. The model's
#: lifted map is badly conditioned (a mechanical plant's gain falls steeply with frequency),
#: so its weak directions converge slowly at the damping the iteration settles at: after 12
#: iterations the predicted cost was up to 9 times what 60 reach (simulated SCARA, family
#: tuning members; on the stiction test plant 60 still stop up to 8 times above what 300
#: reach). With the law the trial follows the prediction, and 60 learned better than 12 on
#: the family's tuning members, then on 40 held-out ones; open loop the longer solve steps
#: further into where the model is wrong, and on the tuning members it was no better
#: (docs/BENCHMARKS.md, "The inner solve").
FEEDBACK_SOLVER_ITERATIONS = 60
#: First damping of the inner iteration, and its range (x10 on failure, /10 on success).
FIRST_DAMPING = 1e-3
DAMPING_RANGE = (1e-9, 1e9)
#: Trust-region ratio thresholds and factors (Nocedal & Wright, Algorithm 4.1).
SHRINK_BELOW, GROW_ABOVE = 0.25, 0.75
SHRINK_FACTOR, GROW_FACTOR = 0.25, 2.0
#: A step counts as "at the radius" above this share of it.
AT_RADIUS = 0.9


@dataclass(frozen=True)
class TrustState:
    """What the predictive mode carries from one trial to the next.

    Attributes
    ----------
    anchor : int
        Index (0-based, over all observed trials) of the best trial so far.
    anchor_input : ndarray, shape (N, R)
    anchor_states : ndarray, shape (N+1, M)
    input_scale : ndarray, shape (R,)
        RMS per input of the last probe: the unit of :func:`step_norm`.
    radius : float
        Current trust radius in that unit.
    output_weights : ndarray, shape (O,) or None
        ``w_bar`` of the last step (its costs are compared in it).
    predicted_cost : float or None
        Model's cost of the last proposed step.
    step_length : float
        ``||delta||_q`` of the last proposed step.
    """

    anchor: int
    anchor_input: np.ndarray
    anchor_states: np.ndarray
    input_scale: np.ndarray
    radius: float
    output_weights: Optional[np.ndarray] = None
    predicted_cost: Optional[float] = None
    step_length: float = 0.0


def step_norm(delta: np.ndarray, input_scale: np.ndarray) -> float:
    """``||delta||_q = sqrt(sum_n sum_r (delta_nr / q_r)^2)``."""
    return float(np.sqrt(np.sum((delta / input_scale) ** 2)))


def weighted_cost(reference: np.ndarray, output: np.ndarray, w_bar: np.ndarray) -> float:
    """``sum_n sum_o w_bar_o (r - y)_no^2``."""
    return float(np.sum((reference - output) ** 2 * w_bar))


def initial_state(trial_index: int, u: np.ndarray, x: np.ndarray) -> TrustState:
    """Trust state after the last probe (trial ``trial_index``, input ``u``, states ``x``).

    Raises
    ------
    ValueError
        If an input of the probe is identically zero (no unit to measure steps in).
    """
    scale = np.sqrt(np.mean(u**2, axis=0))
    if not np.all(scale > 0.0):
        raise ValueError("every input must be excited by the last probe")
    return TrustState(trial_index, u.copy(), x.copy(), scale, step_norm(u, scale))


def after_trial(
    state: TrustState, trial_index: int, u: np.ndarray, x: np.ndarray,
    reference: np.ndarray, output_matrix: np.ndarray,
) -> Tuple[TrustState, float]:
    """Judge the trial that applied the last proposal: new radius, and the anchor moves to it
    if it is better than the anchor.

    Returns
    -------
    state : TrustState
    rho : float
        Measured over predicted reduction (``nan`` if no prediction was made).
    """
    if state.predicted_cost is None or state.output_weights is None:
        return state, float("nan")
    w_bar = state.output_weights
    anchor_cost = weighted_cost(reference, state.anchor_states[1:] @ output_matrix.T, w_bar)
    new_cost = weighted_cost(reference, x[1:] @ output_matrix.T, w_bar)
    predicted_reduction = anchor_cost - state.predicted_cost
    rho = (anchor_cost - new_cost) / predicted_reduction if predicted_reduction > 0.0 else float("-inf")
    radius = state.radius
    if rho < SHRINK_BELOW:
        radius = SHRINK_FACTOR * radius
    elif rho > GROW_ABOVE and state.step_length >= AT_RADIUS * radius:
        radius = GROW_FACTOR * radius
    state = replace(state, radius=radius, predicted_cost=None)
    if new_cost < anchor_cost:
        state = replace(state, anchor=trial_index, anchor_input=u.copy(), anchor_states=x.copy())
    return state, float(rho)


def model_trials(improving: Sequence[Trial], others: Sequence[Trial], state: TrustState,
                 history: int) -> List[Trial]:
    """The trials the model learns from.

    The latest ``history`` among the trials that improved on their anchor (the probes count as
    such) and the other trials whose input lies within the (new) trust radius of the anchor's;
    while there are fewer, the latest remaining others fill up. A trial that failed by going
    too far lies outside the shrunken radius: its data come from where the model was wrong
    (on a robot often another regime, e.g. an end stop) and where the next, shorter step will
    not go. A failed short step lies inside and is kept: the model must learn what it got wrong
    right next to the anchor, or it would propose the same step again.

    Parameters
    ----------
    improving, others : sequence of Trial
        Both oldest first.
    state : TrustState
        Anchor and radius after the last trial.
    history : int
        ``H``.

    Returns
    -------
    list of Trial
        Oldest first.
    """
    inside = [t for t in others
              if step_norm(t.u - state.anchor_input, state.input_scale) <= state.radius]
    chosen = sorted([*improving, *inside], key=lambda t: t.index)[-history:]
    if len(chosen) < history:
        rest = [t for t in others if all(t.index != c.index for c in chosen)]
        chosen = sorted(chosen + rest[-(history - len(chosen)):], key=lambda t: t.index)
    return chosen


def predictive_delta(
    model: SteppableModel,
    state: TrustState,
    reference: np.ndarray,
    output_matrix: np.ndarray,
    w_bar: np.ndarray,
    s_bar: np.ndarray,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]],
    iterations: int = SOLVER_ITERATIONS,
) -> Tuple[np.ndarray, float, float, np.ndarray]:
    """Step from the anchor that minimises the model's predicted cost within the radius.

    Parameters
    ----------
    model : SteppableModel
    state : TrustState
    reference : ndarray, shape (N, O)
    output_matrix : ndarray, shape (O, M)
    w_bar, s_bar : ndarray
        Autonomous weights (the solver's metric; the radius is in :func:`step_norm`).
    input_limits : (low, high) or None
        Every iterate is projected into them, and the model judges the projected input.
    iterations : int
        Levenberg-Marquardt iterations (:data:`SOLVER_ITERATIONS`,
        :data:`FEEDBACK_SOLVER_ITERATIONS`).

    Returns
    -------
    delta : ndarray, shape (N, R)
        ``u_next - u_anchor`` (within the limits and the radius).
    predicted_cost : float
        Model's weighted cost at ``u_anchor + delta``.
    damping : float
        Final inner damping (large when the model found little to improve).
    predicted_output : ndarray, shape (N, O)
        The model's prediction of the next trial's output.
    """
    u, x = state.anchor_input, state.anchor_states

    def predict(delta: np.ndarray):
        with np.errstate(all="ignore"):  # a diverging candidate shows up as inf/nan
            states, a, b = anchored_rollout(model, x, u, delta[None])
        return states[0, 1:] @ output_matrix.T, a[0], b[0]

    def admissible(delta: np.ndarray) -> np.ndarray:
        length = step_norm(delta, state.input_scale)
        if length > state.radius:
            delta = delta * (state.radius / length)
        if input_limits is not None:
            delta = np.clip(u + delta, input_limits[0], input_limits[1]) - u
        return delta

    delta = np.zeros_like(u)
    output, a, b = predict(delta)
    cost = weighted_cost(reference, output, w_bar)
    damping = FIRST_DAMPING
    accepted = False
    for _ in range(iterations):
        p = finite_part(lifted_operator(a, b, output_matrix))  # the roll-out judges the rest
        with np.errstate(all="ignore"):
            step = norm_optimal_deltas(p, reference - output, w_bar, s_bar, [damping])[0]
        if not np.all(np.isfinite(step)):
            damping = min(damping * 10.0, DAMPING_RANGE[1])
            continue
        candidate = admissible(delta + step)
        candidate_output, candidate_a, candidate_b = predict(candidate)
        candidate_cost = weighted_cost(reference, candidate_output, w_bar)
        if np.isfinite(candidate_cost) and candidate_cost < cost:
            delta, output, a, b, cost = candidate, candidate_output, candidate_a, candidate_b, candidate_cost
            damping = max(damping / 10.0, DAMPING_RANGE[0])
            accepted = True
        else:
            damping = min(damping * 10.0, DAMPING_RANGE[1])
    if not accepted:
        # the model sees no better input (a degenerate fit); repeating the anchor would teach
        # it nothing, so take the first norm-optimal step, shortened to a quarter radius
        p = finite_part(lifted_operator(*predict(delta)[1:], output_matrix))
        with np.errstate(all="ignore"):
            step = norm_optimal_deltas(p, reference - output, w_bar, s_bar, [FIRST_DAMPING])[0]
        length = step_norm(step, state.input_scale) if np.all(np.isfinite(step)) else 0.0
        if length > 0.0:
            delta = admissible(step * min(1.0, SHRINK_FACTOR * state.radius / length))
            output = output + (p @ delta.reshape(-1)).reshape(output.shape)
            cost = weighted_cost(reference, output, w_bar)
    return delta, cost, damping, output


@dataclass
class PredictiveReport(UpdateReport):
    """:class:`.UpdateReport` of the predictive rule.

    Attributes
    ----------
    trust_radius : float
        The radius the step was limited to (unit: the last probe's RMS per input).
    ratio : float
        Measured over predicted improvement of the trial just judged (``nan`` after probing).
    anchor : int
        0-based index of the trial the step starts from (the best so far).
    linear_only : bool
        True if the step was computed with the model's linear part alone (the GP model's step
        would not have shown above the measurement noise).
    """

    trust_radius: float = 0.0
    ratio: float = float("nan")
    anchor: int = 0
    linear_only: bool = False


class PredictiveRule(StepRule):
    """The next input minimises the model's predicted error within a trust region over trials
    (see the module notes)."""

    name = "predictive"
    linear_mean = True

    def __init__(self) -> None:
        self.state: Optional[TrustState] = None
        # trials that improved on their anchor (the probes included) and the others
        self.improving: List[Trial] = []
        self.others: List[Trial] = []
        self.ratio = float("nan")

    def start(self, problem: LearningProblem, trials: Sequence[Trial]) -> None:
        last = trials[-1]
        self.state = initial_state(last.index, last.u, last.x)
        self.improving = list(trials[-HISTORY_LENGTH:])
        self.others = []
        self.ratio = float("nan")

    def judge(self, problem: LearningProblem, trial: Trial) -> None:
        self.state, self.ratio = after_trial(self.state, trial.index, trial.u, trial.x,
                                             problem.reference, problem.output_matrix)
        if self.state.anchor == trial.index:
            self.improving = (self.improving + [trial])[-HISTORY_LENGTH:]
        else:
            self.others = (self.others + [trial])[-HISTORY_LENGTH:]

    def training_trials(self, problem: LearningProblem, trials: Sequence[Trial]) -> List[Trial]:
        return model_trials(self.improving, self.others, self.state, HISTORY_LENGTH)

    def feedback_bound(self, problem: LearningProblem) -> Optional[np.ndarray]:
        # the trust radius shared equally by every sample and input: a correction within it
        # keeps ||delta_fb||_q <= radius, so a shrinking radius (failed steps) also reins in
        # a feedback that regulates to a wrong prediction; the learner raises it to the
        # deviation its best trial with a law measured (.correction_bound)
        if self.state is None:
            return None
        size = self.state.anchor_input.size
        return self.state.input_scale * self.state.radius / np.sqrt(size)

    def feedback_fallback(self, problem: LearningProblem) -> Optional[np.ndarray]:
        # the anchor: the input the step starts from, the best the arm has shown
        return None if self.state is None else self.state.anchor_input

    def propose(self, problem: LearningProblem, model: GPDynamicsModel,
                trials: Sequence[Trial]) -> Proposal:
        state = self.state
        num_outputs, num_inputs = problem.output_matrix.shape[0], state.anchor_input.shape[1]
        seconds: Dict[str, float] = {}
        # The stable linear part judges whether a step is measurable: its effect on the output
        # must exceed the measurement noise somewhere. The GP model can be degenerate along the
        # anchor (seen on 6 s trials: the residual GPs' roll-out grows by 1e8-1e140 over 600
        # samples), and then every real step looks ruinous to it and it returns none or one of
        # norm 1e-11-1e-4: the trial would repeat the anchor and teach the model nothing. The
        # linear part alone then still gives a direction.
        linear = model.linear_only()
        start = time.perf_counter()
        p_model, p_linear = (measured_linear_operator(m, state.anchor_states, state.anchor_input,
                                                      problem.output_matrix) for m in (model, linear))
        seconds["rollout"] = time.perf_counter() - start
        noise = (np.zeros(num_outputs) if problem.noise_std is None
                 else np.asarray(problem.noise_std, dtype=float))
        for attempt, p in ((model, p_model), (linear, p_linear)):
            start = time.perf_counter()
            w_bar, s_bar = autonomous_weights_or_ones(finite_part(p), num_outputs, num_inputs,
                                                      every_output=True)
            seconds["weights"] = seconds.get("weights", 0.0) + time.perf_counter() - start
            start = time.perf_counter()
            delta, predicted_cost, damping, predicted_next = predictive_delta(
                attempt, state, problem.reference, problem.output_matrix, w_bar, s_bar,
                problem.input_limits,
                FEEDBACK_SOLVER_ITERATIONS if problem.feedback else SOLVER_ITERATIONS)
            seconds["step"] = seconds.get("step", 0.0) + time.perf_counter() - start
            change = (p_linear @ delta.reshape(-1)).reshape(-1, num_outputs)
            if np.any(np.sqrt(np.mean(change**2, axis=0)) > noise):
                break
        # the solver's iterates are projected into the limits; this guards rounding
        u_next = problem.clip(state.anchor_input + delta)
        self.state = replace(state, output_weights=w_bar, predicted_cost=predicted_cost,
                             step_length=step_norm(delta, state.input_scale))
        report = PredictiveReport(damping, problem.at_limits(u_next), seconds,
                                  problem.output_of(state.anchor_states), predicted_next,
                                  trust_radius=state.radius, ratio=self.ratio,
                                  anchor=state.anchor, linear_only=attempt is linear)
        # the states the step's own prediction passes through (a feedback law regulates to them)
        with np.errstate(all="ignore"):
            predicted_states = anchored_rollout(attempt, state.anchor_states, state.anchor_input,
                                                (u_next - state.anchor_input)[None])[0][0]
        return Proposal(u_next, report, None if attempt is model else attempt, predicted_states)
