"""Issue 13: an error bar that stays honest when the camera is worse than its datasheet.

- No oracle: the calibrator's prior is the camera model's datasheet, the same whatever the twin's noise settings.
- The datasheet presets agree with the twin's sensor models at noise scale 1 (the twin's camera is as its datasheet says).
- A noisier cloud than the datasheet's is noticed (face-fit RMS against the model's noise) and widens the bound.
- The bound from an estimated sigma holds at its nominal level (Student-like widening), by Monte Carlo.
- A small trust run's coverage agrees with its nominal 95 % within a binomial tolerance (slow).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

import calib
from sim.sensors.camera import PROFILES, get_profile
from sim.twin.run import TwinConfig, run_twin

# The face-fit RMS follows the noise scale: the noise estimate from ~10^4-10^5 inliers per face is good to ~1 %;
# the datasheet's model (depth, incidence, quantisation) describes the twin's Zivid cloud to within 5 %.
NOISE_RATIO_RTOL = 0.05


def _handed_options(monkeypatch, config: TwinConfig):
    """Run the twin and keep the SolveOptions it hands the calibrator."""
    seen = []
    real = calib.calibrate

    def spy(*args, **kwargs):
        seen.append(kwargs["options"])
        return real(*args, **kwargs)

    monkeypatch.setattr(calib, "calibrate", spy)
    result = run_twin(config)
    monkeypatch.undo()
    assert len(seen) == 1
    return seen[0], result


def test_the_prior_handed_to_the_calibrator_does_not_follow_the_twins_noise(monkeypatch) -> None:
    """The same capture at the twin's noise scale 1 and 2 (and with its correlated errors off): the calibrator gets the
    identical datasheet, and the bound widens only because the cloud shows the extra noise."""
    base = TwinConfig(camera="zivid-one-plus-m", seed=3)
    opts1, run1 = _handed_options(monkeypatch, base)
    opts2, run2 = _handed_options(monkeypatch, replace(base, noise_scale=2.0))
    opts3, _ = _handed_options(monkeypatch, replace(base, correlated_errors=False))
    datasheet = calib.camera_model("zivid-one-plus-m")
    for opts in (opts1, opts2, opts3):
        assert opts.camera_model == datasheet and opts.capture_prior is None
    u1, u2 = run1.calibration.uncertainty, run2.calibration.uncertainty
    # The stated prior is the datasheet's at the vertices' depth (which moves by micrometres between the two clouds): its
    # scale holds the depth offset there (CameraModel.capture_prior).
    for name in ("rotation_sigma_rad", "translation_sigma_m"):
        assert getattr(u1.prior_stated, name) == getattr(u2.prior_stated, name) == getattr(datasheet, name)
    assert u1.prior_stated.scale_sigma == pytest.approx(u2.prior_stated.scale_sigma, rel=1e-4)
    assert u1.prior_stated.scale_sigma > datasheet.scale_sigma
    # What the data show: the cloud's noise as the datasheet's at scale 1, twice it at scale 2, and the bound widened so.
    assert u1.noise_ratio == pytest.approx(1.0, rel=NOISE_RATIO_RTOL)
    assert u2.noise_ratio == pytest.approx(2.0, rel=NOISE_RATIO_RTOL)
    assert u1.inflation == pytest.approx(max(1.0, u1.noise_ratio))
    assert u2.inflation == pytest.approx(u2.noise_ratio) and u2.inflation_reasons
    assert u2.prior.rotation_sigma_rad == pytest.approx(u2.inflation * datasheet.rotation_sigma_rad)
    assert any("datasheet" in a for a in u1.assumptions)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_the_datasheet_presets_are_the_twins_sensor_models_at_noise_scale_1(name: str) -> None:
    profile, model = get_profile(name), calib.camera_model(name)
    s = profile.sensor
    assert (model.noise_a_m, model.noise_b_per_m, model.noise_z0_m, model.noise_grazing_m) == (s.sigma_a_m, s.sigma_b_per_m, s.z0_m, s.sigma_grazing_m)
    assert (model.baseline_m, model.disparity_step_px, model.focal_px) == (s.baseline_m, s.disparity_step_px, profile.intrinsics.fx_px)
    assert model.disparity_offset_sigma_px == s.distortion_sigma_px[0]
    assert (model.rotation_sigma_rad, model.translation_sigma_m, model.scale_sigma) == (s.pose_sigma_rad, s.pose_sigma_m, s.scale_sigma)
    z = np.linspace(0.5, 2.0, 7)
    np.testing.assert_allclose(model.sigma_z_m(z, 0.3), s.sigma_z_m(z, 0.3), rtol=1e-12)
    assert (model.fused_noise_factor != 1.0) == profile.fusion


def test_the_kinectfusion_clouds_noise_matches_its_presets_fused_factor() -> None:
    """The Kinect preset's fused-noise factor (a datasheet value of the scan pipeline) against a scan it was not tuned on."""
    run = run_twin(TwinConfig(camera="kinect360", seed=11))
    assert run.calibration.uncertainty.noise_ratio == pytest.approx(1.0, abs=0.15)


def test_the_bound_from_an_estimated_sigma_holds_its_level() -> None:
    """Kabsch on 9 points with isotropic noise, sigma estimated from 21 degrees of freedom: ``bound_m`` covers the error at
    its level (binomial 99.9 % band over 4000 trials); the plain Gaussian quantile of the estimated covariance does not."""
    rng = np.random.default_rng(5)
    target = calib.load_target()
    points = target.vertices_target[:9] + np.array([0.0, 0.0, 0.8])
    truth = calib.transform_from_rt(Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix(), np.array([0.4, -0.1, 0.3]))
    sigma, trials, level = 0.2e-3, 4000, 0.95
    inside, inside_plain = 0, 0
    for _ in range(trials):
        touched = calib.apply_transform(truth, points) + rng.normal(0.0, sigma, points.shape)
        fit = calib.rigid_transform_kabsch(points, touched)
        u = calib.estimate_uncertainty(fit, points, touched - calib.apply_transform(fit, points))
        work = np.array([[0.0, 0.0, u.working_distance_m]])
        err = np.linalg.norm(calib.apply_transform(fit, work) - calib.apply_transform(truth, work))
        inside += err <= u.bound_m(level)
        inside_plain += err <= replace(u, dof=0).bound_m(level)  # dof 0: no widening, the plain quantile
    lo, hi = stats.binom.ppf([0.0005, 0.9995], trials, level) / trials
    assert lo <= inside / trials <= hi, (inside / trials, lo, hi)
    assert inside_plain / trials < lo, inside_plain / trials  # without the widening it under-covers: the test can fail


def test_calibrate_takes_a_camera_model_and_an_override(tmp_path, capfd) -> None:
    from sim.cli import main

    examples = Path(__file__).resolve().parents[1] / "assets" / "examples"
    args = ["calibrate", "--points", str(examples / "points.txt"), "--cloud", str(examples / "cloud_mm.ply")]
    assert main([*args, "--out", str(tmp_path / "a.txt"), "--report", str(tmp_path / "a.json"), "--camera-model", "zivid-one-plus-m"]) == 0
    assert main([*args, "--out", str(tmp_path / "b.txt"), "--report", str(tmp_path / "b.json"), "--camera-model", "zivid-one-plus-m",
                 "--camera-rotation-sigma-deg", "0.01"]) == 0
    out, _ = capfd.readouterr()
    a, b = (json.loads((tmp_path / f"{n}.json").read_text())["uncertainty"] for n in "ab")
    model = calib.camera_model("zivid-one-plus-m")
    assert a["capture_prior_stated"]["rotation_sigma_deg"] == pytest.approx(np.degrees(model.rotation_sigma_rad))
    assert b["capture_prior_stated"]["rotation_sigma_deg"] == pytest.approx(0.01)
    assert b["capture_prior_stated"]["translation_sigma_mm"] == a["capture_prior_stated"]["translation_sigma_mm"]
    assert 0.9 < a["cloud_noise_over_datasheet"] < 1.1 and a["prior_inflation"] == pytest.approx(max(1.0, a["cloud_noise_over_datasheet"]))
    assert "assumes:" in out
    with pytest.raises(SystemExit) as exc:  # argparse's one-line refusal of an unknown choice
        main([*args, "--out", str(tmp_path / "c.txt"), "--camera-model", "webcam"])
    assert exc.value.code == 2 and not (tmp_path / "c.txt").exists()


@pytest.mark.parametrize("camera", ["zivid-one-plus-m", "kinect360"])
def test_the_model_estimator_recovers_a_noise_free_cell(camera: str) -> None:
    run = run_twin(TwinConfig(camera=camera, seed=0, noise=False, estimator="model"))
    assert run.errors["rotation_error_deg"] < 1e-4 and run.errors["translation_error_mm"] < 2e-3, run.errors
    assert len(run.calibration.vertex_ids) == 15  # every vertex posed by the model, hidden ones too
    assert run.calibration.uncertainty.cov_fit_twist_camera is not None


@pytest.mark.slow
def test_a_small_trust_runs_bound_holds_on_calibrated_and_uncalibrated_arms(tmp_path) -> None:
    """20 randomised Zivid trials (every factor drawn, the calibrator told none of the twin's settings; the arm's
    kinematics, calibrated or not, stated as a user would, by its description's class value). The share within the 95 %
    bound is not below the binomial 99.5 % lower limit for its count, over all trials and over those on an uncalibrated
    arm (whose touches err by its class's 0.30 mm per axis, which no residual shows); no 'ok' verdict lies beyond 3 predicted sigma;
    a cell the twin could not set up was drawn again, never counted as the calibrator's refusal."""
    from sim.studies.trust import run_trust

    s = run_trust(tmp_path, trials=20, seed=1, cameras=("zivid-one-plus-m",), progress=False)
    n = s["calibrated"]
    assert n >= 18, s["refusal_reasons"]
    assert all(not why.startswith("setup:") for why in s["refusal_reasons"]), s["refusal_reasons"]
    uncalibrated = s["coverage_by_factor"]["absolute_accuracy"]["1"]
    for share, count in ((s["coverage_95"], n), (uncalibrated["coverage"], uncalibrated["n"])):
        assert count >= 8
        lowest = stats.binom.ppf(0.005, count, 0.95) / count
        assert share >= lowest, (share, lowest, count)
    assert s["ok_beyond_3sigma"] == 0, s["ok_beyond_3sigma_trials"]
    rows = [json.loads(line) for line in (tmp_path / "trust.jsonl").read_text().splitlines()]
    assert all(r["robot_accuracy_stated_mm"] > 0 for r in rows if r["status"] == "ok")  # the arm's accuracy is in every bound
    assert all(r["scan_frames"] is None and r["scan_noise_scale"] is None for r in rows)  # single shots: no fused scan
    assert s["setup_redraws"]["redraws"] == sum(r["redraws"] for r in rows)
    for name in ("trust.csv", "summary.json", "reliability.png", "coverage_noise.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_a_cell_the_twin_cannot_set_up_is_drawn_again(monkeypatch) -> None:
    """Trial 45 of seed 0 draws a UR3 view whose first transit lies beyond the arm's reach (the elbow straightens: a
    set-up failure of the twin, not the calibrator's). The trust trial draws such a cell again from its redraw seed,
    records what failed, and keeps the first draw's seed as the trial's key; a calibrator's refusal is kept as it is."""
    import sim.sweeps.trial as trial_module
    from sim.studies.trust import draw_trial, run_trust_trial

    spec = draw_trial(0, 45)
    first = trial_module.run_trial({k: v for k, v in spec.items() if k not in ("draw", "view", "redraw")})
    assert first["status"].startswith("setup: vertex 1: transit"), first["status"]
    # The redraw logic, on rows made up for each draw (the twin's trials are not needed to check it).
    seen = []

    def fake(cell_spec: dict) -> dict:
        seen.append(cell_spec["seed"])
        status = "setup: view out of reach" if len(seen) < 3 else ("refused: too few vertices" if cell_spec["trial"] == 45 else "ok")
        return {**cell_spec["cell"], "trial": cell_spec["trial"], "seed": cell_spec["seed"], "status": status}

    monkeypatch.setattr(trial_module, "run_trial", fake)
    row = run_trust_trial(spec)
    assert seen == [spec["seed"], draw_trial(0, 45, redraw=1)["seed"], draw_trial(0, 45, redraw=2)["seed"]] and len(set(seen)) == 3
    assert row["redraws"] == 2 and len(row["setup_failures"]) == 2 and "view out of reach" in row["setup_failures"][0]
    assert row["status"] == "refused: too few vertices" and row["first_seed"] == spec["seed"] and row["view"] == draw_trial(0, 45, redraw=2)["view"]


def test_an_efficiency_trial_bounds_both_estimators_on_the_same_data() -> None:
    """Both estimators calibrate one capture; the bound is computed once for its inliers and touches (the same for both),
    and the camera-only bound is far below the bound with the touch error."""
    from sim.studies.efficiency import efficiency_trial

    cam = efficiency_trial({"camera": "zivid-one-plus-m", "noise": "camera random", "trial": 0, "seed": 5})
    touch = efficiency_trial({"camera": "zivid-one-plus-m", "noise": "random", "trial": 0, "seed": 5})
    for row in (cam, touch):
        assert row["intersect_status"] == row["model_status"] == "ok"
        assert row["intersect_crlb_m2"] == pytest.approx(row["model_crlb_m2"], rel=1e-9) and row["model_crlb_m2"] > 0
    assert cam["model_crlb_m2"] < 0.1 * touch["model_crlb_m2"]
