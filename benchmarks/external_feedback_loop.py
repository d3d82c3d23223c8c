"""AI-MOLE fed the torques of a PD loop it does not know: refused, not frozen.

The benchmark's tuned PD feedback (reach_and_inject gains) is wrapped around the simulated arm
(noise seed 3) and the default learner observes the applied torques, as a user might wire it.
It prints one line per trial until the learner refuses the plant (``ValueError`` from
:meth:`aimole_core.AIMOLE.observe`).

Usage (from the repository root)::

    PYTHONPATH=aimole_core:scara_task:sim_scara .venv/bin/python benchmarks/external_feedback_loop.py
"""

from __future__ import annotations

import one_blas_thread  # noqa: E402,F401  (before numpy: one BLAS thread)

import numpy as np  # noqa: E402

from aimole_core import AIMOLE  # noqa: E402
from sim_scara import ScaraArm, ScaraParams, reference_motions  # noqa: E402

#: The tuned PD gains of docs/BENCHMARKS.md for reach_and_inject.
STIFFNESS, DAMPING = np.array([300.0, 300.0]), np.array([30.0, 6.0])


def main(trials: int = 15) -> int:
    """Run until ``trials`` or the learner's refusal."""
    reference = reference_motions(0.01)["reach_and_inject"]
    arm = ScaraArm(ScaraParams(), 0.01, seed=3)
    rate = np.gradient(reference, 0.01, axis=0)
    limits = np.array(arm.params.torque_limits)
    learner = AIMOLE(reference, arm.output_matrix, 0.01, input_limits=(-limits, limits), seed=3)
    for trial in range(trials):
        u = learner.next_input()
        measured, states, applied = arm.reset(), [], []
        states.append(measured)
        for n in range(reference.shape[0]):
            torque = u[n] + STIFFNESS * (reference[n] - measured[:2]) + DAMPING * (rate[n] - measured[2:])
            applied.append(np.clip(torque, -limits, limits))
            measured = arm.step(applied[-1])
            states.append(measured)
        phase = learner.phase
        try:
            learner.observe(np.array(applied), np.array(states))
        except ValueError as error:
            print(f"trial {trial + 1}: refused: {error}")
            return 0
        print(f"trial {trial + 1} ({phase}): eps {learner.normalized_errors[-1]:.3f}, "
              f"|u_applied - u_proposed| {np.linalg.norm(np.array(applied) - u):.3g} N m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
