"""The learner's input trajectories and the trial results (``aimole_msgs``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from aimole_core import FeedbackLaw
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from builtin_interfaces.msg import Time

from .checks import (MessageError, _check_index, _check_matrix, _check_names,
                     _check_reference_name, _check_sample_time, _freeze, _header, _named_matrix,
                     _to_float_array)
from .feedback import check_law_fits, feedback_fields, feedback_from_fields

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
    feedback : aimole_core.FeedbackLaw or None
        The trial's feedback law around ``inputs`` (None: feedforward only;
        :mod:`.feedback`).
    state_names : tuple of str
        Names of the law's state variables (empty without a law).
    """

    trial_index: int
    reference_name: str
    input_names: tuple[str, ...]
    sample_time: float
    inputs: np.ndarray
    mode: str
    phase: int
    feedback: FeedbackLaw | None = None
    state_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = tuple(_check_names(self.input_names, "input names"))
        if int(self.phase) not in PHASE_CODES.values():
            raise MessageError(f"phase {self.phase} is not one of {sorted(PHASE_CODES.values())}")
        _freeze(self, trial_index=_check_index(self.trial_index),
                reference_name=_check_reference_name(self.reference_name), input_names=names,
                sample_time=_check_sample_time(self.sample_time), phase=int(self.phase),
                inputs=_check_matrix(self.inputs, None, len(names), "input trajectory"))
        if self.feedback is not None:
            check_law_fits(self.feedback, self.inputs, self.state_names)
            _freeze(self, state_names=tuple(self.state_names))

    @property
    def num_samples(self) -> int:
        """Number of samples ``N``."""
        return self.inputs.shape[0]


def input_trajectory_to_msg(data: InputTrajectoryData, stamp: Time | None = None
                            ) -> InputTrajectory:
    """Encode an :class:`InputTrajectoryData` as an ``aimole_msgs/InputTrajectory``.

    Parameters
    ----------
    data : InputTrajectoryData
        The input to send.
    stamp : builtin_interfaces.msg.Time, optional
        Header time stamp.

    Returns
    -------
    aimole_msgs.msg.InputTrajectory
    """
    return InputTrajectory(
        header=_header(stamp), trial_index=data.trial_index, reference_name=data.reference_name,
        input_names=list(data.input_names), sample_time=data.sample_time,
        num_samples=data.num_samples, data=_to_float_array(data.inputs), mode=data.mode,
        phase=data.phase, **feedback_fields(data.feedback, data.state_names))


def input_trajectory_from_msg(msg: InputTrajectory, input_names: Sequence[str] | None = None,
                              state_names: Sequence[str] | None = None) -> InputTrajectoryData:
    """Decode and check an ``InputTrajectory``.

    Parameters
    ----------
    msg : aimole_msgs.msg.InputTrajectory
        The received message.
    input_names : sequence of str, optional
        Input order the receiver wants (matched by name). Default: as sent.
    state_names : sequence of str, optional
        State order the receiver wants for the feedback law (matched by name). Default: as sent.

    Returns
    -------
    InputTrajectoryData

    Raises
    ------
    MessageError
        If ``len(data) != num_samples * len(input_names)``, names do not match, a value is
        not finite, the sample time is not positive, or the feedback fields do not fit
        (:func:`.feedback.feedback_from_fields`).
    """
    names, inputs = _named_matrix(msg.data, msg.num_samples, msg.input_names, input_names, "input")
    law = feedback_from_fields(msg, inputs, names, state_names)
    states = () if law is None else tuple(state_names or msg.feedback_state_names)
    return InputTrajectoryData(msg.trial_index, msg.reference_name, names, msg.sample_time, inputs,
                               msg.mode, msg.phase, law, states)


@dataclass(frozen=True)
class TrialData:
    """What was applied and measured in one trial.

    Attributes
    ----------
    trial_index : int
        Which trial of the reference it was (counted from 0).
    reference_name : str
        The reference the trial tracked.
    sample_time : float
        Spacing of the samples [s].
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
        inputs = tuple(_check_names(self.input_names, "input names"))
        states = tuple(_check_names(self.state_names, "state names"))
        u = _check_matrix(self.inputs, None, len(inputs), "trial input")
        if self.aborted and not self.abort_reason:
            raise MessageError("an aborted trial must state its abort reason")
        _freeze(self, trial_index=_check_index(self.trial_index),
                reference_name=_check_reference_name(self.reference_name),
                sample_time=_check_sample_time(self.sample_time), input_names=inputs,
                state_names=states, inputs=u, aborted=bool(self.aborted),
                states=_check_matrix(self.states, u.shape[0] + 1, len(states), "trial states"))

    @property
    def num_samples(self) -> int:
        """Number of input samples ``N``."""
        return self.inputs.shape[0]


def trial_result_to_msg(data: TrialData, stamp: Time | None = None) -> TrialResult:
    """Encode a :class:`TrialData` as an ``aimole_msgs/TrialResult``.

    Parameters
    ----------
    data : TrialData
        What was applied and measured.
    stamp : builtin_interfaces.msg.Time, optional
        When the trial ended (header stamp); unset if None.

    Returns
    -------
    aimole_msgs.msg.TrialResult
        The message, trajectories flattened time-major.
    """
    return TrialResult(
        header=_header(stamp), trial_index=data.trial_index, reference_name=data.reference_name,
        sample_time=data.sample_time, num_samples=data.num_samples,
        input_names=list(data.input_names), input=_to_float_array(data.inputs),
        state_names=list(data.state_names), states=_to_float_array(data.states),
        aborted=data.aborted, abort_reason=data.abort_reason)


def trial_result_from_msg(msg: TrialResult, input_names: Sequence[str] | None = None,
                          state_names: Sequence[str] | None = None) -> TrialData:
    """Decode and check a ``TrialResult``.

    Parameters
    ----------
    msg : aimole_msgs.msg.TrialResult
        The received message.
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
    inputs = _named_matrix(msg.input, msg.num_samples, msg.input_names, input_names,
                           "trial input")
    states = _named_matrix(msg.states, msg.num_samples + 1, msg.state_names, state_names,
                           "trial states")
    return TrialData(msg.trial_index, msg.reference_name, msg.sample_time, *inputs, *states,
                     msg.aborted, msg.abort_reason)
