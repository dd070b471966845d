"""cubecal's calibrator: eye-to-hand calibration from touched vertices and one point cloud, or several at known joints.

It depends only on numpy and Open3D (never on the twin), so that it runs
unchanged on a real capture. On a cell's files, :func:`calibrate_files` does what ``cubecal calibrate``
does (the CLI calls it); :func:`load_cloud` and :func:`load_touched` read the files with the CLI's unit
detection and checks, and :func:`calibrate` works on arrays in metres. A camera on the arm's forearm:
:func:`calibrate_mounted_files` (``cubecal calibrate --robot R --joints ... | --captures CSV``) gives ``mount_from_camera``,
:class:`UrdfArm` reads the arm's URDF (numpy forward kinematics) and :func:`camera_pose` gives ``base_from_camera`` at any joints. Frames: the camera optical frame is x right,
y down, z forward; ``base`` is the robot's base (FANUC world) frame. Inside,
everything is in metres; files state their units. For a camera on the arm, :class:`UrdfArm` gives the arm's
forward kinematics from its URDF (numpy only) and :func:`camera_pose` the camera's pose at any joints.
"""

from .errors import CalibrationError, DegenerateGeometryError, InputError, PlaneDetectionError
from .geometry import (
    apply_transform,
    fit_plane,
    intersect_planes,
    invert_transform,
    matmul_rows,
    matrix_from_quat_xyzw,
    matrix_from_rotvec,
    matrix_from_rpy,
    quat_xyzw_from_matrix,
    rigid_transform_kabsch,
    rotation_angle_rad,
    rotvec_from_matrix,
    rpy_from_matrix,
    transform_from_rt,
)
from .target import ARRANGEMENTS as TARGET_ARRANGEMENTS
from .target import Cube, Target, arrangement_cubes, default_target_path, design_checks, design_from_cubes, design_summary, design_target
from .target import faces_visible, load_target
from .target import symmetries as target_symmetries
from .cameras import CAMERA_MODELS, CameraModel, CapturePrior, NoiseCheck, camera_model, camera_model_doubt, cloud_noise_check
from .io import CloudData, atomic_write, detect_cloud_units, read_cloud, read_points, write_cloud, write_json, write_points, write_text
from .io import MATRIX_KINDS, MatrixFile, MatrixKind, check_matrix_kind, load_matrix, read_matrix, write_matrix
from .io import (MANIFEST_NAME, append_output, check_output_file, check_output_folder, file_owner, manifest_entries, output_folder, output_scope,
                 recording_into, replace_output)
from .detect import DETECTORS, DetectedPlane, FaceLabelling, PlaneDetectionOptions, detect_planes, label_planes
from .solve import (
    DEFAULT_ESTIMATOR,
    ESTIMATORS,
    Calibration,
    Exclusion,
    FacePlane,
    LocatedVertices,
    PriorDecision,
    SolveOptions,
    VerdictThresholds,
    calibrate,
    calibrate_located,
    capture_prior_for,
    check_touched,
    locate_vertices,
    report_dict,
    same_frame_reason,
    verdict_of,
)
from .solve import VertexAssignment, assign_vertices, parse_vertex_ids
from .solve import Uncertainty, estimate_uncertainty
from .solve import ScaleCheck, calibration_verdict, checked_scale, scale_from_target
from .solve import (TargetPoseFit, compose_base_from_camera_covariance, crlb_camera_from_target, crlb_touch, face_fisher, fit_target_pose,
                    point_covariance, transform_from_twist, twist_from_transform)
from .arm import JOINT_CONVENTIONS, UrdfArm, camera_pose, default_joint_convention, joints_in_convention, urdf_joints_rad
from .arm import (DEFAULT_STACKED_FIT, STACKED_FITS, resolved_stacked_fit, CaptureResult, MountCalibration, calibrate_mounted, fit_with_capture_errors, mount_from_single, mount_report_dict,
                  read_mount_matrix, write_mount_matrix)
from .arm import JointReading, MountTolerance, NominalMount, NominalMountCheck, check_nominal_mount, mount_file_doubt, nominal_mount_from_urdf, read_nominal_mount
from .arm import CapturesTable, read_captures_csv, write_captures_csv
from .arm import ARM_ACCURACY_CLASSES_M, ARM_ACCURACY_SOURCE, ARM_KINEMATICS, CALIBRATED_OVER_UNCALIBRATED, arm_accuracy_m
from .arm import DRIFT_VERDICTS, DriftCheck, check_drift
from .io import LoadedCloud, TouchedPoints, load_cloud, load_touched
from .pipeline import FileCalibration, calibrate_files
from .pipeline import MountedFileCalibration, calibrate_mounted_files
from .exports import read_easy_handeye_yaml, read_transform_json, urdf_origin_snippet, write_easy_handeye_yaml, write_transform_json, write_urdf_snippet
from .exports import (
    mount_easy_handeye_yaml,
    mount_transform_json_dict,
    mount_urdf_joint_snippet,
    replace_urdf_joint,
    write_mount_easy_handeye_yaml,
    write_mount_transform_json,
    write_mount_urdf_snippet,
)

__all__ = [
    "ScaleCheck", "calibration_verdict", "checked_scale", "scale_from_target",
    "ARM_ACCURACY_CLASSES_M", "ARM_ACCURACY_SOURCE", "ARM_KINEMATICS", "CALIBRATED_OVER_UNCALIBRATED", "arm_accuracy_m",
    "DEFAULT_ESTIMATOR", "ESTIMATORS", "Calibration", "Exclusion", "FacePlane", "LocatedVertices", "SolveOptions", "VerdictThresholds", "calibrate", "calibrate_located", "check_touched",
    "locate_vertices", "report_dict", "same_frame_reason", "verdict_of", "VertexAssignment", "assign_vertices", "parse_vertex_ids", "CapturePrior", "Uncertainty", "estimate_uncertainty", "TargetPoseFit", "compose_base_from_camera_covariance", "crlb_camera_from_target", "crlb_touch", "face_fisher",
    "fit_target_pose", "point_covariance", "transform_from_twist", "twist_from_transform",
    "CAMERA_MODELS", "CameraModel", "NoiseCheck", "camera_model", "camera_model_doubt", "cloud_noise_check", "PriorDecision", "capture_prior_for",
    "CalibrationError", "DegenerateGeometryError", "InputError", "PlaneDetectionError",
    "apply_transform", "fit_plane", "matmul_rows", "intersect_planes", "invert_transform", "rigid_transform_kabsch",
    "rotation_angle_rad", "transform_from_rt",
    "DRIFT_VERDICTS", "DriftCheck", "check_drift", "STACKED_FITS", "DEFAULT_STACKED_FIT", "resolved_stacked_fit", "CaptureResult", "MountCalibration", "calibrate_mounted", "fit_with_capture_errors", "mount_from_single", "mount_report_dict", "read_mount_matrix", "write_mount_matrix",
    "CapturesTable", "MountedFileCalibration", "calibrate_mounted_files", "read_captures_csv", "write_captures_csv",
    "JointReading", "MountTolerance", "NominalMount", "NominalMountCheck", "check_nominal_mount", "mount_file_doubt", "nominal_mount_from_urdf", "read_nominal_mount",
    "calibrate_files", "load_cloud", "load_touched", "FileCalibration", "LoadedCloud", "TouchedPoints", "CloudData", "detect_cloud_units",
    "read_cloud", "read_matrix", "read_points", "write_cloud", "write_json", "write_matrix", "write_points", "atomic_write", "write_text",
    "MATRIX_KINDS", "MatrixFile", "MatrixKind", "check_matrix_kind", "load_matrix",
    "MANIFEST_NAME", "append_output", "check_output_file", "check_output_folder", "file_owner", "manifest_entries", "output_folder", "output_scope",
    "recording_into", "replace_output",
    "JOINT_CONVENTIONS", "UrdfArm", "camera_pose", "default_joint_convention", "joints_in_convention", "urdf_joints_rad",
    "FaceLabelling", "label_planes",
    "DETECTORS", "DetectedPlane", "PlaneDetectionOptions", "detect_planes",
    "Cube", "Target", "default_target_path", "load_target",
    "TARGET_ARRANGEMENTS", "arrangement_cubes", "design_checks", "design_from_cubes", "design_summary", "design_target", "faces_visible", "target_symmetries",
    "read_easy_handeye_yaml", "read_transform_json", "urdf_origin_snippet", "write_easy_handeye_yaml", "write_transform_json", "write_urdf_snippet",
    "mount_easy_handeye_yaml", "mount_transform_json_dict", "mount_urdf_joint_snippet", "replace_urdf_joint",
    "write_mount_easy_handeye_yaml", "write_mount_transform_json", "write_mount_urdf_snippet",
    "matrix_from_quat_xyzw", "matrix_from_rotvec", "matrix_from_rpy", "quat_xyzw_from_matrix", "rotvec_from_matrix", "rpy_from_matrix",
    "o3d",
]


def __getattr__(name: str):
    """``calib.o3d``: the Open3D module, imported on first use (after loading ``libusb`` where the wheel needs it).

    Imported lazily, so that ``import calib`` does not load Open3D; ``from calib import o3d`` loads it.
    Its verbosity is set to errors only.
    """
    if name == "o3d":
        from .o3d_loader import o3d

        return o3d
    raise AttributeError(f"module 'calib' has no attribute {name!r}")
