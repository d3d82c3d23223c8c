"""The learner's input trajectories and the trial results (``aimole_msgs``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from builtin_interfaces.msg import Time

from .checks import (MessageError, _check_index, _check_matrix, _check_names,
                     _check_reference_name, _check_sample_time, _matrix_from_flat,
                     _to_float_array, reorder_columns)

#: ``LearningProgress.PHASE_*`` / ``InputTrajectory.phase`` for the learner's phase strings.
PHASE_CODES = {
    "probing": LearningProgress.PHASE_PROBING,
    "learning": LearningProgress.PHASE_LEARNING,
    "done": LearningProgress.PHASE_DONE,
}


@dataclass(frozen=True)
class InputTrajectoryData:
    """The feedforward input for one trial, as the learner publishes it.

    Attributes
    ----------
    trial_index : int
        0-based trial index within the reference.
    reference_name : str
        Reference this input is for.
    input_names : tuple of str
        Joint names, one per column of ``inputs``.
    sample_time : float
        Sample time [s].
    inputs : ndarray, shape (N, R)
        Joint torques [N m].
    mode : str
        Learner mode that produced it.
    phase : int
        ``LearningProgress.PHASE_*`` code.
    """

    trial_index: int
    reference_name: str
    input_names: tuple[str, ...]
    sample_time: float
    inputs: np.ndarray
    mode: str
    phase: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "trial_index", _check_index(self.trial_index))
        object.__setattr__(self, "reference_name", _check_reference_name(self.reference_name))
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        object.__setattr__(self, "sample_time", _check_sample_time(self.sample_time))
        object.__setattr__(
            self, "inputs", _check_matrix(self.inputs, None, len(self.input_names), "input trajectory")
        )
        if int(self.phase) not in PHASE_CODES.values():
            raise MessageError(f"phase {self.phase} is not one of {sorted(PHASE_CODES.values())}")
        object.__setattr__(self, "phase", int(self.phase))

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.inputs.shape[0]


def input_trajectory_to_msg(data: InputTrajectoryData, stamp: Time | None = None) -> InputTrajectory:
    """Encode an :class:`InputTrajectoryData` as an ``aimole_msgs/InputTrajectory``."""
    msg = InputTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.trial_index = data.trial_index
    msg.reference_name = data.reference_name
    msg.input_names = list(data.input_names)
    msg.sample_time = data.sample_time
    msg.num_samples = data.num_samples
    msg.data = _to_float_array(data.inputs)
    msg.mode = data.mode
    msg.phase = data.phase
    return msg


def input_trajectory_from_msg(
    msg: InputTrajectory, input_names: Sequence[str] | None = None
) -> InputTrajectoryData:
    """Decode and check an ``InputTrajectory``.

    Parameters
    ----------
    msg : aimole_msgs.msg.InputTrajectory
    input_names : sequence of str, optional
        Input order the receiver wants (matched by name). Default: as sent.

    Returns
    -------
    InputTrajectoryData

    Raises
    ------
    MessageError
        If ``len(data) != num_samples * len(input_names)``, names do not match, a value is
        not finite, or the sample time is not positive.
    """
    sent_names = _check_names(msg.input_names, "input names")
    inputs = _matrix_from_flat(msg.data, msg.num_samples, len(sent_names), "input trajectory")
    wanted = sent_names if input_names is None else list(input_names)
    inputs = reorder_columns(inputs, sent_names, wanted, "input names")
    return InputTrajectoryData(
        msg.trial_index, msg.reference_name, tuple(wanted), msg.sample_time, inputs, msg.mode, msg.phase
    )


@dataclass(frozen=True)
class TrialData:
    """What was applied and measured in one trial.

    Attributes
    ----------
    trial_index : int
        0-based trial index within the reference.
    reference_name : str
        Reference tracked.
    sample_time : float
        Sample time [s].
    input_names : tuple of str
        Joint names of the input columns.
    inputs : ndarray, shape (N, R)
        Applied joint torques [N m].
    state_names : tuple of str
        State variable names of the state columns.
    states : ndarray, shape (N + 1, M)
        Measured states; ``states[0]`` is the initial state.
    aborted : bool
        True if the trial was ended for safety (then it must not be learned from).
    abort_reason : str
        Why, and how the trajectories were padded after the abort.
    """

    trial_index: int
    reference_name: str
    sample_time: float
    input_names: tuple[str, ...]
    inputs: np.ndarray
    state_names: tuple[str, ...]
    states: np.ndarray
    aborted: bool = False
    abort_reason: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "trial_index", _check_index(self.trial_index))
        object.__setattr__(self, "reference_name", _check_reference_name(self.reference_name))
        object.__setattr__(self, "sample_time", _check_sample_time(self.sample_time))
        object.__setattr__(self, "input_names", tuple(_check_names(self.input_names, "input names")))
        object.__setattr__(self, "state_names", tuple(_check_names(self.state_names, "state names")))
        inputs = _check_matrix(self.inputs, None, len(self.input_names), "trial input")
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(
            self,
            "states",
            _check_matrix(self.states, inputs.shape[0] + 1, len(self.state_names), "trial states"),
        )
        object.__setattr__(self, "aborted", bool(self.aborted))
        if self.aborted and not self.abort_reason:
            raise MessageError("an aborted trial must state its abort reason")

    @property
    def num_samples(self) -> int:
        """Number of input samples ``N``."""
        return self.inputs.shape[0]


def trial_result_to_msg(data: TrialData, stamp: Time | None = None) -> TrialResult:
    """Encode a :class:`TrialData` as an ``aimole_msgs/TrialResult``."""
    msg = TrialResult()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.trial_index = data.trial_index
    msg.reference_name = data.reference_name
    msg.sample_time = data.sample_time
    msg.num_samples = data.num_samples
    msg.input_names = list(data.input_names)
    msg.input = _to_float_array(data.inputs)
    msg.state_names = list(data.state_names)
    msg.states = _to_float_array(data.states)
    msg.aborted = data.aborted
    msg.abort_reason = data.abort_reason
    return msg


def trial_result_from_msg(
    msg: TrialResult,
    input_names: Sequence[str] | None = None,
    state_names: Sequence[str] | None = None,
) -> TrialData:
    """Decode and check a ``TrialResult``.

    Parameters
    ----------
    msg : aimole_msgs.msg.TrialResult
    input_names, state_names : sequence of str, optional
        Column orders the receiver wants (matched by name). Default: as sent.

    Returns
    -------
    TrialData

    Raises
    ------
    MessageError
        If ``len(input) != N * R``, ``len(states) != (N + 1) * M``, names do not match, or a
        value is not finite.
    """
    sent_inputs = _check_names(msg.input_names, "input names")
    sent_states = _check_names(msg.state_names, "state names")
    inputs = _matrix_from_flat(msg.input, msg.num_samples, len(sent_inputs), "trial input")
    states = _matrix_from_flat(msg.states, msg.num_samples + 1, len(sent_states), "trial states")
    wanted_inputs = sent_inputs if input_names is None else list(input_names)
    wanted_states = sent_states if state_names is None else list(state_names)
    inputs = reorder_columns(inputs, sent_inputs, wanted_inputs, "input names")
    states = reorder_columns(states, sent_states, wanted_states, "state names")
    return TrialData(
        msg.trial_index,
        msg.reference_name,
        msg.sample_time,
        tuple(wanted_inputs),
        inputs,
        tuple(wanted_states),
        states,
        msg.aborted,
        msg.abort_reason,
    )
