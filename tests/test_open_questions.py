"""The studies of the paper's open questions, small: ``cubecal study plane-detection`` and ``cubecal study target-design``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main


def test_a_plane_detection_trial_runs_every_detector_on_the_same_cloud() -> None:
    """One Zivid cell: a row per detector, each finding the nine faces the camera sees, and the vertices' errors within
    what the Zivid's noise allows (its vertices land within 0.1 mm at the datasheet's noise: README demo table)."""
    from sim.studies.planes import plane_detection_trial
    from sim.sweeps.sweep import trial_seed

    rows = plane_detection_trial({"camera": "zivid-one-plus-m", "noise_scale": 1.0, "trial": 0, "seed": trial_seed(0, 0)})
    assert [r["detector"] for r in rows] == list(calib.DETECTORS)
    for r in rows:
        assert r["status"] == "ok", r
        assert r["faces_found"] == 9 and r["vertices_used"] == 15
        assert r["vertex_detection_error_rms_mm"] < 0.1 and r["work_volume_mapping_error_rms_mm"] < 1.0
        assert r["time_s"] > 0


@pytest.mark.slow  # three detectors on twin scans
def test_plane_detection_study_writes_its_table(tmp_path: Path, capfd) -> None:
    out = tmp_path / "pd"
    assert main(["study", "plane-detection", "--trials", "1", "--noise-scales", "1", "--out", str(out)]) == 0
    printed = capfd.readouterr().out
    with open(out / "plane_detection.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * len(calib.DETECTORS)  # two cameras, one trial, one noise scale
    assert set(rows[0]) >= {"detector", "camera", "noise_scale", "trial", "faces_found", "vertex_detection_error_rms_mm",
                            "work_volume_mapping_error_rms_mm", "time_s", "status"}
    assert (out / "plane_detection.png").stat().st_size > 10_000
    table = json.loads((out / "summary.json").read_text())["table"]
    assert len(table) == 2 * len(calib.DETECTORS) and "hough" in printed
    assert main(["study", "plane-detection", "--noise-scales", "0,1", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_target_design_study_on_one_design(tmp_path: Path) -> None:
    """The staircase of three cubes on the Zivid: written, drawn, checked and calibrated in one trial."""
    from sim.studies.designs import run_target_design

    res = run_target_design(tmp_path / "td", trials=1, families=("staircase", "tower"), cubes=(3,), cameras=("zivid-one-plus-m",), progress=False)
    by_design = {s["design"]: s for s in res["summary"]}
    stair, tower = by_design["staircase-3"], by_design["tower-3"]
    assert stair["status"] == "ok" and stair["calibrated"] == 1 and stair["vertices"] == 11 and stair["faces_seen"] == 9
    assert 0 < stair["work_volume_rms_median_mm"] < 1.0
    assert tower["status"].startswith("not usable: the piece looks the same turned") and tower["trials"] == 0
    for name in ("staircase-3", "tower-3"):
        assert calib.load_target(tmp_path / "td" / "designs" / f"{name}.json").n_vertices >= 6
        assert (tmp_path / "td" / "designs" / f"{name}.png").stat().st_size > 10_000
    with open(tmp_path / "td" / "target_design.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["design"] for r in rows} == {"staircase-3", "tower-3"}
    assert np.isfinite(float(rows[0]["work_volume_rms_p10_mm"]))
