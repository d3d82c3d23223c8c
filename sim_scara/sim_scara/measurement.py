"""Joint sensors: quantising encoders with additive noise on angles, noisy velocity estimates."""

from __future__ import annotations

import numpy as np
from scara_task.validation import as_finite_array


#: Velocity noise per unit angle noise (1/s) when ``noise_std`` is a scalar: a drive's velocity
#: estimate from encoder differences over about 20 ms has ``sqrt(2) * sigma / 0.02 s ~ 70 sigma``
#: noise before its filter; 50/s is that, lightly filtered.
VELOCITY_NOISE_PER_ANGLE_NOISE = 50.0
#: Default angle noise (rad): about half an encoder count of a 17-bit link-side encoder,
#: i.e. 8 micrometres at the 400 mm tip, far below the 0.1 mm the learner must reach.
DEFAULT_ANGLE_NOISE = 2.0e-5


def noise_levels(noise_std: float | np.ndarray) -> np.ndarray:
    """Per-state noise standard deviations ``[alpha, beta, alpha_dot, beta_dot]``.

    Parameters
    ----------
    noise_std : float or array_like of shape (4,)
        A scalar is the angle noise (rad); the velocity noise is then
        ``VELOCITY_NOISE_PER_ANGLE_NOISE`` times it (rad/s). Four values are used as given.

    Returns
    -------
    ndarray, shape (4,)
    """
    levels = as_finite_array(noise_std, "noise_std")
    if levels.ndim == 0:
        angle = float(levels)
        velocity = VELOCITY_NOISE_PER_ANGLE_NOISE * angle
        levels = np.array([angle, angle, velocity, velocity])
    if levels.shape != (4,) or np.any(levels < 0.0):
        raise ValueError(f"noise_std must be a non-negative scalar or 4 non-negative values, "
                         f"got {noise_std!r}")
    return levels


class JointSensors:
    """Measurement model of the joint encoders and velocity estimates.

    Angles are ``round((q + n) / r) * r`` (encoder of resolution ``r`` reading the angle plus
    vibration and read noise ``n``); velocities are the true velocity plus Gaussian noise. One
    random generator serves every measurement, so a sequence of trials is reproducible under the
    seed while each trial gets fresh noise.

    Parameters
    ----------
    noise_std : float or array_like of shape (4,)
        See :func:`noise_levels`.
    resolution : float
        Angle of one encoder count (rad); 0 for an ideal encoder.
    seed : int or None
        Seed of the noise generator.
    """

    def __init__(self, noise_std: float | np.ndarray, resolution: float, seed: int | None) -> None:
        self.levels = noise_levels(noise_std)
        self.resolution = float(resolution)
        self._rng = np.random.default_rng(seed)

    def measure(self, states: np.ndarray) -> np.ndarray:
        """Measured ``[alpha, beta, alpha_dot, beta_dot]`` for true states of shape (..., 4)."""
        states = np.asarray(states, dtype=float)
        measured = states + self.levels * self._rng.standard_normal(states.shape)
        if self.resolution > 0.0:
            measured[..., :2] = np.round(measured[..., :2] / self.resolution) * self.resolution
        return measured
