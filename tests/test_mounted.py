"""calib.calibrate_mounted: one mount_from_camera from K captures at known joints, on synthetic vertices (no twin).

The expectations are independent of the fit: the transform the data were made with, a bad capture or touch planted
by hand, and the spread computed from the captures' own estimates by brute force.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import apply_transform, invert_transform, transform_from_rt

ATOL_M = 1e-9
#: The slipped-touch cell's noise (5e-5 m per axis on touches and camera vertices): the fit's error at the touches' centroid
#: has sd 5e-5 * sqrt(3 / 14 + 3 / 42) = 2.7e-5 m; 1e-4 m is 3.7 of them (and the slip kept would add 1e-4 m on its own).
SLIPPED_TOUCH_TOL_M = 1e-4
TARGET = calib.load_target()


def rigid(rng: np.random.Generator, *, angle_deg: float = 30.0, shift_m: float = 0.3) -> np.ndarray:
    rot = Rotation.from_rotvec(rng.normal(size=3) / np.sqrt(3) * np.radians(angle_deg)).as_matrix()
    return transform_from_rt(rot, rng.normal(size=3) * shift_m)


def located_of(vertices_camera: np.ndarray) -> calib.LocatedVertices:
    """What calib.locate_vertices returns, for vertices already known (camera optical frame, metres)."""
    n = len(vertices_camera)
    return calib.LocatedVertices(vertices_camera=np.asarray(vertices_camera, float), estimator="intersect", conditions=np.ones(n), derived=((),) * n,
                                 faces=(), planes=(), labelling=None, detection_info={})


def cell(rng: np.random.Generator, k: int, *, camera_sigma_m: float = 0.0, touch_sigma_m: float = 0.0):
    """K captures: touched_base (15, 3), located (K), base_from_mount (K, 4, 4) and the true mount_from_camera."""
    base_from_target = transform_from_rt(Rotation.from_euler("z", 20, degrees=True).as_matrix(), np.array([0.6, 0.1, -0.3]))
    corners_base = apply_transform(base_from_target, TARGET.vertices_target)
    mount_from_camera = rigid(rng, angle_deg=90, shift_m=0.1)
    base_from_mount = np.array([rigid(rng, angle_deg=15, shift_m=0.05) @ transform_from_rt(np.eye(3), [0.3, 0.0, 0.5]) for _ in range(k)])
    located = []
    for b in base_from_mount:
        camera_from_base = invert_transform(b @ mount_from_camera)
        v = apply_transform(camera_from_base, corners_base) + rng.normal(size=corners_base.shape) * camera_sigma_m
        located.append(located_of(v))
    touched = corners_base + rng.normal(size=corners_base.shape) * touch_sigma_m
    return touched, located, base_from_mount, mount_from_camera


def test_noise_free_recovers_the_mount_exactly() -> None:
    rng = np.random.default_rng(1)
    touched, located, poses, truth = cell(rng, 4)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    np.testing.assert_allclose(mc.mount_from_camera, truth, atol=ATOL_M)
    np.testing.assert_allclose(mc.base_from_camera, poses[0] @ truth, atol=ATOL_M)
    assert mc.n_used == 4 and all(c.used for c in mc.captures)
    assert mc.rms_m < ATOL_M


def test_single_capture_is_the_calibration_moved_to_the_mount() -> None:
    rng = np.random.default_rng(2)
    touched, located, poses, truth = cell(rng, 1, camera_sigma_m=1e-4, touch_sigma_m=5e-5)
    single = calib.calibrate_located(touched, located[0], target=TARGET)
    mount = calib.mount_from_single(single.base_from_camera, poses[0])
    np.testing.assert_allclose(poses[0] @ mount, single.base_from_camera, atol=1e-12)
    stacked = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    np.testing.assert_allclose(stacked.mount_from_camera, mount, atol=1e-12)


def test_spread_and_deviation_by_brute_force() -> None:
    rng = np.random.default_rng(3)
    touched, located, poses, _ = cell(rng, 5, camera_sigma_m=2e-4)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    own = [invert_transform(p) @ calib.rigid_transform_kabsch(loc.vertices_camera, touched) for p, loc in zip(poses, located)]
    work = np.array([[0.0, 0.0, mc.working_distance_m]])
    points = np.array([apply_transform(m, work)[0] for m in own])
    sd = np.sqrt(np.sum((points - points.mean(axis=0)) ** 2) / (len(points) - 1))
    assert mc.spread["working_point_sd_m"] == pytest.approx(sd, rel=1e-9)
    assert mc.spread["working_point_se_m"] == pytest.approx(sd / np.sqrt(5), rel=1e-9)
    for c, m in zip(mc.captures, own):
        np.testing.assert_allclose(c.mount_from_camera_own, m, atol=1e-12)
        assert c.deviation_working_point_m == pytest.approx(np.linalg.norm(apply_transform(m, work)[0] - apply_transform(mc.mount_from_camera, work)[0]), rel=1e-9)


def test_averaging_captures_beats_one_capture() -> None:
    """With independent per-capture camera noise, 8 captures land closer to the truth than the first alone (on average over seeds)."""
    one, eight = [], []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        touched, located, poses, truth = cell(rng, 8, camera_sigma_m=3e-4)
        for out, k in ((one, 1), (eight, 8)):
            mc = calib.calibrate_mounted(touched, located[:k], poses[:k], target=TARGET)
            out.append(np.linalg.norm(mc.mount_from_camera[:3, 3] - truth[:3, 3]))
    assert np.mean(eight) < 0.6 * np.mean(one)  # 1/sqrt(8) = 0.35 in expectation


def test_a_capture_with_wrong_joints_is_excluded_with_a_reason() -> None:
    rng = np.random.default_rng(4)
    touched, located, poses, truth = cell(rng, 4, camera_sigma_m=5e-5)
    bad = poses.copy()
    bad[2] = bad[2] @ transform_from_rt(Rotation.from_euler("x", 1.0, degrees=True).as_matrix(), [0.004, 0.0, 0.0])  # the joints recorded wrong
    mc = calib.calibrate_mounted(touched, located, bad, target=TARGET, names=["a.ply", "b.ply", "c.ply", "d.ply"])
    assert [c.used for c in mc.captures] == [True, True, False, True]
    assert "disagrees with the other captures" in mc.captures[2].reason
    good = [0, 1, 3]  # the fit is the fit of the other three alone
    alone = calib.calibrate_mounted(touched, [located[k] for k in good], bad[good], target=TARGET)
    np.testing.assert_allclose(mc.mount_from_camera, alone.mount_from_camera, atol=1e-12)
    report = calib.mount_report_dict(mc)
    assert report["captures_used"] == 3 and not report["captures"][2]["used"]


def test_two_captures_that_disagree_are_kept_with_a_warning() -> None:
    """With two, a bad capture cannot be told from a good one: both are kept, and the fit says so."""
    rng = np.random.default_rng(5)
    touched, located, poses, _ = cell(rng, 2, camera_sigma_m=5e-5)
    agree = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    assert agree.warnings == ()
    poses[1] = poses[1] @ transform_from_rt(np.eye(3), [0.01, 0.0, 0.0])
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    assert mc.n_used == 2 and len(mc.warnings) == 1 and "a third capture would tell which" in mc.warnings[0]


def test_captures_that_differ_as_much_as_the_prior_says_are_all_kept() -> None:
    """A camera whose per-capture error is large (the Kinect's) is not a bad capture: the prior's expectation is the yardstick."""
    rng = np.random.default_rng(11)
    touched, located, poses, _ = cell(rng, 8, camera_sigma_m=2e-5)
    for k, loc in enumerate(located):  # each capture's camera frame off by a rigid error of 0.6 mm and 0.05 deg
        shift = calib.transform_from_rt(Rotation.from_rotvec(rng.normal(size=3) * np.radians(0.05)).as_matrix(), rng.normal(size=3) * 6e-4)
        located[k] = dataclasses.replace(loc, vertices_camera=apply_transform(shift, loc.vertices_camera))
    prior = calib.CapturePrior(rotation_sigma_rad=np.radians(0.05), translation_sigma_m=6e-4)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=calib.SolveOptions(capture_prior=prior))
    assert mc.n_used == 8, [c.reason for c in mc.captures]


def test_a_capture_whose_cloud_failed_is_excluded() -> None:
    rng = np.random.default_rng(6)
    touched, located, poses, truth = cell(rng, 3)
    located[1] = calib.PlaneDetectionError("too few planes", found=2, needed=9)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    assert [c.used for c in mc.captures] == [True, False, True]
    assert "too few planes" in mc.captures[1].reason
    np.testing.assert_allclose(mc.mount_from_camera, truth, atol=ATOL_M)


def test_a_programming_error_is_not_a_refused_capture() -> None:
    rng = np.random.default_rng(6)
    touched, located, poses, _ = cell(rng, 2)
    located[1] = KeyError("oops")
    with pytest.raises(TypeError, match="only a CalibrationError"):
        calib.calibrate_mounted(touched, located, poses, target=TARGET)


def test_a_slipped_touch_is_excluded_across_the_captures() -> None:
    rng = np.random.default_rng(7)
    touched, located, poses, truth = cell(rng, 3, camera_sigma_m=5e-5, touch_sigma_m=5e-5)
    clean = touched.copy()
    touched[4] += [0.0, 0.0015, 0.0]
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET)
    assert [e[0] for e in mc.excluded] == [5]
    assert 5 not in mc.touch_rows.tolist()
    # The fit is the one of the other 14 touches: the same as fitted from the data without row 5 at all, and at the truth
    # to what 5e-5 m of noise on 14 touches and 3 x 14 camera vertices allows; the slip, had it stayed, would move
    # the centroid alone by 1.5 mm / 15 = 0.1 mm.
    rows = [r for r in range(15) if r != 4]
    without = calib.calibrate_mounted(clean[rows], located, poses, target=TARGET,
                                      options=calib.SolveOptions(vertex_ids=tuple(r + 1 for r in rows)))
    np.testing.assert_allclose(mc.mount_from_camera, without.mount_from_camera, atol=1e-12)
    centroid_camera = apply_transform(invert_transform(poses[0] @ truth), clean[rows].mean(axis=0)[None])
    moved_m = np.linalg.norm(apply_transform(poses[0] @ mc.mount_from_camera, centroid_camera) - apply_transform(poses[0] @ truth, centroid_camera))
    assert moved_m < SLIPPED_TOUCH_TOL_M, moved_m


def test_the_prior_is_averaged_over_the_captures_used() -> None:
    rng = np.random.default_rng(8)
    touched, located, poses, _ = cell(rng, 4, camera_sigma_m=5e-5)
    prior = calib.CapturePrior(rotation_sigma_rad=np.radians(0.01), translation_sigma_m=2e-4, scale_sigma=1e-4)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=calib.SolveOptions(capture_prior=prior))
    assert mc.uncertainty.prior.translation_sigma_m == pytest.approx(1e-4)
    assert mc.uncertainty.prior.rotation_sigma_rad == pytest.approx(np.radians(0.005))


def test_mismatched_inputs_are_refused() -> None:
    rng = np.random.default_rng(9)
    touched, located, poses, _ = cell(rng, 2)
    with pytest.raises(calib.InputError, match="2 captures but 1 mount poses"):
        calib.calibrate_mounted(touched, located, poses[:1], target=TARGET)
    squashed = poses.copy()
    squashed[0][:3, :3] *= 1.1
    with pytest.raises(calib.InputError, match="is not a rotation"):
        calib.calibrate_mounted(touched, located, squashed, target=TARGET)
    with pytest.raises(calib.InputError, match="no captures"):
        calib.calibrate_mounted(touched, [], np.zeros((0, 4, 4)), target=TARGET)


def test_captures_that_scatter_more_than_the_prior_widen_it_to_their_spread() -> None:
    """Issue 13: the captures' spread measures the per-capture error. Each capture's frame off by 0.6 mm per axis while the
    stated prior says 0.1 mm: the bound widens to the spread (the reason reported), and stays as stated when they agree."""
    rng = np.random.default_rng(12)
    touched, located, poses, _ = cell(rng, 6, camera_sigma_m=1e-5)
    for k, loc in enumerate(located):
        located[k] = dataclasses.replace(loc, vertices_camera=loc.vertices_camera + rng.normal(size=3) * 6e-4)
    stated = calib.CapturePrior(translation_sigma_m=1e-4)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=calib.SolveOptions(capture_prior=stated))
    u = mc.uncertainty
    sd = mc.spread["working_point_sd_m"]
    assert sd > 3 * np.sqrt(3) * 1e-4  # the planted scatter is well beyond the stated prior's
    # Widened so that the per-capture prior predicts the spread: sqrt(3) * sigma_t * inflation = sd at the working point.
    assert u.inflation == pytest.approx(sd / (np.sqrt(3) * 1e-4), rel=1e-6) and any("spread" in r for r in u.inflation_reasons)
    assert u.prior.translation_sigma_m == pytest.approx(sd / np.sqrt(3) / np.sqrt(mc.n_used), rel=1e-6)
    calm = calib.calibrate_mounted(touched, [located_of(apply_transform(invert_transform(b @ mc.mount_from_camera), touched)) for b in poses], poses,
                                   target=TARGET, options=calib.SolveOptions(capture_prior=stated))
    assert calm.uncertainty.inflation == 1.0 and not calm.uncertainty.inflation_reasons


def test_an_arm_worse_than_stated_is_noticed_in_the_captures_spread() -> None:
    """Issue 29: each capture pose's arm error (here 0.6 mm per axis on each capture's frame, as an arm whose kinematics
    err differently at each pose moves it) scatters the captures' own estimates; with the arm stated at 0.1 mm and a
    camera prior of 0.01 mm, the spread says the arm errs by about 0.6 mm per axis: a warning names it, the bound takes
    it (the report's estimate within a factor of its sampling spread), and an arm stated exact leaves the spread to the camera."""
    rng = np.random.default_rng(12)
    touched, located, poses, _ = cell(rng, 6, camera_sigma_m=1e-5)
    for k, loc in enumerate(located):
        located[k] = dataclasses.replace(loc, vertices_camera=loc.vertices_camera + rng.normal(size=3) * 6e-4)
    prior = calib.CapturePrior(translation_sigma_m=1e-5)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=calib.SolveOptions(capture_prior=prior, robot_accuracy_sigma_m=1e-4))
    u = mc.uncertainty
    assert 0.3e-3 < u.robot_accuracy_estimated_m < 1.2e-3 and u.robot_accuracy_sigma_m == u.robot_accuracy_estimated_m
    # sd^2 = prior + the captures' own fits' noise (their residuals' mean variance at the working point) + 3 sigma_arm^2
    own = np.mean([np.trace(c.calibration.uncertainty.terms_m2()["residuals"]) for c in mc.captures if c.used])
    assert u.robot_accuracy_estimated_m == pytest.approx(np.sqrt(mc.spread["working_point_sd_m"] ** 2 - np.trace(prior.covariance_camera_m2(
        np.array([0.0, 0.0, mc.working_distance_m]), u.centroid_camera)) - own) / np.sqrt(3), rel=1e-6)
    assert any("the arm errs by about" in w for w in mc.warnings)
    assert calib.report_dict(mc)["uncertainty"]["robot_accuracy_estimated_mm"] == pytest.approx(u.robot_accuracy_estimated_m * 1e3)
    exact = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=calib.SolveOptions(capture_prior=prior))
    assert exact.uncertainty.robot_accuracy_sigma_m == 0.0 and not any("arm errs" in w for w in exact.warnings) and exact.uncertainty.inflation > 10
