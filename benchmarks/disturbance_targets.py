"""Issue 14's targets from stored runs: the feedback learner's tip error with and without a disturbance.

Reads benchmark result files (``learning.py`` JSON) holding a learner's runs on the undisturbed
plant (variant ``default``) and on the disturbed ones, and prints per reference and disturbance:

* the undisturbed tip RMS and maximum at trial 10 (median / worst over seeds) and how many seeds
  are within 0.1 mm RMS and 0.5 mm maximum there (the issue asks every seed, by trial 10);
* the disturbed tip RMS at trials 10 and 15 (median / worst), the ratio of its median to the
  undisturbed median of the same seeds and the range of the ratios seed by seed (the issue asks
  at most 2x);
* the baselines' disturbed tip RMS medians at the same trials, and whether the learner's median
  is below every one of them at both trials;
* trials above eps 1.5, disturbed and not.

Usage (from the repository root)::

    PYTHONPATH=benchmarks .venv/bin/python benchmarks/disturbance_targets.py \\
        docs/benchmarks/fixed.json docs/benchmarks/disturbances.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from targets import TIP_MAX_TARGET_MM, TIP_RMS_TARGET_MM, WILD_EPS, value_at, wild_trials

UNDISTURBED = "default"
#: The trial by which issue 14 asks for the sub-millimetre tip, and the last trial.
TRIALS = (10, 15)


def runs_by_seed(results: Mapping, method: str, variant: str, reference: str) -> dict:
    """``{seed: run}`` of one method, variant and reference in a result file's mapping."""
    runs = {}
    for key, run in results.items():
        if key.startswith("_"):
            continue
        m, v, r, seed = key.split(" | ")
        if (m, v, r) == (method, variant, reference):
            runs[int(seed)] = run
    return runs


def tip_at(run: Mapping, trial: int, kind: str = "rms") -> Optional[float]:
    """Tip RMS (``kind="rms"``) or maximum (``"max"``) of a run at ``trial`` (1-based), mm.

    A one-trial run (PD feedback: no learning) has its trial at every trial (:func:`.value_at`).
    """
    return value_at(run[f"tip_{kind}_mm_per_trial"], trial)


def seed_ratios(disturbed: Mapping[int, Mapping], undisturbed: Mapping[int, Mapping],
                trial: int) -> list:
    """Disturbed over undisturbed tip RMS at ``trial``, per seed both runs have, in seed order."""
    return [tip_at(disturbed[s], trial) / tip_at(undisturbed[s], trial)
            for s in sorted(set(disturbed) & set(undisturbed))]


def within_tip_targets(runs: Sequence[Mapping], trial: int) -> int:
    """How many runs are within the tip RMS and maximum targets at ``trial``."""
    return sum(tip_at(r, trial) <= TIP_RMS_TARGET_MM and tip_at(r, trial, "max") <= TIP_MAX_TARGET_MM
               for r in runs)


def _median(runs: Mapping[int, Mapping], trial: int, kind: str = "rms") -> Optional[float]:
    values = [tip_at(r, trial, kind) for r in runs.values()]
    return float(np.median(values)) if values else None


def report(results: Mapping, method: str, baselines: Sequence[str]) -> str:
    """The lines printed for every reference and disturbance in ``results``."""
    keys = [k.split(" | ") for k in results if not k.startswith("_")]
    references = sorted({r for m, v, r, s in keys if m == method})
    disturbances = sorted({v for m, v, r, s in keys if m == method and v != UNDISTURBED})
    lines = []
    for reference in references:
        plain = runs_by_seed(results, method, UNDISTURBED, reference)
        if not plain:
            continue
        rms10 = [tip_at(r, 10) for r in plain.values()]
        max10 = [tip_at(r, 10, "max") for r in plain.values()]
        wild = sum(wild_trials(r["eps"]) for r in plain.values())
        lines.append(f"{reference}, no disturbance, {len(plain)} seeds: trial 10 tip RMS "
                     f"{np.median(rms10):.3g} / {max(rms10):.3g} mm, max {np.median(max10):.3g} / "
                     f"{max(max10):.3g} mm (median / worst); within {TIP_RMS_TARGET_MM:g} / "
                     f"{TIP_MAX_TARGET_MM:g} mm at trial 10: {within_tip_targets(plain.values(), 10)}"
                     f" of {len(plain)}; trials above eps {WILD_EPS:g}: {wild}")
        for variant in disturbances:
            shaken = runs_by_seed(results, method, variant, reference)
            if not shaken:
                continue
            wild = sum(wild_trials(r["eps"]) for r in shaken.values())
            parts = []
            for trial in TRIALS:
                ratios = seed_ratios(shaken, plain, trial)
                median = _median(shaken, trial)
                worst = max(tip_at(r, trial) for r in shaken.values())
                rival = {b: _median(runs_by_seed(results, b, variant, reference), trial)
                         for b in baselines}
                rival = {b: v for b, v in rival.items() if v is not None}
                beaten = all(median < v for v in rival.values()) if rival else None
                same_seeds = {s: plain[s] for s in shaken if s in plain}
                parts.append(
                    f"trial {trial}: {median:.3g} / {worst:.3g} mm, {median / _median(same_seeds, trial):.2g}x "
                    f"the same seeds' undisturbed median (per seed {min(ratios):.2g}-{max(ratios):.2g}x)"
                    + "".join(f", {b} {v:.3g}" for b, v in rival.items())
                    + ("" if beaten is None else f", better than every baseline: {'yes' if beaten else 'no'}"))
            lines.append(f"{reference}, {variant}, {len(shaken)} seeds: tip RMS " + "; ".join(parts)
                         + f"; trials above eps {WILD_EPS:g}: {wild}")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path,
                        help="result files (later files win for the same run)")
    parser.add_argument("--method", default="aimole_feedback")
    parser.add_argument("--baselines", nargs="*", default=["pd_feedback", "pd_ilc"])
    args = parser.parse_args(argv)
    results = {}
    for path in args.results:
        data = json.loads(path.read_text())
        data.pop("_run", None)
        results.update(data)
    print(report(results, args.method, args.baselines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
