"""Tests of the robot zoo: example-robot-data arms with generated primitive geometry, their views and default cells.

One engine against another (pinocchio against pybullet's link states, the generated URDF against the package's own),
and ground truth end to end (a noise-free twin run on every arm recovers the true camera pose).
"""

from __future__ import annotations

import dataclasses
import json
import importlib.metadata
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

import calib
from robots import available_robots, load_robot
from robots._zoo import ZOO_ARMS, ZooArm, example_robot_data_dir, generated_urdf_text
from sim.cell.geometry import urdf_collision_shapes
from sim.cell.scene import Scene, TargetPlacement
from sim.twin.run import TwinConfig, run_twin
from sim.twin.views import (
    View,
    capture_joints_for_view,
    capture_problems,
    choose_tool,
    derive_defaults,
    measure_view,
    placement_for_view,
    resolve_cell,
    robot_defaults,
    target_visibility,
)
from sim.cli import main

ZOO = ("ur3", "ur5", "ur10")
ATOL_M = 1e-9  # engine against engine
ATOL_RAD = 1e-9
ATOL_SAME_MODEL = 1e-12  # the generated URDF's pinocchio model against the package's
N_RANDOM_CONFIGURATIONS = 20
SEED = 20240611
#: Noise-free acceptance (issue): < 0.01 mm and < 0.001 deg, as for the LR Mate.
NOISE_FREE_TRANSLATION_MM = 0.01
NOISE_FREE_ROTATION_DEG = 0.001
#: A test-only spec of the Unitree Z1: no tool0 and a gripper joint, the generator's other paths.
Z1 = ZooArm(source="z1_description/urdf/z1.urdf", camera_link="link03", ready_deg=(0.0, 90.0, -75.0, 45.0, 0.0, 0.0),
            description="Unitree Z1 (test)", drop_joints=("jointGripper",), tool0_parent="gripperStator", tool0_rpy=(0.0, math.pi / 2, 0.0))


def random_configurations(robot, n: int, *, seed: int) -> np.ndarray:
    """(n, 6) URDF joint angles, radians, uniform within the limits (within +-pi for the UR's +-2 pi joints)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(robot.lower_rad, -np.pi), np.minimum(robot.upper_rad, np.pi), size=(n, 6))


def rotation_angle_rad(a: np.ndarray, b: np.ndarray) -> float:
    return 2.0 * math.asin(min(1.0, np.linalg.norm(a - b) / (2.0 * math.sqrt(2.0))))


def matrix_from_position_quat_xyzw(position, quat_xyzw) -> np.ndarray:
    x, y, z, w = np.asarray(quat_xyzw, dtype=np.float64) / np.linalg.norm(quat_xyzw)
    m = np.eye(4)
    m[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    m[:3, 3] = position
    return m


@pytest.fixture
def with_z1(monkeypatch):
    monkeypatch.setitem(ZOO_ARMS, "z1", Z1)
    return "z1"


# ------------------------------------------------------------------ loading


def test_the_zoo_is_available() -> None:
    assert set(ZOO) | {"lrmate200id"} <= set(available_robots())
    for name in ZOO:
        robot = load_robot(name)
        assert robot.model.nq == 6 and len(robot.joint_names) == 6
        assert robot.root_frame == "base_link"
        assert {"base", "tool0", "tcp", "torch_tip", "camera_mount", "camera_optical"} <= set(robot.frame_names)
        assert robot.camera_link == "forearm_link"
        assert robot.source_urdf_path.is_file() and robot.source_urdf_path.is_relative_to(example_robot_data_dir())
        assert robot.urdf_path.read_text() == generated_urdf_text(name)  # the cached file is the generated text


def test_missing_package_names_what_was_searched(monkeypatch) -> None:
    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    import cmeel.consts

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    monkeypatch.setattr(cmeel.consts, "SITELIB", "/nonexistent/site-packages")
    with pytest.raises(FileNotFoundError, match=r"example-robot-data.*searched: importlib.metadata: no distribution.*/nonexistent/site-packages"):
        load_robot("ur5")


def test_tool_is_only_for_zoo_arms() -> None:
    from robots import LRMATE_TORCH

    with pytest.raises(ValueError, match=r"only zoo arms take tool="):
        load_robot("lrmate200id", tool=LRMATE_TORCH)


# ------------------------------------------------------------------ kinematics: the package's own


def _joints_by_name(path) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}


@pytest.mark.parametrize("name", [*ZOO, "z1"])
def test_generated_urdf_copies_the_package_joints(name, with_z1) -> None:
    robot = load_robot(name)
    source, generated = _joints_by_name(robot.source_urdf_path), _joints_by_name(robot.urdf_path)
    for jname in robot.joint_names:
        for tag in ("origin", "axis", "limit", "parent", "child"):
            assert source[jname].find(tag).attrib == generated[jname].find(tag).attrib, (jname, tag)
    # The package's own model (meshes ignored) places every shared frame where the generated one does.
    source_model = pin.buildModelFromUrdf(str(robot.source_urdf_path))
    data = source_model.createData()
    arm_ids = [source_model.getJointId(j) for j in robot.joint_names]
    for q_rad in random_configurations(robot, 5, seed=SEED):
        q_source = pin.neutral(source_model)
        for jid, angle in zip(arm_ids, q_rad):
            q_source[source_model.idx_qs[jid]] = angle
        pin.framesForwardKinematics(source_model, data, q_source)
        root_id = source_model.getFrameId(robot.root_frame, pin.FrameType.BODY)
        ours = robot.fk_all(q_rad, reference=robot.root_frame)
        for frame in source_model.frames:
            if frame.type != pin.FrameType.BODY or frame.name not in ours:
                continue
            theirs = (data.oMf[root_id].inverse() * data.oMf[source_model.getFrameId(frame.name, pin.FrameType.BODY)]).homogeneous
            np.testing.assert_allclose(ours[frame.name], theirs, atol=ATOL_SAME_MODEL, err_msg=frame.name)


@pytest.mark.parametrize("name", [*ZOO, "z1"])
def test_generated_geometry_is_primitive(name, with_z1) -> None:
    robot = load_robot(name)
    text = robot.urdf_path.read_text()
    assert "<mesh" not in text and "package://" not in text
    # What the ray caster and the collision checks see: every arm link, the base, the camera and the torch.
    shaped = {link for link, *_ in urdf_collision_shapes(str(robot.urdf_path))}
    joints = _joints_by_name(robot.urdf_path)
    arm_links = {joints[j].find("child").get("link") for j in robot.joint_names}
    assert arm_links | {robot.root_frame, "camera_mount", "torch", "torch_tip"} <= shaped


# ------------------------------------------------------------------ kinematics: pinocchio against pybullet


def _pybullet_link_frames(client: int, body: int, robot, q_rad) -> dict[str, np.ndarray]:
    """world_from_link of every link in double precision: the COM pose composed with the inverse local inertial frame."""
    infos = [p.getJointInfo(body, j, physicsClientId=client) for j in range(p.getNumJoints(body, physicsClientId=client))]
    joint_index = {info[1].decode(): info[0] for info in infos}
    for jname, angle in zip(robot.joint_names, q_rad):
        p.resetJointState(body, joint_index[jname], float(angle), physicsClientId=client)
    com_position, com_quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    inertial_position, inertial_quat = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    frames = {p.getBodyInfo(body, physicsClientId=client)[0].decode():
              matrix_from_position_quat_xyzw(com_position, com_quat) @ np.linalg.inv(matrix_from_position_quat_xyzw(inertial_position, inertial_quat))}
    for info in infos:
        state = p.getLinkState(body, info[0], computeForwardKinematics=True, physicsClientId=client)
        frames[info[12].decode()] = matrix_from_position_quat_xyzw(state[0], state[1]) @ np.linalg.inv(matrix_from_position_quat_xyzw(state[2], state[3]))
    return frames


@pytest.mark.parametrize("name", [*ZOO, "z1"])
def test_fk_matches_pybullet_link_states(name, with_z1) -> None:
    robot = load_robot(name)
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(robot.urdf_path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        worst_m = worst_rad = 0.0
        for q_rad in random_configurations(robot, N_RANDOM_CONFIGURATIONS, seed=SEED + 1):
            ours = robot.fk_all(q_rad, reference=robot.root_frame)
            frames = _pybullet_link_frames(client, body, robot, q_rad)
            assert set(frames) == set(robot.frame_names)
            for link, world_from_link in frames.items():
                worst_m = max(worst_m, float(np.linalg.norm(world_from_link[:3, 3] - ours[link][:3, 3])))
                worst_rad = max(worst_rad, rotation_angle_rad(world_from_link[:3, :3], ours[link][:3, :3]))
    finally:
        p.disconnect(physicsClientId=client)
    assert worst_m < ATOL_M
    assert worst_rad < ATOL_RAD


@pytest.mark.parametrize("name", ZOO)
def test_camera_frames(name) -> None:
    """camera_optical is x right, y down, z forward: z along camera_mount's x (the view), y along its -z (down)."""
    robot = load_robot(name)
    mount_from_optical = robot.fk(robot.ready_rad, "camera_optical", reference="camera_mount")
    np.testing.assert_allclose(mount_from_optical[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(mount_from_optical[:3, 3], 0.0, atol=1e-15)
    assert robot.joints_moving("camera_optical") == (0, 1, 2)  # on the forearm: the wrist does not move it
    # The camera body meets the forearm link only where the bracket's post holds it (under the body's centre).
    from robots._zoo import CAMERA_BOX_CENTRE_X_M, CAMERA_BOX_M

    with Scene(robot, calib.load_target()) as scene:
        scene.set_joints(robot.ready_rad)
        pts = p.getClosestPoints(scene.robot_id, scene.robot_id, 0.005, linkIndexA=scene.link_index["camera_mount"],
                                 linkIndexB=scene.link_index["forearm_link"], physicsClientId=scene.client)
        post_top = calib.apply_transform(scene.world_from_link("camera_mount"), np.array([[CAMERA_BOX_CENTRE_X_M, 0.0, -CAMERA_BOX_M[2] / 2]]))[0]
        assert pts and all(np.linalg.norm(np.array(pt[5]) - post_top) < 0.02 for pt in pts)


# ------------------------------------------------------------------ defaults and views


@pytest.mark.parametrize("name", ZOO)
def test_default_tool_is_the_searched_one(name) -> None:
    tool, defaults = choose_tool(name)
    assert tool == ZOO_ARMS[name].tool
    assert defaults.capture_joints_deg == robot_defaults(name).capture_joints_deg


def test_the_search_is_deterministic() -> None:
    robot = load_robot("ur5")
    a, b = derive_defaults(robot), derive_defaults(load_robot("ur5"))
    assert a.capture_joints_deg == b.capture_joints_deg and a.placement == b.placement and a.view == b.view
    assert robot_defaults("ur5").capture_joints_deg == a.capture_joints_deg


@pytest.mark.parametrize("name", ZOO)
def test_default_cell_is_seen_reached_and_collision_free(name) -> None:
    robot = load_robot(name)
    d = robot_defaults(name)
    target = calib.load_target()
    profile_min, profile_max = 0.6, 1.6  # the Zivid's working range
    with Scene(robot, target, d.placement) as scene:
        q = np.radians(d.capture_joints_deg)
        seen = target_visibility(scene, q)
        assert seen["visible"], seen
        assert profile_min < seen["depth_min_m"] and seen["depth_max_m"] < profile_max
        assert capture_problems(scene, q) == []
        # capture_joints_for_view gives the default joints back for the default view, to the IK's tolerance.
        q_view = capture_joints_for_view(robot, scene, distance_m=d.view.distance_m, elevation_deg=d.view.elevation_deg)
        np.testing.assert_allclose(q_view, q, atol=1e-9)
        view, off_axis = measure_view(robot, target, d.placement, q_view)
        assert view.distance_m == pytest.approx(d.view.distance_m, abs=1e-9)
        assert view.elevation_deg == pytest.approx(d.view.elevation_deg, abs=1e-7)
        assert abs(view.azimuth_deg) < 1e-7 and off_axis < 1e-7


def test_a_fixed_target_leaves_the_forearm_camera_few_views() -> None:
    """Three joints move the camera, a view fixes five numbers: the LR Mate's own default view is 0.26 deg off its pose."""
    robot = load_robot("lrmate200id")
    d = robot_defaults("lrmate200id")
    assert d.off_axis_deg == pytest.approx(0.257, abs=1e-3)
    with Scene(robot, calib.load_target()) as scene:
        with pytest.raises(ValueError, match=r"view \(distance 1 m, elevation 40 deg, azimuth 0 deg\) is unreachable for robot 'lrmate200id'.*"
                                             r"moves with 3 joints \(joint_1, joint_2, joint_3\)"):
            capture_joints_for_view(robot, scene, distance_m=1.0, elevation_deg=40.0)
    with pytest.raises(ValueError, match=r"elevation must be between 0 and 90"):
        View(1.0, 95.0)


@pytest.mark.parametrize(("name", "view"), [("lrmate200id", (1.0, 40.0, 10.0)), ("ur5", (0.8, 50.0, -15.0))])
def test_placement_for_view_realises_it(name, view) -> None:
    robot = load_robot(name)
    target = calib.load_target()
    distance, elevation, azimuth = view
    placement, q = placement_for_view(robot, target, distance_m=distance, elevation_deg=elevation, azimuth_deg=azimuth)
    got, off_axis = measure_view(robot, target, placement, q)
    assert got.distance_m == pytest.approx(distance, abs=1e-9) and got.elevation_deg == pytest.approx(elevation, abs=1e-7)
    assert got.azimuth_deg == pytest.approx(azimuth, abs=1e-7) and off_axis < 1e-7
    with Scene(robot, target, placement) as scene:
        q_view = capture_joints_for_view(robot, scene, distance_m=distance, elevation_deg=elevation, azimuth_deg=azimuth, q0_rad=q)
    np.testing.assert_allclose(q_view, q, atol=1e-9)
    with pytest.raises(ValueError, match=r"view \(distance 1.6 m, elevation 70 deg, azimuth 0 deg\) is out of reach for robot"):
        placement_for_view(robot, target, distance_m=1.6, elevation_deg=70.0)


def test_twin_config_defaults_follow_the_robot() -> None:
    lrmate = TwinConfig()
    assert lrmate.capture_joints_deg is None and lrmate.placement is None  # plain data: the defaults are resolved, not filled in
    cell = resolve_cell(lrmate)
    assert cell.capture_joints_deg == (-9.0, -32.0, -32.0, 0.0, 10.0, 0.0) and cell.placement == TargetPlacement() and cell.default_pose
    ur5 = resolve_cell(dataclasses.replace(lrmate, robot="ur5"))
    assert ur5.robot.name == "ur5" and ur5.placement == robot_defaults("ur5").placement
    np.testing.assert_array_equal(ur5.capture_joints_rad, np.radians(robot_defaults("ur5").capture_joints_deg))
    viewed_config = dataclasses.replace(lrmate, robot="ur5", camera_view=(0.8, 50.0))
    assert viewed_config.capture_joints_deg is None and viewed_config.placement is None
    viewed = resolve_cell(viewed_config)
    assert viewed.view == View(0.8, 50.0) and not viewed.default_pose and viewed.placement != ur5.placement
    placement, q_view = placement_for_view(ur5.robot, ur5.target, distance_m=0.8, elevation_deg=50.0)
    assert viewed.placement == placement
    got, off_axis = measure_view(ur5.robot, ur5.target, viewed.placement, viewed.capture_joints_rad)
    assert got.distance_m == pytest.approx(0.8, abs=1e-9) and got.elevation_deg == pytest.approx(50.0, abs=1e-7) and off_axis < 1e-7
    again = resolve_cell(dataclasses.replace(viewed_config, camera_view=None))
    np.testing.assert_array_equal(again.capture_joints_rad, ur5.capture_joints_rad)
    explicit = resolve_cell(TwinConfig(robot="ur5", placement=TargetPlacement((0.5, 0.1), 150.0)))
    assert explicit.placement == TargetPlacement((0.5, 0.1), 150.0) and explicit.default_pose
    by_hand = resolve_cell(TwinConfig(capture_joints_deg=(-9.0, -30.0, -32.0, 0.0, 10.0, 0.0)))
    assert not by_hand.default_pose and by_hand.view is None
    with pytest.raises(ValueError, match=r"camera_view or capture_joints_deg, not both"):
        TwinConfig(camera_view=(0.9, 45.0), capture_joints_deg=(0.0,) * 6)
    with pytest.raises(ValueError, match=r"camera_view must be \(distance_m, elevation_deg\)"):
        TwinConfig(camera_view=(0.9,))
    with pytest.raises(ValueError, match=r"unknown robot 'kr6'"):
        TwinConfig(robot="kr6")


# ------------------------------------------------------------------ ground truth end to end


@pytest.fixture(scope="module", params=ZOO)
def noise_free(request):
    return run_twin(TwinConfig(robot=request.param, noise=False))


def test_noise_free_run_recovers_truth(noise_free) -> None:
    e = noise_free.errors
    assert e["translation_error_mm"] < NOISE_FREE_TRANSLATION_MM
    assert e["rotation_error_deg"] < NOISE_FREE_ROTATION_DEG
    assert e["vertex_detection_error_max_mm"] < NOISE_FREE_TRANSLATION_MM
    assert noise_free.touch.min_clearance_m >= 1e-3
    truth_base = calib.apply_transform(noise_free.base_from_camera_true, noise_free.vertices_camera_true)
    assert np.abs(noise_free.touch.touched_base - truth_base).max() < 1e-8


def test_noise_free_run_at_a_view(tmp_path) -> None:
    """TwinConfig(camera_view=...) places the target for the view and captures from it."""
    result = run_twin(TwinConfig(robot="ur10", noise=False, camera_view=(1.0, 40.0)))
    assert result.errors["translation_error_mm"] < NOISE_FREE_TRANSLATION_MM
    assert result.errors["rotation_error_deg"] < NOISE_FREE_ROTATION_DEG
    placement, _ = placement_for_view(load_robot("ur10"), calib.load_target(), distance_m=1.0, elevation_deg=40.0)
    view, off_axis = measure_view(load_robot("ur10"), calib.load_target(), placement, result.capture_joints_rad)
    assert view.distance_m == pytest.approx(1.0, abs=1e-9) and view.elevation_deg == pytest.approx(40.0, abs=1e-7)


def test_robots_command_lists_the_zoo(capsys) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in ("lrmate200id", *ZOO):
        assert f"\n{name} " in out
    assert "ur_description/urdf/ur5_robot.urdf" in out


def test_demo_command_takes_a_robot(tmp_path, capsys) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--robot", "ur3", "--no-noise", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "robot ur3" in printed and "rotation of base_from_camera" in printed
    assert main(["demo", "--robot", "kr6", "--out", str(tmp_path / "other")]) == 2
    assert "unknown robot 'kr6'" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["lrmate200id", "ur5", "ur10"])
def test_the_default_cell_serves_the_kinect_too(name) -> None:
    """The search looks for the Zivid; these arms' default views also lie within the Kinect's 0.8-4.0 m."""
    d = robot_defaults(name)
    with Scene(load_robot(name), calib.load_target(), d.placement) as scene:
        seen = target_visibility(scene, np.radians(d.capture_joints_deg), camera="kinect360")
    assert seen["visible"], seen


def test_a_noise_free_kinect_run_on_a_zoo_arm_recovers_truth() -> None:
    result = run_twin(TwinConfig(robot="ur5", camera="kinect360", noise=False))
    assert result.errors["translation_error_mm"] < NOISE_FREE_TRANSLATION_MM
    assert result.errors["rotation_error_deg"] < NOISE_FREE_ROTATION_DEG


def test_the_ur3_default_cell_is_refused_for_the_kinect(tmp_path, capsys) -> None:
    """Its default view (0.75 m) is nearer than the Kinect's minimum range, and the search finds no view the UR3 reaches beyond it."""
    out = tmp_path / "demo"
    assert main(["demo", "--robot", "ur3", "--camera", "kinect360", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "robot 'ur3': its capture pose sees the target at 0.698-0.829 m, outside the kinect360 working range 0.80-4.00 m" in err
    assert "Traceback" not in err and not out.exists()


def test_capture_and_studies_take_a_robot(tmp_path, capsys) -> None:
    """`cubecal capture --robot` and the studies run at the arm's default cell; a camera that cannot see it from there is refused."""
    cloud, truth = tmp_path / "cloud.ply", tmp_path / "truth.json"
    assert main(["capture", "--camera", "zivid-one-plus-m", "--robot", "ur5", "--out", str(cloud), "--truth-out", str(truth)]) == 0
    doc = json.loads(truth.read_text())
    assert doc["robot"] == "ur5"
    d = robot_defaults("ur5")
    with Scene(load_robot("ur5"), calib.load_target(), d.placement) as scene:
        scene.set_joints(np.radians(d.capture_joints_deg))
        world_from_camera = scene.world_from_link("camera_optical")
        expected = calib.apply_transform(calib.invert_transform(world_from_camera) @ scene.world_from_target, scene.target.vertices_target)
    np.testing.assert_allclose(np.array(doc["vertices_camera_m"]), expected, atol=1e-12)
    # The calibrator finds the piece in that capture.
    located = calib.locate_vertices(calib.read_cloud(cloud), target=calib.load_target(), rng=np.random.default_rng(0))
    assert np.abs(located.vertices_camera - expected).max() < 1e-3

    assert main(["capture", "--camera", "kinect360", "--robot", "ur3", "--out", str(tmp_path / "k.ply")]) == 2
    assert "outside the kinect360 working range" in capsys.readouterr().err and not (tmp_path / "k.ply").exists()

    out = tmp_path / "study"
    assert main(["study", "robot-repeatability", "--robot", "ur10", "--repetitions", "3", "--out", str(out)]) == 0
    assert len((out / "robot_repeatability.csv").read_text().splitlines()) == 1 + 3 * 15
    assert main(["study", "camera-repeatability", "--camera", "zivid-one-plus-m", "--robot", "ur5", "--captures", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "15 distances from 2 captures" in printed
    assert main(["study", "camera-repeatability", "--camera", "kinect360", "--robot", "ur3", "--captures", "2", "--out", str(tmp_path / "k")]) == 2


@pytest.mark.slow  # a search of every view (88 s): the default run must stay near 15 minutes
def test_the_ur3_has_no_cell_for_the_kinect() -> None:
    """Why the UR3 is refused with the Kinect: the search, asked for a view the Kinect sees the whole piece from, passes none."""
    with pytest.raises(ValueError, match="no default capture pose for robot 'ur3'") as info:
        derive_defaults(load_robot("ur3"), cameras=("kinect360",))
    print(f"\n{info.value}")


def test_a_sweep_records_the_ur3_with_the_kinect_as_refused() -> None:
    from sim.sweeps.sweep import SweepSpec, build_trials
    from sim.sweeps.trial import run_trial

    (spec,) = build_trials(SweepSpec(levels={"robot": ["ur3"], "camera": ["kinect360"]}, trials=1, seed=0))
    row = run_trial(spec)
    assert row["status"].startswith("refused: robot 'ur3': its capture pose sees the target at 0.698-0.829 m"), row["status"]
    assert row["verdict"] == "fail" and row["within_bound95"] is False


def test_the_robots_page_describes_each_arm_as_the_code_does() -> None:
    """The how-to's table of arms (docs/howto/robots.md): each row's reach, default view and target position are what
    ``cubecal robots`` prints from the descriptions (its results column is rendered from tests/golden.json and checked
    by tests/test_golden.py)."""
    import re

    from _docs import page

    rows = {}
    for line in page("howto/robots").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] in available_robots():
            rows[cells[0]] = cells[1:4]
    assert set(rows) == set(available_robots()), sorted(rows)
    for name, (reach, view, target) in rows.items():
        d = robot_defaults(name)
        assert float(reach) == round(load_robot(name).reach_m, 3), (name, reach)
        distance, elevation = re.match(r"([0-9.]+) m, ([0-9.]+)°", view).groups()
        decimals = len(distance.split(".")[1])
        assert float(distance) == round(d.view.distance_m, decimals) and math.isclose(float(elevation), d.view.elevation_deg, abs_tol=0.05 + 1e-9), (name, view)
        x, y = (float(v.replace("−", "-")) for v in re.match(r"\(([-−0-9.]+), ([-−0-9.]+)\)", target).groups())
        assert math.isclose(x, d.placement.center_xy_m[0], abs_tol=5e-4) and math.isclose(y, d.placement.center_xy_m[1], abs_tol=5e-4), (name, target)
