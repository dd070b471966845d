"""Ground-truth tests of the whole twin: noise-free runs are exact, noisy runs stay within bounds derived from the noise model."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import calib
from sim.sensors.camera import get_profile
from sim.cell.mesh import target_mesh
from sim.twin.render import render_depth, render_depth_o3d
from sim.cell.scene import Scene
from sim.twin.run import TwinConfig, run_twin
from sim.twin.views import resolve_cell
from sim.cli import main

from _twin_cache import NOISE_FREE_KINECT_DEMO, cell_run, demo_run, twin_run

#: Noise-free acceptance (issue): < 0.01 mm and < 0.001 deg.
NOISE_FREE_TRANSLATION_MM = 0.01
NOISE_FREE_ROTATION_DEG = 0.001
#: A bound of K standard deviations: a 3D Gaussian exceeds 5 sigma with probability < 1e-4.
K_SIGMA = 5.0
#: A bound on one draw of a capture's correlated errors, in its total sigma: a 3D Gaussian's norm exceeds 3 sigma
#: with probability at most that of one normal axis, 0.27 %.
K_ONE_DRAW = 3.0
CAMERAS = ("zivid-one-plus-m", "kinect360")
#: pinocchio against pybullet's link state, which Bullet composes in single precision (tests/test_robots.py:
#: ~1e-7 m and ~6e-7 rad measured, held to these).
ATOL_ENGINES_M = 1e-6
ATOL_ENGINES_ROTATION = 5e-6
#: The report's errors against the same errors computed here from pinocchio's pose: the engines' difference,
#: with the rotation's at the work volume's lever of at most 1.5 m from the camera.
ATOL_ERROR_DEG = float(np.degrees(ATOL_ENGINES_ROTATION))
ATOL_ERROR_MM = (ATOL_ENGINES_M + 1.5 * ATOL_ENGINES_ROTATION) * 1e3


@pytest.fixture(scope="module", params=CAMERAS)
def noise_free(request):
    return twin_run(TwinConfig(camera=request.param, seed=3, noise=False))


@pytest.fixture(scope="module", params=["zivid-one-plus-m"])
def noisy(request):
    """Random sensor errors only (no errors correlated across the capture): the bound below propagates them."""
    return twin_run(TwinConfig(camera=request.param, seed=11, noise=True, correlated_errors=False))


def test_noise_free_run_recovers_truth(noise_free):
    e = noise_free.errors
    assert e["translation_error_mm"] < NOISE_FREE_TRANSLATION_MM
    assert e["rotation_error_deg"] < NOISE_FREE_ROTATION_DEG
    assert noise_free.touch.min_clearance_m >= 1e-3
    assert e["vertex_detection_error_max_mm"] < NOISE_FREE_TRANSLATION_MM


def test_noise_free_touches_hit_the_vertices(noise_free):
    truth_base = calib.apply_transform(noise_free.base_from_camera_true, noise_free.vertices_camera_true)
    assert np.abs(noise_free.touch.touched_base - truth_base).max() < 1e-8


def _face_offset_variance(face: calib.FacePlane, cloud: np.ndarray, sigma_n: float, x: np.ndarray) -> float:
    """Variance of a least-squares plane's offset at point x under isotropic noise sigma_n along its normal."""
    p = cloud[face.inliers]
    c = p.mean(axis=0)
    q = p - c
    evals, evecs = np.linalg.eigh(q.T @ q)
    u, v = evecs[:, 2], evecs[:, 1]
    dx = x - c
    return sigma_n**2 * (1.0 / len(p) + (dx @ u) ** 2 / evals[2] + (dx @ v) ** 2 / evals[1])


def _predicted_vertex_sigma(result) -> np.ndarray:
    """3D standard deviation of each detected vertex, propagated from the configured depth noise."""
    cal = result.calibration
    cloud = result.capture.cloud_camera
    sensor = result.capture.profile.sensor
    fx = result.capture.profile.intrinsics.fx_px
    faces = {f.name: f for f in cal.faces}
    target = calib.load_target()

    def sigma_n(face):
        p = cloud[face.inliers]
        rays = p / p[:, 2:3]
        cos_inc = np.abs(rays @ face.normal) / np.linalg.norm(rays, axis=1)
        z = p[:, 2]
        # Depth error (noise at this depth and incidence, plus uniform disparity quantisation) moves a point
        # along its ray: its normal component is delta_z (n . ray).
        var_z = sensor.sigma_z_m(z, np.arccos(np.clip(cos_inc, 0, 1))) ** 2 + (z**2 * sensor.disparity_step_px / (fx * sensor.baseline_m)) ** 2 / 12
        return float(np.sqrt(np.mean(var_z * (rays @ face.normal) ** 2)))

    out = []
    for k, fidx in enumerate(target.vertex_faces):
        x = result.vertices_camera_true[k]
        var = []
        for f in fidx:
            face = faces[target.face_names[f]]
            if face.derived_from:
                srcs = [faces[n] for n in face.derived_from]
                w = np.array([s.n_inliers for s in srcs], float)
                var.append(sum(wi**2 * _face_offset_variance(s, cloud, sigma_n(s), x) for wi, s in zip(w, srcs)) / w.sum() ** 2)
            else:
                var.append(_face_offset_variance(face, cloud, sigma_n(face), x))
        n_inv = np.linalg.inv(np.array([faces[target.face_names[f]].normal for f in fidx]))
        out.append(np.sqrt(np.trace(n_inv @ np.diag(var) @ n_inv.T)))
    return np.array(out)


def test_noisy_vertices_within_bound_from_noise_model(noisy):
    sigma = _predicted_vertex_sigma(noisy)
    err = np.linalg.norm(noisy.calibration.vertices_camera - noisy.vertices_camera_true, axis=1)
    assert np.all(err < K_SIGMA * sigma), f"errors {err * 1e3} mm vs bounds {K_SIGMA * sigma * 1e3} mm"
    # and the prediction is not vacuous: the errors use a fair share of it
    assert np.sqrt(np.mean(err**2)) > 0.1 * np.sqrt(np.mean(sigma**2))


def test_noisy_transform_within_bound_from_noise_model(noisy):
    cfg = noisy.config
    sigma_v = _predicted_vertex_sigma(noisy) / np.sqrt(3)  # per axis
    sigma_p = np.hypot(cfg.robot_errors.touch_sigma_m, cfg.robot_errors.repeatability_sigma_m)
    sigma = float(np.sqrt(sigma_p**2 + np.mean(sigma_v**2)))  # per axis, per point pair
    touched = noisy.touch.touched_base
    q = touched - touched.mean(axis=0)
    n = len(q)
    # Rotation information: the smallest eigenvalue of sum(|q|^2 I - q q^T).
    mu = np.linalg.eigvalsh(np.sum(q**2) * np.eye(3) - q.T @ q)[0]
    rot_bound = K_SIGMA * np.sqrt(3 * sigma**2 / mu)
    e_rot = np.radians(noisy.errors["rotation_error_deg"])
    assert e_rot < rot_bound
    truth_base = calib.apply_transform(noisy.base_from_camera_true, noisy.vertices_camera_true)
    mapped = calib.apply_transform(noisy.calibration.base_from_camera, noisy.vertices_camera_true)
    lever = np.linalg.norm(truth_base - touched.mean(axis=0), axis=1)
    bound = K_SIGMA * np.sqrt(3 * sigma**2 / n + 3 * sigma**2 * lever**2 / mu)
    assert np.all(np.linalg.norm(mapped - truth_base, axis=1) < bound)


def test_same_seed_same_numbers():
    """The twin is a function of its config (what tests/_twin_cache.py relies on to run each case once), on the smallest
    case with every random stream: touch and robot errors, sensor noise (a single raw Kinect frame) and the calibrator's
    RANSAC. A fresh run repeats the session's shared one (tests/test_planes_backends.py's) bit for bit; another seed
    draws other touches and another cloud."""
    config = TwinConfig(camera="kinect360", seed=4, fusion=False)
    a, b = twin_run(config), run_twin(config)
    np.testing.assert_array_equal(a.calibration.base_from_camera, b.calibration.base_from_camera)
    np.testing.assert_array_equal(a.touch.touched_base, b.touch.touched_base)
    np.testing.assert_array_equal(a.capture.cloud_camera, b.capture.cloud_camera)
    assert a.errors == b.errors
    _, c = cell_run(replace(config, seed=6, unseen_poses=0))
    assert not np.array_equal(a.touch.touched_base, c.touch.touched_base)
    assert a.capture.cloud_camera.shape != c.capture.cloud_camera.shape or not np.array_equal(a.capture.cloud_camera, c.capture.cloud_camera)


def test_demo_cli_files_and_calibrate_reproduce_the_matrix(tmp_path):
    """(Without its recording, which no check here reads: tests/test_cli_polish.py checks the demo writes it.)"""
    run = demo_run("--camera", "zivid-one-plus-m", "--seed", "2")
    assert run.code == 0, run.err
    out, printed = run.folder, run.out
    assert "rotation of base_from_camera" in printed and "camera origin position" in printed
    for name in ("points.txt", "cloud.ply", "base_from_camera.txt", "report.json"):
        assert (out / name).is_file(), name
    assert not [p for p in out.iterdir() if p.name.startswith(".cubecal-partial")]
    report = json.loads((out / "report.json").read_text())
    for key in ("camera", "seed", "rotation_error_deg", "translation_error_mm", "vertex_rms_mm", "base_from_camera_true", "base_from_camera_estimate", "capture_joints_rad"):
        assert key in report, key
    assert np.array(report["base_from_camera_true"]).shape == (4, 4)
    demo_matrix = np.loadtxt(out / "base_from_camera.txt")
    np.testing.assert_allclose(demo_matrix, report["base_from_camera_estimate"], atol=1e-9)
    # The real-data path on the demo's files gives the demo's matrix.
    m = tmp_path / "m.txt"
    assert main(["calibrate", "--points", str(out / "points.txt"), "--cloud", str(out / "cloud.ply"), "--out", str(m), "--seed", "2"]) == 0
    np.testing.assert_allclose(np.loadtxt(m), demo_matrix, atol=1e-9)
    # The truth in the report is the truth: the camera pose from pinocchio's forward kinematics at the reported
    # capture joints (pybullet's link state gave the twin's), and the report's errors recomputed against it.
    from scipy.spatial.transform import Rotation

    from robots import load_robot

    base_from_camera_fk = load_robot("lrmate200id").fk(np.array(report["capture_joints_rad"]), "camera_optical", reference="base")
    true_mm, estimate_mm = np.array(report["base_from_camera_true"]), np.array(report["base_from_camera_estimate"])
    np.testing.assert_allclose(true_mm[:3, :3], base_from_camera_fk[:3, :3], atol=ATOL_ENGINES_ROTATION)
    np.testing.assert_allclose(true_mm[:3, 3] * 1e-3, base_from_camera_fk[:3, 3], atol=ATOL_ENGINES_M)
    rotation_deg = np.degrees(Rotation.from_matrix(base_from_camera_fk[:3, :3].T @ estimate_mm[:3, :3]).magnitude())
    assert report["rotation_error_deg"] == pytest.approx(rotation_deg, abs=ATOL_ERROR_DEG)
    assert report["translation_error_mm"] == pytest.approx(np.linalg.norm(estimate_mm[:3, 3] * 1e-3 - base_from_camera_fk[:3, 3]) * 1e3, abs=ATOL_ERROR_MM)
    # Mapping errors by brute force over the README's work volume: 400 x 400 x 300 mm from the table up, centred
    # on the target (its frame's origin, the back-bottom corner, at the default placement: the footprint's
    # centre (0.50, -0.10) m minus the 30 mm half footprint turned by the yaw 112.5 deg), 5 x 5 x 4 points.
    yaw = np.radians(112.5)
    half_footprint = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]) @ [0.030, 0.030]
    centre_x, centre_y = np.array([0.50, -0.10]) - half_footprint
    table_z = -0.330  # the table top is the world's z = 0, and base is base_link raised 0.330 m
    grid = [(x, y, table_z + z) for x in centre_x + np.linspace(-0.2, 0.2, 5) for y in centre_y + np.linspace(-0.2, 0.2, 5) for z in np.linspace(0.0, 0.3, 4)]
    grid_base = np.array(grid)
    camera_from_base_fk = np.linalg.inv(base_from_camera_fk)
    grid_camera = grid_base @ camera_from_base_fk[:3, :3].T + camera_from_base_fk[:3, 3]
    mapped = grid_camera @ estimate_mm[:3, :3].T + estimate_mm[:3, 3] * 1e-3
    d_mm = np.linalg.norm(mapped - grid_base, axis=1) * 1e3
    assert report["work_volume_mapping_error_rms_mm"] == pytest.approx(np.sqrt(np.mean(d_mm**2)), abs=ATOL_ERROR_MM)
    assert report["work_volume_mapping_error_max_mm"] == pytest.approx(d_mm.max(), abs=ATOL_ERROR_MM)


def test_recording_holds_every_step():
    """On the noise-free Kinect demo's recording, the one tests/test_teaching.py reads (tests/_twin_cache.py)."""
    import rerun as rr

    run = demo_run(*NOISE_FREE_KINECT_DEMO, record=True)
    assert run.code == 0, run.err
    out = run.folder
    store = rr.chunk.RrdReader(out / "recording.rrd").store()
    paths = set(store.schema().entity_paths())
    expected = {
        "/world/robot/link_2", "/world/robot/link_3", "/world/robot/torch_tip",  # the robot's links
        "/world/camera_true", "/world/camera_true/image", "/world/camera_true/image/depth", "/world/camera_true/cloud",  # frustum, depth, cloud
        "/world/camera_true/vertices_detected", "/world/touched", "/world/camera_estimated", "/world/vertex_errors_x100",
    }
    missing = {p for p in expected if p not in paths and p.lstrip("/") not in paths}
    assert not missing, f"missing entities {missing}; have {sorted(paths)}"
    planes = [p for p in paths if "/world/camera_true/planes/" in ("/" + p.lstrip("/"))]
    assert len(planes) >= 9


def test_o3d_render_agrees_with_pybullet_rays():
    from robots import load_robot

    target = calib.load_target()
    with Scene(load_robot("lrmate200id"), target) as scene:
        scene.set_joints(resolve_cell(TwinConfig()).capture_joints_rad)
        world_from_camera = scene.world_from_link("camera_optical")
        prof = get_profile("kinect360")
        d_o3d, b_o3d = render_depth_o3d(scene, np.linalg.inv(world_from_camera), prof.intrinsics, max_range_m=prof.max_range_m)
        d_pb, b_pb = render_depth(scene.client, world_from_camera, prof.intrinsics, max_range_m=prof.max_range_m)
        on_target = (b_o3d == scene.target_id) & (b_pb == scene.target_id)
        assert on_target.sum() > 0.99 * (b_pb == scene.target_id).sum()
        assert np.abs(d_o3d - d_pb)[on_target].max() < 2e-6  # float32 ray caster vs double pybullet


def test_target_mesh_is_the_union_of_cubes():
    target = calib.load_target()
    v, t = target_mesh(target)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    volume = np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    assert volume == pytest.approx(sum(cu.edge_m**3 for cu in target.cubes), rel=1e-12)
    # every vertex of the target is a vertex of the mesh
    d = np.linalg.norm(target.vertices_target[:, None] - v[None], axis=2).min(axis=1)
    assert d.max() < 1e-12


def test_kinect_scan_calibrates_within_its_correlated_error_budget():
    """A KinectFusion scan with every error on: the vertex errors stay within what the model's correlated errors allow."""
    result = twin_run(TwinConfig(camera="kinect360", seed=4))  # shared with tests/test_planes_backends.py
    cap = result.capture
    # A fused scan (through the session capture cache, which keeps its cloud, normals and statistics, not the fusion object).
    assert cap.normals_camera is not None and cap.stats["frames"] == TwinConfig().scan.frames
    s = cap.profile.sensor
    z = float(np.mean(result.vertices_camera_true[:, 2]))
    depth_per_px = z**2 / (cap.profile.intrinsics.fx_px * s.baseline_m)
    # Per-capture errors: the disparity field (all terms, at most 1 in size over the target), the apparent pose
    # error at the target's distance, and the fusion drift the scan reports.
    sigma = np.sqrt(depth_per_px**2 * np.sum(np.square(s.distortion_sigma_px)) + (s.pose_sigma_rad * z) ** 2 + s.pose_sigma_m**2)
    err = np.linalg.norm(result.calibration.vertices_camera - result.vertices_camera_true, axis=1)
    # One capture is one draw of its correlated errors, which move every vertex nearly alike: the vertex errors'
    # RMS is one draw of a 3D error of total sigma (above), and it exceeds K_ONE_DRAW sigma with probability
    # below 0.3 % (the worst case, all of it along one axis). This seed's scan measured 1.91 mm against 1.42 mm.
    assert np.sqrt(np.mean(err**2)) < K_ONE_DRAW * sigma
    # The calibrator's own predicted error at the working point (the target's depth on the optical axis, from
    # the residuals and the profile's capture prior) bounds the true mapping error at the target the same way
    # (measured 2.02 mm against a predicted 1.79 mm).
    predicted_m = result.calibration.uncertainty.working_point_sigma_m
    assert result.errors["target_mapping_error_max_mm"] * 1e-3 < K_ONE_DRAW * predicted_m


def test_capture_command_writes_cloud_depth_and_truth(tmp_path, capsys):
    import json

    out = tmp_path / "c.ply"
    depth = tmp_path / "d.png"
    truth = tmp_path / "t.json"
    assert main(["capture", "--camera", "kinect360", "--no-fusion", "--out", str(out), "--depth-out", str(depth), "--truth-out", str(truth), "--seed", "3"]) == 0
    doc = json.loads(truth.read_text())
    for key in ("base_from_camera", "vertices_camera_m", "intrinsics", "baseline_m"):
        assert key in doc
    assert set(doc["intrinsics"]) >= {"fx_px", "fy_px", "cx_px", "cy_px", "width_px", "height_px"}
    assert np.array(doc["vertices_camera_m"]).shape == (15, 3)
    intr = json.loads(depth.with_suffix(".json").read_text())
    from calib import o3d

    img = np.asarray(o3d.io.read_image(str(depth)))
    assert img.dtype == np.uint16 and img.shape == (intr["height"], intr["width"])
    cloud = calib.read_cloud(out)
    # the PNG holds the same frame, in counts of depth_scale (0 = no data)
    assert np.count_nonzero(img) == len(cloud)
    assert abs(np.median(img[img > 0]) * intr["depth_scale"] - np.median(cloud[:, 2])) < intr["depth_scale"]
    # refuses to overwrite without --force
    assert main(["capture", "--camera", "kinect360", "--no-fusion", "--out", str(out)]) == 2


def test_capture_command_says_when_its_scan_grew_and_by_which_limit(tmp_path, capsys, monkeypatch):
    """A scan that grows (its first frame noisier than its ``noisy_above``) is reported with its planned length, the noise
    its first frame measured and the scan's own limit: a limit set low here, so that a datasheet-noise scan of 3 frames grows to 4."""
    import sim.twin.capture as twin_capture

    real = twin_capture.ScanOptions
    monkeypatch.setattr(twin_capture, "ScanOptions", lambda **kw: real(**kw, noisy_frames=4, noisy_above=0.05))  # what the command builds
    assert main(["capture", "--camera", "kinect360", "--frames", "3", "--out", str(tmp_path / "c.ply")]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("kinect360:"))
    assert "KinectFusion scan of 4 frames (not 3: the first frame was " in line and "beyond 0.05)" in line, line


def test_bench_prints_one_json_line_per_figure(capsys):
    """`cubecal bench --only sensor --repeats 1`: the benchmark runs and prints its figures (never asserted on their values)."""
    assert main(["bench", "--only", "sensor", "--repeats", "1"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert [r["name"] for r in rows] == ["sensor_zivid_fps", "sensor_kinect360_fps"]
    assert all(r["value"] > 0 and r["unit"] == "frames/s" and r["cores"] >= 1 for r in rows)


def test_bench_refuses_an_unknown_group(capsys):
    """`cubecal bench --only fusoin`: a one-line refusal naming the groups, exit 2, nothing run."""
    assert main(["bench", "--only", "fusoin"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "unknown group fusoin" in captured.err and "sensor, render, fusion, scale" in captured.err
