"""A noise-free synthetic capture of the target, shared by the calibrator's tests (no twin needed)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

import calib
from calib import apply_transform, invert_transform, transform_from_rt

SYNTHETIC_POINTS_PER_FACE = 1500
SEED = 20240611


def synthetic_capture(target: calib.Target, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A noise-free capture of the target and its touched vertices.

    The camera looks at the tower along -(1, 1, 1), so it sees every +x, +y, +z face
    and no face hides another. Returns ``(touched_base (15,3) m, cloud_camera (N,3) m,
    base_from_camera (4,4))``; the camera optical frame is x right, y down, z forward.
    """
    patches = []
    for cube in target.cubes:
        lo = np.asarray(cube.min_corner_m)
        for axis in range(3):  # the +axis face of this cube
            others = [a for a in range(3) if a != axis]
            points = np.empty((SYNTHETIC_POINTS_PER_FACE, 3))
            points[:, others] = lo[others] + rng.uniform(0.0, cube.edge_m, size=(SYNTHETIC_POINTS_PER_FACE, 2))
            points[:, axis] = lo[axis] + cube.edge_m
            covered = np.zeros(len(points), bool)  # where the next cube sits on this one
            for other in target.cubes:
                if other is not cube:
                    olo = np.asarray(other.min_corner_m)
                    covered |= np.all((points >= olo - 1e-9) & (points <= olo + other.edge_m + 1e-9), axis=1)
            patches.append(points[~covered])
    points_target = np.concatenate(patches)
    target_from_camera = synthetic_target_from_camera(target)
    base_from_target = transform_from_rt(Rotation.from_euler("z", 30.0, degrees=True).as_matrix(), [0.55, -0.10, 0.20])
    touched_base = apply_transform(base_from_target, target.vertices_target)
    cloud_camera = apply_transform(invert_transform(target_from_camera), points_target)
    return touched_base, cloud_camera, base_from_target @ target_from_camera


def synthetic_target_from_camera(target: calib.Target) -> np.ndarray:
    """The synthetic capture's camera pose: 0.6 m from the piece's centre along (1, 1, 1), looking back at it."""
    view_target = np.ones(3) / np.sqrt(3.0)  # from the target toward the camera
    lo, hi = target.bounds_m()
    z_target = -view_target  # optical axis toward the target
    x_target = np.cross(z_target, [0.0, 0.0, 1.0])
    x_target /= np.linalg.norm(x_target)
    y_target = np.cross(z_target, x_target)
    return transform_from_rt(np.column_stack([x_target, y_target, z_target]), (lo + hi) / 2 + 0.6 * view_target)
