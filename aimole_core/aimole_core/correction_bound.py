"""How far the feedback may move the input: a bound from the deviations the trials measured.

A feedback law (:class:`.FeedbackLaw`) corrects the feedforward by ``-K_n (x(n) - x_pred(n))``
per sample. The correction is an input change the model has not vetted, so the step rule
bounds it by its trust region (:meth:`.StepRule.feedback_bound`). That bound alone ties the
feedback's authority to how well the *feedforward* steps are predicted: under a disturbance
that differs every trial, trials keep coming out worse than predicted, the radius shrinks, and
the feedback is reined in exactly when it is needed (measured on the simulated SCARA with a
drifting heartbeat: the tip error grew from 0.2-0.4 mm on trial 10 to 6-13 mm on trial 15,
docs/BENCHMARKS.md).

The feedback's own record says how much correction the plant needs: on every trial that ran a
law, the correction the law *asked for* (before any bound) from the states measured,
:func:`demanded_correction`. Its spread over the trial, :data:`COVERAGE` times its RMS per
input (:func:`measured_bound`), is the deviation this plant shows under its disturbances. Like
a trust radius it grows at most by :data:`GROWTH` per trial over the bound the trial ran with
(a demand far beyond what was applied was never tried, e.g. a loop regulating to a prediction
the plant did not follow, measured: demands 500 times the bound on a family member). The
learner takes that record from the best trial so far, and only if that trial ran a law: a trial
whose correction made things worse never becomes the best one, so a loop that diverges on the
plant (its demand growing with its own action) cannot raise its authority by diverging. Nor
can it keep the authority an earlier law earned: a trial worse than the best before it whose
law asked for more than any admissible input (:func:`diverged`) clears the record
(:func:`recorded_bounds`), and the next laws run within the trust region's bound until a
law-run trial is the best again. Measured on a family member whose best trial ran a law (with
the first step anchored at the best probe, a variant): every later law regulated to a
prediction the plant did not follow, demanded 5,600-14,500 N m RMS, ran at that trial's
measured bound while the trust radius shrank to nothing, and twelve trials in a row ended at
eps 25-33; the feedforward alone gave 0.94. The demand's own bound is no test of divergence:
under a drifting disturbance a working law asks for more than it (0.35 N m RMS against 0.25),
and clearing the record there took the feedback's authority away (tip 0.31 -> 30.4 mm). The
bound of the next trial is the larger of the trust region's and the measured one
(:func:`correction_bound`).

The bound limits how far the law may push the input *beyond* the step and its anchor, not how
far it may take the step back: the law may always return the input to the anchor's
(:attr:`.FeedbackLaw.fallback_input`, :meth:`.StepRule.feedback_fallback`). A step the model
predicted well can fail on the plant (held-out member 1007 of the randomised family, trial 5:
predicted eps 0.017, 20.6 with the feedforward alone); the law then regulates the arm back
towards the prediction, which can need most of the step undone, per sample far beyond a bound
shared over the trial (there: a step change of up to 22.65 N m against a bound of 2.61 N m).
Beyond the anchor's input and the step's, a law that diverges stays within the bound.
"""

from __future__ import annotations

from typing import Dict, Mapping, Optional, Sequence

import numpy as np

from .feedback import FeedbackLaw

#: The measured bound covers this many standard deviations of the demanded correction (the
#: three-sigma rule: 99.7 % of the samples of a Gaussian deviation).
COVERAGE = 3.0
#: At most this factor over the bound a trial ran with, as the trust radius grows per trial
#: (:data:`.predictive_step.GROW_FACTOR`, Nocedal & Wright's doubling).
GROWTH = 2.0


def demanded_correction(law: FeedbackLaw, x_measured: np.ndarray) -> np.ndarray:
    """The correction ``-K_n (x(n) - x_pred(n))`` the law asked for on a trial, before any bound.

    Parameters
    ----------
    law : FeedbackLaw
        The law the trial ran.
    x_measured : ndarray, shape (N+1, M)
        The trial's measured states (row ``n`` the state the law saw at sample ``n``).

    Returns
    -------
    ndarray, shape (N, R)

    Raises
    ------
    ValueError
        If ``x_measured`` does not have the law's shape.
    """
    x = np.asarray(x_measured, dtype=float)
    if x.shape != law.states.shape:
        raise ValueError(f"x_measured must have shape {law.states.shape}, got {x.shape}")
    deviation = x[:-1] - law.states[:-1]
    return -np.einsum("nrm,nm->nr", law.gains, deviation)


def measured_bound(demand: np.ndarray, limit: Optional[np.ndarray] = None) -> np.ndarray:
    """:data:`COVERAGE` times the RMS over samples of a demanded correction, per input, at most
    :data:`GROWTH` times the bound the trial ran with.

    Parameters
    ----------
    demand : ndarray, shape (N, R)
        :func:`demanded_correction`.
    limit : ndarray, shape (R,), optional
        The trial's :attr:`.FeedbackLaw.correction_limit` (``None``: it ran unbounded).

    Returns
    -------
    ndarray, shape (R,)
        Finite and non-negative (non-finite samples are left out).
    """
    demand = np.asarray(demand, dtype=float)
    finite = np.where(np.isfinite(demand), demand, 0.0)
    bound = COVERAGE * np.sqrt(np.mean(finite**2, axis=0))
    if limit is not None:
        bound = np.minimum(bound, GROWTH * np.asarray(limit, dtype=float))
    return bound


def diverged(demand: np.ndarray, half_range: Optional[np.ndarray]) -> bool:
    """Whether a law asked, in RMS over the trial, for more than the input's half range on some
    input: no admissible input could have delivered it.

    A loop regulating to a prediction the plant does not follow asks for orders of magnitude
    more than any input (see the module notes); a law that regulates a disturbance, even one
    larger than its bound lets through, asks for a share of the range.

    Parameters
    ----------
    demand : ndarray, shape (N, R)
        :func:`demanded_correction`; a non-finite sample counts as beyond any range.
    half_range : ndarray, shape (R,), optional
        Half the width of the input limits per input (``None`` or infinite: never diverged).

    Returns
    -------
    bool
    """
    if half_range is None:
        return False
    demand = np.asarray(demand, dtype=float)
    finite = np.where(np.isfinite(demand), demand, np.inf)
    return bool(np.any(np.sqrt(np.mean(finite**2, axis=0)) > np.asarray(half_range, dtype=float)))


def recorded_bounds(bounds: Mapping[int, np.ndarray], trial_index: int, demand: np.ndarray,
                    limit: Optional[np.ndarray], half_range: Optional[np.ndarray],
                    failed: bool) -> Dict[int, np.ndarray]:
    """The record of measured bounds after a trial that ran a law.

    Parameters
    ----------
    bounds : mapping of int to ndarray, shape (R,)
        The record before the trial (0-based trial index to :func:`measured_bound`); unchanged.
    trial_index : int
        The trial's 0-based index.
    demand : ndarray, shape (N, R)
        Its :func:`demanded_correction`.
    limit : ndarray, shape (R,), optional
        Its law's :attr:`.FeedbackLaw.correction_limit`.
    half_range : ndarray, shape (R,), optional
        Half the width of the input limits (:func:`diverged`).
    failed : bool
        Whether the trial was worse than the best trial before it.

    Returns
    -------
    dict of int to ndarray
        Empty if the trial failed and its law :func:`diverged` (the authority earned before is
        not kept); otherwise the record with the trial's :func:`measured_bound` added.
    """
    if failed and diverged(demand, half_range):
        return {}
    return {**bounds, trial_index: measured_bound(demand, limit)}


def best_trial_bound(bounds: Mapping[int, np.ndarray],
                     errors: Sequence[float]) -> Optional[np.ndarray]:
    """The measured bound of the best trial so far (smallest normalised error), if it ran a law.

    Parameters
    ----------
    bounds : mapping of int to ndarray, shape (R,)
        :func:`measured_bound` per 0-based trial index that ran a law.
    errors : sequence of float
        ``eps`` of every trial so far, indexed like ``bounds``' keys.

    Returns
    -------
    ndarray, shape (R,), or None
        ``None`` if the best trial ran no law (a law whose trial was worse than a trial
        without one has shown no authority to keep; measured: the only law-run trial of a
        seed, at eps 2.4, otherwise kept its doubled bound on every later trial, eps 10).
    """
    if not len(errors):
        return None
    best = min(range(len(errors)), key=lambda k: (errors[k], k))
    return None if best not in bounds else np.asarray(bounds[best], dtype=float)


def correction_bound(trust_bound: Optional[np.ndarray],
                     measured: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The bound of the next trial's correction: the larger of the two, per input.

    Parameters
    ----------
    trust_bound : ndarray, shape (R,), or None
        The step rule's (:meth:`.StepRule.feedback_bound`); ``None``: the rule bounds nothing.
    measured : ndarray, shape (R,), or None
        :func:`measured_bound` of the best trial that ran a law; ``None`` before there is one.

    Returns
    -------
    ndarray, shape (R,), or None
        ``None`` (unbounded) only if the rule bounds nothing.
    """
    if trust_bound is None:
        return None
    if measured is None:
        return np.asarray(trust_bound, dtype=float)
    return np.maximum(np.asarray(trust_bound, dtype=float), np.asarray(measured, dtype=float))
