"""Benchmarks that print figures (one JSON line each); nothing is asserted."""

from __future__ import annotations

import json
import os
import time

import numpy as np

__all__ = ["BENCH_GROUPS", "run_bench"]

#: The groups of figures ``cubecal bench --only`` picks from.
BENCH_GROUPS = ("sensor", "render", "fusion", "scale", "calibrate", "trial", "sweep")


def _emit(name: str, value: float, unit: str, **extra) -> dict:
    row = {"name": name, "value": round(float(value), 4), "unit": unit, "cores": os.cpu_count(), **extra}
    print(json.dumps(row), flush=True)
    return row


def _median_s(times: list[float]) -> float:
    return float(np.median(np.asarray(times, float)))


def _twin_figures(rows: list[dict], *, repeats: int, only: set[str] | None) -> None:
    """Groups ``trial`` and ``calibrate``: one twin trial per camera, then the calibration of its cloud alone.

    ``trial_<camera>_s``: wall time of ``run_twin(TwinConfig(camera=..., seed=0))`` (touch, capture,
    calibrate, compare), median of ``repeats`` trials, each planning its touching program (``forget_programs``: a trial
    on a new cell; a sweep of one cell plans once per worker). ``calibrate_zivid_full_s`` / ``calibrate_kinect_s``:
    ``calib.calibrate`` on the trial's cloud, already in memory (full resolution for the Zivid), to the
    matrix, median of ``repeats`` runs; ``..._open3d_ransac_s`` the same with Open3D's RANSAC backend.
    """
    import calib

    from ..cell.touch import forget_programs
    from ..twin.run import TwinConfig, run_twin

    want_trial = not only or "trial" in only
    want_calibrate = not only or "calibrate" in only
    if not (want_trial or want_calibrate):
        return
    target = calib.load_target()
    trial_s = {}
    for camera, short, figure in (("zivid-one-plus-m", "zivid", "calibrate_zivid_full_s"), ("kinect360", "kinect", "calibrate_kinect_s")):
        walls, parts = [], []
        for _ in range(max(1, repeats) if want_trial else 1):
            forget_programs()  # each trial plans its touching program, as a trial on a new cell does
            t0 = time.perf_counter()
            result = run_twin(TwinConfig(camera=camera, seed=0))
            walls.append(time.perf_counter() - t0)
            parts.append(result.timings_s)
        if want_trial:
            trial_s[short] = _median_s(walls)
            rows.append(_emit(f"trial_{short}_s", trial_s[short], "s", repeats=len(walls),
                              **{k: round(_median_s([p[k] for p in parts]), 4) for k in ("touch_s", "capture_s", "calibrate_s")}))
        if want_calibrate:
            cloud, touched = result.capture.cloud_camera, result.touch.touched_base
            times = []
            for _ in range(max(1, repeats)):
                t0 = time.perf_counter()
                calib.calibrate(touched, cloud, target=target, rng=np.random.default_rng(0))
                times.append(time.perf_counter() - t0)
            rows.append(_emit(figure, _median_s(times), "s", points=len(cloud), repeats=len(times), ransac="numpy"))
            if short == "zivid":
                # Beside it, in the same run, the bare Open3D pipeline a user would write for the same cloud: ten planes
                # peeled off in turn, each Open3D's segment_plane with 1000 iterations (issue 30's reference).
                bare = [_bare_open3d_planes_s(cloud) for _ in range(max(1, repeats))]
                rows.append(_emit("open3d_ten_planes_zivid_full_s", _median_s(bare), "s", points=len(cloud), repeats=len(bare), planes=BARE_PLANES,
                                  iterations=BARE_ITERATIONS))
                rows.append(_emit("calibrate_vs_open3d_ratio", _median_s(times) / _median_s(bare), "x", points=len(cloud)))
            # The same with Open3D's segment_plane as the RANSAC backend (calib.detect, step 5).
            detection = calib.PlaneDetectionOptions(ransac="open3d")
            times = []
            for _ in range(max(1, repeats)):
                t0 = time.perf_counter()
                calib.calibrate(touched, cloud, target=target, rng=np.random.default_rng(0), detection=detection)
                times.append(time.perf_counter() - t0)
            rows.append(_emit(f"{figure[:-2]}_open3d_ransac_s", _median_s(times), "s", points=len(cloud), repeats=len(times), ransac="open3d"))
    if len(trial_s) == 2:
        rows.append(_emit("trial_kinect_over_zivid", trial_s["kinect"] / trial_s["zivid"], "x"))


#: The bare Open3D pipeline of ``calibrate_vs_open3d_ratio``: this many planes, each from this many RANSAC iterations, at
#: this inlier distance (the Zivid's point noise is about 0.1 mm at 0.9 m).
BARE_PLANES, BARE_ITERATIONS, BARE_THRESHOLD_M = 10, 1000, 0.5e-3


def _bare_open3d_planes_s(points: np.ndarray) -> float:
    """Seconds for what a user would write with Open3D alone: ``segment_plane(threshold, 3, 1000)`` ten times, each plane's
    inliers removed before the next (Open3D's RANSAC seeded, its default early stop kept); the cloud's conversion included."""
    from calib import o3d

    o3d.utility.random.seed(0)
    t0 = time.perf_counter()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, float)))
    for _ in range(BARE_PLANES):
        if len(cloud.points) < 3:
            break
        _, inliers = cloud.segment_plane(distance_threshold=BARE_THRESHOLD_M, ransac_n=3, num_iterations=BARE_ITERATIONS)
        cloud = cloud.select_by_index(inliers, invert=True)
    return time.perf_counter() - t0


def _stream_s(_: int = 0) -> float:
    """Seconds for 60 passes of ``b = 2 a`` over 56 MB arrays: memory traffic, little arithmetic."""
    a = np.ones(7_000_000)
    b = np.empty_like(a)
    t0 = time.perf_counter()
    for _ in range(60):
        np.multiply(a, 2.0, out=b)
    return time.perf_counter() - t0


def _stream_slowdown_2w() -> float:
    """How much longer the memory stream takes with a copy of it running on the other core (best of 3 each)."""
    import multiprocessing as mp

    alone = min(_stream_s() for _ in range(3))
    with mp.get_context("spawn").Pool(2) as pool:
        both = min(max(pool.map(_stream_s, [0, 1])) for _ in range(3))
    return both / alone


def _spin(stop, core: int) -> None:
    """A pure-Python loop on ``core`` until ``stop`` is set: it keeps a core busy and touches almost no memory."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    x = 0
    while not stop.is_set():
        for i in range(20000):
            x += i * i


def _twin_capture_slowdown_beside_spin() -> tuple[float, float, float]:
    """A Zivid capture (ray casting and the sensor model) alone, then while a pure-Python loop keeps the other core busy.

    Both pinned, best of 3 each. Returns (alone s, beside s, ratio).
    """
    import multiprocessing as mp

    import calib
    from robots import load_robot

    from ..sensors.camera import PROFILES
    from ..twin.capture import capture
    from ..cell.scene import Scene
    from ..twin.run import DEFAULT_CAPTURE_JOINTS_DEG

    if not hasattr(os, "sched_setaffinity") or (os.cpu_count() or 1) < 2:
        return float("nan"), float("nan"), float("nan")
    mine = os.sched_getaffinity(0)
    core = min(mine)
    os.sched_setaffinity(0, {core})
    other = next(c for c in range(os.cpu_count() or 1) if c != core)
    try:
        q = np.radians(DEFAULT_CAPTURE_JOINTS_DEG)
        profile = PROFILES["zivid-one-plus-m"]
        with Scene(load_robot("lrmate200id"), calib.load_target()) as scene:
            def best() -> float:
                times = []
                for _ in range(3):
                    t0 = time.perf_counter()
                    capture(scene, profile, q, rng=np.random.default_rng(0))
                    times.append(time.perf_counter() - t0)
                return min(times)

            capture(scene, profile, q, rng=np.random.default_rng(0))  # warm-up
            alone = best()
            ctx = mp.get_context("spawn")
            stop = ctx.Event()
            spinner = ctx.Process(target=_spin, args=(stop, other), daemon=True)
            spinner.start()
            time.sleep(1.0)
            try:
                beside = best()
            finally:
                stop.set()
                spinner.join()
    finally:
        os.sched_setaffinity(0, mine)
    return alone, beside, beside / alone


#: The scan lengths of the ``scale`` group.
SCAN_FRAMES = (12, 24, 48)


def run_bench(*, repeats: int = 3, only: set[str] | None = None) -> list[dict]:
    """Sensor-model frame rate per profile, fusion time per frame (with each stage's part: ``fusion_<stage>_s_per_frame``,
    ``fusion_icp_level<k>_s_per_frame`` coarsest first, and the scan's render and sensor model per frame), vertex location
    and calibration time per profile, whole twin trials and sweep throughput (groups: sensor, render, fusion, calibrate,
    trial, sweep, scale)."""
    import calib
    from calib import invert_transform
    from robots import load_robot

    from ..sensors.camera import PROFILES
    from ..twin.capture import ScanOptions, capture
    from ..twin.render import raycast_world
    from ..cell.scene import Scene
    from ..sensors.structured_light import draw_capture, sense_frame
    from ..twin.run import DEFAULT_CAPTURE_JOINTS_DEG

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
            world = raycast_world(scene, invert_transform(world_from_camera))
            draw = draw_capture(profile.sensor, rng)
            sense_frame(world, profile.intrinsics, profile.sensor, rng=rng, draw=draw)  # warm-up
            t0 = time.perf_counter()
            for _ in range(repeats):
                sense_frame(world, profile.intrinsics, profile.sensor, rng=rng, draw=draw)
            dt = (time.perf_counter() - t0) / repeats
            rows.append(_emit(f"sensor_{short}_fps", 1.0 / dt, "frames/s", pixels=profile.intrinsics.width_px * profile.intrinsics.height_px))
        kinect = PROFILES["kinect360"]
        if not only or "render" in only:
            from ..twin.render import render_depth, render_depth_o3d

            px = kinect.intrinsics.width_px * kinect.intrinsics.height_px
            t0 = time.perf_counter()
            render_depth(scene.client, world_from_camera, kinect.intrinsics, max_range_m=kinect.max_range_m)
            rows.append(_emit("render_pybullet_rays_per_s", px / (time.perf_counter() - t0), "rays/s", pixels=px))
            t0 = time.perf_counter()
            render_depth_o3d(scene, invert_transform(world_from_camera), kinect.intrinsics, max_range_m=kinect.max_range_m)
            rows.append(_emit("render_open3d_rays_per_s", px / (time.perf_counter() - t0), "rays/s", pixels=px))
        if not only or "fusion" in only:
            # The default scan (ScanOptions().frames): the render and the sensor model per frame, then each stage of the fusion per frame
            # (its compiled kernels are warmed up by a 2-frame scan first, as every scan after the first in a process finds them).
            capture(scene, kinect, q, rng=np.random.default_rng(1), scan=ScanOptions(frames=2, static_frames=1))
            frames = ScanOptions().frames
            t0 = time.perf_counter()
            cap = capture(scene, kinect, q, rng=np.random.default_rng(1), scan=ScanOptions(frames=frames))
            wall = time.perf_counter() - t0
            t = cap.fusion.timings_s
            rows.append(_emit("fusion_kinect_s_per_frame", cap.stats["fusion_s_per_frame"], "s", frames=frames, voxel_mm=cap.stats["voxel_mm"],
                              frames_dropped=cap.stats["frames_dropped"]))
            rows.append(_emit("scan_kinect_render_and_sensor_s_per_frame", (wall - t["total_s"]) / frames, "s", frames=frames))
            for name, seconds in cap.stats["scan_timings_s"].items():  # the arm's pose, the world's meshes, ray casting, the sensor model
                rows.append(_emit(f"scan_{name[:-2]}_s_per_frame", seconds / frames, "s", frames=frames))
            from ..sensors.fusion import STAGE_NAMES

            for name in STAGE_NAMES:
                rows.append(_emit(f"fusion_{name[:-2]}_s_per_frame", t[name] / frames, "s", frames=frames))
            for level, seconds in enumerate(t["icp_levels_s"]):
                rows.append(_emit(f"fusion_icp_level{level}_s_per_frame", seconds / frames, "s", frames=frames,
                                  stride=2 ** (len(t["icp_levels_s"]) - 1 - level)))
        if not only or "scale" in only:
            # How a scan's cost grows with its frames: whole scans (render, sensor model, fusion) of 12, 24 and 48 frames.
            capture(scene, kinect, q, rng=np.random.default_rng(1), scan=ScanOptions(frames=2, static_frames=1))  # compiled kernels warm
            scan_s = {}
            for frames in SCAN_FRAMES:
                t0 = time.perf_counter()
                capture(scene, kinect, q, rng=np.random.default_rng(1), scan=ScanOptions(frames=frames))
                scan_s[frames] = time.perf_counter() - t0
                rows.append(_emit(f"scan_kinect_{frames}_frames_s", scan_s[frames], "s", frames=frames, s_per_frame=round(scan_s[frames] / frames, 4)))
            rows.append(_emit("scan_kinect_48_over_12_frames", scan_s[48] / scan_s[12], "x", frames_ratio=4))
        if not only or "calibrate" in only:
            for name, profile in PROFILES.items():
                short = name.split("-")[0]
                cap = capture(scene, profile, q, rng=np.random.default_rng(2), scan=ScanOptions(frames=12))
                t0 = time.perf_counter()
                calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng(0))
                rows.append(_emit(f"locate_vertices_{short}_s", time.perf_counter() - t0, "s", points=len(cap.cloud_camera)))
    _twin_figures(rows, repeats=repeats, only=only)
    if not only or "sweep" in only:
        # Sweep throughput: 12 Zivid trials in this process (what --workers 1 does); then 16 with a pool of 1 and
        # of 2 worker processes, each pinned to a core (pool start-up included), run twice in turn (1, 2, 1, 2) and
        # the better run of each kept, since other load on a shared machine only ever slows a run down.
        # The scaling is 2w / 1w; the median wall time of one trial inside its worker shows what sharing costs.
        from ..sweeps.sweep import bench_throughput

        per_min, wall = bench_throughput(1, trials=12, in_process=True)
        rows.append(_emit("sweep_trials_per_min_in_process", per_min, "trials/min", trials=12, workers=1, trial_wall_s=round(wall, 3)))
        best: dict[int, tuple[float, float]] = {}
        for workers in (1, 2, 1, 2):
            per_min, wall = bench_throughput(workers, trials=16)
            if workers not in best or per_min > best[workers][0]:
                best[workers] = (per_min, wall)
        for workers in (1, 2):
            rows.append(_emit(f"sweep_trials_per_min_{workers}w", best[workers][0], "trials/min", trials=16, workers=workers, runs=2,
                              trial_wall_s=round(best[workers][1], 3)))
        rows.append(_emit("sweep_scaling_2w", best[2][0] / best[1][0], "x", workers=2))
        # The same 16 trials on a Dask LocalCluster of two worker processes, one thread each (started before the timing).
        from dask.distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            per_min, wall = bench_throughput(2, trials=16, scheduler=cluster.scheduler_address)
        rows.append(_emit("sweep_trials_per_min_dask_2w", per_min, "trials/min", trials=16, workers=2, trial_wall_s=round(wall, 3)))
        rows.append(_emit("sweep_dask_over_pool_2w", per_min / best[2][0], "x", workers=2))
        # What two workers share. A pure memory stream beside a copy of itself; and a Zivid capture beside a pure-Python
        # loop on the other core, which needs no memory bandwidth: if that slows the capture too, the cores share more.
        rows.append(_emit("memory_stream_slowdown_2w", _stream_slowdown_2w(), "x", array_mb=56))
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from ..sweeps.trial import init_worker

        context = mp.get_context("spawn")  # a fresh process, pinned to the first core with one thread, as a sweep worker is
        with ProcessPoolExecutor(1, mp_context=context, initializer=init_worker, initargs=(context.Value("i", 0),)) as pool:
            alone, beside, ratio = pool.submit(_twin_capture_slowdown_beside_spin).result()
        rows.append(_emit("capture_slowdown_beside_python_loop", ratio, "x", alone_s=round(alone, 3), beside_s=round(beside, 3)))
    return rows
