"""Input checks shared by the public functions: clear ValueErrors instead of silent NaNs."""

from __future__ import annotations

import numpy as np


def as_finite_array(value: object, name: str, last_dim: int | None = None,
                    ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a float array and check its shape and finiteness.

    Parameters
    ----------
    value : array_like
        What the caller passed.
    name : str
        How the error message calls it.
    last_dim : int, optional
        Required length of the last axis.
    ndim : int, optional
        Required number of dimensions.

    Returns
    -------
    ndarray of float

    Raises
    ------
    ValueError
        If the value is not numeric, has the wrong shape, or holds NaN or infinity.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numeric: {error}") from None
    if ndim is not None and array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    if last_dim is not None and (array.ndim == 0 or array.shape[-1] != last_dim):
        raise ValueError(f"{name} must have last dimension {last_dim}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite (no NaN or infinity)")
    return array
