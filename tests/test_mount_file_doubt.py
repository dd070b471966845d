"""A mount file given to ``camera-pose`` or ``verify`` is compared with the arm's nominal mount.

An inverted ``mount_from_camera`` (``camera_from_mount``, as another tool may export it) puts every camera pose
made from it in the wrong place: refused, naming the inversion. A mount merely far from the nominal one (another
bracket) is used, with a warning. The expectation is independent: the nominal mount is the URDF's, read by
pinocchio-checked numpy kinematics (tests/test_joint_readings.py checks it against pinocchio).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import calib
from robots import load_robot
from sim.cli import main

from _refusal import assert_refusal  # noqa: E402

JOINTS = "11,-22,-15,0,10,0"


def _nominal() -> np.ndarray:
    arm = calib.UrdfArm.from_urdf(load_robot("lrmate200id").urdf_path)
    return calib.nominal_mount_from_urdf(arm, mount_link="link_3", camera_link="camera_optical").mount_from_camera


def _write_mm(path: Path, m: np.ndarray) -> Path:
    m = m.copy()
    m[:3, 3] *= 1e3
    np.savetxt(path, m)  # the user's own file: no header, translation in mm
    return path


def test_an_inverted_mount_file_is_refused(tmp_path: Path, capfd) -> None:
    path = _write_mm(tmp_path / "camera_from_mount.txt", calib.invert_transform(_nominal()))
    code = main(["camera-pose", "--mount", str(path), "--robot", "lrmate200id", "--joints", JOINTS, "--out", str(tmp_path / "pose.txt")])
    text = assert_refusal(capfd.readouterr().err, prog="cubecal camera-pose")
    assert code == 2 and "looks inverted" in text and not (tmp_path / "pose.txt").exists()


def test_a_mount_far_from_nominal_is_used_with_a_warning(tmp_path: Path, capfd) -> None:
    shifted = _nominal()
    shifted[0, 3] += 0.060
    path = _write_mm(tmp_path / "other_bracket.txt", shifted)
    code = main(["camera-pose", "--mount", str(path), "--robot", "lrmate200id", "--joints", JOINTS])
    err = capfd.readouterr().err
    assert code == 0 and "60 mm / 0.0 deg from the nominal mount" in err


def test_the_nominal_mount_itself_raises_no_doubt() -> None:
    arm = calib.UrdfArm.from_urdf(load_robot("lrmate200id").urdf_path)
    nominal = calib.nominal_mount_from_urdf(arm, mount_link="link_3", camera_link="camera_optical")
    assert calib.mount_file_doubt(nominal.mount_from_camera, nominal, what="m") == (None, None)
    assert calib.mount_file_doubt(np.eye(4), None, what="m") == (None, None)
