"""Norm-optimal ILC update with autonomously chosen weights.

For lifted Jacobian ``P`` (``O N x R N``, time-major), error ``e = r - y`` and input ``u``::

    u_next = u + L e,   L = (P^T W P + lambda S)^-1 P^T W,
    W = I_N kron diag(w_bar),   S = I_N kron diag(s_bar),
    w_bar_o = 1 / ||[P^{o1} .. P^{oR}]||,   s_bar_r = ||[P^{1r}; .. ; P^{Or}]||,

with ``P^{or} = P[o::O, r::R]`` and ``||.||`` the spectral norm. ``lambda = 1`` is the paper's
update; other ``lambda`` give the same cost with scaled input weight (the trust-region path of
the same quadratic model, used by the improved mode).

The step ``delta = L e`` is the minimiser of the regularised least-squares problem::

    || W^1/2 (e - P delta) ||^2 + lambda || S^1/2 delta ||^2

solved for many ``lambda`` at once by Golub-Kahan bidiagonalisation (LSQR's Krylov space, with
full reorthogonalisation) of ``A = W^1/2 P S^-1/2``: only products with ``P`` and ``P^T`` are
needed, so the cost grows like ``N^2`` per iteration instead of ``N^3`` for a dense solve. With
input limits the same cost is minimised subject to ``low <= u + delta <= high`` as a bounded
least-squares problem (``scipy.optimize.lsq_linear``), never by clipping the free solution.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple, Union

import numpy as np
from scipy.linalg import solveh_banded
from scipy.optimize import lsq_linear
from scipy.sparse.linalg import ArpackError, LinearOperator, svds

from .lifted_operator import LiftedJacobian

#: A lifted Jacobian: the dense matrix or its operator (:mod:`.lifted_operator`).
Lifted = Union[np.ndarray, LiftedJacobian]

#: Below this smaller dimension a dense SVD is as fast as an iterative one.
_DENSE_NORM_SIZE = 64


def spectral_norm(matrix: np.ndarray, block_shape: Tuple[int, int] = (0, 0)) -> float:
    """Largest singular value (Lanczos/ARPACK for large matrices, dense SVD for small).

    Parameters
    ----------
    matrix : ndarray, shape (a, b)
    block_shape : (int, int)
        If non-zero, ``matrix`` is block lower-triangular with blocks of this shape and the
        iterative products skip its zero triangle.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``matrix`` has non-finite entries.
    """
    if not np.all(np.isfinite(matrix)):
        raise ValueError("the matrix has non-finite entries (a diverged model or Jacobian)")
    if min(matrix.shape) <= _DENSE_NORM_SIZE:
        return float(np.linalg.norm(matrix, 2))
    if not np.any(matrix):
        return 0.0
    operator = causal_operator(matrix, *block_shape) if block_shape[0] else matrix
    start = np.ones(min(matrix.shape)) / np.sqrt(min(matrix.shape))  # deterministic
    try:
        return float(svds(operator, k=1, v0=start, tol=1e-10, return_singular_vectors=False)[0])
    except ArpackError:
        # Lanczos can fail on badly scaled matrices (seen with a diverged GP model); the dense
        # SVD is slower but always answers
        return float(np.linalg.norm(matrix, 2))


def dense_block_norms(p: np.ndarray, num_outputs: int, num_inputs: int) -> Tuple[np.ndarray, np.ndarray]:
    """Spectral norms of the row block of each output and the column block of each input of a
    dense ``P`` (see :func:`autonomous_weights`), shapes ``(O,)`` and ``(R,)``."""
    # contiguous copies: strided views make every Lanczos product several times slower
    row_norms = np.array([spectral_norm(np.ascontiguousarray(p[o::num_outputs, :]), (1, num_inputs))
                          for o in range(num_outputs)])
    col_norms = np.array([spectral_norm(np.ascontiguousarray(p[:, r::num_inputs]), (num_outputs, 1))
                          for r in range(num_inputs)])
    return row_norms, col_norms


def autonomous_weights(
    p: Lifted, num_outputs: int, num_inputs: int
) -> Tuple[np.ndarray, np.ndarray]:
    """Per-output and per-input weights from the spectral norms of the blocks of ``P``.

    ``w_bar_o = 1 / ||P[o::O, :]||`` (the column order inside a row block does not change its
    norm, so this is ``||[P^{o1} .. P^{oR}]||``) and ``s_bar_r = ||P[:, r::R]||``.
    An output that no input affects gets weight 0 (it cannot be learned); an input that affects
    no output gets the largest input weight so it stays put.

    Parameters
    ----------
    p : ndarray, shape (O N, R N), or LiftedJacobian
        Dense ``P`` or its operator (block norms by Lanczos on products, never forming it).
    num_outputs : int
        ``O``.
    num_inputs : int
        ``R``.

    Returns
    -------
    w_bar : ndarray, shape (O,)
    s_bar : ndarray, shape (R,)
        Both all ``nan`` if ``p`` is an operator whose products are not finite.
    """
    if isinstance(p, LiftedJacobian):
        if (p.num_outputs, p.num_inputs) != (num_outputs, num_inputs):
            raise ValueError(f"P has {p.num_outputs} x {p.num_inputs} blocks, not {num_outputs} x {num_inputs}")
        row_norms, col_norms = p.block_norms()
        if not (np.all(np.isfinite(row_norms)) and np.all(np.isfinite(col_norms))):
            # products that overflow (a diverged model): no scale to take, the caller decides
            return np.full(num_outputs, np.nan), np.full(num_inputs, np.nan)
    else:
        if p.ndim != 2 or p.shape[0] % num_outputs or p.shape[1] % num_inputs:
            raise ValueError(f"P of shape {p.shape} does not split into {num_outputs} x {num_inputs} blocks")
        row_norms, col_norms = dense_block_norms(p, num_outputs, num_inputs)
    if not np.any(col_norms > 0.0):
        raise ValueError("P is zero: the model sees no effect of any input on any output")
    w_bar = np.where(row_norms > 0.0, 1.0 / np.where(row_norms > 0.0, row_norms, 1.0), 0.0)
    s_bar = np.where(col_norms > 0.0, col_norms, col_norms.max())
    return w_bar, s_bar


def autonomous_weights_or_ones(p: np.ndarray, num_outputs: int, num_inputs: int,
                               every_output: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """The autonomous weights of a finite ``P``, or ones where it gives no finite scale.

    Parameters
    ----------
    p : ndarray, shape (O N, R N)
    num_outputs, num_inputs : int
        ``O`` and ``R``.
    every_output : bool
        Also fall back to ones when an output gets weight 0 (no input affects it): a rule
        whose cost must see every output sets it.

    Returns
    -------
    w_bar : ndarray, shape (O,)
    s_bar : ndarray, shape (R,)
    """
    with np.errstate(all="ignore"):
        w_bar, s_bar = autonomous_weights(p, num_outputs, num_inputs)
    usable = np.all(np.isfinite(w_bar)) and np.all(np.isfinite(s_bar)) and np.all(s_bar > 0.0)
    if not usable or (every_output and not np.all(w_bar > 0.0)):
        return np.ones(num_outputs), np.ones(num_inputs)
    return w_bar, s_bar


def damped_least_squares(
    matvec, rmatvec, b: np.ndarray, size: int, dampings: Sequence[float], tol: float = 1e-12
) -> np.ndarray:
    """Solutions of ``min ||A z - b||^2 + lambda ||z||^2`` for several ``lambda`` at once.

    Golub-Kahan bidiagonalisation ``A V_k = U_{k+1} B_k`` started from ``b`` (full
    reorthogonalisation), then for each ``lambda`` the projected problem
    ``(B_k^T B_k + lambda I) y = alpha_1 beta_1 e_1`` (tridiagonal) and ``z = V_k y``. Stops when
    every normal-equation residual ``||A^T (b - A z) - lambda z|| = alpha_{k+1} beta_{k+1} |y_k|``
    is below ``tol * ||A^T b||``.

    Parameters
    ----------
    matvec, rmatvec : callable
        ``z -> A z`` and ``w -> A^T w``.
    b : ndarray, shape (m,)
    size : int
        Number of columns of ``A``.
    dampings : sequence of float
        Positive ``lambda`` values.
    tol : float
        Relative tolerance on the normal-equation residual.

    Returns
    -------
    ndarray, shape (len(dampings), size)
        All ``nan`` if a product is not finite.
    """
    dampings = np.asarray(dampings, dtype=np.float64)
    if np.any(dampings <= 0.0):
        raise ValueError("dampings must be positive")
    solutions = np.zeros((dampings.size, size))
    beta = np.linalg.norm(b)
    if beta == 0.0:
        return solutions
    # products that overflow (a diverged model) give no solution: nan, judged by the callers
    failed = np.full((dampings.size, size), np.nan)
    if not np.isfinite(beta):
        return failed
    u_basis = _Rows(b / beta)
    v = rmatvec(u_basis.last)
    alpha = np.linalg.norm(v)
    if not np.isfinite(alpha):
        return failed
    if alpha == 0.0:
        return solutions
    v_basis = _Rows(v / alpha)
    alphas, betas = [alpha], [beta]
    reference = alpha * beta  # ||A^T b||
    for _ in range(min(size, b.size)):
        w = matvec(v_basis.last) - alphas[-1] * u_basis.last
        basis = u_basis.rows
        for _ in range(2):  # twice is enough (Kahan-Parlett)
            w -= basis.T @ (basis @ w)
        beta_next = np.linalg.norm(w)
        if not np.isfinite(beta_next):
            return failed
        if beta_next > 0.0:
            u_basis.append(w / beta_next)
            z = rmatvec(u_basis.last) - beta_next * v_basis.last
            basis = v_basis.rows
            for _ in range(2):
                z -= basis.T @ (basis @ z)
            alpha_next = np.linalg.norm(z)
            if not np.isfinite(alpha_next):
                return failed
        else:
            alpha_next = 0.0
        betas.append(beta_next)
        coeffs = _projected_solutions(np.array(alphas), np.array(betas[1:]), reference, dampings)
        residual = alpha_next * beta_next * np.abs(coeffs[:, -1])
        if np.all(residual <= tol * reference) or alpha_next <= 1e-14 * alphas[0]:
            return coeffs @ v_basis.rows
        v_basis.append(z / alpha_next)
        alphas.append(alpha_next)
    coeffs = _projected_solutions(np.array(alphas), np.array(betas[1:len(alphas) + 1]), reference, dampings)
    return coeffs @ v_basis.rows


class _Rows:
    """A basis of row vectors that grows by appending, kept in one C-ordered array (the
    reorthogonalisation's products read it every iteration: rebuilding it from a list each
    time cost O(k^2 N) copies per solve)."""

    def __init__(self, first: np.ndarray, capacity: int = 32) -> None:
        self._data = np.empty((capacity, first.size))
        self._data[0] = first
        self._count = 1

    def append(self, row: np.ndarray) -> None:
        if self._count == self._data.shape[0]:
            grown = np.empty((2 * self._data.shape[0], self._data.shape[1]))
            grown[: self._count] = self._data
            self._data = grown
        self._data[self._count] = row
        self._count += 1

    @property
    def rows(self) -> np.ndarray:
        """The rows so far, shape (k, size) (a view)."""
        return self._data[: self._count]

    @property
    def last(self) -> np.ndarray:
        return self._data[self._count - 1]


def _projected_solutions(
    alphas: np.ndarray, betas: np.ndarray, rhs: float, dampings: np.ndarray
) -> np.ndarray:
    """Solve ``(B^T B + lambda I) y = rhs e_1`` for lower-bidiagonal ``B`` (diag ``alphas``,
    sub-diagonal ``betas``), one row of the result per ``lambda``."""
    k = alphas.size
    diag = alphas**2 + betas[:k] ** 2
    upper = alphas[1:] * betas[: k - 1]
    rhs_vec = np.zeros(k)
    rhs_vec[0] = rhs
    out = np.empty((dampings.size, k))
    if k == 1:  # LAPACK's tridiagonal solver needs k >= 2
        out[:, 0] = rhs / (diag[0] + dampings)
        return out
    for i, lam in enumerate(dampings):
        banded = np.zeros((2, k))
        banded[0, 1:] = upper
        banded[1] = diag + lam
        out[i] = solveh_banded(banded, rhs_vec, check_finite=False)
    return out


def causal_panels(p: np.ndarray, num_outputs: int, num_inputs: int, count: int = 8):
    """Row panels of a block lower-triangular ``P`` with the columns they can be non-zero in.

    Output sample ``n`` depends on inputs ``0..n`` only, so rows ``[n0 O, n1 O)`` need the first
    ``n1 R`` columns: products skip the zero upper triangle (about 45 % of ``P`` for 8 panels).

    Returns
    -------
    list of (row_slice, column_count)
    """
    num_samples = p.shape[0] // num_outputs
    edges = np.unique(np.linspace(0, num_samples, min(count, num_samples) + 1).round().astype(int))
    return [(slice(a * num_outputs, b * num_outputs), b * num_inputs) for a, b in zip(edges[:-1], edges[1:])]


def causal_operator(p: np.ndarray, num_outputs: int, num_inputs: int) -> LinearOperator:
    """``P`` as a LinearOperator whose products skip the zero upper block triangle.

    Parameters
    ----------
    p : ndarray, shape (O N, R N)
        Block lower-triangular (time-major) matrix.
    num_outputs, num_inputs : int
        Block size ``O x R``.

    Returns
    -------
    scipy.sparse.linalg.LinearOperator
    """
    panels = causal_panels(p, num_outputs, num_inputs)

    def matvec(z: np.ndarray) -> np.ndarray:
        z = np.ravel(z)
        out = np.empty(p.shape[0])
        for rows, cols in panels:
            out[rows] = p[rows, :cols] @ z[:cols]
        return out

    def rmatvec(w: np.ndarray) -> np.ndarray:
        w = np.ravel(w)
        out = np.zeros(p.shape[1])
        for rows, cols in panels:
            out[:cols] += p[rows, :cols].T @ w[rows]
        return out

    return LinearOperator(p.shape, matvec=matvec, rmatvec=rmatvec, dtype=np.float64)


def scaled_operator(p: Lifted, w_bar: np.ndarray, s_bar: np.ndarray) -> Tuple:
    """Products with ``A = W^1/2 P S^-1/2`` without forming it, skipping ``P``'s zero triangle
    (dense ``P``) or by the recursions of a state-space :class:`.LiftedJacobian`.

    Returns
    -------
    matvec, rmatvec : callable
    row_scale, col_scale : ndarray
        ``diag(W^1/2)`` of length ``O N`` and ``diag(S^-1/2)`` of length ``R N``.
    """
    num_samples = p.shape[0] // w_bar.size
    row_scale = np.tile(np.sqrt(w_bar), num_samples)
    col_scale = np.tile(1.0 / np.sqrt(s_bar), num_samples)
    if isinstance(p, LiftedJacobian):
        operator = p.linear_operator()  # dense: the same causal products as below
    else:
        operator = causal_operator(p, w_bar.size, s_bar.size)
    return (lambda z: row_scale * operator.matvec(col_scale * z),
            lambda w: col_scale * operator.rmatvec(row_scale * w),
            row_scale, col_scale)


def norm_optimal_deltas(
    p: Lifted,
    error: np.ndarray,
    w_bar: np.ndarray,
    s_bar: np.ndarray,
    dampings: Sequence[float] = (1.0,),
) -> np.ndarray:
    """Unconstrained steps ``(P^T W P + lambda S)^-1 P^T W e`` for several ``lambda``.

    Parameters
    ----------
    p : ndarray, shape (O N, R N), or LiftedJacobian
        Dense ``P`` or its operator.
    error : ndarray, shape (N, O)
        ``e = r - y``.
    w_bar : ndarray, shape (O,)
    s_bar : ndarray, shape (R,)
    dampings : sequence of float
        ``lambda`` values; 1 is the paper's step.

    Returns
    -------
    ndarray, shape (len(dampings), N, R)

    Notes
    -----
    ``p`` may be a dense ``P`` or a :class:`.LiftedJacobian`: the solver needs only products.
    """
    num_samples = error.shape[0]
    matvec, rmatvec, row_scale, col_scale = scaled_operator(p, w_bar, s_bar)
    z = damped_least_squares(matvec, rmatvec, row_scale * error.ravel(), p.shape[1], dampings)
    return (z * col_scale).reshape(len(dampings), num_samples, s_bar.size)


def bounded_norm_optimal_delta(
    p: Lifted,
    error: np.ndarray,
    u: np.ndarray,
    w_bar: np.ndarray,
    s_bar: np.ndarray,
    input_limits: Tuple[np.ndarray, np.ndarray],
    damping: float = 1.0,
) -> np.ndarray:
    """Norm-optimal step minimising the same cost subject to ``low <= u + delta <= high``.

    Bounded least squares in ``z = S^1/2 delta``:
    ``min || [A; sqrt(lambda) I] z - [W^1/2 e; 0] ||^2``, ``S^1/2 (low - u) <= z <= S^1/2 (high - u)``.

    Parameters
    ----------
    p, error, w_bar, s_bar, damping
        As in :func:`norm_optimal_deltas`.
    u : ndarray, shape (N, R)
        Current input.
    input_limits : (low, high)
        Arrays of shape ``(R,)``.

    Returns
    -------
    ndarray, shape (N, R)
    """
    low, high = input_limits
    matvec, rmatvec, row_scale, col_scale = scaled_operator(p, w_bar, s_bar)
    n_rows, n_cols = p.shape
    root = np.sqrt(damping)
    augmented = LinearOperator(
        (n_rows + n_cols, n_cols), dtype=np.float64,
        matvec=lambda z: np.concatenate([matvec(np.ravel(z)), root * np.ravel(z)]),
        rmatvec=lambda w: rmatvec(np.ravel(w)[:n_rows]) + root * np.ravel(w)[n_rows:],
    )
    rhs = np.concatenate([row_scale * error.ravel(), np.zeros(n_cols)])
    lower = (np.broadcast_to(low, u.shape) - u).ravel() / col_scale
    upper = (np.broadcast_to(high, u.shape) - u).ravel() / col_scale
    result = lsq_linear(augmented, rhs, bounds=(lower, upper), method="trf", lsq_solver="lsmr",
                        tol=1e-12, lsmr_tol=1e-12, max_iter=500)
    z = np.clip(result.x, lower, upper)  # trf iterates are feasible; this only removes round-off
    return (z * col_scale).reshape(u.shape)


def norm_optimal_step(
    p: Lifted,
    error: np.ndarray,
    u: np.ndarray,
    w_bar: np.ndarray,
    s_bar: np.ndarray,
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None,
    damping: float = 1.0,
) -> np.ndarray:
    """Next input ``u + delta`` of norm-optimal ILC with diagonal weights.

    Without limits ``delta = (P^T W P + lambda S)^-1 P^T W e``; with limits ``delta`` minimises
    the same cost inside the box (:func:`bounded_norm_optimal_delta`) whenever the free step
    would leave it.

    Parameters
    ----------
    p : ndarray, shape (O N, R N), or LiftedJacobian
        Lifted Jacobian (the learned ``P`` or a true plant linearisation), dense or as operator.
    error : ndarray, shape (N, O)
    u : ndarray, shape (N, R)
    w_bar : ndarray, shape (O,)
        Output weights (``W = I_N kron diag(w_bar)``), e.g. from :func:`autonomous_weights`.
    s_bar : ndarray, shape (R,)
        Input weights (``S = I_N kron diag(s_bar)``).
    input_limits : (low, high), optional
    damping : float
        ``lambda``; 1 for the paper's update.

    Returns
    -------
    ndarray, shape (N, R)
    """
    delta = norm_optimal_deltas(p, error, w_bar, s_bar, [damping])[0]
    if input_limits is not None and not within_limits(u + delta, input_limits):
        delta = bounded_norm_optimal_delta(p, error, u, w_bar, s_bar, input_limits, damping)
    return u + delta


def within_limits(u: np.ndarray, input_limits: Tuple[np.ndarray, np.ndarray]) -> bool:
    """True if every sample of ``u`` (shape ``(N, R)``) lies inside ``[low, high]``."""
    low, high = input_limits
    return bool(np.all(u >= low) and np.all(u <= high))
