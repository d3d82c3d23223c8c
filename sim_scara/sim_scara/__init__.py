"""Simulated two-joint SCARA arm for AI-MOLE: dynamics, friction, limits, sensors, ROS node.

The pure part (everything importable from here) needs only numpy; the ROS node lives in
:mod:`sim_scara.scara_sim_node` and is imported only when run. The task knowledge (kinematics,
reference motions, joint names, home pose) comes from :mod:`scara_task` and is re-exported.
"""

from scara_task import (HOME_POSE, JOINT_NAMES, REFERENCE_NAMES, forward_kinematics,
                        inverse_kinematics, reference_motions, tip_jacobian, workspace_radius)

from .arm import OUTPUT_MATRIX, ScaraArm
from .dynamics import ArmDynamics, inverse_dynamics, kinetic_energy
from .measurement import DEFAULT_ANGLE_NOISE
from .params import STATE_NAMES, ScaraParams
from .references import reference_torques

__all__ = [
    "ArmDynamics",
    "DEFAULT_ANGLE_NOISE",
    "HOME_POSE",
    "JOINT_NAMES",
    "OUTPUT_MATRIX",
    "REFERENCE_NAMES",
    "STATE_NAMES",
    "ScaraArm",
    "ScaraParams",
    "forward_kinematics",
    "inverse_dynamics",
    "inverse_kinematics",
    "kinetic_energy",
    "reference_motions",
    "reference_torques",
    "tip_jacobian",
    "workspace_radius",
]
