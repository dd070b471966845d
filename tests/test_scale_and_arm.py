"""The two errors no residual shows, in the bound and the verdict: the arm's absolute accuracy, and the cloud's scale.

The example set is a Zivid cell (``assets/examples``, the twin's seed 7, whose truth is ``truth.json``). Its cloud
scaled by a known factor about the camera's origin is what a camera whose scale has drifted hands over.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"


def _calibrate(tmp_path: Path, name: str, *extra: str, cloud: Path = EXAMPLES / "cloud_mm.ply") -> dict:
    out = tmp_path / name
    out.mkdir()
    code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(cloud), "--out", str(out / "m.txt"),
                 "--report", str(out / "report.json"), "--camera-model", "zivid-one-plus-m", *extra])
    report = json.loads((out / "report.json").read_text())
    assert code == (1 if report["verdict"] == "poor" else 0)
    return report


def _true_error_at_working_point_mm(report: dict) -> float:
    truth = np.array(json.loads((EXAMPLES / "truth.json").read_text())["base_from_camera"], float)
    estimate = np.array(report["base_from_camera"], float)
    work = np.array([0.0, 0.0, report["uncertainty"]["working_distance_mm"], 1.0])
    return float(np.linalg.norm(estimate @ work - truth @ work))


@pytest.fixture(scope="module")
def scaled_cloud(tmp_path_factory) -> Path:
    """The example's cloud scaled by 1.003 (+3000 ppm), beyond the Zivid's stated trueness of 0.2 % (2000 ppm)."""
    path = tmp_path_factory.mktemp("scaled") / "cloud_mm.ply"
    calib.write_cloud(path, calib.read_cloud(EXAMPLES / "cloud_mm.ply") * 1.003)
    return path


def test_the_arms_stated_accuracy_is_in_the_bound_by_default_and_each_term_is_reported(tmp_path) -> None:
    """Unless told, the arm is an uncalibrated one (0.3 mm per axis at the touches, its class value); --arm-kinematics
    calibrated states 0.11 mm, --robot-accuracy-mm any value. The bound is the root of the terms' sum, the report
    gives it without the arm too, and names the dominant term."""
    default = _calibrate(tmp_path, "default")["uncertainty"]
    calibrated = _calibrate(tmp_path, "calibrated", "--arm-kinematics", "calibrated")["uncertainty"]
    exact = _calibrate(tmp_path, "exact", "--robot-accuracy-mm", "0")["uncertainty"]
    assert default["robot_accuracy_sigma_mm"] == pytest.approx(calib.arm_accuracy_m("uncalibrated") * 1e3) == pytest.approx(0.3)
    assert calibrated["robot_accuracy_sigma_mm"] == pytest.approx(0.11) and exact["robot_accuracy_sigma_mm"] == 0.0
    for u in (default, calibrated, exact):
        terms = u["terms_at_working_distance_rms_mm"]
        assert terms["arm"] == pytest.approx(np.sqrt(3) * u["robot_accuracy_sigma_mm"])
        assert u["predicted_error_at_working_distance_mm"] == pytest.approx(np.sqrt(sum(v**2 for v in terms.values())), rel=1e-9)
        assert u["dominant_term"] == max(terms, key=terms.get)
        assert u["predicted_error_bound95_without_arm_mm"] == pytest.approx(exact["predicted_error_bound95_at_working_distance_mm"], rel=1e-9)
    assert default["dominant_term"] == "arm"
    assert exact["predicted_error_bound95_at_working_distance_mm"] < calibrated["predicted_error_bound95_at_working_distance_mm"] \
        < default["predicted_error_bound95_at_working_distance_mm"]
    assert any("0.3 mm per axis" in a and "--arm-kinematics" in a for a in default["assumptions"])


def test_a_cloud_scaled_outside_the_cameras_trueness_is_not_ok_and_fit_scale_corrects_it(tmp_path, scaled_cloud) -> None:
    """+3000 ppm: the target's known size shows it (to some 50 ppm on the Zivid's vertices), the verdict is poor and
    names the scale in ppm and the likely cause, and the bound holds the error it makes (some 2.7 mm at 0.9 m).
    With --fit-scale the cloud is rescaled: the report says so, the verdict is ok, and the error is back within the
    unscaled cloud's bound."""
    plain = _calibrate(tmp_path, "plain")
    scaled = _calibrate(tmp_path, "scaled", cloud=scaled_cloud)
    fitted = _calibrate(tmp_path, "fitted", "--fit-scale", cloud=scaled_cloud)
    check = scaled["uncertainty"]["scale_checks"][0]
    base = plain["uncertainty"]["scale_checks"][0]
    # The scale measured on the scaled cloud is the plain cloud's plus the 3000 ppm applied, within the measurement's sigma
    # (the detection's voxel grid and thresholds are not scaled with the cloud, so its inliers differ a little).
    applied = (1.003 * (1 + base["scale_error_ppm"] * 1e-6) - 1) * 1e6 - base["scale_error_ppm"]
    assert check["scale_error_ppm"] - base["scale_error_ppm"] == pytest.approx(applied, abs=check["sigma_ppm"])
    assert check["outside_trueness"] and not base["outside_trueness"] and check["stated_trueness_ppm"] == pytest.approx(2000)
    assert plain["verdict"] == "ok" and scaled["verdict"] == "poor"
    reason = next(r for r in scaled["verdict_reasons"] if "ppm" in r)
    assert f"{check['scale_error_ppm']:+.0f} ppm" in reason and "trueness" in reason and "drifted" in reason
    error = _true_error_at_working_point_mm(scaled)
    assert error > 2.0 and error <= scaled["uncertainty"]["predicted_error_bound95_at_working_distance_mm"]
    assert fitted["verdict"] == "ok" and fitted["uncertainty"]["scale_checks"][0]["corrected"]
    assert any("--fit-scale" in r for r in fitted["uncertainty"]["prior_inflation_reasons"])
    assert _true_error_at_working_point_mm(fitted) <= plain["uncertainty"]["predicted_error_bound95_at_working_distance_mm"]


def test_the_scale_of_exact_vertices_is_exact() -> None:
    """Noise-free vertices of the target, scaled by a known factor about the camera's origin: the similarity fit gives
    the factor to round-off, the noise-free sigma is round-off too, and no noise-free scale counts as measured."""
    target = calib.load_target()
    rot = calib.matrix_from_rotvec(np.array([0.3, -0.5, 0.2]))
    vertices = target.vertices_target @ rot.T + np.array([0.05, -0.02, 0.9])
    for k in (0.0, 1e-3, -2.5e-3):
        located = calib.LocatedVertices(vertices_camera=vertices * (1 + k), estimator="intersect", conditions=np.ones(len(vertices)),
                                        derived=tuple(() for _ in vertices), faces=(), planes=(), labelling=None, detection_info={})
        check = calib.scale_from_target(located, target, trueness=2e-3)
        assert check.scale_error == pytest.approx(k, abs=1e-12) and check.sigma < 1e-12 and check.vertices == len(vertices)
        assert check.significant == (k != 0.0) and check.outside_trueness == (abs(k) > 2e-3)


def test_a_cloud_noisier_than_its_models_validated_range_is_not_ok() -> None:
    """A fused Kinect scan more than 2.5 times noisier than its datasheet (the range its error model is known to hold in)
    makes an ok verdict poor, its reason naming the ratio; within the range the verdict is the residuals'."""
    from dataclasses import replace

    from calib.solve import uncertainty_verdict

    limit = calib.camera_model("kinect360").noise_ratio_limit
    assert limit == 2.5 and calib.camera_model("zivid-one-plus-m").noise_ratio_limit is None
    target = calib.load_target()
    v = target.vertices_target + np.array([0.0, 0.0, 1.0])
    u = replace(calib.estimate_uncertainty(np.eye(4), v, np.zeros_like(v)), noise_ratio_limit=limit)
    assert uncertainty_verdict("ok", [], replace(u, noise_ratio=2.4)) == ("ok", [])
    verdict, reasons = uncertainty_verdict("ok", [], replace(u, noise_ratio=2.9))
    assert verdict == "poor" and "2.90 x noisier" in reasons[0]
    assert uncertainty_verdict("fail", ["residual RMS"], replace(u, noise_ratio=2.9))[0] == "fail"


def test_the_known_shift_of_a_measured_scale_is_the_error_it_makes() -> None:
    """Exact vertices seen by a camera whose scale is off by k (every vertex at (1 + k) v): Kabsch keeps the true rotation
    and moves every mapped point by -R k c (c the vertices' centroid, camera frame). The bound's known shift is that
    vector, sign included (its length alone sets the bound; the direction is what a user reads as the error's)."""
    target = calib.load_target()
    rot = calib.matrix_from_rotvec(np.array([0.3, -0.5, 0.2]))
    vertices = target.vertices_target @ rot.T + np.array([0.05, -0.02, 0.9])
    base_from_camera = np.eye(4)
    base_from_camera[:3, :3] = calib.matrix_from_rotvec(np.array([2.0, 0.4, -0.7]))
    base_from_camera[:3, 3] = [0.6, -0.1, 0.8]
    touched = calib.apply_transform(base_from_camera, vertices)
    work = np.array([[0.0, 0.0, 0.9]])
    for k in (2.5e-3, -1e-3):
        estimate = calib.rigid_transform_kabsch(vertices * (1 + k), touched)
        error = (calib.apply_transform(estimate, work) - calib.apply_transform(base_from_camera, work))[0]
        u = calib.estimate_uncertainty(estimate, vertices * (1 + k), touched - calib.apply_transform(estimate, vertices * (1 + k)), scale_bias=k)
        np.testing.assert_allclose(error, -base_from_camera[:3, :3] @ (k * vertices.mean(axis=0)), atol=1e-12)
        np.testing.assert_allclose(u.scale_bias_base_m, error, atol=1e-9)
