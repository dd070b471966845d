"""The efficiency study's complete bound (issue 29, point 6): its fusion-drift term, the rigid move between a scan fused
along its tracked poses and at its true poses, recovers a known move of a cloud to 5 um at the working point."""

from __future__ import annotations

import numpy as np

import calib
from sim.studies.efficiency import DRIFT_RADIUS_M, _fusion_drift


def _target_cloud(rng: np.random.Generator) -> np.ndarray:
    """Points on a box's three visible faces and on the table around it, camera frame, metres (about 0.9 m away)."""
    pts = []
    u = rng.uniform(-0.05, 0.05, size=(3, 4000, 2))
    pts.append(np.column_stack([u[0, :, 0], u[0, :, 1], np.full(4000, 0.85)]))  # the face towards the camera
    pts.append(np.column_stack([np.full(4000, 0.05), u[1, :, 0], 0.90 + u[1, :, 1]]))  # a side
    pts.append(np.column_stack([u[2, :, 0], np.full(4000, 0.05), 0.90 + u[2, :, 1]]))  # the top, seen from below in this frame
    table = rng.uniform(-0.2, 0.2, size=(20000, 2))
    pts.append(np.column_stack([table[:, 0], np.full(20000, 0.12), 0.9 + table[:, 1]]))
    return np.vstack(pts)


def test_the_drift_term_recovers_a_known_rigid_move() -> None:
    rng = np.random.default_rng(3)
    oracle = _target_cloud(rng)
    true = np.eye(4)
    true[:3, :3] = calib.matrix_from_rotvec(np.radians([0.03, -0.02, 0.04]))
    true[:3, 3] = [0.4e-3, -0.3e-3, 0.5e-3]
    tracked = calib.apply_transform(calib.invert_transform(true), oracle) + rng.normal(scale=20e-6, size=oracle.shape)
    found = _fusion_drift(tracked, oracle, np.array([0.0, 0.0, 0.9]))
    work = np.array([0.0, 0.0, 0.9])
    assert np.linalg.norm(calib.apply_transform(found, work[None])[0] - calib.apply_transform(true, work[None])[0]) < 5e-6
    assert DRIFT_RADIUS_M > 0.2  # the table near the target takes part
