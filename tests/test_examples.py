"""The committed example set (``assets/examples``): the README's calibrate -> verify -> transform flow on it, checked against its truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"
FILES = ("points.txt", "cloud_mm.ply", "depth.png", "depth.json", "joints.txt", "truth.json")
# The calibration's error at the target may reach this many of its predicted sigmas (3-D, chi(3): P(> 3 sigma) < 2 %).
SIGMAS_ALLOWED = 3.0


def _truth() -> np.ndarray:
    m = np.array(json.loads((EXAMPLES / "truth.json").read_text())["base_from_camera"], float)
    m[:3, 3] *= 1e-3
    return m


def _prior_args() -> list[str]:
    return ["--camera-model", "zivid-one-plus-m"]  # the README's command: the camera's datasheet


def test_the_example_set_is_complete_and_small() -> None:
    sizes = {name: (EXAMPLES / name).stat().st_size for name in FILES}
    assert all(v > 0 for v in sizes.values())
    assert sum(sizes.values()) < 8_000_000, sizes


@pytest.mark.parametrize(("cloud", "ransac"), [("cloud_mm.ply", "numpy"), ("depth.png", "numpy"), ("cloud_mm.ply", "open3d")])
def test_calibrate_on_the_examples_recovers_their_truth(tmp_path: Path, capfd, cloud: str, ransac: str) -> None:
    out, report = tmp_path / "base_from_camera.txt", tmp_path / "report.json"
    code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / cloud), "--out", str(out), "--report", str(report),
                 "--format", "json,yaml,urdf", "--ransac", ransac, *_prior_args()])
    stdout, err = capfd.readouterr()
    assert code == 0, err
    rep = json.loads(report.read_text())
    assert rep["cloud_units"] == ("mm" if cloud.endswith(".ply") else "m")
    assert rep["ransac"] == ransac
    estimate, truth = calib.read_matrix(out), _truth()
    u = rep["uncertainty"]
    work = [[0.0, 0.0, u["working_distance_mm"] * 1e-3]]
    error_mm = np.linalg.norm(calib.apply_transform(estimate, work) - calib.apply_transform(truth, work)) * 1e3
    assert error_mm < SIGMAS_ALLOWED * u["predicted_error_at_working_distance_mm"], (error_mm, u)


def test_verify_and_transform_on_the_examples(tmp_path: Path, capfd) -> None:
    truth = _truth()
    calib.write_matrix(tmp_path / "truth.txt", truth)
    code = main(["verify", "--matrix", str(tmp_path / "truth.txt"), "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / "cloud_mm.ply"),
                 "--report", str(tmp_path / "verify.json")])
    _, err = capfd.readouterr()
    assert code == 0, err
    rep = json.loads((tmp_path / "verify.json").read_text())
    assert rep["verdict"] == "ok" and len(rep["points"]) == 15
    code = main(["transform", "--matrix", str(tmp_path / "truth.txt"), str(EXAMPLES / "cloud_mm.ply"), str(tmp_path / "cloud_base_mm.ply")])
    _, err = capfd.readouterr()
    assert code == 0, err
    from calib import o3d

    before = np.asarray(o3d.io.read_point_cloud(str(EXAMPLES / "cloud_mm.ply")).points)
    after = np.asarray(o3d.io.read_point_cloud(str(tmp_path / "cloud_base_mm.ply")).points)
    np.testing.assert_allclose(after * 1e-3, calib.apply_transform(truth, before * 1e-3), atol=1e-6)  # float32 file: 0.06 um at 1 m


def test_the_examples_are_made_again_identically(tmp_path: Path) -> None:
    from sim.twin.examples import write_examples

    write_examples(tmp_path)
    for name in ("points.txt", "depth.json", "joints.txt", "truth.json", "depth.png", "cloud_mm.ply"):
        assert (tmp_path / name).read_bytes() == (EXAMPLES / name).read_bytes(), name
