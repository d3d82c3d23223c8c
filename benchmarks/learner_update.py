"""Wall time of one AI-MOLE learner update versus N, its split, and scikit-learn side by side.

Plant: the planar two-link arm of ``two_link_plant.py`` (M = 4 states, R = O = 2), H = 3
trials of band-limited torques close to each other (as consecutive ILC trials are), measurement
noise 1e-4 on every state. For each N it prints:

* the time of one full update (fit all GPs, roll out + Jacobian, weights, step) in both modes,
  as on every learning trial after the first (hyperparameters warm-started from the previous
  fit), and the first update's time (cold start);
* scikit-learn's ``GaussianProcessRegressor`` (same kernel, same normalisation, one L-BFGS run
  per GP) fitted (a) on the same hyperparameter subset our fit uses and (b) on all 3N points:
  measured where it finishes in reasonable time (N = 300 by default), otherwise estimated as
  (evaluations it needed at N = 300) x (measured time of one evidence+gradient evaluation);
* the accuracy cost of the fast scheme (hyperparameters on a subset, DTC predictor with
  ``MAX_CENTRES`` inducing inputs) against the exact GP on all 3N points with the same
  hyperparameters: relative differences of the roll-out, of ``P`` and of the paper step.

Run: ``OPENBLAS_NUM_THREADS=1 PYTHONPATH=aimole_core .venv/bin/python benchmarks/learner_update.py``
(one BLAS thread: on a loaded 2-core machine threaded BLAS is several times slower).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "aimole_core"))

from two_link_plant import TwoLinkArm, reference_motion  # noqa: E402

from aimole_core.dynamics_model import GPDynamicsModel  # noqa: E402
from aimole_core.excitation import lowpass_noise  # noqa: E402
from aimole_core.gaussian_process import GaussianProcess, evenly_spaced_indices  # noqa: E402
from aimole_core.learner import (HISTORY_LENGTH, MAX_CENTRES, MAX_HYPER_POINTS,  # noqa: E402
                                 learning_update)
from aimole_core.norm_optimal import autonomous_weights, norm_optimal_step  # noqa: E402
from aimole_core.rollout import rollout_with_jacobian  # noqa: E402

# scikit-learn is only timed here; its hyperparameters at its bounds do not change the timing.
warnings.filterwarnings("ignore", module="sklearn")

SAMPLE_TIME = 0.01
NOISE = 1e-4


def trials_for(num_samples: int, seed: int = 0):
    """H trials of torques near one band-limited base input, measured with noise."""
    plant = TwoLinkArm(SAMPLE_TIME, noise_std=NOISE, seed=seed)
    rng = np.random.default_rng(seed)
    base = 0.3 * lowpass_noise(num_samples, 2, 1.5, SAMPLE_TIME, rng)
    trials = []
    for _ in range(HISTORY_LENGTH):
        u = base + 0.05 * lowpass_noise(num_samples, 2, 1.5, SAMPLE_TIME, rng)
        trials.append((u, plant.run_trial(u)))
    return trials, reference_motion(num_samples, SAMPLE_TIME), plant.output_matrix


def sklearn_gp(dim: int):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = (ConstantKernel(1.0, (1e-4, 1e6)) * RBF(np.ones(dim), (1e-2, 1e3))
              + WhiteKernel(1e-2, (1e-6, 1e1)))
    return GaussianProcessRegressor(kernel, normalize_y=True, alpha=0.0, n_restarts_optimizer=0)


def sklearn_fit_seconds(regressors, targets, subset=None):
    """Time to fit one sklearn GP per state; also returns the evidence evaluations used."""
    counts, start = [], time.perf_counter()
    for m in range(targets.shape[1]):
        x, y = regressors, targets[:, m]
        if subset is not None:
            x, y = x[subset], y[subset]
        x = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1.0)
        gp = sklearn_gp(x.shape[1])
        calls = [0]
        original = gp.log_marginal_likelihood

        def counted(theta=None, eval_gradient=False, clone_kernel=True, _orig=original):
            calls[0] += 1
            return _orig(theta, eval_gradient, clone_kernel)

        gp.log_marginal_likelihood = counted
        gp.fit(x, y)
        counts.append(calls[0])
    return time.perf_counter() - start, counts


def sklearn_eval_seconds(regressors, targets):
    """One evidence + gradient evaluation of sklearn on all points, first state."""
    x = (regressors - regressors.mean(0)) / regressors.std(0)
    y = targets[:, 0]
    gp = sklearn_gp(x.shape[1])
    gp.optimizer = None
    gp.fit(x[:50], y[:50])
    gp.X_train_, gp.y_train_ = x, (y - y.mean()) / y.std()
    start = time.perf_counter()
    gp.log_marginal_likelihood(gp.kernel_.theta, eval_gradient=True)
    return time.perf_counter() - start


def exact_twin(model: GPDynamicsModel, trials) -> GPDynamicsModel:
    """The same model (same hyperparameters) with the exact GP on all points as predictor."""
    regressors, targets = model.training_data(trials, model.increments)
    twin = GPDynamicsModel(model.num_states, model.num_inputs, max_centres=regressors.shape[0] + 1)
    gps = []
    for m, gp in enumerate(model.gps):
        exact = GaussianProcess(gp.hyperparameters, predictor="exact")
        gps.append(exact.fit(regressors, targets[:, m]))
    return twin.use_gps(gps)


def relative(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1000, 2000])
    parser.add_argument("--full-sklearn-max", type=int, default=300,
                        help="largest N for which sklearn is fitted on all 3N points (else estimated)")
    parser.add_argument("--exact-max", type=int, default=1000,
                        help="largest N for the accuracy comparison with the exact GP")
    args = parser.parse_args()

    rows, accuracy, evals_per_fit = [], [], None
    for n in args.sizes:
        trials, reference, c = trials_for(n)
        timings = {}
        # a cold fit (first learning trial) provides the warm start every later trial has
        start = time.perf_counter()
        _, cold_model, _ = learning_update(trials, reference, c, None, "paper", seed=0)
        cold_seconds = time.perf_counter() - start
        for mode in ("trust_region", "paper"):
            start = time.perf_counter()
            u_next, model, report = learning_update(trials, reference, c, None, mode, seed=0,
                                                    warm_starts=cold_model.log_hyperparameters)
            timings[mode] = (time.perf_counter() - start, report.seconds)
            if mode == "paper":
                paper_model, paper_step = model, u_next
        # predictive mode: its own model (linear mean) warm-started by its own cold fit, the
        # step from the last trial as anchor with the first radius
        _, cold_predictive, _ = learning_update(trials, reference, c, None, "predictive", seed=0)
        start = time.perf_counter()
        _, _, report = learning_update(trials, reference, c, None, "predictive", seed=0,
                                       warm_starts=cold_predictive.log_hyperparameters)
        timings["predictive"] = (time.perf_counter() - start, report.seconds)
        regressors, targets = GPDynamicsModel.training_data(trials, True)
        subset = evenly_spaced_indices(regressors.shape[0], MAX_HYPER_POINTS)
        sk_subset, _ = sklearn_fit_seconds(regressors, targets, subset)
        # one evidence+gradient evaluation on all 3N points; above N=1000 sklearn's n x n x 8
        # gradient tensor needs > 2 GB, so that cost is scaled from N=1000 by n^3 (Cholesky)
        if n <= 1000:
            per_eval = sklearn_eval_seconds(regressors, targets)
        else:
            previous = [r for r in rows if r["per_eval"] is not None]
            per_eval = previous[-1]["per_eval"] * (n / previous[-1]["n"]) ** 3 if previous else float("nan")
        if n <= args.full_sklearn_max:
            sk_full, counts = sklearn_fit_seconds(regressors, targets)
            evals_per_fit = sum(counts)
            sk_full_text = f"{sk_full:8.1f}"
        else:
            sk_full_text = f"~{per_eval * (evals_per_fit or float('nan')):7.0f}"
        rows.append(dict(n=n, timings=timings, cold=cold_seconds, sk_subset=sk_subset, sk_full=sk_full_text,
                         per_eval=per_eval if n <= 1000 else None))
        if n <= args.exact_max:
            twin = exact_twin(paper_model, trials)
            u, x = trials[-1]
            y_fast, p_fast = rollout_with_jacobian(paper_model, x[0], u, c)
            y_exact, p_exact = rollout_with_jacobian(twin, x[0], u, c)
            w_bar, s_bar = autonomous_weights(p_exact, 2, 2)
            exact_step = norm_optimal_step(p_exact, reference - x[1:] @ c.T, u, w_bar, s_bar)
            measured = x[1:] @ c.T
            accuracy.append((n, relative(y_fast - measured, y_exact - measured), relative(y_fast, y_exact),
                             relative(p_fast, p_exact), relative(paper_step - u, exact_step - u)))

    print(f"One learner update, M=4, R=O=2, H={HISTORY_LENGTH}, {MAX_HYPER_POINTS} hyperparameter points, "
          f"{MAX_CENTRES} DTC centres, one BLAS thread ({os.environ.get('OPENBLAS_NUM_THREADS')})")
    header = (f"{'N':>5} {'mode':>12} {'total s':>8} {'fit':>6} {'rollout+P':>9} {'weights':>7} {'step':>6}"
              f" | {'sklearn fit, same subset':>24} {'sklearn fit, all 3N':>20}")
    print(header)
    print("-" * len(header))
    for row in rows:
        for mode, (total, split) in row["timings"].items():
            print(f"{row['n']:5d} {mode:>12} {total:8.2f} {split['fit']:6.2f} {split['rollout']:9.2f}"
                  f" {split['weights']:7.2f} {split['step']:6.2f} | {row['sk_subset']:24.2f} {row['sk_full']:>20}")
    print("first learning update (cold hyperparameter search, 3 starts per GP), paper mode: "
          + ", ".join(f"N={row['n']}: {row['cold']:.2f} s" for row in rows))
    if len(rows) >= 2:
        for mode in ("predictive", "trust_region", "paper"):
            first, last = rows[0], rows[-1]
            exponent = np.log(last["timings"][mode][0] / first["timings"][mode][0]) / np.log(last["n"] / first["n"])
            print(f"growth exponent {mode}: t ~ N^{exponent:.2f} between N={first['n']} and N={last['n']}")
    print(f"(~ = estimated: {evals_per_fit} sklearn evidence evaluations (4 GPs, N={args.sizes[0]}) x time of one "
          "evaluation at this N, measured up to N=1000 and scaled by N^3 beyond)")
    print()
    print("Accuracy cost of the fast GP (subset hyperparameters shared; DTC vs exact GP on all 3N points)")
    print(f"{'N':>5} {'model error vs exact':>21} {'y_hat':>10} {'P':>10} {'paper step':>11}  (relative norms)")
    for n, model_err, y_err, p_err, step_err in accuracy:
        print(f"{n:5d} {model_err:21.2e} {y_err:10.2e} {p_err:10.2e} {step_err:11.2e}")


if __name__ == "__main__":
    main()
