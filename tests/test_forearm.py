"""The camera on the forearm, end to end: cubecal calibrate with the capture joints, camera-pose at other joints,
several captures, the mount-parented exports, verify at a new pose, and the twin's unseen-pose truth.

Independent expectations: the twin's true camera pose from pinocchio (robots.Robot.fk, another engine than the
calibrator's numpy kinematics), pinocchio parsing the exported URDF, and files the twin wrote.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import calib
import sim
from robots import load_robot
from sim.cli import main
from sim.twin.run import TwinConfig, simulate_cell

from _twin_cache import twin_folder, twin_run

#: Noise-free: the camera's pose at other joints to this (the issue's bound), and the angle.
POSE_TOL_MM = 0.01
POSE_TOL_DEG = 0.001
#: One run's estimate is one draw of its correlated errors: its error exceeds 3 of its predicted sigmas (a 3D Gaussian's
#: norm, at most the probability of one normal axis) with probability below 0.3 % (as tests/test_twin.py).
K_ONE_DRAW = 3.0


def _pose_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    err = np.linalg.inv(truth) @ estimate
    return float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) * 1e3), float(np.degrees(calib.rotation_angle_rad(err[:3, :3])))


def _other_poses(robot_name: str, q0_rad: np.ndarray) -> np.ndarray:
    """Five joint vectors J1-J3 away from the capture pose (the wrist too), within the limits."""
    robot = load_robot(robot_name)
    offsets = np.radians([[12, -8, 10, 30, -20, 45], [-14, 6, -9, -40, 15, 0], [5, 12, -14, 0, 0, 90], [-7, -11, 6, 10, 25, -30], [15, 10, 12, -20, -10, 10]])
    return np.clip(q0_rad + offsets, robot.lower_rad + 1e-3, robot.upper_rad - 1e-3)


@pytest.mark.parametrize("robot_name", ["lrmate200id", "ur5"])
def test_noise_free_mount_gives_the_true_camera_pose_at_other_joints(robot_name: str, tmp_path: Path, capsys) -> None:
    files = sim.write_cell_files(TwinConfig(noise=False, robot=robot_name), tmp_path / "cell")
    cell = tmp_path / "cell"
    code = main(["calibrate", "--points", str(cell / "points.txt"), "--cloud", str(cell / "cloud.ply"), "--robot", robot_name,
                 "--joints", str(cell / "joints.txt"), "--joint-convention", "urdf", "--out", str(tmp_path / "m.txt"), "--mount-out", str(tmp_path / "mount.txt"),
                 "--report", str(tmp_path / "r.json"), "--format", "json,yaml,urdf"])
    assert code == 0, capsys.readouterr().err
    robot = load_robot(robot_name)
    q0 = np.asarray(files.capture_joints_rad, float)
    mount, mount_link = calib.read_mount_matrix(tmp_path / "mount.txt")
    assert mount_link == robot.camera_link
    report = json.loads((tmp_path / "r.json").read_text())
    np.testing.assert_allclose(np.array(report["mount_from_camera"]), np.loadtxt(tmp_path / "mount.txt"), atol=1e-6)
    for q in _other_poses(robot_name, q0):
        joints = ",".join(f"{v:.12f}" for v in np.degrees(q))
        assert main(["camera-pose", "--mount", str(tmp_path / "mount.txt"), "--robot", robot_name, f"--joints={joints}", "--joint-convention", "urdf",
                     "--out", str(tmp_path / "pose.txt"), "--force"]) == 0
        estimate = calib.read_matrix(tmp_path / "pose.txt")
        truth = robot.fk(q, "camera_optical", reference="base")
        d_mm, d_deg = _pose_error(estimate, truth)
        assert d_mm < POSE_TOL_MM and d_deg < POSE_TOL_DEG, (q, d_mm, d_deg)
        # The same through the Python function.
        arm = calib.UrdfArm.from_urdf(robot.urdf_path)
        np.testing.assert_allclose(calib.camera_pose(arm, mount, q, mount_link=mount_link), estimate, atol=1e-9)
    # The exports: the URDF joint replaces the nominal camera joint, pinocchio loads the result, and its camera sits where camera-pose says.
    import pinocchio as pin

    urdf = calib.replace_urdf_joint(Path(robot.urdf_path).read_text(), (tmp_path / "mount.urdf").read_text())
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    q = _other_poses(robot_name, q0)[0]
    pin.framesForwardKinematics(model, data, q)
    root_from_camera = data.oMf[model.getFrameId("camera_optical")].homogeneous
    expected = robot.fk(q, "base", reference=robot.root_frame) @ calib.camera_pose(arm, mount, q, mount_link=mount_link)
    np.testing.assert_allclose(root_from_camera, expected, atol=1e-9)
    np.testing.assert_allclose(calib.read_transform_json(tmp_path / "mount.json", parent_frame=mount_link, child_frame="camera_optical", kind="mount_from_camera"), mount, atol=1e-9)


def test_fanuc_angles_are_the_default_for_the_lrmate(tmp_path: Path) -> None:
    sim.write_cell_files(TwinConfig(noise=False), tmp_path)
    urdf_deg = np.loadtxt(tmp_path / "joints.txt")
    fanuc_deg = urdf_deg.copy()
    fanuc_deg[2] -= fanuc_deg[1]  # the controller's J3 is measured against the horizontal
    common = ["calibrate", "--points", str(tmp_path / "points.txt"), "--cloud", str(tmp_path / "cloud.ply"), "--robot", "lrmate200id"]
    assert main(common + ["--joints=" + ",".join(map(str, fanuc_deg)), "--out", str(tmp_path / "a.txt"), "--mount-out", str(tmp_path / "ma.txt")]) == 0
    assert main(common + ["--joints=" + ",".join(map(str, np.radians(urdf_deg))), "--joint-convention", "urdf", "--joint-units", "rad",
                          "--out", str(tmp_path / "b.txt"), "--mount-out", str(tmp_path / "mb.txt")]) == 0
    np.testing.assert_allclose(np.loadtxt(tmp_path / "ma.txt"), np.loadtxt(tmp_path / "mb.txt"), atol=1e-8)


def test_several_captures_reproduce_the_demo_and_verify_at_a_new_pose(tmp_path: Path) -> None:
    result = twin_run(TwinConfig(captures=3, seed=3), files=True)  # one run per session (tests/_twin_cache.py), read only
    out = twin_folder(TwinConfig(captures=3, seed=3))
    report = json.loads((out / "report.json").read_text())
    for key in ("mount_from_camera_true", "mount_from_camera_estimate", "unseen_pose_mapping_error_rms_mm", "unseen_poses", "captures_joints_deg"):
        assert key in report
    assert report["captures"] == 3 and len(report["unseen_poses"]) == 5
    np.testing.assert_allclose(np.array(report["mount_from_camera_estimate"]), np.loadtxt(out / "mount_from_camera.txt"), atol=1e-6)
    # cubecal calibrate --captures on the demo's files gives the demo's mount_from_camera, verdict ok (exit 0).
    assert main(["calibrate", "--points", str(out / "points.txt"), "--captures", str(out / "captures.csv"), "--robot", "lrmate200id",
                 "--seed", "3", "--out", str(tmp_path / "m.txt"), "--mount-out", str(tmp_path / "mount.txt"), "--report", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["verdict"] == "ok"
    np.testing.assert_allclose(np.loadtxt(tmp_path / "mount.txt"), np.loadtxt(out / "mount_from_camera.txt"), rtol=0, atol=1e-9)
    # The estimate against the truth at the working point (the target's depth on the optical axis), at the capture pose and at
    # the five unseen poses, the truth from pinocchio's kinematics, the estimate through calib's: held to the calibrator's own
    # predicted error there. The three captures are one draw of the camera's correlated errors, so K_ONE_DRAW of its sigma.
    u = report["mounted_calibration"]["uncertainty"]
    sigma_mm = u["predicted_error_at_working_distance_mm"]
    working_point = np.array([0.0, 0.0, u["working_distance_mm"] * 1e-3])
    mount, mount_link = calib.read_mount_matrix(out / "mount_from_camera.txt")
    robot = load_robot("lrmate200id")
    arm = calib.UrdfArm.from_urdf(robot.urdf_path)
    poses = np.vstack([result.simulated.captures_joints_rad[:1], result.simulated.unseen_joints_rad])
    assert len(poses) == 6
    errors_mm = [np.linalg.norm(calib.apply_transform(calib.camera_pose(arm, mount, q, mount_link=mount_link), working_point[None])
                                - calib.apply_transform(robot.fk(q, "camera_optical", reference="base"), working_point[None])) * 1e3 for q in poses]
    assert max(errors_mm) < K_ONE_DRAW * sigma_mm, (errors_mm, sigma_mm)
    assert result.mounted is not None and result.mounted.n_used == 3
    # The touch test at a new pose: a calibration from capture 1 alone, verified on capture 3's cloud at its joints. Each distance
    # verify measures holds the touch's and the vertices' random errors (the stacked fit's residual RMS measures them) and two
    # captures' own errors, capture 1's in the mount and capture 3's in its vertices, independent, each of the captures'
    # measured spread (sd at the working point): the RMS stays within their sum in quadrature, K_ONE_DRAW spreads each.
    table = calib.read_captures_csv(out / "captures.csv")
    first = ",".join(f"{v:.12g}" for v in table.joints[0])
    third = ",".join(f"{v:.12g}" for v in table.joints[2])
    assert main(["calibrate", "--points", str(out / "points.txt"), "--cloud", str(out / "cloud.ply"), "--robot", "lrmate200id", f"--joints={first}",
                 "--out", str(tmp_path / "m1.txt"), "--mount-out", str(tmp_path / "mount1.txt"), "--report", str(tmp_path / "r1.json")]) == 0
    single = json.loads((tmp_path / "r1.json").read_text())
    assert single["verdict"] == "ok"
    assert main(["verify", "--mount", str(tmp_path / "mount1.txt"), "--robot", "lrmate200id", f"--joints={third}", "--points", str(out / "points.txt"),
                 "--cloud", str(out / "cloud_3.ply"), "--report", str(tmp_path / "v.json")]) == 0
    verify = json.loads((tmp_path / "v.json").read_text())
    assert verify["verdict"] == "ok" and verify["mount_link"] == "link_3"
    mounted = report["mounted_calibration"]
    expected_mm = np.hypot(mounted["vertex_rms_mm"], K_ONE_DRAW * np.sqrt(2) * mounted["spread"]["working_point_sd_mm"])
    print(f"\nworking-point errors {np.round(errors_mm, 4)} mm (sigma {sigma_mm:.4f}); verify RMS {verify['distance_rms_mm']:.4f} mm, bound {expected_mm:.4f} mm")
    assert verify["distance_rms_mm"] < expected_mm


def test_the_gls_fit_reproduces_from_the_files_with_the_camera_model(tmp_path: Path) -> None:
    """``demo --stacked-fit gls``'s mount_from_camera from ``calibrate --captures --stacked-fit gls --camera-model``: the fit needs the
    datasheet's per-capture prior, which the demo takes from its camera's datasheet."""
    result = twin_run(TwinConfig(captures=3, seed=3, stacked_fit="gls"), files=True)
    out = twin_folder(TwinConfig(captures=3, seed=3, stacked_fit="gls"))
    assert result.mounted is not None and result.mounted.n_used == 3
    common = ["calibrate", "--points", str(out / "points.txt"), "--captures", str(out / "captures.csv"), "--robot", "lrmate200id", "--seed", "3",
              "--stacked-fit", "gls"]
    assert main(common + ["--camera-model", "zivid-one-plus-m", "--out", str(tmp_path / "m.txt"), "--mount-out", str(tmp_path / "mount.txt"),
                          "--report", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["verdict"] == "ok"
    np.testing.assert_allclose(np.loadtxt(tmp_path / "mount.txt"), np.loadtxt(out / "mount_from_camera.txt"), rtol=0, atol=1e-9)
    kabsch = twin_run(TwinConfig(captures=3, seed=3), files=True).mount_from_camera_estimate  # the test above's run
    assert not np.allclose(result.mount_from_camera_estimate, kabsch, rtol=0, atol=1e-9)  # the prior moved the fit


def test_the_unseen_truth_rides_the_physical_arm(tmp_path: Path) -> None:
    """With absolute-accuracy errors the camera's true pose at unseen joints is the perturbed arm's, not the nominal model's."""
    robot = load_robot("lrmate200id")
    exact = sim.RobotErrorModel.from_mm(touch_sigma_mm=0.0, repeatability_sigma_mm=0.0)
    _, plain = simulate_cell(TwinConfig(noise=True, noise_scale=0.0, robot_errors=exact))
    nominal = np.array([robot.fk(q, "camera_optical", reference="base") for q in plain.unseen_joints_rad])
    np.testing.assert_allclose(plain.unseen_base_from_camera_true, nominal, atol=1e-9)
    _, perturbed = simulate_cell(TwinConfig(noise=True, noise_scale=0.0, robot_errors=replace(exact, absolute_accuracy=True)))
    moved = np.linalg.norm(perturbed.unseen_base_from_camera_true[:, :3, 3] - nominal[:, :3, 3], axis=1)
    assert np.all(moved > 0.05e-3), moved  # the kinematic errors move the camera by tenths of a mm
    np.testing.assert_allclose(perturbed.unseen_joints_rad, plain.unseen_joints_rad)


def test_without_joints_the_answer_says_it_holds_at_the_capture_pose_only(tmp_path: Path, capsys) -> None:
    ex = Path(__file__).resolve().parents[1] / "assets" / "examples"
    assert main(["calibrate", "--points", str(ex / "points.txt"), "--cloud", str(ex / "cloud_mm.ply"), "--out", str(tmp_path / "m.txt"), "--format", "json,yaml,urdf"]) == 0
    out = capsys.readouterr().out
    assert out.count("holds at the capture pose only") == 1
    for suffix in (".json", ".yaml", ".urdf"):
        assert "CAPTURE POSE ONLY" in (tmp_path / f"m{suffix}").read_text().upper()
    assert "capture pose only" in (tmp_path / "m.txt").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--joints", "1,2,3"], "needs --robot"),
    (["--robot", "lrmate200id"], "--robot needs --joints"),
    (["--robot", "lrmate200id", "--joints", "1,2,3"], "3 angles, but robot 'lrmate200id' has 6 joints"),
    (["--robot", "lrmate200id", "--joints", "0,0,0,0,0,400"], "outside its limits"),
    (["--robot", "nowhere.urdf", "--joints", "0,0,0,0,0,0"], "URDF file not found"),
    (["--robot", "ur7", "--joints", "0,0,0,0,0,0"], "not a URDF file nor a known robot"),
    (["--mount-out", "x.txt"], "--mount-out needs the capture joints"),
])
def test_bad_arm_input_is_one_line_and_writes_nothing(argv: list[str], message: str, tmp_path: Path, capsys) -> None:
    ex = Path(__file__).resolve().parents[1] / "assets" / "examples"
    code = main(["calibrate", "--points", str(ex / "points.txt"), "--cloud", str(ex / "cloud_mm.ply"), "--out", str(tmp_path / "m.txt"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "m.txt").exists()


def test_a_bad_captures_file_is_refused(tmp_path: Path, capsys) -> None:
    ex = Path(__file__).resolve().parents[1] / "assets" / "examples"
    (tmp_path / "captures.csv").write_text("cloud,j1,j2,j3,j4,j5,j6\nmissing.ply,0,0,0,0,0,0\n")
    code = main(["calibrate", "--points", str(ex / "points.txt"), "--captures", str(tmp_path / "captures.csv"), "--robot", "lrmate200id", "--out", str(tmp_path / "m.txt")])
    err = capsys.readouterr().err
    assert code == 2 and "cloud 'missing.ply' not found" in err
    (tmp_path / "c2.csv").write_text(f"# joints: fanuc, deg\ncloud,j1,j2,j3,j4,j5,j6\n{ex / 'cloud_mm.ply'},0,0,0,0,0,0\n")
    code = main(["calibrate", "--points", str(ex / "points.txt"), "--captures", str(tmp_path / "c2.csv"), "--robot", "lrmate200id", "--joint-convention", "urdf",
                 "--out", str(tmp_path / "m.txt")])
    assert code == 2 and "states joint convention 'fanuc', but 'urdf' was given" in capsys.readouterr().err
