"""calib.check_drift (issue 31's core): a forearm calibration checked against a new capture, on synthetic vertices.

The expectations are the bumps the data were made with: none, a 5 mm shift of the camera on its bracket, a target
lifted off its table; and, without noise, the bump recovered exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import apply_transform, invert_transform, transform_from_rt

from test_mounted import TARGET, cell, located_of


def _table_in_camera(camera_from_base: np.ndarray, base_from_target: np.ndarray, lift_m: float = 0.0) -> dict:
    """The table the target stands on, as the detection reports it (a plane in the camera frame), lowered by ``lift_m``."""
    lo, _ = TARGET.bounds_m()
    normal_b = base_from_target[:3, :3] @ np.array([0.0, 0.0, 1.0])
    point_b = apply_transform(base_from_target, np.array([[0.0, 0.0, lo[2]]]))[0] - lift_m * normal_b
    normal_c = camera_from_base[:3, :3] @ normal_b
    point_c = apply_transform(camera_from_base, point_b[None])[0]
    if normal_c @ point_c > 0:  # oriented toward the camera
        normal_c = -normal_c
    return {"normal": normal_c.tolist(), "offset_m": float(normal_c @ point_c), "inliers": 1000}  # as calib.detect_planes reports it


def _calibrated(seed: int, *, camera_sigma_m: float, touch_sigma_m: float):
    rng = np.random.default_rng(seed)
    touched, located, poses, truth = cell(rng, 3, camera_sigma_m=camera_sigma_m, touch_sigma_m=touch_sigma_m)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    base_from_target = calib.rigid_transform_kabsch(TARGET.vertices_target, apply_transform(poses[0] @ truth, located[0].vertices_camera))
    return rng, touched, mc, poses, truth, base_from_target


def _new_capture(rng, truth_now: np.ndarray, base_from_mount: np.ndarray, corners_base: np.ndarray, sigma_m: float, base_from_target, lift_m=0.0):
    camera_from_base = invert_transform(base_from_mount @ truth_now)
    v = apply_transform(camera_from_base, corners_base) + rng.normal(size=corners_base.shape) * sigma_m
    loc = located_of(v)
    table = _table_in_camera(camera_from_base, base_from_target, lift_m)
    return calib.LocatedVertices(**{**loc.__dict__, "detection_info": {"table": table}})


def _check(touched, loc, pose, mc, **kw):
    return calib.check_drift(touched, np.arange(1, 16), loc, pose, mc.mount_from_camera, target=TARGET, calibration_uncertainty=mc.uncertainty,
                             base_from_camera_calibrated=mc.base_from_camera, **kw)


def test_noise_free_recovers_the_bump_exactly() -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(1, camera_sigma_m=0.0, touch_sigma_m=0.0)
    bump = transform_from_rt(Rotation.from_rotvec([0.002, -0.001, 0.003]).as_matrix(), [0.004, -0.002, 0.001])
    exact = apply_transform(b_t, TARGET.vertices_target)
    loc = _new_capture(rng, truth @ bump, poses[1], exact, 0.0, b_t)
    check = _check(touched, loc, poses[1], mc)
    np.testing.assert_allclose(check.move, bump, atol=1e-9)
    np.testing.assert_allclose(check.translation_mount_m, truth[:3, :3] @ bump[:3, 3], atol=1e-9)
    assert check.verdict == "moved" and check.target_moved_m < 1e-9


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_a_camera_that_did_not_move_holds(seed: int) -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(seed, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
    loc = _new_capture(rng, truth, poses[2], apply_transform(b_t, TARGET.vertices_target), 1e-4, b_t)
    check = _check(touched, loc, poses[2], mc, robot_accuracy_sigma_m=5e-5)
    assert check.verdict == "holds", check.reasons
    assert check.working_point_shift_m <= check.bound_working_point_m and 0 < check.bound_working_point_m < 3e-3
    assert "within the bounds" in check.reasons[0] and "95 % together" in check.reasons[0]


def test_a_5_mm_bump_is_seen_with_its_direction() -> None:
    """At a tenth of a millimetre of noise per vertex the shift's direction is good to a few degrees (its bound, about
    2 mm at 5 mm, would allow 25); here the noise is 30 and 20 um, and the direction must be within 8 degrees."""
    rng, touched, mc, poses, truth, b_t = _calibrated(6, camera_sigma_m=3e-5, touch_sigma_m=2e-5)
    direction = np.array([0.6, -0.8, 0.0])
    bump = transform_from_rt(np.eye(3), 5e-3 * direction)  # 5 mm on the bracket, in the camera's frame
    loc = _new_capture(rng, truth @ bump, poses[1], apply_transform(b_t, TARGET.vertices_target), 3e-5, b_t)
    check = _check(touched, loc, poses[1], mc)
    assert check.verdict == "moved", check.reasons
    seen = check.working_point_shift_mount_m  # the move where the target is (the camera origin's carries the rotation's noise by its lever)
    expected = truth[:3, :3] @ bump[:3, 3]
    assert abs(np.linalg.norm(seen) - 5e-3) < 0.5e-3
    assert seen @ expected / (np.linalg.norm(seen) * np.linalg.norm(expected)) > np.cos(np.radians(8.0))
    assert "the camera moved by" in check.reasons[0]


def test_a_target_lifted_off_its_table_is_refused() -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(7, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
    loc = _new_capture(rng, truth, poses[1], apply_transform(b_t, TARGET.vertices_target), 1e-4, b_t, lift_m=0.02)
    with pytest.raises(calib.CalibrationError, match="the target looks moved"):
        _check(touched, loc, poses[1], mc)


def test_too_few_vertices_cannot_tell() -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(8, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
    loc = _new_capture(rng, truth, poses[1], apply_transform(b_t, TARGET.vertices_target), 1e-4, b_t)
    v = loc.vertices_camera.copy()
    v[5:] = np.nan
    few = calib.LocatedVertices(**{**loc.__dict__, "vertices_camera": v})
    check = _check(touched, few, poses[1], mc)
    assert check.verdict == "cannot tell" and "only 5 touched vertices" in check.reasons[0] and check.uncertainty is None


def test_a_poor_capture_cannot_tell_when_the_bound_is_useless() -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(9, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
    loc = _new_capture(rng, truth, poses[1], apply_transform(b_t, TARGET.vertices_target), 15e-3, b_t)  # 15 mm noise per vertex
    check = _check(touched, loc, poses[1], mc)
    assert check.verdict == "cannot tell" and "too poor to tell" in check.reasons[0]


def test_bad_input_is_refused() -> None:
    rng, touched, mc, poses, truth, b_t = _calibrated(10, camera_sigma_m=0.0, touch_sigma_m=0.0)
    loc = _new_capture(rng, truth, poses[1], apply_transform(b_t, TARGET.vertices_target), 0.0, b_t)
    with pytest.raises(calib.InputError, match="touched_base must be"):
        calib.check_drift(touched[:, :2], np.arange(1, 16), loc, poses[1], mc.mount_from_camera, target=TARGET, calibration_uncertainty=None)
    with pytest.raises(calib.InputError, match="base_from_mount"):
        calib.check_drift(touched, np.arange(1, 16), loc, np.eye(3), mc.mount_from_camera, target=TARGET, calibration_uncertainty=None)


def test_false_alarms_stay_below_the_level() -> None:
    """60 unbumped cells: at a 5 % level, more than 8 false alarms would happen by chance with probability 0.3 %
    (binomial); the bound includes the calibration's own uncertainty, so the rate is expected below 5 %."""
    alarms = 0
    for seed in range(100, 160):
        rng, touched, mc, poses, truth, b_t = _calibrated(seed, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
        loc = _new_capture(rng, truth, poses[2], apply_transform(b_t, TARGET.vertices_target), 1e-4, b_t)
        alarms += _check(touched, loc, poses[2], mc, robot_accuracy_sigma_m=5e-5).verdict == "moved"
    assert alarms <= 8, alarms
