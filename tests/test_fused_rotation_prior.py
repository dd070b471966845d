"""A fused cloud's per-capture rotation (``CameraModel.fused_rotation_sigma_rad``, ``CapturePrior.local_rotation_sigma_rad``).

The scene's own turn about the capture's centroid moves a point by ``omega x (p - c)``: its covariance is checked
against that, analytically and by drawing. The Kinect datasheet's value is checked against the twin's scans: the model
fit's ``camera_from_target`` of 7 scans of the default Kinect cell (``cubecal study all``'s camera repeatability: 24
frames, every error on, the datasheet's noise) against the true target pose, the per-axis RMS of the rotation errors (21
values, a relative standard error of about 15 %) within [0.6, 1.6] of the stated total, and well above the camera frame's
own ``rotation_sigma_rad``.
"""

from __future__ import annotations

import csv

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


def test_the_prior_of_a_fused_camera_carries_its_fused_rotation() -> None:
    kinect, zivid = camera_model("kinect360"), camera_model("zivid-one-plus-m")
    assert kinect.fused_rotation_sigma_rad > kinect.rotation_sigma_rad
    prior = kinect.capture_prior(0.9)
    assert prior.rotation_sigma_rad == kinect.rotation_sigma_rad
    assert prior.total_rotation_sigma_rad == pytest.approx(kinect.fused_rotation_sigma_rad, rel=1e-12)
    assert zivid.fused_rotation_sigma_rad is None and zivid.capture_prior(0.9).local_rotation_sigma_rad == 0.0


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
    # The Zivid's single shots do not turn the scene: their rotation stays near the camera frame's own.
    with open(run.folder / "zivid-one-plus-m" / "camera_repeatability_poses.csv", newline="") as fh:
        zivid = np.array([[float(r[f"rotation_{a}_mrad"]) * 1e-3 for a in "xyz"] for r in csv.DictReader(fh)])
    assert float(np.sqrt(np.mean(np.square(zivid)))) < 0.25 * rms
