"""Rotations and rigid transforms: conversions, the one inverse, Kabsch, planes and their intersections.

Transforms are 4x4 ``target_from_source`` matrices (translation in the caller's length unit, metres in cubecal);
conversions are named ``<target>_from_<source>``. The one inverse (:func:`invert_transform`, one transform or a stack) and the one rigid-transform check
(:func:`check_rigid`) live here. Imports nothing of calib but its errors.
"""

from ._rotations import quat_xyzw_from_matrix, matrix_from_quat_xyzw, rpy_from_matrix, matrix_from_rpy, rotvec_from_matrix, matrix_from_rotvec
from ._transforms import (
    rigid_transform_kabsch, intersect_planes, fit_plane, invert_transform, apply_transform, transform_from_rt, rotation_angle_rad,
    matmul_rows, check_rigid, RIGID_ROTATION_ATOL, RIGID_LAST_ROW_ATOL, skew, skew_rows,
)

__all__ = [
    "quat_xyzw_from_matrix", "matrix_from_quat_xyzw", "rpy_from_matrix", "matrix_from_rpy", "rotvec_from_matrix", "matrix_from_rotvec", "rigid_transform_kabsch", "intersect_planes",
    "fit_plane", "invert_transform", "apply_transform", "transform_from_rt", "rotation_angle_rad", "matmul_rows", "check_rigid", "RIGID_ROTATION_ATOL",
    "RIGID_LAST_ROW_ATOL", "skew", "skew_rows",
]
