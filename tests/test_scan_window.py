"""A scan that fuses only the volume around the target (``ScanOptions.volume_margin_m``): its pixel window.

The window's pixels must see exactly what the whole image's see (the same rays, the same image-wide distortion field and
trueness at their full-image coordinates), so that a windowed scan differs from a whole one only by what lies outside
it. Checked against the whole image's own frame, noise-free (every per-pixel draw off), bit for bit; the window must
hold every target vertex's projection from every frame of the scan; and a windowed scan must fuse the target.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib import InputError, apply_transform, invert_transform
from sim.cell.scene import Scene
from sim.sensors.camera import PROFILES
from sim.sensors.structured_light import CaptureDraw, PixelWindow, sense_frame
from sim.twin.capture import ScanOptions, capture, scan_joints, scan_window
from sim.twin.render import raycast_world
from sim.twin.run import TwinConfig
from sim.twin.views import resolve_cell

KINECT = PROFILES["kinect360"]


@pytest.fixture(scope="module")
def kinect_cell():
    cell = resolve_cell(TwinConfig(camera="kinect360"))
    with Scene(cell.robot, cell.target, cell.placement) as scene:
        yield scene, cell


@pytest.mark.parametrize("profile", ["kinect360", "zivid-one-plus-m"])
def test_a_windows_pixels_are_the_whole_images_pixels(kinect_cell, profile: str) -> None:
    """Noise-free but with a distortion field and (the Zivid's) trueness drawn: the window is the whole image's slice."""
    scene, cell = kinect_cell
    camera = PROFILES[profile]
    model = camera.sensor.without_noise()
    draw = CaptureDraw(np.array([0.02, -0.03, 0.015, 0.01, -0.02, 0.005]), np.eye(4), 1.0004, 1e-4)
    scene.set_joints(cell.capture_joints_rad)
    world = raycast_world(scene, invert_transform(scene.world_from_link("camera_optical")))
    whole = sense_frame(world, camera.intrinsics, model, rng=np.random.default_rng(0), draw=draw)
    window = PixelWindow(101, 57, 213, 177)
    part = sense_frame(world, camera.intrinsics, model, rng=np.random.default_rng(0), draw=draw, window=window)
    rows, columns = slice(57, 57 + 177), slice(101, 101 + 213)
    assert part.depth_m.shape == (177, 213)
    assert np.count_nonzero(part.depth_m) > 1000
    np.testing.assert_array_equal(part.depth_m, whole.depth_m[rows, columns])
    np.testing.assert_array_equal(part.body, whole.body[rows, columns])
    np.testing.assert_array_equal(part.shadow, whole.shadow[rows, columns])


def test_a_window_that_does_not_fit_the_image_is_refused(kinect_cell) -> None:
    scene, cell = kinect_cell
    scene.set_joints(cell.capture_joints_rad)
    world = raycast_world(scene, invert_transform(scene.world_from_link("camera_optical")))
    with pytest.raises(InputError, match="does not fit"):
        sense_frame(world, KINECT.intrinsics, KINECT.sensor, rng=np.random.default_rng(0), window=PixelWindow(600, 0, 100, 10))
    with pytest.raises(InputError, match="at least 1 x 1"):
        PixelWindow(0, 0, 0, 10)
    with pytest.raises(InputError, match="volume_margin_m"):
        ScanOptions(volume_margin_m=-0.1)


def test_the_window_holds_the_target_from_every_frame_and_a_windowed_scan_fuses_it(kinect_cell) -> None:
    scene, cell = kinect_cell
    options = ScanOptions(frames=8, static_frames=2, volume_margin_m=0.1)
    poses = []
    for q in scan_joints(cell.capture_joints_rad, options):
        scene.set_joints(q)
        poses.append(scene.world_from_link("camera_optical"))
    window = scan_window(scene, KINECT.intrinsics, np.array(poses), options.volume_margin_m)
    assert window is not None and window.fits(KINECT.intrinsics)
    assert window.width_px * window.height_px < 0.6 * KINECT.intrinsics.width_px * KINECT.intrinsics.height_px
    vertices_world = apply_transform(scene.world_from_target, cell.target.vertices_target)
    k = KINECT.intrinsics
    for world_from_camera in poses:  # every vertex, 0.1 m inside the volume's edge, projects well inside the window
        c = apply_transform(invert_transform(world_from_camera), vertices_world)
        u, v = k.fx_px * c[:, 0] / c[:, 2] + k.cx_px, k.fy_px * c[:, 1] / c[:, 2] + k.cy_px
        assert np.all((u > window.u0 + 20) & (u < window.u0 + window.width_px - 20)), u
        assert np.all((v > window.v0 + 20) & (v < window.v0 + window.height_px - 20)), v
    assert scan_window(scene, KINECT.intrinsics, np.array(poses), None) is None
    cap = capture(scene, KINECT, cell.capture_joints_rad, rng=np.random.default_rng(3), scan=options)
    assert cap.stats["window_px"] == [window.u0, window.v0, window.width_px, window.height_px]
    assert cap.depth_m.shape == (k.height_px, k.width_px) and not cap.depth_m[:, : window.u0].any()
    assert cap.stats["frames_dropped"] == 0
    # The fused cloud holds the target: the calibrator's own detection finds every vertex within 3 mm of the truth.
    import calib

    vertices_camera = apply_transform(invert_transform(cap.world_from_camera), vertices_world)
    found = calib.locate_vertices(cap.cloud_camera, target=cell.target, rng=np.random.default_rng(0)).vertices_camera
    error_mm = np.linalg.norm(found - vertices_camera, axis=1) * 1e3
    assert np.all(error_mm < 3.0), error_mm
