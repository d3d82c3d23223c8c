"""Learning performance on the simulated SCARA: AI-MOLE against what a user could pick instead.

For every reference motion and seed (default simulator, measurement noise on) it runs

* AI-MOLE in paper mode and in the improved (default) mode, probe trials counted;
* the limit: norm-optimal ILC with the plant's true linearisation, same weights, started from
  the same first input as AI-MOLE;
* PD-type ILC with a zero-phase Q-filter, gains grid-searched per reference (on seed 0);
* PD feedback (joint_trajectory_controller in effort mode), gains grid-searched per reference;

and prints one table (median and worst over seeds) and writes a plot of all learning curves and
a JSON file with every figure. ``--sweep`` runs the robustness variants with the same defaults.

Usage::

    python benchmarks/learning.py                       # 3 references x 5 seeds, all methods
    python benchmarks/learning.py --sweep               # robustness sweep (improved mode)
    python benchmarks/learning.py --seeds 1 --methods aimole
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from aimole_core import AIMOLE, learn  # noqa: E402
from baselines import (Run, normalized_errors, pd_type_ilc, true_model_ilc,  # noqa: E402
                       tune_pd_feedback, tune_pd_type_ilc)
from sim_scara import ScaraArm, ScaraParams, forward_kinematics, reference_motions  # noqa: E402

SAMPLE_TIME = 0.01
TRIALS = 15
METHODS = ("aimole", "paper", "true_model", "pd_ilc", "pd_feedback")
LABELS = {
    "aimole": "AI-MOLE (default mode)",
    "paper": "AI-MOLE (paper mode)",
    "true_model": "NO-ILC, true linearisation",
    "pd_ilc": "PD-type ILC, tuned gains",
    "pd_feedback": "PD feedback, tuned gains",
}


@dataclass(frozen=True)
class Variant:
    """A plant configuration of the robustness sweep."""

    name: str
    params: ScaraParams
    noise_scale: float = 1.0
    duration: float | None = None


def variants() -> list[Variant]:
    """The default plant and the robustness variants of the sweep."""
    base = ScaraParams()
    return [
        Variant("default", base),
        Variant("payload +50 %", base.replace(payload_mass=1.5 * base.payload_mass)),
        Variant("friction x2", base.replace(
            viscous_friction=tuple(2 * f for f in base.viscous_friction),
            coulomb_friction=tuple(2 * f for f in base.coulomb_friction))),
        Variant("noise x5", base, noise_scale=5.0),
        Variant("backlash + elastic load", base.replace(backlash=2e-4, elastic_payload=True)),
        Variant("1 s trials", base, duration=1.0),
        Variant("6 s trials", base, duration=6.0),
    ]


def make_arm(variant: Variant, seed: int) -> ScaraArm:
    """Fresh simulated arm of a variant; noise default scaled by the variant."""
    from sim_scara.measurement import DEFAULT_ANGLE_NOISE

    return ScaraArm(variant.params, SAMPLE_TIME, noise_std=variant.noise_scale * DEFAULT_ANGLE_NOISE,
                    seed=seed)


def torque_box(params: ScaraParams) -> tuple[np.ndarray, np.ndarray]:
    """The motors' torque limits as the learner's input limits."""
    limits = np.asarray(params.torque_limits)
    return -limits, limits


def tip_errors_mm(output: np.ndarray, reference: np.ndarray, params: ScaraParams) -> np.ndarray:
    """Needle-tip position error per sample (mm)."""
    difference = forward_kinematics(output, params) - forward_kinematics(reference, params)
    return 1e3 * np.linalg.norm(difference, axis=1)


def summarise(eps: np.ndarray, output: np.ndarray, reference: np.ndarray,
              params: ScaraParams) -> dict:
    """Figures of one learning run (trial numbers are 1-based, ``None`` if never reached)."""
    def first(threshold: float):
        hits = np.flatnonzero(eps <= threshold)
        return int(hits[0]) + 1 if hits.size else None

    def at(trial: int):
        return float(eps[trial - 1]) if len(eps) >= trial else None

    tip = tip_errors_mm(output, reference, params)
    return {
        "eps": [float(e) for e in eps],
        "to_0.2": first(0.2),
        "to_0.02": first(0.02),
        "eps5": at(5), "eps10": at(10), "eps15": at(15),
        "tip_rms_mm": float(np.sqrt(np.mean(tip ** 2))),
        "tip_max_mm": float(tip.max()),
        "non_monotonic": int(np.count_nonzero(np.diff(eps) > 0)),
    }


def run_aimole(variant: Variant, reference_name: str, seed: int, mode: str | None) -> dict:
    """One AI-MOLE learning run."""
    reference = reference_motions(SAMPLE_TIME, variant.duration)[reference_name]
    arm = make_arm(variant, seed)
    start = time.perf_counter()
    result = learn(arm, reference, arm.output_matrix, SAMPLE_TIME, trials=TRIALS,
                   input_limits=torque_box(variant.params), mode=mode, seed=seed)
    figures = summarise(np.asarray(result.normalized_errors), result.outputs[-1], reference,
                        variant.params)
    figures["wall_s"] = time.perf_counter() - start
    figures["mode"] = result.mode
    return figures


def first_aimole_input(reference: np.ndarray, params: ScaraParams, seed: int) -> np.ndarray:
    """The first input AI-MOLE applies (its first probe), for a fair start of the limit."""
    return AIMOLE(reference, ScaraArm(params).output_matrix, SAMPLE_TIME,
                  input_limits=torque_box(params), seed=seed).next_input()


def run_true_model(variant: Variant, reference_name: str, seed: int) -> dict:
    """Norm-optimal ILC with the true plant linearisation, started from AI-MOLE's first probe."""
    reference = reference_motions(SAMPLE_TIME, variant.duration)[reference_name]
    arm = make_arm(variant, seed)
    u0 = first_aimole_input(reference, variant.params, seed)
    run = true_model_ilc(arm, reference, TRIALS, torque_box(variant.params), initial_input=u0)
    return summarise(normalized_errors(run, reference), run.outputs[-1], reference, variant.params)


def run_pd_ilc(variant: Variant, reference_name: str, seed: int, gains) -> dict:
    """PD-type ILC with gains tuned beforehand (on seed 0)."""
    reference = reference_motions(SAMPLE_TIME, variant.duration)[reference_name]
    arm = make_arm(variant, seed)
    gain = gains.gain_scale * np.asarray(variant.params.torque_limits)
    run: Run = pd_type_ilc(arm, reference, TRIALS, gain, gains.derivative_time, gains.cutoff_hz)
    eps = normalized_errors(run, reference)
    figures = summarise(eps, run.outputs[-1], reference, variant.params)
    figures["gains"] = gains.__dict__
    return figures


def tune_pd_ilc_for(variant: Variant, reference_name: str):
    """Grid-search the PD-type ILC gains for one reference (seed 0)."""
    reference = reference_motions(SAMPLE_TIME, variant.duration)[reference_name]
    gains, _ = tune_pd_type_ilc(lambda: make_arm(variant, 0), reference, TRIALS)
    return gains


def run_pd_feedback(variant: Variant, reference_name: str, seed: int) -> dict:
    """PD feedback tracking with the best grid gains (tuned on this seed's plant)."""
    reference = reference_motions(SAMPLE_TIME, variant.duration)[reference_name]
    (scale, derivative_time), output = tune_pd_feedback(lambda: make_arm(variant, seed), reference)
    rest = np.linalg.norm(reference - np.asarray(reference[0]))  # error of an arm left at rest
    eps = np.array([np.linalg.norm(reference - output) / rest])
    figures = summarise(eps, output, reference, variant.params)
    figures["gains"] = {"stiffness_scale": scale, "derivative_time": derivative_time}
    return figures


def _job(job: tuple) -> tuple:
    method, variant, reference_name, seed, extra = job
    if method == "aimole":
        return job[:4], run_aimole(variant, reference_name, seed, None)
    if method == "paper":
        return job[:4], run_aimole(variant, reference_name, seed, "paper")
    if method == "true_model":
        return job[:4], run_true_model(variant, reference_name, seed)
    if method == "pd_ilc":
        return job[:4], run_pd_ilc(variant, reference_name, seed, extra)
    if method == "pd_feedback":
        return job[:4], run_pd_feedback(variant, reference_name, seed)
    raise ValueError(f"unknown method {method!r}")


def _fmt(values: list, worst) -> str:
    """'median / worst' of a figure over seeds; '-' where a run never reached it."""
    present = [v for v in values if v is not None]
    if not present:
        return "-"
    if len(present) < len(values):
        return f"{np.median(present):.3g} / never"
    return f"{np.median(present):.3g} / {worst(present):.3g}"


COLUMNS = (("to_0.2", max), ("to_0.02", max), ("eps5", max), ("eps10", max), ("eps15", max),
           ("tip_rms_mm", max), ("tip_max_mm", max), ("non_monotonic", max))


def table(results: dict, variant_name: str, methods, references) -> str:
    """Markdown table, median / worst over seeds."""
    header = ("| method | reference | trials to eps<=0.2 | trials to eps<=0.02 | eps@5 | eps@10 "
              "| eps@15 | tip RMS mm @15 | tip max mm @15 | non-monotonic steps |")
    lines = [header, "|" + "---|" * 10]
    for method in methods:
        for reference_name in references:
            runs = [r for (m, v, ref, _), r in results.items()
                    if m == method and v == variant_name and ref == reference_name]
            if not runs:
                continue
            cells = [_fmt([r[key] for r in runs], worst) for key, worst in COLUMNS]
            if method == "pd_feedback":  # a single tracking figure, no trials
                cells = ["-", "-", "-", "-", cells[4], cells[5], cells[6], "-"]
            lines.append(f"| {LABELS[method]} | {reference_name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_curves(results: dict, variant_name: str, methods, references, path: Path) -> None:
    """All learning curves (log axis), one panel per reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = dict(zip(METHODS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")))
    fig, axes = plt.subplots(1, len(references), figsize=(5 * len(references), 4), squeeze=False)
    for ax, reference_name in zip(axes[0], references):
        for method in methods:
            runs = [r for (m, v, ref, _), r in results.items()
                    if m == method and v == variant_name and ref == reference_name]
            for i, run in enumerate(runs):
                eps = run["eps"]
                label = LABELS[method] if i == 0 else None
                if method == "pd_feedback":
                    ax.axhline(eps[0], color=colours[method], ls="--", lw=1, label=label)
                else:
                    ax.semilogy(np.arange(1, len(eps) + 1), eps, color=colours[method], lw=1,
                                alpha=0.8, label=label, marker=".")
        ax.axhline(0.2, color="grey", lw=0.5)
        ax.axhline(0.02, color="grey", lw=0.5)
        ax.set_title(f"{reference_name} ({variant_name})")
        ax.set_xlabel("trial")
        ax.set_ylabel("normalised error eps")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per reference (default 5)")
    parser.add_argument("--references", nargs="+", default=None, help="default: all three")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--sweep", action="store_true",
                        help="robustness sweep: every variant, AI-MOLE default mode only")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--output", type=Path, default=Path("docs/benchmarks"))
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one BLAS thread per worker process

    references = args.references or list(reference_motions(SAMPLE_TIME))
    chosen_variants = variants() if args.sweep else variants()[:1]
    methods = ["aimole"] if args.sweep else args.methods
    seeds = range(args.seeds)
    args.output.mkdir(parents=True, exist_ok=True)

    tuned = {}
    if "pd_ilc" in methods:
        print("tuning PD-type ILC gains by grid search (seed 0) ...", flush=True)
        for reference_name in references:
            tuned[reference_name] = tune_pd_ilc_for(chosen_variants[0], reference_name)
            print(f"  {reference_name}: {tuned[reference_name]}", flush=True)
    jobs = [(m, v, ref, s, tuned.get(ref)) for v in chosen_variants for ref in references
            for m in methods for s in seeds]
    results = {}
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for done, (key, figures) in enumerate(pool.map(_job, jobs), 1):
            method, variant, reference_name, seed = key
            results[(method, variant.name, reference_name, seed)] = figures
            print(f"[{done}/{len(jobs)} {time.perf_counter() - start:6.0f} s] {variant.name} "
                  f"{reference_name} {method} seed {seed}: eps15 {figures['eps15']} "
                  f"tip RMS {figures['tip_rms_mm']:.3f} mm", flush=True)

    stem = "sweep" if args.sweep else "learning"
    for variant in chosen_variants:
        print(f"\n### {variant.name} (median / worst over {args.seeds} seeds)\n")
        print(table(results, variant.name, methods, references))
    plot_curves(results, chosen_variants[0].name, methods, references,
                args.output / f"{stem}_curves.png")
    serialisable = {" | ".join(map(str, key)): value for key, value in results.items()}
    (args.output / f"{stem}.json").write_text(json.dumps(serialisable, indent=1))
    print(f"\nwrote {args.output / f'{stem}_curves.png'} and {args.output / f'{stem}.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
