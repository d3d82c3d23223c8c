"""The step-rule interface: how the next input follows from the model and the trial history.

:class:`.AIMOLE` owns probing, the trial history and the GP model fit; once probing has ended
it hands every learning decision to a *step rule*, an object with this small interface (in
python-control's manner: a family of methods is a class, and the caller passes an instance):

* :attr:`StepRule.name` names the rule (``AIMOLE(mode="paper")`` picks one by its name);
* :attr:`StepRule.linear_mean` says which GP model it needs (see :class:`.GPDynamicsModel`);
* :meth:`StepRule.start` is told the trials of the probing phase;
* :meth:`StepRule.judge` is told each later trial (the one that applied the last proposal);
* :meth:`StepRule.training_trials` picks the trials the model is fitted on;
* :meth:`StepRule.propose` returns the next input and a report of what it did.

A rule owns whatever state it carries from trial to trial. :class:`.AIMOLE` works on a copy
of the rule for each trial and keeps it only when the whole update succeeded, so a rule may
change its state freely inside these methods.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .dynamics_model import GPDynamicsModel
from .feedback import FeedbackLaw

#: Trials the dynamics GPs are trained on unless a rule chooses otherwise (the paper's ``H``).
HISTORY_LENGTH = 3


@dataclass(frozen=True)
class Trial:
    """One observed trial.

    Attributes
    ----------
    index : int
        0-based number over all observed trials, probes included.
    u : ndarray, shape (N, R)
        Applied input.
    x : ndarray, shape (N+1, M)
        Measured states, ``x[0]`` the start.
    """

    index: int
    u: np.ndarray
    x: np.ndarray


@dataclass(frozen=True)
class LearningProblem:
    """What every rule needs to know about the task.

    Attributes
    ----------
    reference : ndarray, shape (N, O)
    output_matrix : ndarray, shape (O, M)
    input_limits : (low, high) or None
    noise_std : ndarray, shape (O,), or None
        Measurement noise per output, estimated during probing.
    seed : int
    feedback : bool
        Whether the learning trials run a feedback law that regulates to the states the rule
        predicts (:attr:`Proposal.predicted_states`), so that a trial follows the prediction.
    """

    reference: np.ndarray
    output_matrix: np.ndarray
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]]
    noise_std: Optional[np.ndarray]
    seed: int
    feedback: bool = False

    def output_of(self, x: np.ndarray) -> np.ndarray:
        """Outputs ``y(n) = C x(n+1)`` of a state trajectory, shape ``(N, O)``."""
        return x[1:] @ self.output_matrix.T

    def error_of(self, x: np.ndarray) -> np.ndarray:
        """Tracking error ``r - y`` of a state trajectory, shape ``(N, O)``."""
        return self.reference - self.output_of(x)

    def clip(self, u: np.ndarray) -> np.ndarray:
        """``u`` projected into the input limits (unchanged without limits)."""
        if self.input_limits is None:
            return u
        return np.clip(u, self.input_limits[0], self.input_limits[1])

    def at_limits(self, u: np.ndarray) -> bool:
        """True if some sample of ``u`` is on (or beyond) an input limit."""
        if self.input_limits is None:
            return False
        return bool(np.any(u <= self.input_limits[0]) or np.any(u >= self.input_limits[1]))


@dataclass
class UpdateReport:
    """What a rule's last update did (for logs, progress messages and benchmarks).

    Rules with more to say extend it (:class:`.TrustRegionReport`, :class:`.PredictiveReport`).

    Attributes
    ----------
    damping : float
        ``lambda`` of the (final) norm-optimal step.
    constrained : bool
        True if the input limits were active in the proposed input.
    seconds : dict
        Wall time per part of the update (``fit`` is added by :class:`.AIMOLE`).
    predicted_output : ndarray, shape (N, O)
        The model's output for the trial the step starts from (roll-out or measurement).
    predicted_next_output : ndarray or None
        The model's prediction of the next trial's output, where the rule makes one.
    """

    damping: float
    constrained: bool
    seconds: Dict[str, float]
    predicted_output: np.ndarray
    predicted_next_output: Optional[np.ndarray] = None


@dataclass
class Proposal:
    """A rule's answer: the next input and what it did to find it.

    Attributes
    ----------
    input : ndarray, shape (N, R)
        Within the input limits.
    report : UpdateReport
    model : GPDynamicsModel or None
        The model the step was computed with, if not the fitted one (e.g. its linear part).
    predicted_states : ndarray, shape (N+1, M), or None
        The model's predicted states of the next trial under ``input``, where the rule makes
        that prediction (the feedback is designed along it; see :mod:`.feedback`).
    feedback : FeedbackLaw or None
        The feedback law to apply around ``input`` on the next trial (set by :class:`.AIMOLE`
        with ``feedback=True``).
    """

    input: np.ndarray
    report: UpdateReport
    model: Optional[GPDynamicsModel] = field(default=None)
    predicted_states: Optional[np.ndarray] = field(default=None)
    feedback: Optional[FeedbackLaw] = field(default=None)


class StepRule(ABC):
    """A learning rule: how the next input follows from the model and the trial history.

    Subclasses set :attr:`name` and implement :meth:`propose`; the other methods have defaults
    for rules that carry no state between trials.
    """

    #: Name under which ``AIMOLE(mode=...)`` finds the rule.
    name: ClassVar[str] = ""
    #: Fit the GPs on the residual of a stable linear model (``GPDynamicsModel(linear_mean=...)``).
    linear_mean: ClassVar[bool] = False

    def start(self, problem: LearningProblem, trials: Sequence[Trial]) -> None:
        """Probing has ended.

        Parameters
        ----------
        problem : LearningProblem
        trials : sequence of Trial
            All trials so far, the last probe last.
        """

    def judge(self, problem: LearningProblem, trial: Trial) -> None:
        """Learn from a trial.

        Parameters
        ----------
        problem : LearningProblem
        trial : Trial
            The trial that applied this rule's last proposal.
        """

    def training_trials(self, problem: LearningProblem, trials: Sequence[Trial]) -> List[Trial]:
        """The trials the model is fitted on (default: the last :data:`HISTORY_LENGTH`).

        Parameters
        ----------
        problem : LearningProblem
        trials : sequence of Trial
            Every observed trial, oldest first.

        Returns
        -------
        list of Trial
        """
        return list(trials[-HISTORY_LENGTH:])

    @abstractmethod
    def propose(self, problem: LearningProblem, model: GPDynamicsModel,
                trials: Sequence[Trial]) -> Proposal:
        """The next input.

        Parameters
        ----------
        problem : LearningProblem
        model : GPDynamicsModel
            Fitted on :meth:`training_trials`.
        trials : sequence of Trial
            Every observed trial, oldest first.

        Returns
        -------
        Proposal
        """

    def feedback_bound(self, problem: LearningProblem) -> Optional[np.ndarray]:
        """Largest feedback correction per input and sample for the next trial.

        A rule with a trust region bounds the correction like its own steps: it changes the
        input where the model has not been checked. :class:`.AIMOLE` takes the larger of this
        and the bound the trials' measured deviations call for (:mod:`.correction_bound`).

        Parameters
        ----------
        problem : LearningProblem

        Returns
        -------
        ndarray, shape (R,), or None
            ``None`` (the default): no bound.
        """
        return None

    def feedback_fallback(self, problem: LearningProblem) -> Optional[np.ndarray]:
        """The input a feedback correction may always return to (:attr:`.FeedbackLaw.fallback_input`).

        A rule that steps from a verified input (an anchor) names it: the law may then undo the
        step where the arm leaves the prediction, and pushes beyond the step and the anchor
        only within :meth:`feedback_bound`.

        Parameters
        ----------
        problem : LearningProblem

        Returns
        -------
        ndarray, shape (N, R), or None
            ``None`` (the default): the correction stays within :meth:`feedback_bound` alone.
        """
        return None

    def describe(self) -> str:
        """One line for logs: the rule's name."""
        return self.name or type(self).__name__
