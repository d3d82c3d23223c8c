"""Baselines for the randomised family: gains tuned once, on tuning members only.

A model-free baseline needs gains; on the family they are chosen once, on the first
:data:`TUNING_COUNT` tuning members (seeds 0..), and then used unchanged on every held-out
member (the held-out members are never looked at):

* PD-type ILC: the gain set with the lowest *median* final ``eps`` over the tuning members,
  searched on :data:`PD_ILC_FAMILY_GRID`. That grid is the fixed-motion grid's neighbourhood of
  its winners (``T_d = 1`` s, 12 Hz Q-filter, every gain scale, both acceleration times): the
  full 72-point grid costs 1080 trials per member, which at the family's sampling costs (RK4
  substeps up to 800 per sample with steep friction and backlash) did not fit the machine.
* PD feedback: joint-by-joint search over the fixed-motion grid (one sweep) of the *median*
  tracking ``||r - y|| / ||r - r[0]||`` over the tuning members.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ProcessPoolExecutor
from typing import Sequence

import numpy as np

from aimole_core import normalized_errors
from baselines import (PD_DERIVATIVE_TIME, PD_STIFFNESS, PdIlcGains,
                       pd_feedback, pd_type_ilc)
from plant_family import REFERENCE_NAME, SAMPLE_TIME, FamilyMember, tuning_members
from sim_scara import DEFAULT_ANGLE_NOISE, ScaraArm

TRIALS = 15
#: Tuning members the gains are chosen on (seeds 0 .. TUNING_COUNT - 1).
TUNING_COUNT = 4
#: The methods a family run uses by default (AI-MOLE and the two tuned baselines).
FAMILY_METHODS = ("aimole", "pd_ilc", "pd_feedback")
#: Variant name under which the family's gains are stored in the benchmark's JSON.
TUNING_NAME = "tuning family"
PD_ILC_FAMILY_GRID = tuple(PdIlcGains(scale, 1.0, acceleration, 12.0)
                           for scale, acceleration in itertools.product((0.01, 0.02, 0.04, 0.08),
                                                                        (0.15, 0.3)))


def _arm(member: FamilyMember) -> ScaraArm:
    return ScaraArm(member.params, SAMPLE_TIME, noise_std=member.noise_scale * DEFAULT_ANGLE_NOISE,
                    seed=member.seed)


def pd_ilc_final_eps(member: FamilyMember, gains: PdIlcGains) -> float:
    """Final ``eps`` of PD-type ILC with ``gains`` on a member (``inf`` if it diverged)."""
    limits = np.asarray(member.params.torque_limits)
    with np.errstate(all="ignore"):
        try:
            run = pd_type_ilc(_arm(member), member.reference, TRIALS, gains.gain_scale * limits,
                              gains, (-limits, limits))
        except ValueError:  # the simulated state left the finite range
            return float("inf")
    eps = normalized_errors(member.reference, run.outputs)
    return float(eps[-1]) if len(eps) == TRIALS and np.isfinite(eps[-1]) else float("inf")


def pd_feedback_error(member: FamilyMember, stiffness: Sequence[float],
                      damping: Sequence[float]) -> float:
    """Tracking ``||r - y|| / ||r - r[0]||`` of PD feedback on a member (``inf`` if unstable)."""
    reference = member.reference
    with np.errstate(all="ignore"):
        try:
            output = pd_feedback(_arm(member), reference, np.asarray(stiffness),
                                 np.asarray(damping))
        except ValueError:
            return float("inf")
    value = float(np.linalg.norm(reference - output) / np.linalg.norm(reference - reference[0]))
    return value if np.isfinite(value) else float("inf")


def tune_pd_ilc(tuning: Sequence[FamilyMember], pool) -> tuple:
    """The grid point of lowest median final ``eps`` over ``tuning``; also every median."""
    jobs = {(i, j): pool.submit(pd_ilc_final_eps, m, g)
            for i, g in enumerate(PD_ILC_FAMILY_GRID) for j, m in enumerate(tuning)}
    medians = [float(np.median([jobs[i, j].result() for j in range(len(tuning))]))
               for i in range(len(PD_ILC_FAMILY_GRID))]
    return PD_ILC_FAMILY_GRID[int(np.argmin(medians))], medians


def tune_pd_feedback(tuning: Sequence[FamilyMember], pool) -> tuple:
    """Joint-by-joint search (one sweep) of the median tracking error over ``tuning``."""
    pairs = list(itertools.product(PD_STIFFNESS, PD_DERIVATIVE_TIME))
    choice = [pairs[len(pairs) // 2]] * 2

    def score_all(selections):
        gains = [(np.array([k for k, _ in s]), np.array([k * t for k, t in s])) for s in selections]
        jobs = [[pool.submit(pd_feedback_error, m, k, d) for m in tuning] for k, d in gains]
        return [float(np.median([job.result() for job in row])) for row in jobs]

    best = score_all([choice])[0]
    for joint in range(2):
        candidates = [choice[:joint] + [pair] + choice[joint + 1:] for pair in pairs]
        scores = score_all(candidates)
        if min(scores) < best:
            best, choice = min(scores), candidates[int(np.argmin(scores))]
    stiffness = [k for k, _ in choice]
    return (stiffness, [k * t for k, t in choice]), best


def tune_family(members: Sequence[FamilyMember], methods: Sequence[str], tuned: dict,
                workers: int) -> dict:
    """Tuned gains for every member and baseline in ``methods``, keyed as the benchmark's.

    Gains already in ``tuned`` under ``(method, TUNING_NAME, REFERENCE_NAME)`` (from an earlier
    run's JSON) are reused; otherwise they are searched on the tuning members, in a pool of
    ``workers`` processes. The same gains go to every member.

    Returns
    -------
    dict
        ``{(method, name, REFERENCE_NAME): gains}`` for the shared key and every member.
    """
    out = {}
    needed = [m for m in ("pd_ilc", "pd_feedback") if m in methods]
    missing = [m for m in needed if (m, TUNING_NAME, REFERENCE_NAME) not in tuned]
    if missing:
        tuning = tuning_members(TUNING_COUNT)
        with ProcessPoolExecutor(max_workers=workers) as pool:
            if "pd_ilc" in missing:
                gains, medians = tune_pd_ilc(tuning, pool)
                print(f"tuned pd_ilc on {[m.name for m in tuning]}: {gains} (median final eps "
                      f"{min(medians):.3g}; grid medians {[round(x, 4) for x in medians]})",
                      flush=True)
                out[("pd_ilc", TUNING_NAME, REFERENCE_NAME)] = gains
            if "pd_feedback" in missing:
                gains, score = tune_pd_feedback(tuning, pool)
                print(f"tuned pd_feedback on {[m.name for m in tuning]}: {gains} (median "
                      f"tracking eps {score:.3g})", flush=True)
                out[("pd_feedback", TUNING_NAME, REFERENCE_NAME)] = gains
    for method in needed:
        gains = out.get((method, TUNING_NAME, REFERENCE_NAME),
                        tuned.get((method, TUNING_NAME, REFERENCE_NAME)))
        out.update({(method, m.name, REFERENCE_NAME): gains for m in members})
    return out
