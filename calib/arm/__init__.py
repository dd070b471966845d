"""A camera on the arm: the URDF's kinematics, joint conventions and units, the mount, and several captures in one fit.

``base_from_camera(q) = base_from_mount(q) @ mount_from_camera``; URDF joint angles in radians inside.
"""

from ._kinematics import JOINT_CONVENTIONS, UrdfArm, camera_pose, default_joint_convention, joints_in_convention, urdf_joints_rad
from ._joint_readings import (
    DEFAULT_MOUNT_TOLERANCE_DEG, DEFAULT_MOUNT_TOLERANCE_MM, JointReading, MountTolerance, NominalMount, NominalMountCheck,
    any_other_reading_within_limits, check_nominal_mount, mount_file_doubt, nominal_mount_from_urdf, read_nominal_mount, reading_flags, readings_of,
)
from ._mounted import DEFAULT_STACKED_FIT, STACKED_FITS, resolved_stacked_fit, CaptureResult, MountCalibration, calibrate_mounted, fit_with_capture_errors, mount_from_single, POSE_DISAGREES
from ._mount_report import mount_report_dict, write_mount_matrix, read_mount_matrix
from ._drift import DRIFT_VERDICTS, DriftCheck, check_drift
from ._accuracy import ARM_KINEMATICS, ARM_ACCURACY_CLASSES_M, ARM_ACCURACY_SOURCE, CALIBRATED_OVER_UNCALIBRATED, arm_accuracy_m
from ._captures import CapturesTable, read_captures_csv, write_captures_csv, parse_joints, check_joint_limits, JOINT_UNITS, check_joint_reading

__all__ = [
    "JOINT_CONVENTIONS", "UrdfArm", "camera_pose", "default_joint_convention", "joints_in_convention", "urdf_joints_rad", "DEFAULT_MOUNT_TOLERANCE_DEG", "DEFAULT_MOUNT_TOLERANCE_MM",
    "JointReading", "MountTolerance", "NominalMount", "NominalMountCheck", "any_other_reading_within_limits", "check_nominal_mount", "mount_file_doubt", "nominal_mount_from_urdf", "read_nominal_mount",
    "reading_flags", "readings_of", "STACKED_FITS", "DEFAULT_STACKED_FIT", "resolved_stacked_fit", "CaptureResult", "MountCalibration", "calibrate_mounted", "fit_with_capture_errors", "mount_from_single",
    "POSE_DISAGREES", "mount_report_dict", "write_mount_matrix", "read_mount_matrix", "CapturesTable", "read_captures_csv", "write_captures_csv", "parse_joints",
    "check_joint_limits", "JOINT_UNITS", "check_joint_reading", "ARM_KINEMATICS", "ARM_ACCURACY_CLASSES_M", "ARM_ACCURACY_SOURCE",
    "CALIBRATED_OVER_UNCALIBRATED", "arm_accuracy_m", "DRIFT_VERDICTS", "DriftCheck", "check_drift",
]
