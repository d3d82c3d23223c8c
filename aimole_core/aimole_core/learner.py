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

A caller may pass a :class:`.StepRule` of their own instead of a name.
The learner always learns from what was applied (``u_applied``), which may differ from its
proposal. Everything is deterministic given ``seed`` and the observations.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple, Type, Union

import numpy as np

from .dynamics_model import GPDynamicsModel
from .excitation import ExcitationSearch
from .paper_rule import PaperRule
from .predictive_step import PredictiveRule
from .step_rule import HISTORY_LENGTH, LearningProblem, StepRule, Trial, UpdateReport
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
    outputs : list of ndarray, shape (N, O)
    states : list of ndarray, shape (N+1, M)
    phases : list of str
        ``"probing"`` or ``"learning"``: the phase in which each trial's input was proposed.
    mode : str
        The name of the step rule.
    """

    normalized_errors: List[float] = field(default_factory=list)
    inputs: List[np.ndarray] = field(default_factory=list)
    outputs: List[np.ndarray] = field(default_factory=list)
    states: List[np.ndarray] = field(default_factory=list)
    phases: List[str] = field(default_factory=list)
    mode: str = MODES[0]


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
              seed: int, warm_starts: Optional[List[np.ndarray]] = None) -> GPDynamicsModel:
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

    Returns
    -------
    GPDynamicsModel
    """
    model = GPDynamicsModel(num_states, num_inputs, max_hyper_points=MAX_HYPER_POINTS,
                            max_centres=MAX_CENTRES, seed=seed, linear_mean=rule.linear_mean)
    return model.fit([(t.u, t.x) for t in trials], warm_starts)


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
    start = time.perf_counter()
    model = fit_model(rule, rule.training_trials(problem, history), problem.output_matrix.shape[1],
                      history[-1].u.shape[1], seed, warm_starts)
    fit_seconds = time.perf_counter() - start
    proposal = rule.propose(problem, model, history)
    proposal.report.seconds = {"fit": fit_seconds, **proposal.report.seconds}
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
        Seconds per sample (used for the excitation's frequency content).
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
        self._excitation = ExcitationSearch(self.reference, self.sample_time, self.num_inputs,
                                            self.input_limits, self.seed)
        self._trials: List[Trial] = []
        self._first_error_norm: Optional[float] = None
        self._warm_starts: Optional[List[np.ndarray]] = None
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
        trial = Trial(self.num_trials, u, x)
        trials = self._trials + [trial]

        # compute everything on copies first, then commit: a failure leaves the learner as it was
        excitation, phase, rule = self._excitation, self.phase, copy.deepcopy(self.rule)
        problem = LearningProblem(self.reference, self.output_matrix, self.input_limits,
                                  self.noise_std, self.seed)
        report, model, warm, seconds = self.last_report, self.model, self._warm_starts, 0.0
        if phase == "probing":
            excitation = excitation.proposal_after(outputs, x[0] @ self.output_matrix.T)
            if not excitation.finished:
                next_input = excitation.next_probe()
            else:
                phase = "learning"
                rule.start(problem, trials)
        else:
            rule.judge(problem, trial)
        if phase == "learning":
            start = time.perf_counter()
            model = fit_model(rule, rule.training_trials(problem, trials), self.num_states,
                              self.num_inputs, self.seed, warm)
            fit_seconds = time.perf_counter() - start
            proposal = rule.propose(problem, model, trials)
            next_input, report = proposal.input, proposal.report
            report.seconds = {"fit": fit_seconds, **report.seconds}
            warm = model.log_hyperparameters
            model = proposal.model or model
            seconds = time.perf_counter() - start

        self._excitation, self.phase, self.rule = excitation, phase, rule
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
    mode: Union[None, str, StepRule] = None,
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
