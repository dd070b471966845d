"""The digital twin end to end: touch the vertices, capture the cloud, calibrate, compare with the truth.

Data flows one way: the twin writes what a real cell would give (a points file
and a cloud file), the calibrator reads those files back and answers, and only
then is its answer compared with the twin's ground truth.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

import calib
from calib import apply_transform, invert_transform, rotation_angle_rad
from robots import load_robot

from ..sensors.camera import CameraProfile, get_profile
from .capture import Capture, ScanOptions, capture
from ..sensors.structured_light import StructuredLightModel
from ..cell.scene import Scene, TargetPlacement
from ..cell.robot_errors import DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM, RobotErrorModel, robot_streams
from ..cell.touch import TouchResult, teach_program
from .views import capture_joints_for_twin, check_default_view, placement_for_twin

__all__ = ["TwinConfig", "TwinResult", "run_twin", "sensor_model", "work_volume_base", "mapping_errors", "DEFAULT_CAPTURE_JOINTS_DEG",
           "DEFAULT_REPEATABILITY_SIGMA_MM", "DEFAULT_TOUCH_SIGMA_MM"]

#: Capture pose (URDF joint angles, degrees): the forearm camera sees the target from about 0.92 m.
DEFAULT_CAPTURE_JOINTS_DEG = (-9.0, -32.0, -32.0, 0.0, 10.0, 0.0)
#: The work volume over which mapping errors are reported: a box centred on the target in x and y,
#: from the table up, where the robot would work on what the camera sees (metres).
WORK_VOLUME_HALF_XY_M = 0.2
WORK_VOLUME_HEIGHT_M = 0.3


@dataclass(frozen=True)
class TwinConfig:
    """Everything that defines one twin run. Lengths in the unit their name states.

    ``capture_joints_deg`` and ``placement`` left at None become the robot's defaults (``sim.twin.views.robot_defaults``).
    With ``camera_view`` = (distance_m, elevation_deg), the capture joints come from ``capture_joints_for_view`` and,
    without a placement, the target is placed for the view (``placement_for_view``). Defaults filled in here are
    recognised again, so that ``dataclasses.replace(config, robot=...)`` or ``camera_view=...`` re-derives them.
    """

    def __post_init__(self) -> None:
        from .views import resolve_twin_defaults

        resolve_twin_defaults(self)

    camera: str = "zivid-one-plus-m"
    seed: int = 0
    noise: bool = True
    correlated_errors: bool = True
    robot_errors: RobotErrorModel = RobotErrorModel()
    capture_joints_deg: tuple[float, ...] | None = None  # URDF joint angles; None: the robot's default
    placement: TargetPlacement | None = None  # None: the robot's default, or placed for camera_view
    robot: str = "lrmate200id"  # sim.twin.views / robots.available_robots(): the LR Mate or a zoo arm
    camera_view: tuple[float, float] | None = None  # (distance_m, elevation_deg) of the camera from the target's centre
    target_path: str | None = None
    fusion: bool | None = None  # None: as the camera profile says (Kinect: KinectFusion scan)
    scan: ScanOptions = ScanOptions()
    noise_scale: float = 1.0  # multiplies every sensor error sigma (random and correlated)
    vertex_ids: tuple[int, ...] | None = None  # the vertices handed to the calibrator (None: all, in touch order)
    detection_voxel_mm: float | None = None  # the calibrator's detection voxel (None: its default, the target's diagonal / 160)


@dataclass(frozen=True, eq=False)
class TwinResult:
    config: TwinConfig
    calibration: calib.Calibration
    base_from_camera_true: np.ndarray
    vertices_camera_true: np.ndarray
    capture_joints_rad: np.ndarray
    touch: TouchResult
    capture: Capture
    errors: dict
    timings_s: dict = field(default_factory=dict)


def sensor_model(profile: CameraProfile, *, noise: bool = True, correlated_errors: bool = True, noise_scale: float = 1.0) -> StructuredLightModel:
    """The profile's sensor model with the error sources the run asks for, its sigmas times ``noise_scale``."""
    if not noise:
        return profile.sensor.without_noise()
    sensor = profile.sensor if noise_scale == 1.0 else profile.sensor.scaled(noise_scale)
    return sensor if correlated_errors else sensor.random_only()


def run_twin(config: TwinConfig, *, out_dir: str | Path | None = None, record: bool = False, progress=None) -> TwinResult:
    """Run the whole twin once.

    With ``out_dir``, writes ``points.txt``, ``cloud.ply``, ``base_from_camera.txt``,
    ``report.json`` (and ``recording.rrd`` if ``record``) there. They are written
    into a hidden staging folder first and moved in only when the whole run has
    succeeded, so a failed run leaves no partial output.

    Random streams: the robot's errors (one stream per source) and the sensor
    noise come from independent children of ``SeedSequence(seed)``; the calibrator's RANSAC uses
    ``default_rng(seed)``, exactly as ``cubecal calibrate --seed`` does, so the
    files written reproduce the demo's matrix.
    """
    timings: dict[str, float] = {}
    staging: Path | None = None
    created: Path | None = None  # the output folder, if this run made it (removed again if the run fails)
    done = False
    t0 = time.perf_counter()
    step = progress or (lambda msg: None)
    touch_ss, sensor_ss = np.random.SeedSequence(config.seed).spawn(2)
    robot = load_robot(config.robot)
    target = calib.load_target(config.target_path)
    profile = get_profile(config.camera)
    scene = Scene(robot, target, config.placement if config.placement is not None else placement_for_twin(config, robot, target))
    try:
        check_default_view(config, scene)
        step("touching the 15 vertices")
        errors_model = config.robot_errors if config.noise else config.robot_errors.off()
        program, _, touches = teach_program(scene, errors_model, robot_streams(touch_ss))
        touch = replace(program, touched_base=touches.reported_base, true_touch_base=touches.physical_base, joints_rad=touches.joints_rad)
        timings["touch_s"] = time.perf_counter() - t0

        step(f"capturing with {profile.name}")
        t1 = time.perf_counter()
        q_capture = np.radians(config.capture_joints_deg) if config.camera_view is None else capture_joints_for_twin(config, robot, scene)
        model = sensor_model(profile, noise=config.noise, correlated_errors=config.correlated_errors, noise_scale=config.noise_scale)
        # Fusion drift is an error source too: a noise-free run captures a single (perfect) frame.
        fusion = config.fusion if config.noise else False
        cap = capture(scene, profile, q_capture, rng=np.random.default_rng(sensor_ss), model=model, fusion=fusion, scan=config.scan,
                      progress=(lambda stage, i, n: step(f"{stage} frame {i}/{n}") if i == n else None) if progress else None)
        timings["capture_s"] = time.perf_counter() - t1

        # Ground truth, kept here in the twin.
        base_from_world = invert_transform(scene.world_from_base)
        base_from_camera_true = base_from_world @ cap.world_from_camera
        camera_from_target = invert_transform(cap.world_from_camera) @ scene.world_from_target
        vertices_camera_true = apply_transform(camera_from_target, target.vertices_target)

        # What a real cell hands to the calibrator: two files.
        out = Path(out_dir) if out_dir is not None else None
        if out is not None:
            created = out if not out.exists() else None
            out.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=".cubecal-partial-", dir=out))
            points_path, cloud_path = staging / "points.txt", staging / "cloud.ply"
            calib.write_points(points_path, touch.touched_base, comment=f"cubecal twin, camera {profile.name}, seed {config.seed}")
            calib.write_cloud(cloud_path, cap.cloud_camera)
            touched, cloud = calib.read_points(points_path), calib.read_cloud(cloud_path)
        else:
            touched, cloud = touch.touched_base, cap.cloud_camera

        step("calibrating")
        t2 = time.perf_counter()
        # The camera's datasheet-level per-capture errors (not this capture's draw) feed the predicted uncertainty.
        prior = (profile.capture_prior(float(np.median(cloud[:, 2])), noise_scale=config.noise_scale) if config.noise and config.correlated_errors
                 else calib.CapturePrior())
        ids = None if config.vertex_ids is None else tuple(int(i) for i in config.vertex_ids)
        if ids is not None:
            touched = touched[np.array(ids) - 1]
        detection = calib.PlaneDetectionOptions() if config.detection_voxel_mm is None else calib.PlaneDetectionOptions(voxel_m=config.detection_voxel_mm * 1e-3)
        cal = calib.calibrate(touched, cloud, target=target, rng=np.random.default_rng(config.seed), detection=detection,
                              options=calib.SolveOptions(capture_prior=prior, vertex_ids=ids))
        timings["calibrate_s"] = time.perf_counter() - t2

        # Only now: compare with the truth.
        error = invert_transform(base_from_camera_true) @ cal.base_from_camera
        vertex_err = np.linalg.norm(cal.vertices_camera - vertices_camera_true[cal.vertex_ids - 1], axis=1)
        work = mapping_errors(cal.base_from_camera, base_from_camera_true, work_volume_base(scene))
        errors = {
            "rotation_error_deg": float(np.degrees(rotation_angle_rad(error[:3, :3]))),
            "translation_error_mm": float(np.linalg.norm(cal.base_from_camera[:3, 3] - base_from_camera_true[:3, 3]) * 1e3),
            "vertex_rms_mm": cal.rms_m * 1e3,
            "vertex_max_mm": float(cal.residual_norms_m.max() * 1e3),
            "vertex_detection_error_rms_mm": float(np.sqrt(np.mean(vertex_err**2)) * 1e3),
            "vertex_detection_error_max_mm": float(vertex_err.max() * 1e3),
            "target_mapping_error_max_mm": float(np.max(np.linalg.norm(apply_transform(cal.base_from_camera, vertices_camera_true) - apply_transform(base_from_camera_true, vertices_camera_true), axis=1)) * 1e3),
            "work_volume_mapping_error_rms_mm": work["rms_mm"],
            "work_volume_mapping_error_max_mm": work["max_mm"],
        }
        timings["total_s"] = time.perf_counter() - t0
        result = TwinResult(config, cal, base_from_camera_true, vertices_camera_true, q_capture, touch, cap, errors, timings)
        if out is not None:
            calib.write_matrix(staging / "base_from_camera.txt", cal.base_from_camera, comment=f"cubecal twin estimate, camera {profile.name}, seed {config.seed}")
            calib.write_json(staging / "report.json", twin_report(result))
            if record:
                step("writing the Rerun recording")
                from .recording import record_twin

                record_twin(staging / "recording.rrd", scene=scene, result=result)
            for f in sorted(staging.iterdir()):
                os.replace(f, out / f.name)
        done = True
        return result
    finally:
        scene.close()
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        if created is not None and not done:
            try:
                created.rmdir()  # only if still empty
            except OSError:
                pass


def work_volume_base(scene: Scene, *, n_xy: int = 5, n_z: int = 4) -> np.ndarray:
    """(n_xy*n_xy*n_z, 3) grid points of the work volume in ``base``, metres.

    A box centred on the target in x and y (+-WORK_VOLUME_HALF_XY_M), from the
    table top up by WORK_VOLUME_HEIGHT_M: where parts the camera sees would lie.
    """
    base_from_world = invert_transform(scene.world_from_base)
    centre = apply_transform(base_from_world, scene.world_from_target[:3, 3][None])[0]
    table_z = apply_transform(base_from_world, np.array([[0.0, 0.0, scene.table_top_z_m]]))[0, 2]
    xs = centre[0] + np.linspace(-WORK_VOLUME_HALF_XY_M, WORK_VOLUME_HALF_XY_M, n_xy)
    ys = centre[1] + np.linspace(-WORK_VOLUME_HALF_XY_M, WORK_VOLUME_HALF_XY_M, n_xy)
    zs = table_z + np.linspace(0.0, WORK_VOLUME_HEIGHT_M, n_z)
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)


def mapping_errors(base_from_camera_estimate: np.ndarray, base_from_camera_true: np.ndarray, points_base: np.ndarray) -> dict:
    """How far the estimate maps points that the true transform maps to ``points_base`` (mm)."""
    camera_from_base_true = invert_transform(base_from_camera_true)
    mapped = apply_transform(base_from_camera_estimate, apply_transform(camera_from_base_true, points_base))
    d = np.linalg.norm(mapped - points_base, axis=1) * 1e3
    return {"rms_mm": float(np.sqrt(np.mean(d**2))), "max_mm": float(d.max())}


def _mm(m: np.ndarray) -> list:
    m = np.array(m, float)
    m[:3, 3] *= 1e3
    return m.tolist()


def twin_report(result: TwinResult) -> dict:
    cfg = result.config
    return {
        "camera": cfg.camera,
        "seed": cfg.seed,
        "noise": cfg.noise,
        **result.errors,
        "base_from_camera_true": _mm(result.base_from_camera_true),
        "base_from_camera_estimate": _mm(result.calibration.base_from_camera),
        "capture_joints_rad": result.capture_joints_rad.tolist(),
        "capture_joints_convention": "URDF joint angles, radians (FANUC controller J3 = joint_3 - J2)",
        "config": {k: (asdict(v) if hasattr(v, "__dataclass_fields__") else v) for k, v in asdict(cfg).items()},
        "sensor_model": sensor_model(result.capture.profile, noise=cfg.noise, correlated_errors=cfg.correlated_errors, noise_scale=cfg.noise_scale).describe(),
        "capture_stats": result.capture.stats,
        "cloud_points": int(len(result.capture.cloud_camera)),
        "touch_min_clearance_mm": result.touch.min_clearance_m * 1e3,
        "calibration": calib.report_dict(result.calibration),
        "timings_s": result.timings_s,
    }
