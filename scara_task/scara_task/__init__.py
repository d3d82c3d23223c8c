"""The injection task of the two-joint SCARA: what both a real arm's controller and the
simulator know about it. Joint names, home pose, link lengths and limits (:class:`ArmSpec`),
kinematics, the reference motions (built in or read from CSV files) and their checks, and the
needle-tip error in millimetres.

Pure numpy; neither ROS nor the simulator is needed.
"""

from .arm import HOME_POSE, JOINT_NAMES, ArmSpec, Geometry
from .kinematics import forward_kinematics, inverse_kinematics, tip_jacobian, workspace_radius
from .metrics import tip_distance_mm, tip_error_mm
from .motion_limits import motion_limit_violation
from .reference_files import (FileReference, ReferenceFileError, continuous_inverse_kinematics,
                              load_reference_file, read_csv_rows, uniform_sample_time)
from .references import DEFAULT_DURATION, REFERENCE_NAMES, check_reference, reference_motions

__all__ = [
    "ArmSpec",
    "DEFAULT_DURATION",
    "FileReference",
    "Geometry",
    "HOME_POSE",
    "JOINT_NAMES",
    "REFERENCE_NAMES",
    "ReferenceFileError",
    "check_reference",
    "continuous_inverse_kinematics",
    "forward_kinematics",
    "inverse_kinematics",
    "load_reference_file",
    "motion_limit_violation",
    "read_csv_rows",
    "reference_motions",
    "tip_distance_mm",
    "tip_error_mm",
    "tip_jacobian",
    "uniform_sample_time",
    "workspace_radius",
]
