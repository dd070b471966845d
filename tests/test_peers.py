"""The standard method beside cubecal's (issue 15): the board's pose rule, the frames from the images to
``mount_from_camera``, every method on noise-free data, and the study's command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main

CAMERAS = ("zivid-one-plus-m", "kinect360")


def _cell():
    from sim.twin.views import default_cell

    robot, placement, q = default_cell("lrmate200id")
    return robot, calib.load_target(), placement, q


def _board_scene(camera: str):
    from sim.cell.board import BoardSpec
    from sim.cell.scene import Scene
    from sim.twin.board_view import board_placement_in_view

    robot, target, placement, q = _cell()
    with Scene(robot, target, placement) as plain:
        board = board_placement_in_view(plain, q, camera=camera)
    return Scene(robot, target, placement, board=(BoardSpec(), board)), q


def _angle_deg(r: np.ndarray) -> float:
    """The rotation's angle, exact for small angles too (|R - I|_F = 2 sqrt(2) sin(angle / 2); arccos of the trace is not)."""
    return float(np.degrees(2 * np.arcsin(min(np.linalg.norm(r - np.eye(3)) / (2 * np.sqrt(2)), 1.0))))


@pytest.mark.parametrize("camera", CAMERAS)
def test_the_board_poses_see_the_board_reach_it_and_spread_the_rotations(camera: str) -> None:
    """Each pose, checked independently of the rule: within the limits, the wrist unchanged, every board corner
    projected by the arm's pinocchio kinematics inside the 2D camera's image, no collision, and the set's rotation
    axes spread enough for AX=XB (``sim.peers.handeye.motion_spread``)."""
    from sim.peers.handeye import DEFAULT_MIN_AXIS_SPREAD_RAD, motion_spread
    from sim.sensors.color import get_color_camera
    from sim.twin.poses import board_pose_set, board_visibility
    from sim.twin.views import capture_problems

    scene, q0 = _board_scene(camera)
    with scene:
        poses = board_pose_set(scene, q0, 8, camera=camera)
        robot = scene.robot
        assert poses.shape == (8, 6) and np.array_equal(poses[0], q0)
        assert np.all(poses[:, 3:] == q0[3:])  # only J1-J3 move the forearm camera
        assert np.all((poses >= robot.lower_rad) & (poses <= robot.upper_rad))
        color = get_color_camera(camera)
        k = color.intrinsics
        spec = scene.board.spec
        corners = calib.apply_transform(scene.board.world_from_board, spec.corners_board_m())
        for q in poses:
            world_from_color = robot.fk(q, "camera_optical", reference=robot.root_frame) @ color.depth_from_color
            p = calib.apply_transform(calib.invert_transform(world_from_color), corners)
            u, v = k.fx_px * p[:, 0] / p[:, 2] + k.cx_px, k.fy_px * p[:, 1] / p[:, 2] + k.cy_px
            assert np.all(p[:, 2] > 0) and np.all((u > 0) & (u < k.width_px - 1) & (v > 0) & (v < k.height_px - 1))
            assert not capture_problems(scene, q)
            assert board_visibility(scene, q, camera=camera)["visible"]
        arm = calib.UrdfArm.from_urdf(robot.urdf_path)
        mount = arm.default_mount_link("camera_optical")
        base_from_mount = arm.fk(poses, mount)
        camera_from_board = np.array([calib.invert_transform(arm.fk(q, "camera_optical")) for q in poses]) @ np.linalg.inv(scene.world_from_base) @ scene.board.world_from_board
        spread = motion_spread(base_from_mount, camera_from_board)
        assert spread.axis_spread_rad > 2 * DEFAULT_MIN_AXIS_SPREAD_RAD


@pytest.mark.parametrize("camera", CAMERAS)
def test_the_true_board_poses_give_the_true_mount_through_every_solver(camera: str) -> None:
    """The frames of the standard pipeline, without the images: the 2D camera's true view of the board at each pose,
    carried to the depth camera by the documented offset (25 mm on the Kinect), gives the true ``mount_from_camera``
    (the arm's own kinematics: link_3 to camera_optical) through each of the 7 solvers, to round-off."""
    from sim.peers.handeye import solve_all
    from sim.sensors.color import get_color_camera
    from sim.twin.poses import board_pose_set

    scene, q0 = _board_scene(camera)
    with scene:
        poses = board_pose_set(scene, q0, 6, camera=camera)
        robot = scene.robot
        world_from_board = scene.board.world_from_board
    color = get_color_camera(camera)
    arm = calib.UrdfArm.from_urdf(robot.urdf_path)
    mount = arm.default_mount_link("camera_optical")
    truth = calib.invert_transform(robot.fk(q0, mount)) @ robot.fk(q0, "camera_optical")
    color_from_board = np.array([calib.invert_transform(robot.fk(q, "camera_optical", reference=robot.root_frame) @ color.depth_from_color) @ world_from_board
                                 for q in poses])
    for name, res in solve_all(arm.fk(poses, mount), color_from_board).items():
        estimate = res.mount_from_camera @ np.linalg.inv(color.depth_from_color)
        assert _angle_deg(estimate[:3, :3].T @ truth[:3, :3]) < 1e-7, name
        assert np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) < 1e-8, name


@pytest.mark.slow  # a whole peers trial (60-140 s): the default run must stay near 15 minutes
def test_noise_free_every_method_recovers_the_mount_to_what_its_data_allow() -> None:
    """Every error source off, the Zivid, 5 and 10 poses. cubecal and the touch-free cubes see exact clouds: their error is
    the fits' round-off and the clouds' float32 and depth quantisation (0.0003 mm and under 0.002 mm when this test was
    written). The board's images are rendered: the detected corners lie 0.04-0.08 px RMS (0.34 px at most) from their
    true projections (tests/test_board_render.py), which moves each PnP pose by up to 0.02 deg and 0.3 mm at 1 m
    (measured on this cell's poses); AX=XB with the forearm's 20-27 deg of rotation spread then amplifies the
    translation (0.64-0.78 mm at the camera, 0.27-0.52 mm over the work volume when this was written). The bounds
    are those figures with a margin: 0.1 deg and 1.5 mm over the work volume."""
    from sim.peers.handeye import METHODS
    from sim.studies.peers import peers_trial

    rows = peers_trial({"camera": "zivid-one-plus-m", "trial": 0, "seed": 1, "poses": [5, 10], "noise": False, "frames": 12})
    by = {(r["method"], r["poses"]): r for r in rows}
    assert set(by) == {("cubecal", 1), ("cubecal", 4), ("cubecal-gls", 4)} | {(f"{f}-{m}", n) for f in ("board", "cubes") for m in METHODS for n in (5, 10)}
    assert by[("board-tsai", 10)]["status"] == "ok" and by[("cubes-tsai", 10)]["status"] == "ok"
    for (method, _), r in by.items():
        if r["status"] != "ok":
            # OpenCV's TSAI needs two pose pairs rotating 17.2 deg or more; 5 poses in the forearm's +-15 deg box may
            # not have them (sim.peers.handeye.TSAI_MIN_PAIR_ROTATION_RAD). Every other method must solve.
            assert method.endswith("-tsai") and "informative motions" in r["status"], r
            continue
        if method.startswith("cubecal"):  # Kabsch and the GLS fit alike
            assert r["work_volume_error_rms_mm"] < 1e-3 and r["unseen_pose_error_rms_mm"] < 1e-3, r
        elif method.startswith("cubes-"):
            assert r["work_volume_error_rms_mm"] < 0.01 and r["unseen_pose_error_rms_mm"] < 0.01, r
        else:
            assert r["rotation_error_deg"] < 0.1 and r["work_volume_error_rms_mm"] < 1.5 and r["unseen_pose_error_rms_mm"] < 1.5, r
        assert r["touches"] == (15 if method.startswith("cubecal") else 0)


@pytest.mark.parametrize("argv, expected", [
    (["--poses", "2,5"], "--poses"),
    (["--cameras", "kinect"], "--cameras"),
    (["--trials", "0"], "--trials"),
])
def test_bad_options_are_refused_before_anything_is_written(tmp_path: Path, argv: list[str], expected: str, capfd) -> None:
    out = tmp_path / "out"
    assert main(["study", "peers", *argv, "--out", str(out)]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0]
    assert not out.exists()
