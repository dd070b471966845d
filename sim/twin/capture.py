"""Captures: a Zivid single shot, or a Kinect scan fused with KinectFusion.

A scan sweeps the forearm camera through a short closed loop of joints 1-3
around the capture pose, starting at it, so that the fused model is expressed
in the camera frame of the capture pose (frame 0). Every frame is rendered with
the full sensor model; the errors correlated across a capture are drawn once
per scan (the sensor's thermal state does not change in two seconds), with a
small frame-to-frame jitter of the distortion field.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from calib import InputError, invert_transform

from ..sensors.camera import CameraProfile, cloud_from_depth
from .render import raycast_world
from .scan_frames import NOISY_ABOVE, NOISY_FRAMES, SCAN_FRAMES
from ..cell.scene import Scene
from ..sensors.structured_light import PixelWindow, SensedFrame, StructuredLightModel, draw_capture, sense_frame

__all__ = ["Capture", "ScanOptions", "ScanProgress", "capture", "scan_joints", "scan_window"]

#: Pixels added around the projected volume: the sensor model's edge filters then see the volume's border pixels
#: with the neighbours the whole image would give them.
WINDOW_PAD_PX = 8


@dataclass(frozen=True)
class ScanOptions:
    """A KinectFusion scan: ``frames`` frames over a loop of +-``sweep_deg`` on J1 and half that on J2/J3.

    Attributes
    ----------
    frames : int
        Frames of the scan, the first at the capture pose.
    sweep_deg : float, degrees
        Amplitude of the loop on joint 1 (URDF joint angles); joints 2 and 3 move by up to the same amount
        (``0.5 sweep (1 - cos)``).
    voxel_m : float, metres
        The TSDF voxel edge of the fused volume.
    static_frames : int
        The arm rests at the capture pose for the first frames, as scans start.
    depth_max_m : float, metres
        The fused volume's depth limit (at most the sensor's ``max_range_m``).
    icp_max_pair_m : float, metres
        ICP pairs farther apart are rejected (the fusion's depth outlier truncation).
    volume_margin_m : float or None, metres
        A volume for the scan, as a KinectFusion user may set one around what they scan: the target's bounding box
        grown by this margin on every side (so that it holds the table around the target). Only the image window
        that sees the volume from the scan's frames is rendered, sensed and fused (:func:`scan_window`). None (the
        default): the whole image. Measured on the default Kinect cell (24 frames, 12 seeds), 0.1 m halves the
        capture's time (10.0 to 5.2 s, median) at the same error at unseen poses (1.46 and 1.31 mm RMS, median), but
        its tracking has less of the cell to hold on to: at three times the Kinect's noise one of two seeds drifted
        32 mm (8 mm with the whole image), and 0.05 m drifted 8 mm at the datasheet's noise. So it is not the default.
    noisy_frames : int or None
        A scan whose first frame is noisier than ``noisy_above`` times the camera's datasheet (the noise scale its fusion
        estimates from that frame, :func:`sim.sensors.fusion.first_frame_noise_scale`) goes on to this many frames, over the
        same loop, as an operator who sees a noisy first frame scans longer; None (or at most ``frames``): never. The frames
        then are those of a scan of ``noisy_frames`` (the same poses and noise draws, in the same order), the window
        (``volume_margin_m``) that of ``frames``. Measured with 12 frames: ``cubecal sweep --camera kinect360 --noise-scale
        2,2.75 --frames 12,24 --trials 20 --seed 5`` refused none of 20 trials at twice the datasheet's noise with either
        length, and 11 of 20 at 2.75 times with 12 frames against 1 with 24; the trust study at 12 frames
        (``assets/trust_12frames``) refused 19 of 500 trials, 18 of them Kinect scans 2.4 to 3 times noisier than the datasheet;
        with 24 frames where the first frame is noisy (``assets/trust_grown``: a scan grew in 99 of its 238 Kinect trials) it refused 6,
        and met every goal of issue 29.
    noisy_above : float
        The first frame's noise scale (over the datasheet's) beyond which the scan is ``noisy_frames`` long: 2, where the
        sweep above saw no refusal with 12 frames, and below the 2.4 times where the trust study's refusals began (the
        first frame's estimate of the twin's drawn scale was within 0.90-1.18 of it there, 5th-95th percentile).
    """

    frames: int = SCAN_FRAMES  # the fused camera's datasheet terms hold for it (sim.twin.scan_frames)
    sweep_deg: float = 2.5
    voxel_m: float = 0.002
    static_frames: int = 4  # the arm rests at the capture pose for the first frames, as scans start
    depth_max_m: float = 1.6  # the fused volume's depth limit
    icp_max_pair_m: float = 0.05  # ICP pairs farther apart are rejected
    volume_margin_m: float | None = None  # a fused volume: the target's box grown by this; None (default): the whole image
    noisy_frames: int | None = NOISY_FRAMES  # a scan whose first frame is noisier than noisy_above x the datasheet goes on to this many frames
    noisy_above: float = NOISY_ABOVE

    def __post_init__(self) -> None:
        if self.noisy_frames is not None and not (isinstance(self.noisy_frames, int) and self.noisy_frames >= 1):
            raise InputError(f"noisy_frames must be a whole number of frames >= 1 or None, got {self.noisy_frames!r}")
        if not (np.isfinite(self.noisy_above) and self.noisy_above > 0):
            raise InputError(f"noisy_above must be a finite noise scale > 0 (times the datasheet's noise), got {self.noisy_above!r}")
        if self.volume_margin_m is not None and not (np.isfinite(self.volume_margin_m) and self.volume_margin_m >= 0):
            raise InputError(f"volume_margin_m must be a finite number >= 0 (metres) or None, got {self.volume_margin_m!r}")


class ScanProgress:
    """Per-frame progress of a scan, as the ``progress(stage, i, n)`` callback of :func:`capture`.

    On a terminal, a tqdm bar per stage ("render", "fuse") advances with every frame. Elsewhere (a log, a pipe),
    it stays line-based and quiet: ``say`` gets one line as each stage starts, e.g. "fusing 12 frames".
    """

    _WORDS = {"render": "rendering", "fuse": "fusing"}

    def __init__(self, say, *, stream=None):
        import sys

        self.say = say
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.stage: str | None = None
        self.n: int | None = None
        self.bar = None

    def __call__(self, stage: str, i: int, n: int) -> None:
        if stage != self.stage:
            self.close()
            self.stage = stage
            if self.tty:
                from tqdm import tqdm

                self.bar = tqdm(total=n, desc=f"{self._WORDS.get(stage, stage)} {n} frames", unit="frame", file=self.stream, leave=False, dynamic_ncols=True)
            else:
                self.say(f"{self._WORDS.get(stage, stage)} {n} frames")
        elif self.n is not None and n != self.n:  # the scan grew (ScanOptions.noisy_frames)
            if self.bar is not None:
                self.bar.total = n
                self.bar.set_description(f"{self._WORDS.get(stage, stage)} {n} frames")
            else:
                self.say(f"the first frame is noisy: {self._WORDS.get(stage, stage)} {n} frames")
        self.n = n
        if self.bar is not None:
            self.bar.update(i - self.bar.n)
        if i >= n:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class _TimedWorld:
    """A ``RaycastWorld`` whose ray casts add their seconds to ``clock["raycast_s"]`` (the scan's stage timings)."""

    def __init__(self, world, clock: dict):
        self._world, self._clock = world, clock

    def cast(self, origins, directions):
        t0 = time.perf_counter()
        try:
            return self._world.cast(origins, directions)
        finally:
            self._clock["raycast_s"] += time.perf_counter() - t0

    def blocked_before(self, origin, directions, margin_m):
        t0 = time.perf_counter()
        try:
            return self._world.blocked_before(origin, directions, margin_m)
        finally:
            self._clock["raycast_s"] += time.perf_counter() - t0


@dataclass(frozen=True, eq=False)
class Capture:
    """One capture. cloud_camera (N,3) metres in the optical frame (x right, y down, z forward) at the capture pose.

    Attributes
    ----------
    profile : CameraProfile
        The camera.
    depth_m : (H, W) float array, metres
        The first (or only) raw frame's depth (z in the camera optical frame), 0 = no data (and outside a scan's
        window, ``stats["window_px"]``).
    body : (H, W) int array
        The pybullet body id each pixel of that frame sees, -1 for none (and outside a scan's window).
    cloud_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward) at the capture pose
        The single shot's back-projected depth, or the fused scan's points.
    world_from_camera : (4, 4) float array, metres
        The true camera optical frame at the capture pose in the world (the robot's URDF root link).
    frame : SensedFrame or None
        The first (or only) frame with its masks and statistics; a scan's are its window's pixels
        (``stats["window_px"]``: u0, v0, width, height; None for the whole image).
    normals_camera : (N, 3) float array or None, unit vectors, camera optical frame
        The fused points' normals (scans only).
    fusion : FusionResult or None
        The fusion's result for a scan, else None.
    first_from_frame_true : (F, 4, 4) float array or None, metres
        True poses of a scan's frames in frame 0's camera optical frame (for the drift report only).
    stats : dict
        A single shot's pixel counts (``valid_px``, ``shadow_px``, ...); a scan's ``frames``, ``voxel_mm``,
        tracking RMSE and drift (mm, degrees), ``fusion_s_per_frame`` and ``fused_points``.
    oracle_cloud_camera : (M, 3) float array or None, metres, camera optical frame
        For error studies only (``tracking="both"``): the same frames fused at their true poses.
    """

    profile: CameraProfile
    depth_m: np.ndarray
    body: np.ndarray
    cloud_camera: np.ndarray
    world_from_camera: np.ndarray
    frame: SensedFrame | None = None
    normals_camera: np.ndarray | None = None
    fusion: object | None = None
    first_from_frame_true: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    oracle_cloud_camera: np.ndarray | None = None  # tracking="both": the same frames fused at the true poses


def scan_joints(q_capture_rad: np.ndarray, options: ScanOptions) -> np.ndarray:
    """(F, 6) joint angles of the scan loop, starting at the capture pose."""
    moving = max(options.frames - options.static_frames, 0)
    s = np.concatenate([np.zeros(min(options.static_frames, options.frames)), np.arange(moving) / max(moving, 1)])
    a = np.radians(options.sweep_deg)
    dq = np.zeros((len(s), len(q_capture_rad)))
    dq[:, 0] = a * np.sin(2 * np.pi * s)
    dq[:, 1] = 0.5 * a * (1 - np.cos(2 * np.pi * s))
    dq[:, 2] = 0.5 * a * (1 - np.cos(2 * np.pi * s))
    return np.asarray(q_capture_rad)[None, :] + dq


def scan_window(scene: Scene, intrinsics, world_from_frames: np.ndarray, margin_m: float | None) -> PixelWindow | None:
    """The image window that sees the scan's volume from every one of its frames, or None for the whole image.

    The volume is the target's axis-aligned bounding box in the world, grown by ``margin_m`` (metres) on every side.
    Its eight corners are projected into each frame's camera (``world_from_frames`` (F, 4, 4), metres, optical
    frames) and the window is the pixels' bounding rectangle over all frames, grown by ``WINDOW_PAD_PX`` and cut to
    the image. None when ``margin_m`` is None, or a corner lies within 5 cm of a camera's plane (the box is not in
    front of the camera), or the window would be the whole image anyway.
    """
    if margin_m is None:
        return None
    world = scene.mesh_vertices @ scene.world_from_target[:3, :3].T + scene.world_from_target[:3, 3]  # the target's mesh, world frame
    low, high = world.min(axis=0) - margin_m, world.max(axis=0) + margin_m
    box = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])
    us, vs = [], []
    for world_from_frame in world_from_frames:
        frame_from_world = invert_transform(world_from_frame)
        c = box @ frame_from_world[:3, :3].T + frame_from_world[:3, 3]
        if np.any(c[:, 2] < 0.05):
            return None
        us.append(intrinsics.fx_px * c[:, 0] / c[:, 2] + intrinsics.cx_px)
        vs.append(intrinsics.fy_px * c[:, 1] / c[:, 2] + intrinsics.cy_px)
    u0 = max(int(np.floor(np.min(us))) - WINDOW_PAD_PX, 0)
    v0 = max(int(np.floor(np.min(vs))) - WINDOW_PAD_PX, 0)
    u1 = min(int(np.ceil(np.max(us))) + WINDOW_PAD_PX, intrinsics.width_px - 1)
    v1 = min(int(np.ceil(np.max(vs))) + WINDOW_PAD_PX, intrinsics.height_px - 1)
    if u1 < u0 or v1 < v0:  # the volume lies outside the image: nothing to scan, the whole image shows why
        return None
    window = PixelWindow(u0, v0, u1 - u0 + 1, v1 - v0 + 1)
    return None if window == PixelWindow.full(intrinsics) else window


def capture(
    scene: Scene,
    profile: CameraProfile,
    q_capture_rad: np.ndarray,
    *,
    rng: np.random.Generator,
    model: StructuredLightModel | None = None,
    fusion: bool | None = None,
    scan: ScanOptions = ScanOptions(),
    progress=None,
    tracking: str = "icp",
    world_from_camera_at=None,
) -> Capture:
    """Capture the target at the capture pose: a single shot, or (Kinect) a fused scan.

    ``fusion=None`` follows the profile (Kinect: scan; Zivid: single shot).
    Ground truth is not used anywhere in the measurement; the true frame poses
    are only kept to report the fusion's drift afterwards.

    ``tracking`` (scans only): ``"icp"``, KinectFusion's own tracking (always, outside error studies);
    ``"true"``, integrate at the true poses; ``"both"``, the ICP result with the same frames fused
    at the true poses as well (``stats`` and ``oracle_cloud_camera``), so that an error budget can
    isolate the tracking drift.

    Parameters
    ----------
    scene : Scene
        The pybullet world; its joints are left at ``q_capture_rad``.
    profile : CameraProfile
        The camera (intrinsics in pixels).
    q_capture_rad : (6,) float array, radians, URDF joint angles
        The capture pose.
    rng : numpy.random.Generator
        Draws the capture's correlated errors and each frame's noise.
    model : StructuredLightModel, optional
        The sensor model (default: ``profile.sensor``).
    fusion : bool, optional
        Scan and fuse (True) or take a single shot (False); None follows ``profile.fusion``.
    scan : ScanOptions
        The scan's loop and fusion settings (scans only).
    progress : callable(stage, i, n), optional
        Called per frame with ``stage`` ``"render"`` or ``"fuse"`` (e.g. :class:`ScanProgress`).
    tracking : {"icp", "true", "both"}
        How a scan's frames are posed for fusion.
    world_from_camera_at : callable((6,) radians) -> (4, 4), optional
        Where the camera really is at given joints (world frame, metres): a physical arm whose kinematics differ
        from the nominal model the scene's arm moves with. Default: the scene's ``camera_optical`` link.

    Returns
    -------
    Capture
        ``cloud_camera`` (N, 3), metres, camera optical frame at the capture pose; ``world_from_camera``
        (4, 4), metres, the true camera pose in the world (URDF root link).

    Raises
    ------
    ValueError
        An unknown ``tracking``.
    FusionError
        A scan's frames cannot be fused (a frame without depth, ICP tracking lost, no surface).
    """
    if tracking not in ("icp", "true", "both"):
        raise InputError(f"tracking must be 'icp', 'true' or 'both', got {tracking!r}")
    model = model or profile.sensor
    use_fusion = profile.fusion if fusion is None else fusion
    draw = draw_capture(model, rng)
    def camera_at(q: np.ndarray) -> np.ndarray:
        return scene.world_from_link("camera_optical") if world_from_camera_at is None else np.asarray(world_from_camera_at(q), float)

    scene.set_joints(q_capture_rad)
    world_from_camera = camera_at(q_capture_rad)
    if not use_fusion:
        frame = sense_frame(raycast_world(scene, invert_transform(world_from_camera)), profile.intrinsics, model, rng=rng, draw=draw)
        cloud, _ = cloud_from_depth(frame.depth_m, profile.intrinsics)
        return Capture(profile, frame.depth_m, frame.body, cloud, world_from_camera, frame, stats=dict(frame.stats))

    from ..sensors.fusion import DepthNoise, FusionOptions, first_frame_noise_scale, fuse_at_known_poses, fuse_depth_frames

    # The tracking's noise model is the camera's datasheet (the profile's sensor), never the twin's scaled one: the
    # fusion estimates the noise's size from the first frame, as a real scan must.
    fusion_options = FusionOptions(voxel_m=scan.voxel_m, depth_max_m=min(model.max_range_m, scan.depth_max_m), depth_outlier_trunc_m=scan.icp_max_pair_m,
                                   noise=DepthNoise.from_sensor(profile.sensor, profile.intrinsics.fx_px))

    def loop(options: ScanOptions) -> tuple[np.ndarray, list]:
        joints = scan_joints(q_capture_rad, options)
        poses = []
        for q in joints:
            scene.set_joints(q)
            poses.append(camera_at(q))
        return joints, poses

    joints, world_from_frames = loop(scan)
    depths, poses, frames = [], [], []
    clock = {"pose_s": 0.0, "world_s": 0.0, "raycast_s": 0.0, "sensor_s": 0.0}
    window = scan_window(scene, profile.intrinsics, np.array(world_from_frames), scan.volume_margin_m)
    intrinsics = profile.intrinsics if window is None else window.intrinsics_of(profile.intrinsics)
    first_noise_scale = None
    i = 0
    while i < len(joints):
        q = joints[i]
        t0 = time.perf_counter()
        scene.set_joints(q)
        world_from_frame = world_from_frames[i]
        t1 = time.perf_counter()
        world = _TimedWorld(raycast_world(scene, invert_transform(world_from_frame)), clock)
        t2 = time.perf_counter()
        fr = sense_frame(world, profile.intrinsics, model, rng=rng, draw=draw, window=window)
        t3 = time.perf_counter()
        clock["pose_s"] += t1 - t0
        clock["world_s"] += t2 - t1
        clock["sensor_s"] += t3 - t2  # less the ray casting inside it, below
        depths.append(fr.depth_m)
        frames.append(fr)
        poses.append(invert_transform(world_from_camera) @ world_from_frame)
        if i == 0 and scan.noisy_frames is not None and scan.noisy_frames > len(joints):
            # The scan's length from its first frame's noise, the estimate its fusion will make (a frame without depth is
            # left to the fusion to refuse).
            first_noise_scale = first_frame_noise_scale(fr.depth_m, intrinsics, fusion_options) if np.any(fr.depth_m > 0) else None
            if first_noise_scale is not None and first_noise_scale > scan.noisy_above:
                joints, world_from_frames = loop(replace(scan, frames=scan.noisy_frames))
        i += 1
        if progress is not None:
            progress("render", i, len(joints))
    scene.set_joints(q_capture_rad)
    first_from_frame_true = np.array(poses)
    if tracking == "true":
        fused = fuse_at_known_poses(depths, intrinsics, first_from_frame_true, options=fusion_options)
    else:
        fused = fuse_depth_frames(depths, intrinsics, options=fusion_options,
                                  progress=(lambda i, n: progress("fuse", i + 1, n)) if progress is not None else None)
    oracle = None
    if tracking == "both":
        oracle = np.asarray(fuse_at_known_poses(depths, intrinsics, first_from_frame_true, options=fusion_options).points_camera, float)
    drift = fused.drift(first_from_frame_true)
    stats = {
        "frames": len(joints),  # noisy_frames when the first frame was noisier than noisy_above, else frames
        "frames_planned": scan.frames,
        "voxel_mm": scan.voxel_m * 1e3,
        "tracking_rmse_mm_mean": float(np.mean(fused.tracking_rmse_m[1:][fused.tracked[1:]]) * 1e3) if fused.tracked[1:].any() else 0.0,
        "drift_translation_mm_max": float(drift["max_translation_m"] * 1e3),
        "drift_rotation_deg_max": float(np.degrees(drift["max_rotation_rad"])),
        "fusion_s_per_frame": float(fused.timings_s.get("per_frame_s", np.nan)),
        "fused_points": int(len(fused.points_camera)),
        "frames_dropped": len(fused.dropped),
        "scan_timings_s": {**clock, "sensor_s": clock["sensor_s"] - clock["raycast_s"]},
        "noise_scale_estimated": float(fused.noise_scale),
        "sdf_trunc_mm": float(fused.sdf_trunc_m * 1e3),
        "window_px": None if window is None else [window.u0, window.v0, window.width_px, window.height_px],
    }
    shape = (profile.intrinsics.height_px, profile.intrinsics.width_px)
    depth0 = frames[0].depth_m if window is None else window.embed(frames[0].depth_m, shape, 0.0)
    body0 = frames[0].body if window is None else window.embed(frames[0].body, shape, -1)
    return Capture(profile, depth0, body0, np.asarray(fused.points_camera, float), world_from_camera, frames[0],
                   np.asarray(fused.normals_camera, float), fused, first_from_frame_true, stats, oracle)
