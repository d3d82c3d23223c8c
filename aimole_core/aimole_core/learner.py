"""AI-MOLE: autonomous iterative motion learning for MIMO plants.

Trial ``j``: apply ``u_j`` (``N x R``), measure ``x_j`` (``(N+1) x M``), ``y_j(n) = C x_j(n+1)``,
``e_j = r - y_j``, ``eps_j = ||e_j|| / ||e_1||``. While probing (see :mod:`.excitation`) the next
input is the next probe; afterwards every trial:

1. train one GP per state on the last ``H = 3`` trials (:class:`.GPDynamicsModel`);
2. roll the GP mean out from ``x_j(0)`` under ``u_j`` and linearise: ``P_j = d y_hat / d u``
   (:mod:`.rollout`; the trust-region mode linearises at the measured states instead);
3. norm-optimal update with autonomous weights (:mod:`.norm_optimal`),
   ``u_{j+1} = u_j + (P^T W P + lambda S)^-1 P^T W e_j`` within the input limits, where

   * mode ``"paper"``: ``lambda = 1``, the literal method;
   * mode ``"trust_region"`` (see :mod:`.trust_region`): ``lambda`` (and, if needed, a
     shortening ``2^-k`` of the step) minimises the GP's expected next-trial error among the
     steps whose predicted trajectory stays where the GPs have data (latent variance at most
     half the prior variance).

Mode ``"predictive"`` (default, see :mod:`.predictive_step`) replaces steps 2-3: the GPs get a
stable linear mean, and the next input minimises the model's predicted error by iterated
norm-optimal steps on the model, from the best trial so far, within a trust region that the
measured-to-predicted improvement of each trial adapts.

The learner always learns from what was applied (``u_applied``), which may differ from its
proposal. Everything is deterministic given ``seed`` and the observations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Dict, List, Optional, Tuple

import numpy as np

from .dynamics_model import GPDynamicsModel
from .excitation import ExcitationSearch
from .norm_optimal import (autonomous_weights, bounded_norm_optimal_delta, norm_optimal_deltas,
                           within_limits)
from .predictive_step import (TrustState, after_trial, initial_state, model_trials,
                              predictive_delta, step_norm)
from .lifted_operator import finite_part
from .rollout import measured_linear_operator, rollout_with_operator
from .trust_region import TrialContext, trust_region_damping
from .validation import (as_finite_array, check_shape, validate_input_limits, validate_mode,
                         validate_output_matrix, validate_reference, validate_sample_time)

#: Trials the dynamics GPs are trained on.
HISTORY_LENGTH = 3
#: Learning modes; the first is the default (measured best on the simulated SCARA: docs/BENCHMARKS.md).
MODES = ("predictive", "trust_region", "paper")
#: At most this many training points for the hyperparameters, and centres of the predictor.
MAX_HYPER_POINTS = 200
MAX_CENTRES = 300


@dataclass
class UpdateReport:
    """What the last learning update did (for logs, progress messages and benchmarks).

    Attributes
    ----------
    damping : float
        ``lambda`` used (1 in paper mode).
    constrained : bool
        True if the input limits were active and the bounded solution was used.
    seconds : dict
        Wall time of ``fit``, ``rollout`` (roll-out and Jacobian), ``weights`` and ``step``.
    predicted_output : ndarray
        GP roll-out ``y_hat(u_j)``.
    step_scale : float
        Shortening of the damped step (1, or ``2^-k`` when the trust-region mode found no
        damping whose predicted trajectory stays where the GPs have data).
    trust_radius : float or None
        Predictive mode: the radius the step was limited to (unit: the last probe's RMS).
    ratio : float or None
        Predictive mode: measured over predicted improvement of the trial just observed.
    anchor : int or None
        Predictive mode: 0-based index of the trial the step starts from (the best so far).
    predicted_next_output : ndarray or None
        Predictive mode: the model's prediction of the next trial's output.
    """

    damping: float
    constrained: bool
    seconds: Dict[str, float]
    predicted_output: np.ndarray
    step_scale: float = 1.0
    trust_radius: Optional[float] = None
    ratio: Optional[float] = None
    anchor: Optional[int] = None
    predicted_next_output: Optional[np.ndarray] = None


@dataclass
class LearningResult:
    """Per-trial record of a learning run (one entry per trial, probes included).

    Attributes
    ----------
    normalized_errors : list of float
        ``eps_j = ||r - y_j|| / ||r - y_1||``.
    inputs : list of ndarray, shape (N, R)
    outputs : list of ndarray, shape (N, O)
    states : list of ndarray, shape (N+1, M)
    phases : list of str
        ``"probing"`` or ``"learning"``: the phase in which each trial's input was proposed.
    mode : str
        The resolved mode.
    """

    normalized_errors: List[float] = field(default_factory=list)
    inputs: List[np.ndarray] = field(default_factory=list)
    outputs: List[np.ndarray] = field(default_factory=list)
    states: List[np.ndarray] = field(default_factory=list)
    phases: List[str] = field(default_factory=list)
    mode: str = MODES[0]


def _autonomous_weights_or_ones(p: np.ndarray, num_outputs: int, num_inputs: int,
                                every_output: bool = False):
    """The paper's weights of a finite ``P``, or ones where it gives no finite scale.

    ``every_output`` also falls back to ones when an output gets weight 0 (no input affects
    it): the predictive mode's cost and trust ratio must see every output.
    """
    with np.errstate(all="ignore"):
        w_bar, s_bar = autonomous_weights(p, num_outputs, num_inputs)
    usable = np.all(np.isfinite(w_bar)) and np.all(np.isfinite(s_bar)) and np.all(s_bar > 0.0)
    if not usable or (every_output and not np.all(w_bar > 0.0)):
        return np.ones(num_outputs), np.ones(num_inputs)
    return w_bar, s_bar


def learning_update(
    trials: List[Tuple[np.ndarray, np.ndarray]],
    reference: np.ndarray,
    output_matrix: np.ndarray,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]],
    mode: str,
    seed: int,
    warm_starts: Optional[List[np.ndarray]] = None,
) -> Tuple[np.ndarray, GPDynamicsModel, UpdateReport]:
    """One AI-MOLE update from the recorded trials (the last one is the current trial).

    Parameters
    ----------
    trials : list of (u, x)
        Applied inputs ``(N, R)`` and measured states ``(N+1, M)``, oldest first.
    reference : ndarray, shape (N, O)
    output_matrix : ndarray, shape (O, M)
    input_limits : (low, high) or None
    mode : {"trust_region", "paper"}
    seed : int
        Seed of the hyperparameter restarts.
    warm_starts : list of ndarray, optional
        Previous GP optimum per state.

    Returns
    -------
    u_next : ndarray, shape (N, R)
    model : GPDynamicsModel
    report : UpdateReport
    """
    u, x = trials[-1]
    num_outputs, num_states = output_matrix.shape
    seconds: Dict[str, float] = {}
    start = time.perf_counter()
    model = GPDynamicsModel(num_states, u.shape[1], max_hyper_points=MAX_HYPER_POINTS,
                            max_centres=MAX_CENTRES, seed=seed)
    model.fit(trials[-HISTORY_LENGTH:], warm_starts)
    seconds["fit"] = time.perf_counter() - start

    start = time.perf_counter()
    y_hat, p_rollout = rollout_with_operator(model, x[0], u, output_matrix)
    # paper: linearise along the open-loop roll-out; trust region: at the measured states
    p = p_rollout if mode == "paper" else measured_linear_operator(model, x, u, output_matrix)
    seconds["rollout"] = time.perf_counter() - start

    start = time.perf_counter()
    # a degenerate (e.g. unstable, contact-stiff) model: keep what is finite, so the step
    # stays finite and the trust region judges it by the roll-out
    p = finite_part(p)
    w_bar, s_bar = _autonomous_weights_or_ones(p, num_outputs, u.shape[1])
    seconds["weights"] = time.perf_counter() - start

    start = time.perf_counter()
    measured = x[1:] @ output_matrix.T
    error = reference - measured
    scale = 1.0
    if mode == "paper":
        damping = 1.0
        delta = norm_optimal_deltas(p, error, w_bar, s_bar, [damping])[0]
    else:
        trial = TrialContext(model, x, u, measured, reference, output_matrix, input_limits)
        damping, scale, delta, _ = trust_region_damping(trial, p, w_bar, s_bar)
    constrained = input_limits is not None and not within_limits(u + delta, input_limits)
    if constrained:
        # the same cost minimised inside the box, not the free step clipped; shortening it
        # keeps u + scale * delta inside the (convex) box
        delta = scale * bounded_norm_optimal_delta(p, error, u, w_bar, s_bar, input_limits, damping)
    u_next = u + delta if np.all(np.isfinite(delta)) else u.copy()
    seconds["step"] = time.perf_counter() - start
    return u_next, model, UpdateReport(damping, bool(constrained), seconds, y_hat, scale)


def predictive_update(
    trials: List[Tuple[np.ndarray, np.ndarray]],
    state: TrustState,
    reference: np.ndarray,
    output_matrix: np.ndarray,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]],
    seed: int,
    warm_starts: Optional[List[np.ndarray]] = None,
    noise_std: Optional[np.ndarray] = None,
) -> Tuple[np.ndarray, GPDynamicsModel, UpdateReport, TrustState]:
    """One predictive-mode update (see :mod:`.predictive_step`).

    Parameters
    ----------
    trials : list of (u, x)
        The trials to train the model on, oldest first (the anchor among them).
    state : TrustState
        After :func:`.predictive_step.after_trial` for the last trial.
    reference, output_matrix, input_limits, seed, warm_starts
        As for :func:`learning_update`.
    noise_std : ndarray, shape (O,), optional
        Measurement noise per output. A step whose effect on the output the model's linear
        part puts below it everywhere counts as no step, and the update falls back to the
        linear part (:meth:`.GPDynamicsModel.linear_only`). Without it only a zero step does.

    Returns
    -------
    u_next, model, report, state
        ``model`` is the one the step was computed with (the GP model or its linear part).
    """
    num_outputs, num_states = output_matrix.shape
    num_inputs = trials[-1][0].shape[1]
    training = trials[-HISTORY_LENGTH:]
    seconds: Dict[str, float] = {}
    start = time.perf_counter()
    model = GPDynamicsModel(num_states, num_inputs, max_hyper_points=MAX_HYPER_POINTS,
                            max_centres=MAX_CENTRES, seed=seed, linear_mean=True)
    model.fit(training, warm_starts)
    seconds["fit"] = time.perf_counter() - start
    # The stable linear part judges whether a step is measurable: its effect on the output
    # must exceed the measurement noise somewhere. The GP model can be degenerate along the
    # anchor (seen on 6 s trials: the residual GPs' roll-out grows by 1e8-1e140 over 600
    # samples), and then every real step looks ruinous to it and it returns none or one of
    # norm 1e-11-1e-4: the trial would repeat the anchor and teach the model nothing. The
    # linear part alone then still gives a direction.
    linear = model.linear_only()
    start = time.perf_counter()
    p_model, p_linear = (measured_linear_operator(m, state.anchor_states, state.anchor_input,
                                                output_matrix) for m in (model, linear))
    seconds["rollout"] = time.perf_counter() - start
    noise = np.zeros(num_outputs) if noise_std is None else np.asarray(noise_std, dtype=float)
    for attempt, p in ((model, p_model), (linear, p_linear)):
        start = time.perf_counter()
        w_bar, s_bar = _autonomous_weights_or_ones(finite_part(p), num_outputs,
                                                   num_inputs, every_output=True)
        seconds["weights"] = seconds.get("weights", 0.0) + time.perf_counter() - start
        start = time.perf_counter()
        delta, predicted_cost, damping, predicted_next = predictive_delta(
            attempt, state, reference, output_matrix, w_bar, s_bar, input_limits)
        seconds["step"] = seconds.get("step", 0.0) + time.perf_counter() - start
        change = (p_linear @ delta.reshape(-1)).reshape(-1, num_outputs)
        if np.any(np.sqrt(np.mean(change**2, axis=0)) > noise):
            break
    model = attempt
    u_next = state.anchor_input + delta
    if input_limits is not None:  # the solver's iterates are projected; guard rounding
        u_next = np.clip(u_next, input_limits[0], input_limits[1])
    new_state = replace(state, output_weights=w_bar, predicted_cost=predicted_cost,
                        step_length=step_norm(delta, state.input_scale))
    constrained = input_limits is not None and bool(
        np.any(u_next <= input_limits[0]) or np.any(u_next >= input_limits[1]))
    report = UpdateReport(damping, constrained, seconds, state.anchor_states[1:] @ output_matrix.T,
                          1.0, trust_radius=state.radius, anchor=state.anchor,
                          predicted_next_output=predicted_next)
    return u_next, model, report, new_state


class AIMOLE:
    """Autonomous iterative motion learner (model-free for the user, no tuning parameters).

    Parameters
    ----------
    reference : ndarray, shape (N, O)
        Output trajectory to track, ``N >= 2``.
    output_matrix : ndarray, shape (O, M)
        ``C`` in ``y(n) = C x(n+1)``; fixes the state dimension ``M``.
    sample_time : float
        Seconds per sample (used for the excitation's frequency content).
    input_limits : (low, high), optional
        Arrays of shape ``(R,)``; every proposed input respects them. They also fix ``R``.
    mode : {None, "predictive", "trust_region", "paper"}
        ``None`` selects the default (``"predictive"``, measured best, docs/BENCHMARKS.md);
        ``"trust_region"`` the single damped step of session 1 (slow but very cautious);
        ``"paper"`` the literal method with ``lambda = 1``.
    seed : int
        Seeds the probe noise and the GP hyperparameter restarts.
    num_inputs : int, optional
        ``R`` when no limits are given; defaults to ``R = O`` (one input per output, as for
        fully actuated robots). Must agree with ``input_limits`` if both are given.

    Attributes
    ----------
    mode : str
        Resolved mode name.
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
    """

    def __init__(
        self,
        reference: np.ndarray,
        output_matrix: np.ndarray,
        sample_time: float,
        input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None,
        mode: Optional[str] = None,
        seed: int = 0,
        num_inputs: Optional[int] = None,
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
        self.mode = validate_mode(mode, MODES, MODES[0])
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.num_samples, self.num_outputs = num_samples, num_outputs
        self.num_states = self.output_matrix.shape[1]
        self._excitation = ExcitationSearch(self.reference, self.sample_time, self.num_inputs,
                                            self.input_limits, self.seed)
        self._trials: List[Tuple[np.ndarray, np.ndarray]] = []
        self._first_error_norm: Optional[float] = None
        self._warm_starts: Optional[List[np.ndarray]] = None
        self._trust: Optional[TrustState] = None
        # predictive mode: trials that improved on their anchor (the last probe included), and
        # the others (see predictive_step.model_trials)
        self._improving: List[Tuple[int, np.ndarray, np.ndarray]] = []
        self._others: List[Tuple[int, np.ndarray, np.ndarray]] = []
        self._next_input = self._excitation.next_probe()
        self.phase = "probing"
        self.normalized_errors: List[float] = []
        self.last_update_seconds = 0.0
        self.last_report: Optional[UpdateReport] = None
        self.model: Optional[GPDynamicsModel] = None

    @property
    def num_trials(self) -> int:
        """Number of observed trials (probes included)."""
        return len(self.normalized_errors)

    @property
    def noise_std(self) -> Optional[np.ndarray]:
        """Measurement-noise standard deviation per output estimated during probing."""
        return self._excitation.noise_std

    def next_input(self) -> np.ndarray:
        """Input to apply on the next trial.

        Returns
        -------
        ndarray, shape (N, R)
            A copy; within ``input_limits`` if given.
        """
        return self._next_input.copy()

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
            On wrong shapes or non-finite values; the learner is then unchanged.
        """
        u = as_finite_array(u_applied, "u_applied", 2)
        check_shape(u, (self.num_samples, self.num_inputs), "u_applied")
        x = as_finite_array(x_measured, "x_measured", 2)
        check_shape(x, (self.num_samples + 1, self.num_states), "x_measured")
        outputs = self.output_of(x)
        error_norm = float(np.linalg.norm(self.reference - outputs))
        first = error_norm if self._first_error_norm is None else self._first_error_norm
        if first > 0.0:
            eps = error_norm / first
        else:
            eps = 0.0 if error_norm == 0.0 else float("inf")
        trials = (self._trials + [(u, x)])[-HISTORY_LENGTH:]

        # compute everything first, then commit: a failure leaves the learner as it was
        excitation, phase, trust = self._excitation, self.phase, self._trust
        improving, others = self._improving, self._others
        report, model, warm, seconds = self.last_report, self.model, self._warm_starts, 0.0
        index = self.num_trials
        if phase == "probing":
            excitation = excitation.proposal_after(outputs, x[0] @ self.output_matrix.T)
            if not excitation.finished:
                next_input = excitation.next_probe()
            else:
                phase = "learning"
                if self.mode == "predictive":
                    trust = initial_state(index, u, x)
                    improving = [(index - len(trials) + 1 + k, *t) for k, t in enumerate(trials)]
        elif self.mode == "predictive":
            trust, ratio = after_trial(trust, index, u, x, self.reference, self.output_matrix)
            if trust.anchor == index:
                improving = (improving + [(index, u, x)])[-HISTORY_LENGTH:]
            else:
                others = (others + [(index, u, x)])[-HISTORY_LENGTH:]
        if phase == "learning":
            start = time.perf_counter()
            if self.mode == "predictive":
                training = model_trials(improving, others, trust, HISTORY_LENGTH)
                next_input, model, report, trust = predictive_update(
                    training, trust, self.reference, self.output_matrix, self.input_limits,
                    self.seed, warm, noise_std=self.noise_std)
                if self.phase == "learning":
                    report = replace(report, ratio=ratio)
            else:
                next_input, model, report = learning_update(
                    trials, self.reference, self.output_matrix, self.input_limits, self.mode,
                    self.seed, warm)
            warm = model.log_hyperparameters
            seconds = time.perf_counter() - start

        self._excitation, self.phase, self._trust = excitation, phase, trust
        self._improving, self._others = improving, others
        self._trials = trials
        self._first_error_norm = first
        self.normalized_errors.append(eps)
        self._next_input = next_input
        self.model, self.last_report, self._warm_starts = model, report, warm
        self.last_update_seconds = seconds


def learn(
    plant,
    reference: np.ndarray,
    output_matrix: np.ndarray,
    sample_time: float,
    trials: int = 15,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None,
    mode: Optional[str] = None,
    seed: int = 0,
    num_inputs: Optional[int] = None,
) -> LearningResult:
    """Run AI-MOLE on a plant for a number of trials (probes included).

    Parameters
    ----------
    plant : object
        Has ``run_trial(u: ndarray (N, R)) -> ndarray (N+1, M)``, same start state each call.
    reference, output_matrix, sample_time, input_limits, mode, seed, num_inputs
        As for :class:`AIMOLE`.
    trials : int
        Number of ``run_trial`` calls.

    Returns
    -------
    LearningResult
    """
    if not hasattr(plant, "run_trial") or not callable(plant.run_trial):
        raise ValueError("plant must have a callable run_trial(u) method")
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    learner = AIMOLE(reference, output_matrix, sample_time, input_limits, mode, seed, num_inputs)
    result = LearningResult(mode=learner.mode)
    for _ in range(int(trials)):
        u = learner.next_input()
        result.phases.append(learner.phase)
        x = np.asarray(plant.run_trial(u), dtype=np.float64)
        learner.observe(u, x)
        result.inputs.append(u)
        result.states.append(x)
        result.outputs.append(learner.output_of(x))
    result.normalized_errors = list(learner.normalized_errors)
    return result
