"""Step 1 of the method: the target's faces in the cloud (RANSAC, the Hough transform, planar patches) and their labels.

Camera optical frame (x right, y down, z forward), metres.
"""

from ._neighbours import voxel_downsample, estimate_noise_sigma
from ._planes import (
    DETECTORS, DETECTOR_NAMES, RANSAC_BACKENDS, DetectedPlane, PlaneDetectionOptions, detect_planes, ransac_plane, refit_planes,
    find_background, planes_of_cluster,
)
from ._hough import MAX_CELLS, BallAccumulator, HoughOptions, hough_planes, ball_from_camera_rotation
from ._labelling import FaceLabelling, label_planes, pose_from_faces

__all__ = [
    "voxel_downsample", "estimate_noise_sigma", "DETECTORS", "DETECTOR_NAMES", "RANSAC_BACKENDS", "DetectedPlane", "PlaneDetectionOptions", "detect_planes",
    "ransac_plane", "refit_planes", "find_background", "planes_of_cluster", "MAX_CELLS", "BallAccumulator", "HoughOptions", "hough_planes",
    "ball_from_camera_rotation", "FaceLabelling", "label_planes", "pose_from_faces",
]
