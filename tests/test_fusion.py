"""KinectFusion (``sim.sensors.fusion``) against an analytic scene rendered here, whose surfaces and camera poses are known.

The scene: a table (the plane z = 0), a wall behind the objects (a vertical plane), and three
cubes of 60, 45 and 30 mm turned 0, 30 and 60 degrees about the vertical, seen from 0.9 m by a
Kinect (640 x 480, f = 575.8 px) along a 15-frame sweep of +-2 degrees about the target
(+-2.4 cm of camera motion). Depth is the ray-cast distance along ((u - cx)/fx, (v - cy)/fy, 1),
i.e. z, from Open3D's RaycastingScene. The wall matters: with the table and the cubes alone, the
rotation about the vertical is held by the cubes' sides only, and noisy frames drift by 6 mm
along it (one box: 27 mm; see the module docstring of ``sim.sensors.fusion``).

The fusion never sees a true pose: ``fuse_depth_frames`` takes depth images and intrinsics only.
The true poses are used after it has answered, to measure its drift.
"""

from __future__ import annotations

import inspect
import time

import numpy as np
import pytest

from calib import o3d
from sim.sensors.camera import CameraIntrinsics
from sim.sensors import fusion as _fusion
from sim.sensors.fusion import FusionError, FusionOptions, FusionResult, TrackingLostError, fuse_depth_frames

KINECT = CameraIntrinsics(width_px=640, height_px=480, fx_px=575.8, fy_px=575.8, cx_px=314.5, cy_px=235.5)
VOXEL_M = FusionOptions().voxel_m
#: The defaults but fewer blocks allocated up front (the map grows as needed).
SMALL_GRID = FusionOptions(block_count=8000)

#: Acceptance bounds (issue).
NOISE_FREE_DRIFT_M = 1e-3
NOISE_FREE_DRIFT_RAD = np.radians(0.1)
SURFACE_MEDIAN_M = VOXEL_M / 4
NOISY_DRIFT_M = 3e-3
NOISE_SIGMA_M = 0.002
#: "Clearly below": the fused scatter must be under half the scatter of one frame.
AVERAGING_RATIO = 0.5
#: Frames that moved at least this much must be estimated as moved.
MOVED_M = 5e-3
#: The model's ray-cast depth against the rendered one, one noise-free frame (Open3D's own ray cast is 1.2 mm off, median).
RAY_CAST_MEDIAN_M = 1e-4
#: The fused table's normals against its true one (the median, degrees): a TSDF's gradient at 4 mm voxels turns by a fraction of this.
TABLE_NORMAL_DEG = 2.0
#: Frames fed the same depth image must come out within this of the identity (metres, radians).
STILL_TOLERANCE = 1e-4

#: The scene, world frame: table z = 0, z up. (centre xy, edge, yaw in degrees) per cube.
CUBES = (((0.0, 0.0), 0.060, 0.0), ((0.10, 0.04), 0.045, 30.0), ((-0.03, 0.11), 0.030, 60.0))
WALL_POINT = np.array([-0.15, 0.23, 0.0])
WALL_YAW_DEG = 45.0  # the wall runs along (cos 45, sin 45, 0) and faces the camera
TARGET = np.array([0.03, 0.05, 0.03])
CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG, CAMERA_DISTANCE_M = -45.0, 40.0, 0.9
N_FRAMES = 15


def _rotation_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(rotvec)
    if angle == 0:
        return np.eye(3)
    k = rotvec / angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew


def _wall_normal() -> np.ndarray:
    return _rotation_z(WALL_YAW_DEG) @ np.array([0.0, 1.0, 0.0])


def _scene() -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    table = o3d.geometry.TriangleMesh.create_box(2.0, 2.0, 0.001).translate((-1.0, -1.0, -0.001))
    wall = o3d.geometry.TriangleMesh.create_box(2.0, 0.001, 1.0).translate((-1.0, 0.0, 0.0))
    wall.rotate(_rotation_z(WALL_YAW_DEG), center=(0.0, 0.0, 0.0)).translate(WALL_POINT)
    meshes = [table, wall]
    for (x, y), edge, yaw in CUBES:
        cube = o3d.geometry.TriangleMesh.create_box(edge, edge, edge).translate((-edge / 2, -edge / 2, 0.0))
        meshes.append(cube.rotate(_rotation_z(yaw), center=(0.0, 0.0, 0.0)).translate((x, y, 0.0)))
    for mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def distance_to_scene(points_world: np.ndarray) -> np.ndarray:
    """(N,) distance of (N, 3) world points to the nearest true surface: the planes and the cubes' faces."""
    distance = np.minimum(np.abs(points_world[:, 2]), np.abs((points_world - WALL_POINT) @ _wall_normal()))
    for (x, y), edge, yaw in CUBES:
        q = np.abs((points_world - np.array([x, y, edge / 2])) @ _rotation_z(yaw)) - edge / 2
        signed = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        distance = np.minimum(distance, np.abs(signed))
    return distance


def robust_rms(distance: np.ndarray) -> float:
    """sigma of a zero-mean Gaussian error from the median of its absolute values."""
    return float(np.median(distance) / 0.6745)


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """world_from_camera of an optical frame (x right, y down, z forward) at ``eye`` looking at ``target``."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, np.cross(z, x), z, eye
    return out


def sweep_world_from_camera(n_frames: int = N_FRAMES) -> np.ndarray:
    """(F, 4, 4) world_from_camera poses orbiting the target: +-2 degrees about the vertical through
    it and up to 1 degree about a horizontal axis, which moves the camera +-2.4 cm about the centre
    pose (4.8 cm from the first frame to the last, 3 to 8 mm per step)."""
    a, e = np.radians(CAMERA_AZIMUTH_DEG), np.radians(CAMERA_ELEVATION_DEG)
    eye = TARGET + CAMERA_DISTANCE_M * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    world_from_centre = _look_at(eye, TARGET)
    poses = []
    for s in np.linspace(-1.0, 1.0, n_frames):
        about_target = np.eye(4)
        about_target[:3, :3] = _rotation_from_rotvec(np.radians(2.0) * np.array([0.5 * np.sin(np.pi * s), 0.0, s]))
        about_target[:3, 3] = TARGET - about_target[:3, :3] @ TARGET
        poses.append(about_target @ world_from_centre)
    return np.array(poses)


def render_depth(scene: o3d.t.geometry.RaycastingScene, world_from_camera: np.ndarray) -> np.ndarray:
    """(H, W) float64 depth z in metres, 0 where no surface; rays ((u - cx)/fx, (v - cy)/fy, 1) have z = 1, so t_hit is z."""
    u, v = np.meshgrid(np.arange(KINECT.width_px), np.arange(KINECT.height_px))
    rays_camera = np.stack([(u - KINECT.cx_px) / KINECT.fx_px, (v - KINECT.cy_px) / KINECT.fy_px, np.ones(u.shape)], axis=-1)
    rays_world = rays_camera @ world_from_camera[:3, :3].T
    origins = np.broadcast_to(world_from_camera[:3, 3], rays_world.shape)
    rays = o3d.core.Tensor(np.concatenate([origins, rays_world], axis=-1).astype(np.float32))
    depth = scene.cast_rays(rays)["t_hit"].numpy().astype(np.float64)
    depth[~np.isfinite(depth)] = 0.0
    return depth


def first_from_frame_true(world_from_camera: np.ndarray) -> np.ndarray:
    return np.linalg.inv(world_from_camera[0]) @ world_from_camera


def points_world(result: FusionResult, world_from_first: np.ndarray) -> np.ndarray:
    return result.points_camera @ world_from_first[:3, :3].T + world_from_first[:3, 3]


@pytest.fixture(scope="module")
def sweep():
    world_from_camera = sweep_world_from_camera()
    scene = _scene()
    return world_from_camera, [render_depth(scene, pose) for pose in world_from_camera]


@pytest.fixture(scope="module")
def noisy_frames(sweep):
    rng = np.random.default_rng(20110926)
    _, frames = sweep
    return [np.where(d > 0, d + rng.normal(0.0, NOISE_SIGMA_M, d.shape), 0.0) for d in frames]


@pytest.fixture(scope="module")
def fused_clean(sweep):
    _, frames = sweep
    calls = []
    t0 = time.perf_counter()
    result = fuse_depth_frames(frames, KINECT, progress=lambda i, n: calls.append((i, n)))
    fused_clean_wall_s[0] = time.perf_counter() - t0
    return result, calls


#: The wall time of the fixture's fusion, measured here (the fusion's own timings must fit in it).
fused_clean_wall_s = [float("nan")]


@pytest.fixture(scope="module")
def fused_noisy(noisy_frames):
    return fuse_depth_frames(noisy_frames, KINECT)


def test_single_noise_free_frame_lies_on_the_true_surfaces(sweep):
    """Pixel and extrinsic conventions: one frame, fused and extracted, matches the analytic surfaces."""
    world_from_camera, frames = sweep
    result = fuse_depth_frames(frames[:1], KINECT)
    distance = distance_to_scene(points_world(result, world_from_camera[0]))
    assert len(distance) > 100_000
    assert np.median(distance) < SURFACE_MEDIAN_M
    np.testing.assert_array_equal(result.first_from_frame_estimated, np.eye(4)[None])
    # Normals point to free space, i.e. towards the camera that saw the surface.
    assert np.mean(np.einsum("ij,ij->i", -result.points_camera, result.normals_camera) > 0) > 0.99


def test_upsampled_depth_follows_the_pixel_centre_convention():
    """Sub-pixel j of a 4x upsampling sits at original coordinate (j + 0.5) / 4 - 0.5; jumps stay unblended."""
    factor, h, w = 4, 6, 8
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    depth = 1.0 + 0.01 * u + 0.02 * v
    up = _fusion._upsample_depth(depth, factor, jump_m=0.032)
    j = (np.arange(w * factor) + 0.5) / factor - 0.5
    i = (np.arange(h * factor) + 0.5) / factor - 0.5
    expected = 1.0 + 0.01 * j[None, :] + 0.02 * i[:, None]
    inner = (slice(factor, -factor), slice(factor, -factor))
    np.testing.assert_allclose(up[inner], expected[inner], atol=1e-6)
    step = depth.copy()
    step[:, w // 2 :] += 0.1  # a 10 cm jump between columns w/2 - 1 and w/2
    up = _fusion._upsample_depth(step, factor, jump_m=0.032)
    parent = np.repeat(np.repeat(step, factor, axis=0), factor, axis=1)
    straddling = np.floor(j).astype(int) == w // 2 - 1  # sub-pixels between the two columns
    np.testing.assert_array_equal(up[:, straddling], parent[:, straddling])
    one_side = ~straddling[factor:-factor]  # elsewhere, bilinear as before, 10 cm up on the right
    expected_step = (expected + 0.1 * (j >= w // 2 - 0.5))[inner]
    np.testing.assert_allclose(up[inner][:, one_side], expected_step[:, one_side], atol=1e-6)


def test_model_ray_cast_lies_on_the_rendered_depth(sweep):
    """Refined ray casting of a one-frame model gives the frame's own depth back."""
    _, frames = sweep
    options = SMALL_GRID
    depth = _fusion._check_depth(0, frames[0], KINECT, options.depth_max_m)
    grid = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight"), (o3d.core.float32, o3d.core.float32), ((1), (1)), options.voxel_m,
                                         options.block_resolution, options.block_count)
    identity = o3d.core.Tensor(np.eye(4))
    blocks = grid.compute_unique_block_coordinates(
        o3d.t.geometry.Image(o3d.core.Tensor(depth)), o3d.core.Tensor(_fusion._intrinsic_matrix(KINECT)), identity, 1.0, 1.6, 4.0
    )
    upsampled = o3d.t.geometry.Image(o3d.core.Tensor(_fusion._upsample_depth(depth, 4, 0.008)))
    grid.integrate(blocks, upsampled, o3d.core.Tensor(_fusion._integration_matrix(KINECT, 4)), identity, 1.0, 1.6, 4.0)
    # Seeded by Open3D's own ray cast, and (as a scan does) by the depth measured from the same pose: the same surface.
    for seeds in (None, depth):
        vertices, normals = _fusion._ray_cast_model(grid, np.eye(4), KINECT, _fusion._pixel_rays(KINECT), options=options, weight_threshold=1.0,
                                                    seed_depth_m=seeds)
        both = np.isfinite(vertices[..., 2]) & (depth > 0)
        assert both.sum() > 0.9 * (depth > 0).sum()
        assert np.median(np.abs(vertices[..., 2][both] - depth[both])) < RAY_CAST_MEDIAN_M
        assert np.mean(np.isfinite(normals[..., 0][both])) > 0.9


def test_noise_free_sweep_tracks_and_fuses_onto_the_truth(sweep, fused_clean):
    world_from_camera, _ = sweep
    result, _ = fused_clean
    drift = result.drift(first_from_frame_true(world_from_camera))
    assert drift["max_translation_m"] < NOISE_FREE_DRIFT_M
    assert drift["max_rotation_rad"] < NOISE_FREE_DRIFT_RAD
    distance = distance_to_scene(points_world(result, world_from_camera[0]))
    assert np.median(distance) < SURFACE_MEDIAN_M
    assert np.all(result.tracking_fitness > 0.5)
    assert np.all(result.tracking_rmse_m[1:] < VOXEL_M / 4)
    print(
        f"\nnoise-free sweep: drift max {drift['max_translation_m'] * 1e3:.3f} mm, "
        f"{np.degrees(drift['max_rotation_rad']):.4f} deg; surface distance median {np.median(distance) * 1e3:.4f} mm"
    )


def test_noisy_sweep_averages_the_noise_and_stays_on_track(sweep, noisy_frames, fused_noisy):
    world_from_camera, _ = sweep
    drift = fused_noisy.drift(first_from_frame_true(world_from_camera))
    assert drift["max_translation_m"] < NOISY_DRIFT_M
    # The scatter of one noisy frame's points about the true surfaces, measured the same way.
    depth = noisy_frames[0]
    v, u = np.nonzero(depth > 0)
    rays = np.stack([(u - KINECT.cx_px) / KINECT.fx_px, (v - KINECT.cy_px) / KINECT.fy_px, np.ones(len(u))], axis=1)
    frame_points_camera = rays * depth[v, u][:, None]
    frame_points_world = frame_points_camera @ world_from_camera[0][:3, :3].T + world_from_camera[0][:3, 3]
    keep = frame_points_camera[:, 2] <= FusionOptions().depth_max_m
    per_frame = robust_rms(distance_to_scene(frame_points_world[keep]))
    fused = robust_rms(distance_to_scene(points_world(fused_noisy, world_from_camera[0])))
    print(
        f"\n2 mm noise: drift max {drift['max_translation_m'] * 1e3:.3f} mm, {np.degrees(drift['max_rotation_rad']):.4f} deg; "
        f"surface scatter (robust RMS) one frame {per_frame * 1e3:.3f} mm, fused {fused * 1e3:.3f} mm"
    )
    assert fused < AVERAGING_RATIO * per_frame


def test_tracking_uses_the_depth_only(sweep, fused_clean):
    """No pose goes in; moved frames come out moved (as much as the truth), identical frames come out still."""
    assert list(inspect.signature(fuse_depth_frames).parameters) == ["depth_frames_m", "intrinsics", "options", "progress"]
    world_from_camera, frames = sweep
    result, _ = fused_clean
    true_motion = np.linalg.norm(first_from_frame_true(world_from_camera)[:, :3, 3], axis=1)
    estimated_motion = np.linalg.norm(result.first_from_frame_estimated[:, :3, 3], axis=1)
    moved = true_motion > MOVED_M
    assert moved.sum() >= N_FRAMES - 3
    assert np.all(estimated_motion[moved] > MOVED_M)
    np.testing.assert_allclose(estimated_motion, true_motion, atol=NOISE_FREE_DRIFT_M)
    still = fuse_depth_frames([frames[3]] * 3, KINECT, options=SMALL_GRID)
    assert np.abs(still.first_from_frame_estimated - np.eye(4)).max() < STILL_TOLERANCE


def test_same_input_gives_identical_output(noisy_frames):
    a = fuse_depth_frames(noisy_frames[:4], KINECT, options=SMALL_GRID)
    b = fuse_depth_frames(noisy_frames[:4], KINECT, options=SMALL_GRID)
    for name in ("points_camera", "normals_camera", "first_from_frame_estimated", "tracking_rmse_m", "tracking_fitness"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_result_shapes_progress_and_benchmark(sweep, fused_clean):
    first_world_from_camera, _ = sweep
    result, calls = fused_clean
    assert calls == [(i, N_FRAMES) for i in range(N_FRAMES)]
    n = len(result.points_camera)
    assert result.points_camera.shape == result.normals_camera.shape == (n, 3)
    assert result.first_from_frame_estimated.shape == (N_FRAMES, 4, 4)
    assert result.tracking_rmse_m.shape == result.tracking_fitness.shape == (N_FRAMES,)
    assert result.tracking_rmse_m[0] == 0.0 and result.tracking_fitness[0] == 1.0
    np.testing.assert_allclose(np.linalg.norm(result.normals_camera, axis=1), 1.0, atol=1e-5)
    assert np.all(np.diff(result.points_camera[:, 0]) >= 0)  # sorted by x first
    # The normals are the true surfaces' (the analytic scene's): on the table, away from the cubes and the wall, the
    # world's z up, turned into the first frame; and every normal points to free space, towards the camera.
    world_from_first = first_world_from_camera[0]
    world_points = points_world(result, world_from_first)
    normals_world = result.normals_camera @ world_from_first[:3, :3].T
    on_table = (np.abs(world_points[:, 2]) < VOXEL_M / 2) & (np.linalg.norm(world_points[:, :2], axis=1) > 0.2) & (
        np.abs((world_points - WALL_POINT) @ _wall_normal()) > 0.05)
    assert on_table.sum() > 10_000
    assert np.median(normals_world[on_table] @ [0.0, 0.0, 1.0]) > np.cos(np.radians(TABLE_NORMAL_DEG))
    assert np.mean(np.einsum("ij,ij->i", -result.points_camera, result.normals_camera) > 0) > 0.99
    # The timings are of this run: the stages (each timed apart) add up to no more than the total, which the wall clock
    # around the call bounds, and account for most of it (the rest is the loop's bookkeeping).
    t = result.timings_s
    assert t["per_frame_s"] == pytest.approx(t["total_s"] / N_FRAMES)
    parts = sum(t[name] for name in _fusion.STAGE_NAMES)
    assert 0.5 * t["total_s"] < parts <= t["total_s"] <= fused_clean_wall_s[0]
    print(
        f"\nbenchmark, {KINECT.width_px}x{KINECT.height_px}, voxel {VOXEL_M * 1e3:.0f} mm, {N_FRAMES} frames: "
        f"{t['per_frame_s'] * 1e3:.0f} ms/frame ({t['total_s']:.2f} s total: allocation {t['allocation_s']:.2f} s, "
        f"ray cast {t['raycast_s'] / (N_FRAMES - 1) * 1e3:.0f}, ICP {t['tracking_s'] / (N_FRAMES - 1) * 1e3:.0f}, "
        f"integration {t['integration_s'] / N_FRAMES * 1e3:.0f} ms/frame, extraction {t['extraction_s']:.2f} s)"
    )


def test_drift_of_the_truth_itself_is_zero_and_checks_its_input(sweep, fused_clean):
    world_from_camera, _ = sweep
    result, _ = fused_clean
    truth = first_from_frame_true(world_from_camera)
    exact = FusionResult(result.points_camera, result.normals_camera, truth, result.tracking_rmse_m, result.tracking_fitness, {})
    drift = exact.drift(truth)
    assert drift["max_translation_m"] == 0.0 and drift["max_rotation_rad"] < 1e-7
    with pytest.raises(ValueError, match=r"shape \(3, 4, 4\); expected \(15, 4, 4\)"):
        result.drift(truth[:3])


def test_bad_input_is_refused(sweep):
    _, frames = sweep
    with pytest.raises(ValueError, match="empty"):
        fuse_depth_frames([], KINECT)
    with pytest.raises(ValueError, match=r"depth frame 0 has shape \(480, 639\)"):
        fuse_depth_frames([frames[0][:, 1:]], KINECT)
    with pytest.raises(ValueError, match="dtype uint16"):
        fuse_depth_frames([(frames[0] * 1000).astype(np.uint16)], KINECT)
    with pytest.raises(ValueError, match="voxel_m must be > 0"):
        FusionOptions(voxel_m=0.0)
    with pytest.raises(ValueError, match="icp_iterations"):
        FusionOptions(icp_iterations=())


def test_empty_frames_and_lost_tracking_raise(sweep):
    _, frames = sweep
    with pytest.raises(FusionError, match="depth frame 0 has no valid depth"):
        fuse_depth_frames([np.zeros_like(frames[0])], KINECT, options=SMALL_GRID)
    far = np.full_like(frames[0], 2.0)  # all beyond depth_max_m
    nearly_empty = np.zeros_like(frames[1])
    nearly_empty[:5, :5] = frames[1][:5, :5]
    # A frame without depth, or one ICP cannot track, is dropped with its reason, and the scan goes on.
    result = fuse_depth_frames([frames[0], far, frames[1], nearly_empty, frames[2]], KINECT, options=SMALL_GRID)
    assert [i for i, _ in result.dropped] == [1, 3]
    assert "no valid depth" in result.dropped[0][1] and "ICP fitness" in result.dropped[1][1]
    assert result.tracked.tolist() == [True, False, True, False, True]
    assert np.isnan(result.first_from_frame_estimated[[1, 3]]).all() and np.isfinite(result.first_from_frame_estimated[[0, 2, 4]]).all()
    # Frames 2 and 4 (the sweep's frames 1 and 2) were tracked across the dropped frames, onto their true poses.
    drift = result.drift(first_from_frame_true(sweep[0])[[0, 0, 1, 1, 2]])
    assert np.isnan(drift["translation_m"][[1, 3]]).all() and drift["max_translation_m"] < NOISE_FREE_DRIFT_M
    # More than half the frames dropped: the scan fails, naming the frames and why, in one line.
    with pytest.raises(TrackingLostError, match=r"lost track of 2 of 3 frames, more than the 50% a scan may drop \(frame 1: no valid depth") as lost:
        fuse_depth_frames([frames[0], far, nearly_empty], KINECT, options=SMALL_GRID)
    assert [i for i, _ in lost.value.dropped] == [1, 2] and "\n" not in str(lost.value)


def test_fusion_at_known_poses_is_for_studies_only(sweep):
    """The error budget's oracle: the same frames integrated at given poses, never tracked."""
    from sim.sensors.fusion import fuse_at_known_poses

    world_from_camera, frames = sweep
    truth = first_from_frame_true(world_from_camera)
    result = fuse_at_known_poses(frames[:4], KINECT, truth[:4], options=SMALL_GRID)
    np.testing.assert_allclose(result.first_from_frame_estimated, truth[:4], atol=1e-12)
    distance = distance_to_scene(points_world(result, world_from_camera[0]))
    assert np.median(distance) < SURFACE_MEDIAN_M
    with pytest.raises(ValueError, match="shape"):
        fuse_at_known_poses(frames[:4], KINECT, truth[:3], options=SMALL_GRID)


def test_despeckle_drops_exactly_the_pixels_far_from_scipys_median(noisy_frames):
    """The compiled despeckle compares each pixel with its 5x5 median by counting, never forming it: against scipy's median."""
    from scipy.ndimage import median_filter

    depth = _fusion._check_depth(0, noisy_frames[0], KINECT, FusionOptions().depth_max_m)
    depth[::7, ::5] = 0.0  # holes count as 0 in the window
    depth[100:104, 200:260] += 0.05  # a strip of outliers
    rng = np.random.default_rng(3)
    threshold = rng.uniform(0.002, 0.02, depth.shape).astype(np.float32)
    median = median_filter(depth, size=5, mode="nearest")
    expected = np.where(np.abs(depth.astype(np.float64) - median) > threshold, 0.0, depth).astype(np.float32)
    got = _fusion._despeckle(depth, threshold)
    assert np.count_nonzero(expected != depth) > 1000  # the comparison drops pixels
    np.testing.assert_array_equal(got, expected)
