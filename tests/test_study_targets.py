"""``--target`` reaches every study and ``cubecal make-examples``: a generated staircase (11 vertices) runs through the
paper's studies, the plane-detection trial, the trust draws and the example set, and a missing file is refused before
anything is written."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import calib
from calib.target import design_target
from sim.cli import main


@pytest.fixture(scope="module")
def staircase(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("target") / "staircase.json"
    path.write_text(json.dumps(design_target("staircase", (60, 45, 30))))
    return path


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_paper_studies_run_on_another_target(tmp_path: Path, staircase: Path, capfd) -> None:
    n = calib.load_target(staircase).n_vertices
    assert n == 11  # podium 15, staircase 11: a count the default target cannot give
    ids = {str(v) for v in range(1, n + 1)}

    assert main(["study", "camera-repeatability", "--camera", "zivid-one-plus-m", "--captures", "2", "--target", str(staircase),
                 "--out", str(tmp_path / "cr")]) == 0
    rows = _rows(tmp_path / "cr" / "camera_repeatability.csv")
    assert len(rows) == n and {r["vertex"] for r in rows} == ids  # one pair of captures, every vertex of the staircase
    assert all(0.0 < float(r["distance_mm"]) < 1.0 for r in rows)

    assert main(["study", "robot-repeatability", "--repetitions", "3", "--target", str(staircase), "--out", str(tmp_path / "rr")]) == 0
    rows = _rows(tmp_path / "rr" / "robot_repeatability.csv")
    assert len(rows) == 3 * n and {r["vertex"] for r in rows} == ids  # C(3, 2) replays x 11 points
    assert f"replays of {n} taught points" in capfd.readouterr().out

    assert main(["study", "calibration-error", "--camera", "zivid-one-plus-m", "--target", str(staircase), "--out", str(tmp_path / "ce")]) == 0
    rows = _rows(tmp_path / "ce" / "calibration_error.csv")
    assert {r["vertex"] for r in rows} == ids
    out = capfd.readouterr().out
    assert f"{n} points" in out and f"target: {staircase}" in out


def test_a_plane_detection_cell_on_another_target(staircase: Path) -> None:
    from sim.studies.planes import plane_detection_trial

    rows = plane_detection_trial({"camera": "zivid-one-plus-m", "noise_scale": 1.0, "trial": 0, "seed": 3, "target": str(staircase)})
    assert [r["detector"] for r in rows] == list(calib.DETECTORS)
    ransac = rows[0]
    assert ransac["status"] == "ok" and ransac["vertices_used"] == 11
    assert ransac["work_volume_mapping_error_rms_mm"] < 1.0  # the Zivid's staircase, every error source on


def test_the_trust_draws_follow_the_target() -> None:
    from sim.studies.trust import draw_trial

    for t in range(20):
        default = draw_trial(0, t)
        same = draw_trial(0, t, target_vertices=15)
        assert same == default  # the three cubes' draws are those of the studies written before --target
        other = draw_trial(0, t, target="s.json", target_vertices=11)
        assert other["cell"]["target"] == "s.json" and 9 <= other["cell"]["vertices"] <= 11
        if other["vertex_ids"] is not None:
            assert len(other["vertex_ids"]) == other["cell"]["vertices"] and set(other["vertex_ids"]) <= set(range(1, 12))


def test_the_example_set_of_another_target_calibrates_with_it(tmp_path: Path, staircase: Path, capfd) -> None:
    ex = tmp_path / "ex"
    assert main(["make-examples", "--target", str(staircase), "--out", str(ex)]) == 0
    truth = json.loads((ex / "truth.json").read_text())
    assert truth["target"] == str(staircase)
    assert len(calib.read_points(ex / "points.txt")) == 11
    assert main(["calibrate", "--points", str(ex / "points.txt"), "--cloud", str(ex / "cloud_mm.ply"), "--target", str(staircase),
                 "--out", str(tmp_path / "cal.txt")]) == 0
    estimate, true = np.loadtxt(tmp_path / "cal.txt"), np.array(truth["base_from_camera"])  # translations in mm
    rotation_deg = np.degrees(np.arccos(np.clip((np.trace(estimate[:3, :3].T @ true[:3, :3]) - 1) / 2, -1, 1)))
    assert rotation_deg < 0.2 and np.linalg.norm(estimate[:3, 3] - true[:3, 3]) < 3.0
    # The three cubes' calibrator on the staircase's files: refused, not a wrong matrix.
    assert main(["calibrate", "--points", str(ex / "points.txt"), "--cloud", str(ex / "cloud_mm.ply"), "--out", str(tmp_path / "cal3.txt")]) == 2
    assert not (tmp_path / "cal3.txt").exists()


@pytest.mark.parametrize("argv", [
    ["study", "robot-repeatability"],
    ["study", "error-budget", "--camera", "kinect360"],
    ["study", "trust", "--trials", "2"],
    ["study", "efficiency", "--trials", "2"],
    ["study", "plane-detection", "--trials", "1"],
    ["make-examples"],
])
def test_a_missing_target_is_refused_before_anything_is_written(tmp_path: Path, argv: list[str], capfd) -> None:
    out = tmp_path / "out"
    assert main([*argv, "--target", str(tmp_path / "nope.json"), "--out", str(out)]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.json" in err[0] and "not found" in err[0]
    assert not out.exists()
