"""How fast the simulated SCARA runs: one trial, one lockstep-sized step, the true Jacobian.

Prints wall-clock figures (median of repeats) for the default arm and the optional effects::

    PYTHONPATH=scara_task:sim_scara .venv/bin/python benchmarks/sim_speed.py
"""

from __future__ import annotations

import argparse
import statistics
import time

from scara_task import reference_motions
from sim_scara import ScaraArm, ScaraParams
from sim_scara.references import reference_torques


def median_seconds(function, repeats: int) -> float:
    """Median wall-clock time of ``repeats`` calls of ``function``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-time", type=float, default=0.01, help="sample time (s)")
    parser.add_argument("--duration", type=float, default=3.0, help="trial length (s)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure")
    parser.add_argument("--jacobian", action="store_true", help="also time true_jacobian (slow)")
    args = parser.parse_args()

    reference = reference_motions(args.sample_time, args.duration)["workspace_sweep"]
    # The inverse-dynamics torques of the sweep: a realistic, large input trajectory.
    u = reference_torques(reference, args.sample_time)[:-1]
    n = len(u)
    print(f"trial: {args.duration} s at {args.sample_time} s = {n} samples "
          f"(median of {args.repeats})")
    variants = {"default": ScaraParams(), "backlash 0.5 mrad": ScaraParams(backlash=5e-4),
                "elastic payload": ScaraParams(elastic_payload=True)}
    for name, params in variants.items():
        arm = ScaraArm(params, sample_time=args.sample_time)
        trial = median_seconds(lambda: arm.run_trial(u), args.repeats)
        step = median_seconds(lambda: arm.step(u[0]), 200)
        print(f"  {name:<18} {arm.substeps:3d} RK4 substeps/sample: run_trial {trial * 1e3:7.1f} ms, "
              f"step {step * 1e6:6.0f} us")
    if args.jacobian:
        arm = ScaraArm(sample_time=args.sample_time)
        seconds = median_seconds(lambda: arm.true_jacobian(u), 1)
        print(f"  true_jacobian ({2 * n} x {2 * n}): {seconds:.2f} s")

if __name__ == "__main__":
    main()
