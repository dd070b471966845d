"""The digital twin end to end: touch the vertices, capture the cloud, calibrate, compare with the truth.

Data flows one way: the twin writes what a real cell would give (a points file
and a cloud file), the calibrator reads those files back and answers, and only
then is its answer compared with the twin's ground truth.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

import calib
from calib import InputError, apply_transform, invert_transform
from robots import available_robots, controller_joint_convention, stated_absolute_accuracy_m

from ..sensors.camera import CameraProfile, get_profile
from .bump import Bump
from .capture import Capture, ScanOptions, ScanProgress, capture
from ..sensors.structured_light import StructuredLightModel
from ..cell.scene import Scene, TargetPlacement
from ..cell.robot_errors import DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM, RobotErrorModel, robot_streams
from ..cell.touch import TouchResult, teach_program
from .metrics import calibration_errors, mapping_errors, pose_errors, unseen_pose_errors, work_volume_base
from .views import DEFAULT_CAPTURE_JOINTS_DEG, ResolvedCell, check_camera_view, check_default_view, resolve_cell

__all__ = ["TwinConfig", "TwinResult", "SimulatedCell", "run_twin", "simulate_cell", "sensor_model", "work_volume_base", "mapping_errors", "DEFAULT_CAPTURE_JOINTS_DEG",
           "DEFAULT_REPEATABILITY_SIGMA_MM", "DEFAULT_TOUCH_SIGMA_MM"]

#: Most captures (and unseen poses) one run takes.
MAX_CAPTURES = 64
#: Unseen poses at which a run measures the estimate by default.
DEFAULT_UNSEEN_POSES = 5


@dataclass(frozen=True)
class TwinConfig:
    """Everything that defines one twin run. Lengths in the unit their name states.

    Plain data: nothing changes it. ``capture_joints_deg`` and ``placement`` left at None mean the robot's defaults
    (``sim.twin.views.robot_defaults``). With ``camera_view`` = (distance_m, elevation_deg), the capture joints come
    from ``capture_joints_for_view`` and, without a placement, the target is placed for the view
    (``placement_for_view``). :func:`sim.twin.views.resolve_cell` resolves them, once per run, so that
    ``dataclasses.replace(config, robot=...)`` or ``camera_view=...`` gives that robot's or that view's cell.

    Attributes
    ----------
    camera : str
        The camera profile (``sim.PROFILES``): ``"zivid-one-plus-m"`` or ``"kinect360"``.
    seed : int
        Seeds the run's random streams (``SeedSequence(seed)``) and the calibrator's RANSAC (``default_rng(seed)``).
    noise : bool
        False: a noise-free run (no sensor noise, no robot errors, a single frame).
    correlated_errors : bool
        False: the sensor's random per-pixel errors only.
    robot_errors : RobotErrorModel
        The robot-side error sources, SI units.
    capture_joints_deg : tuple of 6 float or None, degrees, URDF joint angles
        The capture pose; None: the robot's default (or solved for ``camera_view``).
    placement : TargetPlacement or None
        Where the target stands (world frame: the robot's URDF root link, metres, degrees); None: the robot's
        default, or placed for ``camera_view``.
    robot : str
        One of ``robots.available_robots()``: the LR Mate or a zoo arm.
    camera_view : (float, float) or None
        ``(distance_m, elevation_deg)`` of the camera's optical centre from the target's centre, metres and degrees.
    target_path : str or None
        A target JSON (default: the three-cube target).
    fusion : bool or None
        Scan and fuse; None: as the camera profile says (Kinect: KinectFusion scan).
    scan : ScanOptions
        The scan's loop and fusion settings.
    noise_scale : float, dimensionless
        Multiplies every sensor error sigma (random and correlated).
    vertex_ids : tuple of int or None
        The vertices (1-based) handed to the calibrator; None: all, in touch order.
    detection_voxel_mm : float or None, millimetres
        The calibrator's detection voxel; None: its default (the target's bounding-box diagonal / 160, at least 0.5 mm).
    captures : int
        Captures of the unmoved target: the first at the capture pose, the others at poses around it with J1-J3 varied
        (:func:`sim.twin.poses.capture_pose_set`); the calibrator fits one ``mount_from_camera`` to all of them.
    unseen_poses : int
        Poses the fit never saw (:func:`sim.twin.poses.unseen_pose_set`), at which the estimate's mapping error over the
        work volume is measured as well (0: none).
    estimator : str
        The calibrator's vertex estimator, ``"intersect"`` or ``"model"`` (``calib.locate_vertices``).
    stacked_fit : str
        Several captures' fit, ``"auto"`` (the default), ``"kabsch"`` or ``"gls"`` (``calib.SolveOptions.stacked_fit``).
    table_candidates : int
        The planes, largest first, that the calibrator may take for the table (``calib.PlaneDetectionOptions.table_candidates``).
    robot_accuracy_mm : float or None, millimetres per axis
        The arm's absolute accuracy the calibrator is told (``calib.SolveOptions.robot_accuracy_sigma_m``); None: what
        the robot's description states for the arm's kinematics (``robots.stated_absolute_accuracy_m`` with
        ``robot_errors.kinematics``), as a user of that arm would state it, and 0 in a noise-free run.
    scale_error_ppm : float, parts per million
        The camera's scale drift (temperature, age), which its datasheet's trueness bounds: every capture's cloud is
        scaled by ``1 + scale_error_ppm * 1e-6`` about the camera's origin, as the calibrator receives it.
    bump : Bump or None
        After the calibration the camera moves on its mount by this much (``sim.twin.bump``), and the twin takes one more
        capture at the first capture's pose, which ``calib.check_drift`` judges (``TwinResult.check``); None: no check.

    Raises
    ------
    ValueError
        A bad ``camera_view``, ``camera_view`` together with ``capture_joints_deg``, capture joints that are not 6
        angles, or an unknown robot.
    """

    def __post_init__(self) -> None:
        if self.camera_view is not None:
            check_camera_view(self.camera_view)
            if self.capture_joints_deg is not None:
                raise InputError("give camera_view or capture_joints_deg, not both: the view determines the capture joints")
        elif self.capture_joints_deg is not None and len(self.capture_joints_deg) != 6:
            raise InputError(f"capture_joints_deg must hold 6 URDF joint angles in degrees; got {self.capture_joints_deg!r}")
        if self.robot not in available_robots():
            raise InputError(f"unknown robot {self.robot!r}; available robots: {', '.join(available_robots())}")
        if not (isinstance(self.captures, int) and 1 <= self.captures <= MAX_CAPTURES):
            raise InputError(f"captures must be a whole number of captures 1..{MAX_CAPTURES}, got {self.captures!r}")
        if self.estimator not in calib.ESTIMATORS:
            raise InputError(f"unknown estimator {self.estimator!r}; expected one of {', '.join(calib.ESTIMATORS)}")
        if isinstance(self.table_candidates, bool) or not isinstance(self.table_candidates, int) or self.table_candidates < 1:
            raise InputError(f"table_candidates must be a whole number of at least 1, got {self.table_candidates!r}")
        if self.stacked_fit not in calib.STACKED_FITS:
            raise InputError(f"unknown stacked fit {self.stacked_fit!r}; expected one of {', '.join(calib.STACKED_FITS)}")
        if not np.isfinite(self.scale_error_ppm) or abs(self.scale_error_ppm) >= 1e5:
            raise InputError(f"scale_error_ppm must be a finite number of parts per million below 100000 in size, got {self.scale_error_ppm!r}")
        if self.robot_accuracy_mm is not None and not (np.isfinite(self.robot_accuracy_mm) and self.robot_accuracy_mm >= 0):
            raise InputError(f"robot_accuracy_mm must be a number >= 0 (mm per axis), got {self.robot_accuracy_mm!r}")
        if not (isinstance(self.unseen_poses, int) and 0 <= self.unseen_poses <= MAX_CAPTURES):
            raise InputError(f"unseen_poses must be a whole number 0..{MAX_CAPTURES}, got {self.unseen_poses!r}")
        if self.bump is not None and not isinstance(self.bump, Bump):
            raise InputError(f"bump must be a sim.twin.bump.Bump or None, got {self.bump!r}")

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
    captures: int = 1  # captures of the unmoved target from different J1-J3 poses (sim.twin.poses), fitted as one mount_from_camera
    unseen_poses: int = DEFAULT_UNSEEN_POSES  # poses the fit never saw, where the mapping error is measured too
    estimator: str = calib.DEFAULT_ESTIMATOR  # the calibrator's vertex estimator (calib.ESTIMATORS): the model fit, or the paper's plane intersection
    stacked_fit: str = calib.DEFAULT_STACKED_FIT  # several captures' fit (calib.STACKED_FITS): auto (GLS for a fused camera, else Kabsch), Kabsch, or GLS
    table_candidates: int = 1  # planes the calibrator may take for the table, largest first (calib.PlaneDetectionOptions.table_candidates)
    robot_accuracy_mm: float | None = None  # the arm's accuracy told to the calibrator; None: its description's, for its kinematics
    scale_error_ppm: float = 0.0  # the camera's scale drift: every cloud scaled by 1 + this about the camera's origin
    bump: Bump | None = None  # the camera's move on its mount after the calibration, which one more capture checks


@dataclass(frozen=True, eq=False)
class TwinResult:
    """What one twin run gave: the calibration, the truth it is compared with, and the errors.

    Attributes
    ----------
    config : TwinConfig
    calibration : calib.Calibration
        The calibrator's answer, from the files a cell would hand over.
    base_from_camera_true : (4, 4) float array, metres
        The true camera optical frame (x right, y down, z forward) in ``base``.
    vertices_camera_true : (15, 3) float array, metres, camera optical frame
        The target's true vertices, in touch order.
    capture_joints_rad : (6,) float array, radians, URDF joint angles
    touch : TouchResult
        The touching program and the touched points (``touched_base`` (15, 3), metres, as the controller reports them).
    capture : Capture
        The cloud (``cloud_camera`` (N, 3), metres, camera optical frame) and how it was made.
    errors : dict
        Against the truth, mm and degrees (``sim.twin.metrics.calibration_errors``).
    timings_s : dict
        Wall time of each step, seconds.
    cell : ResolvedCell
        The config's resolved cell (robot, target, placement, capture joints, camera).
    mounted : calib.MountCalibration or None
        With several captures: the stacked fit (``calibration`` is then its reference capture's own calibration, and
        ``base_from_camera_true`` that capture's truth).
    base_from_camera_estimate : (4, 4) float array, metres
        The estimate the errors are of: the calibration's (one capture) or the stacked fit's at the reference capture.
    mount_from_camera_estimate, mount_from_camera_true : (4, 4) float arrays, metres
        Camera optical frame -> the mount link, estimated (through the nominal kinematics) and true (the physical arm's).
    mount_link : str
        The link the camera hangs on.
    simulated : SimulatedCell
        The touches, every capture and the truth at every pose.
    unseen : dict
        The mapping error at the poses the fit never saw (:func:`sim.twin.metrics.unseen_pose_errors`).
    joint_convention : str
        How the cell's files give the joints (its controller's convention), in degrees.
    check : TwinCheck or None
        With ``config.bump``: the check capture after the bump, ``calib.check_drift``'s answer and the true move.
    """

    config: TwinConfig
    calibration: calib.Calibration
    base_from_camera_true: np.ndarray
    vertices_camera_true: np.ndarray
    capture_joints_rad: np.ndarray
    touch: TouchResult
    capture: Capture
    errors: dict
    timings_s: dict = field(default_factory=dict)
    cell: ResolvedCell | None = None
    mounted: calib.MountCalibration | None = None
    base_from_camera_estimate: np.ndarray | None = None
    mount_from_camera_estimate: np.ndarray | None = None
    mount_from_camera_true: np.ndarray | None = None
    mount_link: str = ""
    simulated: SimulatedCell | None = None
    unseen: dict = field(default_factory=dict)
    joint_convention: str = "urdf"
    check: "TwinCheck | None" = None


@dataclass(frozen=True, eq=False)
class TwinCheck:
    """The check after a bump (``TwinConfig.bump``): one capture with the moved camera, and what the check made of it.

    Attributes
    ----------
    bump : Bump
    joints_rad : (6,) float array, radians, URDF joint angles of the check capture (the first capture's pose)
    joints_given : (6,) float array, degrees, those joints as the cell's controller gives them (``TwinResult.joint_convention``)
    capture : Capture
        The check capture (``cloud_camera``: what ``cubecal check --cloud`` reads).
    drift : calib.DriftCheck or None
        ``calib.check_drift``'s answer; None when the calibrator refused the check capture (``refusal`` says why).
    refusal : str
        The calibrator's refusal of the check capture, else "".
    true_move : (4, 4) float array, metres
        The bump as a move of the calibration-time camera frame (``Bump.camera_move`` of the true mount).
    true_working_point_shift_mount_m : (3,) float array, metres, mount link frame
        Where the true move carries the point at the check's working distance on the optical axis (NaN when refused).
    """

    bump: Bump
    joints_rad: np.ndarray
    joints_given: np.ndarray
    capture: Capture
    drift: object | None
    refusal: str
    true_move: np.ndarray
    true_working_point_shift_mount_m: np.ndarray


def sensor_model(profile: CameraProfile, *, noise: bool = True, correlated_errors: bool = True, noise_scale: float = 1.0) -> StructuredLightModel:
    """The profile's sensor model with the error sources the run asks for, its sigmas times ``noise_scale``.

    Parameters
    ----------
    profile : CameraProfile
    noise : bool
        False: geometry only (shadows, ranges, the grazing limit).
    correlated_errors : bool
        False: the random per-pixel errors only.
    noise_scale : float
        Multiplies every error sigma.

    Returns
    -------
    StructuredLightModel
        ``profile.sensor`` without noise (``noise=False``; ``noise_scale`` then has no effect), or scaled by
        ``noise_scale`` and, with ``correlated_errors=False``, without the errors correlated across a capture.

    Raises
    ------
    ValueError
        A negative, NaN or infinite ``noise_scale``.
    """
    if not noise:
        return profile.sensor.without_noise()
    sensor = profile.sensor if noise_scale == 1.0 else profile.sensor.scaled(noise_scale)
    return sensor if correlated_errors else sensor.random_only()


@dataclass(frozen=True, eq=False)
class SimulatedCell:
    """What the twin's cell produced before any calibration: the touches, the captures and the truth.

    Attributes
    ----------
    touch : TouchResult
        ``touch.touched_base`` (V, 3), metres, robot ``base`` frame, as the controller reports the touches.
    capture : Capture
        The first capture: ``capture.cloud_camera`` (N, 3), metres, camera optical frame (x right, y down, z forward).
    capture_joints_rad : (6,) float array, radians, URDF joint angles of the first capture's pose
    base_from_camera_true : (4, 4) float array, metres: the true camera optical frame in ``base`` at the first capture
    vertices_camera_true : (V, 3) float array, metres, camera optical frame: the target's true vertices, in touch order
    timings_s : dict
        ``touch_s`` and ``capture_s``, seconds.
    captures : tuple of K Capture
        Every capture, the first one first.
    captures_joints_rad : (K, 6) float array, radians, URDF joint angles
    captures_base_from_camera_true : (K, 4, 4) float array, metres
    unseen_joints_rad : (M, 6) float array, radians, URDF joint angles
        Poses no capture was taken at, for verification.
    unseen_base_from_camera_true : (M, 4, 4) float array, metres
        The true camera pose there.
    mount_from_camera_true : (4, 4) float array, metres
        The camera optical frame in its mount link (the arm's physical one), constant.
    mount_link : str
        The link the camera hangs on (``link_3``, ``forearm_link``).
    physical : Robot or None
        The arm the camera rides (its kinematic errors drawn, or the nominal robot when it has none).
    """

    touch: TouchResult
    capture: Capture
    capture_joints_rad: np.ndarray
    base_from_camera_true: np.ndarray
    vertices_camera_true: np.ndarray
    timings_s: dict
    captures: tuple = ()
    captures_joints_rad: np.ndarray | None = None
    captures_base_from_camera_true: np.ndarray | None = None
    unseen_joints_rad: np.ndarray | None = None
    unseen_base_from_camera_true: np.ndarray | None = None
    mount_from_camera_true: np.ndarray | None = None
    mount_link: str = ""
    physical: object | None = None


#: Pose sets, by (robot, placement, target, camera, default joints, K, M): deterministic, and a few ray casts to find.
_POSE_SETS: dict = {}


def pose_sets(cell: ResolvedCell, scene: Scene, *, captures: int, unseen: int) -> tuple[np.ndarray, np.ndarray]:
    """``(capture poses (K, 6), unseen poses (M, 6))``, radians, URDF joint angles, of a cell (cached per cell).

    The unseen poses are chosen first, from the default pose alone, and the capture poses then avoid them: so the
    unseen poses are the same for every K, and the K-capture set is the first K of a larger one (the selection is
    greedy), and levels of K compare on the same poses.
    """
    from .poses import capture_pose_set, unseen_pose_set

    q0 = np.asarray(cell.capture_joints_rad, float)
    key = (cell.robot.name, repr(cell.placement), cell.target.source, cell.camera.name, tuple(q0.tolist()), captures, unseen)
    if key not in _POSE_SETS:
        unseen_q = unseen_pose_set(scene, q0, unseen, camera=cell.camera, capture_poses_rad=q0[None]) if unseen else np.zeros((0, len(q0)))
        capture_q = capture_pose_set(scene, q0, captures, camera=cell.camera, exclude_rad=unseen_q if unseen else None) if captures > 1 else q0[None]
        _POSE_SETS[key] = (capture_q, unseen_q)
    capture_q, unseen_q = _POSE_SETS[key]
    return capture_q.copy(), unseen_q.copy()


def _capture_stream(sensor_ss: np.random.SeedSequence, k: int) -> np.random.SeedSequence:
    """Capture k's sensor stream: the run's own for the first (as with one capture), derived children for the others."""
    if k == 0:
        return sensor_ss
    return np.random.SeedSequence(sensor_ss.entropy, spawn_key=(*sensor_ss.spawn_key, 2000 + k), pool_size=sensor_ss.pool_size)


#: Bump when the capture's code changes what it produces, so that a capture cache made before is not read.
CAPTURE_CACHE_VERSION = 2


#: TwinConfig fields a capture does not depend on: the counts of captures and unseen poses (capture k's joints, in the key,
#: are the same for every larger count) and the calibrator's settings, which act after the capture.
NOT_IN_CAPTURE_KEY = ("captures", "unseen_poses", "estimator", "stacked_fit", "table_candidates", "vertex_ids", "detection_voxel_mm",
                      "robot_accuracy_mm", "scale_error_ppm", "bump")  # the last three act after the capture (the calibrator's options, the cloud's scale, the check's bump)


def capture_cache_key(config: TwinConfig, k: int, q_rad: np.ndarray) -> str:
    """The capture cache's key of capture ``k`` of ``config``'s run at joints ``q_rad`` (radians): a hash of every config
    field but ``NOT_IN_CAPTURE_KEY``, the index, the joints and ``CAPTURE_CACHE_VERSION``."""
    import hashlib
    import json

    fields = {name: v for name, v in asdict(config).items() if name not in NOT_IN_CAPTURE_KEY}
    return hashlib.sha256(json.dumps({"config": fields, "k": k, "q": [float(v) for v in q_rad], "version": CAPTURE_CACHE_VERSION},
                                     sort_keys=True, default=str).encode()).hexdigest()[:32]


#: Captures of this process's last runs with a capture cache, in memory (``_cached_capture``), newest last: enough for the
#: K captures that several runs of one cell share (the peers study's three cubecal runs and its cubes; K = 4 there), few
#: enough that the Zivid's (some 150 MB each) stay within a worker's memory.
_RECENT_CAPTURES: "OrderedDict[tuple[str, str], Capture]" = OrderedDict()
RECENT_CAPTURES_KEPT = 4


def _freeze_capture(cap: Capture) -> Capture:
    """``cap`` with its arrays marked read-only: a capture handed to several runs cannot be changed by one of them."""
    for value in (*vars(cap).values(), *(vars(cap.frame).values() if cap.frame is not None else ())):
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return cap


def _cached_capture(cache: Path | None, config: TwinConfig, k: int, q_rad: np.ndarray, make) -> Capture:
    """Capture k of ``config``'s run from ``cache`` (a folder), or made by ``make()`` and stored there.

    The key holds everything a capture depends on (:func:`capture_cache_key`): the config without its capture and unseen-pose
    counts and its calibrator's settings (the first K captures of a run are the same for every larger K: the same poses and
    per-capture streams), the capture's index and joints, and ``CAPTURE_CACHE_VERSION``. Fused scans are kept on disk (a scan
    takes tens of seconds), without the fusion's working objects; a single shot (about a second to make again, less than
    its 85 MB (Zivid) take to store and read) is not. Either is also kept in this process's memory for the next runs with
    the same cache (the last ``RECENT_CAPTURES_KEPT``, read-only), as they are handed out.
    """
    if cache is None:
        return make()
    key = capture_cache_key(config, k, q_rad)
    memory_key = (str(cache), key)
    if memory_key in _RECENT_CAPTURES:
        _RECENT_CAPTURES.move_to_end(memory_key)
        return _RECENT_CAPTURES[memory_key]
    cap = _fused_capture(Path(cache), key, config, make)
    _RECENT_CAPTURES[memory_key] = _freeze_capture(cap)
    while len(_RECENT_CAPTURES) > RECENT_CAPTURES_KEPT:
        _RECENT_CAPTURES.popitem(last=False)
    return cap


#: Vertices located in this process's last captures of a cache (``_located_vertices``), newest last.
_RECENT_LOCATED: "OrderedDict[tuple, calib.LocatedVertices]" = OrderedDict()


def _located_vertices(cache: Path | None, config: TwinConfig, k: int, q_rad: np.ndarray, cloud: np.ndarray, target, detection) -> calib.LocatedVertices:
    """``calib.locate_vertices`` on capture k's cloud, as every twin run calls it (``default_rng(config.seed)``, ``detection``,
    ``config.estimator``); with a capture cache, done once per capture and settings in this process and handed out as copies.

    Runs of one cell that differ only in what acts after the vertices (the several-capture fit, the count of captures:
    the peers study's three cubecal runs, a Kabsch and a GLS demo) locate the same clouds with the same generator: the
    capture's cache key, the cloud's bytes and the locating settings name the result. A refusal is not kept (it is
    raised again, made anew).
    """
    def locate() -> calib.LocatedVertices:
        return calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(config.seed), detection=detection, estimator=config.estimator)

    if cache is None:
        return locate()
    import copy
    import hashlib

    # The cloud's bytes too: a run that writes its files reads the cloud back from them, as a cell's files would be read.
    content = hashlib.sha1(np.ascontiguousarray(cloud, float)).hexdigest()
    key = (str(cache), capture_cache_key(config, k, q_rad), content, config.seed, repr(detection), config.estimator)
    if key not in _RECENT_LOCATED:
        _RECENT_LOCATED[key] = locate()
        while len(_RECENT_LOCATED) > RECENT_CAPTURES_KEPT:
            _RECENT_LOCATED.popitem(last=False)
    _RECENT_LOCATED.move_to_end(key)
    return copy.deepcopy(_RECENT_LOCATED[key])  # a copy each time: no run can change what the next is handed


def _fused_capture(cache: Path, key: str, config: TwinConfig, make) -> Capture:
    """A fused scan from the disk cache, or made and stored there; a single shot made (it is not kept on disk)."""
    if not (config.fusion if config.fusion is not None else get_profile(config.camera).fusion) or not config.noise:
        return make()
    import pickle

    path = Path(cache) / f"capture-{key}.pkl"
    if path.is_file():
        with open(path, "rb") as f:
            return pickle.load(f)
    cap = make()
    kept = replace(cap, fusion=None, frame=None, oracle_cloud_camera=None)
    Path(cache).mkdir(parents=True, exist_ok=True)
    with calib.recording_into(cache, command="cubecal capture cache"):  # the cache's own manifest (from worker processes too, under a lock)
        calib.atomic_write(path, lambda tmp: tmp.write_bytes(pickle.dumps(kept, protocol=5)))
    return kept


def _touch_and_capture(config: TwinConfig, cell: ResolvedCell, scene: Scene, touch_ss: np.random.SeedSequence, sensor_ss: np.random.SeedSequence,
                       *, step, progress, capture_cache: Path | None = None, tracking: str = "icp") -> SimulatedCell:
    """Touch the vertices and capture the target in ``scene``, and keep the truth (steps 1 and 2 of the method)."""
    t0 = time.perf_counter()
    target, profile, robot = cell.target, cell.camera, cell.robot
    step("touching the 15 vertices")
    errors_model = config.robot_errors if config.noise else config.robot_errors.off()
    program, arm, touches = teach_program(scene, errors_model, robot_streams(touch_ss))
    touch = replace(program, touched_base=touches.reported_base, true_touch_base=touches.physical_base, joints_rad=touches.joints_rad)
    timings = {"touch_s": time.perf_counter() - t0}

    t1 = time.perf_counter()
    capture_q, unseen_q = pose_sets(cell, scene, captures=config.captures, unseen=config.unseen_poses)
    # The camera rides the physical arm: with absolute-accuracy errors, where its kinematics put it, not the nominal model.
    physical = arm.physical if errors_model.absolute_accuracy else robot
    camera_at = (lambda q: physical.fk(q, "camera_optical", reference=robot.root_frame)) if errors_model.absolute_accuracy else None
    model = sensor_model(profile, noise=config.noise, correlated_errors=config.correlated_errors, noise_scale=config.noise_scale)
    # Fusion drift is an error source too: a noise-free run captures a single (perfect) frame.
    fusion = config.fusion if config.noise else False
    caps = []
    for k, q in enumerate(capture_q):
        step(f"capturing with {profile.name}" + (f" ({k + 1} of {len(capture_q)})" if len(capture_q) > 1 else ""))
        caps.append(_cached_capture(capture_cache, config, k, q, lambda: capture(
            scene, profile, q, rng=np.random.default_rng(_capture_stream(sensor_ss, k)), model=model, fusion=fusion, scan=config.scan,
            progress=ScanProgress(step) if progress else None, world_from_camera_at=camera_at, tracking=tracking)))
    scene.set_joints(capture_q[0])
    timings["capture_s"] = time.perf_counter() - t1

    # Ground truth, kept here in the twin.
    base_from_world = invert_transform(scene.world_from_base)
    base_from_camera_true = np.array([base_from_world @ c.world_from_camera for c in caps])
    camera_from_target = invert_transform(caps[0].world_from_camera) @ scene.world_from_target
    vertices_camera_true = apply_transform(camera_from_target, target.vertices_target)
    unseen_true = np.array([base_from_world @ physical.fk(q, "camera_optical", reference=robot.root_frame) for q in unseen_q]).reshape(-1, 4, 4)
    mount_link = robot.camera_link
    mount_from_camera_true = invert_transform(physical.fk(capture_q[0], mount_link, reference=robot.root_frame)) @ physical.fk(capture_q[0], "camera_optical", reference=robot.root_frame)
    return SimulatedCell(touch, caps[0], capture_q[0], base_from_camera_true[0], vertices_camera_true, timings, tuple(caps), capture_q, base_from_camera_true,
                         unseen_q, unseen_true, mount_from_camera_true, mount_link, physical)


def simulate_cell(config: TwinConfig, *, progress=None, capture_cache: str | Path | None = None, tracking: str = "icp") -> tuple[ResolvedCell, SimulatedCell]:
    """Steps 1 and 2 of the twin run alone: the touches and the capture of ``config``'s cell, with the truth.

    The same seed gives the same touches and cloud as :func:`run_twin` (the same random streams). Returns the
    resolved cell and what it produced.

    Parameters
    ----------
    config : TwinConfig
        The run's configuration.
    progress : callable(str), optional
        Called with a line per step (and drives a scan's per-frame progress).
    capture_cache : str or Path, optional
        A folder of fused scans shared with :func:`run_twin` runs of the same cell (its ``capture_cache``): a scan made
        there is read back, not made again (the first K captures of a run are the same for every larger K).
    tracking : {"icp", "both"}
        ``"both"`` (error studies, a fused scan, no ``capture_cache``): each capture also holds its frames fused at their
        true poses (``Capture.oracle_cloud_camera``), so that the tracking's drift can be measured; the cloud is the same.

    Returns
    -------
    cell : ResolvedCell
        The config's robot, target, placement, capture joints (radians) and camera.
    simulated : SimulatedCell
        ``touch.touched_base`` (V, 3), metres, robot ``base`` frame; ``capture.cloud_camera`` (N, 3), metres,
        camera optical frame (x right, y down, z forward); and the truth (``base_from_camera_true`` (4, 4), metres).

    Raises
    ------
    ValueError
        An unknown robot or camera, a view the arm cannot reach, or a default pose outside the camera's range.
    sim.sensors.fusion.FusionError
        A scan's frames cannot be fused.
    """
    if tracking not in ("icp", "both") or (tracking == "both" and capture_cache is not None):
        raise InputError(f"tracking must be 'icp', or 'both' without a capture cache (which keeps no fusion at true poses); got {tracking!r}")
    touch_ss, sensor_ss = np.random.SeedSequence(config.seed).spawn(2)
    cell = resolve_cell(config)
    scene = Scene(cell.robot, cell.target, cell.placement)
    try:
        check_default_view(cell, scene)
        return cell, _touch_and_capture(config, cell, scene, touch_ss, sensor_ss, step=progress or (lambda msg: None), progress=progress,
                                        capture_cache=Path(capture_cache) if capture_cache is not None else None, tracking=tracking)
    finally:
        scene.close()


def run_twin(config: TwinConfig, *, out_dir: str | Path | None = None, record: bool = False, progress=None, capture_cache: str | Path | None = None,
             recording_points: int | None = None, on_simulated=None) -> TwinResult:
    """Run the whole twin once.

    With ``out_dir``, writes ``points.txt``, ``cloud.ply``, ``base_from_camera.txt``,
    ``report.json`` (and ``recording.rrd`` and ``summary.png`` if ``record``) there. They are written
    into a hidden staging folder first and moved in only when the whole run has
    succeeded, so a failed run leaves no partial output.

    Random streams: the robot's errors (one stream per source) and the sensor
    noise come from independent children of ``SeedSequence(seed)``; the calibrator's RANSAC uses
    ``default_rng(seed)``, exactly as ``cubecal calibrate --seed`` does, so the
    files written reproduce the demo's matrix.

    Parameters
    ----------
    config : TwinConfig
        The run's configuration.
    out_dir : str or Path, optional
        Where to write the files (created if missing); None writes nothing and calibrates the arrays directly.
    record : bool
        Also write a Rerun recording (``recording.rrd``, laid out to teach the method: ``sim.twin.recording``) and the
        run's summary picture (``summary.png``: ``sim.twin.summary``), with ``out_dir``.
    progress : callable(str), optional
        Called with a line per step.
    capture_cache : str or Path, optional
        A folder where captures are kept and found again (a sweep of the number of captures takes capture k of a
        seed once for every level; see ``_cached_capture``). A cached capture has no fusion object or first frame.
    recording_points : int, optional
        At most this many cloud points in the recording (default ``sim.twin.recording.MAX_LOGGED_POINTS``).
    on_simulated : callable(SimulatedCell), optional
        Called with the touches, the captures and the truth as soon as they are made, before the calibrator runs: a study
        records what its scans were (``capture.stats``) even where the calibrator then refuses.

    Returns
    -------
    TwinResult
        ``calibration.base_from_camera`` (4, 4), metres, camera optical frame (x right, y down, z forward) ->
        robot ``base``; ``base_from_camera_true`` beside it; ``errors`` against the truth in mm and degrees.

    Raises
    ------
    ValueError
        An unknown robot or camera, a view the arm cannot reach, or a default pose outside the camera's range.
    calib.InputError, calib.PlaneDetectionError, calib.DegenerateGeometryError, calib.CalibrationError
        The calibrator refuses the touches or the cloud; nothing is written then.
    sim.sensors.fusion.FusionError
        A scan's frames cannot be fused.
    """
    timings: dict[str, float] = {}
    staging: Path | None = None
    created: Path | None = None  # the output folder, if this run made it (removed again if the run fails)
    done = False
    t0 = time.perf_counter()
    step = progress or (lambda msg: None)
    touch_ss, sensor_ss = np.random.SeedSequence(config.seed).spawn(2)
    cell = resolve_cell(config)
    target = cell.target
    profile = cell.camera
    scene = Scene(cell.robot, target, cell.placement)
    try:
        check_default_view(cell, scene)
        sim_cell = _touch_and_capture(config, cell, scene, touch_ss, sensor_ss, step=step, progress=progress,
                                      capture_cache=None if capture_cache is None else Path(capture_cache))
        if on_simulated is not None:
            on_simulated(sim_cell)
        touch, cap, q_capture = sim_cell.touch, sim_cell.capture, sim_cell.capture_joints_rad
        vertices_camera_true = sim_cell.vertices_camera_true
        timings.update(sim_cell.timings_s)
        n_captures = len(sim_cell.captures)
        # The calibrator's view of the arm: the robot's nominal URDF, read by calib's own kinematics.
        arm = calib.UrdfArm.from_urdf(cell.robot.urdf_path)
        mount_link = arm.default_mount_link("camera_optical")
        convention = controller_joint_convention(cell.robot.name)
        joints_given = calib.joints_in_convention(sim_cell.captures_joints_rad, convention=convention, unit="deg")

        # What a real cell hands to the calibrator: the points file and the clouds (with their joints, for several).
        out = Path(out_dir) if out_dir is not None else None
        clouds = [_as_delivered(config, c.cloud_camera) for c in sim_cell.captures]
        if out is not None:
            created = out if not out.exists() else None
            out.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=".cubecal-partial-", dir=out))
            points_path = staging / "points.txt"
            cloud_names = ["cloud.ply"] + [f"cloud_{k + 1}.ply" for k in range(1, n_captures)]
            calib.write_points(points_path, touch.touched_base, comment=f"cubecal twin, camera {profile.name}, seed {config.seed}")
            for name, c in zip(cloud_names, clouds):
                calib.write_cloud(staging / name, c)
            calib.write_captures_csv(staging / "captures.csv", cloud_names, joints_given, convention=convention, unit="deg",
                                     comment=f"cubecal twin, robot {cell.robot.name}, camera {profile.name}, seed {config.seed}")
            touched, clouds = calib.read_points(points_path), [calib.read_cloud(staging / name) for name in cloud_names]
            joints_given = calib.read_captures_csv(staging / "captures.csv").joints  # as a cell's file gives them
        else:
            touched = touch.touched_base
        q_given = calib.urdf_joints_rad(joints_given, convention=convention, unit="deg")
        base_from_mount = arm.fk(q_given, mount_link)

        step("calibrating")
        t2 = time.perf_counter()
        # What a user types: the camera's datasheet (--camera-model). It never follows the twin's noise, correlated_errors or
        # noise_scale settings; a camera worse than its datasheet must show in the data.
        ids = None if config.vertex_ids is None else tuple(int(i) for i in config.vertex_ids)
        if ids is not None:
            touched = touched[np.array(ids) - 1]
        detection = calib.PlaneDetectionOptions(voxel_m=None if config.detection_voxel_mm is None else config.detection_voxel_mm * 1e-3,
                                                table_candidates=config.table_candidates)
        accuracy_m, accuracy_source = stated_arm_accuracy(config)
        options = calib.SolveOptions(camera_model=profile.datasheet, vertex_ids=ids, estimator=config.estimator, stacked_fit=config.stacked_fit,
                                     robot_accuracy_sigma_m=accuracy_m, robot_accuracy_source=accuracy_source)
        mounted = None
        cache = None if capture_cache is None else Path(capture_cache)
        if n_captures == 1:
            # The vertices located once per capture of a cache (_located_vertices), handed to the calibrator with the cloud.
            cal = calib.calibrate(touched, clouds[0], target=target, rng=np.random.default_rng(config.seed), detection=detection, options=options,
                                  located=_located_vertices(cache, config, 0, sim_cell.captures_joints_rad[0], clouds[0], target, detection))
            base_from_camera_estimate = cal.base_from_camera
            mount_from_camera_estimate = calib.mount_from_single(cal.base_from_camera, base_from_mount[0])
            reference = 0
        else:
            located: list = []
            for k, cloud in enumerate(clouds):
                try:
                    located.append(_located_vertices(cache, config, k, sim_cell.captures_joints_rad[k], cloud, target, detection))
                except calib.CalibrationError as exc:  # that capture is excluded, with this reason, as cubecal calibrate --captures does
                    located.append(exc)
            mounted = calib.calibrate_mounted(touched, located, base_from_mount, target=target, options=options,
                                              names=[f"capture {k + 1}" for k in range(n_captures)])
            reference = mounted.reference
            cal = mounted.captures[reference].calibration
            base_from_camera_estimate, mount_from_camera_estimate = mounted.base_from_camera, mounted.mount_from_camera
        timings["calibrate_s"] = time.perf_counter() - t2
        check = None
        if config.bump is not None:
            step("bumping the camera on its mount and capturing again")
            t3 = time.perf_counter()
            check = _bumped_check(config, cell, scene, sim_cell, sensor_ss, arm=arm, mount_link=mount_link, convention=convention, touched=touched,
                                  ids=ids, detection=detection, options=options, mount_from_camera=mount_from_camera_estimate,
                                  uncertainty=cal.uncertainty if mounted is None else mounted.uncertainty, base_from_camera=base_from_camera_estimate)
            timings["check_s"] = time.perf_counter() - t3

        # Only now: compare with the truth.
        base_from_camera_true = sim_cell.captures_base_from_camera_true[reference]
        work = work_volume_base(scene)
        errors = calibration_errors(cal, base_from_camera_true, vertices_camera_true if reference == 0 else None, work, base_from_camera=base_from_camera_estimate,
                                    stacked_residuals_m=None if mounted is None else mounted.residuals_m)
        unseen = unseen_pose_errors(arm, mount_from_camera_estimate, mount_link, sim_cell.unseen_joints_rad, sim_cell.unseen_base_from_camera_true, work)
        errors.update(unseen_pose_mapping_error_rms_mm=unseen["rms_mm"], unseen_pose_mapping_error_max_mm=unseen["max_mm"])
        timings["total_s"] = time.perf_counter() - t0
        result = TwinResult(config, cal, base_from_camera_true, vertices_camera_true, q_capture, touch, cap, errors, timings, cell,
                            mounted=mounted, base_from_camera_estimate=base_from_camera_estimate, mount_from_camera_estimate=mount_from_camera_estimate,
                            mount_from_camera_true=sim_cell.mount_from_camera_true, mount_link=mount_link, simulated=sim_cell, unseen=unseen,
                            joint_convention=convention, check=check)
        if out is not None:
            valid_at = (f"the joints of capture {reference + 1} of captures.csv ({', '.join(f'{v:g}' for v in joints_given[reference])} ({convention}, deg)) "
                        f"of {cell.robot.name} only")
            calib.write_matrix(staging / "base_from_camera.txt", base_from_camera_estimate, program="sim.run_twin", entries=[("valid at", valid_at)],
                               comment=f"cubecal twin estimate, camera {profile.name}, seed {config.seed}"
                               + ("" if n_captures == 1 else f", at the joints of capture {reference + 1} of captures.csv"))
            calib.write_mount_matrix(staging / "mount_from_camera.txt", mount_from_camera_estimate, mount_link=mount_link, robot=cell.robot.name, program="sim.run_twin",
                                     comment=f"cubecal twin estimate from {n_captures} capture{'s' if n_captures > 1 else ''}, camera {profile.name}, seed {config.seed}")
            if check is not None:  # what cubecal check reads: the check capture's cloud and its joints, as the controller shows them
                calib.write_cloud(staging / "check_cloud.ply", _as_delivered(config, check.capture.cloud_camera))
                calib.write_text(staging / "check_joints.txt", f"# the check capture's pose after the bump, as the {cell.robot.name}'s controller shows it: J1-J6, degrees\n"
                                 f"# joints: {convention}, deg\n" + " ".join(f"{v:.9f}" for v in check.joints_given) + "\n")
            calib.write_json(staging / "report.json", twin_report(result))
            if record:
                step("writing the Rerun recording and the summary picture")
                from .recording import record_twin
                from .summary import plot_run_summary

                record_twin(staging / "recording.rrd", scene=scene, result=result, **({} if recording_points is None else {"max_points": recording_points}))
                plot_run_summary(staging / "summary.png", scene=scene, result=result)
            for f in sorted(staging.iterdir()):
                calib.replace_output(f, out / f.name)  # recorded in out's manifest when cubecal demo writes it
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


def stated_arm_accuracy(config: TwinConfig) -> tuple[float, str]:
    """The arm's absolute accuracy (metres per axis) the twin tells the calibrator, and where it came from.

    ``config.robot_accuracy_mm`` when given; else 0 in a noise-free run (no robot error at all); else what the robot's
    description states for its kinematics (``robots.stated_absolute_accuracy_m``), as the arm's user would state it.
    """
    if config.robot_accuracy_mm is not None:
        return config.robot_accuracy_mm * 1e-3, "--robot-accuracy-mm"
    if not config.noise:
        return 0.0, "a noise-free run: the arm is exact"
    kinematics = config.robot_errors.kinematics
    return (stated_absolute_accuracy_m(config.robot, kinematics),
            f"robot {config.robot}'s description, {kinematics} kinematics (--arm-kinematics {kinematics}; {calib.ARM_ACCURACY_SOURCE})")


def _mm(m: np.ndarray) -> list:
    m = np.array(m, float)
    m[:3, 3] *= 1e3
    return m.tolist()


def _as_delivered(config: TwinConfig, cloud_camera: np.ndarray) -> np.ndarray:
    """A capture's cloud as the camera hands it over: scaled by its scale drift (``config.scale_error_ppm``) about its origin."""
    drift = 1.0 + config.scale_error_ppm * 1e-6
    return cloud_camera if drift == 1.0 else cloud_camera * drift


#: The check capture's sensor stream index (``_capture_stream``): apart from every calibration capture's.
CHECK_CAPTURE_STREAM = 999


def _bumped_check(config: TwinConfig, cell: ResolvedCell, scene: Scene, sim_cell: SimulatedCell, sensor_ss: np.random.SeedSequence, *, arm, mount_link: str,
                  convention: str, touched: np.ndarray, ids, detection, options, mount_from_camera: np.ndarray, uncertainty, base_from_camera: np.ndarray) -> TwinCheck:
    """The camera bumped on its mount (``config.bump``), one capture at the first capture's pose, and ``calib.check_drift`` on
    it with the calibration's own files: the touches, the mount, its uncertainty, the joints as the controller gives them."""
    bump, profile, robot = config.bump, cell.camera, cell.robot
    mount_true = sim_cell.mount_from_camera_true
    bumped = bump.mount_from_bumped_mount(mount_true) @ mount_true
    physical = sim_cell.physical

    def camera_at(q: np.ndarray) -> np.ndarray:  # the bumped camera rides the physical arm
        return physical.fk(q, sim_cell.mount_link, reference=robot.root_frame) @ bumped

    q = np.asarray(sim_cell.captures_joints_rad[0], float)
    model = sensor_model(profile, noise=config.noise, correlated_errors=config.correlated_errors, noise_scale=config.noise_scale)
    cap = capture(scene, profile, q, rng=np.random.default_rng(_capture_stream(sensor_ss, CHECK_CAPTURE_STREAM)), model=model,
                  fusion=config.fusion if config.noise else False, scan=config.scan, world_from_camera_at=camera_at)
    scene.set_joints(q)
    given = calib.joints_in_convention(q[None], convention=convention, unit="deg")[0]
    base_from_mount = arm.fk(calib.urdf_joints_rad(given[None], convention=convention, unit="deg"), mount_link)[0]
    declared = np.array(ids, int) if ids is not None else np.arange(1, len(touched) + 1)
    true_move = bump.camera_move(mount_true)
    drift, refusal = None, ""
    try:
        located = calib.locate_vertices(_as_delivered(config, cap.cloud_camera), target=cell.target, rng=np.random.default_rng(config.seed),
                                        detection=detection, estimator=config.estimator)
        drift = calib.check_drift(touched, declared, located, base_from_mount, mount_from_camera, target=cell.target, calibration_uncertainty=uncertainty,
                                  base_from_camera_calibrated=base_from_camera, camera_model=profile.datasheet, robot_accuracy_sigma_m=options.robot_accuracy_sigma_m)
    except calib.CalibrationError as exc:  # the calibrator's refusal of the check capture (or of a target that looks moved): a result too
        refusal = str(exc).splitlines()[0]
    shift = np.full(3, np.nan)
    if drift is not None and np.isfinite(drift.working_distance_m):
        work = np.array([0.0, 0.0, drift.working_distance_m])
        shift = mount_true[:3, :3] @ (calib.apply_transform(true_move, work[None])[0] - work)
    return TwinCheck(bump, q, given, cap, drift, refusal, true_move, shift)


def _check_report(check: TwinCheck | None, convention: str) -> dict | None:
    """The report's ``check``: the bump, the check capture's joints, the check's answer and the truth (mm, degrees)."""
    if check is None:
        return None
    move = check.true_move
    return {"bump": check.bump.as_dict(), "bump_frame": "the mount link's: the camera turned about its optical centre, then shifted",
            "cloud": "check_cloud.ply", "joints_file": "check_joints.txt", "joints_controller_deg": check.joints_given.tolist(), "joints_convention": convention,
            "true_move_translation_mount_mm": (np.asarray(check.bump.translation_mm, float)).tolist(),
            "true_move_rotation_deg": float(np.degrees(calib.rotation_angle_rad(move[:3, :3]))),
            "true_working_point_shift_mm": float(np.linalg.norm(check.true_working_point_shift_mount_m) * 1e3),
            "check": None if check.drift is None else check.drift.as_dict(), "refusal": check.refusal}


def twin_report(result: TwinResult) -> dict:
    """The run's ``report.json``: the errors (mm, degrees), both matrices (translation in mm), the config as given,
    its resolved cell, the sensor model, the capture's statistics, the calibration report and the timings."""
    cfg = result.config
    sim = result.simulated
    return {
        "camera": cfg.camera,
        "seed": cfg.seed,
        "noise": cfg.noise,
        **result.errors,
        "base_from_camera_true": _mm(result.base_from_camera_true),
        "base_from_camera_estimate": _mm(result.base_from_camera_estimate),
        "capture_joints_rad": result.capture_joints_rad.tolist(),
        "capture_joints_convention": "URDF joint angles, radians (FANUC controller J3 = joint_3 - J2)",
        "mount_link": result.mount_link,
        "mount_from_camera_true": _mm(result.mount_from_camera_true),
        "mount_from_camera_estimate": _mm(result.mount_from_camera_estimate),
        "mount_from_camera_units": "translation in mm; camera optical frame (x right, y down, z forward) -> the mount link",
        "mount_from_camera_error": pose_errors(result.mount_from_camera_estimate, result.mount_from_camera_true),
        "captures": len(sim.captures),
        "captures_joints_deg": np.degrees(sim.captures_joints_rad).tolist(),
        "captures_joints_controller_deg": calib.joints_in_convention(sim.captures_joints_rad, convention=result.joint_convention, unit="deg").tolist(),
        "joints_convention": f"captures_joints_deg: URDF joint angles; captures_joints_controller_deg and captures.csv: {result.joint_convention}",
        "unseen_poses": result.unseen.get("poses", []),
        "mounted_calibration": None if result.mounted is None else calib.report_dict(result.mounted),
        "config": {k: (asdict(v) if hasattr(v, "__dataclass_fields__") else v) for k, v in asdict(cfg).items()},
        "cell": {"robot": result.cell.robot.name, "placement": asdict(result.cell.placement),
                 "view": asdict(result.cell.view) if result.cell.view is not None else None, "default_pose": result.cell.default_pose},
        "sensor_model": sensor_model(result.capture.profile, noise=cfg.noise, correlated_errors=cfg.correlated_errors, noise_scale=cfg.noise_scale).describe(),
        "capture_stats": result.capture.stats,
        "cloud_points": int(len(result.capture.cloud_camera)),
        "touch_min_clearance_mm": result.touch.min_clearance_m * 1e3,
        "calibration": calib.report_dict(result.calibration),
        "check": _check_report(result.check, result.joint_convention),
        "timings_s": result.timings_s,
    }
