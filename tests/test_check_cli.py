"""``cubecal check`` on the example set (issue 31): a camera bumped by a known move is seen, with its size and direction; an
unmoved one holds; a lifted target is refused; the history CSV and its plot are written; bad input gets one line, exit 2,
and nothing written.

The bumped captures are the example cloud as the moved camera would see it: a camera whose mount became
``mount_from_camera @ move`` sees the unmoved world at ``inv(move) @ p`` for every point ``p`` of its old view. The
expectation is that move, known analytically.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import calib
from calib import o3d
from sim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"
JOINTS = str(EXAMPLES / "joints.txt")


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    """The example set calibrated as a forearm camera (its report, which check reads)."""
    d = tmp_path_factory.mktemp("check")
    code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--robot", "lrmate200id",
                 "--joints", JOINTS, "--camera-model", "zivid-one-plus-m", "--out", str(d / "base_from_camera.txt"),
                 "--mount-out", str(d / "mount_from_camera.txt"), "--report", str(d / "report.json")])
    assert code == 0
    return d


def _move(translation_mm, axis, angle_deg) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(np.radians(angle_deg) * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()
    m[:3, 3] = translation_mm
    return m


def _bumped_cloud(path: Path, move_mm: np.ndarray, *, lift_target_mm: float = 0.0, calibration: Path | None = None) -> Path:
    """The example cloud (mm) seen by a camera moved by ``move_mm`` (translation in mm); ``lift_target_mm``: the
    target's points (above the table, in the base frame of the calibration) lifted first, the table left."""
    pcd = o3d.io.read_point_cloud(str(EXAMPLES / "cloud_mm.ply"))
    p = np.asarray(pcd.points, float)
    if lift_target_mm:
        b = calib.read_matrix(calibration / "base_from_camera.txt")  # metres
        base = (p * 1e-3) @ b[:3, :3].T + b[:3, 3]
        target = calib.load_target(None)
        touched = calib.read_points(EXAMPLES / "points.txt")  # all 15 vertices, in order
        base_from_target = calib.rigid_transform_kabsch(target.vertices_target, touched)
        table_z = float(calib.apply_transform(base_from_target, np.array([[0.0, 0.0, target.bounds_m()[0][2]]]))[0, 2])
        up = base[:, 2] > table_z + 2e-3
        base[up, 2] += lift_target_mm * 1e-3
        p = ((base - b[:3, 3]) @ b[:3, :3]) * 1e3
    inv = np.linalg.inv(move_mm)
    pcd.points = o3d.utility.Vector3dVector(p @ inv[:3, :3].T + inv[:3, 3])
    o3d.io.write_point_cloud(str(path), pcd)
    return path


def _check(calibration: Path, cloud: Path, *extra: str) -> int:
    return main(["check", "--calibration", str(calibration / "report.json"), "--cloud", str(cloud), "--joints", JOINTS,
                 "--camera-model", "zivid-one-plus-m", *extra])


def test_an_unmoved_camera_holds_and_a_5_mm_bump_is_seen_with_its_size_and_direction(calibration: Path, tmp_path: Path, capsys) -> None:
    assert _check(calibration, EXAMPLES / "cloud_mm.ply", "--report", str(tmp_path / "same.json")) == 0
    same = json.loads((tmp_path / "same.json").read_text())["check"]
    assert same["verdict"] == "holds" and same["working_point_shift_mm"] < same["bound95_working_point_mm"]
    move = _move([3.0, -4.0, 0.0], [0, 0, 1], 0.0)  # 5 mm in the camera's image plane
    capsys.readouterr()
    code = _check(calibration, _bumped_cloud(tmp_path / "bumped.ply", move), "--report", str(tmp_path / "bumped.json"))
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("cubecal check: error: the camera moved") and len(err.strip().splitlines()) == 1
    d = json.loads((tmp_path / "bumped.json").read_text())["check"]
    mount = calib.read_matrix(calibration / "mount_from_camera.txt")
    expected_mount_mm = mount[:3, :3] @ move[:3, 3]  # the camera origin's move, in the mount frame
    got = np.array(d["move_translation_mount_mm"])
    assert d["verdict"] == "moved"
    assert np.linalg.norm(got - expected_mount_mm) < 0.05, (got, expected_mount_mm)  # the same cloud, moved: only rounding differs
    assert d["move_rotation_deg"] < 1e-3


def test_a_small_rotation_is_measured_as_the_rotation_it_is(calibration: Path, tmp_path: Path) -> None:
    move = _move([0.0, 0.0, 0.0], [1, 2, 0.5], 0.3)
    _check(calibration, _bumped_cloud(tmp_path / "turned.ply", move), "--report", str(tmp_path / "turned.json"))
    d = json.loads((tmp_path / "turned.json").read_text())["check"]
    assert d["verdict"] == "moved"
    assert d["move_rotation_deg"] == pytest.approx(0.3, abs=1e-3)
    r = np.array(d["move"])[:3, :3]
    assert np.allclose(r, move[:3, :3], atol=1e-5)


def test_a_lifted_target_is_refused_and_nothing_is_written(calibration: Path, tmp_path: Path, capsys) -> None:
    cloud = _bumped_cloud(tmp_path / "lifted.ply", np.eye(4), lift_target_mm=10.0, calibration=calibration)
    capsys.readouterr()
    code = _check(calibration, cloud, "--report", str(tmp_path / "lifted.json"), "--history", str(tmp_path / "h.csv"))
    err = capsys.readouterr().err
    assert code == 2 and "the target looks moved" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "lifted.json").exists() and not (tmp_path / "h.csv").exists()


def test_the_history_gets_a_row_per_check_and_its_plot_is_a_png(calibration: Path, tmp_path: Path) -> None:
    history = tmp_path / "history.csv"
    bumped = _bumped_cloud(tmp_path / "b.ply", _move([0.0, 0.0, 2.0], [0, 0, 1], 0.0))
    assert _check(calibration, EXAMPLES / "cloud_mm.ply", "--history", str(history)) == 0
    code = _check(calibration, bumped, "--history", str(history))
    with open(history, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["verdict"] for r in rows] == ["holds", "moved" if code == 2 else "holds"]
    assert float(rows[1]["move_translation_mm"]) == pytest.approx(2.0, abs=0.05)
    assert float(rows[0]["bound_working_point_mm"]) > 0 and rows[0]["calibration_uncertainty"] == "included"
    assert main(["check", "--plot", str(history)]) == 0
    png = history.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert calib.file_owner(history) == "cubecal check"


@pytest.mark.parametrize("case", ["foreign history", "not a report", "plot with inputs", "no camera model", "no cloud", "bad level"])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(case: str, calibration: Path, tmp_path: Path, capsys) -> None:
    history = tmp_path / "mine.csv"
    history.write_text("my,own,file\n1,2,3\n")
    before = history.read_bytes()
    argv = {"foreign history": ["check", "--calibration", str(calibration / "report.json"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--joints", JOINTS,
                                "--camera-model", "zivid-one-plus-m", "--history", str(history)],
            "not a report": ["check", "--calibration", str(EXAMPLES / "truth.json"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--joints", JOINTS,
                             "--camera-model", "zivid-one-plus-m"],
            "plot with inputs": ["check", "--plot", str(history), "--cloud", str(EXAMPLES / "cloud_mm.ply")],
            "no camera model": ["check", "--calibration", str(calibration / "report.json"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--joints", JOINTS],
            "no cloud": ["check", "--calibration", str(calibration / "report.json"), "--joints", JOINTS, "--camera-model", "zivid-one-plus-m"],
            "bad level": ["check", "--calibration", str(calibration / "report.json"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--joints", JOINTS,
                          "--camera-model", "zivid-one-plus-m", "--level", "95"]}[case]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cubecal check: error: ") and "Traceback" not in err[0], err
    assert history.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.csv"]
