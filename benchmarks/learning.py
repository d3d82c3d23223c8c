"""Learning performance on the simulated SCARA: AI-MOLE against what a user could pick instead.

For every reference motion and seed (default simulator, measurement noise on) it runs

* AI-MOLE in its default (``predictive``) mode, in the ``trust_region`` mode and in paper
  mode, probes counted;
* AI-MOLE with the time-varying LQR feedback (``aimole_feedback``: default mode,
  ``feedback=True``; the arm applies the law every sample, the learner learns from the applied
  torques);
* the limit: norm-optimal ILC with the plant's true linearisation, same weights, started from
  the same first input as AI-MOLE (its first probe);
* PD-type ILC with a zero-phase Q-filter, gains grid-searched per reference (on seed 0);
* PD feedback (joint_trajectory_controller in effort mode), gains tuned joint by joint on a
  grid per reference (on seed 0);

prints one table (median and worst over seeds) with the wall time of every job, writes a plot of
all learning curves and a JSON file with every figure and, for AI-MOLE, per-trial diagnostics
(probe count, damping ``lambda``, input-limit activity, GP prediction error, hyperparameters at
their bounds, saturated samples). ``--sweep`` runs the robustness variants (AI-MOLE default mode);
``--disturbances`` runs the default plant, a repeating heartbeat at the needle tip and a
non-repeating one (:data:`HEARTBEAT`, :data:`DRIFT`) with the methods given, the baselines with
the default plant's tuned gains.

Usage (from the repository root)::

    PYTHONPATH=aimole_core:scara_task:sim_scara:benchmarks .venv/bin/python benchmarks/learning.py
    ... benchmarks/learning.py --seeds 1 --methods aimole paper --references reach_and_inject
    ... benchmarks/learning.py --sweep --seeds 1
    ... benchmarks/learning.py --family --members 10 --targets
    ... benchmarks/learning.py --disturbances --seeds 3 --methods aimole aimole_feedback pd_ilc \
        pd_feedback --tuned-from docs/benchmarks/fixed.json --tag feedback

``--family`` runs the held-out members of the randomised plant family (``plant_family.py``),
with the baselines' gains tuned once on tuning members (``family_baselines.py``); ``--targets``
adds the table of issue 10's targets (``targets.py``) for whatever the tables show. Every run
records its per-trial tip RMS and maximum and its noise floor (``trial_records.py``).
"""

from __future__ import annotations

import one_blas_thread  # noqa: E402,F401  (before numpy: one BLAS thread)

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from aimole_core import AIMOLE, normalized_errors  # noqa: E402
from aimole_core.gaussian_process import default_bounds  # noqa: E402
from aimole_core.rollout import anchored_rollout, rollout  # noqa: E402
from baselines import (PdIlcGains, pd_feedback, pd_type_ilc,  # noqa: E402
                       true_model_ilc, tune_pd_feedback, tune_pd_type_ilc)
from scara_task import reference_motions, tip_distance_mm  # noqa: E402
from sim_scara import OUTPUT_MATRIX, ScaraArm, ScaraParams  # noqa: E402
from sim_scara.measurement import DEFAULT_ANGLE_NOISE  # noqa: E402
from family_baselines import FAMILY_METHODS, tune_family  # noqa: E402
from plant_family import (REFERENCE_NAME, family_group, held_out_members,  # noqa: E402
                          tuning_members)
from targets import group_runs, targets_table, verdict_table  # noqa: E402
from trial_records import trial_records  # noqa: E402
from pinned_kernels import kernels  # noqa: E402

SAMPLE_TIME = 0.01
TRIALS = 15
METHODS = ("aimole", "aimole_feedback", "trust_region", "paper", "true_model", "pd_ilc",
           "pd_feedback")
LABELS = {
    "aimole": "AI-MOLE (default: predictive mode)",
    "aimole_feedback": "AI-MOLE with LQR feedback",
    "trust_region": "AI-MOLE (trust-region mode)",
    "paper": "AI-MOLE (paper mode)",
    "true_model": "NO-ILC, true linearisation",
    "pd_ilc": "PD-type ILC, tuned gains",
    "pd_feedback": "PD feedback, tuned gains",
}
#: A hyperparameter within this distance (in log units) of a bound counts as "at the bound".
AT_BOUND_LOG = 1e-3


@dataclass(frozen=True)
class Variant:
    """A plant configuration of the robustness sweep."""

    name: str
    params: ScaraParams
    noise_scale: float = 1.0
    duration: float | None = None


def variants() -> list:
    """The default plant and the robustness variants of the sweep."""
    base = ScaraParams()
    return [
        Variant("default", base),
        Variant("payload +50 %", base.replace(payload_mass=1.5 * base.payload_mass)),
        Variant("friction x2", base.replace(
            viscous_friction=tuple(2 * f for f in base.viscous_friction),
            coulomb_friction=tuple(2 * f for f in base.coulomb_friction))),
        Variant("noise x5", base, noise_scale=5.0),
        Variant("backlash + elastic load", base.replace(backlash=5e-4, elastic_payload=True)),
        Variant("1 s trials", base, duration=1.0),
        Variant("6 s trials", base, duration=6.0),
    ]


#: Heartbeat at the needle tip: 2 N peak ("a few newtons"), 1.2 beats per second.
HEARTBEAT = dict(heartbeat_force=2.0, heartbeat_rate=1.2)
#: The non-repeating version: each trial its own phase (0.25 cycles std) and rate (10 % std),
#: plus white torque noise on the links (0.2 and 0.1 N m, a tenth of the Coulomb friction).
DRIFT = dict(heartbeat_phase_jitter=0.25, heartbeat_rate_jitter=0.1, torque_noise=(0.2, 0.1))


def disturbance_variants() -> list:
    """The default plant and the two disturbed ones of the feedback rows (issue 14)."""
    base = ScaraParams()
    return [
        Variant("default", base),
        Variant("repeating disturbance", base.replace(**HEARTBEAT)),
        Variant("non-repeating disturbance", base.replace(**HEARTBEAT, **DRIFT)),
    ]


def make_arm(variant: Variant, seed: int) -> ScaraArm:
    """Fresh simulated arm of a variant (measurement noise scaled by the variant)."""
    return ScaraArm(variant.params, SAMPLE_TIME, noise_std=variant.noise_scale * DEFAULT_ANGLE_NOISE,
                    seed=seed)


def reference_of(variant: Variant, reference_name: str) -> np.ndarray:
    """The named reference motion for the variant's trial length (a family member's own motion)."""
    if getattr(variant, "reference", None) is not None:
        return variant.reference
    return reference_motions(SAMPLE_TIME, variant.duration)[reference_name]


def torque_box(params: ScaraParams) -> tuple:
    """The motors' torque limits as the learner's input limits."""
    limits = np.asarray(params.torque_limits)
    return -limits, limits


def summarise(eps: np.ndarray, output: np.ndarray, reference: np.ndarray, params: ScaraParams) -> dict:
    """Figures of one learning run (trial numbers 1-based, ``None`` if never reached)."""
    def first(threshold: float):
        hits = np.flatnonzero(eps <= threshold)
        return int(hits[0]) + 1 if hits.size else None

    def at(trial: int):
        return float(eps[trial - 1]) if len(eps) >= trial else None

    tip = tip_distance_mm(reference, output, params)
    return {
        "eps": [float(e) for e in eps],
        "to_0.2": first(0.2),
        "to_0.02": first(0.02),
        "eps5": at(5), "eps10": at(10), "eps15": at(15),
        "tip_rms_mm": float(np.sqrt(np.mean(tip ** 2))),
        "tip_max_mm": float(tip.max()),
        "non_monotonic": int(np.count_nonzero(np.diff(eps) > 0)),
        "eps_max": float(np.max(eps)),
    }


def hyperparameters_at_bounds(model) -> list:
    """Per state GP: names of the log-hyperparameters sitting at a bound."""
    flagged = []
    for gp in model.gps:
        theta = gp.hyperparameters.to_log()
        bounds = default_bounds(theta.size - 2) if gp.bounds is None else np.asarray(gp.bounds)
        names = [f"l{i}" for i in range(theta.size - 2)] + ["signal", "noise"]
        at = (theta - bounds[:, 0] < AT_BOUND_LOG) | (bounds[:, 1] - theta < AT_BOUND_LOG)
        flagged.append([name + ("_low" if theta[i] - bounds[i, 0] < AT_BOUND_LOG else "_high")
                        for i, name in enumerate(names) if at[i]])
    return flagged


def predicted_output(model, x: np.ndarray, u: np.ndarray, u_next: np.ndarray, report,
                     mode: str) -> np.ndarray:
    """The model's prediction of the next trial's output under ``u_next``.

    The improved mode's own rule where the core has it (the deviation from the measured trial
    propagated through the GP, :func:`aimole_core.rollout.anchored_rollout`); otherwise, and in
    paper mode, the measured output plus the change of the open-loop GP roll-out.
    """
    output_matrix = OUTPUT_MATRIX
    if getattr(report, "predicted_next_output", None) is not None:
        return report.predicted_next_output  # the predictive mode's own prediction
    if mode != "paper":
        states, _, _ = anchored_rollout(model, x, u, (u_next - u)[None])
        return states[0, 1:] @ output_matrix.T
    states, _, _ = rollout(model, x[0], u_next[None])
    return x[1:] @ output_matrix.T + states[0, 1:] @ output_matrix.T - report.predicted_output


def run_aimole(variant: Variant, reference_name: str, seed: int, mode: str | None,
               feedback: bool = False) -> dict:
    """One AI-MOLE run (the loop of ``aimole_core.learn``) with per-trial diagnostics."""
    reference = reference_of(variant, reference_name)
    arm = make_arm(variant, seed)
    learner = AIMOLE(reference, arm.output_matrix, SAMPLE_TIME,
                     input_limits=torque_box(variant.params), mode=mode, seed=seed,
                     feedback=feedback)
    outputs, diagnostics, predicted_next = [], [], None
    for trial in range(TRIALS):
        u, law = learner.next_input(), learner.feedback_law
        phase = learner.phase
        x = arm.run_trial(u, feedback=law)
        applied = arm.last_applied_input
        outputs.append(learner.output_of(x))
        error_norm = float(np.linalg.norm(reference - outputs[-1]))
        record = {"trial": trial + 1, "phase": phase, "saturated_samples": arm.saturation_count,
                  "u_peak": np.abs(applied).max(0).tolist(), "error_norm": error_norm}
        if feedback:
            tip = tip_distance_mm(reference, outputs[-1], variant.params)
            record.update(tip_rms_mm=float(np.sqrt(np.mean(tip**2))), tip_max_mm=float(tip.max()),
                          feedback_refusal=learner.feedback_refusal if phase == "learning" else None)
            if law is not None:
                record.update(feedback=True, spectral_radius=law.spectral_radius,
                              transient_gain=law.transient_gain, horizon=law.horizon,
                              margin=law.margin, gain_max=np.abs(law.gains).max((0, 2)).tolist(),
                              feedback_rms=float(np.sqrt(np.mean((applied - u) ** 2))))
        if predicted_next is not None:
            # what the model that chose this input expected its error to be
            record["predicted_error_norm"] = float(np.linalg.norm(reference - predicted_next))
        learner.observe(applied if feedback else u, x)
        report, predicted_next = learner.last_report, None
        if learner.phase == "learning" and report is not None and trial < TRIALS - 1:
            u_next = learner.next_input()
            predicted_next = predicted_output(learner.model, x, u, u_next, report, learner.mode)
            record.update(
                damping_next=report.damping, constrained_next=report.constrained,
                step_norm=float(np.linalg.norm(u_next - u)),
                fit_s=report.seconds.get("fit"),
                model_error_ratio=float(np.linalg.norm(report.predicted_output - outputs[-1])
                                        / error_norm),
                gp_noise_variance=learner.model.noise_variances.tolist(),
                at_bounds=hyperparameters_at_bounds(learner.model))
            if getattr(report, "trust_radius", None) is not None:
                record.update(trust_radius=report.trust_radius, anchor=report.anchor,
                              ratio=report.ratio)
        diagnostics.append(record)
    eps = np.asarray(learner.normalized_errors)
    figures = summarise(eps, outputs[-1], reference, variant.params)
    figures.update(trial_records(outputs, reference, variant.params, arm.noise_std,
                                 float(np.linalg.norm(reference - outputs[0]))))
    if feedback:
        figures["tip_rms_mm_at_10"] = diagnostics[9]["tip_rms_mm"] if TRIALS >= 10 else None
        figures["tip_max_mm_at_10"] = diagnostics[9]["tip_max_mm"] if TRIALS >= 10 else None
    figures["probes"] = sum(d["phase"] == "probing" for d in diagnostics)
    figures["trials"] = diagnostics
    figures["mode"] = learner.mode
    return figures


def first_aimole_input(reference: np.ndarray, params: ScaraParams, seed: int) -> np.ndarray:
    """The first input AI-MOLE applies (its first probe): the fair start for the limit."""
    return AIMOLE(reference, ScaraArm(params).output_matrix, SAMPLE_TIME,
                  input_limits=torque_box(params), seed=seed).next_input()


def run_true_model(variant: Variant, reference_name: str, seed: int) -> dict:
    """Norm-optimal ILC with the true plant linearisation, started from AI-MOLE's first probe."""
    reference = reference_of(variant, reference_name)
    arm = make_arm(variant, seed)
    u0 = first_aimole_input(reference, variant.params, seed)
    run = true_model_ilc(arm, reference, TRIALS, torque_box(variant.params), initial_input=u0)
    figures = summarise(np.asarray(normalized_errors(reference, run.outputs)), run.outputs[-1],
                        reference, variant.params)
    figures.update(trial_records(run.outputs, reference, variant.params, arm.noise_std,
                                 float(np.linalg.norm(reference - run.outputs[0]))))
    return figures


def run_pd_ilc(variant: Variant, reference_name: str, seed: int, gains: PdIlcGains) -> dict:
    """PD-type ILC with gains tuned beforehand (on seed 0)."""
    reference = reference_of(variant, reference_name)
    arm = make_arm(variant, seed)
    limits = np.asarray(variant.params.torque_limits)
    run = pd_type_ilc(arm, reference, TRIALS, gains.gain_scale * limits, gains,
                      torque_box(variant.params))
    figures = summarise(np.asarray(normalized_errors(reference, run.outputs)), run.outputs[-1], reference,
                        variant.params)
    figures.update(trial_records(run.outputs, reference, variant.params, arm.noise_std,
                                 float(np.linalg.norm(reference - run.outputs[0]))))
    figures["gains"] = asdict(gains)
    return figures


def run_pd_feedback(variant: Variant, reference_name: str, seed: int, gains: tuple) -> dict:
    """PD feedback tracking with the gains tuned beforehand (on seed 0); one trial, no learning.

    Its ``eps`` is ``||r - y|| / ||r - r[0]||``: the error relative to an arm left at rest,
    which is what AI-MOLE's first (small probe) trial measures.
    """
    reference = reference_of(variant, reference_name)
    stiffness, damping = (np.asarray(g) for g in gains)
    arm = make_arm(variant, seed)
    output = pd_feedback(arm, reference, stiffness, damping)
    rest = np.linalg.norm(reference - reference[0])
    eps = np.array([np.linalg.norm(reference - output) / rest])
    figures = summarise(eps, output, reference, variant.params)
    figures.update(trial_records([output], reference, variant.params, arm.noise_std, float(rest)))
    figures["gains"] = {"stiffness": stiffness.tolist(), "damping": damping.tolist()}
    return figures


def tune_job(method: str, variant: Variant, reference_name: str):
    """Grid-search a baseline's gains for one reference on seed 0's plant."""
    reference = reference_of(variant, reference_name)
    if method == "pd_ilc":
        gains, _ = tune_pd_type_ilc(lambda: make_arm(variant, 0), reference, TRIALS,
                                    np.asarray(variant.params.torque_limits),
                                    input_limits=torque_box(variant.params))
        return gains
    stiffness, damping, _ = tune_pd_feedback(lambda: make_arm(variant, 0), reference)
    return stiffness.tolist(), damping.tolist()


def run_job(method: str, variant: Variant, reference_name: str, seed: int, tuned) -> dict:
    """One (method, variant, reference, seed) run, timed."""
    start = time.perf_counter()
    if method in ("aimole", "trust_region", "paper"):
        figures = run_aimole(variant, reference_name, seed, None if method == "aimole" else method)
    elif method == "aimole_feedback":
        figures = run_aimole(variant, reference_name, seed, None, feedback=True)
    elif method == "true_model":
        figures = run_true_model(variant, reference_name, seed)
    elif method == "pd_ilc":
        figures = run_pd_ilc(variant, reference_name, seed, tuned)
    elif method == "pd_feedback":
        figures = run_pd_feedback(variant, reference_name, seed, tuned)
    else:
        raise ValueError(f"unknown method {method!r}")
    figures["wall_s"] = time.perf_counter() - start
    figures["aimole_core_sha256"] = CORE_AT_IMPORT
    return figures


def _fmt(values: list) -> str:
    """'median / worst' of a figure over seeds; 'never' where a run did not reach it."""
    present = [v for v in values if v is not None]
    if not present:
        return "never"
    worst = "never" if len(present) < len(values) else f"{max(present):.3g}"
    return f"{np.median(present):.3g} / {worst}"


COLUMNS = ("to_0.2", "to_0.02", "eps5", "eps10", "eps15", "tip_rms_mm", "tip_max_mm",
           "non_monotonic", "eps_max")


def table(results: dict, variant_name: str, methods, references) -> str:
    """Markdown table, median / worst over seeds, with the mean wall time per run."""
    header = ("| method | reference | seeds | trials to eps<=0.2 | trials to eps<=0.02 | eps@5 "
              "| eps@10 | eps@15 | tip RMS mm @15 | tip max mm @15 | non-monotonic steps "
              "| max eps | probes | wall s/run |")
    lines = [header, "|" + "---|" * 14]
    for method in methods:
        for reference_name in references:
            runs = [r for (m, v, ref, _), r in sorted(results.items())
                    if m == method and v == variant_name and ref == reference_name]
            if not runs:
                continue
            cells = [_fmt([r.get(key, max(r["eps"]) if key == "eps_max" else None) for r in runs])
                     for key in COLUMNS]
            if method == "pd_feedback":  # one tracking figure, no trials: eps shown under @15
                tracking = _fmt([r["eps"][0] for r in runs])
                cells = ["-", "-", "-", "-", tracking, cells[5], cells[6], "-", "-"]
            probes = _fmt([r["probes"] for r in runs]) if "probes" in runs[0] else "-"
            wall = f"{np.mean([r['wall_s'] for r in runs]):.0f}"
            lines.append(f"| {LABELS[method]} | {reference_name} | {len(runs)} | "
                         + " | ".join(cells) + f" | {probes} | {wall} |")
    return "\n".join(lines)


def feedback_summary(results: dict, variant_name: str, references) -> str:
    """Per reference: tip error on trial 10 and the laws' stability figures over every run."""
    lines = ["| reference | seeds | tip RMS mm @10 | tip max mm @10 | laws sent | laws refused "
             "| max spectral radius (model) | max transient gain | max gain N m/rad | horizons |",
             "|" + "---|" * 10]
    for reference_name in references:
        runs = [r for (m, v, ref, _), r in sorted(results.items())
                if m == "aimole_feedback" and v == variant_name and ref == reference_name]
        if not runs:
            continue
        trials = [t for r in runs for t in r["trials"]]
        laws = [t for t in trials if t.get("feedback")]
        refused = [t for t in trials if t.get("feedback_refusal")]
        radius = max((t["spectral_radius"] for t in laws), default=float("nan"))
        transient = max((t["transient_gain"] for t in laws), default=float("nan"))
        gain = max((max(t["gain_max"]) for t in laws), default=float("nan"))
        horizons = sorted({t["horizon"] for t in laws})
        lines.append(f"| {reference_name} | {len(runs)} | {_fmt([r.get('tip_rms_mm_at_10') for r in runs])} "
                     f"| {_fmt([r.get('tip_max_mm_at_10') for r in runs])} | {len(laws)} "
                     f"| {len(refused)} | {radius:.4f} | {transient:.3g} | {gain:.4g} | {horizons} |")
    return "\n".join(lines)


#: Panels per row when each variant has one reference (the family's members): a grid instead
#: of one column of 20 panels.
PANELS_PER_ROW = 4


def plot_curves(results: dict, variant_names, methods, references, path: Path) -> None:
    """All learning curves (log axis): one row per variant, one panel per reference; with one
    reference (a family's members) the variants' panels fill rows of :data:`PANELS_PER_ROW`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {method: f"C{i}" for i, method in enumerate(METHODS)}  # one colour per method
    panels = [(variant, reference) for variant in variant_names for reference in references]
    columns = len(references) if len(references) > 1 else min(PANELS_PER_ROW, len(panels))
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5 * columns, 3.6 * rows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, (variant_name, reference_name) in zip(axes.flat, panels):
        for method in methods:
            runs = [r for (m, v, ref, _), r in sorted(results.items())
                    if m == method and v == variant_name and ref == reference_name]
            for i, run in enumerate(runs):
                eps = run["eps"]
                label = LABELS[method] if i == 0 else None
                if method == "pd_feedback":
                    ax.axhline(eps[0], color=colours[method], ls="--", lw=1, label=label)
                else:
                    ax.semilogy(np.arange(1, len(eps) + 1), eps, color=colours[method],
                                lw=1, alpha=0.8, label=label, marker=".")
        ax.axhline(0.2, color="grey", lw=0.5)
        ax.axhline(0.02, color="grey", lw=0.5)
        ax.set_yscale("log")
        ax.set_title(f"{reference_name} ({variant_name})", fontsize=9)
        ax.set_xlabel("trial")
        ax.set_ylabel("normalised error eps")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def core_fingerprint() -> str:
    """SHA-256 (first 12 hex digits) of the aimole_core sources the run imported."""
    import hashlib

    import aimole_core

    digest = hashlib.sha256()
    for path in sorted(Path(aimole_core.__file__).parent.glob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def load_results(paths) -> tuple:
    """Results and tuned gains of earlier runs (their JSON files), later files winning."""
    results, tuned = {}, {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        run = data.pop("_run", {})
        for key, value in data.items():
            value.setdefault("aimole_core_sha256", run.get("aimole_core_sha256", "unrecorded"))
            method, variant, reference_name, seed = key.split(" | ")
            results[(method, variant, reference_name, int(seed))] = value
        for key, value in run.get("tuned", {}).items():
            method, variant, reference_name = key.split(" | ")
            tuned[(method, variant, reference_name)] = (
                PdIlcGains(**value) if method == "pd_ilc" else tuple(value))
    return results, tuned


def run_all(chosen, references, methods, seeds, workers: int, tuned: dict) -> dict:
    """Every job on a process pool; baselines are tuned first unless ``tuned`` has their gains."""
    start = time.perf_counter()
    results = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        tuning = {pool.submit(tune_job, m, v, ref): (m, v.name, ref) for v in chosen
                  for ref in references for m in methods
                  if m in ("pd_ilc", "pd_feedback") and (m, v.name, ref) not in tuned}
        pending = {pool.submit(run_job, m, v, ref, s, tuned.get((m, v.name, ref))):
                   (m, v.name, ref, s) for v in chosen for ref in references for m in methods
                   if m not in ("pd_ilc", "pd_feedback") or (m, v.name, ref) in tuned
                   for s in getattr(v, "seeds", seeds)}  # a family member has its own seed
        total = len(pending) + len(tuning) * len(seeds)
        while tuning or pending:
            done = next(as_completed(list(tuning) + list(pending)))
            elapsed = time.perf_counter() - start
            if done in tuning:
                key = tuning.pop(done)
                tuned[key] = done.result()
                print(f"[{elapsed:6.0f} s] tuned {key[0]} for {key[2]} on seed 0: {tuned[key]}",
                      flush=True)
                variant = next(v for v in chosen if v.name == key[1])
                pending.update({pool.submit(run_job, key[0], variant, key[2], s, tuned[key]):
                                (key[0], key[1], key[2], s)
                                for s in getattr(variant, "seeds", seeds)})
                continue
            key = pending.pop(done)
            figures = results[key] = done.result()
            print(f"[{elapsed:6.0f} s] {len(results)}/{total} {key[1]} {key[2]} {key[0]} seed "
                  f"{key[3]}: eps@15 {figures['eps15']} tip RMS {figures['tip_rms_mm']:.3f} mm "
                  f"({figures['wall_s']:.0f} s)", flush=True)
    return results


def print_targets(results: dict, methods) -> None:
    """The targets table of issue 10 and, per AI-MOLE method run, its pass/fail lines."""
    def group_of(variant: str, reference: str) -> str:
        family = family_group(variant)
        return family or (reference if variant == "default" else f"{variant}: {reference}")

    groups = group_runs({k: r for k, r in results.items() if k[0] in methods}, group_of)
    print("\n### Targets of issue 10: median / worst over seeds (family: over members)\n")
    print(targets_table(groups, LABELS, methods))
    for method in methods:
        if method in ("aimole", "trust_region", "paper") or method.startswith("aimole"):
            print(f"\n{verdict_table(groups, method, LABELS.get(method, method))}")


#: The core this process imported (workers fork from it): stamped on every result.
CORE_AT_IMPORT = core_fingerprint()


def main(argv=None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds per reference (5); 0: no runs, tables from --merge only")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first..first+S-1 (0)")
    parser.add_argument("--references", nargs="+", default=None,
                        choices=list(reference_motions(SAMPLE_TIME)), help="default: all three")
    parser.add_argument("--methods", nargs="+", default=None, choices=METHODS,
                        help=f"default: all; with --family {' '.join(FAMILY_METHODS)}")
    parser.add_argument("--sweep", action="store_true",
                        help="robustness variants (not the default plant), AI-MOLE default mode")
    parser.add_argument("--variants", nargs="+", default=None,
                        help="with --sweep or --disturbances: names of the variants to run "
                             "(default: all)")
    parser.add_argument("--disturbances", action="store_true",
                        help="the default plant, the repeating and the non-repeating disturbance "
                             "(the feedback rows); baselines reuse the default plant's gains")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--output", type=Path, default=Path("docs/benchmarks"))
    parser.add_argument("--tag", default=None, help="file stem (default: learning / sweep)")
    parser.add_argument("--tuned-from", nargs="+", type=Path, default=[],
                        help="JSON files of earlier runs whose tuned baseline gains to reuse")
    parser.add_argument("--reuse-tuned", nargs="+", default=["pd_ilc", "pd_feedback"],
                        choices=["pd_ilc", "pd_feedback"],
                        help="which baselines' gains --tuned-from supplies (default both)")
    parser.add_argument("--merge", nargs="+", type=Path, default=[],
                        help="JSON files of earlier runs to include in the table and plot")
    parser.add_argument("--family", action="store_true",
                        help="held-out members of the randomised family (plant_family.py), "
                             "baselines tuned on tuning members only (family_baselines.py)")
    parser.add_argument("--members", type=int, default=10,
                        help="with --family: held-out members 1000..1000+K-1, K <= 40 (10)")
    parser.add_argument("--tuning-members", action="store_true",
                        help="with --family: the tuning members 0..K-1 instead (exploring design "
                             "constants; never report these)")
    parser.add_argument("--targets", action="store_true",
                        help="print the targets table of issue 10 for every run in the tables")
    args = parser.parse_args(argv)
    if args.seeds < 0 or args.first_seed < 0 or args.workers < 1:
        parser.error("--seeds and --first-seed must be >= 0, --workers positive")

    references = args.references or list(reference_motions(SAMPLE_TIME))
    if args.sweep:
        chosen = [v for v in variants()[1:] if args.variants is None or v.name in args.variants]
        if not chosen:
            parser.error(f"no variant among {[v.name for v in variants()[1:]]}")
        methods = ["aimole"]
    elif args.family:
        pick = tuning_members if args.tuning_members else held_out_members
        chosen, references = pick(args.members), [REFERENCE_NAME]
        methods = args.methods or list(FAMILY_METHODS)
    elif args.disturbances:
        chosen = [v for v in disturbance_variants() if args.variants is None or v.name in args.variants]
        if not chosen:
            parser.error(f"no variant among {[v.name for v in disturbance_variants()]}")
        methods = args.methods or list(METHODS)
    else:
        chosen, methods = variants()[:1], args.methods or list(METHODS)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    # --seeds 0 runs nothing (tables from --merge only), with --family too
    runs_wanted = args.seeds > 0
    if args.family:
        seeds = [member.seed for member in chosen]  # each member runs on its own seed
    args.output.mkdir(parents=True, exist_ok=True)
    _, tuned = load_results(args.tuned_from)
    tuned = {key: gains for key, gains in tuned.items() if key[0] in args.reuse_tuned}
    if args.disturbances:  # a user tunes once on the rig; the disturbances come on top
        tuned.update({(m, v.name, ref): gains for (m, variant, ref), gains in list(tuned.items())
                      if variant == "default" for v in chosen})
    merged, merged_tuned = load_results(args.merge)
    fingerprint = CORE_AT_IMPORT
    print(f"aimole_core sources {fingerprint}; {kernels()}; {args.workers} workers; "
          f"seeds {list(seeds)}", flush=True)
    start = time.perf_counter()
    if args.family:
        for member in chosen:
            print(member.describe(), flush=True)
        if runs_wanted:
            tuned.update(tune_family(chosen, methods, tuned, args.workers))
            print(f"[{time.perf_counter() - start:6.0f} s] family baselines tuned", flush=True)
    results = run_all(chosen, references, methods, seeds, args.workers, tuned) if runs_wanted else {}
    elapsed = time.perf_counter() - start
    new_keys = set(results)
    results = {**merged, **results}
    tuned = {**merged_tuned, **tuned}

    stem = args.tag or ("sweep" if args.sweep else "family" if args.family else "learning")
    names = [v.name for v in chosen]
    cores = sorted({r.get("aimole_core_sha256", "unrecorded") for r in results.values()})
    if len(cores) > 1:
        print(f"WARNING: the table mixes results of different aimole_core sources {cores}")
    for name in names:
        seeds_seen = sorted({k[3] for k in results if k[1] == name})
        print(f"\n### {name}: median / worst over seeds {seeds_seen}; aimole_core {cores}\n")
        print(table(results, name, methods, references))
        if "aimole_feedback" in methods:
            print(f"\nfeedback laws ({name}):\n")
            print(feedback_summary(results, name, references))
    for key, gains in sorted(tuned.items()):
        if key[1] in names and key[0] in methods:
            print(f"\ntuned {key[0]} gains for {key[2]} ({key[1]}): {gains}")
    if args.targets:
        print_targets({k: r for k, r in results.items() if k[1] in names}, methods)
    serialisable = {" | ".join(map(str, key)): value for key, value in sorted(results.items())}
    serialisable["_run"] = {"aimole_core_sha256": fingerprint, "wall_s": elapsed,
                            "workers": args.workers, "argv": sys.argv[1:] if argv is None else argv,
                            "computed_here": sorted(" | ".join(map(str, k)) for k in new_keys),
                            "tuned": {" | ".join(k): v if isinstance(v, tuple) else asdict(v)
                                      for k, v in sorted(tuned.items())}}
    if args.family:
        serialisable["_run"]["family"] = {m.name: m.describe() for m in chosen}
    # the figures first: a failing plot must not lose minutes of runs
    (args.output / f"{stem}.json").write_text(json.dumps(serialisable, indent=1))
    plot_curves(results, names, methods, references, args.output / f"{stem}_curves.png")
    print(f"\naimole_core sources {fingerprint}; wall time {elapsed:.0f} s with {args.workers} "
          f"workers; wrote {args.output / f'{stem}_curves.png'} and {args.output / f'{stem}.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
