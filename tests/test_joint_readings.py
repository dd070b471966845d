"""Joint angles checked against the arm: the solved mount_from_camera against the nominal mount, and the other readings.

On the example cell (assets/examples: the LR Mate's capture at FANUC degrees -9 -32 0 0 10 0). Independent
expectations: pinocchio's placement of camera_optical in link_3 (robots.Robot, another engine than calib.UrdfArm)
for the nominal mount and for a capture's own mount at other joints, the example's FANUC degrees converted by hand,
and the out folder's listing and hashes before and after a refusal.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import calib
from calib import NominalMount, check_nominal_mount, nominal_mount_from_urdf, read_nominal_mount
from robots import load_robot
from sim.cli import main

from _refusal import assert_refusal  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"
FANUC_DEG = np.array([-9.0, -32.0, 0.0, 0.0, 10.0, 0.0])  # assets/examples/joints.txt
#: numpy (calib.UrdfArm) against pinocchio, metres and rotation-matrix entries.
ATOL_NOMINAL = 1e-12
#: The example's calibration is the twin's, 0.71 mm and 0.045 deg from the truth (truth.json), which is the URDF's mount.
OK_DISTANCE_MM = 2.0
OK_ANGLE_DEG = 0.2
#: A distance the report gives against the same distance computed here (float rounding only), mm.
ATOL_REPORT_MM = 1e-6
#: Messages print distances with one decimal.
ATOL_MESSAGE_MM = 0.051


def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(camera origin distance mm, rotation angle deg) between two mounts (metres)."""
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1e3), float(np.degrees(calib.rotation_angle_rad(b[:3, :3].T @ a[:3, :3])))


def _mm_to_m(matrix_mm) -> np.ndarray:
    m = np.array(matrix_mm, float)
    m[:3, 3] *= 1e-3
    return m


def _listing(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _calibrate(out: Path, *argv: str, cloud: Path = EXAMPLES / "cloud_mm.ply") -> list[str]:
    return ["calibrate", "--points", str(EXAMPLES / "points.txt"), "--robot", "lrmate200id", "--out", str(out / "x.txt"), *argv] + (
        ["--cloud", str(cloud)] if "--captures" not in argv else [])


@pytest.fixture(scope="module")
def lrmate():
    robot = load_robot("lrmate200id")
    return robot, calib.UrdfArm.from_urdf(robot.urdf_path)


@pytest.fixture(scope="module")
def pinocchio_nominal(lrmate) -> np.ndarray:
    robot, _ = lrmate
    return robot.fk(np.zeros(6), "camera_optical", reference="link_3")


@pytest.fixture(scope="module")
def ok_run(tmp_path_factory):
    """One calibration with the right reading (joints.txt, FANUC degrees), with every output."""
    out = tmp_path_factory.mktemp("ok")
    code = main(_calibrate(out, "--joints", str(EXAMPLES / "joints.txt"), "--mount-out", str(out / "m.txt"), "--report", str(out / "r.json"),
                           "--format", "json,yaml,urdf"))
    return code, out, json.loads((out / "r.json").read_text())


# ---------------------------------------------------------------- the nominal mount


@pytest.mark.parametrize("robot_name, mount_link", [("lrmate200id", "link_3"), ("ur5", "forearm_link")])
def test_the_nominal_mount_from_the_urdf_is_pinocchios_placement(robot_name: str, mount_link: str) -> None:
    robot = load_robot(robot_name)
    arm = calib.UrdfArm.from_urdf(robot.urdf_path)
    nominal = nominal_mount_from_urdf(arm, mount_link=mount_link, camera_link="camera_optical")
    assert nominal is not None and nominal.source == "urdf" and mount_link in nominal.description
    q = np.random.default_rng(7).uniform(robot.lower_rad, robot.upper_rad)  # a fixed placement: the same at any joints
    expected = robot.fk(q, "camera_optical", reference=mount_link)
    assert np.max(np.abs(nominal.mount_from_camera - expected)) < ATOL_NOMINAL


def test_no_nominal_mount_where_the_urdf_does_not_fix_the_camera_to_the_mount_link(lrmate) -> None:
    _, arm = lrmate
    assert nominal_mount_from_urdf(arm, mount_link="link_2", camera_link="camera_optical") is None  # joint_3 moves between
    assert nominal_mount_from_urdf(arm, mount_link="link_3", camera_link="no_such_link") is None
    assert nominal_mount_from_urdf(arm, mount_link="link_3", camera_link="tool0") is None  # tool0 hangs on the wrist


def test_the_nominal_mount_file_reads_a_matrix_and_xyz_rpy(tmp_path: Path, pinocchio_nominal: np.ndarray) -> None:
    calib.write_mount_matrix(tmp_path / "nominal.txt", pinocchio_nominal, mount_link="link_3")
    matrix = read_nominal_mount(tmp_path / "nominal.txt")
    assert matrix.source == "file" and np.max(np.abs(matrix.mount_from_camera - pinocchio_nominal)) < ATOL_NOMINAL
    xyz_mm = pinocchio_nominal[:3, 3] * 1e3
    rpy_deg = np.degrees(calib.rpy_from_matrix(pinocchio_nominal[:3, :3]))
    (tmp_path / "rpy.txt").write_text("# x y z (mm) roll pitch yaw (deg), URDF fixed axes\n" + " ".join(f"{v:.15g}" for v in [*xyz_mm, *rpy_deg]) + "\n")
    line = read_nominal_mount(tmp_path / "rpy.txt")
    assert np.max(np.abs(line.mount_from_camera - pinocchio_nominal)) < 1e-9
    (tmp_path / "bad.txt").write_text("1 2 3 4 5\n")
    with pytest.raises(calib.InputError, match=r"5 numbers; expected a 4x4 matrix \(16, translation in mm\) or x y z roll pitch yaw"):
        read_nominal_mount(tmp_path / "bad.txt")


# ---------------------------------------------------------------- the right reading


def test_the_right_joints_give_ok_near_the_nominal_mount(ok_run, pinocchio_nominal: np.ndarray) -> None:
    code, out, report = ok_run
    assert code == 0 and report["verdict"] == "ok"
    check = report["nominal_mount_check"]
    assert check["done"] and check["within"] and check["nominal_source"] == "urdf"
    assert (check["tolerance_mm"], check["tolerance_deg"]) == (20.0, 5.0)
    distance_mm, angle_deg = _pose_error(_mm_to_m(report["mount_from_camera"]), pinocchio_nominal)
    assert check["distance_mm"] == pytest.approx(distance_mm, abs=ATOL_REPORT_MM) and distance_mm < OK_DISTANCE_MM
    assert check["angle_deg"] == pytest.approx(angle_deg, abs=1e-9) and angle_deg < OK_ANGLE_DEG
    # Every other reading of the numbers is far off (or outside the limits): the check can tell them apart here.
    others = {(r["convention"], r["unit"]): r for r in check["other_readings"]}
    assert set(others) == {("fanuc", "rad"), ("urdf", "deg"), ("urdf", "rad")}
    assert all(not r["within_tolerance"] for r in others.values())
    assert others[("urdf", "deg")]["angle_deg"] == pytest.approx(32.0, abs=0.2)  # the FANUC/URDF mix-up turns the mount by |J2|


def test_the_joints_reading_is_in_every_report_and_export(ok_run) -> None:
    _, out, report = ok_run
    assert report["capture_joints"]["convention"] == "fanuc" and report["capture_joints"]["unit"] == "deg"
    assert report["nominal_mount_check"]["joints"] == {"convention": "fanuc", "unit": "deg"}
    assert "# capture joints read as fanuc angles in deg" in (out / "m.txt").read_text().splitlines()
    assert "(fanuc, deg)" in (out / "x.txt").read_text()
    # The exports hold mount_from_camera, so they are named for --mount-out (m.txt), not for --out (tests/test_matrix_kinds.py).
    assert json.loads((out / "m.json").read_text())["capture_joints"] == {"convention": "fanuc", "unit": "deg"}
    for suffix in (".yaml", ".urdf"):
        assert "calibrated from capture joints read as fanuc angles in deg" in (out / f"m{suffix}").read_text()


# ---------------------------------------------------------------- wrong readings are refused


RAD = np.radians(FANUC_DEG)
URDF_RAD = RAD + np.array([0, 0, RAD[1], 0, 0, 0])  # joint_3 = J3 + J2


def _numbers(values: np.ndarray) -> str:
    return ",".join(f"{v:.12g}" for v in values)


@pytest.mark.parametrize("joints, flags, cause, fix", [
    (_numbers(FANUC_DEG), ["--joint-convention", "urdf"], "joints look like FANUC degrees", "pass --joint-convention fanuc"),
    ("FILE:" + " ".join(f"{v:.12g}" for v in RAD), [], "joints look like FANUC radians", "pass --joint-units rad"),
    (_numbers(FANUC_DEG), ["--joint-units", "rad"], "joints look like FANUC degrees", "pass --joint-units deg"),
    (_numbers(URDF_RAD), [], "joints look like URDF radians", "pass --joint-units rad --joint-convention urdf"),
    ("FILE:# joints: urdf, deg\n" + " ".join(f"{v:g}" for v in FANUC_DEG), [], "joints look like FANUC degrees",
     "make joints.txt's joints line '# joints: fanuc, deg'"),
], ids=["convention", "radians-read-as-degrees", "degrees-read-as-radians", "both", "file-line"])
def test_a_wrong_reading_is_refused_naming_the_right_one(joints: str, flags: list[str], cause: str, fix: str, ok_run, tmp_path: Path, capsys) -> None:
    if joints.startswith("FILE:"):
        (tmp_path / "joints.txt").write_text(joints[5:] + "\n")
        joints = str(tmp_path / "joints.txt")
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("not cubecal's\n")
    before = _listing(out)
    code = main(_calibrate(out, f"--joints={joints}", *flags, "--mount-out", str(out / "m.txt"), "--report", str(out / "r.json"), "--format", "json"))
    err = capsys.readouterr().err.strip()
    assert code == 2 and assert_refusal(err), err
    message = err.removeprefix("cubecal calibrate: error: ")
    assert message.startswith(cause) and fix in message and len(message) <= 200, message
    # The right reading's distance, as the ok run measured it.
    right_mm = ok_run[2]["nominal_mount_check"]["distance_mm"]
    assert f"a mount {right_mm:.1f} mm" in message
    assert _listing(out) == before


def test_each_reading_costs_one_forward_kinematics_and_matches_pinocchio(lrmate, ok_run, pinocchio_nominal: np.ndarray) -> None:
    """check_nominal_mount's other readings against the same mounts computed with pinocchio from the capture's base_from_camera."""
    robot, arm = lrmate
    report = ok_run[2]
    base_from_camera = _mm_to_m(report["base_from_camera"])
    nominal = NominalMount(pinocchio_nominal, "urdf", "test")
    check = check_nominal_mount(arm, FANUC_DEG[None], base_from_camera[None], convention="fanuc", unit="deg", mount_link="link_3", nominal=nominal)
    for r in check.alternatives:
        q = calib.urdf_joints_rad(FANUC_DEG, convention=r.convention, unit=r.unit)
        mount = np.linalg.inv(robot.fk(q, "link_3")) @ base_from_camera
        distance_mm, angle_deg = _pose_error(mount, pinocchio_nominal)
        assert r.distance_m * 1e3 == pytest.approx(distance_mm, abs=1e-6) and math.degrees(r.angle_rad) == pytest.approx(angle_deg, abs=1e-6)


# ---------------------------------------------------------------- a wrong nominal, no nominal


def test_a_nominal_mount_50_mm_off_gives_poor_naming_the_distance(ok_run, pinocchio_nominal: np.ndarray, tmp_path: Path, capsys) -> None:
    shifted = pinocchio_nominal.copy()
    shifted[0, 3] += 0.050
    calib.write_mount_matrix(tmp_path / "nominal.txt", shifted, mount_link="link_3")
    code = main(_calibrate(tmp_path, "--joints", str(EXAMPLES / "joints.txt"), "--nominal-mount", str(tmp_path / "nominal.txt"), "--report", str(tmp_path / "r.json")))
    err = capsys.readouterr().err
    report = json.loads((tmp_path / "r.json").read_text())
    distance_mm, _ = _pose_error(_mm_to_m(report["mount_from_camera"]), shifted)
    assert code == 1 and report["verdict"] == "poor"
    assert report["nominal_mount_check"]["nominal_source"] == "file" and not report["nominal_mount_check"]["within"]
    assert report["nominal_mount_check"]["distance_mm"] == pytest.approx(distance_mm, abs=ATOL_REPORT_MM) and 45 < distance_mm < 55
    assert f"mount_from_camera is {distance_mm:.1f} mm" in report["verdict_reasons"][-1] and "no other reading of the joints" in report["verdict_reasons"][-1]
    assert "verdict poor" in err and (tmp_path / "x.txt").exists()


def test_without_a_nominal_the_check_is_reported_not_done_and_does_not_fail(tmp_path: Path, capsys) -> None:
    code = main(_calibrate(tmp_path, "--joints", str(EXAMPLES / "joints.txt"), "--nominal-mount", "none", "--report", str(tmp_path / "r.json")))
    report = json.loads((tmp_path / "r.json").read_text())
    assert code == 0 and report["verdict"] == "ok" and report["nominal_mount_check"]["done"] is False
    assert "mount not checked against a nominal one" in capsys.readouterr().err


# ---------------------------------------------------------------- several captures


def _captures(folder: Path, rows: list[np.ndarray], *, line: str = "# joints: fanuc, deg") -> Path:
    text = [line, "cloud,j1,j2,j3,j4,j5,j6"]
    for k, q in enumerate(rows, start=1):
        shutil.copyfile(EXAMPLES / "cloud_mm.ply", folder / f"cloud_{k}.ply")  # the same capture: its own mount is the example's
        text.append(f"cloud_{k}.ply," + _numbers(q))
    (folder / "captures.csv").write_text("\n".join(text) + "\n")
    return folder / "captures.csv"


def test_a_capture_with_wrong_joints_is_named(lrmate, ok_run, tmp_path: Path, capsys) -> None:
    """Two copies of the example at its joints agree; a third copy recorded with J1 10 deg off is the one off."""
    robot, _ = lrmate
    wrong = FANUC_DEG + [10.0, 0, 0, 0, 0, 0]
    csv = _captures(tmp_path, [FANUC_DEG, FANUC_DEG, wrong])
    code = main(_calibrate(tmp_path, "--captures", str(csv), "--report", str(tmp_path / "r.json")))
    capsys.readouterr()
    report = json.loads((tmp_path / "r.json").read_text())
    assert code == 1 and report["verdict"] == "poor"
    reason = report["verdict_reasons"][-1]
    assert reason.startswith("capture 3 (cloud_3.ply): its own mount is ") and reason.endswith("its joints or its cloud are wrong")
    # Its own mount, by pinocchio: the example's base_from_camera from link_3 at the wrong joints; the others' is the example's.
    base_from_camera = _mm_to_m(ok_run[2]["base_from_camera"])
    own = np.linalg.inv(robot.fk(calib.urdf_joints_rad(wrong, convention="fanuc", unit="deg"), "link_3")) @ base_from_camera
    distance_mm, angle_deg = _pose_error(own, _mm_to_m(ok_run[2]["mount_from_camera"]))
    stated_mm = float(reason.split("its own mount is ")[1].split(" mm")[0])
    assert stated_mm == pytest.approx(distance_mm, abs=ATOL_MESSAGE_MM) and f"/ {angle_deg:.2f} deg" in reason
    assert [c["used"] for c in report["captures"]] == [True, True, False]
    assert report["nominal_mount_check"]["within"]  # the two good ones land on the nominal mount


def test_a_captures_file_in_the_wrong_convention_is_refused(tmp_path: Path, capsys) -> None:
    csv = _captures(tmp_path, [FANUC_DEG, FANUC_DEG], line="# joints: urdf, deg")
    before = _listing(tmp_path)
    code = main(_calibrate(tmp_path, "--captures", str(csv), "--mount-out", str(tmp_path / "m.txt")))
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "error: joints look like FANUC degrees" in err and f"make {csv.name}'s joints line '# joints: fanuc, deg'" in err
    assert _listing(tmp_path) == before


def test_of_two_captures_that_disagree_the_one_off_the_nominal_is_named(tmp_path: Path, capsys) -> None:
    csv = _captures(tmp_path, [FANUC_DEG, FANUC_DEG + [10.0, 0, 0, 0, 0, 0]])
    code = main(_calibrate(tmp_path, "--captures", str(csv)))
    err = capsys.readouterr().err
    assert code == 2 and "capture 2 (cloud_2.ply): its own mount is" in err and "from nominal, the other's within the tolerance" in err
    assert not (tmp_path / "x.txt").exists()
