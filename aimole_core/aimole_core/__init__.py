"""AI-MOLE core: autonomous iterative motion learning for MIMO plants (numpy/scipy only).

Public API::

    from aimole_core import AIMOLE, learn
    learner = AIMOLE(reference, output_matrix, sample_time, input_limits=None, mode=None, seed=0)
    u = learner.next_input()
    learner.observe(u_applied, x_measured)

Feedback (``AIMOLE(..., feedback=True)``, ``learn(..., feedback=True)``): a time-varying LQR
law around every learned input, :class:`FeedbackLaw` (:mod:`aimole_core.feedback`). ``learn``
uses it by default on a plant that can apply a law (:func:`can_apply_feedback`).

Step rules (``mode=``): :class:`PredictiveRule` (default), :class:`TrustRegionRule`,
:class:`PaperRule`, or any :class:`StepRule` of the caller's. Building blocks for benchmarks: :func:`autonomous_weights`, :func:`norm_optimal_step`,
:class:`GaussianProcess`, :class:`GPDynamicsModel`, :func:`rollout_with_jacobian`.
"""

from .dynamics_model import GPDynamicsModel
from .feedback import FeedbackLaw, closed_loop_report, design_feedback, riccati_gains
from .gaussian_process import GaussianProcess, Hyperparameters
from .learner import (AIMOLE, MODES, RULES, LearningResult, accepts_feedback,
                      can_apply_feedback, learn, learning_update, resolve_rule)
from .metrics import error_norm, normalized_errors
from .paper_rule import PaperRule
from .predictive_step import PredictiveReport, PredictiveRule
from .step_rule import LearningProblem, Proposal, StepRule, Trial, UpdateReport
from .trust_region import TrustRegionReport, TrustRegionRule
from .norm_optimal import autonomous_weights, norm_optimal_deltas, norm_optimal_step
from .rollout import lifted_jacobian, rollout, rollout_with_jacobian

__all__ = [
    "AIMOLE",
    "FeedbackLaw",
    "GPDynamicsModel",
    "GaussianProcess",
    "Hyperparameters",
    "LearningProblem",
    "LearningResult",
    "MODES",
    "PaperRule",
    "PredictiveReport",
    "PredictiveRule",
    "Proposal",
    "RULES",
    "StepRule",
    "Trial",
    "TrustRegionReport",
    "TrustRegionRule",
    "UpdateReport",
    "accepts_feedback",
    "autonomous_weights",
    "can_apply_feedback",
    "closed_loop_report",
    "design_feedback",
    "error_norm",
    "learn",
    "learning_update",
    "lifted_jacobian",
    "norm_optimal_deltas",
    "norm_optimal_step",
    "normalized_errors",
    "resolve_rule",
    "riccati_gains",
    "rollout",
    "rollout_with_jacobian",
]
