"""A cloud or touched points in the wrong frame are refused, not calibrated to a plausible-looking ``ok``.

- touched points exported in the camera frame, with the camera's own cloud: Kabsch gives the identity with
  residuals as small as a good calibration's; the verdict says the two are in one frame;
- a cloud already mapped to the robot's base frame (``cubecal transform``'s output), or in a z-backward
  camera frame: points behind the camera, which a depth camera never measures.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import calib
from calib import apply_transform, invert_transform
from sim.cli import main

from _refusal import assert_refusal  # noqa: E402
from _synthetic import SEED, synthetic_capture  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"


def test_points_in_the_camera_frame_are_refused(tmp_path: Path, capfd) -> None:
    touched_base, cloud_camera, base_from_camera = synthetic_capture(calib.load_target(), np.random.default_rng(SEED))
    calib.write_points(tmp_path / "points_base.txt", touched_base)
    calib.write_points(tmp_path / "points_camera.txt", apply_transform(invert_transform(base_from_camera), touched_base))
    np.save(tmp_path / "cloud.npy", cloud_camera)
    common = ["calibrate", "--cloud", str(tmp_path / "cloud.npy")]
    assert main(common + ["--points", str(tmp_path / "points_base.txt"), "--out", str(tmp_path / "good.txt")]) == 0
    capfd.readouterr()
    code = main(common + ["--points", str(tmp_path / "points_camera.txt"), "--out", str(tmp_path / "bad.txt"), "--report", str(tmp_path / "bad.json")])
    out, err = capfd.readouterr()
    text = assert_refusal(err)
    assert code == 2 and not (tmp_path / "bad.txt").exists() and not (tmp_path / "bad.json").exists()
    assert "the cloud and the touched points are in one frame" in text and "verdict: fail" in out


def test_a_cloud_in_the_base_frame_is_refused_before_detection(tmp_path: Path, capfd) -> None:
    """The example's cloud mapped to the base frame with its true base_from_camera: the table lies below the base's origin."""
    truth = json.loads((EXAMPLES / "truth.json").read_text())
    base_from_camera = np.array(truth["base_from_camera"], float)
    base_from_camera[:3, 3] *= 1e-3
    cloud = calib.load_cloud(EXAMPLES / "cloud_mm.ply").points_m
    np.save(tmp_path / "cloud_base.npy", apply_transform(base_from_camera, cloud))
    np.save(tmp_path / "cloud_gl.npy", cloud * [1.0, -1.0, -1.0])  # the same cloud in OpenGL's camera frame: y up, z backward
    for name, guess in (("cloud_base.npy", "already in the robot's base frame"), ("cloud_gl.npy", "z-backward camera frame")):
        code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(tmp_path / name), "--out", str(tmp_path / "m.txt")])
        text = assert_refusal(capfd.readouterr().err)
        assert code == 2 and not (tmp_path / "m.txt").exists()
        assert "behind the camera" in text.splitlines()[0] and guess in text, text


def test_the_same_frame_rule_leaves_a_real_camera_alone() -> None:
    """Its limits: the identity and a pose 5 mm / 0.5 deg from it are refused, 2 cm or 2 deg from it not (no camera sits that close to the base)."""
    assert calib.same_frame_reason(np.eye(4)) is not None
    near = calib.transform_from_rt(calib.matrix_from_rotvec([0.0, 0.0, np.radians(0.5)]), [0.005, 0.0, 0.0])
    assert calib.same_frame_reason(near) is not None
    assert calib.same_frame_reason(calib.transform_from_rt(np.eye(3), [0.02, 0.0, 0.0])) is None
    assert calib.same_frame_reason(calib.transform_from_rt(calib.matrix_from_rotvec([np.radians(2.0), 0.0, 0.0]), [0.0, 0.0, 0.0])) is None
