"""cubecal's calibrator: eye-to-hand calibration from touched vertices and one point cloud.

It depends only on numpy and Open3D (never on the twin), so that it runs
unchanged on a real capture. Frames: the camera optical frame is x right,
y down, z forward; ``base`` is the robot's base (FANUC world) frame. Inside,
everything is in metres; files state their units.
"""

from ._calibrate import Calibration, FacePlane, calibrate, calibrate_located, locate_vertices, report_dict
from ._errors import CalibrationError, DegenerateGeometryError, InputError, PlaneDetectionError
from ._geometry import (
    apply_transform,
    fit_plane,
    intersect_planes,
    invert_transform,
    rigid_transform_kabsch,
    rotation_angle_rad,
    transform_from_rt,
)
from ._io import read_cloud, read_matrix, read_points, write_cloud, write_json, write_matrix, write_points
from ._labelling import FaceLabelling, label_planes
from ._planes import DetectedPlane, PlaneDetectionOptions, detect_planes
from ._target import Cube, Target, default_target_path, load_target

__all__ = [
    "Calibration", "FacePlane", "calibrate", "calibrate_located", "locate_vertices", "report_dict",
    "CalibrationError", "DegenerateGeometryError", "InputError", "PlaneDetectionError",
    "apply_transform", "fit_plane", "intersect_planes", "invert_transform", "rigid_transform_kabsch",
    "rotation_angle_rad", "transform_from_rt",
    "read_cloud", "read_matrix", "read_points", "write_cloud", "write_json", "write_matrix", "write_points",
    "FaceLabelling", "label_planes",
    "DetectedPlane", "PlaneDetectionOptions", "detect_planes",
    "Cube", "Target", "default_target_path", "load_target",
]
