"""AI-MOLE: autonomous iterative motion learning for MIMO plants.

Trial ``j``: apply ``u_j`` (``N x R``), measure ``x_j`` (``(N+1) x M``), ``y_j(n) = C x_j(n+1)``,
``e_j = r - y_j``, ``eps_j = ||e_j|| / ||e_1||``. While probing (see :mod:`.excitation`) the next
input is the next probe; afterwards every trial the learner fits one GP per state on the trials
its *step rule* picks (:class:`.GPDynamicsModel`) and the rule proposes the next input
(:mod:`.step_rule`). The rules, selectable by name as ``mode``:

* ``"predictive"`` (default, :class:`.PredictiveRule`): GPs with a stable linear mean; the next
  input minimises the model's predicted error by iterated norm-optimal steps on the model, from
  the best trial so far, within a trust region that each trial's measured-to-predicted
  improvement adapts;
* ``"trust_region"`` (:class:`.TrustRegionRule`): one norm-optimal step
  ``u_{j+1} = u_j + (P^T W P + lambda S)^-1 P^T W e_j`` with ``P`` the GP linearised at the
  measured states and ``lambda`` minimising the GP's expected next-trial error among the steps
  that stay where the GPs have data;
* ``"paper"`` (:class:`.PaperRule`): the literal method, ``lambda = 1`` and ``P`` the Jacobian
  of the open-loop GP roll-out, on the last ``H = 3`` trials.

A caller may pass a :class:`.StepRule` of their own instead of a name. A controller faster than
100 Hz gets each learned input held over several of its samples (:mod:`.sample_hold`): the
learner works at 10 ms whatever the controller's rate.
The learner always learns from what was applied (``u_applied``), which may differ from its
proposal. Everything is deterministic given ``seed`` and the observations.

With ``feedback=True`` every learning trial also gets a time-varying LQR law designed from the
model along the trial the rule predicts (:mod:`.feedback`): the plant applies
``u_ff(n) - K_n (x(n) - x_pred(n))`` and the learner learns from the applied torques. The
correction is bounded by the larger of the rule's trust-region bound and the deviations the
best trial so far measured, if it ran a law (:mod:`.correction_bound`). A plant
that changes the proposed input in ways the learner does not know (a feedback loop of its
own) is refused: the rules take their steps from applied inputs, so such a plant would be
given the same input trial after trial (see :meth:`AIMOLE.observe`). :func:`learn` uses
feedback by default whenever the plant can apply a law and tells what it applied
(:func:`can_apply_feedback`): on the simulated SCARA and held-out members of a randomised
plant family that learner ended better than feedforward alone on 49 of 50 paired runs, its
median eps on trial 15 30-85 times lower (docs/BENCHMARKS.md, "The default of `learn`").
"""

from __future__ import annotations

import copy
import inspect
import time
from dataclasses import dataclass, field, replace
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Type, Union

import numpy as np

from .correction_bound import (best_trial_bound, correction_bound, demanded_correction,
                               recorded_bounds)
from .dynamics_model import GPDynamicsModel
from .excitation import ExcitationSearch, noise_std_estimate
from .feedback import FeedbackLaw, design_feedback
from .metrics import error_norm, normalized_error
from .paper_rule import PaperRule
from .predictive_step import PredictiveRule
from .rollout import anchored_rollout
from .sample_hold import SampleHold, hold_for
from .step_rule import LearningProblem, Proposal, StepRule, Trial, UpdateReport
from .trust_region import TrustRegionRule
from .validation import (as_finite_array, check_shape, validate_input_limits, validate_mode,
                         validate_output_matrix, validate_reference, validate_sample_time)

#: The step rules by name; the first is the default (measured best on the simulated SCARA:
#: docs/BENCHMARKS.md).
RULES: Dict[str, Type[StepRule]] = {rule.name: rule for rule in
                                    (PredictiveRule, TrustRegionRule, PaperRule)}
#: Names accepted as ``mode``.
MODES = tuple(RULES)
#: At most this many training points for the hyperparameters, and centres of the predictor.
MAX_HYPER_POINTS = 200
MAX_CENTRES = 300


@dataclass
class LearningResult:
    """Per-trial record of a learning run (one entry per trial, probes included).

    Attributes
    ----------
    normalized_errors : list of float
        ``eps_j = ||r - y_j|| / ||r - y_1||``.
    inputs : list of ndarray, shape (N, R)
        The inputs the plant applied (the feedforward plus any feedback).
    outputs : list of ndarray, shape (N, O)
    states : list of ndarray, shape (N+1, M)
    phases : list of str
        ``"probing"`` or ``"learning"``: the phase in which each trial's input was proposed.
    mode : str
        The name of the step rule.
    feedforward : list of ndarray, shape (N, R)
        The learner's proposal per trial (equal to ``inputs`` without feedback).
    feedback : list of FeedbackLaw or None
        The feedback law of each trial (``None``: feedforward only).
    with_feedback : bool
        Whether the learner designed feedback laws (``feedback`` of :func:`learn`, resolved).
    """

    normalized_errors: List[float] = field(default_factory=list)
    inputs: List[np.ndarray] = field(default_factory=list)
    outputs: List[np.ndarray] = field(default_factory=list)
    states: List[np.ndarray] = field(default_factory=list)
    phases: List[str] = field(default_factory=list)
    mode: str = MODES[0]
    feedforward: List[np.ndarray] = field(default_factory=list)
    feedback: List[Optional[FeedbackLaw]] = field(default_factory=list)
    with_feedback: bool = False


def resolve_rule(mode: Union[None, str, StepRule]) -> StepRule:
    """The step rule ``mode`` names: ``None`` the default, a name from :data:`MODES`, or a
    :class:`.StepRule` instance (a copy of it is returned, so the caller's stays untouched).

    Parameters
    ----------
    mode : None, str or StepRule

    Returns
    -------
    StepRule

    Raises
    ------
    ValueError
        For an unknown name or an object that is not a step rule.
    """
    if isinstance(mode, StepRule):
        return copy.deepcopy(mode)
    if mode is not None and not isinstance(mode, str):
        raise ValueError(f"mode must be a rule name {MODES}, a StepRule or None, got {mode!r}")
    return RULES[validate_mode(mode, MODES, MODES[0])]()


def fit_model(rule: StepRule, trials: Sequence[Trial], num_states: int, num_inputs: int,
              seed: int, warm_starts: Optional[List[np.ndarray]] = None,
              probes: Sequence[Trial] = ()) -> GPDynamicsModel:
    """The GP dynamics model ``rule`` asks for, fitted on ``trials``.

    Parameters
    ----------
    rule : StepRule
    trials : sequence of Trial
    num_states, num_inputs : int
        ``M`` and ``R``.
    seed : int
        Seeds the hyperparameter restarts.
    warm_starts : list of ndarray, optional
        Previous GP optimum per state.
    probes : sequence of Trial, optional
        The probing trials; those not in ``trials`` also feed the model's linear part
        (:mod:`.dynamics_model` notes "Identification data").

    Returns
    -------
    GPDynamicsModel
    """
    model = GPDynamicsModel(num_states, num_inputs, max_hyper_points=MAX_HYPER_POINTS,
                            max_centres=MAX_CENTRES, seed=seed, linear_mean=rule.linear_mean)
    chosen = {t.index for t in trials}
    extra = [(t.u, t.x) for t in probes if t.index not in chosen]
    return model.fit([(t.u, t.x) for t in trials], warm_starts, linear_trials=extra)


def fit_and_propose(rule: StepRule, problem: LearningProblem, trials: Sequence[Trial],
                    warm_starts: Optional[List[np.ndarray]] = None, num_probes: int = 0
                    ) -> Tuple[Proposal, GPDynamicsModel]:
    """Fit the model ``rule`` asks for on the trials it picks, and let it propose.

    Parameters
    ----------
    rule : StepRule
        Started (probing has ended).
    problem : LearningProblem
    trials : sequence of Trial
        Every observed trial, oldest first.
    warm_starts : list of ndarray, optional
        Previous GP optimum per state.
    num_probes : int, optional
        How many of the first ``trials`` were probes; they feed the model's linear part
        (:mod:`.dynamics_model` notes "Identification data"). 0: none do.

    Returns
    -------
    proposal : Proposal
        Its report's ``seconds`` include the fit (``fit``).
    model : GPDynamicsModel
        The fitted model.
    """
    start = time.perf_counter()
    model = fit_model(rule, rule.training_trials(problem, trials), problem.output_matrix.shape[1],
                      trials[-1].u.shape[1], problem.seed, warm_starts, trials[:num_probes])
    fit_seconds = time.perf_counter() - start
    proposal = rule.propose(problem, model, trials)
    proposal.report.seconds = {"fit": fit_seconds, **proposal.report.seconds}
    return proposal, model


def learning_update(
    trials: List[Tuple[np.ndarray, np.ndarray]],
    reference: np.ndarray,
    output_matrix: np.ndarray,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]],
    mode: Union[None, str, StepRule],
    seed: int,
    warm_starts: Optional[List[np.ndarray]] = None,
    noise_std: Optional[np.ndarray] = None,
) -> Tuple[np.ndarray, GPDynamicsModel, UpdateReport]:
    """One update from recorded trials, as if probing had just ended with the last one.

    Parameters
    ----------
    trials : list of (u, x)
        Applied inputs ``(N, R)`` and measured states ``(N+1, M)``, oldest first.
    reference : ndarray, shape (N, O)
    output_matrix : ndarray, shape (O, M)
    input_limits : (low, high) or None
    mode : str, StepRule or None
        As for :class:`AIMOLE`.
    seed : int
        Seed of the hyperparameter restarts.
    warm_starts : list of ndarray, optional
        Previous GP optimum per state.
    noise_std : ndarray, shape (O,), optional
        Measurement noise per output.

    Returns
    -------
    u_next : ndarray, shape (N, R)
    model : GPDynamicsModel
        The model the step was computed with.
    report : UpdateReport
    """
    rule = resolve_rule(mode)
    problem = LearningProblem(np.asarray(reference, dtype=float), np.asarray(output_matrix, dtype=float),
                              input_limits, noise_std, seed)
    history = [Trial(k, np.asarray(u, dtype=float), np.asarray(x, dtype=float))
               for k, (u, x) in enumerate(trials)]
    rule.start(problem, history)
    proposal, model = fit_and_propose(rule, problem, history, warm_starts)
    return proposal.input, proposal.model or model, proposal.report


class AIMOLE:
    """Autonomous iterative motion learner (model-free for the user, no tuning parameters).

    Parameters
    ----------
    reference : ndarray, shape (N, O)
        Output trajectory to track, ``N >= 2``.
    output_matrix : ndarray, shape (O, M)
        ``C`` in ``y(n) = C x(n+1)``; fixes the state dimension ``M``.
    sample_time : float
        Seconds per sample of the plant's controller.
    input_limits : (low, high), optional
        Arrays of shape ``(R,)``; every proposed input respects them. They also fix ``R``.
    mode : None, str or StepRule
        The step rule: ``None`` the default (``"predictive"``, measured best,
        docs/BENCHMARKS.md), a name from :data:`MODES` (``"trust_region"``: one damped step,
        slow but very cautious; ``"paper"``: the literal method with ``lambda = 1``), or a
        :class:`.StepRule` instance of the caller's own (the learner works on a copy).
    seed : int
        Seeds the probe noise and the GP hyperparameter restarts.
    num_inputs : int, optional
        ``R`` when no limits are given; defaults to ``R = O`` (one input per output, as for
        fully actuated robots). Must agree with ``input_limits`` if both are given.
    feedback : bool
        Design a time-varying LQR feedback law for every learning trial (:mod:`.feedback`,
        :attr:`feedback_law`); probes stay feedforward only (there is no model yet), and the
        model's linear part is fitted on them too (:mod:`.dynamics_model` notes
        "Identification data").
    hold : int, optional
        Controller samples over which each learned input is held (:mod:`.sample_hold`):
        ``None`` (default) holds for :data:`.sample_hold.LEARNING_SAMPLE_TIME` (10 samples
        at 1 kHz, 1 at 100 Hz and slower); 1 learns at the controller's rate.

    Attributes
    ----------
    mode : str
        Name of the step rule.
    rule : StepRule
        The step rule, with the state it carries between trials.
    phase : str
        ``"probing"`` during the excitation search, then ``"learning"``.
    num_trials : int
        Observed trials.
    normalized_errors : list of float
        ``eps_j`` per observed trial.
    last_update_seconds : float
        Wall time of the last model fit and update (0 while probing).
    last_report : UpdateReport or None
        Details of the last learning update.
    feedback_law : FeedbackLaw or None
        The law to apply around :meth:`next_input` on the next trial (``None``: feedforward only).
    feedback_refusal : str or None
        Why the last update sends no law although ``feedback=True`` (``None`` if it sends one or
        while probing).
    state_noise : ndarray, shape (M,), or None
        Measurement noise per state, estimated from the probes like :attr:`noise_std`.
    hold : int
        Controller samples per learned input.
    """

    def __init__(
        self,
        reference: np.ndarray,
        output_matrix: np.ndarray,
        sample_time: float,
        input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None,
        mode: Union[None, str, StepRule] = None,
        seed: int = 0,
        num_inputs: Optional[int] = None,
        feedback: bool = False,
        hold: Optional[int] = None,
    ) -> None:
        self.reference = validate_reference(reference)
        num_samples, num_outputs = self.reference.shape
        self.output_matrix = validate_output_matrix(output_matrix, num_outputs)
        self.sample_time = validate_sample_time(sample_time)
        if num_inputs is not None and (int(num_inputs) != num_inputs or num_inputs < 1):
            raise ValueError(f"num_inputs must be a positive integer, got {num_inputs!r}")
        self.input_limits = validate_input_limits(input_limits, num_inputs)
        if self.input_limits is not None:
            self.num_inputs = int(self.input_limits[0].shape[0])
        else:
            self.num_inputs = int(num_inputs) if num_inputs is not None else num_outputs
        self.rule = resolve_rule(mode)
        self.mode = self.rule.describe()
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.num_samples, self.num_outputs = num_samples, num_outputs
        self.num_states = self.output_matrix.shape[1]
        if hold is None:
            hold = hold_for(self.sample_time, num_samples)
        elif isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) \
                or not 1 <= hold <= num_samples // 2:
            raise ValueError(f"hold must be an integer in [1, {num_samples // 2}] (two learned "
                             f"samples at least), got {hold!r}")
        self.hold = int(hold)
        # everything below the learner's interface works at its own rate (.sample_hold)
        self._blocks = SampleHold(num_samples, self.hold)
        self._learning_sample_time = self.sample_time * self.hold
        self._excitation = ExcitationSearch(self._learning_reference(), self._learning_sample_time,
                                            self.num_inputs, self.input_limits, self.seed)
        self._trials: List[Trial] = []
        self._last_applied: Optional[np.ndarray] = None  # at the controller's rate
        self._first_error_norm: Optional[float] = None
        self._warm_starts: Optional[List[np.ndarray]] = None
        self._next_input = self._excitation.next_probe()
        self.phase = "probing"
        self.normalized_errors: List[float] = []
        self.last_update_seconds = 0.0
        self.last_report: Optional[UpdateReport] = None
        self.model: Optional[GPDynamicsModel] = None
        if not isinstance(feedback, (bool, np.bool_)):
            raise ValueError(f"feedback must be True or False, got {feedback!r}")
        self.feedback = bool(feedback)
        self.feedback_law: Optional[FeedbackLaw] = None
        self.feedback_refusal: Optional[str] = None
        self.state_noise: Optional[np.ndarray] = None
        # consecutive trials whose applied input was not the one the learner chose
        self._foreign_inputs = 0
        # per trial that ran a law: the bound its measured deviations call for (.correction_bound)
        self._measured_bounds: Dict[int, np.ndarray] = {}

    @property
    def num_trials(self) -> int:
        """Number of observed trials (probes included)."""
        return len(self.normalized_errors)

    @property
    def noise_std(self) -> Optional[np.ndarray]:
        """Measurement-noise standard deviation per output estimated during probing."""
        return self._excitation.noise_std

    def _learning_reference(self) -> np.ndarray:
        """The reference samples the learner's outputs track at its own rate."""
        return self._blocks.outputs(self.reference)

    def next_input(self) -> np.ndarray:
        """Input to apply on the next trial.

        Returns
        -------
        ndarray, shape (N, R)
            A copy; within ``input_limits`` if given; each learned value repeated over its
            block of :attr:`hold` samples.
        """
        return self._blocks.expand(self._next_input)

    def output_of(self, x_measured: np.ndarray) -> np.ndarray:
        """Outputs ``y(n) = C x(n+1)`` of a measured state trajectory, shape ``(N, O)``."""
        return np.asarray(x_measured)[1:] @ self.output_matrix.T

    def observe(self, u_applied: np.ndarray, x_measured: np.ndarray) -> None:
        """Record one trial and compute the next input.

        Parameters
        ----------
        u_applied : ndarray, shape (N, R)
            What was actually applied (may differ from :meth:`next_input`).
        x_measured : ndarray, shape (N+1, M)
            Measured states, ``x_measured[0]`` the start of the trial.

        Raises
        ------
        ValueError
            On wrong shapes or non-finite values; the learner is then unchanged. Also when the
            applied input differed from the learner's choice (its proposal, or the proposal
            with :attr:`feedback_law` applied to ``x_measured``) at least as much as from the
            previous trial's input, on this and the previous trial: the rules step from the
            applied input, so a
            plant that keeps altering it (an unknown feedback loop, clipping to limits the
            learner was not given) would be sent the same input again and again. Once is
            accepted (a user may try an input of their own).
        """
        u = as_finite_array(u_applied, "u_applied", 2)
        check_shape(u, (self.num_samples, self.num_inputs), "u_applied")
        x = as_finite_array(x_measured, "x_measured", 2)
        check_shape(x, (self.num_samples + 1, self.num_states), "x_measured")
        foreign = self._foreign_count(u, x)
        norm = error_norm(self.reference, self.output_of(x))
        first = norm if self._first_error_norm is None else self._first_error_norm
        eps = normalized_error(norm, first)
        applied = u
        # the trial as the learner sees it at its own rate (.sample_hold)
        u, x = self._blocks.block_means(u), self._blocks.states(x)
        outputs = self.output_of(x)
        trial = Trial(self.num_trials, u, x)
        trials = self._trials + [trial]

        # compute everything on copies first, then commit: a failure leaves the learner as it was
        excitation, phase, rule = self._excitation, self.phase, copy.deepcopy(self.rule)
        problem = LearningProblem(self._learning_reference(), self.output_matrix, self.input_limits,
                                  self.noise_std, self.seed, self.feedback)
        report, model, warm, seconds = self.last_report, self.model, self._warm_starts, 0.0
        state_noise, law, refusal = self.state_noise, None, None
        measured_bounds = self._measured_bounds
        if self.feedback_law is not None:
            half_range = (None if self.input_limits is None
                          else 0.5 * (self.input_limits[1] - self.input_limits[0]))
            measured_bounds = recorded_bounds(
                measured_bounds, trial.index, demanded_correction(self.feedback_law, x_measured),
                self.feedback_law.correction_limit, half_range, eps > min(self.normalized_errors))
        if phase == "probing":
            excitation = excitation.proposal_after(outputs, x[0] @ self.output_matrix.T)
            # the same white-noise floor estimate on every state (velocities included)
            state_noise = noise_std_estimate(x[1:], excitation.cutoff * 2.0 * self._learning_sample_time)
            if not excitation.finished:
                next_input = excitation.next_probe()
            else:
                phase = "learning"
                rule.start(problem, trials)
        else:
            rule.judge(problem, trial)
        if phase == "learning":
            start = time.perf_counter()
            # with a feedback law the learning trials' torques depend on their own measured
            # states, and the probes keep the model's linear part identified (.dynamics_model
            # notes "Identification data")
            proposal, model = fit_and_propose(rule, problem, trials, warm,
                                              excitation.probes_done if self.feedback else 0)
            next_input, report = proposal.input, proposal.report
            warm = model.log_hyperparameters
            model = proposal.model or model
            if self.feedback:
                feedback_start = time.perf_counter()
                bound = correction_bound(rule.feedback_bound(problem), best_trial_bound(
                    measured_bounds, self.normalized_errors + [eps]))
                law, refusal = self._design_law(proposal, model, trials, state_noise, bound,
                                                rule.feedback_fallback(problem))
                proposal.feedback = law
                if law is not None:
                    law = self._blocks.expand_law(law)  # applied at the controller's rate
                report.seconds["feedback"] = time.perf_counter() - feedback_start
            seconds = time.perf_counter() - start

        self._excitation, self.phase, self.rule = excitation, phase, rule
        self.state_noise, self.feedback_law, self.feedback_refusal = state_noise, law, refusal
        self._foreign_inputs = foreign
        self._measured_bounds = measured_bounds
        self._trials, self._last_applied = trials, applied
        self._first_error_norm = first
        self.normalized_errors.append(eps)
        self._next_input = next_input
        self.model, self.last_report, self._warm_starts = model, report, warm
        self.last_update_seconds = seconds

    def expected_input(self, x_measured: np.ndarray) -> np.ndarray:
        """What the plant should have applied on the trial that measured ``x_measured``: the
        proposal, with :attr:`feedback_law` (if any) applied to the measured states.

        Parameters
        ----------
        x_measured : ndarray, shape (N+1, M)

        Returns
        -------
        ndarray, shape (N, R)
        """
        if self.feedback_law is None:
            return self.next_input()
        return np.array([self.feedback_law.applied_input(n, x_measured[n])
                         for n in range(self.num_samples)])

    def _foreign_count(self, u: np.ndarray, x: np.ndarray) -> int:
        """Consecutive trials (this one included) whose applied input was not the learner's
        choice; raises when there are two (see :meth:`observe`)."""
        expected = self.expected_input(x)
        previous = self._last_applied if self._last_applied is not None else np.zeros_like(u)
        deviation = float(np.linalg.norm(u - expected))
        # the trial tested the learner's step if what it applied is nearer the learner's choice
        # than the input it started from (the previous trial's; zero before the first)
        moved = float(np.linalg.norm(u - previous))
        scale = max(1.0, float(np.max(np.abs(expected))))
        foreign = deviation >= moved and deviation > 1e-9 * scale * np.sqrt(u.size)
        count = self._foreign_inputs + 1 if foreign else 0
        if count >= 2:
            raise ValueError(
                f"the applied input was nearer the previous trial's than the learner's choice on "
                f"two trials in a row (now {deviation:.3g} from the choice, {moved:.3g} from the "
                f"previous input): something between the learner and the plant alters "
                "its inputs (a feedback loop, or clipping to limits the learner was not given), "
                "and steps taken from inputs it did not choose would repeat the same trial. "
                "Observe the feedforward instead (the closed loop is then the plant), let the "
                "learner design the feedback (AIMOLE(feedback=True)), or pass input_limits.")
        return count

    def _design_law(self, proposal: Proposal, model: GPDynamicsModel, trials: Sequence[Trial],
                    state_noise: Optional[np.ndarray], bound: Optional[np.ndarray],
                    fallback: Optional[np.ndarray] = None
                    ) -> Tuple[Optional[FeedbackLaw], Optional[str]]:
        """The LQR law around the proposal (its correction within ``bound`` of the window
        between the proposal and ``fallback``), or ``None`` and why it was refused."""
        states = proposal.predicted_states
        if states is None:
            # rules that make no state prediction: the last trial plus the model's change
            last = trials[-1]
            with np.errstate(all="ignore"):
                states = anchored_rollout(model, last.x, last.u, (proposal.input - last.u)[None])[0][0]
        try:
            with np.errstate(all="ignore"):
                # designed on the model's stable linear part where it has one (module notes
                # of .feedback), along the full model's prediction
                linear = model.linear_only() if getattr(model, "linear_mean", False) else model
                law = design_feedback(linear, states, proposal.input, self.output_matrix,
                                      self.input_limits, correction_limit=bound)
                if fallback is not None:
                    law = replace(law, fallback_input=fallback)
            if not (law.spectral_radius < 1.0 and np.isfinite(law.transient_gain)):
                # a loop the model itself calls unstable is never sent to the plant
                raise ValueError(f"feedback law refused: the closed loop is not stable on the "
                                 f"model (spectral radius {law.spectral_radius:.4g})")
            law.check(state_noise, self.input_limits)
        except (ValueError, np.linalg.LinAlgError) as error:
            return None, str(error)
        return law, None


def learn(
    plant,
    reference: np.ndarray,
    output_matrix: np.ndarray,
    sample_time: float,
    trials: int = 15,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None,
    mode: Union[None, str, StepRule] = None,
    seed: int = 0,
    num_inputs: Optional[int] = None,
    feedback: Optional[bool] = None,
    hold: Optional[int] = None,
) -> LearningResult:
    """Run AI-MOLE on a plant for a number of trials (probes included).

    Parameters
    ----------
    plant : object
        Has ``run_trial(u: ndarray (N, R)) -> ndarray (N+1, M)``, same start state each call.
        With ``feedback=True`` it must also accept ``run_trial(u, feedback=law)`` with a
        :class:`.FeedbackLaw` (apply ``law.applied_input(n, x_n)`` at every sample ``n`` from
        the state ``x_n`` it measured, the one it returns as row ``n``) and then expose what it
        applied as ``plant.last_applied_input`` (ndarray (N, R)); ``run_trial(u)`` without a law
        stays the plain feedforward trial.
    reference, output_matrix, sample_time, input_limits, mode, seed, num_inputs, hold
        As for :class:`AIMOLE`.
    feedback : bool or None
        As for :class:`AIMOLE`; ``None`` (the default): ``True`` if
        :func:`can_apply_feedback` says the plant can apply a law and report what it applied,
        else ``False`` (a plain ``run_trial(u)`` plant learns feedforward only).
    trials : int
        Number of ``run_trial`` calls.

    Returns
    -------
    LearningResult

    Raises
    ------
    ValueError
        Before any trial, if ``feedback`` is set and ``plant.run_trial`` takes no ``feedback``
        argument (a plant must never run open loop when feedback was asked for); after a trial
        with feedback, if the plant does not tell what it applied.
    """
    if not hasattr(plant, "run_trial") or not callable(plant.run_trial):
        raise ValueError("plant must have a callable run_trial(u) method")
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    if feedback is None:
        feedback = can_apply_feedback(plant)
    if feedback and not accepts_feedback(plant):
        raise ValueError("feedback=True needs a plant whose run_trial(u, feedback=law) applies the "
                         f"law; {type(plant).__name__}.run_trial takes no feedback argument")
    learner = AIMOLE(reference, output_matrix, sample_time, input_limits, mode, seed, num_inputs,
                     feedback, hold)
    result = LearningResult(mode=learner.mode, with_feedback=learner.feedback)
    for _ in range(int(trials)):
        u, law = learner.next_input(), learner.feedback_law
        result.phases.append(learner.phase)
        if law is None:
            x = np.asarray(plant.run_trial(u), dtype=np.float64)
        else:
            x = np.asarray(plant.run_trial(u, feedback=law), dtype=np.float64)
        # the model learns from what was applied: a plant that reports it (e.g. one that clips
        # to its drive limits) is believed, one that does not applied the proposal
        applied = getattr(plant, "last_applied_input", None)
        if applied is None:
            if law is not None:
                raise ValueError(f"{type(plant).__name__} ran a trial with feedback but has no "
                                 "last_applied_input: the model must learn from what was applied")
            applied = u
        applied = np.array(applied, dtype=np.float64)
        learner.observe(applied, x)
        result.inputs.append(applied)
        result.feedforward.append(u)
        result.feedback.append(law)
        result.states.append(x)
        result.outputs.append(learner.output_of(x))
    result.normalized_errors = list(learner.normalized_errors)
    return result


def accepts_feedback(plant) -> bool:
    """True if ``plant.run_trial`` takes a ``feedback`` keyword argument (or any keyword).

    Parameters
    ----------
    plant : object
        Has ``run_trial``.

    Returns
    -------
    bool
    """
    parameters = _run_trial_parameters(plant)
    return _names_feedback(parameters) or any(p.kind == p.VAR_KEYWORD for p in parameters.values())


def can_apply_feedback(plant) -> bool:
    """True if the plant can run a trial under a feedback law and tells what it applied.

    Both are needed: ``run_trial`` names a ``feedback`` parameter (a bare ``**kwargs`` may
    swallow the law unapplied) and the plant has a ``last_applied_input`` attribute (the
    model must learn from the torques actually applied). :func:`learn`'s default.

    Parameters
    ----------
    plant : object
        The plant :func:`learn` would run.

    Returns
    -------
    bool
        ``False`` also when ``run_trial`` has no signature to inspect.
    """
    return _names_feedback(_run_trial_parameters(plant)) and hasattr(plant, "last_applied_input")


def _run_trial_parameters(plant) -> Mapping[str, inspect.Parameter]:
    """``plant.run_trial``'s parameters; none for a builtin without a signature (it cannot be
    shown to accept a law)."""
    try:
        return inspect.signature(plant.run_trial).parameters
    except (TypeError, ValueError):
        return {}


def _names_feedback(parameters: Mapping[str, inspect.Parameter]) -> bool:
    """Whether a ``feedback`` parameter can be passed by keyword."""
    named = parameters.get("feedback")
    return named is not None and named.kind in (named.POSITIONAL_OR_KEYWORD, named.KEYWORD_ONLY)
