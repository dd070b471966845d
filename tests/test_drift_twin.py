"""Issue 31: the twin bumps the camera on its mount, and the check sees it (``TwinConfig.bump``, ``sim.twin.bump``,
``cubecal study drift``).

The truth is the twin's: the bump is a rigid move of the camera in its mount's frame, whose effect at the working point
is computed from the bump alone (a translation moves every point by itself; a rotation by an angle about the optical
centre moves the point on the axis by 2 sin(angle / 2) times its distance from the turn's axis). The check (``calib.check_drift``) never sees it: it has the
calibration's files, the new cloud and the joints, as on a real cell.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import calib
from sim.cli import main
from sim.twin.bump import Bump
from sim.twin.run import TwinConfig, run_twin


def test_a_bump_is_a_rigid_move_of_the_camera_in_its_mount_frame() -> None:
    """A rotation turns the camera about its optical centre (the origin stays), a translation shifts the origin by itself;
    the move ``cubecal check`` reports (calibration-time camera frame) composes back to the bumped mount."""
    mount = np.eye(4)
    mount[:3, :3] = calib.matrix_from_rotvec(np.array([0.4, -1.1, 0.3]))
    mount[:3, 3] = [0.05, -0.02, 0.11]
    turn = Bump(rotation_deg=(0.0, 0.3, 0.4))
    bumped = turn.mount_from_bumped_mount(mount) @ mount
    np.testing.assert_allclose(bumped[:3, 3], mount[:3, 3], atol=1e-15)
    assert np.degrees(calib.rotation_angle_rad(bumped[:3, :3] @ mount[:3, :3].T)) == pytest.approx(0.5, abs=1e-9)
    shift = Bump(translation_mm=(3.0, -4.0, 12.0))
    np.testing.assert_allclose((shift.mount_from_bumped_mount(mount) @ mount)[:3, 3] - mount[:3, 3], [3e-3, -4e-3, 12e-3], atol=1e-15)
    both = Bump((1.0, 2.0, -2.0), (0.1, 0.0, -0.2))
    np.testing.assert_allclose(mount @ both.camera_move(mount), both.mount_from_bumped_mount(mount) @ mount, atol=1e-15)
    drawn = Bump.drawn(2.0, 0.5, np.random.default_rng(0))
    assert drawn.size_mm == pytest.approx(2.0) and drawn.size_deg == pytest.approx(0.5)
    with pytest.raises(calib.InputError, match="3 finite numbers"):
        Bump(translation_mm=(1.0, float("nan"), 0.0))


@pytest.fixture(scope="module")
def bumped_runs(tmp_path_factory):
    """The default Zivid cell (seed 5) checked unmoved, after a 5 mm shift and after a 0.3 deg turn; the shifted run's files."""
    out, cache = tmp_path_factory.mktemp("bumped"), tmp_path_factory.mktemp("captures")
    # One calibration checked three times: the bump acts after it, so the capture cache hands the same capture and vertices over.
    runs = {"none": run_twin(TwinConfig(seed=5, bump=Bump()), capture_cache=cache),
            "shift": run_twin(TwinConfig(seed=5, bump=Bump(translation_mm=(3.0, 4.0, 0.0))), out_dir=out, capture_cache=cache),
            "turn": run_twin(TwinConfig(seed=5, bump=Bump(rotation_deg=(0.0, 0.0, 0.3))), capture_cache=cache)}
    np.testing.assert_array_equal(runs["none"].mount_from_camera_estimate, runs["turn"].mount_from_camera_estimate)
    return runs, out


def test_a_zero_bump_holds_and_a_bump_is_seen_with_its_size_and_direction(bumped_runs) -> None:
    runs, _ = bumped_runs
    unmoved = runs["none"].check.drift
    assert unmoved.verdict == "holds" and unmoved.working_point_shift_m < unmoved.bound_working_point_m
    for name, expected_mm in (("shift", 5.0), ("turn", None)):
        check = runs[name].check
        d = check.drift
        truth = check.true_working_point_shift_mount_m
        if expected_mm is not None:  # a pure translation moves the working point by itself
            np.testing.assert_allclose(truth * 1e3, [3.0, 4.0, 0.0], atol=1e-9)
        else:  # a turn about the optical centre moves the point d along the optical axis by 2 sin(angle / 2) |its part across the turn's axis|
            axis_point = runs[name].mount_from_camera_true[:3, :3] @ np.array([0.0, 0.0, d.working_distance_m])  # mount frame
            across = axis_point - axis_point[2] * np.array([0.0, 0.0, 1.0])  # the turn is about the mount's z
            assert np.linalg.norm(truth) == pytest.approx(2 * np.sin(np.radians(0.3) / 2) * np.linalg.norm(across), rel=1e-9)
            assert np.degrees(d.rotation_rad) == pytest.approx(0.3, abs=np.degrees(d.bound_rotation_rad))
        assert d.verdict == "moved", d.reasons
        error = np.linalg.norm(d.working_point_shift_mount_m - truth)
        assert error <= d.bound_working_point_m, (name, error, d.bound_working_point_m)
        cosine = float(d.working_point_shift_mount_m @ truth / (np.linalg.norm(d.working_point_shift_mount_m) * np.linalg.norm(truth)))
        assert cosine > 0.99, (name, cosine)


def test_cubecal_check_on_the_twins_files_says_what_the_twin_said(bumped_runs, tmp_path, capfd) -> None:
    """The bumped run's files through the calibrator's commands, as on a cell: calibrate, then check the check capture;
    the verdict and the move are the twin's own check's (the same code on the same data, read back from the files)."""
    runs, out = bumped_runs
    report = json.loads((out / "report.json").read_text())
    assert report["check"]["cloud"] == "check_cloud.ply" and report["check"]["check"]["verdict"] == "moved"
    robot = report["cell"]["robot"]
    calibration = tmp_path / "calibration.json"
    captures = calib.read_captures_csv(out / "captures.csv")
    joints = tmp_path / "joints.txt"
    joints.write_text(f"# joints: {captures.convention}, {captures.unit}\n" + " ".join(f"{v:.9f}" for v in captures.joints[0]) + "\n")
    assert main(["calibrate", "--points", str(out / "points.txt"), "--cloud", str(out / "cloud.ply"), "--robot", robot, "--joints", str(joints),
                 "--camera-model", "zivid-one-plus-m", "--out", str(tmp_path / "m.txt"), "--mount-out", str(tmp_path / "mount.txt"),
                 "--report", str(calibration), "--seed", "5"]) in (0, 1)
    capfd.readouterr()
    code = main(["check", "--calibration", str(calibration), "--cloud", str(out / "check_cloud.ply"), "--joints", str(out / "check_joints.txt"),
                 "--camera-model", "zivid-one-plus-m", "--report", str(tmp_path / "check.json"), "--seed", "5"])
    assert code == 2, capfd.readouterr()
    checked = json.loads((tmp_path / "check.json").read_text())["check"]
    twin = runs["shift"].check.drift
    assert checked["verdict"] == "moved"
    assert checked["working_point_shift_mm"] == pytest.approx(twin.working_point_shift_m * 1e3, abs=0.05)


@pytest.mark.slow  # one Zivid calibration, checked at four sizes
def test_the_drift_study_writes_its_table_power_curve_and_goals(tmp_path, capfd) -> None:
    out = tmp_path / "drift"
    assert main(["study", "drift", "--quick", "--seeds", "1", "--cameras", "zivid-one-plus-m", "--out", str(out)]) == 0
    rows = list(__import__("csv").DictReader((out / "drift.csv").open()))
    assert list(rows[0])[:6] == ["camera", "bump_mm", "bump_deg", "trials", "detected", "false_alarm"]
    by = {(float(r["bump_mm"]), float(r["bump_deg"])): r for r in rows}
    assert int(by[(0.0, 0.0)]["detected"]) == 0 and float(by[(0.0, 0.0)]["false_alarm"]) == 0.0  # no bump: no alarm
    assert int(by[(5.0, 0.0)]["detected"]) == int(by[(5.0, 0.0)]["trials"]) == 1
    assert float(by[(5.0, 0.0)]["median_true_shift_mm"]) == pytest.approx(5.0, abs=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["goals_not_measured"] and summary["goals_met"] is False  # a quick study has no 2 mm bump
    assert (out / "drift.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [(["--cameras", "zivid"], "--cameras 'zivid': expected a comma list of"),
                                           (["--seeds", "0"], "--seeds must be at least 1, got 0"),
                                           (["--executor", "dask"], "--executor dask needs --scheduler"),
                                           (["--workers", "0"], "--workers must be at least 1")])
def test_the_drift_study_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, capfd, argv, message) -> None:
    out = tmp_path / "drift"
    assert main(["study", "drift", *argv, "--out", str(out)]) == 2
    err = capfd.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()
