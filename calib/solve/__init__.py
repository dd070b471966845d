"""Steps 2 to 4 of the method: the vertices from the faces, the correspondence, Kabsch or the model fit, and the uncertainty.

``base_from_camera`` maps the camera optical frame (x right, y down, z forward) to the robot's base frame; metres inside.
"""

from ._locate import ESTIMATORS, DEFAULT_ESTIMATOR, MAX_CLUSTERS_TRIED, MIN_ON_PATCH_FRACTION, FacePlane, LocatedVertices, locate_vertices
from ._calibrate import (
    Calibration, Exclusion, PriorDecision, SolveOptions, VerdictThresholds, calibrate, calibrate_located, capture_prior_for, check_touched,
    CHI3_MEDIAN, next_bad_touch, noise_ratio_limit, stated_trueness,
)
from ._scale import SCALE_SIGNIFICANCE, ScaleCheck, checked_scale, rescaled, scale_from_target
from ._report import calibration_verdict, verdict_of, SAME_FRAME_TRANSLATION_M, SAME_FRAME_ROTATION_RAD, same_frame_reason, mm_or_none, report_dict
from ._report import matrix_mm, residual_verdict, residual_entries, exclusion_entry, uncertainty_verdict
from ._correspondence import VertexAssignment, assign_vertices, check_touched_geometry, parse_vertex_ids, ASSIGN_TOL_M
from ._model_fit import (
    TargetPoseFit, fit_target_pose, face_fisher, crlb_camera_from_target, crlb_touch, compose_base_from_camera_covariance,
    point_covariance, transform_from_twist, twist_from_transform,
)
from ._uncertainty import Uncertainty, estimate_uncertainty, norm_quantile_m

__all__ = [
    "ESTIMATORS", "DEFAULT_ESTIMATOR", "MAX_CLUSTERS_TRIED", "MIN_ON_PATCH_FRACTION", "FacePlane", "LocatedVertices", "locate_vertices", "Calibration", "Exclusion",
    "PriorDecision", "SolveOptions", "VerdictThresholds", "calibrate", "calibrate_located", "capture_prior_for", "check_touched", "CHI3_MEDIAN", "next_bad_touch",
    "stated_trueness", "noise_ratio_limit", "SCALE_SIGNIFICANCE", "ScaleCheck", "checked_scale", "rescaled", "scale_from_target",
    "calibration_verdict", "verdict_of", "SAME_FRAME_TRANSLATION_M", "SAME_FRAME_ROTATION_RAD", "same_frame_reason", "mm_or_none", "report_dict", "matrix_mm", "residual_verdict", "uncertainty_verdict", "residual_entries",
    "exclusion_entry", "VertexAssignment", "assign_vertices",
    "check_touched_geometry", "parse_vertex_ids", "ASSIGN_TOL_M", "TargetPoseFit", "fit_target_pose", "face_fisher", "crlb_camera_from_target", "crlb_touch",
    "compose_base_from_camera_covariance", "point_covariance", "transform_from_twist", "twist_from_transform", "Uncertainty", "estimate_uncertainty", "norm_quantile_m",
]
