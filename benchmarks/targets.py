"""The targets of issue 10 as pure functions of a run's per-trial figures.

A *run* is one learning run of one method on one plant, reference and seed, as stored in the
benchmark's JSON: ``eps`` (normalised error per trial, trial 1 first), optionally
``tip_rms_mm_per_trial`` / ``tip_max_mm_per_trial`` (needle-tip error per trial, mm) and
``noise_floor`` (the ``eps`` a noise-only error would have, :func:`noise_floor`). A run with a
single trial (PD feedback: no learning) counts as the same trial repeated.

The targets (default mode, 15 trials, probes counted):

1. ``eps <= 0.2`` by trial 5, ``<= 0.02`` by trial 10, ``<= 0.005`` by trial 15, on every seed;
2. tip RMS ``<= 0.1`` mm and tip maximum ``<= 0.5`` mm at trial 15, on every seed;
3. no wild trial (``eps > 1.5``, or a trial that leaves the joint range the rig's trial manager
   keeps trials in, where a rig aborts it) and no stall (:func:`stall_windows`) on any seed;
4. better than the tuned PD-type ILC at trials 10 and 15 in ``eps`` and tip RMS, and than PD
   feedback (compared on the medians over seeds).

Nothing here imports the simulator: the functions take lists of numbers, so the tests check
them on synthetic sequences with known answers.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Mapping, Optional, Sequence

import numpy as np

#: Thresholds of target 1 and the trial by which each must be met.
EPS_TARGETS: tuple = ((0.2, 5), (0.02, 10), (0.005, 15))
#: Tip RMS and maximum (mm) of target 2, at :data:`FINAL_TRIAL`.
TIP_RMS_TARGET_MM = 0.1
TIP_MAX_TARGET_MM = 0.5
FINAL_TRIAL = 15
#: A trial above this ``eps`` is wild (worse than leaving the arm at rest by half).
WILD_EPS = 1.5
#: Stall rule: the best ``eps`` so far must shrink by ``STALL_FACTOR`` every ``STALL_WINDOW``
#: trials until it is within ``STALL_FLOOR_MULTIPLE`` times the noise floor.
STALL_WINDOW = 3
STALL_FACTOR = 0.5
STALL_FLOOR_MULTIPLE = 3.0
#: Methods the learner is compared with in target 4.
PD_ILC = "pd_ilc"
PD_FEEDBACK = "pd_feedback"


def first_trial(values: Sequence[float], threshold: float) -> Optional[int]:
    """First trial (1-based) whose value is at most ``threshold``; ``None`` if none is.

    Examples
    --------
    >>> first_trial([1.0, 0.5, 0.1, 0.3], 0.2)
    3
    >>> first_trial([1.0, 0.5], 0.2) is None
    True
    """
    for trial, value in enumerate(values, start=1):
        if value <= threshold:
            return trial
    return None


def value_at(values: Sequence[float], trial: int) -> Optional[float]:
    """The value of ``trial`` (1-based); the only value of a one-trial run; ``None`` if absent."""
    if len(values) == 1:
        return float(values[0])
    return float(values[trial - 1]) if len(values) >= trial else None


def wild_trials(eps: Sequence[float], limit: float = WILD_EPS) -> int:
    """Number of trials with ``eps > limit``."""
    return int(sum(1 for e in eps if e > limit))


def stall_windows(eps: Sequence[float], floor: float, window: int = STALL_WINDOW,
                  factor: float = STALL_FACTOR, floor_multiple: float = STALL_FLOOR_MULTIPLE) -> int:
    """Number of windows of ``window`` trials in which the learner stalled.

    With ``b_j`` the best ``eps`` of trials ``1..j``, the window ending at trial ``j`` (for
    every ``j > window``, sliding) stalls if ``b_{j-window}`` is still above
    ``floor_multiple * floor`` and ``b_j > max(factor * b_{j-window}, floor_multiple * floor)``:
    the best error neither shrank by ``factor`` nor reached the noise band.

    Parameters
    ----------
    eps : sequence of float
        Normalised error per trial, trial 1 first.
    floor : float
        The noise floor in ``eps`` units (:func:`noise_floor`); 0 requires halving forever.
    window, factor, floor_multiple : int, float, float
        The rule's constants (issue 10: 3 trials, a half, 3x the floor).

    Returns
    -------
    int
        Windows that stalled (0 for runs of at most ``window`` trials).
    """
    best = np.minimum.accumulate(np.asarray(eps, dtype=float))
    band = floor_multiple * floor
    stalls = 0
    for end in range(window, best.size):
        start_best = best[end - window]
        if start_best > band and best[end] > max(factor * start_best, band):
            stalls += 1
    return stalls


def noise_floor(angle_noise_std: Sequence[float], encoder_resolution: float, num_samples: int,
                first_error_norm: float) -> float:
    """``eps`` of a trial whose only error is the measurement noise.

    The measured angle is the true one plus Gaussian noise, rounded to the encoder count; with
    perfect tracking the error is that noise, of expected squared norm
    ``N * sum_o (sigma_o^2 + q^2 / 12)`` (rounding error uniform over one count ``q``).

    Parameters
    ----------
    angle_noise_std : sequence of float
        Noise standard deviation of each output angle (rad).
    encoder_resolution : float
        Angle of one encoder count (rad), 0 for an ideal encoder.
    num_samples : int
        Samples per trial ``N``.
    first_error_norm : float
        ``||r - y_1||``, the normaliser of ``eps``.

    Returns
    -------
    float
    """
    if first_error_norm <= 0.0:
        raise ValueError(f"first_error_norm must be positive, got {first_error_norm!r}")
    variance = sum(s * s + encoder_resolution ** 2 / 12.0 for s in angle_noise_std)
    return math.sqrt(num_samples * variance) / first_error_norm


def run_figures(run: Mapping) -> dict:
    """The figures of one run that the targets table aggregates.

    Trial counts are ``None`` where the run never reached the threshold; figures the run did
    not record (older JSON without per-trial tip errors or noise floor) are ``"missing"``.
    One-trial runs (no learning) get their values at every trial and no trial counts.
    """
    eps = [float(e) for e in run["eps"]]
    rms = run.get("tip_rms_mm_per_trial")
    peak = run.get("tip_max_mm_per_trial")
    floor = run.get("noise_floor")
    learning = len(eps) > 1
    figures = {}
    for threshold, _ in EPS_TARGETS:
        figures[f"to_{threshold:g}"] = first_trial(eps, threshold) if learning else "missing"
    for trial in (5, 10, 15):
        figures[f"eps{trial}"] = value_at(eps, trial)
    if rms is not None and peak is not None:
        figures["to_tip_rms"] = first_trial(rms, TIP_RMS_TARGET_MM) if learning else "missing"
        figures["to_tip_max"] = first_trial(peak, TIP_MAX_TARGET_MM) if learning else "missing"
        figures["tip_rms10"] = value_at(rms, 10)
        figures["tip_rms15"] = value_at(rms, FINAL_TRIAL)
        figures["tip_max15"] = value_at(peak, FINAL_TRIAL)
    else:
        figures.update(to_tip_rms="missing", to_tip_max="missing", tip_rms10="missing",
                       tip_rms15=run.get("tip_rms_mm") if len(eps) in (1, FINAL_TRIAL) else None,
                       tip_max15=run.get("tip_max_mm") if len(eps) in (1, FINAL_TRIAL) else None)
    figures["wild"] = wild_trials(eps) if learning else "missing"
    exits = run.get("range_exit_per_trial")
    figures["range_exits"] = "missing" if exits is None else int(sum(map(bool, exits)))
    figures["stalls"] = (stall_windows(eps, floor) if learning and floor is not None
                         else "missing")
    return figures


def median_worst(values: Iterable) -> tuple:
    """Median and worst (largest) over seeds; ``None`` (never reached) counts as infinite.

    Returns ``("missing", "missing")`` if any value is ``"missing"``.
    """
    values = list(values)
    if not values or any(isinstance(v, str) for v in values):
        return "missing", "missing"
    numbers = np.array([math.inf if v is None else float(v) for v in values])
    return float(np.median(numbers)), float(numbers.max())


def _cell(value) -> str:
    if isinstance(value, str):
        return "-"
    if math.isinf(value):
        return "never"
    return f"{value:.3g}"


COLUMNS = (("to_0.2", "trials to eps<=0.2"), ("to_0.02", "trials to eps<=0.02"),
           ("to_0.005", "trials to eps<=0.005"), ("eps5", "eps@5"), ("eps10", "eps@10"),
           ("eps15", "eps@15"), ("to_tip_rms", "trials to tip RMS<=0.1 mm"),
           ("to_tip_max", "trials to tip max<=0.5 mm"), ("tip_rms15", "tip RMS mm @15"),
           ("tip_max15", "tip max mm @15"), ("wild", "wild trials (eps>1.5)"),
           ("range_exits", "trials a rig aborts (joint range)"), ("stalls", "stalled windows"))


def group_runs(results: Mapping, group_of: Callable[[str, str], str]) -> dict:
    """``{group: {method: [run, ...]}}`` from results keyed ``(method, variant, reference, seed)``.

    ``group_of(variant, reference)`` names the group a run is aggregated in (a reference of the
    default plant, or a whole family of plants); runs are listed in key order.
    """
    groups: dict = {}
    for (method, variant, reference, _seed), run in sorted(results.items()):
        groups.setdefault(group_of(variant, reference), {}).setdefault(method, []).append(run)
    return groups


def targets_table(groups: Mapping, labels: Mapping[str, str],
                  order: Optional[Sequence[str]] = None) -> str:
    """Markdown table, one row per method and group, every cell ``median / worst`` over seeds.

    Parameters
    ----------
    groups : mapping
        ``{group: {method: [run, ...]}}`` (:func:`group_runs`).
    labels : mapping
        Display name of each method.
    order : sequence of str, optional
        Methods in row order (others follow in order of appearance).
    """
    header = "| method | group | runs | " + " | ".join(name for _, name in COLUMNS) + " |"
    lines = [header, "|" + "---|" * (3 + len(COLUMNS))]
    present = list(dict.fromkeys(m for by_method in groups.values() for m in by_method))
    methods = [m for m in (order or []) if m in present] + [m for m in present
                                                              if m not in (order or [])]
    for method in methods:
        for group, by_method in groups.items():
            runs = by_method.get(method)
            if not runs:
                continue
            figures = [run_figures(run) for run in runs]
            cells = []
            for key, _ in COLUMNS:
                median, worst = median_worst(f[key] for f in figures)
                cells.append("-" if isinstance(median, str) else f"{_cell(median)} / {_cell(worst)}")
            lines.append(f"| {labels.get(method, method)} | {group} | {len(runs)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def _median(figures: list, key: str) -> Optional[float]:
    median, _ = median_worst(f[key] for f in figures)
    return None if isinstance(median, str) else median


def verdicts(runs: list, baselines: Mapping[str, list]) -> dict:
    """Pass/fail of targets 1-4 for one method's runs in one group, with the deciding figures.

    Parameters
    ----------
    runs : list of dict
        The method's runs (one per seed or family member).
    baselines : mapping
        Runs of ``"pd_ilc"`` and ``"pd_feedback"`` in the same group, where present.

    Returns
    -------
    dict
        ``{1: (passed, reason), ..., 4: (passed, reason)}``; ``passed`` is ``None`` where the
        figures needed are missing.
    """
    figures = [run_figures(run) for run in runs]
    n = len(figures)
    result = {}

    # a run without trial counts (one trial, no learning) cannot meet target 1
    met = [all(isinstance(f[f"to_{t:g}"], int) and f[f"to_{t:g}"] <= by for t, by in EPS_TARGETS)
           for f in figures]
    worst = [_cell(median_worst(f[f"to_{t:g}"] for f in figures)[1]) for t, _ in EPS_TARGETS]
    result[1] = (all(met), f"{sum(met)}/{n} seeds; worst trials to 0.2 / 0.02 / 0.005: "
                           + " / ".join(worst))

    if any(isinstance(f["tip_rms15"], str) or f["tip_rms15"] is None for f in figures):
        result[2] = (None, "tip errors at trial 15 not recorded")
    else:
        ok = [f["tip_rms15"] <= TIP_RMS_TARGET_MM and f["tip_max15"] <= TIP_MAX_TARGET_MM
              for f in figures]
        result[2] = (all(ok), f"{sum(ok)}/{n} seeds; worst RMS / max "
                              f"{max(f['tip_rms15'] for f in figures):.3g} / "
                              f"{max(f['tip_max15'] for f in figures):.3g} mm")

    if any(isinstance(f["stalls"], str) for f in figures):
        result[3] = (None, "noise floor not recorded")
    else:
        # a trial that leaves the rig's joint range is aborted there: wild, whatever its eps
        exits = [0 if isinstance(f["range_exits"], str) else f["range_exits"] for f in figures]
        wild = sum(f["wild"] for f in figures)
        stalls = sum(f["stalls"] for f in figures)
        clean = sum(f["wild"] == 0 and f["stalls"] == 0 and e == 0 for f, e in zip(figures, exits))
        unrecorded = sum(isinstance(f["range_exits"], str) for f in figures)
        result[3] = (wild == 0 and stalls == 0 and sum(exits) == 0,
                     f"{clean}/{n} seeds clean; {wild} wild trials, {sum(exits)} trials outside "
                     f"the rig's joint range" + (f" ({unrecorded} runs without that record)"
                                                 if unrecorded else "")
                     + f", {stalls} stalled windows")

    comparisons, missing = [], []
    for name, keys in ((PD_ILC, ("eps10", "eps15", "tip_rms10", "tip_rms15")),
                       (PD_FEEDBACK, ("eps10", "eps15", "tip_rms10", "tip_rms15"))):
        other = [run_figures(run) for run in baselines.get(name, [])]
        if not other:
            missing.append(name)
            continue
        for key in keys:
            mine, theirs = _median(figures, key), _median(other, key)
            if mine is None or theirs is None:
                missing.append(f"{name} {key}")
                continue
            comparisons.append((f"{key} {mine:.3g} vs {name} {theirs:.3g}", mine < theirs))
    lost = [text for text, better in comparisons if not better]
    if missing:
        result[4] = (None, "missing: " + ", ".join(missing)
                     + (f"; loses on {'; '.join(lost)}" if lost else ""))
    else:
        result[4] = (not lost, "medians better on all 8 comparisons" if not lost
                     else f"{len(lost)}/8 lost: " + "; ".join(lost))
    return result


TARGET_NAMES = {
    1: "1: eps<=0.2 by 5, <=0.02 by 10, <=0.005 by 15 (every seed)",
    2: "2: tip RMS<=0.1 mm and max<=0.5 mm at 15 (every seed)",
    3: "3: no wild trial, no stall (every seed)",
    4: "4: median eps and tip RMS at 10 and 15 below tuned PD-type ILC and PD feedback",
}


def _word(passed: Optional[bool]) -> str:
    return "PASS" if passed else ("FAIL" if passed is False else "n/a")


def verdict_table(groups: Mapping, method: str, label: str) -> str:
    """Markdown pass/fail table of targets 1-4 for ``method``: one column per group, plus all."""
    names = [g for g, by_method in groups.items() if by_method.get(method)]
    if not names:
        return ""
    per_group = {g: verdicts(groups[g][method], groups[g]) for g in names}
    lines = [f"| {label}: target | " + " | ".join(names) + " | all |",
             "|" + "---|" * (len(names) + 2)]
    for target, text in TARGET_NAMES.items():
        cells, outcomes = [], []
        for g in names:
            passed, reason = per_group[g][target]
            outcomes.append(passed)
            cells.append(f"{_word(passed)} ({reason})")
        # one failing group fails the target; a group without the figures leaves it open
        verdict = _word(False if False in outcomes else (None if None in outcomes else True))
        lines.append(f"| {text} | " + " | ".join(cells) + f" | {verdict} |")
    return "\n".join(lines)
