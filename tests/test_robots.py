"""Tests of the ``robots`` package: kinematics of the LR Mate 200iD model.

One engine is checked against another (pinocchio against pybullet's link
states), both against the FANUC controller cases in
``tests/data/``, and analytic results against numeric ones
(Jacobian against finite differences, IK against FK).
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import hypothesis.extra.numpy as hnp
import numpy as np
import pinocchio as pin
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from robots import (
    IKError,
    IKResult,
    Robot,
    available_robots,
    fanuc_from_urdf_joints,
    load_robot,
    urdf_from_fanuc_joints,
)

REFERENCE_DIR = Path(__file__).resolve().parent / "data"  # a copy of the controller cases, with their source (tests/data/README.md)
CONTROLLER_CASES_PATH = REFERENCE_DIR / "fanuc_lrmate200id_r30ib_fk.json"

ATOL_M = 1e-9  # engine against engine, IK against FK
ATOL_RAD = 1e-9
ATOL_CONTROLLER_M = 1e-6  # 0.001 mm: a model outside this has wrong kinematics
ATOL_CONTROLLER_RAD = 1e-6
# pybullet's worldLinkFramePosition/Orientation are composed in Bullet3's
# single-precision b3Transform (b3GetLinkState), so they carry float32
# rounding (~1e-7 m, ~6e-7 rad measured) although pybullet is built in double.
ATOL_PYBULLET_FLOAT32_M = 1e-6
ATOL_PYBULLET_FLOAT32_RAD = 5e-6
# Central differences with step 1e-6 rad: truncation ~1e-12, rounding ~1e-10.
FD_STEP_RAD = 1e-6
ATOL_JACOBIAN = 1e-8
# The URDF stores limits rounded to 4 decimals (radians).
ATOL_URDF_ROUNDING_RAD = 5e-5
N_RANDOM_CONFIGURATIONS = 50
N_IK_ROUND_TRIPS = 20
SEED = 20240611

# method.md: LR Mate 200iD limits (deg) and velocities (deg/s).
LIMITS_DEG = [(-170, 170), (-100, 145), (-70, 205), (-190, 190), (-125, 125), (-360, 360)]
VELOCITIES_DEG_S = [450, 380, 520, 550, 545, 1000]
ALL_LINKS = (
    "base_link", "base", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6",
    "flange", "tool0", "torch", "torch_tip", "tcp",
)  # fmt: skip


# ----------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot("lrmate200id")


def random_configurations(robot: Robot, n: int, *, seed: int) -> np.ndarray:
    """(n, 6) URDF joint angles, radians, uniform within the limits."""
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_rad, robot.upper_rad, size=(n, 6))


def rotation_angle_rad(rotation_a: np.ndarray, rotation_b: np.ndarray) -> float:
    """Angle of the rotation between two (3, 3) rotation matrices, radians.

    From the Frobenius distance, ``|A - B|_F = 2 sqrt(2) sin(angle / 2)``,
    which keeps full precision near zero (unlike arccos of the trace).
    """
    distance = np.linalg.norm(rotation_a - rotation_b)
    return 2.0 * math.asin(min(1.0, distance / (2.0 * math.sqrt(2.0))))


def matrix_from_position_quat_xyzw(position, quat_xyzw) -> np.ndarray:
    """(4, 4) transform from a pybullet position and (x, y, z, w) quaternion."""
    x, y, z, w = np.asarray(quat_xyzw, dtype=np.float64) / np.linalg.norm(quat_xyzw)
    transform = np.eye(4)
    transform[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    transform[:3, 3] = position
    return transform


def rotation_about_z(angle_rad: float) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = pin.exp3(np.array([0.0, 0.0, angle_rad]))
    return transform


# ------------------------------------------------------------ loading, API


def test_public_api_is_exported() -> None:
    assert set(robots.__all__) == {
        "IKError", "IKResult", "Robot", "available_robots", "fanuc_from_urdf_joints",
        "load_robot", "urdf_from_fanuc_joints", "LRMATE_TORCH", "TorchTool", "controller_joint_convention", "robot_urdf_path",
        "ACCURACY_NOTES", "stated_absolute_accuracy_m",
    }  # fmt: skip


def test_every_robot_states_its_absolute_accuracy() -> None:
    """Issue 29: every robot description states an absolute accuracy for either kinematics, the calibrator's class values."""
    import calib

    assert set(robots.ACCURACY_NOTES) == set(robots.available_robots())
    for name in robots.available_robots():
        for kinematics in calib.ARM_KINEMATICS:
            assert robots.stated_absolute_accuracy_m(name, kinematics) == calib.ARM_ACCURACY_CLASSES_M[kinematics]
    assert calib.ARM_ACCURACY_CLASSES_M["calibrated"] < calib.ARM_ACCURACY_CLASSES_M["uncalibrated"]
    with pytest.raises(calib.InputError, match="states no absolute accuracy"):
        robots.stated_absolute_accuracy_m("ur99", "calibrated")
    docstring = " ".join(robots.__doc__.replace("*", "").split())
    assert "takes and returns URDF joint angles in radians" in docstring
    assert "joint_3 (URDF) = J3 + J2" in docstring
    assert "urdf_from_fanuc_joints" in docstring


def test_available_robots() -> None:
    assert available_robots() == ("lrmate200id", "ur10", "ur3", "ur5")


def test_unknown_robot_lists_available_names() -> None:
    with pytest.raises(ValueError, match=r"unknown robot 'kr6'; available robots: lrmate200id, ur10, ur3, ur5"):
        load_robot("kr6")


def test_urdf_is_found_beside_the_package(robot: Robot) -> None:
    package_dir = Path(robots.__file__).resolve().parent
    assert robot.urdf_path == package_dir / "lrmate200id" / "lrmate200id.urdf"
    assert robot.urdf_path.is_file()
    assert robot.name == "lrmate200id"


def test_each_load_is_a_separate_object() -> None:
    assert load_robot("lrmate200id") is not load_robot("lrmate200id")


def test_frame_names_are_every_urdf_link(robot: Robot) -> None:
    links = [link.get("name") for link in ET.parse(robot.urdf_path).getroot().iter("link")]
    assert set(robot.frame_names) == set(links)
    assert len(robot.frame_names) == len(links)
    assert robot.frame_names[0] == "base_link"
    assert set(ALL_LINKS) <= set(robot.frame_names)


def test_joint_names_and_limits_match_the_datasheet(robot: Robot) -> None:
    assert robot.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    lower_deg, upper_deg = np.array(LIMITS_DEG, dtype=float).T
    np.testing.assert_allclose(robot.lower_rad, np.deg2rad(lower_deg), atol=ATOL_URDF_ROUNDING_RAD)
    np.testing.assert_allclose(robot.upper_rad, np.deg2rad(upper_deg), atol=ATOL_URDF_ROUNDING_RAD)
    np.testing.assert_allclose(
        robot.velocity_limit_rad_s, np.deg2rad(VELOCITIES_DEG_S), atol=ATOL_URDF_ROUNDING_RAD
    )
    for array in (robot.lower_rad, robot.upper_rad, robot.velocity_limit_rad_s):
        assert array.shape == (6,)
        assert not array.flags.writeable
    assert robot.model.nq == 6


# ------------------------------------------------- forward kinematics: pybullet


@pytest.fixture(scope="module")
def pybullet_arm(robot: Robot):
    """(client, body, link index by name, joint index by name) in a DIRECT world."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(robot.urdf_path),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        infos = [
            p.getJointInfo(body, j, physicsClientId=client)
            for j in range(p.getNumJoints(body, physicsClientId=client))
        ]
        link_index = {info[12].decode(): info[0] for info in infos}
        joint_index = {info[1].decode(): info[0] for info in infos}
        yield client, body, link_index, joint_index
    finally:
        p.disconnect(physicsClientId=client)


def pybullet_link_states(robot: Robot, pybullet_arm, q_rad):
    """Per link: (world_from_link in double, world_from_link as pybullet reports it).

    The double-precision link frame is the centre-of-mass pose composed with
    the inverse local inertial frame, both sent as doubles; this is what
    b3GetLinkState computes for worldLinkFrame*, there in single precision.
    """
    client, body, link_index, joint_index = pybullet_arm
    for name, angle_rad in zip(robot.joint_names, q_rad):
        p.resetJointState(body, joint_index[name], angle_rad, physicsClientId=client)
    states = {}
    com_position, com_quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    inertial_position, inertial_quat = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    world_from_base = matrix_from_position_quat_xyzw(
        com_position, com_quat
    ) @ np.linalg.inv(matrix_from_position_quat_xyzw(inertial_position, inertial_quat))
    base_name = p.getBodyInfo(body, physicsClientId=client)[0].decode()
    states[base_name] = (world_from_base, world_from_base)
    for name, index in link_index.items():
        state = p.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)
        world_from_com = matrix_from_position_quat_xyzw(state[0], state[1])
        link_from_com = matrix_from_position_quat_xyzw(state[2], state[3])
        world_from_link = world_from_com @ np.linalg.inv(link_from_com)
        reported = matrix_from_position_quat_xyzw(state[4], state[5])
        states[name] = (world_from_link, reported)
    return states


def test_pybullet_sees_every_link(robot: Robot, pybullet_arm) -> None:
    states = pybullet_link_states(robot, pybullet_arm, np.zeros(6))
    assert set(states) == set(robot.frame_names)


def test_fk_matches_pybullet_link_frames(robot: Robot, pybullet_arm) -> None:
    worst_m = worst_rad = 0.0
    for q_rad in random_configurations(robot, N_RANDOM_CONFIGURATIONS, seed=SEED):
        base_link_from = robot.fk_all(q_rad, reference="base_link")
        for name, (world_from_link, _) in pybullet_link_states(robot, pybullet_arm, q_rad).items():
            # pybullet's world is base_link: loadURDF puts the root link frame at the origin.
            worst_m = max(
                worst_m, np.linalg.norm(world_from_link[:3, 3] - base_link_from[name][:3, 3])
            )
            worst_rad = max(
                worst_rad, rotation_angle_rad(world_from_link[:3, :3], base_link_from[name][:3, :3])
            )
    assert worst_m < ATOL_M
    assert worst_rad < ATOL_RAD


def test_pybullet_reported_link_frame_is_the_link_frame_in_float32(
    robot: Robot, pybullet_arm
) -> None:
    """worldLinkFramePosition/Orientation (indices 4, 5) agree to float32 precision only."""
    worst_m = worst_rad = 0.0
    for q_rad in random_configurations(robot, N_RANDOM_CONFIGURATIONS, seed=SEED):
        base_link_from = robot.fk_all(q_rad, reference="base_link")
        for name, (_, reported) in pybullet_link_states(robot, pybullet_arm, q_rad).items():
            worst_m = max(worst_m, np.linalg.norm(reported[:3, 3] - base_link_from[name][:3, 3]))
            worst_rad = max(
                worst_rad, rotation_angle_rad(reported[:3, :3], base_link_from[name][:3, :3])
            )
    assert worst_m < ATOL_PYBULLET_FLOAT32_M
    assert worst_rad < ATOL_PYBULLET_FLOAT32_RAD


# ------------------------------------ forward kinematics: FANUC controller


@pytest.fixture(scope="module")
def controller_cases() -> list[dict]:
    cases = json.loads(CONTROLLER_CASES_PATH.read_text())
    assert len(cases) == 30
    return cases


def base_from_tool0_of_case(case: dict) -> np.ndarray:
    """The controller's pose: 16 numbers column by column, translation in mm."""
    base_from_tool0 = np.array(case["end"], dtype=np.float64).reshape(4, 4, order="F")
    base_from_tool0[:3, 3] *= 1e-3  # mm -> m
    return base_from_tool0


def test_tool0_matches_fanuc_controller_cases(robot: Robot, controller_cases) -> None:
    for case in controller_cases:
        q_rad = urdf_from_fanuc_joints(np.deg2rad(case["joints"]))
        expected = base_from_tool0_of_case(case)
        base_from_tool0 = robot.fk(q_rad, "tool0", reference="base")
        assert np.linalg.norm(base_from_tool0[:3, 3] - expected[:3, 3]) < ATOL_CONTROLLER_M
        assert rotation_angle_rad(base_from_tool0[:3, :3], expected[:3, :3]) < ATOL_CONTROLLER_RAD


def test_ik_reaches_fanuc_controller_poses(robot: Robot, controller_cases) -> None:
    for case in controller_cases:
        base_from_tool0 = base_from_tool0_of_case(case)
        result = robot.ik(base_from_tool0, frame="tool0", reference="base")
        assert result.converged
        reached = robot.fk(result.q_rad, "tool0", reference="base")
        assert np.linalg.norm(reached[:3, 3] - base_from_tool0[:3, 3]) < ATOL_M
        assert rotation_angle_rad(reached[:3, :3], base_from_tool0[:3, :3]) < ATOL_RAD


# -------------------------------------------- forward kinematics: structure


def matrix_from_urdf_origin(xyz: str | None, rpy: str | None) -> np.ndarray:
    """(4, 4) transform of a URDF ``<origin>``: rpy is fixed-axis, R = Rz(y) Ry(p) Rx(r)."""
    roll, pitch, yaw = (float(v) for v in (rpy or "0 0 0").split())
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rot_x = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    rot_y = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rot_z = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    transform = np.eye(4)
    transform[:3, :3] = rot_z @ rot_y @ rot_x
    transform[:3, 3] = [float(v) for v in (xyz or "0 0 0").split()]
    return transform


def matrix_from_axis_angle(axis, angle_rad: float) -> np.ndarray:
    """(4, 4) rotation about a unit axis (Rodrigues), written out independently."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    transform = np.eye(4)
    transform[:3, :3] = (
        np.eye(3) + math.sin(angle_rad) * cross + (1 - math.cos(angle_rad)) * cross @ cross
    )
    return transform


def test_every_urdf_joint_matches_its_xml(robot: Robot) -> None:
    """parent_from_child of every joint, fixed or revolute, straight from the URDF text."""
    joints = ET.parse(robot.urdf_path).getroot().findall("joint")
    for q_rad in random_configurations(robot, 5, seed=SEED + 1):
        angle_by_joint = dict(zip(robot.joint_names, q_rad))
        for joint in joints:
            origin = joint.find("origin")
            parent_from_child = matrix_from_urdf_origin(
                None if origin is None else origin.get("xyz"),
                None if origin is None else origin.get("rpy"),
            )
            if joint.get("type") == "revolute":
                axis = [float(v) for v in joint.find("axis").get("xyz").split()]
                parent_from_child = parent_from_child @ matrix_from_axis_angle(
                    axis, angle_by_joint[joint.get("name")]
                )
            else:
                assert joint.get("type") == "fixed"
            parent = joint.find("parent").get("link")
            child = joint.find("child").get("link")
            np.testing.assert_allclose(
                robot.fk(q_rad, child, reference=parent), parent_from_child, atol=ATOL_M
            )


def test_base_is_base_link_raised_330_mm(robot: Robot) -> None:
    for q_rad in random_configurations(robot, 3, seed=SEED + 13):
        base_link_from_base = robot.fk(q_rad, "base", reference="base_link")
        np.testing.assert_allclose(base_link_from_base[:3, :3], np.eye(3), atol=ATOL_RAD)
        np.testing.assert_allclose(base_link_from_base[:3, 3], [0, 0, 0.330], atol=ATOL_M)


def test_fk_defaults_and_self_reference(robot: Robot) -> None:
    q_rad = random_configurations(robot, 1, seed=SEED + 14)[0]
    np.testing.assert_array_equal(robot.fk(q_rad), robot.fk(q_rad, "tcp", reference="base"))
    for name in robot.frame_names:
        np.testing.assert_allclose(robot.fk(q_rad, name, reference=name), np.eye(4), atol=ATOL_M)


def test_fk_all_matches_fk(robot: Robot) -> None:
    q_rad = random_configurations(robot, 1, seed=SEED + 2)[0]
    for reference in ("base_link", "base", "link_3"):
        poses = robot.fk_all(q_rad, reference=reference)
        assert tuple(poses) == robot.frame_names
        for name, reference_from_link in poses.items():
            np.testing.assert_allclose(
                reference_from_link, robot.fk(q_rad, name, reference=reference), atol=ATOL_M
            )


@settings(max_examples=30, derandomize=True, deadline=None)
@given(
    q_fraction=hnp.arrays(np.float64, 6, elements=st.floats(0.0, 1.0)),
    frame=st.sampled_from(ALL_LINKS),
    reference=st.sampled_from(ALL_LINKS),
)
def test_fk_reversed_is_the_inverse(q_fraction, frame, reference) -> None:
    robot = load_robot("lrmate200id")
    q_rad = robot.lower_rad + q_fraction * (robot.upper_rad - robot.lower_rad)
    reference_from_frame = robot.fk(q_rad, frame, reference=reference)
    frame_from_reference = robot.fk(q_rad, reference, reference=frame)
    np.testing.assert_allclose(reference_from_frame @ frame_from_reference, np.eye(4), atol=ATOL_M)


# ---------------------------------------------------------------- Jacobian


def finite_difference_jacobian(robot: Robot, q_rad, frame: str, reference: str) -> np.ndarray:
    """Central differences of fk: [d origin / dq; angular velocity], reference axes."""
    jacobian = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = FD_STEP_RAD
        plus = robot.fk(q_rad + dq, frame, reference=reference)
        minus = robot.fk(q_rad - dq, frame, reference=reference)
        jacobian[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * FD_STEP_RAD)
        # R(q + h) R(q - h)^T = exp([w] 2h), w in reference axes
        jacobian[3:, i] = pin.log3(plus[:3, :3] @ minus[:3, :3].T) / (2 * FD_STEP_RAD)
    return jacobian


@pytest.mark.parametrize(
    ("frame", "reference"),
    [
        ("tcp", "base"),
        ("tcp", "base_link"),
        ("tool0", "base"),
        ("link_3", "base"),
        ("tcp", "link_2"),  # a moving reference: the relative motion
        ("base", "tcp"),
    ],
)
def test_jacobian_matches_finite_differences(robot: Robot, frame: str, reference: str) -> None:
    for q_rad in random_configurations(robot, 5, seed=SEED + 3):
        jacobian = robot.jacobian(q_rad, frame, reference=reference)
        assert jacobian.shape == (6, 6)
        np.testing.assert_allclose(
            jacobian, finite_difference_jacobian(robot, q_rad, frame, reference), atol=ATOL_JACOBIAN
        )


def test_jacobian_in_base_link_is_pinocchio_local_world_aligned(robot: Robot) -> None:
    q_rad = random_configurations(robot, 1, seed=SEED + 4)[0]
    data = robot.model.createData()
    frame_id = robot.model.getFrameId("tcp", pin.FrameType.BODY)
    expected = pin.computeFrameJacobian(robot.model, data, q_rad, frame_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(robot.jacobian(q_rad, "tcp", reference="base_link"), expected, atol=1e-14)
    # base is base_link translated: the same axes, so the same Jacobian
    np.testing.assert_allclose(robot.jacobian(q_rad, "tcp", reference="base"), expected, atol=1e-14)


# ------------------------------------------------------ inverse kinematics


def assert_within_limits(robot: Robot, q_rad: np.ndarray) -> None:
    assert np.all(q_rad >= robot.lower_rad) and np.all(q_rad <= robot.upper_rad)


def test_ik_round_trip(robot: Robot) -> None:
    targets_q = random_configurations(robot, N_IK_ROUND_TRIPS, seed=SEED + 5)
    starts_q = random_configurations(robot, N_IK_ROUND_TRIPS, seed=SEED + 6)
    for q_rad, q0_rad in zip(targets_q, starts_q):
        base_from_target = robot.fk(q_rad, "tcp", reference="base")
        result = robot.ik(base_from_target, q0_rad=q0_rad)
        assert isinstance(result, IKResult)
        assert result.converged
        assert result.position_error_m <= 1e-10 and result.rotation_error_rad <= 1e-9
        assert_within_limits(robot, result.q_rad)
        reached = robot.fk(result.q_rad, "tcp", reference="base")
        assert np.linalg.norm(reached[:3, 3] - base_from_target[:3, 3]) < ATOL_M
        assert rotation_angle_rad(reached[:3, :3], base_from_target[:3, :3]) < ATOL_RAD


def test_ik_free_z_rotation_round_trip(robot: Robot) -> None:
    targets_q = random_configurations(robot, N_IK_ROUND_TRIPS, seed=SEED + 7)
    starts_q = random_configurations(robot, N_IK_ROUND_TRIPS, seed=SEED + 8)
    rolls_rad = np.random.default_rng(SEED + 9).uniform(-np.pi, np.pi, N_IK_ROUND_TRIPS)
    for q_rad, q0_rad, roll_rad in zip(targets_q, starts_q, rolls_rad):
        # Rolling the target about its own z leaves the 5-DOF task unchanged.
        base_from_target = robot.fk(q_rad, "tcp", reference="base") @ rotation_about_z(roll_rad)
        result = robot.ik(base_from_target, q0_rad=q0_rad, free_z_rotation=True)
        assert result.converged
        assert_within_limits(robot, result.q_rad)
        reached = robot.fk(result.q_rad, "tcp", reference="base")
        assert np.linalg.norm(reached[:3, 3] - base_from_target[:3, 3]) < ATOL_M
        z_angle_rad = math.atan2(
            np.linalg.norm(np.cross(reached[:3, 2], base_from_target[:3, 2])),
            reached[:3, 2] @ base_from_target[:3, 2],
        )
        assert z_angle_rad < ATOL_RAD


def test_ik_in_another_reference_and_frame(robot: Robot) -> None:
    q_rad = random_configurations(robot, 1, seed=SEED + 10)[0]
    base_link_from_flange = robot.fk(q_rad, "flange", reference="base_link")
    result = robot.ik(base_link_from_flange, frame="flange", reference="base_link")
    assert result.converged
    reached = robot.fk(result.q_rad, "flange", reference="base_link")
    assert np.linalg.norm(reached[:3, 3] - base_link_from_flange[:3, 3]) < ATOL_M


def test_ik_from_a_joint_limit(robot: Robot) -> None:
    base_from_target = robot.fk(robot.ready_rad + 0.2)
    result = robot.ik(base_from_target, q0_rad=robot.lower_rad)
    assert result.converged
    assert_within_limits(robot, result.q_rad)


def test_ik_turns_half_a_revolution(robot: Robot) -> None:
    """A start exactly pi away in rotation, where log3 is at its branch cut."""
    base_from_target = robot.fk(robot.ready_rad) @ rotation_about_z(math.pi)
    result = robot.ik(base_from_target)
    assert result.converged
    reached = robot.fk(result.q_rad)
    assert rotation_angle_rad(reached[:3, :3], base_from_target[:3, :3]) < ATOL_RAD


def test_ik_is_reproducible(robot: Robot) -> None:
    base_from_target = robot.fk(random_configurations(robot, 1, seed=SEED + 11)[0])
    q0_rad = random_configurations(robot, 1, seed=SEED + 12)[0]
    first = robot.ik(base_from_target, q0_rad=q0_rad)
    second = robot.ik(base_from_target, q0_rad=q0_rad)
    np.testing.assert_array_equal(first.q_rad, second.q_rad)
    assert first.iterations == second.iterations
    third = robot.ik(base_from_target, q0_rad=q0_rad, rng=np.random.default_rng(SEED))
    assert third.converged


def test_ik_result_is_frozen(robot: Robot) -> None:
    result = robot.ik(robot.fk(robot.ready_rad))
    assert result.converged and result.iterations == 0
    with pytest.raises(AttributeError):
        result.converged = False  # type: ignore[misc]
    assert not result.q_rad.flags.writeable


def unreachable_target(robot: Robot) -> np.ndarray:
    """The tool tip 2 m from the base: beyond the 0.717 m reach plus the tool."""
    base_from_target = robot.fk(robot.ready_rad)
    base_from_target[:3, 3] = [2.0, 0.0, 0.0]
    return base_from_target


def test_ik_unreachable_target_reports_not_converged(robot: Robot) -> None:
    result = robot.ik(unreachable_target(robot))
    assert not result.converged
    assert result.position_error_m > 0.5
    assert result.iterations <= 500
    assert_within_limits(robot, result.q_rad)


def test_ik_or_raise(robot: Robot) -> None:
    base_from_target = robot.fk(robot.ready_rad + 0.1)
    assert robot.ik_or_raise(base_from_target).converged
    with pytest.raises(IKError, match=r"did not converge .* position error [0-9.e+-]+ m") as caught:
        robot.ik_or_raise(unreachable_target(robot), max_iterations=50)
    assert not caught.value.result.converged
    assert caught.value.result.iterations == 50


# ------------------------------------------------------- FANUC conversions


def test_fanuc_conversion_couples_j2_into_joint_3() -> None:
    j_rad = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    q_rad = urdf_from_fanuc_joints(j_rad)
    np.testing.assert_allclose(q_rad, [0.1, 0.2, 0.5, 0.4, 0.5, 0.6], atol=1e-15)
    np.testing.assert_array_equal(j_rad, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])  # input untouched


@settings(max_examples=50, derandomize=True, deadline=None)
@given(
    j_rad=hnp.arrays(
        np.float64,
        st.one_of(st.just((6,)), st.tuples(st.integers(1, 5), st.just(6))),
        elements=st.floats(-2 * np.pi, 2 * np.pi),
    )
)
def test_fanuc_conversion_round_trip(j_rad) -> None:
    q_rad = urdf_from_fanuc_joints(j_rad)
    assert q_rad.shape == j_rad.shape
    np.testing.assert_allclose(fanuc_from_urdf_joints(q_rad), j_rad, atol=1e-14)
    np.testing.assert_allclose(urdf_from_fanuc_joints(fanuc_from_urdf_joints(j_rad)), j_rad, atol=1e-14)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((2, 7)), np.zeros((2, 3, 6))])
def test_fanuc_conversion_rejects_bad_shapes(bad) -> None:
    with pytest.raises(ValueError, match=r"must have shape \(6,\) or \(N, 6\)"):
        urdf_from_fanuc_joints(bad)
    with pytest.raises(ValueError, match=r"must have shape \(6,\) or \(N, 6\)"):
        fanuc_from_urdf_joints(bad)


# -------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("method", ["fk", "jacobian", "fk_all"])
def test_bad_joint_angles_are_rejected(robot: Robot, method: str) -> None:
    call = getattr(robot, method)
    with pytest.raises(ValueError, match=re.escape("must have shape (6,)") + r".* got shape \(5,\)"):
        call(np.zeros(5))
    with pytest.raises(ValueError, match=r"got shape \(6, 1\)"):
        call(np.zeros((6, 1)))
    with pytest.raises(ValueError, match="must be finite"):
        call([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="must be finite"):
        call([0, 0, 0, np.inf, 0, 0])


@pytest.mark.parametrize("method", ["fk", "jacobian"])
def test_unknown_frames_are_rejected(robot: Robot, method: str) -> None:
    call = getattr(robot, method)
    with pytest.raises(ValueError, match=r"unknown frame 'no_such_link'.*valid frames: base_link, base,"):
        call(np.zeros(6), "no_such_link")
    with pytest.raises(ValueError, match=r"unknown reference frame 'world'.*valid frames:.* tcp"):
        call(np.zeros(6), "tcp", reference="world")
    with pytest.raises(ValueError, match=r"unknown frame 'joint_3'"):  # a joint, not a link
        call(np.zeros(6), "joint_3")
    with pytest.raises(ValueError, match=r"unknown reference frame 'nowhere'"):
        robot.fk_all(np.zeros(6), reference="nowhere")


def test_ik_rejects_bad_inputs(robot: Robot) -> None:
    target = robot.fk(robot.ready_rad)
    with pytest.raises(ValueError, match=r"\(4, 4\) rigid transform .* got shape \(3, 4\)"):
        robot.ik(target[:3])
    nan_target = target.copy()
    nan_target[0, 3] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        robot.ik(nan_target)
    scaled = target.copy()
    scaled[:3, :3] *= 1.01
    with pytest.raises(ValueError, match="proper rotation"):
        robot.ik(scaled)
    mirrored = target.copy()
    mirrored[:3, 0] *= -1
    with pytest.raises(ValueError, match="proper rotation"):
        robot.ik(mirrored)
    projective = target.copy()
    projective[3, 0] = 0.1
    with pytest.raises(ValueError, match=r"last row \[0, 0, 0, 1\]"):
        robot.ik(projective)
    with pytest.raises(ValueError, match="unknown frame 'tip'"):
        robot.ik(target, frame="tip")
    with pytest.raises(ValueError, match=r"q0_rad is outside the joint limits .*joint_3"):
        robot.ik(target, q0_rad=[0, 0, 4.0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"q0_rad must have shape \(6,\)"):
        robot.ik(target, q0_rad=np.zeros(7))
    with pytest.raises(ValueError, match="tol_m must be a positive number"):
        robot.ik(target, tol_m=0.0)
    with pytest.raises(ValueError, match="max_iterations must be a positive integer"):
        robot.ik(target, max_iterations=0)
