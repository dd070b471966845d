"""Tests of ``calib``'s numpy URDF kinematics (``calib.arm``).

One engine against another: :class:`calib.UrdfArm` against pinocchio (``robots.Robot``) on the LR Mate and a
zoo arm, and against the FANUC controller cases in ``tests/data/``. The URDF conventions (fixed-axis
rpy, axis normalisation, default axis, prismatic joints) are checked on small inline URDFs against matrices
written out here, and every refusal with its message.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calib import (
    JOINT_CONVENTIONS,
    InputError,
    UrdfArm,
    camera_pose,
    default_joint_convention,
    invert_transform,
    joints_in_convention,
    urdf_joints_rad,
)
from robots import fanuc_from_urdf_joints, load_robot, urdf_from_fanuc_joints

REFERENCE_DIR = Path(__file__).resolve().parent / "data"  # a copy of the controller cases, with their source (tests/data/README.md)
CONTROLLER_CASES_PATH = REFERENCE_DIR / "fanuc_lrmate200id_r30ib_fk.json"

ATOL_M = 1e-12  # numpy against pinocchio, metres
ATOL_ROTATION = 1e-12  # max abs difference of rotation-matrix entries
ATOL_CONTROLLER_M = 1e-6  # as tests/test_robots.py: 0.001 mm
ATOL_CONTROLLER_RAD = 1e-6
ATOL_VECTORISED = 1e-14  # a stacked matmul may round differently from a single one
ATOL_ROUND_TRIP_DEG = 1e-10  # deg -> rad -> deg of angles up to 720 deg
ATOL_ROUND_TRIP_RAD = 1e-13
N_RANDOM_CONFIGURATIONS = 50
SEED = 20240611
SETTINGS = settings(deadline=None, max_examples=60, derandomize=True, database=None)

# robot name -> (mount link, frames to compare)
ARMS = {
    "lrmate200id": ("link_3", ("camera_optical", "link_3", "tcp", "tool0")),
    "ur5": ("forearm_link", ("camera_optical", "forearm_link", "tcp", "tool0")),
}


# ----------------------------------------------------------------- helpers


@pytest.fixture(scope="module", params=sorted(ARMS))
def robot_and_arm(request):
    robot = load_robot(request.param)
    return robot, UrdfArm.from_urdf(robot.urdf_path)


@pytest.fixture(scope="module")
def lrmate():
    robot = load_robot("lrmate200id")
    return robot, UrdfArm.from_urdf(robot.urdf_path)


def random_configurations(robot, n: int, *, seed: int) -> np.ndarray:
    """(n, 6) URDF joint angles, radians, uniform within the limits."""
    return np.random.default_rng(seed).uniform(robot.lower_rad, robot.upper_rad, size=(n, 6))


def assert_same_pose(actual: np.ndarray, expected: np.ndarray, *, atol_m: float = ATOL_M, atol_rot: float = ATOL_ROTATION) -> None:
    assert actual.shape == (4, 4)
    assert np.array_equal(actual[3], [0.0, 0.0, 0.0, 1.0])
    assert np.max(np.abs(actual[:3, 3] - expected[:3, 3])) < atol_m
    assert np.max(np.abs(actual[:3, :3] - expected[:3, :3])) < atol_rot


def rotation_angle_rad(a: np.ndarray, b: np.ndarray) -> float:
    r = a.T @ b
    return math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0)))


def urdf(*elements: str, name: str = "toy") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">' + "".join(elements) + "</robot>"


def links(*names: str) -> str:
    return "".join(f'<link name="{n}"><visual><geometry><box size="1 1 1"/></geometry></visual></link>' for n in names)


def joint(name: str, parent: str, child: str, kind: str = "revolute", *, inner: str = "") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>{inner}</joint>')


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# ------------------------------------------------ against pinocchio


def test_joint_names_links_and_limits_match_pinocchio(robot_and_arm) -> None:
    robot, arm = robot_and_arm
    assert arm.name == robot.name
    assert arm.joint_names == robot.joint_names
    assert arm.root_link == robot.root_frame
    assert arm.link_names[0] == arm.root_link
    assert sorted(arm.link_names) == sorted(robot.frame_names)
    assert arm.joint_limits_rad.shape == (6, 2)
    assert np.array_equal(arm.joint_limits_rad[:, 0], robot.lower_rad)
    assert np.array_equal(arm.joint_limits_rad[:, 1], robot.upper_rad)
    assert not arm.joint_limits_rad.flags.writeable
    assert arm.reference_frame == "base"


@pytest.mark.parametrize("reference", ["base", "root", "mount", None])
def test_fk_matches_pinocchio_at_random_joints(robot_and_arm, reference) -> None:
    robot, arm = robot_and_arm
    mount_link, frames = ARMS[robot.name]
    reference_link = {"root": robot.root_frame, "mount": mount_link}.get(reference, reference)
    q_batch = random_configurations(robot, N_RANDOM_CONFIGURATIONS, seed=SEED)
    for frame in frames:
        poses = arm.fk(q_batch, frame, reference=reference_link)
        assert poses.shape == (N_RANDOM_CONFIGURATIONS, 4, 4)
        for q, pose in zip(q_batch, poses):
            expected = robot.fk(q, frame, reference=reference_link or "base")
            assert_same_pose(pose, expected)


def test_fk_of_every_link_matches_pinocchio(robot_and_arm) -> None:
    robot, arm = robot_and_arm
    q = random_configurations(robot, 1, seed=SEED + 1)[0]
    expected = robot.fk_all(q, reference=robot.root_frame)
    for link in arm.link_names:
        assert_same_pose(arm.fk(q, link, reference=arm.root_link), expected[link])


def test_a_vectorised_call_equals_a_loop_of_single_calls(robot_and_arm) -> None:
    robot, arm = robot_and_arm
    q_batch = random_configurations(robot, 7, seed=SEED + 2)
    mount_link = ARMS[robot.name][0]
    for frame, reference in (("camera_optical", None), ("tcp", mount_link)):
        batch = arm.fk(q_batch, frame, reference=reference)
        singles = np.stack([arm.fk(q, frame, reference=reference) for q in q_batch])
        assert np.max(np.abs(batch - singles)) < ATOL_VECTORISED
    assert arm.fk(q_batch[:0], "tool0").shape == (0, 4, 4)


def test_joints_moving_and_default_mount_link(robot_and_arm) -> None:
    robot, arm = robot_and_arm
    mount_link = ARMS[robot.name][0]
    assert arm.default_mount_link() == mount_link
    assert arm.default_mount_link("camera_mount") == mount_link
    assert arm.default_mount_link(mount_link) == mount_link
    assert mount_link == robot.camera_link
    assert arm.joints_moving("camera_optical") == (0, 1, 2)
    assert arm.joints_moving("camera_optical") == robot.joints_moving("camera_optical")
    assert arm.joints_moving("tcp") == (0, 1, 2, 3, 4, 5)
    assert arm.joints_moving(arm.root_link) == ()
    assert arm.joints_moving("base") == ()
    assert arm.parent_joint("camera_mount")[1] == mount_link
    joint_name, parent = arm.parent_joint(mount_link)
    assert joint_name == robot.joint_names[2]


def test_parent_joint_of_the_lrmate_camera(lrmate) -> None:
    _, arm = lrmate
    assert arm.parent_joint("camera_optical") == ("camera_mount-camera_optical", "camera_mount")
    assert arm.parent_joint("camera_mount") == ("link_3-camera_mount", "link_3")
    with pytest.raises(InputError, match=r"link 'base_link' is the root .* no parent joint"):
        arm.parent_joint("base_link")


# ------------------------------------------------ against the FANUC controller


@pytest.fixture(scope="module")
def controller_cases() -> list[dict]:
    cases = json.loads(CONTROLLER_CASES_PATH.read_text())
    assert len(cases) == 30
    return cases


def test_tool0_matches_fanuc_controller_cases(lrmate, controller_cases) -> None:
    _, arm = lrmate
    assert default_joint_convention(arm) == "fanuc"
    joints_deg = np.array([case["joints"] for case in controller_cases])
    poses = arm.fk(urdf_joints_rad(joints_deg, convention="fanuc", unit="deg"), "tool0")
    for case, base_from_tool0 in zip(controller_cases, poses):
        # The controller's pose: 16 numbers column by column, translation in mm.
        expected = np.array(case["end"], dtype=float).reshape(4, 4, order="F")
        expected[:3, 3] *= 1e-3
        single = arm.fk(urdf_joints_rad(case["joints"], convention="fanuc", unit="deg"), "tool0", reference="base")
        for pose in (base_from_tool0, single):
            assert np.linalg.norm(pose[:3, 3] - expected[:3, 3]) < ATOL_CONTROLLER_M
            assert rotation_angle_rad(pose[:3, :3], expected[:3, :3]) < ATOL_CONTROLLER_RAD


# ------------------------------------------------ joint conventions


joint_vectors_deg = hnp.arrays(
    np.float64,
    st.sampled_from([(6,), (1, 6), (5, 6)]),
    elements=st.floats(-720.0, 720.0, allow_nan=False),
)


@SETTINGS
@given(values=joint_vectors_deg)
def test_conventions_round_trip(values: np.ndarray) -> None:
    for convention in JOINT_CONVENTIONS:
        q_rad = urdf_joints_rad(values, convention=convention, unit="deg")
        assert q_rad.shape == values.shape
        back = joints_in_convention(q_rad, convention=convention, unit="deg")
        assert np.max(np.abs(back - values)) < ATOL_ROUND_TRIP_DEG
        values_rad = np.deg2rad(values)
        q_rad = urdf_joints_rad(values_rad, convention=convention, unit="rad")
        assert np.max(np.abs(joints_in_convention(q_rad, convention=convention, unit="rad") - values_rad)) < ATOL_ROUND_TRIP_RAD


@SETTINGS
@given(values=joint_vectors_deg)
def test_fanuc_convention_matches_robots(values: np.ndarray) -> None:
    values_rad = np.deg2rad(values)
    assert np.array_equal(urdf_joints_rad(values, convention="fanuc", unit="deg"), urdf_from_fanuc_joints(values_rad))
    assert np.array_equal(urdf_joints_rad(values_rad, convention="fanuc", unit="rad"), urdf_from_fanuc_joints(values_rad))
    assert np.array_equal(joints_in_convention(values_rad, convention="fanuc", unit="rad"), fanuc_from_urdf_joints(values_rad))
    assert np.array_equal(urdf_joints_rad(values_rad, convention="urdf", unit="rad"), values_rad)


def test_fanuc_convention_couples_j2_and_j3_only() -> None:
    q_rad = urdf_joints_rad([10.0, 20.0, 30.0, 40.0, 50.0, 60.0], convention="fanuc", unit="deg")
    assert np.allclose(np.rad2deg(q_rad), [10.0, 20.0, 50.0, 40.0, 50.0, 60.0], rtol=0, atol=1e-12)
    values = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    urdf_joints_rad(values, convention="fanuc", unit="rad")
    assert np.array_equal(values, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])  # the input is not modified
    assert urdf_joints_rad([1.0, 2.0, 3.0], convention="urdf", unit="rad").shape == (3,)


def test_default_joint_convention() -> None:
    body = links("base_link", "l1") + joint("j1", "base_link", "l1", "continuous")
    for name, expected in (("fanuc_lrmate200id", "urdf"), ("ur5", "urdf")):  # one joint: never "fanuc"
        assert default_joint_convention(UrdfArm.from_urdf_text(urdf(body, name=name))) == expected
    chain = links("base_link", *(f"l{i}" for i in range(1, 7))) + "".join(
        joint(f"j{i}", f"l{i - 1}" if i > 1 else "base_link", f"l{i}", "continuous") for i in range(1, 7))
    for name, expected in (("fanuc_lrmate200id", "fanuc"), ("FANUC_m10ia", "fanuc"), ("lrmate200id", "fanuc"),
                           ("lrmate200ic", "fanuc"), ("ur5", "urdf"), ("my_arm", "urdf"), ("", "urdf")):
        assert default_joint_convention(UrdfArm.from_urdf_text(urdf(chain, name=name))) == expected


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: urdf_joints_rad(np.zeros(6), convention="kuka", unit="deg"), r"joint convention 'kuka': expected one of 'fanuc', 'urdf'"),
        (lambda: urdf_joints_rad(np.zeros(6), convention="fanuc", unit="degrees"), r"joint unit 'degrees': expected one of 'deg', 'rad'"),
        (lambda: joints_in_convention(np.zeros(6), convention="FANUC", unit="rad"), r"expected one of 'fanuc', 'urdf'"),
        (lambda: joints_in_convention(np.zeros(6), convention="urdf", unit="grad"), r"expected one of 'deg', 'rad'"),
        (lambda: urdf_joints_rad(np.zeros(5), convention="fanuc", unit="deg"), r"'fanuc' convention takes J1..J6, shape \(6,\) or \(N, 6\) in deg; got shape \(5,\)"),
        (lambda: urdf_joints_rad(np.zeros((2, 3, 6)), convention="urdf", unit="rad"), r"expected shape \(n,\) or \(N, n\)"),
        (lambda: urdf_joints_rad([0, 0, math.nan, 0, 0, 0], convention="fanuc", unit="deg"), r"expected finite joint angles"),
        (lambda: joints_in_convention([0, math.inf], convention="urdf", unit="deg"), r"q_urdf_rad: expected finite"),
        (lambda: urdf_joints_rad("zero", convention="urdf", unit="deg"), r"joint values: expected"),
    ],
)
def test_bad_conventions_and_joint_values_are_refused(call, match) -> None:
    with pytest.raises(InputError, match=match):
        call()


# ------------------------------------------------ camera_pose


def test_camera_pose_from_a_mount_calibration(robot_and_arm) -> None:
    robot, arm = robot_and_arm
    mount_link = arm.default_mount_link()
    q0 = robot.ready_rad
    mount_from_camera = invert_transform(robot.fk(q0, mount_link)) @ robot.fk(q0, "camera_optical")
    q_batch = random_configurations(robot, 20, seed=SEED + 3)
    poses = camera_pose(arm, mount_from_camera, q_batch, mount_link=mount_link)
    assert poses.shape == (20, 4, 4)
    for q, pose in zip(q_batch, poses):
        expected = robot.fk(q, "camera_optical")
        assert_same_pose(pose, expected)
        assert_same_pose(camera_pose(arm, mount_from_camera, q, mount_link=mount_link), expected)
        assert_same_pose(camera_pose(arm, mount_from_camera, q, mount_link=mount_link, reference=robot.root_frame),
                         robot.fk(q, "camera_optical", reference=robot.root_frame))


@pytest.mark.parametrize(
    "mount_from_camera, match",
    [
        (np.eye(3), r"mount_from_camera: expected a 4x4 rigid transform \(metres\), got shape \(3, 3\)"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), r"mount_from_camera: the upper-left 3x3 is not a rotation"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), r"not a rotation .*det = -1"),
        (np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]]), r"last row is \[0.0, 0.0, 1.0, 1.0\], expected \[0, 0, 0, 1\]"),
        (np.full((4, 4), math.nan), r"expected finite numbers"),
        ("eye", r"mount_from_camera: expected a 4x4 rigid transform"),
    ],
)
def test_camera_pose_refuses_a_non_rigid_mount(lrmate, mount_from_camera, match) -> None:
    _, arm = lrmate
    with pytest.raises(InputError, match=match):
        camera_pose(arm, mount_from_camera, np.zeros(6), mount_link="link_3")


# ------------------------------------------------ URDF conventions, on inline URDFs


def test_origin_rpy_is_fixed_axis_and_joints_rotate_about_their_axis() -> None:
    roll, pitch, yaw = 0.3, -0.7, 1.9
    text = urdf(
        links("root", "a", "b", "c", "d"),
        joint("ja", "root", "a", "revolute", inner=f'<origin xyz="0.1 0.2 0.3" rpy="{roll} {pitch} {yaw}"/><axis xyz="0 0 2"/>'
              '<limit lower="-1" upper="1"/>'),
        joint("jb", "a", "b", "continuous", inner='<origin xyz="0 0 0.5"/>'),  # default axis 1 0 0
        joint("jc", "b", "c", "prismatic", inner='<axis xyz="0 3 4"/><limit lower="0" upper="0.2"/>'),
        joint("jd", "c", "d", "fixed", inner='<origin rpy="0 0 1.5707963267948966"/><axis xyz="1 1 1"/>'),
    )
    arm = UrdfArm.from_urdf_text(text)
    assert arm.joint_names == ("ja", "jb", "jc")
    assert arm.reference_frame == "root"
    q = np.array([0.4, -1.1, 0.25])

    def homogeneous(rotation=np.eye(3), translation=(0.0, 0.0, 0.0)) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = rotation
        out[:3, 3] = translation
        return out

    root_from_a = homogeneous(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), [0.1, 0.2, 0.3]) @ homogeneous(rot_z(q[0]))
    root_from_b = root_from_a @ homogeneous(translation=[0.0, 0.0, 0.5]) @ homogeneous(rot_x(q[1]))
    root_from_c = root_from_b @ homogeneous(translation=q[2] * np.array([0.0, 0.6, 0.8]))
    root_from_d = root_from_c @ homogeneous(rot_z(math.pi / 2))
    assert_same_pose(arm.fk(q, "a"), root_from_a)
    assert_same_pose(arm.fk(q, "b"), root_from_b)
    assert_same_pose(arm.fk(q, "c"), root_from_c)
    assert_same_pose(arm.fk(q, "d"), root_from_d)
    # the pose of d in b: only the prismatic joint and the fixed one
    b_from_d = np.eye(4)
    b_from_d[:3, :3] = rot_z(math.pi / 2)
    b_from_d[:3, 3] = q[2] * np.array([0.0, 0.6, 0.8])
    assert_same_pose(arm.fk(q, "d", reference="b"), b_from_d)
    assert np.array_equal(arm.joint_limits_rad, [[-1.0, 1.0], [math.nan, math.nan], [0.0, 0.2]], equal_nan=True)
    assert arm.joints_moving("c") == (0, 1, 2)
    assert arm.default_mount_link("d") == "c"


def test_branches_of_fixed_links_and_the_file_reader(tmp_path: Path) -> None:
    text = urdf(
        links("base_link", "base", "l1", "l2", "cam", "tool"),
        joint("fixed_base", "base_link", "base", "fixed", inner='<origin xyz="0 0 1"/>'),
        joint("j1", "base_link", "l1", inner='<axis xyz="0 0 1"/>'),
        joint("cam_joint", "l1", "cam", "fixed", inner='<origin xyz="0.5 0 0"/>'),
        joint("j2", "l1", "l2", inner='<axis xyz="0 1 0"/>'),
        joint("tool_joint", "l2", "tool", "fixed"),
        '<transmission name="t"><type>x</type></transmission><gazebo reference="l1"/>',
        name="fanuc_toy",
    )
    path = tmp_path / "toy.urdf"
    path.write_text(text)
    arm = UrdfArm.from_urdf(path)
    assert arm.source == str(path)
    assert arm.name == "fanuc_toy"
    assert arm.joint_names == ("j1", "j2")
    assert arm.reference_frame == "base"
    assert set(arm.link_names) == {"base_link", "base", "l1", "l2", "cam", "tool"}
    assert np.isnan(arm.joint_limits_rad).all()
    assert arm.default_mount_link("cam") == "l1"
    assert arm.joints_moving("cam") == (0,)
    expected = np.eye(4)
    expected[:3, :3] = rot_z(0.5)
    expected[:3, 3] = expected[:3, :3] @ [0.5, 0.0, 0.0] - [0.0, 0.0, 1.0]  # in base, 1 m above base_link
    assert_same_pose(arm.fk([0.5, 2.0], "cam"), expected)


# ------------------------------------------------ refusals


def _two_links(kind: str, inner: str = "") -> str:
    return urdf(links("a", "b"), joint("j", "a", "b", kind, inner=inner))


@pytest.mark.parametrize(
    "text, match",
    [
        ("this is not xml", r"^<text>: not XML \("),
        ('<sdf version="1.6"><model name="m"/></sdf>', r"^<text>: the root element is <sdf>; a URDF is a <robot>$"),
        ('<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:macro name="m"/></robot>', r"is xacro, not URDF; expand it first"),
        (urdf(), r"has no <link>"),
        (urdf(links("a", "a")), r"link 'a' is defined twice"),
        (urdf(links("a", "b"), joint("j", "a", "ghost")), r"^<text>: joint 'j' names unknown child link 'ghost'; links are a, b$"),
        (urdf(links("a", "b"), joint("j", "nowhere", "b")), r"joint 'j' names unknown parent link 'nowhere'"),
        (urdf(links("a", "b", "c"), joint("j1", "a", "c"), joint("j2", "b", "c")),
         r"link 'c' has two parents: joint 'j1' \(from 'a'\) and joint 'j2' \(from 'b'\)"),
        (urdf(links("r", "b", "c"), joint("j1", "c", "b"), joint("j2", "b", "c"), joint("j0", "r", "b")), r"two parents"),
        (urdf(links("r", "b", "c"), joint("j1", "c", "b"), joint("j2", "b", "c")),
         r"^<text>: the joints form a cycle through links (b -> c -> b|c -> b -> c)$"),
        (urdf(links("a"), joint("j", "a", "a")), r"joint 'j' joins link 'a' to itself \(a cycle\)"),
        (urdf(links("a", "b", "c"), joint("j", "a", "b")), r"^<text>: more than one root link \(a, c\); a URDF is one tree$"),
        (_two_links("revolute", '<mimic joint="other" multiplier="1"/>'), r"joint 'j' is a mimic joint"),
        (_two_links("planar"), r"joint 'j' is planar; only fixed, revolute, continuous and prismatic joints are supported"),
        (_two_links("floating"), r"joint 'j' is floating; only fixed"),
        (_two_links("spherical"), r"joint 'j' has type 'spherical'; expected one of fixed, revolute, continuous, prismatic"),
        (_two_links("fixed"), r"has no actuated joint"),
        (urdf(links("r", "a", "b"), joint("ja", "r", "a"), joint("jb", "r", "b")),
         r"actuated joints '(ja|jb)' and '(ja|jb)' lie on different branches; .* one chain from the root"),
        (urdf(links("r", "s", "a", "b"), joint("js", "r", "s", "fixed"), joint("ja", "s", "a"), joint("jb", "r", "b", "prismatic")),
         r"lie on different branches"),
        (_two_links("revolute", '<origin xyz="0 0"/>'), r"joint 'j' origin xyz is '0 0'; expected 3 finite numbers"),
        (_two_links("revolute", '<origin rpy="0 zero 0"/>'), r"joint 'j' origin rpy is '0 zero 0'; expected 3 numbers"),
        (_two_links("revolute", '<axis xyz="0 0 0"/>'), r"joint 'j' has axis xyz '0 0 0'; expected a non-zero vector"),
        (_two_links("revolute", '<limit lower="low" upper="1"/>'), r"joint 'j' limit lower='low'; expected a number"),
        (urdf(links("a", "b"), '<joint name="j" type="revolute"><parent link="a"/></joint>'), r"joint 'j' has no <child link=...>"),
        (urdf(links("a", "b", "c"), joint("j", "a", "b"), joint("j", "b", "c")), r"joint 'j' is defined twice"),
    ],
)
def test_bad_urdfs_are_refused_in_one_line(text: str, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        UrdfArm.from_urdf_text(text)
    assert "\n" not in str(info.value)


def test_errors_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text(urdf(links("a", "b"), joint("j", "a", "ghost")))
    with pytest.raises(InputError, match=rf"^{path}: joint 'j' names unknown child link 'ghost'"):
        UrdfArm.from_urdf(path)
    with pytest.raises(InputError, match=r"missing.urdf: file not found"):
        UrdfArm.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(InputError, match=r"is a folder"):
        UrdfArm.from_urdf(tmp_path)
    with pytest.raises(InputError, match=r"^cell.urdf: not XML"):
        UrdfArm.from_urdf_text("<robot>", source="cell.urdf")


def test_bad_queries_are_refused(lrmate) -> None:
    _, arm = lrmate
    q = np.zeros(6)
    with pytest.raises(InputError, match=r"unknown link 'lnk_3' of lrmate200id \(.*lrmate200id.urdf\); links include link_3, "):
        arm.fk(q, "lnk_3")
    with pytest.raises(InputError, match=r"unknown reference 'world'"):
        arm.fk(q, "tool0", reference="world")
    with pytest.raises(InputError, match=r"q_rad: expected shape \(6,\) or \(N, 6\) .*joint_1, .*got \(5,\)"):
        arm.fk(np.zeros(5), "tool0")
    with pytest.raises(InputError, match=r"q_rad: expected shape .* got \(2, 3, 6\)"):
        arm.fk(np.zeros((2, 3, 6)), "tool0")
    with pytest.raises(InputError, match=r"q_rad: expected finite joint angles"):
        arm.fk([0, 0, 0, math.nan, 0, 0], "tool0")
    with pytest.raises(InputError, match=r"unknown link 'camera' .*"):
        arm.joints_moving("camera")
    with pytest.raises(InputError, match=r"unknown camera link 'camera'.*camera_optical"):
        arm.default_mount_link("camera")
    with pytest.raises(InputError, match=r"camera link 'base' of lrmate200id \(.*\) never moves"):
        arm.default_mount_link("base")
    with pytest.raises(InputError, match=r"unknown link 'ghost'"):
        arm.parent_joint("ghost")
    with pytest.raises(InputError, match=r"unknown link 'lnk_3'"):
        camera_pose(arm, np.eye(4), q, mount_link="lnk_3")
