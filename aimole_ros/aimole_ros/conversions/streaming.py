"""ros2_control-style streaming: ``sensor_msgs/JointState`` in, ``Float64MultiArray`` out."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .checks import MessageError, _check_names, _to_float_array


def joint_state_sample(msg: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """State vector ``[positions, velocities]`` of the named joints from a ``JointState``.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        May list more joints than wanted, in any order.
    joint_names : sequence of str
        Joints to read, in the order of the returned state (see :func:`joint_state_names`).

    Returns
    -------
    ndarray, shape (2 J,)
        Positions [rad] then velocities [rad/s]. Values are NOT checked for finiteness: a
        non-finite state is a safety event the caller must see, not a malformed message.

    Raises
    ------
    MessageError
        If a joint is missing, names repeat, or position/velocity lengths differ from the names.
    """
    names = _check_names(msg.name, "joint state names")
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        raise MessageError(f"joint state has {len(names)} names but {len(msg.position)} "
                           f"positions and {len(msg.velocity)} velocities")
    missing = [joint for joint in joint_names if joint not in names]
    if missing:
        raise MessageError(f"joint state {names} lacks joints {missing}")
    order = [names.index(joint) for joint in joint_names]
    position = np.asarray(msg.position, dtype=np.float64)[order]
    velocity = np.asarray(msg.velocity, dtype=np.float64)[order]
    return np.concatenate([position, velocity])


def effort_command_msg(torques: np.ndarray) -> Float64MultiArray:
    """``Float64MultiArray`` with one finite torque per joint (controller joint order)."""
    torques = np.asarray(torques, dtype=np.float64).ravel()
    if not np.all(np.isfinite(torques)):
        raise MessageError(f"torque command {torques} is not finite")
    return Float64MultiArray(data=_to_float_array(torques))
