"""The lifted Jacobian ``P = d y_hat / d u`` as a matrix-free operator.

``P`` (``O N x R N``, time-major, block lower-triangular) has state-space structure::

    P[n, k] = C A_n A_{n-1} .. A_{k+1} B_k   (k <= n),   0   (k > n)

so ``y = P v`` is the forward recursion of the linearised roll-out and ``v = P^T w`` its adjoint
(backward) recursion::

    s(0) = 0,  s(n+1) = A_n s(n) + B_n v(n),  y(n) = C s(n+1)
    l(N) = 0,  l(n) = A_n^T l(n+1) + C^T w(n),  v(n) = B_n^T l(n)   (l(n) = d<w, y>/d s(n+1))

Each costs ``O(N M^2)`` instead of the dense ``O(N^2 O R)``, and nothing of size ``N^2`` is
stored. A Python loop over ``N`` single steps would cost more in interpreter overhead than the
dense product saves up to a few thousand samples, so the time axis is cut into chunks of
:data:`CHUNK` samples: inside every chunk the response to its own inputs is a small dense
``CHUNK O x CHUNK R`` block (all chunks multiplied in one batched product), and only the
chunk-to-chunk state transfer runs as a loop, over ``N / CHUNK`` steps. Storage is
``N CHUNK O R + N (O + R) M`` numbers: linear in ``N``.

Below :data:`DENSE_MAX_SAMPLES` samples the dense ``P`` is smaller and its products faster, so
:func:`lifted_operator` keeps that representation there; both give the same products (tests).

The autonomous weights need the spectral norms of the row block of each output,
``[P^{o1} .. P^{oR}]``, and of the column block of each input, ``[P^{1r}; .. ; P^{Or}]``
(``P^{or} = P[o::O, r::R]``). They are computed by Lanczos (ARPACK's ``svds``) on
``LinearOperator`` restrictions of ``P`` that use only these products.
"""

from __future__ import annotations

from typing import Optional, Tuple, Union

import numpy as np
from scipy.sparse.linalg import ArpackError, LinearOperator, svds

#: Samples per chunk of the state-space representation (module notes).
CHUNK = 64
#: Up to this many samples :func:`lifted_operator` stores the dense ``P`` (2.9 MB at N = 300,
#: its products as fast as the recursions there), so 3 s trials at 100 Hz keep the arithmetic,
#: and the learning results, that docs/BENCHMARKS.md's learning tables were measured with.
DENSE_MAX_SAMPLES = 300
#: Relative tolerance of the Lanczos block norms (as :func:`.norm_optimal.spectral_norm`).
NORM_TOL = 1e-10


class LiftedJacobian:
    """Products with the lifted Jacobian ``P`` and with ``P^T``, dense or state-space.

    Build it with :func:`lifted_operator` (from ``A_n, B_n, C``) or :meth:`from_dense`.
    ``P @ v`` works like a matrix product for a vector ``v`` of length ``R N``.

    Parameters
    ----------
    num_samples, num_outputs, num_inputs : int
        ``N``, ``O``, ``R``.
    dense : ndarray, shape (O N, R N), optional
        The dense ``P`` (dense representation).
    chunks : tuple, optional
        ``(local, to_output, to_state, transfer)`` of the state-space representation
        (see :meth:`from_state_space`).
    state_space : (A, B, C), optional
        The one-step Jacobians the chunks were built from.

    Attributes
    ----------
    shape : (int, int)
        ``(O N, R N)``.
    dense : ndarray or None
        The dense ``P`` if this is the dense representation.
    """

    def __init__(self, num_samples: int, num_outputs: int, num_inputs: int,
                 dense: Optional[np.ndarray] = None, chunks: Optional[Tuple[np.ndarray, ...]] = None,
                 state_space: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None) -> None:
        if (dense is None) == (chunks is None):
            raise ValueError("give exactly one of dense and chunks")
        self.num_samples, self.num_outputs, self.num_inputs = int(num_samples), int(num_outputs), int(num_inputs)
        self.shape = (self.num_outputs * self.num_samples, self.num_inputs * self.num_samples)
        self.dtype = np.dtype(np.float64)
        self.dense = dense
        self._chunks = chunks
        self._state_space = state_space
        self._dense_products: Optional[LinearOperator] = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dense(cls, p: np.ndarray, num_outputs: int, num_inputs: int) -> "LiftedJacobian":
        """Wrap a dense block lower-triangular ``P`` (e.g. a plant's true linearisation).

        Parameters
        ----------
        p : ndarray, shape (O N, R N)
        num_outputs, num_inputs : int

        Returns
        -------
        LiftedJacobian
        """
        p = np.asarray(p, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] % num_outputs or p.shape[1] % num_inputs \
                or p.shape[0] // num_outputs != p.shape[1] // num_inputs:
            raise ValueError(f"P of shape {p.shape} does not split into N x N blocks of "
                             f"{num_outputs} x {num_inputs}")
        return cls(p.shape[0] // num_outputs, num_outputs, num_inputs, dense=p)

    @classmethod
    def from_state_space(cls, a: np.ndarray, b: np.ndarray, output_matrix: np.ndarray,
                         chunk: int = CHUNK) -> "LiftedJacobian":
        """Chunked state-space representation from the one-step Jacobians (module notes).

        Per chunk ``c`` of ``L = chunk`` samples starting at ``n0 = c L`` (the last chunk padded
        with ``A = I, B = 0``), with ``s_c`` the state at ``n0``:

        * ``local[c]`` (``L O x L R``): outputs of the chunk from its own inputs;
        * ``to_output[c]`` (``L O x M``): outputs of the chunk from ``s_c``;
        * ``to_state[c]`` (``M x L R``): ``s_{c+1}`` from the chunk's inputs;
        * ``transfer[c]`` (``M x M``): ``s_{c+1}`` from ``s_c``.

        Parameters
        ----------
        a : ndarray, shape (N, M, M)
        b : ndarray, shape (N, M, R)
        output_matrix : ndarray, shape (O, M)
        chunk : int
            ``L``.

        Returns
        -------
        LiftedJacobian
        """
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        c = np.asarray(output_matrix, dtype=np.float64)
        num_samples, m, num_inputs = b.shape
        num_outputs = c.shape[0]
        if a.shape != (num_samples, m, m) or c.shape[1] != m:
            raise ValueError(f"A {a.shape}, B {b.shape} and C {c.shape} do not fit together")
        length = int(max(1, min(chunk, num_samples)))
        count = -(-num_samples // length)
        padded = count * length
        a_pad = np.broadcast_to(np.eye(m), (padded, m, m)).copy()
        b_pad = np.zeros((padded, m, num_inputs))
        a_pad[:num_samples], b_pad[:num_samples] = a, b
        a_pad = a_pad.reshape(count, length, m, m)
        b_pad = b_pad.reshape(count, length, m, num_inputs)
        local = np.zeros((count, length * num_outputs, length * num_inputs))
        to_output = np.empty((count, length * num_outputs, m))
        phi = np.zeros((count, m, length * num_inputs))  # d s(n+1) / d (chunk inputs so far)
        transfer = np.broadcast_to(np.eye(m), (count, m, m)).copy()
        # one step of every chunk at once: a loop over L, not over N
        for i in range(length):
            width = i * num_inputs
            phi[:, :, :width] = a_pad[:, i] @ phi[:, :, :width]
            phi[:, :, width:width + num_inputs] = b_pad[:, i]
            rows = slice(i * num_outputs, (i + 1) * num_outputs)
            local[:, rows, :width + num_inputs] = c @ phi[:, :, :width + num_inputs]
            transfer = a_pad[:, i] @ transfer
            to_output[:, rows] = c @ transfer
        return cls(num_samples, num_outputs, num_inputs, chunks=(local, to_output, phi, transfer),
                   state_space=(a, b, c))

    # ------------------------------------------------------------------ properties
    @property
    def is_dense(self) -> bool:
        """True for the dense representation."""
        return self.dense is not None

    @property
    def nbytes(self) -> int:
        """Memory held by the representation (bytes)."""
        if self.dense is not None:
            return int(self.dense.nbytes)
        return int(sum(x.nbytes for x in self._chunks))

    def all_finite(self) -> bool:
        """True if every stored number is finite (products may still overflow)."""
        stored = (self.dense,) if self.dense is not None else self._chunks
        return all(bool(np.all(np.isfinite(x))) for x in stored)

    # ------------------------------------------------------------------ products
    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``P v`` for ``v`` of length ``R N`` (time-major); returns length ``O N``."""
        v = np.ravel(np.asarray(v, dtype=np.float64))
        if v.size != self.shape[1]:
            raise ValueError(f"vector of length {v.size}, P has {self.shape[1]} columns")
        if self.dense is not None:
            return self._dense_operator().matvec(v)
        local, to_output, to_state, transfer = self._chunks
        count = local.shape[0]
        padded = np.zeros(count * local.shape[2])
        padded[:v.size] = v
        blocks = padded.reshape(count, -1)
        # batched matmul, not einsum: about 1.5x faster for these shapes
        out = np.matmul(local, blocks[:, :, None])[:, :, 0]
        drive = np.matmul(to_state, blocks[:, :, None])[:, :, 0]
        starts = np.empty((count, transfer.shape[1]))
        s = np.zeros(transfer.shape[1])
        for k in range(count):  # the chunk-to-chunk recursion: N / CHUNK short steps
            starts[k] = s
            s = transfer[k] @ s + drive[k]
        out += np.matmul(to_output, starts[:, :, None])[:, :, 0]
        return out.reshape(-1)[:self.shape[0]]

    def rmatvec(self, w: np.ndarray) -> np.ndarray:
        """``P^T w`` for ``w`` of length ``O N``; returns length ``R N`` (adjoint recursion)."""
        w = np.ravel(np.asarray(w, dtype=np.float64))
        if w.size != self.shape[0]:
            raise ValueError(f"vector of length {w.size}, P has {self.shape[0]} rows")
        if self.dense is not None:
            return self._dense_operator().rmatvec(w)
        local, to_output, to_state, transfer = self._chunks
        count = local.shape[0]
        padded = np.zeros(count * local.shape[1])
        padded[:w.size] = w
        blocks = padded.reshape(count, -1)
        out = np.matmul(blocks[:, None, :], local)[:, 0, :]
        from_outputs = np.matmul(blocks[:, None, :], to_output)[:, 0, :]  # H_c^T w_c
        ends = np.empty((count, transfer.shape[1]))  # lambda_{c+1}: d<w, y>/d s_{c+1}
        lam = np.zeros(transfer.shape[1])
        for k in range(count - 1, -1, -1):
            ends[k] = lam
            lam = transfer[k].T @ lam + from_outputs[k]
        out += np.matmul(ends[:, None, :], to_state)[:, 0, :]
        return out.reshape(-1)[:self.shape[1]]

    def _dense_operator(self) -> LinearOperator:
        from .norm_optimal import causal_operator  # skips the zero upper block triangle

        if self._dense_products is None:
            self._dense_products = causal_operator(self.dense, self.num_outputs, self.num_inputs)
        return self._dense_products

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v)
        if v.ndim == 1:
            return self.matvec(v)
        return np.stack([self.matvec(col) for col in v.T], axis=1)

    def linear_operator(self) -> LinearOperator:
        """``P`` as a :class:`scipy.sparse.linalg.LinearOperator`."""
        return LinearOperator(self.shape, matvec=self.matvec, rmatvec=self.rmatvec, dtype=np.float64)

    def to_dense(self) -> np.ndarray:
        """The dense ``P`` (``O(N^2)`` memory: for tests and small ``N``)."""
        if self.dense is not None:
            return self.dense
        a, b, c = self._state_space
        from .rollout import lifted_jacobian  # the reference construction

        return lifted_jacobian(a, b, c)

    def finite_part(self) -> "LiftedJacobian":
        """An operator without non-finite numbers (for a degenerate model's Jacobians).

        Dense: non-finite entries of ``P`` set to 0 (what the learner always did). State-space:
        itself if everything stored is finite; otherwise rebuilt from ``A_n, B_n`` with their
        non-finite entries set to 0 (the dense rule would need the dense ``P``); products can
        still overflow, and the callers judge any non-finite step.
        """
        if self.all_finite():
            return self
        if self.dense is not None:
            cleaned = LiftedJacobian.from_dense(np.where(np.isfinite(self.dense), self.dense, 0.0),
                                                self.num_outputs, self.num_inputs)
        else:
            a, b, c = self._state_space
            with np.errstate(all="ignore"):
                cleaned = LiftedJacobian.from_state_space(np.where(np.isfinite(a), a, 0.0),
                                                          np.where(np.isfinite(b), b, 0.0), c,
                                                          self._chunks[0].shape[1] // self.num_outputs)
        return cleaned

    # ------------------------------------------------------------------ block norms
    def row_block(self, output: int) -> LinearOperator:
        """``[P^{o1} .. P^{oR}]`` up to a column permutation (``P[o::O, :]``), shape ``(N, R N)``."""
        o, num_outputs = int(output), self.num_outputs

        def rmatvec(w: np.ndarray) -> np.ndarray:
            full = np.zeros(self.shape[0])
            full[o::num_outputs] = np.ravel(w)
            return self.rmatvec(full)

        return LinearOperator((self.num_samples, self.shape[1]), dtype=np.float64,
                              matvec=lambda v: self.matvec(v)[o::num_outputs], rmatvec=rmatvec)

    def column_block(self, input_index: int) -> LinearOperator:
        """``[P^{1r}; .. ; P^{Or}]`` up to a row permutation (``P[:, r::R]``), shape ``(O N, N)``."""
        r, num_inputs = int(input_index), self.num_inputs

        def matvec(v: np.ndarray) -> np.ndarray:
            full = np.zeros(self.shape[1])
            full[r::num_inputs] = np.ravel(v)
            return self.matvec(full)

        return LinearOperator((self.shape[0], self.num_samples), dtype=np.float64,
                              matvec=matvec, rmatvec=lambda w: self.rmatvec(w)[r::num_inputs])

    def block_norms(self) -> Tuple[np.ndarray, np.ndarray]:
        """Spectral norms of every output's row block and every input's column block.

        Returns
        -------
        row_norms : ndarray, shape (O,)
            ``||[P^{o1} .. P^{oR}]||``.
        col_norms : ndarray, shape (R,)
            ``||[P^{1r}; .. ; P^{Or}]||``. ``nan`` where the products are not finite.
        """
        if self.dense is not None:
            from .norm_optimal import dense_block_norms

            return dense_block_norms(self.dense, self.num_outputs, self.num_inputs)
        rows = np.array([operator_norm(self.row_block(o)) for o in range(self.num_outputs)])
        cols = np.array([operator_norm(self.column_block(r)) for r in range(self.num_inputs)])
        return rows, cols


def operator_norm(operator: LinearOperator, tol: float = NORM_TOL) -> float:
    """Largest singular value of an operator by Lanczos (ARPACK), from products only.

    Parameters
    ----------
    operator : LinearOperator
        With ``matvec`` and ``rmatvec``.
    tol : float
        ARPACK's relative tolerance.

    Returns
    -------
    float
        ``nan`` if the products are not finite (a diverged model) or Lanczos fails.
    """
    size = min(operator.shape)
    start = np.ones(size) / np.sqrt(size)  # deterministic
    with np.errstate(all="ignore"):
        probe = operator.matvec(np.ones(operator.shape[1])) if operator.shape[1] else np.zeros(0)
        if not np.all(np.isfinite(probe)):
            return float("nan")
        if not np.any(probe) and not np.any(operator.rmatvec(np.ones(operator.shape[0]))):
            return 0.0
        if size <= 2:  # ARPACK needs k < min(shape)
            dense = np.column_stack([operator.matvec(e) for e in np.eye(operator.shape[1])])
            return float(np.linalg.norm(dense, 2))
        try:
            value = float(svds(operator, k=1, v0=start, tol=tol, return_singular_vectors=False)[0])
        except (ArpackError, ValueError):
            return float("nan")
    return value if np.isfinite(value) else float("nan")


def lifted_operator(a: np.ndarray, b: np.ndarray, output_matrix: np.ndarray,
                    dense_max_samples: Optional[int] = None) -> LiftedJacobian:
    """``P`` from the one-step Jacobians: dense up to ``dense_max_samples``, state-space above.

    Parameters
    ----------
    a : ndarray, shape (N, M, M)
    b : ndarray, shape (N, M, R)
    output_matrix : ndarray, shape (O, M)
    dense_max_samples : int, optional
        :data:`DENSE_MAX_SAMPLES` if omitted (read at call time, so tests can change it).

    Returns
    -------
    LiftedJacobian
    """
    limit = DENSE_MAX_SAMPLES if dense_max_samples is None else dense_max_samples
    num_outputs, num_inputs = output_matrix.shape[0], b.shape[2]
    if b.shape[0] <= limit:
        from .rollout import lifted_jacobian

        return LiftedJacobian.from_dense(lifted_jacobian(a, b, output_matrix), num_outputs, num_inputs)
    return LiftedJacobian.from_state_space(a, b, output_matrix)


def finite_part(p: Union[np.ndarray, LiftedJacobian]) -> Union[np.ndarray, LiftedJacobian]:
    """``P`` without non-finite numbers: dense arrays entrywise, operators by
    :meth:`LiftedJacobian.finite_part`."""
    if isinstance(p, LiftedJacobian):
        return p.finite_part()
    return np.where(np.isfinite(p), p, 0.0)
