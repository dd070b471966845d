"""Benchmarks that print figures (one JSON line each); nothing is asserted."""

from __future__ import annotations

import json
import os
import time

import numpy as np

__all__ = ["run_bench"]


def _emit(name: str, value: float, unit: str, **extra) -> dict:
    row = {"name": name, "value": round(float(value), 4), "unit": unit, "cores": os.cpu_count(), **extra}
    print(json.dumps(row), flush=True)
    return row


def run_bench(*, repeats: int = 3, only: set[str] | None = None) -> list[dict]:
    """Sensor-model frame rate per profile, fusion time per frame, calibration time per profile."""
    import calib
    from calib import invert_transform
    from robots import load_robot

    from ._camera import PROFILES
    from ._capture import ScanOptions, capture
    from ._raycast import RaycastWorld
    from ._scene import Scene
    from ._sensor import draw_capture, sense_frame
    from ._twin import DEFAULT_CAPTURE_JOINTS_DEG

    rows = []
    target = calib.load_target()
    q = np.radians(DEFAULT_CAPTURE_JOINTS_DEG)
    with Scene(load_robot("lrmate200id"), target) as scene:
        scene.set_joints(q)
        world_from_camera = scene.world_from_link("camera_optical")
        for name, profile in PROFILES.items():
            short = name.split("-")[0]
            if only and f"sensor_{short}" not in only and "sensor" not in only:
                continue
            rng = np.random.default_rng(0)
            world = RaycastWorld(scene, invert_transform(world_from_camera))
            draw = draw_capture(profile.sensor, rng)
            sense_frame(world, profile.intrinsics, profile.sensor, rng=rng, draw=draw)  # warm-up
            t0 = time.perf_counter()
            for _ in range(repeats):
                sense_frame(world, profile.intrinsics, profile.sensor, rng=rng, draw=draw)
            dt = (time.perf_counter() - t0) / repeats
            rows.append(_emit(f"sensor_{short}_fps", 1.0 / dt, "frames/s", pixels=profile.intrinsics.width_px * profile.intrinsics.height_px))
        kinect = PROFILES["kinect360"]
        if not only or "render" in only:
            from ._camera import render_depth
            from ._raycast import render_depth_o3d

            px = kinect.intrinsics.width_px * kinect.intrinsics.height_px
            t0 = time.perf_counter()
            render_depth(scene.client, world_from_camera, kinect.intrinsics, max_range_m=kinect.max_range_m)
            rows.append(_emit("render_pybullet_rays_per_s", px / (time.perf_counter() - t0), "rays/s", pixels=px))
            t0 = time.perf_counter()
            render_depth_o3d(scene, invert_transform(world_from_camera), kinect.intrinsics, max_range_m=kinect.max_range_m)
            rows.append(_emit("render_open3d_rays_per_s", px / (time.perf_counter() - t0), "rays/s", pixels=px))
        if not only or "fusion" in only:
            cap = capture(scene, kinect, q, rng=np.random.default_rng(1), scan=ScanOptions(frames=12))
            rows.append(_emit("fusion_kinect_s_per_frame", cap.stats["fusion_s_per_frame"], "s", frames=12, voxel_mm=cap.stats["voxel_mm"]))
        if not only or "calibrate" in only:
            for name, profile in PROFILES.items():
                short = name.split("-")[0]
                cap = capture(scene, profile, q, rng=np.random.default_rng(2), scan=ScanOptions(frames=12))
                t0 = time.perf_counter()
                calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng(0))
                rows.append(_emit(f"locate_vertices_{short}_s", time.perf_counter() - t0, "s", points=len(cap.cloud_camera)))
    return rows
