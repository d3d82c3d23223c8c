"""Learning curves of the AI-MOLE modes, and of norm-optimal ILC with the true linearisation.

Plant: the planar two-link arm of ``two_link_plant.py`` with white measurement noise on every
state; reference: a 3 s rest-to-rest joint motion. Every run has the same trial budget, probes
included. The baseline "true P" applies the paper's update (lambda = 1, same autonomous
weights) with ``P`` from the simulator's exact linearisation along the measured input: it shows
how much of the difference between the modes is the step rule rather than the model.

Run: ``PYTHONPATH=aimole_core .venv/bin/python benchmarks/mode_comparison.py``
"""

from __future__ import annotations

import one_blas_thread  # noqa: F401  (before numpy: one BLAS thread)

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "aimole_core"))

from two_link_plant import TwoLinkArm, arm_derivative, reference_motion  # noqa: E402

from aimole_core import AIMOLE, autonomous_weights, lifted_jacobian, norm_optimal_step  # noqa: E402
from aimole_core.learner import MODES  # noqa: E402


def true_lifted_jacobian(plant: TwoLinkArm, u: np.ndarray) -> np.ndarray:
    """``P`` of the noise-free simulator along ``u``, per-step Jacobians by central differences."""
    x = plant.simulate(u)
    h, sub = plant.sample_time / plant.substeps, plant.substeps

    def step(states, torques):
        for _ in range(sub):
            k1 = arm_derivative(states, torques)
            k2 = arm_derivative(states + 0.5 * h * k1, torques)
            k3 = arm_derivative(states + 0.5 * h * k2, torques)
            k4 = arm_derivative(states + h * k3, torques)
            states = states + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return states

    eps = 1e-6
    a = np.stack([(step(x[:-1] + eps * e, u) - step(x[:-1] - eps * e, u)) / (2 * eps) for e in np.eye(4)], 2)
    b = np.stack([(step(x[:-1], u + eps * e) - step(x[:-1], u - eps * e)) / (2 * eps) for e in np.eye(2)], 2)
    return lifted_jacobian(a, b, plant.output_matrix)


def true_p_curve(noise: float, reference: np.ndarray, trials: int, seed: int) -> list:
    """Paper-weight norm-optimal ILC with the true linearisation, from the same first probe."""
    plant = TwoLinkArm(noise_std=noise, seed=seed)
    u = AIMOLE(reference, plant.output_matrix, plant.sample_time, seed=seed).next_input()
    first, eps = None, []
    for _ in range(trials):
        x = plant.run_trial(u)
        error = reference - x[1:] @ plant.output_matrix.T
        first = np.linalg.norm(error) if first is None else first
        eps.append(np.linalg.norm(error) / first)
        p = true_lifted_jacobian(plant, u)
        w_bar, s_bar = autonomous_weights(p, 2, 2)
        u = norm_optimal_step(p, error, u, w_bar, s_bar)
    return eps


def aimole_curve(mode: str, noise: float, reference: np.ndarray, trials: int, seed: int):
    plant = TwoLinkArm(noise_std=noise, seed=seed)
    learner = AIMOLE(reference, plant.output_matrix, plant.sample_time, mode=mode, seed=seed)
    probes, seconds = 0, []
    for _ in range(trials):
        probes += learner.phase == "probing"
        u = learner.next_input()
        learner.observe(u, plant.run_trial(u))
        seconds.append(learner.last_update_seconds)
    return learner.normalized_errors, probes, max(seconds)


def increases(eps: list) -> int:
    return int(np.sum(np.diff(eps) > 0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--noise", type=float, nargs="+", default=[1e-4, 1e-3])
    parser.add_argument("--trials", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    reference = reference_motion(300, 0.01)
    for noise in args.noise:
        print(f"noise std {noise:g} on every state, N=300, {args.trials} trials (probes included)")
        curves = {}
        for mode in MODES:
            eps, probes, worst = aimole_curve(mode, noise, reference, args.trials, args.seed)
            curves[mode] = eps
            print(f"  {mode:>12}: probes {probes}, eps@5 {eps[4]:.4f}, eps@10 {eps[9]:.4f}, "
                  f"eps@{args.trials} {eps[-1]:.5f}, increases {increases(eps)}, max update {worst:.2f} s")
        eps = true_p_curve(noise, reference, args.trials, args.seed)
        curves["true P (paper)"] = eps
        print(f"  {'true P':>12}: eps@5 {eps[4]:.4f}, eps@10 {eps[9]:.4f}, eps@{args.trials} {eps[-1]:.5f}, "
              f"increases {increases(eps)}")
        print("  trial " + " ".join(f"{j + 1:>7d}" for j in range(args.trials)))
        for name, eps in curves.items():
            print(f"  {name[:14]:>14} " + " ".join(f"{e:7.4f}" for e in eps))


if __name__ == "__main__":
    main()
