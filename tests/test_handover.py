"""The files a simulated cell hands over (``sim.write_cell_files``) and the pytest fixture built on it (``twin_cell``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import calib
import sim
from sim.twin.handover import CELL_FILE_NAMES
from robots import load_robot

#: pinocchio's FK against the twin's truth, which comes from pybullet's link state in single precision (tests/test_twin.py).
ENGINE_ATOL_M = 1e-6
ENGINE_ATOL_RAD = 5e-6
#: points.txt holds mm with 6 decimals.
POINTS_FILE_ATOL_M = 1e-9
#: A noise-free cell calibrates to the truth within this (README: 0.00004 deg and 0.0002 mm).
NOISE_FREE_ATOL_M = 1e-5
NOISE_FREE_ATOL_DEG = 1e-3


def test_the_files_hold_what_the_cell_made_and_the_truth_is_the_kinematics(twin_cell) -> None:
    cell = twin_cell(seed=4)
    assert sorted(p.name for p in cell.folder.iterdir()) == sorted(CELL_FILE_NAMES)
    assert np.allclose(calib.read_points(cell.points), cell.simulated.touch.touched_base, atol=POINTS_FILE_ATOL_M, rtol=0)
    assert np.array_equal(calib.read_cloud(cell.cloud), cell.simulated.capture.cloud_camera.astype(np.float64))
    joints_deg = np.loadtxt(cell.joints)
    assert joints_deg.shape == (6,)
    assert np.allclose(np.radians(joints_deg), cell.capture_joints_rad, atol=1e-12, rtol=0)
    fanuc = [line for line in cell.joints.read_text().splitlines() if line.startswith("# FANUC")]
    assert len(fanuc) == 1
    # The truth is the camera pose by pinocchio at the joints the file states, not the twin's own pybullet pose.
    base_from_camera_fk = load_robot("lrmate200id").fk(np.radians(joints_deg), "camera_optical", reference="base")
    truth = json.loads(cell.truth.read_text())
    m = np.array(truth["base_from_camera"])
    m[:3, 3] *= 1e-3
    assert np.allclose(m, cell.base_from_camera_true, atol=1e-12, rtol=0)
    assert np.allclose(m[:3, 3], base_from_camera_fk[:3, 3], atol=ENGINE_ATOL_M, rtol=0)
    assert calib.rotation_angle_rad(m[:3, :3].T @ base_from_camera_fk[:3, :3]) < ENGINE_ATOL_RAD
    # The true vertices are the target's, moved by a rigid motion: their distances are the target's.
    v = np.array(truth["vertices_camera_m"])
    target = calib.load_target()
    d = lambda x: np.linalg.norm(x[:, None] - x[None], axis=-1)  # noqa: E731
    assert np.allclose(d(v), d(target.vertices_target), atol=1e-12, rtol=0)


def test_the_same_seed_gives_the_same_files_and_another_seed_others(twin_cell) -> None:
    a, b, c = twin_cell(seed=5), twin_cell(seed=5), twin_cell(seed=6)
    for name in ("points", "cloud", "joints", "truth"):
        assert getattr(a, name).read_bytes() == getattr(b, name).read_bytes(), name
    assert a.points.read_bytes() != c.points.read_bytes()


def test_calibrate_files_on_a_noise_free_cell_recovers_the_truth(twin_cell) -> None:
    cell = twin_cell(seed=0, noise=False)
    result = calib.calibrate_files(cell.points, cell.cloud)
    assert result.verdict == "ok"
    estimate = result.calibration.base_from_camera
    assert np.linalg.norm(estimate[:3, 3] - cell.base_from_camera_true[:3, 3]) < NOISE_FREE_ATOL_M
    assert np.degrees(calib.rotation_angle_rad(estimate[:3, :3].T @ cell.base_from_camera_true[:3, :3])) < NOISE_FREE_ATOL_DEG


def test_existing_files_are_never_replaced(tmp_path: Path) -> None:
    (tmp_path / "points.txt").write_text("mine\n")
    with pytest.raises(FileExistsError, match="already holds points.txt"):
        sim.write_cell_files(sim.TwinConfig(), tmp_path)
    assert (tmp_path / "points.txt").read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["points.txt"]
