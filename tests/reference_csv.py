"""Reference motion files for the tests: a joint-space and a needle-tip CSV from the home pose."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from scara_task import HOME_POSE, forward_kinematics


def blend(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0 -> 1 over ``s`` in [0, 1] (starts and ends at rest)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def joint_motion(duration: float = 1.0, sample_time: float = 0.01,
                 amplitude: Sequence[float] = (0.3, -0.2)) -> tuple[np.ndarray, np.ndarray]:
    """Times (from 0) and joint angles of an out-and-back motion from the home pose."""
    t = np.arange(int(round(duration / sample_time)) + 1) * sample_time
    shape = blend(2.0 * t / duration) - blend(2.0 * t / duration - 1.0)
    return t, np.asarray(HOME_POSE) + shape[:, None] * np.asarray(amplitude)


def tip_motion(duration: float = 1.0, sample_time: float = 0.01,
               radius: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Times (from 0) and tip positions [m] of a circle through the home tip position."""
    t = np.arange(int(round(duration / sample_time)) + 1) * sample_time
    phase = 2.0 * np.pi * blend(t / duration)
    home = forward_kinematics(np.asarray(HOME_POSE))
    return t, home + radius * np.stack([np.sin(phase), 1.0 - np.cos(phase)], axis=-1)


def write_csv(path: Path, header: Sequence[str], t: np.ndarray, values: np.ndarray) -> Path:
    """Write ``t`` and ``values`` under ``header`` with full float precision; return ``path``."""
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in (time, *row))
                                  for time, row in zip(t, values)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
