"""The feedback law of a trial in the ``feedback_*`` fields of ``aimole_msgs/InputTrajectory``.

Layout (see ``InputTrajectory.msg``): ``feedback_gains[(n * R + r) * M + m] = K_n[r, m]``,
``feedback_states[n * M + m] = x_pred_m(n)`` for ``n = 0..N``, ``feedback_correction_limit[r]``
(empty: unbounded), ``feedback_fallback[n * R + r] = a_r(n)`` (empty: none),
``M = len(feedback_state_names)``. All five empty: no law.

Decoding checks lengths and names (inputs and states are matched by name like every other
trajectory) but not whether the values are finite: a non-finite or implausibly large law is a
safety decision of the node that would apply it (:mod:`aimole_ros.feedback_streaming`), which
refuses the trial with its reason instead of dropping the message unseen.
"""

from __future__ import annotations

import array
from typing import Any, Sequence

import numpy as np
from aimole_core import FeedbackLaw

from .checks import MessageError, _check_names, _to_float_array, reorder_columns


def check_law_fits(law: FeedbackLaw, feedforward: np.ndarray, state_names: Sequence[str]) -> None:
    """Raise :class:`MessageError` unless ``law`` is designed around ``feedforward`` and has one
    state per name.

    Parameters
    ----------
    law : aimole_core.FeedbackLaw
    feedforward : ndarray, shape (N, R)
        The input trajectory the law is sent with.
    state_names : sequence of str
        Names of the law's state variables.
    """
    names = _check_names(state_names, "feedback state names")
    if len(names) != law.states.shape[1]:
        raise MessageError(f"feedback state names {names} do not fit the law's "
                           f"{law.states.shape[1]} states")
    if law.feedforward.shape != np.shape(feedforward) or not np.array_equal(law.feedforward,
                                                                            feedforward):
        raise MessageError("the feedback law was designed around another feedforward than the "
                           "input trajectory it is sent with")


def feedback_fields(law: FeedbackLaw | None, state_names: Sequence[str]) -> dict[str, Any]:
    """The ``feedback_*`` field values of an ``InputTrajectory`` for ``law``.

    Parameters
    ----------
    law : aimole_core.FeedbackLaw or None
        The law around the message's feedforward; None for feedforward only (empty fields).
    state_names : sequence of str
        Names of the law's state variables (columns of its gains and states).

    Returns
    -------
    dict
        Keyword arguments for ``InputTrajectory``.

    Raises
    ------
    MessageError
        If the names do not fit the law.
    """
    if law is None:
        return {"feedback_state_names": [], "feedback_gains": array.array("d"),
                "feedback_states": array.array("d"), "feedback_correction_limit": array.array("d"),
                "feedback_fallback": array.array("d")}
    check_law_fits(law, law.feedforward, state_names)
    limit = array.array("d") if law.correction_limit is None else _to_float_array(law.correction_limit)
    fallback = (array.array("d") if law.fallback_input is None
                else _to_float_array(law.fallback_input))
    return {"feedback_state_names": list(state_names), "feedback_gains": _to_float_array(law.gains),
            "feedback_states": _to_float_array(law.states), "feedback_correction_limit": limit,
            "feedback_fallback": fallback}


def feedback_from_fields(msg: Any, feedforward: np.ndarray, input_names: Sequence[str],
                         state_names: Sequence[str] | None = None) -> FeedbackLaw | None:
    """Decode the feedback law of an ``InputTrajectory`` (None if it carries none).

    Parameters
    ----------
    msg : aimole_msgs.msg.InputTrajectory
        The received message (its ``input_names`` and ``feedback_*`` fields are read).
    feedforward : ndarray, shape (N, R)
        The message's decoded feedforward, columns in the order of ``input_names``.
    input_names : sequence of str
        Input order of ``feedforward``; the gains' rows are put in this order.
    state_names : sequence of str, optional
        State order the receiver wants (matched by name). Default: as sent.

    Returns
    -------
    aimole_core.FeedbackLaw or None
        Without input limits (the applying node adds its own).

    Raises
    ------
    MessageError
        If only some fields are set, a length does not fit ``N``, ``R`` and ``M``, names do not
        match, or a correction limit is negative.
    """
    fields = (msg.feedback_state_names, msg.feedback_gains, msg.feedback_states,
              msg.feedback_correction_limit, msg.feedback_fallback)
    if not any(len(field) for field in fields):
        return None
    sent = _check_names(msg.feedback_state_names, "feedback state names")
    wanted = sent if state_names is None else list(state_names)
    count, inputs, states = feedforward.shape[0], feedforward.shape[1], len(sent)
    gains = np.array(msg.feedback_gains, dtype=np.float64)
    if gains.size != count * inputs * states:
        raise MessageError(f"feedback gains have {gains.size} values, expected {count} samples x "
                           f"{inputs} inputs x {states} states = {count * inputs * states}")
    predicted = np.array(msg.feedback_states, dtype=np.float64)
    if predicted.size != (count + 1) * states:
        raise MessageError(f"feedback states have {predicted.size} values, expected {count + 1} "
                           f"samples x {states} states = {(count + 1) * states}")
    limit = np.array(msg.feedback_correction_limit, dtype=np.float64)
    if limit.size not in (0, inputs):
        raise MessageError(f"feedback correction limit has {limit.size} values, expected 0 or "
                           f"{inputs}")
    fallback = np.array(msg.feedback_fallback, dtype=np.float64)
    if fallback.size not in (0, count * inputs):
        raise MessageError(f"feedback fallback has {fallback.size} values, expected 0 or {count} "
                           f"samples x {inputs} inputs = {count * inputs}")
    # index maps from the sender's order to the receiver's, checked by name
    state_order = reorder_columns(np.arange(states)[None], sent, wanted, "feedback state names")[0]
    input_order = reorder_columns(np.arange(inputs)[None], list(msg.input_names), input_names,
                                  "input names")[0]
    gains = gains.reshape(count, inputs, states)[:, input_order][:, :, state_order]
    predicted = predicted.reshape(count + 1, states)[:, state_order]
    try:
        return FeedbackLaw(gains, predicted, feedforward,
                           correction_limit=limit[input_order] if limit.size else None,
                           fallback_input=(fallback.reshape(count, inputs)[:, input_order]
                                           if fallback.size else None))
    except ValueError as error:
        raise MessageError(f"feedback law: {error}") from None
