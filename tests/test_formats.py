"""Rotation conversions and the ROS-facing calibration file formats.

The conversions of ``calib.geometry`` are checked against scipy's
``Rotation`` (``as_quat`` is xyzw; ``as_euler("xyz")``, lowercase, is extrinsic,
which is URDF's roll-pitch-yaw), on Hypothesis draws (``derandomize=True``) and
at the hard places: angles near 0, near pi and gimbal lock. The writers of
``calib.exports`` are checked by round trips (JSON, easy_handeye YAML, URDF
parsed with ``xml.etree``) on seeded ``numpy.random.Generator`` draws, and for
atomicity. Lengths are metres, angles radians.
"""

from __future__ import annotations

import json
import os
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from calib.errors import InputError
from calib.exports import (
    easy_handeye_yaml,
    read_easy_handeye_yaml,
    read_transform_json,
    static_transform_publisher_command,
    transform_json_dict,
    urdf_origin_snippet,
    write_easy_handeye_yaml,
    write_transform_json,
    write_urdf_snippet,
)
from calib.geometry import (
    matrix_from_quat_xyzw,
    matrix_from_rotvec,
    matrix_from_rpy,
    quat_xyzw_from_matrix,
    rotvec_from_matrix,
    rpy_from_matrix,
)

ATOL_ROTATION = 1e-12  # matrix entries and quaternion components of exact conversions, unitless
ATOL_ANGLE_RAD = 1e-9  # angles compared with scipy's away from singularities
RTOL_SMALL_ANGLE = 1e-9  # relative accuracy of tiny rotation vectors
ATOL_FILE = 1e-9  # 4x4 entries (metres, unitless) recovered from a written file
ATOL_M = 1e-12  # translations printed in the command line, metres

SETTINGS = settings(deadline=None, max_examples=60, derandomize=True, database=None)
SEED = 20240611


# --- strategies ---------------------------------------------------------------------------------

unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def rotations(draw) -> Rotation:
    """Uniform-ish rotations from a normalised 4-vector."""
    q = np.array([draw(unit) for _ in range(4)])
    if np.linalg.norm(q) < 0.1:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    return Rotation.from_quat(q / np.linalg.norm(q))


@st.composite
def axes(draw) -> np.ndarray:
    v = np.array([draw(unit) for _ in range(3)])
    return v / np.linalg.norm(v) if np.linalg.norm(v) > 0.1 else np.array([0.0, 0.0, 1.0])


tiny = st.floats(1e-15, 1e-4)
angles = st.floats(-np.pi, np.pi)


@st.composite
def hard_rotations(draw) -> Rotation:
    """Rotations near 0, near pi (both sides), and at or near gimbal lock."""
    kind = draw(st.sampled_from(["near_zero", "near_pi", "pi", "gimbal", "near_gimbal"]))
    if kind == "near_zero":
        return Rotation.from_rotvec(draw(axes()) * draw(tiny))
    if kind == "near_pi":
        return Rotation.from_rotvec(draw(axes()) * (np.pi - draw(tiny)))
    if kind == "pi":
        return Rotation.from_rotvec(draw(axes()) * np.pi)
    sign = draw(st.sampled_from([-1.0, 1.0]))
    offset = 0.0 if kind == "gimbal" else draw(tiny) * draw(st.sampled_from([-1.0, 1.0]))
    return Rotation.from_euler("xyz", [draw(angles), sign * (np.pi / 2 - abs(offset)), draw(angles)])


def same_quat(q1: np.ndarray, q2: np.ndarray) -> float:
    """Distance between two quaternions up to sign."""
    return min(np.max(np.abs(q1 - q2)), np.max(np.abs(q1 + q2)))


# --- quaternion ---------------------------------------------------------------------------------


@SETTINGS
@given(st.one_of(rotations(), hard_rotations()))
def test_quat_matches_scipy(rotation: Rotation) -> None:
    matrix = rotation.as_matrix()
    q = quat_xyzw_from_matrix(matrix)
    assert q.shape == (4,)
    assert abs(np.linalg.norm(q) - 1.0) < ATOL_ROTATION
    assert q[3] >= 0.0
    assert same_quat(q, rotation.as_quat()) < ATOL_ROTATION
    np.testing.assert_allclose(matrix_from_quat_xyzw(q), matrix, atol=ATOL_ROTATION)


@SETTINGS
@given(rotations(), st.floats(0.01, 100.0))
def test_matrix_from_quat_matches_scipy_and_normalises(rotation: Rotation, scale: float) -> None:
    q = rotation.as_quat()
    np.testing.assert_allclose(matrix_from_quat_xyzw(q * scale), rotation.as_matrix(), atol=ATOL_ROTATION)
    np.testing.assert_allclose(matrix_from_quat_xyzw(-q), rotation.as_matrix(), atol=ATOL_ROTATION)


def test_quat_of_half_turns_is_canonical() -> None:
    for axis in np.eye(3):
        exact_half_turn = 2.0 * np.outer(axis, axis) - np.eye(3)  # w is exactly 0: first non-zero positive
        np.testing.assert_array_equal(quat_xyzw_from_matrix(exact_half_turn), np.append(axis, 0.0))
        for sign in (1.0, -1.0):  # scipy's matrices carry w ~ 1e-17 of either sign: w >= 0 decides
            q = quat_xyzw_from_matrix(Rotation.from_rotvec(sign * np.pi * axis).as_matrix())
            assert q[3] >= 0.0
            assert same_quat(q, np.append(axis, 0.0)) < ATOL_ROTATION
    np.testing.assert_array_equal(quat_xyzw_from_matrix(np.eye(3)), [0.0, 0.0, 0.0, 1.0])


# --- roll, pitch, yaw ---------------------------------------------------------------------------


@SETTINGS
@given(st.one_of(rotations(), hard_rotations()))
def test_rpy_reproduces_the_matrix(rotation: Rotation) -> None:
    matrix = rotation.as_matrix()
    rpy = rpy_from_matrix(matrix)
    roll, pitch, yaw = rpy
    assert -np.pi / 2 <= pitch <= np.pi / 2
    assert -np.pi < roll <= np.pi and -np.pi < yaw <= np.pi
    np.testing.assert_allclose(matrix_from_rpy(rpy), matrix, atol=ATOL_ROTATION)
    # independent engine: scipy's extrinsic xyz is URDF's rpy
    np.testing.assert_allclose(Rotation.from_euler("xyz", rpy).as_matrix(), matrix, atol=ATOL_ROTATION)


@SETTINGS
@given(rotations())
def test_rpy_matches_scipy_away_from_gimbal_lock(rotation: Rotation) -> None:
    if abs(rotation.as_matrix()[2, 0]) > 1.0 - 1e-6:  # within ~1e-3 rad of gimbal lock: angles not unique
        return
    expected = rotation.as_euler("xyz")
    rpy = rpy_from_matrix(rotation.as_matrix())
    diff = np.angle(np.exp(1j * (rpy - expected)))  # wrap to (-pi, pi]
    np.testing.assert_allclose(diff, 0.0, atol=ATOL_ANGLE_RAD)


@SETTINGS
@given(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-10.0, 10.0))
def test_matrix_from_rpy_matches_scipy(roll: float, pitch: float, yaw: float) -> None:
    expected = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()
    np.testing.assert_allclose(matrix_from_rpy([roll, pitch, yaw]), expected, atol=ATOL_ROTATION)
    # and it is Rz(yaw) @ Ry(pitch) @ Rx(roll), the URDF definition
    rz = Rotation.from_rotvec([0, 0, yaw]).as_matrix()
    ry = Rotation.from_rotvec([0, pitch, 0]).as_matrix()
    rx = Rotation.from_rotvec([roll, 0, 0]).as_matrix()
    np.testing.assert_allclose(matrix_from_rpy([roll, pitch, yaw]), rz @ ry @ rx, atol=ATOL_ROTATION)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rpy_at_gimbal_lock_puts_roll_in_yaw(sign: float) -> None:
    rng = np.random.default_rng(SEED)
    for roll, yaw in rng.uniform(-np.pi, np.pi, size=(20, 2)):
        for matrix in (
            matrix_from_rpy([roll, sign * np.pi / 2, yaw]),
            Rotation.from_euler("xyz", [roll, sign * np.pi / 2, yaw]).as_matrix(),
        ):
            rpy = rpy_from_matrix(matrix)
            assert rpy[0] == 0.0
            assert rpy[1] == pytest.approx(sign * np.pi / 2, abs=1e-15)
            np.testing.assert_allclose(matrix_from_rpy(rpy), matrix, atol=ATOL_ROTATION)


# --- rotation vector ----------------------------------------------------------------------------


@SETTINGS
@given(st.one_of(rotations(), hard_rotations()))
def test_rotvec_matches_scipy(rotation: Rotation) -> None:
    matrix = rotation.as_matrix()
    rotvec = rotvec_from_matrix(matrix)
    expected = rotation.as_rotvec()
    angle = np.linalg.norm(rotvec)
    assert angle <= np.pi + 1e-15
    assert angle == pytest.approx(np.linalg.norm(expected), abs=ATOL_ROTATION)
    if angle < np.pi - 1e-6:
        np.testing.assert_allclose(rotvec, expected, atol=ATOL_ROTATION)
    else:  # at pi, v and -v are the same rotation
        assert min(np.max(np.abs(rotvec - expected)), np.max(np.abs(rotvec + expected))) < 1e-8
    np.testing.assert_allclose(matrix_from_rotvec(rotvec), matrix, atol=ATOL_ROTATION)


@SETTINGS
@given(axes(), st.floats(1e-14, 1e-5))
def test_rotvec_small_angles_keep_relative_accuracy(axis: np.ndarray, angle: float) -> None:
    rotvec = axis * angle
    recovered = rotvec_from_matrix(matrix_from_rotvec(rotvec))
    np.testing.assert_allclose(recovered, rotvec, rtol=0, atol=RTOL_SMALL_ANGLE * angle)
    np.testing.assert_allclose(matrix_from_rotvec(rotvec), Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-15)


@SETTINGS
@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_matrix_from_rotvec_matches_scipy(x: float, y: float, z: float) -> None:
    expected = Rotation.from_rotvec([x, y, z]).as_matrix()
    np.testing.assert_allclose(matrix_from_rotvec([x, y, z]), expected, atol=1e-11)


def test_zero_rotvec_is_identity() -> None:
    np.testing.assert_array_equal(matrix_from_rotvec(np.zeros(3)), np.eye(3))
    np.testing.assert_array_equal(rotvec_from_matrix(np.eye(3)), np.zeros(3))


# --- validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("function", [quat_xyzw_from_matrix, rpy_from_matrix, rotvec_from_matrix])
def test_from_matrix_rejects_non_rotations(function) -> None:
    with pytest.raises(ValueError, match=r"expected shape \(3, 3\), got \(4, 4\)"):
        function(np.eye(4))
    with pytest.raises(ValueError, match="expected finite numbers"):
        function(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="expected an orthonormal 3x3 matrix"):
        function(np.diag([1.0, 1.0, 1.001]))
    with pytest.raises(ValueError, match=r"expected a proper rotation \(det = \+1\)"):
        function(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="expected a"):
        function("not a matrix")
    # within 1e-6 is accepted
    function(np.eye(3) + 1e-8)


def test_to_matrix_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="expected a non-zero quaternion"):
        matrix_from_quat_xyzw(np.zeros(4))
    with pytest.raises(ValueError, match=r"quat_xyzw: expected shape \(4,\), got \(3,\)"):
        matrix_from_quat_xyzw(np.ones(3))
    with pytest.raises(ValueError, match=r"rpy: expected shape \(3,\)"):
        matrix_from_rpy(np.ones(4))
    with pytest.raises(ValueError, match="rotvec: expected finite numbers"):
        matrix_from_rotvec([np.inf, 0.0, 0.0])


# --- file formats -------------------------------------------------------------------------------


def random_transforms(n: int) -> list[np.ndarray]:
    """Seeded base_from_camera draws (translation up to 3 m), plus the hard rotations."""
    rng = np.random.default_rng(SEED)
    rotations_ = list(Rotation.random(n, random_state=rng))
    rotations_ += [
        Rotation.identity(),
        Rotation.from_rotvec([1e-11, -2e-11, 3e-12]),
        Rotation.from_rotvec(np.array([1.0, 2.0, -2.0]) / 3.0 * np.pi),
        Rotation.from_rotvec(np.array([0.0, 1.0, 0.0]) * (np.pi - 1e-9)),
        Rotation.from_euler("xyz", [0.3, np.pi / 2, -1.1]),
        Rotation.from_euler("xyz", [-2.0, -np.pi / 2, 0.4]),
    ]
    out = []
    for rotation in rotations_:
        m = np.eye(4)
        m[:3, :3] = rotation.as_matrix()
        m[:3, 3] = rng.uniform(-3.0, 3.0, size=3)
        out.append(m)
    return out


TRANSFORMS = random_transforms(20)


def test_json_round_trip(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "calibration.json"
    for base_from_camera in TRANSFORMS:
        write_transform_json(path, base_from_camera, extra={"residual_rms_m": 1e-4})
        np.testing.assert_allclose(read_transform_json(path), base_from_camera, atol=ATOL_FILE)
        obj = json.loads(path.read_text())
        assert obj["header"] == {"frame_id": "base"}
        assert obj["child_frame_id"] == "camera_optical"
        assert obj["units"]["translation"] == "m"
        assert obj["residual_rms_m"] == 1e-4
        t, q = obj["transform"]["translation"], obj["transform"]["rotation"]
        np.testing.assert_allclose([t["x"], t["y"], t["z"]], base_from_camera[:3, 3], atol=ATOL_M)
        np.testing.assert_allclose(obj["translation_m"], base_from_camera[:3, 3], atol=ATOL_M)
        quat = [q["x"], q["y"], q["z"], q["w"]]
        assert quat == obj["quaternion_xyzw"]
        expected = Rotation.from_matrix(base_from_camera[:3, :3])
        assert same_quat(np.array(quat), expected.as_quat()) < ATOL_ROTATION
        np.testing.assert_allclose(
            Rotation.from_euler("xyz", obj["rpy_rad"]).as_matrix(), base_from_camera[:3, :3], atol=ATOL_ROTATION
        )
    assert sorted(os.listdir(tmp_path)) == ["calibration.json"]


def test_json_reads_the_list_form_and_normalises(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"translation_m": [0.1, 0.2, 0.3], "quaternion_xyzw": [0, 0, 0, 1.0001]}))
    expected = np.eye(4)
    expected[:3, 3] = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(read_transform_json(path), expected, atol=ATOL_FILE)


def test_static_transform_publisher_command_has_the_values() -> None:
    for base_from_camera in TRANSFORMS:
        command = static_transform_publisher_command(
            base_from_camera, parent_frame="world", child_frame="cam_color_optical_frame"
        )
        assert command == transform_json_dict(
            base_from_camera, parent_frame="world", child_frame="cam_color_optical_frame"
        )["static_transform_publisher"]
        words = command.split()
        assert words[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
        flags = dict(zip(words[4::2], words[5::2]))
        assert list(flags) == ["--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw", "--frame-id", "--child-frame-id"]
        assert flags["--frame-id"] == "world" and flags["--child-frame-id"] == "cam_color_optical_frame"
        np.testing.assert_allclose([float(flags[k]) for k in ("--x", "--y", "--z")], base_from_camera[:3, 3], atol=ATOL_M)
        quat = np.array([float(flags[k]) for k in ("--qx", "--qy", "--qz", "--qw")])
        assert all("e" not in flags[k].lower() for k in flags if k.startswith("--q"))
        np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), base_from_camera[:3, :3], atol=ATOL_ROTATION)


def test_easy_handeye_yaml_round_trip(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "cubecal_eye_on_base.yaml"
    for base_from_camera in TRANSFORMS:
        write_easy_handeye_yaml(path, base_from_camera, parent_frame="base_link", child_frame="camera_color_optical_frame")
        np.testing.assert_allclose(read_easy_handeye_yaml(path), base_from_camera, atol=ATOL_FILE)
    text = path.read_text()
    lines = text.splitlines()
    assert all(line.startswith("#") for line in lines[:4])
    assert "metres" in text and "x right, y down, z forward" in text
    body = [line for line in lines if not line.startswith("#")]
    assert body[0] == "parameters:"
    assert "  eye_on_hand: false" in body
    assert "  robot_base_frame: base_link" in body
    assert "  tracking_base_frame: camera_color_optical_frame" in body
    assert "  namespace: /cubecal_eye_on_base/" in body
    i = body.index("transformation:")
    assert [line.split(":")[0].strip() for line in body[i + 1:]] == ["qw", "qx", "qy", "qz", "x", "y", "z"]
    assert sorted(os.listdir(tmp_path)) == ["cubecal_eye_on_base.yaml"]


def test_easy_handeye_yaml_eye_on_hand() -> None:
    text = easy_handeye_yaml(np.eye(4), parent_frame="tool0", child_frame="cam", eye_on_hand=True, namespace="n")
    assert "  eye_on_hand: true\n" in text
    assert "  robot_effector_frame: tool0\n" in text
    assert "  robot_base_frame: ''\n" in text


def test_easy_handeye_reader_takes_easy_handeye_files(tmp_path: pathlib.Path) -> None:
    """What PyYAML's block dump (easy_handeye), easy_handeye2 and a flow mapping look like."""
    expected = np.eye(4)
    expected[:3, :3] = Rotation.from_quat([0.5, -0.5, 0.5, 0.5]).as_matrix()
    expected[:3, 3] = [0.25, -1.5, 1e-05]
    texts = [
        "parameters:\n  eye_on_hand: false\n  namespace: /easy_handeye_eye_on_base/\n  robot_base_frame: base_link\n"
        "  tracking_base_frame: camera_link\ntransformation:\n  qw: 0.5\n  qx: 0.5\n  qy: -0.5\n  qz: 0.5\n"
        "  x: 0.25\n  y: -1.5\n  z: 1.0e-05\n",
        "parameters:\n  calibration_type: eye_on_base\n  name: 'my calib'\ntransformation:  # from easy_handeye2\n"
        "    qw: '0.5'\n    qx: 0.5   # comment\n    qy: -0.5\n    qz: 0.5\n    x: 0.25\n    y: -1.5\n    z: 1e-05\n",
        "transformation: {x: 0.25, y: -1.5, z: 0.00001, qx: 0.5, qy: -0.5, qz: 0.5, qw: 0.5}\n",
    ]
    for n, text in enumerate(texts):
        path = tmp_path / f"c{n}.yaml"
        path.write_text(text)
        np.testing.assert_allclose(read_easy_handeye_yaml(path), expected, atol=ATOL_FILE)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("parameters:\n  eye_on_hand: false\n", "no 'transformation:' block"),
        ("transformation:\n  x: 0\n  y: 0\n  z: 0\n  qx: 0\n  qy: 0\n  qz: 0\n", "transformation has no qw"),
        ("transformation:\n  x: 0\n  x: 1\n", "'x' appears twice"),
        ("transformation:\n  x: a\n  y: 0\n  z: 0\n  qx: 0\n  qy: 0\n  qz: 0\n  qw: 1\n", "x is 'a', expected a number"),
        ("transformation:\n  x: 0\n  y: 0\n  z: 0\n  qx: 0\n  qy: 0\n  qz: 0\n  qw: 2\n", "expected a unit quaternion"),
    ],
)
def test_easy_handeye_reader_errors(tmp_path: pathlib.Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_easy_handeye_yaml(path)


def test_urdf_snippet_round_trip(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "camera_joint.urdf.xml"
    for base_from_camera in TRANSFORMS:
        write_urdf_snippet(path, base_from_camera, parent_frame="base_link", child_frame="camera_optical")
        text = path.read_text()
        assert text == urdf_origin_snippet(base_from_camera, parent_frame="base_link", child_frame="camera_optical")
        joint = ET.fromstring(text)
        assert joint.tag == "joint"
        assert joint.attrib == {"name": "base_to_camera_optical", "type": "fixed"}
        assert joint.find("parent").attrib == {"link": "base_link"}
        assert joint.find("child").attrib == {"link": "camera_optical"}
        origin = joint.find("origin").attrib
        recovered = np.eye(4)
        recovered[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in origin["rpy"].split()]).as_matrix()
        recovered[:3, 3] = [float(v) for v in origin["xyz"].split()]
        np.testing.assert_allclose(recovered, base_from_camera, atol=ATOL_FILE)
    assert "metres" in text and "radians" in text and "x right, y down, z forward" in text
    assert sorted(os.listdir(tmp_path)) == ["camera_joint.urdf.xml"]


# --- argument and file errors, atomicity ---------------------------------------------------------

WRITERS = [write_transform_json, write_easy_handeye_yaml, write_urdf_snippet]


@pytest.mark.parametrize("writer", WRITERS)
def test_writing_into_a_missing_folder_raises(tmp_path: pathlib.Path, writer) -> None:
    with pytest.raises(InputError, match="does not exist"):
        writer(tmp_path / "missing" / "out.txt", np.eye(4))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("writer", WRITERS)
def test_failed_write_keeps_the_existing_file(tmp_path: pathlib.Path, writer, monkeypatch) -> None:
    path = tmp_path / "calibration.out"
    path.write_text("previous calibration\n")

    def broken_write_text(self, text, *args, **kwargs):
        with open(self, "w") as fh:
            fh.write(text[:10])  # a partial write, then the disk fills up
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_text", broken_write_text)
    with pytest.raises(OSError, match="No space left"):
        writer(path, np.eye(4))
    monkeypatch.undo()
    assert path.read_text() == "previous calibration\n"
    assert os.listdir(tmp_path) == ["calibration.out"]

    bad = np.eye(4)
    bad[0, 0] = 2.0  # not a rotation: refused before anything is written
    with pytest.raises(InputError, match="not a rotation"):
        writer(path, bad)
    assert path.read_text() == "previous calibration\n"
    assert os.listdir(tmp_path) == ["calibration.out"]


@pytest.mark.parametrize("writer", WRITERS)
def test_writers_reject_bad_arguments(tmp_path: pathlib.Path, writer) -> None:
    with pytest.raises(InputError, match=r"expected a 4x4 rigid transform \(metres\), got shape \(3, 3\)"):
        writer(tmp_path / "a", np.eye(3))
    with pytest.raises(InputError, match="expected finite numbers"):
        writer(tmp_path / "a", np.full((4, 4), np.nan))
    bottom = np.eye(4)
    bottom[3, 0] = 1.0
    with pytest.raises(InputError, match=r"expected \[0, 0, 0, 1\]"):
        writer(tmp_path / "a", bottom)
    with pytest.raises(InputError, match="child_frame 'camera link': expected a ROS frame name"):
        writer(tmp_path / "a", np.eye(4), child_frame="camera link")
    with pytest.raises(InputError, match="parent_frame '<base>'"):
        writer(tmp_path / "a", np.eye(4), parent_frame="<base>")
    assert os.listdir(tmp_path) == []


def test_json_extra_may_not_replace_the_transform(tmp_path: pathlib.Path) -> None:
    with pytest.raises(InputError, match=r"keys \['transform'\] would replace"):
        write_transform_json(tmp_path / "a.json", np.eye(4), extra={"transform": 1})
    with pytest.raises(InputError, match="not serialisable as JSON"):
        write_transform_json(tmp_path / "a.json", np.eye(4), extra={"when": object()})
    assert os.listdir(tmp_path) == []


def test_readers_report_bad_files(tmp_path: pathlib.Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_transform_json(tmp_path / "none.json")
    with pytest.raises(InputError, match="file not found"):
        read_easy_handeye_yaml(tmp_path / "none.yaml")
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_transform_json(path)
    path.write_text(json.dumps({"transform": {"translation": {"x": 0, "y": 0}, "rotation": {}}}))
    with pytest.raises(InputError, match="no 'z' entry"):
        read_transform_json(path)
    path.write_text(json.dumps({"header": {"frame_id": "base"}}))
    with pytest.raises(InputError, match=r"expected transform.translation"):
        read_transform_json(path)
    path.write_text(json.dumps({"translation_m": [0, 0, "1"], "quaternion_xyzw": [0, 0, 0, 1]}))
    with pytest.raises(InputError, match="expected a finite number, got '1'"):
        read_transform_json(path)
