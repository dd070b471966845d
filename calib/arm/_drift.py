"""Is the calibration still good? A touch-free check of a forearm camera's mount from one new capture (issue 31).

The target has not moved since it was touched, so its vertices' place in the robot ``base`` frame is known: the touched
points. A new capture at joints ``q`` then predicts where the camera should see them,

    predicted_camera = inv(base_from_mount(q) @ mount_from_camera) @ touched_base,

and the calibrator's own detection says where it sees them (``measured``). If the camera has moved on its bracket by
``move`` (``mount_from_camera_now = mount_from_camera @ move``), then ``predicted = move @ measured``: one rigid fit of the
measured vertices to the predicted ones (Kabsch) gives the camera's apparent move, expressed in the camera frame of the
calibration. Its translation is reported in the mount frame (the camera origin's move) and at the working point.

The bound (95 %) on that move, if the camera has not moved, counts:

- the new capture's vertices' noise, from the fit's residuals (:func:`calib.estimate_uncertainty`, its Student-like
  widening for an estimated sigma);
- the new capture's own per-capture frame error, as the camera model's prior states it at the working depth (widened
  by the cloud's measured noise over the datasheet's, as a calibration's prior is);
- the arm's absolute accuracy at the new pose (per axis);
- the calibration's own uncertainty at the working point (its report's covariance), since the prediction rests on it.

Verdicts: ``holds`` (the move lies within the bound), ``moved`` (beyond it, by how much), ``cannot tell`` (too few
vertices found, a cloud noisier than its camera model allows, or a bound too wide to say anything).

A limit: from the target and the table alone, a camera that moved parallel to the table (or turned about its normal)
looks the same as a target that slid on the table. A target lifted off the table, or tilted, shows: its table plane no
longer lies where the apparent move puts it, and the check refuses that (``target_moved_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cameras import CameraModel, CapturePrior
from ..errors import CalibrationError, InputError
from ..geometry import apply_transform, check_rigid, invert_transform, rigid_transform_kabsch, rotation_angle_rad
from ..solve import LocatedVertices, SolveOptions, Uncertainty, assign_vertices, capture_prior_for, estimate_uncertainty, norm_quantile_m
from ..target import Target

__all__ = ["DRIFT_VERDICTS", "DriftCheck", "check_drift"]

#: The check's verdicts, best first.
DRIFT_VERDICTS = ("holds", "moved", "cannot tell")
#: Fewer matched vertices than this: ``cannot tell``.
DRIFT_MIN_VERTICES = 6
#: A 95 % bound at the working point wider than this (metres) says nothing a user can act on: ``cannot tell``.
DRIFT_USELESS_BOUND_M = 10e-3
#: The measured table plane more than this (metres, at the target) from where the apparent move puts it: the target moved.
TARGET_MOVED_TOL_M = 3e-3


@dataclass(frozen=True, eq=False)
class DriftCheck:
    """The result of :func:`check_drift`.

    Attributes
    ----------
    verdict : str
        ``"holds"``, ``"moved"`` or ``"cannot tell"`` (:data:`DRIFT_VERDICTS`).
    reasons : tuple of str
        Why, in words, with the sizes.
    move : (4, 4) float array, metres
        The camera's apparent move in its own (calibration-time) optical frame: ``mount_from_camera_now = mount_from_camera @ move``.
    translation_mount_m : (3,) float array, metres
        The camera origin's apparent move, in the mount link's frame.
    rotation_rad : float, radians
        The apparent move's rotation angle.
    working_point_shift_m : float, metres
        How far the apparent move carries a point at the working distance on the optical axis.
    bound_working_point_m : float, metres
        The bound on that shift for a camera that has not moved, at ``1 - (1 - level) / 2`` (97.5 % for the default
        ``level``), so that the shift's and the rotation's tests together give a false alarm of at most ``1 - level``.
    bound_rotation_rad : float, radians
        The bound on the rotation angle for a camera that has not moved, at the same level.
    working_distance_m : float, metres
    vertices_used : int
        Matched vertices (touched and found in the new cloud).
    residual_rms_m : float, metres
        RMS residual of the rigid fit of the move (camera frame).
    target_moved_m : float, metres
        How far the measured table plane lies, at the target, from where the apparent move puts the table (NaN when
        the new cloud's table is unknown).
    uncertainty : Uncertainty or None
        The move's uncertainty in the calibration-time camera frame (its ``bound_m`` gives the bound without the
        calibration's own part); None when too few vertices were found to fit a move.
    working_point_shift_mount_m : (3,) float array, metres, or None
        The working point's apparent shift as a vector in the mount frame: the move's direction where the target is.
    """

    verdict: str
    reasons: tuple[str, ...]
    move: np.ndarray
    translation_mount_m: np.ndarray
    rotation_rad: float
    working_point_shift_m: float
    bound_working_point_m: float
    bound_rotation_rad: float
    working_distance_m: float
    vertices_used: int
    residual_rms_m: float
    target_moved_m: float
    uncertainty: Uncertainty | None
    working_point_shift_mount_m: np.ndarray | None = None

    def as_dict(self) -> dict:
        """JSON-ready, lengths in mm and angles in degrees."""
        mm = 1e3
        return {"verdict": self.verdict, "reasons": list(self.reasons),
                "move_translation_mount_mm": (self.translation_mount_m * mm).tolist(), "move_translation_mm": float(np.linalg.norm(self.translation_mount_m) * mm),
                "move_rotation_deg": float(np.degrees(self.rotation_rad)), "working_point_shift_mm": self.working_point_shift_m * mm,
                "bound95_working_point_mm": self.bound_working_point_m * mm, "bound95_rotation_deg": float(np.degrees(self.bound_rotation_rad)),
                "working_distance_mm": self.working_distance_m * mm, "vertices_used": self.vertices_used, "residual_rms_mm": self.residual_rms_m * mm,
                "target_moved_mm": None if not np.isfinite(self.target_moved_m) else self.target_moved_m * mm,
                "move": [[float(v) for v in row] for row in self.move]}


def _table_plane_base(touched_base: np.ndarray, ids: np.ndarray, target: Target) -> tuple[np.ndarray, np.ndarray]:
    """The table's plane in ``base``: its unit normal (up) and the point of it below the target's centre (the plane of
    the target's lowest face, posed by the touches)."""
    base_from_target = rigid_transform_kabsch(target.vertices_target[ids - 1], touched_base)
    lo, hi = target.bounds_m()
    foot = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return base_from_target[:3, :3] @ np.array([0.0, 0.0, 1.0]), apply_transform(base_from_target, foot[None])[0]


def check_drift(touched_base: np.ndarray, vertex_ids, located: LocatedVertices, base_from_mount: np.ndarray, mount_from_camera: np.ndarray, *,
                target: Target, calibration_uncertainty: Uncertainty | None, base_from_camera_calibrated: np.ndarray | None = None,
                camera_model: CameraModel | None = None, robot_accuracy_sigma_m: float = 0.0, level: float = 0.95) -> DriftCheck:
    """Check a forearm calibration against one new capture of the unmoved target (module docstring).

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot ``base`` frame
        The touched vertices of the calibration (the target's placement).
    vertex_ids : (N,) int array
        Their vertex numbers (1-based).
    located : LocatedVertices
        The new capture's vertices, found by :func:`calib.locate_vertices` (camera optical frame).
    base_from_mount : (4, 4) float array, metres
        The mount link's pose at the new capture's joints (the arm's forward kinematics).
    mount_from_camera : (4, 4) float array, metres
        The calibration.
    target : Target
        The target's geometry.
    calibration_uncertainty : Uncertainty or None
        The calibration's uncertainty (its report's), at the pose it was made; None leaves its part out of the bound.
    base_from_camera_calibrated : (4, 4) float array, metres, optional
        ``base_from_camera`` of the calibration's reference capture, which ``calibration_uncertainty`` is about (its
        covariance is carried into the camera frame by it); default ``base_from_mount @ mount_from_camera``.
    camera_model : CameraModel, optional
        The camera's datasheet: the new capture's per-capture prior and its noise limit.
    robot_accuracy_sigma_m : float, metres
        The arm's absolute accuracy per axis at the new pose.
    level : float
        The bound's probability.

    Returns
    -------
    DriftCheck

    Raises
    ------
    InputError
        Mismatched or non-rigid inputs.
    CalibrationError
        The target looks moved (its table plane is not where the apparent move puts it).
    """
    touched = np.asarray(touched_base, float)
    ids = np.asarray(vertex_ids, int).reshape(-1)
    if touched.ndim != 2 or touched.shape[1] != 3 or len(touched) != len(ids):
        raise InputError(f"touched_base must be (N, 3) with N vertex ids; got {touched.shape} and {ids.shape}")
    b = check_rigid(base_from_mount, "base_from_mount")
    m = check_rigid(mount_from_camera, "mount_from_camera")
    assignment = assign_vertices(touched, ids, target)
    camera_from_base = invert_transform(b @ m)
    measured = np.asarray(located.vertices_camera, float)
    rows = [r for r, vid in enumerate(assignment.vertex_of_row) if vid > 0 and np.all(np.isfinite(measured[vid - 1]))]
    vids = assignment.vertex_of_row[rows]
    predicted = apply_transform(camera_from_base, touched[rows])
    seen = measured[vids - 1] if len(rows) else np.zeros((0, 3))
    n = len(rows)
    working_distance = float(np.mean(seen[:, 2])) if n else float("nan")
    reasons: list[str] = []
    if n < DRIFT_MIN_VERTICES:
        reasons.append(f"only {n} touched vertices were found in the new cloud, fewer than {DRIFT_MIN_VERTICES}: capture the target whole")
        nan = float("nan")
        return DriftCheck("cannot tell", tuple(reasons), np.eye(4), np.full(3, nan), nan, nan, nan, nan, working_distance, n, nan, nan, None)
    move = rigid_transform_kabsch(seen, predicted)  # predicted = move @ measured
    residuals = predicted - apply_transform(move, seen)
    work = np.array([0.0, 0.0, working_distance])
    # The new capture's per-capture prior: the camera model's, widened by the cloud's measured noise (as a calibration's is).
    decision = capture_prior_for([located], SolveOptions(camera_model=camera_model), depth_m=working_distance) if camera_model is not None else None
    prior = decision.prior if decision is not None else CapturePrior()
    noise_ratio = decision.noise_ratio if decision is not None else float("nan")
    u = estimate_uncertainty(move, seen, residuals, working_distance_m=working_distance, prior=prior, robot_accuracy_sigma_m=float(robot_accuracy_sigma_m))
    extra = np.zeros((3, 3))
    extra_rot = np.zeros((3, 3))
    if calibration_uncertainty is not None:
        ref = (b @ m) if base_from_camera_calibrated is None else check_rigid(base_from_camera_calibrated, "base_from_camera_calibrated")
        r = ref[:3, :3]
        point_base = apply_transform(ref, work[None])[0]
        extra = r.T @ calibration_uncertainty.point_covariance_m2(point_base) @ r
        extra_rot = r.T @ calibration_uncertainty.cov_rotation_total_rad2 @ r
    from scipy import stats

    # Two tests, the shift and the rotation, each at 1 - (1 - level) / 2 (Bonferroni): together a false alarm at most 1 - level.
    each = 1.0 - (1.0 - level) / 2.0
    bound_work = u.bound_m(each, apply_transform(move, work[None])[0], extra_cov_m2=extra)
    # The rotation's: the move fit's residuals and the new capture's per-capture rotation (its prior), and the calibration's
    # own, its camera's per-capture rotation and the model fit included (``Uncertainty.cov_rotation_total_rad2``).
    bound_rot = norm_quantile_m(u.cov_rotation_total_rad2 + extra_rot, z=float(stats.norm.ppf(each)))
    shift_camera = apply_transform(move, work[None])[0] - work
    shift = float(np.linalg.norm(shift_camera))
    angle = rotation_angle_rad(move[:3, :3])
    translation_mount = m[:3, :3] @ move[:3, 3]
    rms = float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))

    # The target itself: its table must lie where the camera's apparent move puts the table the touches define.
    moved_by = float("nan")
    table = (located.detection_info or {}).get("table")
    if table is not None:
        normal_b, foot_base = _table_plane_base(touched, ids, target)
        # The table predicted in the calibration-time camera frame, then carried into the new camera frame by inv(move).
        to_new = invert_transform(move) @ camera_from_base
        normal_new = to_new[:3, :3] @ normal_b
        # The detection reports the table as a dict (``normal``, ``offset_m``, camera frame, normal toward the camera).
        table_normal, table_offset = np.asarray(table["normal"], float), float(table["offset_m"])
        # Distance, along the measured normal, between the predicted table (through its foot below the target) and the measured one.
        foot_new = apply_transform(to_new, foot_base[None])[0]
        moved_by = abs(float(table_normal @ foot_new - table_offset))
        tilt = float(np.arctan2(np.linalg.norm(np.cross(normal_new, table_normal)), abs(float(normal_new @ table_normal))))  # unsigned normals
        lo, hi = target.bounds_m()
        moved_by = max(moved_by, tilt * float(np.linalg.norm(hi - lo)))  # a tilt, as the shift it makes across the target
        if moved_by > max(TARGET_MOVED_TOL_M, bound_work):
            raise CalibrationError(f"the target looks moved: the table it stands on lies {moved_by * 1e3:.2f} mm from where the camera's apparent move "
                                   f"({shift * 1e3:.2f} mm at the working point) puts it; touch it again and recalibrate, or put it back")
    limit = None if camera_model is None else camera_model.noise_ratio_limit
    if bound_work > DRIFT_USELESS_BOUND_M:
        verdict = "cannot tell"
        reasons.append(f"the bound at the working point is {bound_work * 1e3:.2f} mm, wider than {DRIFT_USELESS_BOUND_M * 1e3:.0f} mm: the capture or the "
                       "calibration is too poor to tell a move")
    elif limit is not None and np.isfinite(noise_ratio) and noise_ratio > limit:
        verdict = "cannot tell"
        reasons.append(f"the cloud is {noise_ratio:.2f} times noisier than its camera model, beyond its limit of {limit:g}")
    elif shift > bound_work or angle > bound_rot:
        verdict = "moved"
        reasons.append(f"the camera moved by {shift * 1e3:.2f} mm at the working point ({np.linalg.norm(translation_mount) * 1e3:.2f} mm at its origin, "
                       f"{np.degrees(angle):.3f} deg), beyond the bounds of {bound_work * 1e3:.2f} mm and {np.degrees(bound_rot):.3f} deg ({level * 100:g} % together)")
    else:
        verdict = "holds"
        reasons.append(f"the apparent move, {shift * 1e3:.2f} mm at the working point and {np.degrees(angle):.3f} deg, lies within the bounds of "
                       f"{bound_work * 1e3:.2f} mm and {np.degrees(bound_rot):.3f} deg ({level * 100:g} % together)")
    return DriftCheck(verdict, tuple(reasons), move, translation_mount, angle, shift, bound_work, bound_rot, working_distance, n, rms, moved_by, u,
                      m[:3, :3] @ shift_camera)

