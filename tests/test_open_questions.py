"""The studies of the paper's open questions, small: ``cubecal study plane-detection`` and ``cubecal study target-design``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main

#: The pinned figures (tests/golden.json), as an independent reference: the default Zivid demo's errors.
GOLDEN = json.loads((Path(__file__).with_name("golden.json")).read_text())
#: Another seed's error against the pinned demo's: one draw of errors of the same size, a few times it at most.
K_DRAWS = 3.0
#: How far the three detectors' work-volume errors on one cloud may lie apart, as a fraction of the smallest.
DETECTORS_AGREE_FRACTION = 0.05  # measured: 0.7 % (seed trial_seed(0, 0))


def test_a_plane_detection_trial_runs_every_detector_on_the_same_cloud() -> None:
    """One Zivid cell: a row per detector, each finding the nine faces the camera sees, and the vertices' errors within
    what the Zivid's noise allows (its vertices land within 0.1 mm at the datasheet's noise: README demo table)."""
    from sim.studies.planes import plane_detection_trial
    from sim.sweeps.sweep import trial_seed

    rows = plane_detection_trial({"camera": "zivid-one-plus-m", "noise_scale": 1.0, "trial": 0, "seed": trial_seed(0, 0)})
    assert [r["detector"] for r in rows] == list(calib.DETECTORS)
    reference = GOLDEN["demo zivid-one-plus-m"]
    print("\n" + "; ".join(f"{r['detector']}: vertices {r['vertex_detection_error_rms_mm']:.4f} mm, work volume {r['work_volume_mapping_error_rms_mm']:.4f} mm" for r in rows))
    for r in rows:
        assert r["status"] == "ok", r
        assert r["faces_found"] == 9 and r["vertices_used"] == 15
        # Another seed of the pinned Zivid demo's cell (tests/golden.json): its vertex and work-volume errors are another draw
        # of the same errors, within K_DRAWS of the demo's.
        assert r["vertex_detection_error_rms_mm"] < K_DRAWS * reference["vertex_detection_error_rms_mm"], r
        assert r["work_volume_mapping_error_rms_mm"] < K_DRAWS * reference["work_volume_mapping_error_rms_mm"], r
        assert r["time_s"] > 0
    # The detectors find the same faces and refit each on all its points: they differ only in which edge points a face
    # keeps, a small part of the error they share (tests/test_plane_detectors.py: a tenth of the predicted error).
    errors = [r["work_volume_mapping_error_rms_mm"] for r in rows]
    assert max(errors) - min(errors) < DETECTORS_AGREE_FRACTION * min(errors), errors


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
    # Nine faces and 11 vertices of one design, on the Zivid: within K_DRAWS of the pinned three-cube demo's work-volume error.
    assert 0 < stair["work_volume_rms_median_mm"] < K_DRAWS * GOLDEN["demo zivid-one-plus-m"]["work_volume_mapping_error_rms_mm"], stair
    assert tower["status"].startswith("not usable: the piece looks the same turned") and tower["trials"] == 0
    for name in ("staircase-3", "tower-3"):
        assert calib.load_target(tmp_path / "td" / "designs" / f"{name}.json").n_vertices >= 6
        assert (tmp_path / "td" / "designs" / f"{name}.png").stat().st_size > 10_000
    with open(tmp_path / "td" / "target_design.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["design"] for r in rows} == {"staircase-3", "tower-3"}
    assert np.isfinite(float(rows[0]["work_volume_rms_p10_mm"]))
