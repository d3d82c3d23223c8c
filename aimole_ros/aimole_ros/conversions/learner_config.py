"""The learner configuration: JSON in a ``std_msgs/String`` on ``/aimole/learner_config``."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np
from aimole_core import AIMOLE
from std_msgs.msg import String

from .checks import MessageError, _check_names, joint_output_matrix


@dataclass(frozen=True)
class LearnerConfig:
    """The learner settings that, with the recorded messages, determine every input it sends.

    Attributes
    ----------
    mode : str or None
        Requested ``AIMOLE`` mode (None: the library's best-measured default).
    seed : int
        ``AIMOLE`` seed.
    input_limits : tuple of two tuples of float, or None
        ``(low, high)`` per input, in the order of ``input_names``; None for unlimited.
    input_names : tuple of str
        Names of the inputs the limits refer to.
    feedback : bool
        ``AIMOLE(feedback=...)``: a time-varying LQR law with every learning trial's input.
    """

    mode: str | None
    seed: int
    input_limits: tuple[tuple[float, ...], tuple[float, ...]] | None
    input_names: tuple[str, ...]
    feedback: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.feedback, bool):
            raise MessageError(f"feedback must be true or false, got {self.feedback!r}")
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        if self.input_limits is not None:
            low, high = (tuple(float(v) for v in side) for side in self.input_limits)
            count = len(self.input_names)
            if len(low) != count or len(high) != count:
                raise MessageError(f"input limits need {count} low and {count} high values")
            if not all(math.isfinite(v) for v in low + high) or any(l >= h for l, h in zip(low, high)):
                raise MessageError(f"input limits low {low} must be finite and below high {high}")
            object.__setattr__(self, "input_limits", (low, high))

    def limits_array(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``input_limits`` as the ``(low, high)`` arrays ``AIMOLE`` takes, or None."""
        if self.input_limits is None:
            return None
        return np.array(self.input_limits[0]), np.array(self.input_limits[1])

    def learner(self, reference: np.ndarray, sample_time: float) -> AIMOLE:
        """A fresh ``AIMOLE`` for joint-space ``reference`` (the node's and the offline re-run's)."""
        return AIMOLE(reference, joint_output_matrix(self.input_names), sample_time,
                      input_limits=self.limits_array(), mode=self.mode, seed=self.seed,
                      feedback=self.feedback)


def learner_config_to_msg(config: LearnerConfig) -> String:
    """Encode a :class:`LearnerConfig` as JSON in a ``std_msgs/String``."""
    return String(data=json.dumps(asdict(config)))  # tuples become JSON lists


def learner_config_from_msg(msg: String) -> LearnerConfig:
    """Decode a :class:`LearnerConfig` from its JSON ``std_msgs/String``."""
    try:
        fields = json.loads(msg.data)
        return LearnerConfig(mode=fields["mode"], seed=int(fields["seed"]),
                             input_limits=fields["input_limits"],
                             input_names=tuple(fields["input_names"]),
                             feedback=fields.get("feedback", False))  # absent: feedforward only
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise MessageError(f"learner configuration {msg.data!r} is not valid: {error}") from error
