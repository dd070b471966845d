"""Capture and unseen pose sets (sim.twin.poses): every pose re-checked on its own, in a fresh scene.

The checks here do not reuse the selection's code: visibility and collisions are asked again of
``target_visibility`` and ``capture_problems`` in a new ``Scene``, the limits are read from the robot, and the
spread is measured on the optical centres from the robot's forward kinematics.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import calib
import sim
from sim.cell.scene import Scene
from sim.twin import poses
from sim.twin.poses import DEFAULT_MAX_OFFSET_DEG, GRID_STEP_DEG, capture_pose_set, unseen_pose_set
from sim.twin.views import capture_problems, default_cell, target_visibility

CAPTURES = 8
UNSEEN = 5
CASES = [("lrmate200id", "zivid-one-plus-m"), ("lrmate200id", "kinect360"), ("ur5", "zivid-one-plus-m")]
#: Two chosen optical centres are at least this far apart (metres) ...
MIN_CENTRE_SPACING_M = 0.010
#: ... and every two chosen camera poses differ by this much in position or in orientation.
MIN_POSE_STEP_M = 0.020
MIN_POSE_STEP_DEG = 5.0
#: The optical centres of a capture set span at least this much along some world axis (metres).
MIN_SPAN_M = 0.150
GRID_ATOL_DEG = 1e-9


@pytest.fixture(scope="module")
def target():
    return calib.load_target()


@pytest.fixture(scope="module", params=CASES, ids=[f"{r}-{c}" for r, c in CASES])
def chosen(request, target):
    """(robot, placement, q_default, camera, captures, unseen), and the captures of a second, independent call."""
    name, camera = request.param
    robot, placement, q_default = default_cell(name)
    with Scene(robot, target, placement) as scene:
        captures = capture_pose_set(scene, q_default, CAPTURES, camera=camera)
        unseen = unseen_pose_set(scene, q_default, UNSEEN, camera=camera, capture_poses_rad=captures)
    with Scene(robot, target, placement) as scene:
        again = capture_pose_set(scene, q_default, CAPTURES, camera=camera)
        unseen_again = unseen_pose_set(scene, q_default, UNSEEN, camera=camera, capture_poses_rad=again)
    return robot, placement, q_default, camera, captures, unseen, again, unseen_again


def _optical_frames(robot, q_rows):
    return np.array([robot.fk(q, "camera_optical", reference=robot.root_frame) for q in q_rows])


def test_shapes_first_row_and_wrist(chosen):
    robot, _, q_default, _, captures, unseen, _, _ = chosen
    assert captures.shape == (CAPTURES, 6) and unseen.shape == (UNSEEN, 6)
    assert np.array_equal(captures[0], q_default)
    moving = list(robot.joints_moving("camera_optical"))
    assert moving == [0, 1, 2]
    for rows in (captures, unseen):
        assert np.array_equal(rows[:, 3:], np.repeat(q_default[None, 3:], len(rows), axis=0)), "the wrist must keep the default angles"


def test_offsets_on_the_grid_in_the_box_and_in_the_limits(chosen):
    robot, _, q_default, _, captures, unseen, _, _ = chosen
    for rows in (captures, unseen):
        offsets_deg = np.degrees(rows[:, :3] - q_default[:3])
        assert np.all(np.abs(offsets_deg) <= DEFAULT_MAX_OFFSET_DEG + GRID_ATOL_DEG)
        steps = offsets_deg / GRID_STEP_DEG
        assert np.allclose(steps, np.round(steps), atol=1e-6)
        assert np.all(rows >= robot.lower_rad) and np.all(rows <= robot.upper_rad)


def test_distinct_and_unseen_disjoint(chosen):
    *_, captures, unseen, _, _ = chosen
    everything = np.vstack([captures, unseen])
    for a, b in itertools.combinations(range(len(everything)), 2):
        assert np.max(np.abs(everything[a] - everything[b])) > np.radians(GRID_STEP_DEG) / 2, (a, b)


def test_every_pose_visible_and_collision_free_in_a_fresh_scene(chosen, target):
    robot, placement, _, camera, captures, unseen, _, _ = chosen
    with Scene(robot, target, placement) as scene:
        for q in np.vstack([captures, unseen]):
            seen = target_visibility(scene, q, camera=camera)
            assert seen["in_image"] and seen["in_range"] and seen["blocked_by_robot"] == 0 and seen["visible"], (np.degrees(q), seen)
            assert capture_problems(scene, q) == [], np.degrees(q)


def test_deterministic_bit_for_bit(chosen):
    *_, captures, unseen, again, unseen_again = chosen
    assert np.array_equal(captures, again)
    assert np.array_equal(unseen, unseen_again)


def test_optical_centres_are_spread(chosen):
    robot, *_, captures, unseen, _, _ = chosen
    frames = _optical_frames(robot, np.vstack([captures, unseen]))
    for a, b in itertools.combinations(range(len(frames)), 2):
        step_m = np.linalg.norm(frames[a][:3, 3] - frames[b][:3, 3])
        cos = np.clip((np.trace(frames[a][:3, :3].T @ frames[b][:3, :3]) - 1) / 2, -1, 1)
        assert step_m > MIN_CENTRE_SPACING_M, (a, b, step_m)
        assert step_m > MIN_POSE_STEP_M or np.degrees(np.arccos(cos)) > MIN_POSE_STEP_DEG, (a, b)
    span_m = np.ptp(frames[:CAPTURES, :3, 3], axis=0)
    assert span_m.max() > MIN_SPAN_M, span_m


def test_unseen_poses_are_farther_from_the_captures_than_the_grid_step(chosen):
    robot, *_, captures, unseen, _, _ = chosen
    centres_capture = _optical_frames(robot, captures)[:, :3, 3]
    centres_unseen = _optical_frames(robot, unseen)[:, :3, 3]
    nearest_m = np.linalg.norm(centres_unseen[:, None] - centres_capture[None], axis=2).min(axis=1)
    assert np.all(nearest_m > MIN_CENTRE_SPACING_M), nearest_m


# ------------------------------------------------------------------ refusals, options and the scene's state (LR Mate, Zivid)


@pytest.fixture(scope="module")
def lrmate(target):
    robot, placement, q_default = default_cell("lrmate200id")
    with Scene(robot, target, placement) as scene:
        yield scene, q_default


def test_too_many_poses_are_refused(lrmate):
    scene, q_default = lrmate
    with pytest.raises(ValueError, match=r"'lrmate200id' with camera 'zivid-one-plus-m': a capture set needs 10000 poses and at most \d+ exist.*ask for fewer poses"):
        capture_pose_set(scene, q_default, 10000, camera="zivid-one-plus-m")


def test_a_box_narrower_than_the_grid_is_refused(lrmate):
    scene, q_default = lrmate
    with pytest.raises(ValueError, match=r"needs 8 poses and at most 1 exist.*narrower than the grid's step.*larger max_offset_deg"):
        capture_pose_set(scene, q_default, 8, camera="kinect360", max_offset_deg=1.0)


def test_too_many_unseen_poses_are_refused(lrmate):
    scene, q_default = lrmate
    captures = capture_pose_set(scene, q_default, 20, camera="zivid-one-plus-m", max_offset_deg=GRID_STEP_DEG)
    # 27 candidates in a one-step box, 20 taken: at most 7 others.
    with pytest.raises(ValueError, match=r"an unseen set beside 20 capture poses needs 8 poses and (found|at most) [0-7] "):
        unseen_pose_set(scene, q_default, 8, camera="zivid-one-plus-m", capture_poses_rad=captures, max_offset_deg=GRID_STEP_DEG)


@pytest.mark.parametrize("kwargs, message", [
    (dict(count=0), "count must be a positive whole number"),
    (dict(count=2.5), "count must be a positive whole number"),
    (dict(count=3, max_offset_deg=-1.0), "max_offset_deg must be a positive number"),
    (dict(count=3, camera="webcam"), "unknown camera 'webcam'"),
    (dict(count=3, exclude_rad=np.zeros((2, 5))), r"exclude_rad must be an \(N, 6\) array"),
])
def test_bad_arguments(lrmate, kwargs, message):
    scene, q_default = lrmate
    kwargs = {"camera": "zivid-one-plus-m", **kwargs}
    with pytest.raises(ValueError, match=message):
        capture_pose_set(scene, q_default, **kwargs)


def test_bad_default_pose_is_refused(lrmate):
    scene, q_default = lrmate
    with pytest.raises(ValueError, match="q_default_rad must be 6 finite"):
        capture_pose_set(scene, q_default[:5], 3, camera="zivid-one-plus-m")
    turned = q_default.copy()
    turned[0] += np.pi / 2  # the camera looks away from the target
    with pytest.raises(ValueError, match="the default capture pose .* does not show the whole target"):
        capture_pose_set(scene, turned, 3, camera="zivid-one-plus-m")
    with pytest.raises(ValueError, match="q_default_rad is in exclude_rad"):
        capture_pose_set(scene, q_default, 3, camera="zivid-one-plus-m", exclude_rad=q_default[None])
    with pytest.raises(ValueError, match="capture_poses_rad is empty"):
        unseen_pose_set(scene, q_default, 3, camera="zivid-one-plus-m", capture_poses_rad=np.zeros((0, 6)))


def test_excluded_poses_are_not_chosen_and_the_scene_keeps_its_joints(lrmate):
    scene, q_default = lrmate
    q_before = scene.joints()
    first = capture_pose_set(scene, q_default, 6, camera="zivid-one-plus-m")
    second = capture_pose_set(scene, q_default, 6, camera="zivid-one-plus-m", exclude_rad=first[1:])
    assert np.array_equal(second[0], q_default)
    assert not any(np.allclose(a, b) for a in first[1:] for b in second[1:])
    assert np.array_equal(scene.joints(), q_before)


def test_one_pose_is_the_default_and_a_profile_is_accepted(lrmate):
    scene, q_default = lrmate
    one = capture_pose_set(scene, q_default, 1, camera=sim.get_profile("kinect360"))
    assert np.array_equal(one, q_default[None])


def test_exported_from_sim():
    assert sim.capture_pose_set is poses.capture_pose_set
    assert sim.unseen_pose_set is poses.unseen_pose_set


def _full_image_counts(scene, q, camera):
    """Pixels of the full-resolution rendered image on the table and on the other static bodies (an independent count)."""
    from sim.sensors.camera import get_profile
    from sim.twin.render import render_depth_o3d

    profile = get_profile(camera)
    scene.set_joints(q)
    camera_from_world = calib.invert_transform(scene.world_from_link("camera_optical"))
    _, body = render_depth_o3d(scene, camera_from_world, profile.intrinsics, max_range_m=profile.max_range_m)
    counts = {name: int(np.count_nonzero(body == b)) for name, _, _, b in scene.static_boxes}
    return counts.pop("table"), max(counts.values())


def test_every_capture_pose_shows_the_table_over_any_other_surface(chosen, target):
    """Issue 29: the calibrator takes the dominant plane for the table, so a capture pose must not show more wall than
    table. Counted again on the full rendered image (not the selection's coarse grid of rays): the table fills more
    than 1.3 times the pixels of any other static body at every capture pose but the default, which is taken as given."""
    robot, placement, _, camera, captures, _, _, _ = chosen
    with Scene(robot, target, placement) as scene:
        for q in captures[1:]:
            table, other = _full_image_counts(scene, q, camera)
            assert table > 1.3 * other, (np.degrees(q), table, other)


def test_a_low_view_that_shows_more_wall_than_table_is_not_a_capture_pose(target):
    """The Kinect pose on the LR Mate's grid that the selection reached second before the table rule (URDF J1-J3 3.5,
    -42, -19.5 deg): the full image shows more wall than table, the rule refuses it, and the capture set avoids it."""
    from sim.twin.views import TABLE_DOMINANCE_RATIO, table_view

    robot, placement, q_default = default_cell("lrmate200id")
    low = q_default.copy()
    low[:3] = np.radians([3.5, -42.0, -19.5])
    with Scene(robot, target, placement) as scene:
        table, other = _full_image_counts(scene, low, "kinect360")
        assert other > table
        view = table_view(scene, low, camera="kinect360")
        assert not view["table_dominates"] and view["largest_other_name"] == "wall" and view["table"] < TABLE_DOMINANCE_RATIO * view["largest_other"]
        chosen = capture_pose_set(scene, q_default, CAPTURES, camera="kinect360")
    assert not np.any(np.all(np.abs(chosen - low) < 1e-9, axis=1))
