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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .norm_optimal import norm_optimal_deltas
from .rollout import SteppableModel, anchored_rollout, output_variance

#: Candidate dampings: decades from 1e-6 to 1e1 (1 = paper step included).
DAMPINGS = 10.0 ** np.arange(-6.0, 1.01, 1.0)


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


def expected_costs(trial: TrialContext, w_bar: np.ndarray, deltas: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Expected weighted squared error of the next trial for each candidate step.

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
    mean_part : ndarray, shape (K,)
        The squared-error part alone (without variance), for diagnostics.
    """
    candidates = trial.u[None] + deltas
    if trial.input_limits is not None:
        candidates = np.clip(candidates, trial.input_limits[0], trial.input_limits[1])
    states, a, _ = anchored_rollout(trial.model, trial.x_measured, trial.u, candidates - trial.u[None])
    predicted_next = states[:, 1:] @ trial.output_matrix.T
    mean_part = ((trial.reference[None] - predicted_next) ** 2 * w_bar).sum((1, 2))
    var = output_variance(trial.model, states, candidates, a, trial.output_matrix)
    return mean_part + (var * w_bar).sum((1, 2)), mean_part


def trust_region_damping(
    trial: TrialContext, p: np.ndarray, w_bar: np.ndarray, s_bar: np.ndarray
) -> Tuple[float, np.ndarray, np.ndarray]:
    """Damping with the smallest expected next-trial error, and its unconstrained step.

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
    delta : ndarray, shape (N, R)
        Unconstrained step for that damping.
    costs : ndarray, shape (len(DAMPINGS),)
    """
    error = trial.reference - trial.measured_output
    deltas = norm_optimal_deltas(p, error, w_bar, s_bar, DAMPINGS)
    costs, _ = expected_costs(trial, w_bar, deltas)
    best = int(np.argmin(costs))
    return float(DAMPINGS[best]), deltas[best], costs
