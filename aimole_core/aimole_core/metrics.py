"""The learning metric of AI-MOLE: the normalised error norm of each trial.

``eps_j = ||r - y_j|| / ||r - y_1||`` (Frobenius norm over samples and outputs), so the first
trial scores 1 and a perfect trial 0, whatever the units and size of the outputs.
"""

from __future__ import annotations

from typing import Iterable, List

import numpy as np


def error_norm(reference: np.ndarray, output: np.ndarray) -> float:
    """Tracking-error norm ``||r - y||`` of one trial.

    Parameters
    ----------
    reference : ndarray, shape (N, O)
        The reference ``r``.
    output : ndarray, shape (N, O)
        The measured output ``y``.

    Returns
    -------
    float
        Frobenius norm of ``r - y``.
    """
    return float(np.linalg.norm(np.asarray(reference, dtype=float) - np.asarray(output, dtype=float)))


def normalized_error(norm: float, first_norm: float) -> float:
    """``norm / first_norm``, with 0 for a perfect first trial followed by a perfect one.

    Parameters
    ----------
    norm : float
        Error norm of the trial.
    first_norm : float
        Error norm of the first trial.

    Returns
    -------
    float
        The normalised error; ``inf`` if the first trial was perfect and this one is not.
    """
    if first_norm > 0.0:
        return norm / first_norm
    return 0.0 if norm == 0.0 else float("inf")


def normalized_errors(reference: np.ndarray, outputs: Iterable[np.ndarray]) -> List[float]:
    """``eps_j = ||r - y_j|| / ||r - y_1||`` for every trial's output, in trial order.

    Parameters
    ----------
    reference : ndarray, shape (N, O)
        The reference ``r``.
    outputs : iterable of ndarray, shape (N, O)
        The measured outputs ``y_1, y_2, ...``.

    Returns
    -------
    list of float
        One normalised error per output (empty for no output).
    """
    norms = [error_norm(reference, y) for y in outputs]
    return [normalized_error(norm, norms[0]) for norm in norms]
