"""Why the default learner stalls and why its probes jump: the true trial cost, measured.

Two measurements on the simulated SCARA; the judge of every input is the noise-free
simulator (``ScaraArm(noise_std=0).simulate``), so the figures are properties of the plant,
not of the noise.

1. **Stalls.** For each fixed motion and seed the default learner runs 15 trials as
   ``learning.run_aimole`` does (noise on, torque limits passed). From its best input ``u_b``:

   * the noise-free ``eps`` along the straight line to the inverse-dynamics input ``u_id``
     (``sim_scara.reference_torques``, exact up to its finite differences),
     ``eps(u_b + a (u_id - u_b))`` for ``a = 0, 0.1, .., 1``, and the *barrier*: the largest
     ``eps`` on the way. A barrier above ``eps(u_b)`` makes ``u_b`` a local minimum along the
     line: a rule that builds only on trials that improved on the best cannot walk it;
   * the Gauss-Newton step of the *true* lifted Jacobian at ``u_b`` (``ScaraArm.true_jacobian``,
     the paper's autonomous weights, damping ``1e-3``): its linear prediction of ``eps`` and
     the ``eps`` it measures at full and at a quarter of its length. A prediction far below
     the measurement says that even a perfect local model is wrong a step away.

2. **Probe jumps.** For members of the randomised family (``plant_family.py``) the default
   learner's probes, and between consecutive probes the ratio of their responses (RMS output
   excursion from the start, over both joints) next to the ratio of their inputs (2 when the
   probe doubled). On a linear plant the two ratios are equal; friction break-away makes the
   response ratio far larger, and the probe after it may be a wild trial (``eps > 1.5``).

Usage (from the repository root)::

    PYTHONPATH=aimole_core:scara_task:sim_scara:benchmarks .venv/bin/python \\
        benchmarks/cost_landscape.py --output /tmp/cost_landscape.json
"""

from __future__ import annotations

import one_blas_thread  # noqa: F401  (first, before numpy: one BLAS thread)

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Callable, Dict, List, Sequence

import numpy as np
from aimole_core import AIMOLE
from aimole_core.norm_optimal import autonomous_weights, norm_optimal_deltas
from learning import (SAMPLE_TIME, TRIALS, Variant, core_fingerprint, make_arm, reference_of,
                      torque_box)
from plant_family import member
from sim_scara import REFERENCE_NAMES, ScaraArm, ScaraParams, reference_torques

#: Points on the line from the best input to the inverse-dynamics input.
LINE_POINTS = np.linspace(0.0, 1.0, 11)
#: Damping of the true-Jacobian Gauss-Newton step (lambda of ``norm_optimal_deltas``).
GAUSS_NEWTON_DAMPING = 1e-3
#: A trial above this ``eps`` is wild (issue 10, target 3).
WILD_EPS = 1.5


def line_errors(judge: Callable[[np.ndarray], float], start: np.ndarray, end: np.ndarray,
                points: Sequence[float] = LINE_POINTS) -> np.ndarray:
    """``judge(start + a (end - start))`` for every ``a`` of ``points``.

    Parameters
    ----------
    judge : callable
        Maps an input trajectory to its ``eps``.
    start, end : ndarray, shape (N, R)
    points : sequence of float

    Returns
    -------
    ndarray, shape (len(points),)
    """
    return np.array([judge(start + a * (end - start)) for a in points])


def barrier(errors: np.ndarray) -> float:
    """How far the cost rises above its start on the way along a line: ``max(e) - e[0]`` (>= 0)."""
    return float(np.max(errors) - errors[0])


def response_ratios(excursions: Sequence[float], input_scales: Sequence[float]) -> List[tuple]:
    """``(response ratio, input ratio)`` of each probe to the one before it.

    Parameters
    ----------
    excursions : sequence of float
        RMS output excursion of each probe from its start output.
    input_scales : sequence of float
        RMS input of each probe.

    Returns
    -------
    list of (float, float)
        One pair per consecutive pair of probes (``inf`` for a response from none).
    """
    pairs = []
    for k in range(1, len(excursions)):
        before = excursions[k - 1]
        ratio = excursions[k] / before if before > 0.0 else float("inf")
        pairs.append((float(ratio), float(input_scales[k] / input_scales[k - 1])))
    return pairs


def eps_judge(arm: ScaraArm, reference: np.ndarray) -> Callable[[np.ndarray], float]:
    """``eps`` of an input on the noise-free arm, normalised by the arm at rest (zero input)."""
    output_matrix = arm.output_matrix
    at_rest = np.linalg.norm(reference - arm.simulate(np.zeros_like(reference))[1:] @ output_matrix.T)

    def judge(u: np.ndarray) -> float:
        return float(np.linalg.norm(reference - arm.simulate(u)[1:] @ output_matrix.T) / at_rest)

    return judge


def learning_run(variant: Variant, reference: np.ndarray, seed: int) -> tuple:
    """The default learner's 15 trials on the noisy arm: inputs and eps per trial."""
    arm = make_arm(variant, seed)
    learner = AIMOLE(reference, arm.output_matrix, SAMPLE_TIME,
                     input_limits=torque_box(variant.params), seed=seed)
    inputs = []
    for _ in range(TRIALS):
        u = learner.next_input()
        learner.observe(u, arm.run_trial(u))
        inputs.append(u)
    return inputs, list(learner.normalized_errors)


def stall_case(reference_name: str, seed: int) -> Dict:
    """Measurement 1 for one motion and seed (module notes)."""
    variant = Variant("default", ScaraParams())
    reference = reference_of(variant, reference_name)
    started = time.perf_counter()
    inputs, eps = learning_run(variant, reference, seed)
    best = int(np.argmin(eps))
    u_best = inputs[best]
    arm = ScaraArm(variant.params, SAMPLE_TIME, noise_std=0.0)
    judge = eps_judge(arm, reference)
    u_inverse = reference_torques(reference, SAMPLE_TIME, variant.params)[:-1]
    line = line_errors(judge, u_best, u_inverse)
    low, high = torque_box(variant.params)
    p = arm.true_jacobian(u_best)
    w_bar, s_bar = autonomous_weights(p, reference.shape[1], u_best.shape[1])
    error = reference - arm.simulate(u_best)[1:] @ arm.output_matrix.T
    step = norm_optimal_deltas(p, error, w_bar, s_bar, [GAUSS_NEWTON_DAMPING])[0]
    predicted = error - (p @ step.reshape(-1)).reshape(error.shape)
    scale = line[0] / np.linalg.norm(error)  # eps per unit of error norm
    return {
        "reference": reference_name, "seed": seed, "eps": eps, "best_trial": best + 1,
        "line": line.tolist(), "barrier": barrier(line), "barrier_at": float(LINE_POINTS[int(np.argmax(line))]),
        "gauss_newton": {
            "predicted": float(np.linalg.norm(predicted) * scale),
            "measured_full": judge(np.clip(u_best + step, low, high)),
            "measured_quarter": judge(np.clip(u_best + 0.25 * step, low, high)),
        },
        "wall_s": time.perf_counter() - started,
    }


def probe_case(seed: int) -> Dict:
    """Measurement 2 for one family member (module notes)."""
    family_member = member(seed)
    reference = family_member.reference
    arm = make_arm(family_member, seed)
    learner = AIMOLE(reference, arm.output_matrix, SAMPLE_TIME,
                     input_limits=torque_box(family_member.params), seed=seed)
    excursions, scales = [], []
    while learner.phase == "probing":
        u = learner.next_input()
        x = arm.run_trial(u)
        learner.observe(u, x)
        y = x[1:] @ arm.output_matrix.T
        excursions.append(float(np.sqrt(np.mean((y - x[0] @ arm.output_matrix.T) ** 2))))
        scales.append(float(np.sqrt(np.mean(u**2))))
    eps = list(learner.normalized_errors)
    return {"member": seed, "describe": family_member.describe(), "probe_eps": eps,
            "ratios": response_ratios(excursions, scales)}


def print_stalls(cases: List[Dict]) -> None:
    print("\nStalls: noise-free eps from the best of 15 trials toward the inverse-dynamics input")
    print(f"{'motion':<20} seed  best eps | eps along the line a = 0 .. 1 (step 0.1)"
          f"{'':<38}| barrier (at a) | true-Jacobian GN: predicted, full, quarter")
    for c in cases:
        gn = c["gauss_newton"]
        print(f"{c['reference']:<20} {c['seed']:>4} {c['line'][0]:9.3f} | "
              + " ".join(f"{v:5.3f}" for v in c["line"])
              + f" | {c['barrier']:6.3f} ({c['barrier_at']:.1f}) | "
              f"{gn['predicted']:.3f}, {gn['measured_full']:.3f}, {gn['measured_quarter']:.3f}")


def print_probes(cases: List[Dict]) -> None:
    print("\nProbe jumps: response ratio / input ratio between consecutive probes, family members")
    pairs = [pair for c in cases for pair in c["ratios"]]
    wild = [c for c in cases if max(c["probe_eps"]) > WILD_EPS]
    for c in cases:
        if c["ratios"]:
            print(f"member {c['member']:>4}: probe eps " + " ".join(f"{v:.3f}" for v in c["probe_eps"])
                  + " | " + ", ".join(f"{r:.1f}/{i:.1f}" for r, i in c["ratios"]))
    if pairs:
        gains = np.array([r / i for r, i in pairs])
        print(f"{len(cases)} members, {len(pairs)} probe pairs: response ratio over input ratio "
              f"median {np.median(gains):.1f}, max {np.max(gains):.1f}; above 5 in "
              f"{int(np.sum(gains > 5))}; members with a wild probe (eps > {WILD_EPS}): {len(wild)} "
              f"({', '.join(str(c['member']) for c in wild) or 'none'})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3, help="learner and noise seeds 0..K-1 of part 1")
    parser.add_argument("--references", nargs="+", default=list(REFERENCE_NAMES), choices=REFERENCE_NAMES)
    parser.add_argument("--members", type=int, default=30,
                        help="family members 0..K-1 of part 2 (0-19 are the tuning members, from 20 on "
                             "extra ones; never the held-out members); 0 skips it")
    parser.add_argument("--output", type=Path, help="write every figure to this JSON file")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    stalls = []
    for reference_name in args.references:
        for seed in range(args.seeds):
            stalls.append(stall_case(reference_name, seed))
            c = stalls[-1]
            print(f"{reference_name} seed {seed}: best eps {min(c['eps']):.3f} (trial "
                  f"{c['best_trial']}), barrier {c['barrier']:.3f}, {c['wall_s']:.0f} s", flush=True)
    probes = [probe_case(seed) for seed in range(args.members)]
    if stalls:
        print_stalls(stalls)
    if probes:
        print_probes(probes)
    wall = time.perf_counter() - started
    print(f"\nwall time {wall:.0f} s, aimole_core {core_fingerprint()}")
    if args.output is not None:
        args.output.write_text(json.dumps({"stalls": stalls, "probes": probes, "wall_s": wall,
                                           "aimole_core_sha256": core_fingerprint(),
                                           "argv": sys.argv[1:] if argv is None else list(argv)},
                                          indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
