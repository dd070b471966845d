"""A fused cloud's per-capture rotation and shift (``CameraModel.fused_rotation_sigma_rad``, ``CapturePrior.local_rotation_sigma_rad``,
``CameraModel.fused_shift_sigma_m``), and the depth offset as a scale about the camera's origin.

The scene's own turn about the capture's centroid moves a point by ``omega x (p - c)``: its covariance is checked
against that, analytically and by drawing. The Kinect datasheet's value is checked against the twin's scans: the model
fit's ``camera_from_target`` of 7 scans of the default Kinect cell (``cubecal study all``'s camera repeatability: the
default 12 frames, every error on, the datasheet's noise) against the true target pose, the per-axis RMS of the rotation
errors (21 values, a relative standard error of about 15 %) within [0.6, 1.6] of the stated total, and well above the
camera frame's own ``rotation_sigma_rad``; the shift of the target's centroid likewise against the prior's prediction there.
"""

from __future__ import annotations

import csv
from dataclasses import replace

import numpy as np
import pytest
from _twin_cache import STUDY_ALL_GROUP, study_run

from calib import CapturePrior
from calib.cameras import camera_model


def test_the_scenes_own_turn_moves_points_about_the_centroid() -> None:
    prior = CapturePrior(local_rotation_sigma_rad=2e-3)
    c = np.array([0.03, -0.02, 0.9])
    np.testing.assert_allclose(prior.covariance_camera_m2(c, c), np.zeros((3, 3)), atol=1e-18)  # the centroid does not move
    p = c + np.array([0.1, 0.0, 0.0])
    # omega x (0.1, 0, 0) = 0.1 (0, omega_z, -omega_y): variance 0.01 sigma^2 on y and z, none on x
    np.testing.assert_allclose(prior.covariance_camera_m2(p, c), np.diag([0.0, 1.0, 1.0]) * (0.1 * 2e-3) ** 2, atol=1e-18)
    rng = np.random.default_rng(0)
    omega = rng.standard_normal((200000, 3)) * 2e-3
    q = np.array([0.05, -0.04, 0.85])
    drawn = np.cov(np.cross(omega, q - c).T)
    np.testing.assert_allclose(drawn, prior.covariance_camera_m2(q, c), rtol=0.02, atol=1e-12)
    assert prior.total_rotation_sigma_rad == 2e-3 and not prior.is_zero
    assert prior.scaled(2.0).local_rotation_sigma_rad == 4e-3 and prior.with_scale_floor(1e-4).local_rotation_sigma_rad == 2e-3


def test_the_prior_of_a_fused_camera_carries_its_fused_rotation_and_shift() -> None:
    kinect, zivid = camera_model("kinect360"), camera_model("zivid-one-plus-m")
    assert kinect.fused_rotation_sigma_rad > kinect.rotation_sigma_rad
    prior = kinect.capture_prior(0.9)
    assert prior.rotation_sigma_rad == kinect.rotation_sigma_rad
    assert prior.total_rotation_sigma_rad == pytest.approx(kinect.fused_rotation_sigma_rad, rel=1e-12)
    assert prior.translation_sigma_m == pytest.approx(np.hypot(kinect.translation_sigma_m, kinect.fused_shift_sigma_m), rel=1e-12)
    assert zivid.fused_rotation_sigma_rad is None and zivid.capture_prior(0.9).local_rotation_sigma_rad == 0.0
    assert zivid.fused_shift_sigma_m is None and zivid.capture_prior(0.9).translation_sigma_m == zivid.translation_sigma_m


@pytest.mark.parametrize("name", ["zivid-one-plus-m", "kinect360"])
def test_the_depth_offset_is_a_scale_along_each_ray(name) -> None:
    """The disparity field's constant term d (px) changes depth by dz = z^2 / (f b) d: a point p moves to p (1 + dz / z), along
    its own ray. Drawn offsets on points at the working depth, against the prior's covariance with only that term in it."""
    model = camera_model(name)
    depth = 0.9
    offset_only = replace(model, translation_sigma_m=0.0, rotation_sigma_rad=0.0, scale_sigma=0.0, fused_rotation_sigma_rad=None, fused_shift_sigma_m=None)
    prior = offset_only.capture_prior(depth)
    assert prior.translation_sigma_m == 0.0 and prior.rotation_sigma_rad == 0.0
    rng = np.random.default_rng(3)
    d_px = rng.standard_normal(200000) * model.disparity_offset_sigma_px
    fb = model.focal_px * model.baseline_m
    for p in (np.array([0.0, 0.0, depth]), np.array([0.2, -0.1, depth])):
        dz = p[2] ** 2 / fb * d_px  # the depth error of each draw
        moved = np.outer(dz / p[2], p)  # along the ray through p
        np.testing.assert_allclose(np.cov(moved.T), prior.covariance_camera_m2(p, p), rtol=0.02, atol=1e-15)
    # The working point straight ahead moves along z only: no share of the offset across the ray.
    cov = prior.covariance_camera_m2(np.array([0.0, 0.0, depth]), np.array([0.0, 0.0, depth]))
    assert cov[0, 0] == 0.0 and cov[1, 1] == 0.0 and cov[2, 2] == pytest.approx((depth**2 / fb * model.disparity_offset_sigma_px) ** 2, rel=1e-12)


@pytest.mark.slow
@pytest.mark.xdist_group(STUDY_ALL_GROUP)
def test_the_twins_kinect_scans_turn_the_target_as_the_datasheet_states() -> None:
    """The 7 Kinect scans of ``cubecal study all``'s camera repeatability (made once a run, ``tests/_twin_cache.py``): the
    model fit's target pose against the truth, per capture (``camera_repeatability_poses.csv``)."""
    run = study_run("all")
    assert run.code == 0, run.err
    with open(run.folder / "kinect360" / "camera_repeatability_poses.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 7, rows
    errors = np.array([[float(r[f"rotation_{a}_mrad"]) * 1e-3 for a in "xyz"] for r in rows])
    stated = camera_model("kinect360")
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert 0.6 * stated.fused_rotation_sigma_rad < rms < 1.6 * stated.fused_rotation_sigma_rad, np.degrees(rms)
    assert rms > 1.4 * stated.rotation_sigma_rad, np.degrees(rms)
    # The centroid's shift: the prior's covariance at the centroid (the default cell's target is 0.90 m ahead, within 25 mm
    # of the optical axis: the lateral offset changes the prediction by under 0.1 %), 21 values against its per-axis RMS.
    shifts = np.array([[float(r[f"centroid_shift_{a}_mm"]) * 1e-3 for a in "xyz"] for r in rows])
    centroid = np.array([0.0, 0.0, 0.90])
    predicted = float(np.sqrt(np.trace(stated.capture_prior(0.90).covariance_camera_m2(centroid, centroid)) / 3.0))
    shift_rms = float(np.sqrt(np.mean(np.square(shifts))))
    assert 0.6 * predicted < shift_rms < 1.6 * predicted, (shift_rms, predicted)
    # The Zivid's single shots do not turn the scene: their rotation stays near the camera frame's own.
    with open(run.folder / "zivid-one-plus-m" / "camera_repeatability_poses.csv", newline="") as fh:
        zivid = np.array([[float(r[f"rotation_{a}_mrad"]) * 1e-3 for a in "xyz"] for r in csv.DictReader(fh)])
    assert float(np.sqrt(np.mean(np.square(zivid)))) < 0.25 * rms
