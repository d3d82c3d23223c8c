"""Input checks shared by the public entry points.

Every function either returns a validated float64 copy of its argument or raises ``ValueError``
with a message naming the argument and what was wrong, so callers can check everything before
they change any state.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np


def as_finite_array(value: object, name: str, ndim: int) -> np.ndarray:
    """Convert ``value`` to a float64 array of ``ndim`` dimensions with only finite entries.

    Parameters
    ----------
    value : array_like
        The value to check.
    name : str
        Argument name used in the error message.
    ndim : int
        Required number of dimensions.

    Returns
    -------
    ndarray
        A float64 copy of ``value``.

    Raises
    ------
    ValueError
        If ``value`` is not numeric, has another number of dimensions, is empty or holds NaN/inf.
    """
    try:
        array = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise ValueError(f"{name} contains {bad} NaN or infinite value(s)")
    return array


def check_shape(array: np.ndarray, shape: Tuple[int, ...], name: str) -> None:
    """Raise ``ValueError`` unless ``array.shape == shape``.

    Parameters
    ----------
    array : ndarray
        The array to check.
    shape : tuple of int
        Required shape.
    name : str
        Argument name used in the error message.
    """
    if array.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {array.shape}")


def validate_reference(reference: object) -> np.ndarray:
    """Check a reference trajectory ``r`` of shape ``(N, O)`` with ``N >= 2``.

    Parameters
    ----------
    reference : array_like, shape (N, O)
        Reference output trajectory.

    Returns
    -------
    ndarray, shape (N, O)
    """
    r = as_finite_array(reference, "reference", 2)
    if r.shape[0] < 2:
        raise ValueError(f"reference must have at least 2 samples, got {r.shape[0]}")
    return r


def validate_output_matrix(output_matrix: object, num_outputs: int) -> np.ndarray:
    """Check the output matrix ``C`` of shape ``(O, M)``.

    Parameters
    ----------
    output_matrix : array_like, shape (O, M)
        Maps the state to the outputs, ``y = C x``.
    num_outputs : int
        ``O``, the number of reference columns.

    Returns
    -------
    ndarray, shape (O, M)
    """
    c = as_finite_array(output_matrix, "output_matrix", 2)
    if c.shape[0] != num_outputs:
        raise ValueError(
            f"output_matrix must have {num_outputs} rows (one per reference column), "
            f"got shape {c.shape}"
        )
    return c


def validate_sample_time(sample_time: object) -> float:
    """Check that the sample time is a finite positive number.

    Parameters
    ----------
    sample_time : float
        Sample time in seconds.

    Returns
    -------
    float
    """
    try:
        ts = float(sample_time)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"sample_time must be a number, got {sample_time!r}") from exc
    if not np.isfinite(ts) or ts <= 0.0:
        raise ValueError(f"sample_time must be finite and positive, got {ts}")
    return ts


def validate_input_limits(
    input_limits: object, num_inputs: Optional[int]
) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Check input limits ``(low, high)``, each of shape ``(R,)``, with ``low <= high``.

    Parameters
    ----------
    input_limits : tuple of array_like or None
        Lower and upper bounds per input channel. Infinite bounds are allowed (one-sided limits),
        NaN is not.
    num_inputs : int or None
        Required ``R``; ``None`` accepts any length.

    Returns
    -------
    tuple of ndarray or None
    """
    if input_limits is None:
        return None
    try:
        low_raw, high_raw = input_limits  # type: ignore[misc]
    except (TypeError, ValueError) as exc:
        raise ValueError("input_limits must be a pair (low, high) or None") from exc
    low = np.atleast_1d(np.asarray(low_raw, dtype=np.float64)).copy()
    high = np.atleast_1d(np.asarray(high_raw, dtype=np.float64)).copy()
    if low.ndim != 1 or high.ndim != 1 or low.shape != high.shape:
        raise ValueError(
            f"input_limits low and high must be 1-D of equal length, got {low.shape} and {high.shape}"
        )
    if num_inputs is not None and low.shape[0] != num_inputs:
        raise ValueError(f"input_limits must have {num_inputs} entries each, got {low.shape[0]}")
    if np.any(np.isnan(low)) or np.any(np.isnan(high)):
        raise ValueError("input_limits must not contain NaN")
    if np.any(low > high):
        bad = np.flatnonzero(low > high).tolist()
        raise ValueError(f"input_limits have low > high for input(s) {bad}")
    if np.any(np.isposinf(low)) or np.any(np.isneginf(high)):
        raise ValueError("input_limits admit no finite input (low = +inf or high = -inf)")
    return low, high


def validate_mode(mode: Optional[str], known: Tuple[str, ...], default: str) -> str:
    """Resolve the learning mode name; ``None`` selects ``default``.

    Parameters
    ----------
    mode : str or None
        Requested mode.
    known : tuple of str
        Accepted names.
    default : str
        Mode used for ``None``.

    Returns
    -------
    str
    """
    if mode is None:
        return default
    if mode not in known:
        raise ValueError(f"mode must be one of {known} or None, got {mode!r}")
    return mode
