"""Gaussian process regression with a squared-exponential ARD kernel.

Kernel (normalised units, one length scale ``l_d`` per input dimension)::

    k(a, b) = s_f^2 exp(-1/2 sum_d (a_d - b_d)^2 / l_d^2) + s_n^2 [a == b]

Inputs are standardised per dimension and the target is standardised, as in scikit-learn's
``normalize_y=True``. Hyperparameters maximise the log marginal likelihood (the evidence)::

    log p(y | X) = -1/2 y^T K^-1 y - 1/2 log|K| - n/2 log(2 pi)

with its analytic gradient, by L-BFGS-B on the log-parameters inside bounds, from several
deterministic (seeded) starting points.

Two predictors share one interface, both of the form ``mean(x) = k(x, Z) w``:

* exact: ``Z`` = all training inputs, ``w = K^-1 y``;
* subset of regressors / DTC (deterministic training conditional) with inducing inputs ``Z``
  taken evenly from the training set, used when the training set is larger than
  ``max_centres``::

      w = (s_n^2 K_mm + K_mn K_nm)^-1 K_mn y
      var(x) = k(x, x) - k_xm K_mm^-1 k_mx + s_n^2 k_xm (s_n^2 K_mm + K_mn K_nm)^-1 k_mx

  which uses every training point at cost ``O(n m^2)`` instead of ``O(n^3)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import cho_solve, cholesky, lapack, solve_triangular
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

from .validation import as_finite_array

#: Bounds of the hyperparameters in normalised units: length scales, signal and noise variance.
DEFAULT_LENGTH_SCALE_BOUNDS = (1e-2, 1e3)
DEFAULT_SIGNAL_VARIANCE_BOUNDS = (1e-4, 1e6)
DEFAULT_NOISE_VARIANCE_BOUNDS = (1e-6, 1e1)
#: L-BFGS-B stops when the evidence improves by less than this relative amount per iteration
#: (1e-7 of an evidence of ~1e3 is 1e-4 nats: far below what changes the model).
EVIDENCE_FTOL = 1e-7


@dataclass(frozen=True)
class Hyperparameters:
    """SE-ARD hyperparameters in normalised units.

    Attributes
    ----------
    length_scales : ndarray, shape (D,)
    signal_variance : float
    noise_variance : float
    """

    length_scales: np.ndarray
    signal_variance: float
    noise_variance: float

    def to_log(self) -> np.ndarray:
        """Return ``[log l_1 .. log l_D, log s_f^2, log s_n^2]``."""
        return np.concatenate(
            [np.log(self.length_scales), [np.log(self.signal_variance), np.log(self.noise_variance)]]
        )

    @staticmethod
    def from_log(log_params: np.ndarray) -> "Hyperparameters":
        """Inverse of :meth:`to_log`."""
        log_params = np.asarray(log_params, dtype=np.float64)
        return Hyperparameters(
            np.exp(log_params[:-2]), float(np.exp(log_params[-2])), float(np.exp(log_params[-1]))
        )


def se_kernel(
    a: np.ndarray, b: np.ndarray, inv_sq_lengths: np.ndarray, signal_variance: float
) -> np.ndarray:
    """Squared-exponential ARD kernel matrix without the noise term.

    Parameters
    ----------
    a : ndarray, shape (n, D)
    b : ndarray, shape (m, D)
    inv_sq_lengths : ndarray, shape (D,)
        ``1 / l_d^2``.
    signal_variance : float
        ``s_f^2``.

    Returns
    -------
    ndarray, shape (n, m)
    """
    scale = np.sqrt(inv_sq_lengths)
    # direct differences (cdist), not |a|^2 + |b|^2 - 2ab: that cancels for short length scales
    return signal_variance * np.exp(-0.5 * cdist(a * scale, b * scale, "sqeuclidean"))


def cholesky_with_jitter(matrix: np.ndarray) -> Tuple[np.ndarray, float]:
    """Lower Cholesky factor, adding diagonal jitter in decades until it succeeds.

    Near-duplicate samples (a robot at rest) make kernel matrices numerically singular; the
    smallest jitter that makes the factorisation succeed is used and returned.

    Parameters
    ----------
    matrix : ndarray, shape (n, n)
        Symmetric positive semi-definite matrix.

    Returns
    -------
    factor : ndarray, shape (n, n)
        Lower-triangular ``L`` with ``L L^T = matrix + jitter I``.
    jitter : float
        The jitter that was added (0.0 if none).
    """
    try:
        return cholesky(matrix, lower=True, check_finite=False), 0.0
    except np.linalg.LinAlgError:
        pass
    scale = float(np.mean(np.diag(matrix)))
    scale = scale if scale > 0.0 else 1.0
    jitter = 1e-12 * scale
    eye = np.eye(matrix.shape[0])
    while jitter <= 1e-1 * scale:
        try:
            return cholesky(matrix + jitter * eye, lower=True, check_finite=False), jitter
        except np.linalg.LinAlgError:
            jitter *= 10.0
    raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")


def log_marginal_likelihood(
    x: np.ndarray, y: np.ndarray, log_params: np.ndarray, gradient: bool = False
) -> Tuple[float, Optional[np.ndarray]]:
    """Log marginal likelihood of an SE-ARD GP and, optionally, its gradient.

    Gradient w.r.t. ``theta = log`` parameters: ``1/2 tr((alpha alpha^T - K^-1) dK/dtheta)``
    with ``dK/dlog l_d = K_f * (x_id - x_jd)^2 / l_d^2``, ``dK/dlog s_f^2 = K_f`` and
    ``dK/dlog s_n^2 = s_n^2 I``.

    Parameters
    ----------
    x : ndarray, shape (n, D)
        Normalised inputs.
    y : ndarray, shape (n,)
        Normalised targets.
    log_params : ndarray, shape (D + 2,)
        See :meth:`Hyperparameters.to_log`.
    gradient : bool
        Also return the gradient.

    Returns
    -------
    value : float
    grad : ndarray, shape (D + 2,), or None
    """
    n = x.shape[0]
    hyp = Hyperparameters.from_log(log_params)
    inv_sq = 1.0 / hyp.length_scales**2
    k_f = se_kernel(x, x, inv_sq, hyp.signal_variance)
    k = k_f + hyp.noise_variance * np.eye(n)
    factor, _ = cholesky_with_jitter(k)
    alpha = cho_solve((factor, True), y, check_finite=False)
    value = -0.5 * y @ alpha - np.log(np.diag(factor)).sum() - 0.5 * n * np.log(2.0 * np.pi)
    if not gradient:
        return float(value), None
    k_inv, info = lapack.dpotri(factor, lower=1)  # inverse from the factor: ~4x cheaper than solves
    if info != 0:
        raise np.linalg.LinAlgError(f"dpotri failed with info {info}")
    k_inv = np.tril(k_inv) + np.tril(k_inv, -1).T
    q = np.outer(alpha, alpha) - k_inv
    weighted = q * k_f
    # sum_ij M_ij (x_id - x_jd)^2 expanded so no (n, n, D) tensor is formed (M symmetric)
    grad_len = inv_sq * ((x * x).T @ weighted.sum(1) - ((weighted @ x) * x).sum(0))
    grad_sf = 0.5 * weighted.sum()
    grad_sn = 0.5 * hyp.noise_variance * np.trace(q)
    return float(value), np.concatenate([grad_len, [grad_sf, grad_sn]])


def default_bounds(dim: int) -> np.ndarray:
    """Bounds on the log-parameters, shape ``(dim + 2, 2)``."""
    rows = [np.log(DEFAULT_LENGTH_SCALE_BOUNDS)] * dim
    rows += [np.log(DEFAULT_SIGNAL_VARIANCE_BOUNDS), np.log(DEFAULT_NOISE_VARIANCE_BOUNDS)]
    return np.array(rows)


def starting_points(
    dim: int, restarts: int, rng: np.random.Generator, warm_start: Optional[np.ndarray]
) -> List[np.ndarray]:
    """Deterministic starting log-parameters: a warm start or generic guesses and draws.

    With a previous trial's optimum (``warm_start``) the starts are that optimum and the
    long-length-scale guess: the data changed by one trial, so the old optimum is the best
    informed guess and further restarts mostly cost time. Without it: the two generic guesses
    (unit and long length scales) and ``restarts`` seeded random draws.

    Parameters
    ----------
    dim : int
        Input dimension ``D``.
    restarts : int
        Number of random starts added to the fixed ones.
    rng : numpy.random.Generator
        Source of the random starts (seeded by the caller).
    warm_start : ndarray or None
        A previous optimum, tried first.

    Returns
    -------
    list of ndarray
    """
    # unit length scales suit wiggly data, long ones near-linear dynamics
    starts = [np.concatenate([np.zeros(dim), [0.0, np.log(1e-2)]]),
              np.concatenate([np.full(dim, np.log(10.0)), [np.log(10.0), np.log(1e-4)]])]
    if warm_start is not None:
        return [np.asarray(warm_start, dtype=np.float64), starts[1]]
    for _ in range(restarts):
        starts.append(
            np.concatenate(
                [
                    rng.uniform(np.log(0.3), np.log(30.0), dim),
                    [rng.uniform(np.log(0.1), np.log(100.0)), rng.uniform(np.log(1e-6), np.log(1e-1))],
                ]
            )
        )
    return starts


def optimise_hyperparameters(
    x: np.ndarray,
    y: np.ndarray,
    starts: Sequence[np.ndarray],
    bounds: Optional[np.ndarray] = None,
) -> Tuple[np.ndarray, float]:
    """Maximise the evidence by L-BFGS-B on log-parameters from each start; keep the best.

    Parameters
    ----------
    x, y : ndarray
        Normalised inputs ``(n, D)`` and targets ``(n,)``, as for :func:`log_marginal_likelihood`.
    starts : sequence of ndarray
        Starting log-parameters (clipped into the bounds).
    bounds : ndarray, shape (D + 2, 2), optional
        Log-parameter bounds; :func:`default_bounds` if omitted.

    Returns
    -------
    log_params : ndarray, shape (D + 2,)
    value : float
        Log marginal likelihood at ``log_params``.
    """
    bounds = default_bounds(x.shape[1]) if bounds is None else np.asarray(bounds, dtype=np.float64)

    def negative(theta: np.ndarray) -> Tuple[float, np.ndarray]:
        value, grad = log_marginal_likelihood(x, y, theta, gradient=True)
        return -value, -grad  # type: ignore[operator]

    best_theta, best_value = None, -np.inf
    for start in starts:
        theta0 = np.clip(start, bounds[:, 0], bounds[:, 1])
        result = minimize(negative, theta0, jac=True, method="L-BFGS-B", bounds=bounds,
                          options={"maxiter": 200, "ftol": EVIDENCE_FTOL})
        if np.isfinite(result.fun) and -result.fun > best_value:
            best_theta, best_value = result.x, -float(result.fun)
    if best_theta is None:
        raise np.linalg.LinAlgError("evidence maximisation failed from every starting point")
    return best_theta, best_value


def evenly_spaced_indices(count: int, size: int) -> np.ndarray:
    """``min(size, count)`` distinct indices spread evenly over ``range(count)``."""
    if size >= count:
        return np.arange(count)
    return np.unique(np.round(np.linspace(0, count - 1, size)).astype(int))


def se_mean_and_gradient(
    x: np.ndarray,
    centres: np.ndarray,
    weights: np.ndarray,
    inv_sq_lengths: np.ndarray,
    signal_variances: np.ndarray,
) -> Tuple[np.ndarray, np.ndarray]:
    """Means ``k(x, Z) w`` of several GPs sharing centres, and their input gradients.

    ``d mean / d x_d = -sum_p k(x, z_p) w_p (x_d - z_pd) / l_d^2`` (normalised units).

    Parameters
    ----------
    x : ndarray, shape (K, D)
        Normalised query points.
    centres : ndarray, shape (p, D)
        Shared centres ``Z``.
    weights : ndarray, shape (p, G)
        One weight vector per GP.
    inv_sq_lengths : ndarray, shape (G, D)
    signal_variances : ndarray, shape (G,)

    Returns
    -------
    mean : ndarray, shape (K, G)
    gradient : ndarray, shape (K, G, D)
    """
    scales = np.sqrt(inv_sq_lengths)
    kern = np.stack([se_kernel(x, centres, inv_sq_lengths[g], signal_variances[g])
                     for g in range(scales.shape[0])], axis=1)  # (K, G, p)
    weighted = kern * weights.T[None, :, :]  # (K, G, p)
    mean = weighted.sum(2)
    # sum_p a_p (x - z_p) = x sum_p a_p - sum_p a_p z_p: no (K, G, p, D) tensor
    gradient = -inv_sq_lengths[None] * (mean[:, :, None] * x[:, None, :] - weighted @ centres)
    return mean, gradient


class GaussianProcess:
    """SE-ARD Gaussian process for one scalar output.

    Parameters
    ----------
    hyperparameters : Hyperparameters, optional
        Fixed hyperparameters (normalised units); if omitted they maximise the evidence.
    max_hyper_points : int
        Hyperparameters are fitted on at most this many evenly spaced training points.
    max_centres : int
        Above this many training points the DTC predictor with this many inducing inputs is
        used instead of the exact one.
    restarts : int
        Seeded random restarts of the evidence maximisation (besides the fixed starts).
    seed : int
        Seed of the random restarts.
    bounds : ndarray, shape (D + 2, 2), optional
        Log-parameter bounds, :func:`default_bounds` if omitted.
    predictor : {"auto", "exact", "sparse"}
        ``"auto"`` uses the exact predictor up to ``max_centres`` points and DTC above.
    """

    def __init__(
        self,
        hyperparameters: Optional[Hyperparameters] = None,
        *,
        max_hyper_points: int = 300,
        max_centres: int = 400,
        restarts: int = 2,
        seed: int = 0,
        bounds: Optional[np.ndarray] = None,
        predictor: str = "auto",
    ) -> None:
        if predictor not in ("auto", "exact", "sparse"):
            raise ValueError(f"predictor must be 'auto', 'exact' or 'sparse', got {predictor!r}")
        self.predictor = predictor
        if max_hyper_points < 2 or max_centres < 2:
            raise ValueError("max_hyper_points and max_centres must be at least 2")
        self.fixed_hyperparameters = hyperparameters
        self.max_hyper_points = int(max_hyper_points)
        self.max_centres = int(max_centres)
        self.restarts = int(restarts)
        self.seed = int(seed)
        self.bounds = bounds
        self.hyperparameters: Optional[Hyperparameters] = None
        self.log_marginal_likelihood_value: float = float("nan")

    # ------------------------------------------------------------------ fitting
    def fit(self, x: np.ndarray, y: np.ndarray, warm_start: Optional[np.ndarray] = None) -> "GaussianProcess":
        """Normalise the data, fit hyperparameters (unless fixed) and build the predictor.

        Parameters
        ----------
        x : ndarray, shape (n, D)
        y : ndarray, shape (n,)
        warm_start : ndarray, shape (D + 2,), optional
            Log-parameters tried first (e.g. the previous trial's optimum).

        Returns
        -------
        GaussianProcess
            ``self``.
        """
        x = as_finite_array(x, "GP inputs", 2)
        y = as_finite_array(y, "GP targets", 1)
        if y.shape[0] != x.shape[0] or x.shape[0] < 2:
            raise ValueError(f"GP needs matching inputs and targets, >= 2 rows; got {x.shape}, {y.shape}")
        self.x_mean = x.mean(0)
        std = x.std(0)
        self.x_std = np.where(std > 0.0, std, 1.0)  # a constant input (rest) carries no scale
        self.y_mean = float(y.mean())
        y_std = float(y.std())
        self.y_std = y_std if y_std > 0.0 else 1.0
        xn = (x - self.x_mean) / self.x_std
        yn = (y - self.y_mean) / self.y_std

        hyper_idx = evenly_spaced_indices(xn.shape[0], self.max_hyper_points)
        self._hyper_x, self._hyper_y = xn[hyper_idx], yn[hyper_idx]
        if self.fixed_hyperparameters is not None:
            theta = self.fixed_hyperparameters.to_log()
            if theta.shape[0] != x.shape[1] + 2:
                raise ValueError(f"fixed hyperparameters need {x.shape[1]} length scales")
            self.log_marginal_likelihood_value, _ = log_marginal_likelihood(
                self._hyper_x, self._hyper_y, theta)
        else:
            rng = np.random.default_rng(self.seed)
            starts = starting_points(x.shape[1], self.restarts, rng, warm_start)
            theta, self.log_marginal_likelihood_value = optimise_hyperparameters(
                self._hyper_x, self._hyper_y, starts, self.bounds)
        self.hyperparameters = Hyperparameters.from_log(theta)
        self._build_predictor(xn, yn)
        return self

    def _build_predictor(self, xn: np.ndarray, yn: np.ndarray) -> None:
        hyp = self.hyperparameters
        assert hyp is not None
        self.inv_sq_lengths = 1.0 / hyp.length_scales**2
        sf2, sn2 = hyp.signal_variance, hyp.noise_variance
        n = xn.shape[0]
        if self.predictor == "exact" or (self.predictor == "auto" and n <= self.max_centres):
            self.sparse = False
            self.centres = xn
            k = se_kernel(xn, xn, self.inv_sq_lengths, sf2) + sn2 * np.eye(n)
            self._chol, self.jitter = cholesky_with_jitter(k)
            self.weights = cho_solve((self._chol, True), yn, check_finite=False)
            return
        self.sparse = True
        self.centres = xn[evenly_spaced_indices(n, self.max_centres)]
        m = self.centres.shape[0]
        # a tiny fixed jitter keeps K_mm factorisable for close inducing inputs
        k_mm = se_kernel(self.centres, self.centres, self.inv_sq_lengths, sf2) + 1e-10 * sf2 * np.eye(m)
        self._chol_mm, self.jitter = cholesky_with_jitter(k_mm)
        v = solve_triangular(self._chol_mm, se_kernel(self.centres, xn, self.inv_sq_lengths, sf2),
                             lower=True, check_finite=False)
        self._chol_a, _ = cholesky_with_jitter(sn2 * np.eye(m) + v @ v.T)
        self.weights = solve_triangular(
            self._chol_mm.T, cho_solve((self._chol_a, True), v @ yn, check_finite=False),
            lower=False, check_finite=False)

    # --------------------------------------------------------------- evidence
    def log_marginal_likelihood(
        self, log_params: Optional[np.ndarray] = None, gradient: bool = False
    ) -> Tuple[float, Optional[np.ndarray]]:
        """Evidence on the (normalised) hyperparameter training points.

        Parameters
        ----------
        log_params : ndarray, optional
            Log-parameters; the fitted ones if omitted.
        gradient : bool
            Also return the gradient w.r.t. the log-parameters.

        Returns
        -------
        value : float
        grad : ndarray or None
        """
        self._check_fitted()
        theta = self.hyperparameters.to_log() if log_params is None else np.asarray(log_params, float)
        return log_marginal_likelihood(self._hyper_x, self._hyper_y, theta, gradient)

    # ------------------------------------------------------------- prediction
    def _check_fitted(self) -> None:
        if self.hyperparameters is None:
            raise ValueError("GaussianProcess is not fitted; call fit first")

    def normalise_inputs(self, x: np.ndarray) -> np.ndarray:
        """Map inputs to the normalised units the kernel works in.

        Parameters
        ----------
        x : ndarray, shape (K, D)
            Inputs in the units the GP was fitted on.
        """
        self._check_fitted()
        return (np.asarray(x, dtype=np.float64) - self.x_mean) / self.x_std

    def latent_variance_normalised(self, xn: np.ndarray) -> np.ndarray:
        """Predictive variance of the latent function at normalised inputs (no noise term).

        Parameters
        ----------
        xn : ndarray, shape (K, D)
            Inputs in normalised units (see :meth:`normalise_inputs`).
        """
        hyp = self.hyperparameters
        k_star = se_kernel(xn, self.centres, self.inv_sq_lengths, hyp.signal_variance)
        if not self.sparse:
            v = solve_triangular(self._chol, k_star.T, lower=True, check_finite=False)
            var = hyp.signal_variance - (v * v).sum(0)
        else:
            v = solve_triangular(self._chol_mm, k_star.T, lower=True, check_finite=False)
            w = solve_triangular(self._chol_a, v, lower=True, check_finite=False)
            var = hyp.signal_variance - (v * v).sum(0) + hyp.noise_variance * (w * w).sum(0)
        return np.maximum(var, 0.0)

    def predict(
        self, x: np.ndarray, return_var: bool = False, include_noise: bool = False
    ) -> np.ndarray | Tuple[np.ndarray, np.ndarray]:
        """Predictive mean (and variance) in the original units.

        Parameters
        ----------
        x : ndarray, shape (K, D)
        return_var : bool
            Also return the predictive variance.
        include_noise : bool
            Add the noise variance (prediction of a new measurement rather than the function).

        Returns
        -------
        mean : ndarray, shape (K,)
        var : ndarray, shape (K,), only if ``return_var``
        """
        xn = self.normalise_inputs(x)
        mean_n, _ = se_mean_and_gradient(
            xn, self.centres, self.weights[:, None], self.inv_sq_lengths[None],
            np.array([self.hyperparameters.signal_variance]))
        mean = self.y_mean + self.y_std * mean_n[:, 0]
        if not return_var:
            return mean
        var = self.latent_variance_normalised(xn)
        if include_noise:
            var = var + self.hyperparameters.noise_variance
        return mean, var * self.y_std**2

    def mean_gradient(self, x: np.ndarray) -> np.ndarray:
        """Analytic gradient of the predictive mean w.r.t. the (original-unit) input.

        Parameters
        ----------
        x : ndarray, shape (K, D)

        Returns
        -------
        ndarray, shape (K, D)
        """
        xn = self.normalise_inputs(x)
        _, grad_n = se_mean_and_gradient(
            xn, self.centres, self.weights[:, None], self.inv_sq_lengths[None],
            np.array([self.hyperparameters.signal_variance]))
        return grad_n[:, 0, :] * self.y_std / self.x_std
