"""The wrong ``--camera-model``: a Zivid cloud calibrated with the Kinect's datasheet is warned about, not silently bounded as a Kinect.

The cloud's own faces say how noisy it is: the example's Zivid cloud fits at about 1 x the Zivid datasheet's point
noise (README, "Calibrating a real cell"), so against the Kinect's it is several times quieter.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import calib
from sim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"


@pytest.mark.parametrize("camera, warned", [("kinect360", True), ("zivid-one-plus-m", False)])
def test_a_cloud_far_quieter_than_its_datasheet_is_named(camera: str, warned: bool, tmp_path: Path, capfd) -> None:
    code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(tmp_path / "m.txt"),
                 "--camera-model", camera])
    err = capfd.readouterr().err
    assert code == 0
    assert ("is --camera-model the camera that took this cloud?" in err) is warned, err


def test_the_doubt_rule() -> None:
    assert calib.camera_model_doubt(0.28, "kinect360") is not None
    assert calib.camera_model_doubt(0.99, "zivid-one-plus-m") is None
    assert calib.camera_model_doubt(None, "kinect360") is None and calib.camera_model_doubt(float("nan"), "kinect360") is None
