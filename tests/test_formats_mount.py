"""The mount-parented calibration files, the capture-pose warning of the base-parented ones, and the URDF splice.

The camera rides the forearm (``link_3`` on the LR Mate, ``forearm_link`` on a UR), so ``mount_from_camera``
(camera optical frame, x right, y down, z forward, in the mount link's frame) is what holds at every pose.
The URDF joint is checked by an independent engine: spliced into the LR Mate's and the UR5's descriptions,
pinocchio must place ``camera_optical`` at ``FK(mount_link) @ mount_from_camera`` at random joint angles, where
``mount_from_camera`` is the nominal one moved by a known few-millimetre, ~1-degree rigid transform (so that a
joint left as it was fails). Lengths are metres, angles radians.
"""

from __future__ import annotations

import json
import os
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio
import pytest
from scipy.spatial.transform import Rotation

import robots
from calib import (
    InputError,
    mount_easy_handeye_yaml,
    mount_transform_json_dict,
    mount_urdf_joint_snippet,
    read_easy_handeye_yaml,
    read_transform_json,
    replace_urdf_joint,
    urdf_origin_snippet,
    write_easy_handeye_yaml,
    write_mount_easy_handeye_yaml,
    write_mount_transform_json,
    write_mount_urdf_snippet,
    write_transform_json,
    write_urdf_snippet,
)
from calib.exports import easy_handeye_yaml

ATOL_FK_M = 1e-9  # camera position (metres) and rotation entries (unitless) from pinocchio vs. the expected chain
ATOL_FILE = 1e-12  # 4x4 entries recovered from a written file (translations printed to 1e-12 m)
MIN_PERTURBATION_M = 1e-3  # the perturbed camera is at least this far from the nominal one
SEED = 20240917
N_JOINT_DRAWS = 5

LRMATE_URDF = pathlib.Path(__file__).resolve().parents[1] / "robots" / "lrmate200id" / "lrmate200id.urdf"
NOMINAL_JOINT = "camera_mount-camera_optical"
CAMERA = "camera_optical"
COMMAND = "cubecal calibrate --robot NAME --joints J1,...,J6"


def perturbation() -> np.ndarray:
    """A known small rigid transform: about 1.5 deg and 5 mm."""
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_rotvec([0.012, -0.021, 0.017]).as_matrix()
    delta[:3, 3] = [0.003, -0.002, 0.004]
    return delta


def random_transforms(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(SEED)
    out = []
    for rotation in Rotation.random(n, random_state=rng):
        m = np.eye(4)
        m[:3, :3] = rotation.as_matrix()
        m[:3, 3] = rng.uniform(-0.5, 0.5, size=3)
        out.append(m)
    return out


TRANSFORMS = random_transforms(12)


def frame_pose(model: pinocchio.Model, data: pinocchio.Data, q: np.ndarray, frame: str) -> np.ndarray:
    """``world_from_frame`` (4, 4), metres, by pinocchio's forward kinematics."""
    assert model.existFrame(frame), frame
    pinocchio.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].homogeneous.copy()


def joint_draws(model: pinocchio.Model, rng: np.random.Generator) -> list[np.ndarray]:
    low = np.maximum(model.lowerPositionLimit, -np.pi)
    high = np.minimum(model.upperPositionLimit, np.pi)
    return [rng.uniform(low, high) for _ in range(N_JOINT_DRAWS)]


def joints_with_child(urdf_text: str, child: str) -> list[str]:
    return [j.get("name") for j in ET.fromstring(urdf_text).findall("joint") if j.find("child").get("link") == child]


def robot_cases() -> list[tuple[str, str]]:
    return [("lrmate200id", "link_3"), ("ur5", "forearm_link")]


def urdf_text_of(name: str) -> str:
    path = LRMATE_URDF if name == "lrmate200id" else pathlib.Path(robots.load_robot(name).urdf_path)
    return path.read_text(encoding="utf-8")


# --- the exports load ---------------------------------------------------------------------------


@pytest.mark.parametrize(("robot_name", "mount_link"), robot_cases())
def test_spliced_urdf_joint_places_the_camera_on_the_mount(robot_name: str, mount_link: str, tmp_path: pathlib.Path) -> None:
    original = urdf_text_of(robot_name)
    assert joints_with_child(original, CAMERA) == [NOMINAL_JOINT]
    nominal_model = pinocchio.buildModelFromXML(original)
    nominal_data = nominal_model.createData()
    q0 = pinocchio.neutral(nominal_model)
    mount_from_camera_nominal = (
        np.linalg.inv(frame_pose(nominal_model, nominal_data, q0, mount_link)) @ frame_pose(nominal_model, nominal_data, q0, CAMERA)
    )
    mount_from_camera = mount_from_camera_nominal @ perturbation()

    path = tmp_path / "camera_joint.urdf.xml"
    write_mount_urdf_snippet(path, mount_from_camera, mount_link=mount_link, child_frame=CAMERA, replaces_joint=NOMINAL_JOINT)
    snippet = path.read_text(encoding="utf-8")
    assert snippet == mount_urdf_joint_snippet(mount_from_camera, mount_link=mount_link, replaces_joint=NOMINAL_JOINT)
    spliced = replace_urdf_joint(original, snippet)

    assert joints_with_child(spliced, CAMERA) == [NOMINAL_JOINT]
    joint = next(j for j in ET.fromstring(spliced).findall("joint") if j.get("name") == NOMINAL_JOINT)
    assert joint.find("parent").get("link") == mount_link
    model = pinocchio.buildModelFromXML(spliced)
    data = model.createData()
    assert model.nq == nominal_model.nq
    for q in joint_draws(model, np.random.default_rng(SEED)):
        world_from_mount = frame_pose(model, data, q, mount_link)
        np.testing.assert_allclose(world_from_mount, frame_pose(nominal_model, nominal_data, q, mount_link), atol=ATOL_FK_M)
        world_from_camera = frame_pose(model, data, q, CAMERA)
        np.testing.assert_allclose(world_from_camera, world_from_mount @ mount_from_camera, atol=ATOL_FK_M)
        moved_m = np.linalg.norm(world_from_camera[:3, 3] - frame_pose(nominal_model, nominal_data, q, CAMERA)[:3, 3])
        assert moved_m > MIN_PERTURBATION_M


def test_splice_keeps_the_rest_of_the_file() -> None:
    original = urdf_text_of("lrmate200id")
    start = original.index(f'<joint name="{NOMINAL_JOINT}"')
    end = original.index("</joint>", start) + len("</joint>")
    snippet = mount_urdf_joint_snippet(perturbation(), mount_link="link_3", replaces_joint=NOMINAL_JOINT)
    spliced = replace_urdf_joint(original, snippet)
    assert spliced.startswith(original[:start])
    assert spliced.endswith(original[end:])
    assert spliced[start:len(spliced) - len(original) + end].strip().startswith("<!-- cubecal calibration, mount-parented")


def test_splice_skips_namesakes_in_comments_and_transmissions() -> None:
    urdf = (
        '<?xml version="1.0"?>\n<!-- <joint name="j"><parent link="x"/></joint> -->\n<robot name="r">\n'
        '  <link name="a"/><link name="b"/><link name="c"/>\n'
        '  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>\n'
        '  <transmission name="t"><joint name="j"><hardwareInterface>h</hardwareInterface></joint></transmission>\n'
        '  <!-- the camera: <joint name="j"> -->\n'
        '  <joint name="j" type="fixed">\n    <parent link="b"/>\n    <child link="c"/>\n  </joint>\n</robot>\n'
    )
    snippet = mount_urdf_joint_snippet(np.eye(4), mount_link="a", child_frame="c", replaces_joint="j")
    spliced = replace_urdf_joint(urdf, snippet)
    robot = ET.fromstring(spliced)
    assert [j.find("parent").get("link") for j in robot.findall("joint") if j.get("name") == "j"] == ["a"]
    assert robot.find("transmission/joint").get("name") == "j"
    assert spliced.count('<!-- <joint name="j">') == 1 and "<!-- the camera: <joint" in spliced
    assert spliced.index('<joint name="j" type="fixed">') > spliced.index("</transmission>")


# --- the mount-parented JSON and YAML -----------------------------------------------------------


def test_mount_json_reads_back_with_its_frames(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "calibration.json"
    for mount_from_camera in TRANSFORMS:
        write_mount_transform_json(path, mount_from_camera, mount_link="link_3", replaces_joint=NOMINAL_JOINT,
                                   extra={"residual_rms_m": 1e-4})
        np.testing.assert_allclose(read_transform_json(path), mount_from_camera, atol=ATOL_FILE)
        np.testing.assert_allclose(read_transform_json(path, parent_frame="link_3", child_frame=CAMERA), mount_from_camera,
                                   atol=ATOL_FILE)
        obj = json.loads(path.read_text())
        assert obj["header"] == {"frame_id": "link_3"}
        assert obj["child_frame_id"] == CAMERA
        assert obj["moves_with_joints"] is True
        assert obj["mount_link"] == "link_3"
        assert obj["valid_at_capture_pose_only"] is False
        assert obj["replaces_urdf_joint"] == NOMINAL_JOINT
        assert obj["residual_rms_m"] == 1e-4
        assert "warning" not in obj
        words = obj["static_transform_publisher"].split()
        flags = dict(zip(words[4::2], words[5::2]))
        assert flags["--frame-id"] == "link_3" and flags["--child-frame-id"] == CAMERA
        np.testing.assert_allclose([float(flags[k]) for k in ("--x", "--y", "--z")], mount_from_camera[:3, 3], atol=ATOL_FILE)
        quat = [float(flags[k]) for k in ("--qx", "--qy", "--qz", "--qw")]
        np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), mount_from_camera[:3, :3], atol=ATOL_FILE)
    assert obj == {**mount_transform_json_dict(mount_from_camera, mount_link="link_3", replaces_joint=NOMINAL_JOINT),
                   "residual_rms_m": 1e-4}
    assert NOMINAL_JOINT in obj["usage"] and "robot_state_publisher" in obj["usage"]
    with pytest.raises(InputError, match="header.frame_id is 'link_3', expected 'base'"):
        read_transform_json(path, parent_frame="base")
    with pytest.raises(InputError, match="child_frame_id is 'camera_optical', expected 'cam'"):
        read_transform_json(path, child_frame="cam")


def test_mount_yaml_reads_back_and_names_the_mount_as_effector(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "cubecal_forearm.yaml"
    for mount_from_camera in TRANSFORMS:
        write_mount_easy_handeye_yaml(path, mount_from_camera, mount_link="forearm_link", replaces_joint=NOMINAL_JOINT)
        np.testing.assert_allclose(read_easy_handeye_yaml(path), mount_from_camera, atol=ATOL_FILE)
        np.testing.assert_allclose(
            read_easy_handeye_yaml(path, parent_frame="forearm_link", child_frame=CAMERA), mount_from_camera, atol=ATOL_FILE
        )
    text = path.read_text()
    assert text == mount_easy_handeye_yaml(mount_from_camera, mount_link="forearm_link", replaces_joint=NOMINAL_JOINT,
                                           namespace="cubecal_forearm")
    body = [line for line in text.splitlines() if not line.startswith("#")]
    comments = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    assert body[0] == "parameters:"
    for line in ("  eye_on_hand: true", "  robot_effector_frame: forearm_link", "  robot_base_frame: ''",
                 "  tracking_base_frame: camera_optical", "  namespace: /cubecal_forearm/"):
        assert line in body
    assert "mount_from_camera" in comments and "metres" in comments and "x right, y down, z forward" in comments
    assert "forearm_link -> camera_optical" in comments and NOMINAL_JOINT in comments
    with pytest.raises(InputError, match="parameters.robot_effector_frame is 'forearm_link', expected 'base'"):
        read_easy_handeye_yaml(path, parent_frame="base")
    assert sorted(os.listdir(tmp_path)) == ["cubecal_forearm.yaml"]


# --- the capture-pose-only (base-parented) files ------------------------------------------------


def test_capture_pose_only_files_say_so_and_read_back(tmp_path: pathlib.Path) -> None:
    base_from_camera = TRANSFORMS[0]
    json_path, yaml_path, urdf_path = tmp_path / "c.json", tmp_path / "c.yaml", tmp_path / "c.urdf"
    write_transform_json(json_path, base_from_camera)
    write_easy_handeye_yaml(yaml_path, base_from_camera)
    write_urdf_snippet(urdf_path, base_from_camera)

    obj = json.loads(json_path.read_text())
    assert obj["valid_at_capture_pose_only"] is True
    assert "CAPTURE POSE ONLY" in obj["warning"] and "forearm" in obj["warning"] and COMMAND in obj["warning"]
    assert obj["header"] == {"frame_id": "base"}
    np.testing.assert_allclose(read_transform_json(json_path), base_from_camera, atol=ATOL_FILE)

    yaml_text = yaml_path.read_text()
    comments = "\n".join(line for line in yaml_text.splitlines() if line.startswith("#"))
    assert "CAPTURE POSE ONLY" in comments and "forearm" in comments and COMMAND in comments
    assert "  eye_on_hand: false" in yaml_text.splitlines()
    np.testing.assert_allclose(read_easy_handeye_yaml(yaml_path), base_from_camera, atol=ATOL_FILE)
    np.testing.assert_allclose(read_easy_handeye_yaml(yaml_path, parent_frame="base", child_frame=CAMERA), base_from_camera,
                               atol=ATOL_FILE)
    with pytest.raises(InputError, match="parameters.robot_base_frame is 'base', expected 'link_3'"):
        read_easy_handeye_yaml(yaml_path, parent_frame="link_3")

    urdf_text = urdf_path.read_text()
    comment = urdf_text[:urdf_text.index("<joint")]
    assert comment.startswith("<!--") and comment.rstrip().endswith("-->") and comment.count("-->") == 1
    assert "CAPTURE POSE ONLY" in comment and "forearm" in comment and "two parents" in comment
    assert "cubecal calibrate" in comment and "robot NAME" in comment and "joints J1,...,J6" in comment
    assert ET.fromstring(urdf_text).find("parent").get("link") == "base"  # well-formed: no '--' in the comment


def test_capture_pose_only_false_drops_the_warning(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "c.json"
    write_transform_json(path, np.eye(4), capture_pose_only=False)
    obj = json.loads(path.read_text())
    assert obj["valid_at_capture_pose_only"] is False and "warning" not in obj
    assert "CAPTURE POSE" not in easy_handeye_yaml(np.eye(4), capture_pose_only=False)
    assert "CAPTURE POSE" not in urdf_origin_snippet(np.eye(4), capture_pose_only=False)


# --- refusals -----------------------------------------------------------------------------------

MOUNT_WRITERS = [write_mount_transform_json, write_mount_easy_handeye_yaml, write_mount_urdf_snippet]


@pytest.mark.parametrize("writer", MOUNT_WRITERS)
def test_mount_writers_refuse_bad_names_and_matrices(tmp_path: pathlib.Path, writer) -> None:
    names = {"mount_link": "link_3", "replaces_joint": NOMINAL_JOINT}
    with pytest.raises(InputError, match="mount_link 'link 3': expected a ROS frame name"):
        writer(tmp_path / "a", np.eye(4), **{**names, "mount_link": "link 3"})
    with pytest.raises(InputError, match="replaces_joint 'a--b': expected a ROS frame name"):
        writer(tmp_path / "a", np.eye(4), **{**names, "replaces_joint": "a--b"})
    with pytest.raises(InputError, match="child_frame '<cam>'"):
        writer(tmp_path / "a", np.eye(4), **names, child_frame="<cam>")
    with pytest.raises(InputError, match="mount_link 'camera_optical' is the child_frame too"):
        writer(tmp_path / "a", np.eye(4), **{**names, "mount_link": CAMERA})
    with pytest.raises(InputError, match=r"mount_from_camera: expected a 4x4 rigid transform \(metres\), got shape \(3, 3\)"):
        writer(tmp_path / "a", np.eye(3), **names)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InputError, match="mount_from_camera: the upper-left 3x3 is not a rotation"):
        writer(tmp_path / "a", bad, **names)
    with pytest.raises(InputError, match="does not exist"):
        writer(tmp_path / "missing" / "a", np.eye(4), **names)
    assert os.listdir(tmp_path) == []


def test_replace_urdf_joint_refusals() -> None:
    original = urdf_text_of("lrmate200id")

    def snippet(**kw) -> str:
        return mount_urdf_joint_snippet(np.eye(4), **{"mount_link": "link_3", "replaces_joint": NOMINAL_JOINT, **kw})

    with pytest.raises(InputError, match=r"no joint named 'nope' to replace; the joints whose child is 'camera_optical': "
                                         r"\['camera_mount-camera_optical'\]"):
        replace_urdf_joint(original, snippet(replaces_joint="nope"))
    with pytest.raises(InputError, match="joint 'camera_mount-camera_optical' has child 'camera_optical', "
                                         "the new joint has child 'tool0'"):
        replace_urdf_joint(original, snippet(child_frame="tool0"))
    with pytest.raises(InputError, match="parent link 'link_9' is not a link of the robot"):
        replace_urdf_joint(original, snippet(mount_link="link_9"))
    with pytest.raises(InputError, match="parent link 'tcp' hangs below the child 'link_4'"):
        replace_urdf_joint(original, mount_urdf_joint_snippet(np.eye(4), mount_link="tcp", child_frame="link_4",
                                                              replaces_joint="joint_4"))
    with pytest.raises(InputError, match="joint_xml: not well-formed XML"):
        replace_urdf_joint(original, "<joint name='x'>")
    with pytest.raises(InputError, match="joint_xml: expected a <joint> element, got <link>"):
        replace_urdf_joint(original, "<link name='x'/>")
    with pytest.raises(InputError, match="joint_xml: expected <joint name"):
        replace_urdf_joint(original, "<joint name='x'><parent link='a'/></joint>")
    with pytest.raises(InputError, match="urdf_text: not well-formed XML"):
        replace_urdf_joint(original[:-20], snippet())
    with pytest.raises(InputError, match="urdf_text: expected a <robot> root element, got <sdf>"):
        replace_urdf_joint("<sdf/>", snippet())
