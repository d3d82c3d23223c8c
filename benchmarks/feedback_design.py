"""The feedback law's weights: the horizon of the lifted map whose block norms set them.

On the simulated SCARA (one AI-MOLE run with feedback, default plant) every learning trial's
model is used to design the LQR three ways, from the same linearisation: with the ILC's own
weights (the whole trial, ``horizon = N``, the method's authors' choice), with the one-sample map
(``horizon = 1``) and with the default rule (the shortest horizon that keeps the LQR's margins,
:func:`aimole_core.feedback.margin_ratio` <= 1). It prints the largest position and velocity
gains, the margin ratio, the spectral radius on the model and, on the two-mass linear test
plant whose true matrices are known, the spectral radius of the *true* closed loop.

Usage (from the repository root)::

    PYTHONPATH=aimole_core:scara_task:sim_scara:tests .venv/bin/python benchmarks/feedback_design.py
"""

from __future__ import annotations

import one_blas_thread  # noqa: E402,F401  (before numpy: one BLAS thread)

import argparse  # noqa: E402

import numpy as np  # noqa: E402

from aimole_core import AIMOLE, design_feedback  # noqa: E402

RULES = (("ILC weights (N)", "whole"), ("one sample (1)", 1), ("margin rule (auto)", None))


def designs(learner: AIMOLE, x: np.ndarray):
    """The three laws around the learner's next input, on the model it designs with."""
    model = learner.model.linear_only() if learner.model.linear_mean else learner.model
    states = learner.feedback_law.states
    u = learner.next_input()
    for name, horizon in RULES:
        h = u.shape[0] if horizon == "whole" else horizon
        yield name, design_feedback(model, states, u, learner.output_matrix, learner.input_limits, h)



def trials_with_a_law(learner, plant, trials: int):
    """Run ``trials`` trials with the learner's laws; yield ``(trial index, states)`` of each
    trial after which the learner designed a law for the next one."""
    for trial in range(trials):
        u, law = learner.next_input(), learner.feedback_law
        x = plant.run_trial(u, feedback=law)
        learner.observe(plant.last_applied_input, x)
        if learner.feedback_law is not None:
            yield trial, x

def scara(trials: int, seed: int, reference_name: str) -> None:
    """Per learning trial on the SCARA: gains and margins of the three weight rules."""
    from sim_scara import ScaraArm, ScaraParams, reference_motions

    reference = reference_motions(0.01)[reference_name]
    arm = ScaraArm(ScaraParams(), 0.01, seed=seed)
    limits = np.array(arm.params.torque_limits)
    learner = AIMOLE(reference, arm.output_matrix, 0.01, input_limits=(-limits, limits), seed=seed,
                     feedback=True)
    print(f"SCARA, {reference_name}, seed {seed}: largest gains over the trial (N m/rad, N m s/rad)")
    print("| trial | rule | horizon | K position j1, j2 | K velocity j1, j2 | margin ratio | spectral radius (model) |")
    print("|---|---|---|---|---|---|---|")
    for trial, x in trials_with_a_law(learner, arm, trials):
        for name, candidate in designs(learner, x):
            k = np.abs(candidate.gains).max(0)
            print(f"| {trial + 2} | {name} | {candidate.horizon} | {k[0, 0]:.3g}, {k[1, 1]:.3g} "
                  f"| {k[0, 2]:.3g}, {k[1, 3]:.3g} | {candidate.margin:.3g} "
                  f"| {candidate.spectral_radius:.4f} |")


def linear_plant(trials: int, seed: int) -> None:
    """The known linear test plant with an input disturbance: the true closed loop's radius."""
    from core_plants import FeedbackLinearPlant
    from test_core_learning import smooth_reference

    plant = FeedbackLinearPlant(disturbance=0.02, seed=seed)
    reference = smooth_reference(50, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, feedback=True)
    print(f"\nlinear two-mass test plant, input disturbance 0.02, seed {seed}")
    print("| trial | rule | horizon | margin ratio | spectral radius (model) | spectral radius (true plant) |")
    print("|---|---|---|---|---|---|")
    for trial, x in trials_with_a_law(learner, plant, trials):
        for name, candidate in designs(learner, x):
            true = max(np.max(np.abs(np.linalg.eigvals(plant.a - plant.b @ k))) for k in candidate.gains)
            print(f"| {trial + 2} | {name} | {candidate.horizon} | {candidate.margin:.3g} "
                  f"| {candidate.spectral_radius:.4f} | {true:.4f} |")


def main(argv=None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", default="reach_and_inject")
    args = parser.parse_args(argv)
    scara(args.trials, args.seed, args.reference)
    linear_plant(args.trials, args.seed + 4)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
