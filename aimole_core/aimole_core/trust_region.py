"""Improved mode: the step length chosen each trial from the GP model's prediction and uncertainty.

The damped norm-optimal steps ``delta(lambda) = (P^T W P + lambda S)^-1 P^T W e`` trace the exact
trust-region path of the local quadratic model (each ``lambda`` is the solution for one trust
radius in the ``S``-norm); ``lambda = 1`` is the paper's step. Rather than fixing ``lambda``, the
learner picks, among a fixed logarithmic grid :data:`DAMPINGS` that contains 1, the step with
the smallest *expected* weighted error of the next trial under the GP model::

    J(lambda) = sum_n sum_o w_bar_o ( (r - y_pred(lambda))_no^2 + var_no(lambda) )
    y_pred(lambda) = C x_pred(lambda),  x_pred from :func:`.rollout.anchored_rollout`

``x_pred`` propagates, through the nonlinear GP mean, only the deviation from the measured trial
(so a model that drifts when simulated open loop over ``N`` steps still predicts the measured
trial exactly at ``delta = 0``), and ``var`` is the first-order propagated predictive variance
of the outputs along it, which grows where the step leaves the data the GPs were trained on.
In this mode ``P`` is the Jacobian of the same prediction at ``delta = 0``: the GP
linearised at the measured states (:func:`.rollout.measured_linearisation`), rather than along
the open-loop roll-out from ``x_0`` that the paper mode uses.
Small first excitations thus give short steps where the model is unsure and long ones where
it is confident, without a tuning parameter: the grid only discretises the search. Its ends
span the path from nearly undamped Gauss-Newton (``1e-6``: directions whose scaled gain is
below 1e-3 of the largest stay damped) to a step ten times shorter than the paper's (``1e1``;
``lambda = 1`` already halves only the dominant error component per trial). Zero (stay put)
is not a candidate: repeating a trial teaches the model nothing new.

Confidence region. The expected cost trusts the GP mean wherever the roll-out goes, and a
model learned from a small excitation extrapolates badly (on a robot: straight into an end
stop). A candidate is therefore only admissible if its predicted trajectory stays where the
GPs have data, measured by the GPs' own variance relative to their prior (signal) variance::

    novelty(delta) = max_n max_m  var_f_m(x_pred(n), u(n) + delta(n)) / sigma_f_m^2  <=  1/2

``var_f / sigma_f^2`` is 0 on dense data and tends to 1 far from it; 1/2 is where a
prediction is as much prior as data (about one length scale from the nearest samples). The
region grows by itself as each trial adds data along the path actually flown. If no damping
is admissible, the most damped step is shortened by halving, ``2^-k delta(lambda_max)``,
``k = 1 ..`` :data:`MAX_HALVINGS`, and the longest admissible one is taken (the shortest if
none is: a small step still adds data next to the last trial, never a zero step). When the
least damped admissible decade ``lambda_i`` has an inadmissible neighbour, the dampings
``lambda_i 10^(-k/4)``, ``k = 1 ..`` :data:`REFINEMENTS`, are tried as well, so the step
reaches the region's edge to within a quarter decade of ``lambda``. Each
candidate is judged by the nonlinear GP roll-out itself, not by its linearisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .dynamics_model import GPDynamicsModel
from .norm_optimal import norm_optimal_deltas
from .paper_rule import PaperRule
from .rollout import (SteppableModel, anchored_rollout, measured_linear_operator, output_variance,
                      rollout_with_operator, sampled_latent_variance)
from .step_rule import LearningProblem, Trial, UpdateReport

#: Candidate dampings: decades from 1e-6 to 1e1 (1 = paper step included).
DAMPINGS = 10.0 ** np.arange(-6.0, 1.01, 1.0)
#: Admissible share of the GP prior variance along the predicted trajectory (see module notes).
CONFIDENCE_SHARE = 0.5
#: Dampings tried between the least damped admissible decade and the next one (quarter decades).
REFINEMENTS = 3
#: Halvings of the most damped step tried when no damping is admissible (down to 2^-10 ~ 1e-3).
MAX_HALVINGS = 10


@dataclass(frozen=True)
class TrialContext:
    """What the step selection knows about the current trial ``j``.

    Attributes
    ----------
    model : SteppableModel
        GP dynamics trained on the last trials.
    x_measured : ndarray, shape (N+1, M)
        Measured states of the trial.
    u : ndarray, shape (N, R)
        Applied input.
    measured_output : ndarray, shape (N, O)
        ``y_j``.
    reference : ndarray, shape (N, O)
    output_matrix : ndarray, shape (O, M)
    input_limits : (low, high) or None
    """

    model: SteppableModel
    x_measured: np.ndarray
    u: np.ndarray
    measured_output: np.ndarray
    reference: np.ndarray
    output_matrix: np.ndarray
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]]


def expected_costs(
    trial: TrialContext, w_bar: np.ndarray, deltas: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expected weighted squared error of the next trial, and model novelty, per candidate.

    Candidates that leave the input limits are judged at their projection into the limits
    (the bounded step that is finally applied is close to it).

    Parameters
    ----------
    trial : TrialContext
    w_bar : ndarray, shape (O,)
        Output weights.
    deltas : ndarray, shape (K, N, R)
        Candidate steps.

    Returns
    -------
    costs : ndarray, shape (K,)
        ``J`` of the module notes (``inf`` where the prediction is not finite).
    mean_part : ndarray, shape (K,)
        The squared-error part alone (without variance), for diagnostics.
    novelty : ndarray, shape (K,)
        Largest ``var_f / sigma_f^2`` along the predicted trajectory (``inf`` if not finite).
    """
    candidates = trial.u[None] + deltas
    if trial.input_limits is not None:
        candidates = np.clip(candidates, trial.input_limits[0], trial.input_limits[1])
    with np.errstate(all="ignore"):  # a diverging candidate shows up as inf/nan, judged below
        states, a, _ = anchored_rollout(trial.model, trial.x_measured, trial.u, candidates - trial.u[None])
        states = np.where(np.isfinite(states), states, np.inf)
        finite = np.all(np.isfinite(states), axis=(1, 2)) & np.all(np.isfinite(a), axis=(1, 2, 3))
        safe_states = np.where(finite[:, None, None], states, trial.x_measured[None])
        safe_a = np.where(finite[:, None, None, None], a, 0.0)
        predicted_next = safe_states[:, 1:] @ trial.output_matrix.T
        mean_part = ((trial.reference[None] - predicted_next) ** 2 * w_bar).sum((1, 2))
        sampled = sampled_latent_variance(trial.model, safe_states, candidates)
        var = output_variance(trial.model, safe_states, candidates, safe_a, trial.output_matrix,
                              sampled=sampled)
        costs = mean_part + (var * w_bar).sum((1, 2))
        novelty = (sampled[1] / trial.model.prior_variances).max(axis=(1, 2))
    bad = ~finite | ~np.isfinite(costs) | ~np.isfinite(novelty)
    return np.where(bad, np.inf, costs), np.where(bad, np.inf, mean_part), np.where(bad, np.inf, novelty)


def trust_region_damping(
    trial: TrialContext, p: np.ndarray, w_bar: np.ndarray, s_bar: np.ndarray
) -> Tuple[float, float, np.ndarray, np.ndarray]:
    """Admissible step with the smallest expected next-trial error (see the module notes).

    Parameters
    ----------
    trial : TrialContext
    p : ndarray, shape (O N, R N)
        Lifted Jacobian at ``u``.
    w_bar, s_bar : ndarray
        Autonomous weights.

    Returns
    -------
    damping : float
        ``lambda`` of the chosen step.
    scale : float
        Its shortening factor (1, or ``2^-k`` when no full damped step is admissible).
    delta : ndarray, shape (N, R)
        Unconstrained chosen step, ``scale * delta(lambda)``.
    costs : ndarray, shape (K,)
        Expected cost of each candidate (decades, halvings, then any refinements), ``inf`` if
        not admissible.
    """
    error = trial.reference - trial.measured_output
    with np.errstate(all="ignore"):
        deltas = norm_optimal_deltas(p, error, w_bar, s_bar, DAMPINGS)
    # a degenerate model (non-finite or absurd P) must never let a non-finite step out
    deltas = np.where(np.all(np.isfinite(deltas), axis=(1, 2))[:, None, None], deltas, 0.0)
    halvings = 0.5 ** np.arange(1, MAX_HALVINGS + 1)
    candidates = np.concatenate([deltas, halvings[:, None, None] * deltas[-1][None]])
    dampings = np.concatenate([DAMPINGS, np.full(MAX_HALVINGS, DAMPINGS[-1])])
    scales = np.concatenate([np.ones(DAMPINGS.size), halvings])
    costs, _, novelty = expected_costs(trial, w_bar, candidates)
    admissible = novelty <= CONFIDENCE_SHARE
    first = int(np.argmax(admissible[:DAMPINGS.size])) if np.any(admissible[:DAMPINGS.size]) else 0
    if first > 0:
        # the region's edge lies between two decades: refine at quarter decades towards it
        finer = DAMPINGS[first] * 10.0 ** (-np.arange(1, REFINEMENTS + 1) / (REFINEMENTS + 1))
        with np.errstate(all="ignore"):
            extra = norm_optimal_deltas(p, error, w_bar, s_bar, finer)
        extra = np.where(np.all(np.isfinite(extra), axis=(1, 2))[:, None, None], extra, 0.0)
        extra_costs, _, extra_novelty = expected_costs(trial, w_bar, extra)
        candidates = np.concatenate([candidates, extra])
        dampings = np.concatenate([dampings, finer])
        scales = np.concatenate([scales, np.ones(finer.size)])
        costs = np.concatenate([costs, extra_costs])
        admissible = np.concatenate([admissible, extra_novelty <= CONFIDENCE_SHARE])
    if np.any(admissible):
        costs = np.where(admissible, costs, np.inf)
        best = int(np.argmin(costs))
    else:
        best = DAMPINGS.size + MAX_HALVINGS - 1  # the shortest step: new data next to the trial
        costs = np.full_like(costs, np.inf)
    return float(dampings[best]), float(scales[best]), candidates[best], costs


@dataclass
class TrustRegionReport(UpdateReport):
    """:class:`.UpdateReport` of the trust-region rule.

    Attributes
    ----------
    step_scale : float
        Shortening of the damped step (1, or ``2^-k`` when no damping's predicted trajectory
        stays where the GPs have data).
    """

    step_scale: float = 1.0


class TrustRegionRule(PaperRule):
    """One damped norm-optimal step whose ``lambda`` the GP's expected next-trial error picks,
    among the steps that stay where the GPs have data (see the module notes)."""

    name = "trust_region"

    def linearise(self, problem: LearningProblem, model: GPDynamicsModel,
                  trial: Trial) -> Tuple[np.ndarray, np.ndarray]:
        """``(y_hat, P)`` with ``P`` the GP linearised at the measured states."""
        y_hat, _ = rollout_with_operator(model, trial.x[0], trial.u, problem.output_matrix)
        return y_hat, measured_linear_operator(model, trial.x, trial.u, problem.output_matrix)

    def choose_step(self, problem: LearningProblem, model: GPDynamicsModel, trial: Trial,
                    p: np.ndarray, w_bar: np.ndarray, s_bar: np.ndarray):
        context = TrialContext(model, trial.x, trial.u, problem.output_of(trial.x),
                               problem.reference, problem.output_matrix, problem.input_limits)
        damping, scale, delta, _ = trust_region_damping(context, p, w_bar, s_bar)
        return damping, scale, delta, {"step_scale": scale}

    def make_report(self, damping, constrained, seconds, y_hat, extra) -> TrustRegionReport:
        return TrustRegionReport(damping, constrained, seconds, y_hat, **extra)
