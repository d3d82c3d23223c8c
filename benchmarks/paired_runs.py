"""Compare two runs of ``learning.py`` run by run: the same plants, motions and seeds, two cores
(or two methods: ``--new-method``).

Learning runs are chaotic (one different step early changes every later trial), so two cores'
medians over a few runs say little. Pairing does better: for every run both files hold (same
method, plant or family member, reference and seed), the ratio new / base of eps and of the
needle tip's RMS error on the last trial; printed per run, then the geometric mean and median
of the ratios, how many runs got better, and each file's median, worst and wild-trial count.

How sure the comparison is, printed with the geometric mean: its 95 % bootstrap interval
(percentile method, runs resampled with replacement, ``scipy.stats.bootstrap``) and the
two-sided sign test of better against worse runs (``scipy.stats.binomtest``). On 20 chaotic
runs the interval is wide; a change whose interval holds 1 is not shown to help or to harm::

    PYTHONPATH=benchmarks python benchmarks/paired_runs.py BASE.json NEW.json [--method aimole]
        [--new-method aimole_feedback]

Pure functions of the JSON records (no simulator), tested in ``tests/test_family.py``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence

import numpy as np
from scipy.stats import binomtest, bootstrap, gmean

from targets import wild_trials

#: Relative change below which two runs' figures count as the same: a non-chaotic run (the
#: baselines) reproduces to about 1e-15 on other library builds, a learning run that changed
#: moves by far more than this.
SAME_WITHIN = 1e-9
#: Figures compared (the run's record key and its label).
FIGURES = (("eps15", "eps@15"), ("tip_rms_mm", "tip RMS mm @15"))
#: Confidence of the geometric mean's bootstrap interval, resamples drawn, and their seed (the
#: printed interval is the same on every run of the script).
CONFIDENCE = 0.95
RESAMPLES = 10000
RESAMPLE_SEED = 0


def runs_of(data: Mapping, method: Optional[str] = None) -> Dict[str, dict]:
    """The learning runs of a ``learning.py`` JSON file, keyed without the method.

    Parameters
    ----------
    data : mapping
        The file's content (``"method | variant | reference | seed"`` keys, ``_run`` ignored).
    method : str, optional
        Keep this method's runs only; without it the file must hold one method.

    Returns
    -------
    dict
        ``"variant | reference | seed"`` to the run's record.

    Raises
    ------
    ValueError
        If the file holds several methods and none was chosen.
    """
    runs = {key: value for key, value in data.items()
            if key != "_run" and isinstance(value, dict) and "eps15" in value}
    methods = sorted({key.split(" | ")[0] for key in runs})
    if method is None and len(methods) > 1:
        raise ValueError(f"the file holds several methods {methods}: choose one with --method")
    return {key.split(" | ", 1)[1]: value for key, value in runs.items()
            if method is None or key.split(" | ")[0] == method}


def figure_of(run: Mapping, figure: str) -> float:
    """A run's figure on its last trial (``FIGURES``): a method that runs fewer trials (PD
    feedback, one trial, ``eps15`` stored as None) counts its last trial for trial 15.

    Parameters
    ----------
    run : mapping
        One run's record.
    figure : str
        Its key (``"eps15"``, ``"tip_rms_mm"``).

    Returns
    -------
    float
    """
    value = run[figure]
    if value is None and figure == "eps15":
        value = run["eps"][-1]
    return float(value)


def paired_ratios(base: Mapping[str, dict], new: Mapping[str, dict], figure: str) -> Dict[str, float]:
    """``new / base`` of one figure for every run both hold.

    Raises
    ------
    ValueError
        If the two share no run, or a figure is not positive and finite.
    """
    common = [key for key in base if key in new]
    if not common:
        raise ValueError("the two files share no run (same variant, reference and seed)")
    ratios = {}
    for key in common:
        before, after = figure_of(base[key], figure), figure_of(new[key], figure)
        if not (before > 0.0 and after > 0.0 and math.isfinite(before) and math.isfinite(after)):
            raise ValueError(f"{figure} of {key} is not a positive number: {before}, {after}")
        ratios[key] = after / before
    return ratios


def summary(ratios: Mapping[str, float]) -> dict:
    """Geometric mean, median and count of ratios below 1 (better) and above 1 (worse), a ratio
    within :data:`SAME_WITHIN` of 1 counting as neither (rounding, not a change); the geometric
    mean's bootstrap interval and the sign test's p-value (module notes).

    Returns
    -------
    dict
        ``runs``, ``geometric_mean``, ``median``, ``better``, ``worse``, ``interval`` (low, high;
        NaN for fewer than two runs) and ``sign_p`` (1 when no run changed).
    """
    values = list(ratios.values())
    better = sum(v < 1.0 - SAME_WITHIN for v in values)
    worse = sum(v > 1.0 + SAME_WITHIN for v in values)
    logs = np.log(values)
    if len(values) < 2:
        interval = (math.nan, math.nan)
    elif np.ptp(logs) == 0.0:  # every ratio equal: nothing to resample
        interval = (float(values[0]), float(values[0]))
    else:
        low, high = bootstrap((logs,), np.mean, confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                              method="percentile", rng=np.random.default_rng(RESAMPLE_SEED)
                              ).confidence_interval
        interval = (float(np.exp(low)), float(np.exp(high)))
    sign_p = binomtest(better, better + worse).pvalue if better + worse else 1.0
    return {"runs": len(values), "geometric_mean": float(gmean(values)),
            "median": float(np.median(values)), "better": better, "worse": worse,
            "interval": interval, "sign_p": float(sign_p)}


def wild_count(runs: Mapping[str, dict]) -> int:
    """Wild trials (:func:`targets.wild_trials`) over all runs."""
    return sum(wild_trials(run["eps"]) for run in runs.values())


def report(base: Mapping[str, dict], new: Mapping[str, dict]) -> List[str]:
    """The printed lines: per run, then per figure the paired summary, then each file's spread."""
    ratios = {figure: paired_ratios(base, new, figure) for figure, _ in FIGURES}
    lines = []
    for key in ratios[FIGURES[0][0]]:
        cells = [f"{label} {figure_of(base[key], figure):.4g} -> {figure_of(new[key], figure):.4g} "
                 f"(x{ratios[figure][key]:.2f})" for figure, label in FIGURES]
        lines.append(f"{key}: " + "; ".join(cells))
    for figure, label in FIGURES:
        s = summary(ratios[figure])
        low, high = s["interval"]
        lines.append(f"{label}: {s['runs']} paired runs, new / base geometric mean "
                     f"{s['geometric_mean']:.2f} ({CONFIDENCE:.0%} interval {low:.2f}-{high:.2f}), "
                     f"median {s['median']:.2f}, better on {s['better']}, worse on {s['worse']} "
                     f"(sign test p {s['sign_p']:.2g})")
    for name, runs in (("base", base), ("new", new)):
        shared = {key: runs[key] for key in ratios[FIGURES[0][0]]}
        values = {figure: [figure_of(r, figure) for r in shared.values()] for figure, _ in FIGURES}
        cells = [f"{label} median {np.median(values[figure]):.4g} worst {max(values[figure]):.4g}"
                 for figure, label in FIGURES]
        lines.append(f"{name}: " + "; ".join(cells) + f"; wild trials {wild_count(shared)}")
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("base", type=Path, help="learning.py JSON of the base core")
    parser.add_argument("new", type=Path, help="learning.py JSON of the new core, same runs")
    parser.add_argument("--method", help="compare this method's runs (default: the only one)")
    parser.add_argument("--new-method", help="take this method's runs from NEW instead of --method's "
                                             "(two methods on the same runs)")
    args = parser.parse_args(argv)
    base = runs_of(json.loads(args.base.read_text()), args.method)
    new = runs_of(json.loads(args.new.read_text()), args.new_method or args.method)
    print("\n".join(report(base, new)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
