"""Wall time and memory of the learner's update versus trial length, on the simulated SCARA at 1 kHz.

Workload (issue 11): ``sim_scara.ScaraArm(ScaraParams(), sample_time=0.001)`` with its default
encoder noise, the ``reach_and_inject`` reference stretched to the trial length (N samples =
N ms; below the generator's 0.5 s minimum the 0.5 s motion is resampled to N samples), torque
limits ``ScaraParams.torque_limits``, the default learner mode, and real trials: the learner's
own probes, then learning trials through the arm. Every ``N`` runs in a fresh process (so its
peak resident memory is its own), with one BLAS thread. The learner holds each input for its
default number of samples (``AIMOLE.hold``: 10 at 1 kHz, so it learns ``N / 10`` samples);
``--hold 1`` measures it learning every controller sample (the matrix-free path above 300);
``--feedback`` measures the learner that designs a feedback law for every learning trial (the
default of ``learn`` on the arm, which applies the law), with the law's design time printed.

Printed per ``N``:

* the first learning update (cold hyperparameter search) and the warm ones (median of
  ``--warm`` updates), each as wall time of ``AIMOLE.observe`` and as a multiple of the trial's
  duration, and the warm median's split into fit, roll-out/Jacobian, weights and step
  (``UpdateReport.seconds``);
* memory: the tracemalloc peak of one further warm update (numpy's buffers are traced; that
  update is not timed) and the process's peak resident set size (``ru_maxrss``) growth over
  the whole run (the simulator's trajectories included), beside the size a dense ``P`` would
  have;
* the growth exponents (log-log slopes) of the warm update time and of the update's memory
  between ``N = 1000`` and the largest ``N``.

Then learning curves on ``reach_and_inject`` (3 s trial) at 100 Hz and at 1 kHz (default
hold), 15 trials each, per seed (``--curve-seeds``), eps at trial 15 of both and its median over
the seeds. The two rates see other noise draws, and a learning path is chaotic in them, so
the seeds' medians, not one seed's ratio, compare the rates.

Run: ``PYTHONPATH=aimole_core:scara_task:sim_scara .venv/bin/python benchmarks/learner_update.py``
(``--sizes``, ``--warm``, ``--hold``, ``--feedback``, ``--no-curves``, ``--curve-seeds``).
"""

from __future__ import annotations

import os

import one_blas_thread  # noqa: F401  (first, before numpy: one BLAS thread)

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "aimole_core"))
sys.path.insert(0, str(ROOT / "sim_scara"))

from aimole_core import AIMOLE  # noqa: E402
from aimole_core.sample_hold import SampleHold  # noqa: E402
from sim_scara import ScaraArm, ScaraParams, reference_motions  # noqa: E402

SAMPLE_TIME = 0.001
MOTION = "reach_and_inject"
MIN_DURATION = 0.5  # the reference generator's shortest trial


def stretched_reference(num_samples: int, sample_time: float = SAMPLE_TIME) -> np.ndarray:
    """``reach_and_inject`` over ``num_samples`` samples (the whole motion in the trial)."""
    duration = num_samples * sample_time
    if duration >= MIN_DURATION:
        reference = reference_motions(sample_time=sample_time, duration=duration)[MOTION]
    else:  # the 0.5 s motion sampled N times: the same path, faster
        reference = reference_motions(sample_time=MIN_DURATION / num_samples, duration=MIN_DURATION)[MOTION]
    assert reference.shape == (num_samples, 2)
    return reference


def maxrss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kilobytes


def measure(num_samples: int, warm: int, seed: int = 0, hold: int | None = None,
            feedback: bool = False) -> dict:
    """Probes, the cold update and ``warm`` timed warm updates, then one traced update (with
    ``feedback`` the learner designs a law for every learning trial and the arm applies it)."""
    params = ScaraParams()
    arm = ScaraArm(params, sample_time=SAMPLE_TIME, seed=seed)
    limits = np.array(params.torque_limits)
    reference = stretched_reference(num_samples)
    learner = AIMOLE(reference, arm.output_matrix, SAMPLE_TIME, input_limits=(-limits, limits), seed=seed,
                     hold=hold, feedback=feedback)
    rss_start = maxrss_bytes()
    updates = []
    probes = 0
    while len(updates) < 1 + warm + 1:
        u = learner.next_input()
        x = arm.run_trial(u, feedback=learner.feedback_law)
        applied = arm.last_applied_input if feedback else u
        traced = len(updates) == 1 + warm
        if traced:
            tracemalloc.start()
        start, cpu_start = time.perf_counter(), time.process_time()
        learner.observe(applied, x)
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        if traced:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        if learner.phase != "learning":
            probes += 1
            continue
        record = {"seconds": seconds, "cpu": cpu, "split": dict(learner.last_report.seconds),
                  "eps": learner.normalized_errors[-1]}
        if traced:
            record["traced_peak"] = peak
        updates.append(record)
    return {"n": num_samples, "probes": probes, "updates": updates, "hold": learner.hold,
            "rss_growth": maxrss_bytes() - rss_start, "load": os.getloadavg()[0]}


def learning_curve(sample_time: float, seed: int = 0, trials: int = 15, duration: float = 3.0) -> dict:
    params = ScaraParams()
    arm = ScaraArm(params, sample_time=sample_time, seed=seed)
    limits = np.array(params.torque_limits)
    reference = reference_motions(sample_time=sample_time, duration=duration)[MOTION]
    learner = AIMOLE(reference, arm.output_matrix, sample_time, input_limits=(-limits, limits), seed=seed)
    seconds = []
    for _ in range(trials):
        u = learner.next_input()
        x = arm.run_trial(u)
        start = time.perf_counter()
        learner.observe(u, x)
        if learner.phase == "learning":
            seconds.append(time.perf_counter() - start)
    return {"sample_time": sample_time, "seed": seed, "n": reference.shape[0], "hold": learner.hold,
            "eps": learner.normalized_errors, "update_seconds": seconds}


def dense_comparison(num_samples: int, seed: int = 0) -> dict:
    """One warm update on the same learner state by both paths, learning every controller
    sample (``hold=1``): the dense ``P`` with the batched model step, and the default
    (matrix-free) path."""
    import copy
    import importlib

    lifted = importlib.import_module("aimole_core.lifted_operator")
    rollout = importlib.import_module("aimole_core.rollout")
    defaults = lifted.DENSE_MAX_SAMPLES, rollout.FUSED_MIN_SAMPLES
    params = ScaraParams()
    arm = ScaraArm(params, sample_time=SAMPLE_TIME, seed=seed)
    limits = np.array(params.torque_limits)
    learner = AIMOLE(stretched_reference(num_samples), arm.output_matrix, SAMPLE_TIME,
                     input_limits=(-limits, limits), seed=seed, hold=1)
    while learner.phase != "learning":  # the probes and the first (cold) update
        u = learner.next_input()
        learner.observe(u, arm.run_trial(u))
    u = learner.next_input()
    x = arm.run_trial(u)
    result = {"n": num_samples}
    for name, thresholds in (("dense", (10**9, 10**9)), ("operator", defaults)):
        lifted.DENSE_MAX_SAMPLES, rollout.FUSED_MIN_SAMPLES = thresholds
        twin = copy.deepcopy(learner)
        start, cpu_start = time.perf_counter(), time.process_time()
        twin.observe(u, x)
        result[name] = {"seconds": time.perf_counter() - start, "cpu": time.process_time() - cpu_start,
                        "split": dict(twin.last_report.seconds)}
        result[name + "_input"] = twin.next_input()
    lifted.DENSE_MAX_SAMPLES, rollout.FUSED_MIN_SAMPLES = defaults
    dense_u, new_u = result.pop("dense_input"), result.pop("operator_input")
    result["relative_difference"] = float(np.linalg.norm(new_u - dense_u) / np.linalg.norm(dense_u))
    result["step_relative_difference"] = float(np.linalg.norm(new_u - dense_u)
                                               / np.linalg.norm(dense_u - learner.rule.state.anchor_input))
    return result


def child(args: argparse.Namespace) -> None:
    if args.compare is not None:
        print(json.dumps(dense_comparison(args.compare)))
        return
    if args.curve is not None:
        print(json.dumps(learning_curve(args.curve, args.seed)))
    else:
        print(json.dumps(measure(args.child, args.warm, hold=args.hold, feedback=args.feedback)))


def run_child(*extra: str) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "aimole_core"), str(ROOT / "sim_scara"), str(ROOT / "scara_task")]))
    out = subprocess.run([sys.executable, __file__, *extra], check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def slope(x0: float, y0: float, x1: float, y1: float) -> float:
    return float(np.log(y1 / y0) / np.log(x1 / x0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[300, 1000, 3000, 5000])
    parser.add_argument("--warm", type=int, default=4, help="timed warm updates per N (median)")
    parser.add_argument("--hold", type=int, default=None,
                        help="controller samples per learned input (default: the learner's, 10 at 1 kHz)")
    parser.add_argument("--feedback", action="store_true",
                        help="the learner with its LQR feedback law (learn's default on the arm)")
    parser.add_argument("--no-curves", action="store_true", help="skip the 100 Hz / 1 kHz learning curves")
    parser.add_argument("--curve-seeds", type=int, default=1, help="seeds 0.. of the learning curves")
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--dense-compare", type=int, nargs="*", default=[],
                        help="N for which one warm update is also timed with the dense path (same state)")
    parser.add_argument("--compare", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--curve", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None or args.curve is not None or args.compare is not None:
        child(args)
        return

    rows = []
    for n in args.sizes:
        result = run_child("--child", str(n), "--warm", str(args.warm),
                           *(["--hold", str(args.hold)] if args.hold is not None else []),
                           *(["--feedback"] if args.feedback else []))
        cold, warm_updates, traced = result["updates"][0], result["updates"][1:-1], result["updates"][-1]
        order = np.argsort([u["seconds"] for u in warm_updates])
        median = warm_updates[order[len(order) // 2]]
        duration = n * SAMPLE_TIME
        rows.append(dict(n=n, cold=cold["seconds"], warm=float(np.median([u["seconds"] for u in warm_updates])),
                         cold_cpu=cold["cpu"], warm_cpu=float(np.median([u["cpu"] for u in warm_updates])),
                         load=result["load"],
                         warm_max=max(u["seconds"] for u in warm_updates), split=median["split"],
                         duration=duration, traced=traced["traced_peak"], rss=result["rss_growth"],
                         probes=result["probes"], hold=result["hold"]))

    if rows:
        print_table(rows, args.warm, args.feedback)
    compare_and_curves(args)


def print_table(rows: list, warm: int, feedback: bool = False) -> None:
    from aimole_core.learner import MAX_CENTRES, MAX_HYPER_POINTS
    from aimole_core.lifted_operator import DENSE_MAX_SAMPLES

    print(f"AI-MOLE learner update on the simulated SCARA at 1 kHz ({MOTION}, torque limits, default mode"
          f"{' with its feedback law' if feedback else ''}), "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']} (the targets are for one); "
          f"{MAX_HYPER_POINTS} hyperparameter points, {MAX_CENTRES} DTC centres, dense P up to "
          f"{DENSE_MAX_SAMPLES} learned samples")
    header = (f"{'N':>5} {'hold':>4} {'learned':>7} {'trial s':>7} | {'first s':>7} {'cpu s':>6} {'x trial':>7} | {'warm s':>6} {'max s':>6}"
              f" {'cpu s':>6} {'x trial':>7}"
              f" | {'fit':>5} {'roll+P':>6} {'weights':>7} {'step':>5} | {'update peak MB':>14} {'RSS growth MB':>13}"
              f" {'dense P MB':>10}")
    print(header)
    print("-" * len(header))
    for row in rows:
        split = row["split"]
        dense_mb = (2 * row["n"]) ** 2 * 8 / 1e6
        print(f"{row['n']:5d} {row['hold']:4d} {SampleHold(row['n'], row['hold']).num_blocks:7d} {row['duration']:7.1f} |"
              f" {row['cold']:7.2f} {row['cold_cpu']:6.2f}"
              f" {row['cold'] / row['duration']:7.2f} | {row['warm']:6.2f} {row['warm_max']:6.2f} {row['warm_cpu']:6.2f}"
              f" {row['warm'] / row['duration']:7.2f} |"
              f" {split['fit']:5.2f} {split['rollout']:6.2f} {split['weights']:7.2f} {split['step']:5.2f} |"
              f" {row['traced'] / 1e6:14.1f} {row['rss'] / 1e6:13.1f} {dense_mb:10.1f}")
    print(f"hold: controller samples per learned input, learned: samples the learner works on; "
          f"s: wall time of AIMOLE.observe, cpu s: its process CPU time; x trial: wall / trial duration; "
          f"warm: median of {warm} updates after the first; split: of the median update (wall); "
          "update peak: tracemalloc peak of one more warm update; RSS growth: ru_maxrss over the whole run; "
          f"probes per N: {', '.join(str(r['probes']) for r in rows)}; "
          "1-min load average per N: " + ", ".join(f"{r['load']:.1f}" for r in rows))
    if feedback:
        print("law design s (of the median update, within its wall time) per N: "
              + ", ".join(f"{r['split'].get('feedback', 0.0):.2f}" for r in rows))
    by_n = {row["n"]: row for row in rows}
    large = max(by_n)
    if 1000 in by_n and large > 1000:
        lo, hi = by_n[1000], by_n[large]
        print(f"growth exponent N=1000..{large}: warm update time ~ N^{slope(1000, lo['warm'], large, hi['warm']):.2f},"
              f" first update ~ N^{slope(1000, lo['cold'], large, hi['cold']):.2f},"
              f" (cpu ~ N^{slope(1000, lo['warm_cpu'], large, hi['warm_cpu']):.2f}),"
              f" update peak memory ~ N^{slope(1000, lo['traced'], large, hi['traced']):.2f}")



def compare_and_curves(args: argparse.Namespace) -> None:
    if args.dense_compare:
        print()
        print("One warm update on the same learner state, learning every sample (hold 1): "
              "dense P + batched model step vs the default path")
        print(f"{'N':>5} | {'dense s':>7} {'cpu s':>6} | {'default s':>9} {'cpu s':>6} |"
              f" {'cpu speed-up':>12} | {'next input rel. diff':>20} {'step rel. diff':>14}")
        for n in args.dense_compare:
            r = run_child("--compare", str(n))
            d, o = r["dense"], r["operator"]
            print(f"{n:5d} | {d['seconds']:7.2f} {d['cpu']:6.2f} | {o['seconds']:9.2f}"
                  f" {o['cpu']:6.2f} | {d['cpu'] / o['cpu']:12.1f} |"
                  f" {r['relative_difference']:20.1e} {r['step_relative_difference']:14.1e}")

    if args.no_curves:
        return
    print()
    print(f"Learning curves, {MOTION}, 3 s trial, default mode, 15 trials (probes included)")
    finals = []
    for seed in range(args.curve_seeds):
        curves = [run_child("--curve", str(ts), "--seed", str(seed)) for ts in (0.01, SAMPLE_TIME)]
        for curve in curves:
            rate = f"{1.0 / curve['sample_time']:.0f} Hz"
            print(f"seed {seed} {rate:>7} (N={curve['n']:4d}, hold {curve['hold']:2d}): eps " + " ".join(f"{e:.3f}" for e in curve["eps"])
                  + f" | update s median {np.median(curve['update_seconds']):.2f}, max {max(curve['update_seconds']):.2f}")
        eps_100, eps_1k = curves[0]["eps"][-1], curves[1]["eps"][-1]
        finals.append((eps_100, eps_1k))
        print(f"seed {seed} eps at trial 15: 100 Hz {eps_100:.4f}, 1 kHz {eps_1k:.4f}, "
              f"ratio 1 kHz / 100 Hz {eps_1k / eps_100:.2f}")
    if len(finals) > 1:
        median_100, median_1k = np.median(finals, axis=0)
        print(f"median over {len(finals)} seeds, eps at trial 15: 100 Hz {median_100:.4f}, 1 kHz {median_1k:.4f}, "
              f"ratio {median_1k / median_100:.2f}; worst 100 Hz {max(f[0] for f in finals):.4f}, "
              f"1 kHz {max(f[1] for f in finals):.4f}")


if __name__ == "__main__":
    main()
