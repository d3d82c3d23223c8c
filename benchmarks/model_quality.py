"""Quality of the default learner's GP model along real learning runs, measured directly.

For every learning step of a default-mode AI-MOLE run (torque limits passed, as
``learning.run_aimole`` does; 15 trials, measurement noise on) the model the learner fitted
after trial ``j`` and the input ``u_{j+1}`` it proposed are judged on the trial ``j+1`` that
followed:

* *whole-trial ratio*: ``||y_meas(j+1) - y_pred(j+1)|| / ||y_meas(j+1) - y_anchor||``, with
  ``y_pred`` the rule's own anchored prediction (``learning.predicted_output``) and
  ``y_anchor`` the measured output of the trial the step started from (``report.anchor``):
  0 is a perfect prediction, 1 is no better than predicting no change; next to it the ratio
  ``rho`` of measured to predicted reduction that the rule recorded for that step;
* *one-step errors*: the model's mean prediction of ``x(n+1)`` from the measured
  ``(x(n), u(n))`` of trial ``j+1`` against the measured ``x(n+1)``, as RMS per state relative
  to the RMS of the measured increments ``x(n+1) - x(n)`` of that state, over the whole trial
  and, for the velocities, separately on the samples near zero speed (``|qdot| <``
  :data:`NEAR_ZERO_FACTOR` times the arm's friction velocity scale) and away from it, next to
  the measurement noise over the same RMS increment (what no model can predict).

The model judged is ``AIMOLE.model``, the one whose roll-out chose the step: on a step the rule
computed with the model's linear part alone (``linear_only`` in its report) that linear part.

Plants: the default arm, the same without Coulomb friction and the same with a friction
velocity scale of 0.2 rad/s, on the three fixed motions with noise and learner seeds 20-22
(not the benchmark's reporting seeds 0-9), plus tuning members of the randomised family (their
own motions and seeds). It prints one line per finished run and a table per (variant, motion),
and writes every per-trial figure to a JSON file.

Usage (from the repository root)::

    PYTHONPATH=aimole_core:scara_task:sim_scara:benchmarks .venv/bin/python \\
        benchmarks/model_quality.py --output /tmp/model_quality.json
"""

from __future__ import annotations

import one_blas_thread  # noqa: E402,F401  (before numpy: one BLAS thread)

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Dict, Iterable, List, Optional, Sequence, Tuple  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from aimole_core import AIMOLE  # noqa: E402
from learning import (SAMPLE_TIME, TRIALS, Variant, make_arm, predicted_output,  # noqa: E402
                      reference_of, torque_box)
from plant_family import REFERENCE_NAME, member  # noqa: E402
from sim_scara import ScaraParams  # noqa: E402

#: The fixed motions.
REFERENCES = ("workspace_sweep", "reach_and_inject", "fast_small_circles")
#: Noise and learner seeds of the fixed motions (0-9 are the benchmark's reporting seeds).
SEEDS = (20, 21, 22)
#: Family tuning members measured (default variant only: each is its own plant).
MEMBERS = (0, 1, 2, 3, 4, 5)
#: "Near zero speed": ``|qdot|`` below this multiple of the friction velocity scale.
NEAR_ZERO_FACTOR = 2.0
#: Predicted trials (1-based) of the table's early and late windows.
EARLY, LATE = (3, 6), (10, 15)
#: Indices of the positions and velocities in the SCARA state ``[alpha, beta, alpha_dot, beta_dot]``.
POSITIONS, VELOCITIES = (0, 1), (2, 3)


def plant_variants() -> List[Variant]:
    """The default arm, the same without Coulomb friction, the same with a smoother law."""
    base = ScaraParams()
    return [
        Variant("default", base),
        Variant("no Coulomb friction", base.replace(coulomb_friction=(0.0, 0.0))),
        Variant("friction velocity 0.2 rad/s", base.replace(friction_velocity=0.2)),
    ]


def whole_trial_ratio(measured: np.ndarray, predicted: np.ndarray, anchor: np.ndarray) -> float:
    """``||measured - predicted|| / ||measured - anchor||``: 0 exact, 1 as good as "no change".

    Parameters
    ----------
    measured : ndarray, shape (N, O)
        Measured output of the trial the step produced.
    predicted : ndarray, shape (N, O)
        The model's prediction of that output.
    anchor : ndarray, shape (N, O)
        Measured output of the trial the step started from.

    Returns
    -------
    float
        ``inf`` if the trial repeated the anchor exactly but the prediction did not, ``nan``
        if both are exact.
    """
    error = float(np.linalg.norm(measured - predicted))
    change = float(np.linalg.norm(measured - anchor))
    if change == 0.0:
        return float("nan") if error == 0.0 else float("inf")
    return error / change


def one_step_prediction(model, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The model's mean of ``x(n+1)`` from every measured ``(x(n), u(n))``.

    Parameters
    ----------
    model : aimole_core.GPDynamicsModel
        Any model with ``step(x, u) -> (x_next, a, b)`` on batches.
    x : ndarray, shape (N+1, M)
        Measured states of a trial.
    u : ndarray, shape (N, R)
        Its input.

    Returns
    -------
    ndarray, shape (N, M)
        Row ``n`` predicts ``x[n+1]``.
    """
    return model.step(x[:-1], u)[0]


def relative_rms(errors: np.ndarray, increments: np.ndarray,
                 mask: Optional[np.ndarray] = None) -> np.ndarray:
    """Per column: RMS of ``errors`` over RMS of ``increments``, on the rows ``mask`` selects.

    Parameters
    ----------
    errors, increments : ndarray, shape (N, K)
    mask : ndarray of bool, shape (N, K), optional
        Samples counted per column (all if omitted).

    Returns
    -------
    ndarray, shape (K,)
        ``nan`` for a column with no sample selected or zero increments.
    """
    if mask is None:
        mask = np.ones(errors.shape, dtype=bool)
    counts = mask.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        error_ms = np.where(mask, errors**2, 0.0).sum(axis=0) / counts
        increment_ms = np.where(mask, increments**2, 0.0).sum(axis=0) / counts
        ratio = np.sqrt(error_ms / increment_ms)
    return np.where((counts > 0) & (increment_ms > 0.0), ratio, np.nan)


def near_zero_speed(velocities: np.ndarray, friction_velocity: float) -> np.ndarray:
    """Samples whose speed is below :data:`NEAR_ZERO_FACTOR` times ``friction_velocity``.

    Parameters
    ----------
    velocities : ndarray, shape (N, J)
        Measured joint velocities (rad/s) at the samples the predictions start from.
    friction_velocity : float
        Velocity scale of the arm's Coulomb law (rad/s).

    Returns
    -------
    ndarray of bool, shape (N, J)
    """
    return np.abs(velocities) < NEAR_ZERO_FACTOR * friction_velocity


def one_step_figures(model, x: np.ndarray, u: np.ndarray, friction_velocity: float,
                     noise_std: np.ndarray) -> Dict[str, list]:
    """One-step relative errors of ``model`` on one measured trial.

    Parameters
    ----------
    model : aimole_core.GPDynamicsModel
    x : ndarray, shape (N+1, M)
        Measured states, ``[positions; velocities]`` as :data:`POSITIONS`, :data:`VELOCITIES`.
    u : ndarray, shape (N, R)
    friction_velocity : float
        Velocity scale (rad/s) that separates "near zero speed" (:func:`near_zero_speed`).
    noise_std : ndarray, shape (M,)
        Measurement noise per state: the scale of what no model can predict.

    Returns
    -------
    dict
        ``all`` (per state), ``velocity_near`` and ``velocity_away`` (per velocity state):
        :func:`relative_rms`; ``noise`` (per state): ``noise_std`` over the RMS increment;
        ``near_share``: fraction of samples near zero speed per joint.
    """
    errors = one_step_prediction(model, x, u) - x[1:]
    increments = np.diff(x, axis=0)
    velocity = list(VELOCITIES)
    near = near_zero_speed(x[:-1, velocity], friction_velocity)
    return {
        "all": relative_rms(errors, increments).tolist(),
        "velocity_near": relative_rms(errors[:, velocity], increments[:, velocity], near).tolist(),
        "velocity_away": relative_rms(errors[:, velocity], increments[:, velocity], ~near).tolist(),
        "noise": relative_rms(np.broadcast_to(noise_std, increments.shape), increments).tolist(),
        "near_share": near.mean(axis=0).tolist(),
    }


def measure_run(variant: Variant, reference_name: str, seed: int) -> dict:
    """One default-mode learning run with the model judged on every trial it predicted.

    Parameters
    ----------
    variant : learning.Variant or plant_family.FamilyMember
    reference_name : str
    seed : int
        Noise and learner seed.

    Returns
    -------
    dict
        ``eps`` (per trial) and ``steps``: one record per learning step, keyed by the 1-based
        trial it predicted (``whole_trial_ratio``, ``rho``, ``one_step``, ``anchor_trial``,
        ``linear_only``).
    """
    reference = reference_of(variant, reference_name)
    arm = make_arm(variant, seed)
    learner = AIMOLE(reference, arm.output_matrix, SAMPLE_TIME,
                     input_limits=torque_box(variant.params), seed=seed)
    outputs: List[np.ndarray] = []
    steps: List[dict] = []
    pending = None  # (model, prediction, anchor index, linear_only) of the step being tried
    for trial in range(TRIALS):
        u = learner.next_input()
        x = arm.run_trial(u)
        outputs.append(learner.output_of(x))
        learner.observe(u, x)
        report = learner.last_report
        if pending is not None:
            model, prediction, anchor, linear_only = pending
            steps.append({
                "trial": trial + 1,
                "anchor_trial": anchor + 1,
                "whole_trial_ratio": whole_trial_ratio(outputs[-1], prediction, outputs[anchor]),
                "rho": float(report.ratio),
                "linear_only": linear_only,
                "one_step": one_step_figures(model, x, u, variant.params.friction_velocity,
                                             arm.noise_std),
            })
        pending = None
        if learner.phase == "learning" and trial < TRIALS - 1:
            u_next = learner.next_input()
            pending = (learner.model,
                       predicted_output(learner.model, x, u, u_next, report, learner.mode),
                       report.anchor, bool(getattr(report, "linear_only", False)))
    return {"eps": [float(e) for e in learner.normalized_errors], "steps": steps}


def jobs(variant_names: Sequence[str], references: Sequence[str], seeds: Sequence[int],
         member_seeds: Sequence[int]) -> List[Tuple[object, str, int]]:
    """The (variant or member, reference name, seed) of every run, fixed motions first.

    Parameters
    ----------
    variant_names : sequence of str
        Names among :func:`plant_variants`.
    references : sequence of str
    seeds : sequence of int
    member_seeds : sequence of int
        Family members (their own motion and seed, default variant only).

    Raises
    ------
    ValueError
        If a variant name is unknown.
    """
    known = {v.name: v for v in plant_variants()}
    unknown = [name for name in variant_names if name not in known]
    if unknown:
        raise ValueError(f"unknown variants {unknown}; known: {list(known)}")
    fixed = [(known[name], ref, seed) for name in variant_names for ref in references
             for seed in seeds]
    family = [(m, REFERENCE_NAME, m.seed) for m in (member(s) for s in member_seeds)]
    return fixed + family


def window_values(runs: Iterable[dict], key: str, window: Optional[Tuple[int, int]] = None) -> np.ndarray:
    """Every step's ``key`` whose predicted trial lies in ``window`` (inclusive), over runs.

    Parameters
    ----------
    runs : iterable of dict
        Results of :func:`measure_run`.
    key : str
        A scalar field of a step record.
    window : (first, last), optional
        1-based trial numbers; every step if omitted.
    """
    return np.array([step[key] for run in runs for step in run["steps"]
                     if window is None or window[0] <= step["trial"] <= window[1]], dtype=float)


def one_step_values(runs: Iterable[dict], part: str, index: int) -> np.ndarray:
    """Every step's one-step relative error ``part[index]`` (``nan`` dropped), over runs.

    Parameters
    ----------
    runs : iterable of dict
    part : str
        ``"all"``, ``"noise"``, ``"velocity_near"`` or ``"velocity_away"`` (see
        :func:`one_step_figures`).
    index : int
        State (``all``, ``noise``) or velocity state (the others).
    """
    values = np.array([step["one_step"][part][index] for run in runs for step in run["steps"]],
                      dtype=float)
    return values[np.isfinite(values)]


def median_text(values: np.ndarray) -> str:
    """Median of finite-or-infinite values (``nan`` dropped) to 3 significant digits, ``-`` if none.

    Parameters
    ----------
    values : ndarray
    """
    values = values[~np.isnan(values)]
    return f"{np.median(values):.3g}" if values.size else "-"


def table_row(variant: str, reference: str, runs: Sequence[dict]) -> List[str]:
    """Cells of one (variant, motion) row: medians over the runs' steps (and runs for eps@15).

    Parameters
    ----------
    variant, reference : str
    runs : sequence of dict
        Results of :func:`measure_run` of that variant and motion.
    """
    def pair(part: str, indices: Sequence[int]) -> str:
        return " / ".join(median_text(one_step_values(runs, part, i)) for i in indices)

    return [
        variant, reference, str(len(runs)),
        median_text(window_values(runs, "whole_trial_ratio", EARLY)),
        median_text(window_values(runs, "whole_trial_ratio", LATE)),
        median_text(window_values(runs, "rho")),
        pair("all", POSITIONS),
        pair("all", VELOCITIES),
        pair("velocity_near", (0, 1)),
        pair("velocity_away", (0, 1)),
        pair("noise", VELOCITIES),
        str(int(window_values(runs, "linear_only").sum())),
        median_text(np.array([run["eps"][-1] for run in runs])),
    ]


HEADER = ["variant", "motion", "runs", f"whole-trial ratio, trials {EARLY[0]}-{EARLY[1]}",
          f"whole-trial ratio, trials {LATE[0]}-{LATE[1]}", "rho",
          "1-step pos j1 / j2", "1-step vel j1 / j2", "1-step vel near 0 j1 / j2",
          "1-step vel away j1 / j2", "vel noise / increment j1 / j2", "linear-only steps",
          "eps@15"]


def markdown_table(rows: Sequence[Sequence[str]]) -> str:
    """A markdown table with :data:`HEADER`.

    Parameters
    ----------
    rows : sequence of sequence of str
    """
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def group_results(results: Sequence[dict]) -> Dict[Tuple[str, str], List[dict]]:
    """Results grouped by (variant, reference), in first-seen order; family members as one group.

    Parameters
    ----------
    results : sequence of dict
        Records with ``variant``, ``reference`` and ``family`` fields.
    """
    groups: Dict[Tuple[str, str], List[dict]] = {}
    for result in results:
        key = ("default (family tuning members)", REFERENCE_NAME) if result["family"] \
            else (result["variant"], result["reference"])
        groups.setdefault(key, []).append(result)
    return groups


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    """Command-line options.

    Parameters
    ----------
    argv : sequence of str, optional
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS),
                        help="noise and learner seeds of the fixed motions")
    parser.add_argument("--variants", nargs="+", default=[v.name for v in plant_variants()],
                        help="plant variants of the fixed motions")
    parser.add_argument("--references", nargs="+", default=list(REFERENCES),
                        help="fixed motions (none: --references with no names)")
    parser.add_argument("--members", type=int, nargs="*", default=list(MEMBERS),
                        help="family tuning member seeds (default variant only)")
    parser.add_argument("--output", type=Path, default=None,
                        help="JSON file for every per-trial figure (rewritten after each run)")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Run the measurement, print progress and the table, write the JSON."""
    args = parse_args(argv)
    todo = jobs(args.variants, args.references, args.seeds, args.members)
    results: List[dict] = []
    start = time.perf_counter()
    for k, (variant, reference, seed) in enumerate(todo, 1):
        run_start = time.perf_counter()
        figures = measure_run(variant, reference, seed)
        wall = time.perf_counter() - run_start
        results.append({"variant": variant.name, "reference": reference, "seed": seed,
                        "family": variant.name.startswith("tuning"), "wall_s": wall, **figures})
        print(f"[{time.perf_counter() - start:6.0f} s] {k}/{len(todo)} {variant.name} {reference} "
              f"seed {seed}: eps@15 {figures['eps'][-1]:.3g}, median whole-trial ratio "
              f"{median_text(window_values([figures], 'whole_trial_ratio'))} ({wall:.0f} s)",
              flush=True)
        if args.output is not None:
            args.output.parent.mkdir(parents=True, exist_ok=True)
            args.output.write_text(json.dumps({"near_zero_factor": NEAR_ZERO_FACTOR,
                                               "runs": results}, indent=1))
    rows = [table_row(v, r, runs) for (v, r), runs in group_results(results).items()]
    print()
    print(markdown_table(rows))
    total = time.perf_counter() - start
    print(f"\nwall time {total:.0f} s, one process"
          + (f"; wrote {args.output}" if args.output is not None else ""))


if __name__ == "__main__":
    main()
