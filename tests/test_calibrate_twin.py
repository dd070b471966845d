"""The calibrator on twin captures: invariance to the frames' placement, and its predicted uncertainty against the twin's scatter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from sim.twin.run import TwinConfig, run_twin

from _twin_cache import COVERAGE_SWEEP_GROUP, coverage_sweep_rows

# Recalibrating a transformed copy of the same capture: only RANSAC's sampling and the voxel grid differ.
ATOL_SAME_CAPTURE_M = 0.02e-3
ATOL_SAME_CAPTURE_DEG = 2e-3
# The predicted sigma must lie within this factor of the scatter the twin shows (issue 5).
SIGMA_FACTOR = 1.5


def _mapping_difference_m(a: np.ndarray, b: np.ndarray, points_camera: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(calib.apply_transform(a, points_camera) - calib.apply_transform(b, points_camera), axis=1)))


@pytest.fixture(scope="module")
def zivid_run():
    """One default Zivid trial, every error source on."""
    return run_twin(TwinConfig(camera="zivid-one-plus-m", seed=100))


@pytest.mark.parametrize("draw", range(3))
def test_random_rigid_transforms_of_a_twin_capture_are_recovered(zivid_run, draw: int) -> None:
    """Move the base frame anywhere and turn the camera about its centre: the result follows exactly."""
    target = calib.load_target()
    cal0 = zivid_run.calibration
    touched, cloud = zivid_run.touch.touched_base, zivid_run.capture.cloud_camera
    rng = np.random.default_rng(500 + draw)
    new_base_from_base = calib.transform_from_rt(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-1.0, 1.0, 3))
    turned_from_camera = calib.transform_from_rt(Rotation.from_rotvec(rng.uniform(-1, 1, 3) * np.radians(12.0)).as_matrix(), np.zeros(3))
    cal = calib.calibrate(calib.apply_transform(new_base_from_base, touched), calib.apply_transform(turned_from_camera, cloud), target=target,
                          rng=np.random.default_rng(100), options=calib.SolveOptions(capture_prior=cal0.uncertainty.prior))
    expected = new_base_from_base @ cal0.base_from_camera @ calib.invert_transform(turned_from_camera)
    angle = np.degrees(calib.rotation_angle_rad(expected[:3, :3].T @ cal.base_from_camera[:3, :3]))
    near_target = calib.apply_transform(turned_from_camera, cal0.vertices_camera)
    assert angle < ATOL_SAME_CAPTURE_DEG
    assert _mapping_difference_m(cal.base_from_camera, expected, near_target) < ATOL_SAME_CAPTURE_M
    # And against the ground truth, through the same frames: within the predicted 95 % bound.
    truth = new_base_from_base @ zivid_run.base_from_camera_true @ calib.invert_transform(turned_from_camera)
    work = calib.apply_transform(turned_from_camera, [[0.0, 0.0, cal0.uncertainty.working_distance_m]])
    assert _mapping_difference_m(cal.base_from_camera, truth, work) < cal0.uncertainty.working_point_bound95_m


@pytest.mark.slow  # 8 twin runs
@pytest.mark.slow
@pytest.mark.xdist_group(COVERAGE_SWEEP_GROUP)
def test_predicted_uncertainty_matches_the_twins_scatter() -> None:
    """Issue 5: the predicted sigma at the working distance is within a factor 1.5 of the scatter of repeated trials.

    The trials are the coverage check's (``tests/test_sweep.py``: 48 default Zivid trials, one seed each, made once a
    run): every error source is on (touch, robot, sensor noise and the camera's per-capture errors); the calibrator
    knows the camera's datasheet-level sigmas (``CameraProfile.capture_prior``), never a capture's draw. Each row holds
    the true error at the working point (the distance between the estimated and the true camera's mapping of the point
    on the optical axis at the working distance) and the predicted sigma there.
    """
    rows = [r for r in coverage_sweep_rows() if r["status"] == "ok"]
    assert len(rows) >= 40, len(rows)
    observed = float(np.sqrt(np.mean(np.square([r["error_at_working_point_mm"] for r in rows]))))
    predicted = float(np.mean([r["predicted_sigma_mm"] for r in rows]))
    ratio = predicted / observed
    print(f"predicted {predicted:.4f} mm, observed {observed:.4f} mm over {len(rows)} trials, ratio {ratio:.3f}")
    assert 1 / SIGMA_FACTOR < ratio < SIGMA_FACTOR


def test_residuals_alone_underestimate_when_the_camera_errs_per_capture(zivid_run) -> None:
    """Without the camera's prior, the residuals cannot see the per-capture errors: the report says so by its numbers."""
    u = zivid_run.calibration.uncertainty.as_dict()
    assert u["predicted_error_from_residuals_alone_mm"] < 0.5 * u["predicted_error_at_working_distance_mm"]
