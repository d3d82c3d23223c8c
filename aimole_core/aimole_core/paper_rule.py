"""The paper's literal update: one norm-optimal step from the GP roll-out's linearisation.

``u_{j+1} = u_j + (P^T W P + lambda S)^-1 P^T W e_j`` with ``lambda = 1``, ``P`` the Jacobian of
the open-loop GP roll-out from ``x_j(0)`` under ``u_j`` and the autonomous weights ``W, S`` of
:func:`.norm_optimal.autonomous_weights`. Within input limits the same cost is minimised inside
the box (:func:`.norm_optimal.bounded_norm_optimal_delta`), not the free step clipped.

:class:`PaperRule` is also the skeleton of every single-step rule: a subclass changes where
``P`` is taken (:meth:`PaperRule.linearise`) and how the step is chosen
(:meth:`PaperRule.choose_step`).
"""

from __future__ import annotations

import time
from typing import Dict, Sequence, Tuple

import numpy as np

from .dynamics_model import GPDynamicsModel
from .norm_optimal import (autonomous_weights_or_ones, bounded_norm_optimal_delta,
                           norm_optimal_deltas, within_limits)
from .lifted_operator import finite_part
from .rollout import rollout_with_operator
from .step_rule import LearningProblem, Proposal, StepRule, Trial, UpdateReport


class PaperRule(StepRule):
    """The literal method (``lambda = 1``), as the paper states it."""

    name = "paper"

    def linearise(self, problem: LearningProblem, model: GPDynamicsModel,
                  trial: Trial) -> Tuple[np.ndarray, np.ndarray]:
        """``(y_hat, P)``: the open-loop GP roll-out from ``x(0)`` under ``u`` and its Jacobian.

        Parameters
        ----------
        problem : LearningProblem
        model : GPDynamicsModel
        trial : Trial
        """
        return rollout_with_operator(model, trial.x[0], trial.u, problem.output_matrix)

    def choose_step(self, problem: LearningProblem, model: GPDynamicsModel, trial: Trial,
                    p: np.ndarray, w_bar: np.ndarray, s_bar: np.ndarray
                    ) -> Tuple[float, float, np.ndarray, Dict[str, float]]:
        """The free step ``scale * delta(damping)`` from ``trial``.

        Parameters
        ----------
        problem : LearningProblem
        model : GPDynamicsModel
        trial : Trial
            The trial the step starts from.
        p : ndarray or LiftedJacobian
            ``P`` from :meth:`linearise`.
        w_bar, s_bar : ndarray
            Autonomous weights.

        Returns
        -------
        damping, scale : float
        delta : ndarray, shape (N, R)
        extra : dict
            Rule-specific report fields.
        """
        delta = norm_optimal_deltas(p, problem.error_of(trial.x), w_bar, s_bar, [1.0])[0]
        return 1.0, 1.0, delta, {}

    def make_report(self, damping: float, constrained: bool, seconds: Dict[str, float],
                    y_hat: np.ndarray, extra: Dict[str, float]) -> UpdateReport:
        """The rule's report of one update.

        Parameters
        ----------
        damping : float
        constrained : bool
        seconds : dict
        y_hat : ndarray, shape (N, O)
            The model's output for the trial.
        extra : dict
            From :meth:`choose_step`.
        """
        return UpdateReport(damping, constrained, seconds, y_hat)

    def propose(self, problem: LearningProblem, model: GPDynamicsModel,
                trials: Sequence[Trial]) -> Proposal:
        trial = trials[-1]
        num_outputs, num_inputs = problem.output_matrix.shape[0], trial.u.shape[1]
        seconds: Dict[str, float] = {}
        start = time.perf_counter()
        y_hat, p = self.linearise(problem, model, trial)
        seconds["rollout"] = time.perf_counter() - start

        start = time.perf_counter()
        # a degenerate (e.g. unstable, contact-stiff) model: keep what is finite, so the step
        # stays finite and the rule judges it by the roll-out
        p = finite_part(p)
        w_bar, s_bar = autonomous_weights_or_ones(p, num_outputs, num_inputs)
        seconds["weights"] = time.perf_counter() - start

        start = time.perf_counter()
        damping, scale, delta, extra = self.choose_step(problem, model, trial, p, w_bar, s_bar)
        limits = problem.input_limits
        constrained = limits is not None and not within_limits(trial.u + delta, limits)
        if constrained:
            # the same cost minimised inside the box; shortening it keeps u + scale * delta
            # inside the (convex) box
            delta = scale * bounded_norm_optimal_delta(p, problem.error_of(trial.x), trial.u,
                                                       w_bar, s_bar, limits, damping)
        u_next = trial.u + delta if np.all(np.isfinite(delta)) else trial.u.copy()
        seconds["step"] = time.perf_counter() - start
        return Proposal(u_next, self.make_report(damping, bool(constrained), seconds, y_hat, extra))
