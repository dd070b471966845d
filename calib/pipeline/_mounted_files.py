"""The calibrator on a cell's files with the camera on the arm, as ``cubecal calibrate --robot R (--joints J | --captures CSV)`` runs it.

:func:`calibrate_mounted_files` reads the touched points and every capture's cloud, locates the vertices in each,
and fits one ``mount_from_camera`` (the camera's pose on its link, metres); it checks the result against the arm's
nominal mount and every other reading of the joints (units, conventions), and the captures against each other.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..arm import (
    POSE_DISAGREES, CapturesTable, MountCalibration, MountTolerance, NominalMount, NominalMountCheck, UrdfArm,
    any_other_reading_within_limits, calibrate_mounted, check_joint_limits, check_joint_reading, check_nominal_mount,
    default_joint_convention, mount_from_single, nominal_mount_from_urdf, read_captures_csv, urdf_joints_rad,
)
from ..detect import PlaneDetectionOptions
from ..errors import CalibrationError, InputError
from ..geometry import apply_transform, rotation_angle_rad
from ..io import LoadedCloud, TouchedPoints, load_cloud, load_touched
from ..solve import LocatedVertices, SolveOptions, VerdictThresholds, calibrate_located, check_touched, report_dict
from ..target import Target, load_target
from ._files import FileCalibration, calibrate_files, locate_in_cloud

__all__ = ["MountedFileCalibration", "calibrate_mounted_files"]


@dataclass(frozen=True, eq=False)
class MountedFileCalibration:
    """What :func:`calibrate_mounted_files` answers.

    Attributes
    ----------
    mount_from_camera : (4, 4) float array, metres
        Camera optical frame (x right, y down, z forward) -> the mount link; constant over the joints.
    base_from_camera : (4, 4) float array, metres
        At the first (used) capture's joints.
    joints_urdf_rad : (K, n) float array, radians, URDF joint angles
        Each capture's joints.
    report : dict
        The JSON report (mm, degrees), with ``verdict``, both transforms, the capture joints and the robot.
    single : FileCalibration or None
        With one capture: the single-capture calibration (as ``cubecal calibrate`` without joints).
    mounted : MountCalibration or None
        With several captures: the stacked fit.
    nominal_check : NominalMountCheck or None
        The solved mount against the arm's nominal one (:func:`calib.check_nominal_mount`); its ``done`` is False
        when there was no nominal mount to compare with.
    """

    mount_from_camera: np.ndarray
    base_from_camera: np.ndarray
    joints_urdf_rad: np.ndarray
    report: dict
    single: FileCalibration | None = None
    mounted: MountCalibration | None = None
    nominal_check: NominalMountCheck | None = None

    @property
    def verdict(self) -> str:
        """``"ok"``, ``"poor"`` or ``"fail"``."""
        return self.report["verdict"]


def _robot_report(arm: UrdfArm, mount_link: str, camera_link: str, convention: str, unit: str, given: np.ndarray, urdf_rad: np.ndarray) -> dict:
    return {"robot": {"name": arm.name, "urdf": str(arm.source), "mount_link": mount_link, "camera_link": camera_link, "joint_names": list(arm.joint_names)},
            "capture_joints": {"convention": convention, "unit": unit, "as_given": np.atleast_2d(given).tolist(),
                               "urdf_deg": np.degrees(np.atleast_2d(urdf_rad)).tolist()}}


def calibrate_mounted_files(
    points: str | Path | TouchedPoints,
    captures: str | Path | CapturesTable | list[tuple[str | Path, np.ndarray]],
    *,
    arm: UrdfArm,
    mount_link: str | None = None,
    camera_link: str = "camera_optical",
    convention: str | None = None,
    unit: str | None = None,
    target: Target | None = None,
    seed: int = 0,
    cloud_units: str = "auto",
    intrinsics: str | Path | None = None,
    vertex_ids: tuple[int, ...] | list[int] | None = None,
    options: SolveOptions = SolveOptions(),
    detection: PlaneDetectionOptions = PlaneDetectionOptions(),
    thresholds: VerdictThresholds = VerdictThresholds(),
    roi_m: np.ndarray | None = None,
    nominal_mount: NominalMount | str | None = "urdf",
    mount_tolerance: MountTolerance = MountTolerance(),
    joints_line_in: str | None = None,
) -> MountedFileCalibration:
    """Calibrate a camera that rides on the arm, from a cell's files (``cubecal calibrate --robot ... --joints | --captures``).

    One capture: :func:`calib.calibrate_files` (the same numbers), then ``mount_from_camera = inv(base_from_mount(q))
    @ base_from_camera``. Several: each cloud located with a generator of its own, ``default_rng(seed)``
    (so that a capture locates as it would alone, whatever the others), then :func:`calib.calibrate_mounted`.

    Parameters
    ----------
    points : path or TouchedPoints
        The touched vertices (robot ``base`` frame).
    captures : path, CapturesTable, or list of (cloud path, joints)
        The captures; joints in ``convention`` and ``unit``.
    arm : UrdfArm
        The arm's description.
    mount_link : str, optional
        The link the camera hangs on (default: ``arm.default_mount_link(camera_link)``).
    camera_link : str
        The camera optical frame's link name (for the default mount and the report).
    convention, unit : str, optional
        How the joints are given (default: as the captures file states, else the arm's controller convention,
        :func:`calib.default_joint_convention`, in degrees). A value that contradicts the file is refused.
    target, seed, cloud_units, intrinsics, vertex_ids, options, detection, thresholds
        As for :func:`calib.calibrate_files`.
    roi_m : (3, 2) float array, optional
        Crop box of a single capture (camera optical frame, metres); several captures are cropped before they are listed.
    nominal_mount : NominalMount, "urdf" or None
        What the solved mount is checked against (:mod:`calib.arm`, ``_joint_readings``): ``"urdf"`` (default) the URDF's fixed
        joints from ``mount_link`` to ``camera_link`` when it has them (else the check is reported as not done), a
        :class:`NominalMount` (``--nominal-mount``), or None (not checked).
    mount_tolerance : MountTolerance
        How far from the nominal mount the solved one may be (default: a bracket's plausible error, 20 mm and 5 deg).
        Beyond it the verdict is at best ``poor``, unless another reading of the joints (degrees or radians, FANUC or
        URDF convention) lands within it: then the calibration is refused, naming that reading.
    joints_line_in : str, optional
        The file whose ``# joints:`` line stated the reading (the refusal then says to correct that line, not to pass flags).

    Returns
    -------
    MountedFileCalibration
        ``mount_from_camera`` and ``base_from_camera`` (4, 4), metres, the joints in URDF radians, the report (with
        ``nominal_mount_check``) and the check.

    Raises
    ------
    InputError
        Bad input, joints outside the URDF's limits, or joints that look like another reading (the message leads with
        it: ``joints look like URDF radians (a mount 0.4 mm / 0.01 deg from nominal when read so, ...); pass ...``).
    PlaneDetectionError, DegenerateGeometryError, CalibrationError
        Data that cannot support a calibration; messages name the file.
    """
    target = load_target() if target is None else target
    if isinstance(captures, (str, Path)):
        captures = read_captures_csv(captures)
    if isinstance(captures, CapturesTable):
        table = captures
        for name, given, stated in (("convention", convention, table.convention), ("unit", unit, table.unit)):
            if given is not None and stated is not None and given != stated:
                raise InputError(f"captures file {table.source} states joint {name} {stated!r}, but {given!r} was given; give one or the other")
        convention = convention or table.convention
        unit = unit or table.unit
        clouds, given_joints, where = list(table.clouds), table.joints, f"captures file {table.source}"
    else:
        clouds = [Path(c) for c, _ in captures]
        given_joints = np.array([np.asarray(q, float) for _, q in captures])
        where = "capture joints"
    convention = convention or default_joint_convention(arm)
    unit = unit or "deg"
    check_joint_reading(convention, unit, where)
    if given_joints.ndim != 2 or given_joints.shape[1] != len(arm.joint_names):
        raise InputError(f"{where}: {given_joints.shape[-1] if given_joints.ndim else 0} joint angles per capture, but robot {arm.name!r} has "
                         f"{len(arm.joint_names)} ({', '.join(arm.joint_names)})")
    q_urdf = urdf_joints_rad(given_joints, convention=convention, unit=unit)
    mount_link = arm.default_mount_link(camera_link) if mount_link is None else mount_link
    nominal, not_done = _resolve_nominal(nominal_mount, arm, mount_link, camera_link)
    if isinstance(captures, CapturesTable) and joints_line_in is None and (table.convention or table.unit):
        joints_line_in = table.source
    limits_error = None
    try:
        check_joint_limits(arm, q_urdf, where=where, convention=convention, unit=unit)
    except InputError as exc:
        # Another reading may explain these numbers; it takes the clouds' calibration to tell, so refuse only after it.
        if nominal is None or not any_other_reading_within_limits(arm, given_joints, convention=convention, unit=unit):
            raise
        limits_error = exc
    base_from_mount = arm.fk(q_urdf, mount_link)
    robot = _robot_report(arm, mount_link, camera_link, convention, unit, given_joints, q_urdf)
    names = [c.name for c in clouds]

    def judge(base_from_camera_own: np.ndarray, solved: np.ndarray | None) -> NominalMountCheck:
        check = check_nominal_mount(arm, given_joints, base_from_camera_own, convention=convention, unit=unit, mount_link=mount_link, nominal=nominal,
                                    tolerance=mount_tolerance, mount_from_camera=solved, names=names, not_done=not_done)
        if check.explained_by is not None:
            raise InputError(check.refusal(joints_line_in=joints_line_in))
        if limits_error is not None:
            raise limits_error
        return check

    touched = points if isinstance(points, TouchedPoints) else load_touched(points, target=target, vertex_ids=vertex_ids)
    if len(clouds) == 1:
        try:
            single = calibrate_files(touched, clouds[0], target=target, seed=seed, cloud_units=cloud_units, intrinsics=intrinsics,
                                     options=options, detection=detection, thresholds=thresholds, roi_m=roi_m)
        except CalibrationError:
            if limits_error is not None:
                raise limits_error from None
            raise
        mount = mount_from_single(single.calibration.base_from_camera, base_from_mount[0])
        check = judge(single.calibration.base_from_camera[None], mount)
        m = mount.copy()
        m[:3, 3] *= 1e3
        report = single.report | robot | {"mount_from_camera": m.tolist(),
                                          "frames_mount": f"mount_from_camera maps the camera optical frame (x right, y down, z forward) to {mount_link}, "
                                                          "the same at every joint vector; base_from_camera holds at the capture joints"}
        report = _with_nominal_check(report, check)
        return MountedFileCalibration(mount, single.calibration.base_from_camera, q_urdf, report, single=single, nominal_check=check)

    if roi_m is not None:
        raise InputError("a crop box is for a single capture; crop each capture's cloud before listing it in the captures file")
    solve = replace(options, vertex_ids=touched.vertex_ids)
    touched_m, declared = check_touched(touched.points_m, target, solve, what=f"points file {touched.source}")
    solve = replace(solve, vertex_ids=tuple(int(i) for i in declared))
    located: list[LocatedVertices | CalibrationError] = []
    loaded: list[LoadedCloud] = []
    for cloud in clouds:
        lc = load_cloud(cloud, target=target, units=cloud_units, intrinsics=intrinsics)
        loaded.append(lc)
        try:
            located.append(locate_in_cloud(lc, target=target, rng=np.random.default_rng(seed), detection=detection, intrinsics=intrinsics, estimator=options.estimator))
        except CalibrationError as exc:  # the capture is excluded with this reason; calibrate_mounted says so
            located.append(exc)
    try:
        mounted = calibrate_mounted(touched_m, located, base_from_mount, target=target, options=solve, names=names)
    except CalibrationError:
        # Captures whose joints are all read wrong disagree with one another: another reading may explain them.
        if nominal is not None:
            judge(_own_base_from_camera(touched_m, located, target, solve), None)
        elif limits_error is not None:
            raise limits_error from None
        raise
    own = np.array([np.full((4, 4), np.nan) if c.calibration is None else c.calibration.base_from_camera for c in mounted.captures])
    check = judge(own, mounted.mount_from_camera)
    report = report_dict(mounted, thresholds) | robot | {
        "points_file": touched.source, "captures_file": table.source if isinstance(captures, CapturesTable) else None,
        "seed": seed, "ransac": detection.ransac, "target": target.source, "points_units": touched.units,
        "clouds": [lc.info() | {"cloud_file": lc.source} for lc in loaded]}
    report = _with_nominal_check(report, check)
    report = _with_capture_agreement(report, mounted, located, check, options.outlier_k)
    return MountedFileCalibration(mounted.mount_from_camera, mounted.base_from_camera, q_urdf, report, mounted=mounted, nominal_check=check)


def _resolve_nominal(nominal_mount: NominalMount | str | None, arm: UrdfArm, mount_link: str, camera_link: str) -> tuple[NominalMount | None, str]:
    """The nominal mount to check against, and why there is none."""
    if nominal_mount is None:
        return None, "not asked for (no nominal mount)"
    if isinstance(nominal_mount, NominalMount):
        return nominal_mount, ""
    if nominal_mount != "urdf":
        raise InputError(f"nominal_mount {nominal_mount!r}: expected a NominalMount, 'urdf' or None")
    nominal = nominal_mount_from_urdf(arm, mount_link=mount_link, camera_link=camera_link)
    if nominal is None:
        return None, (f"the URDF ({arm.source}) does not hang {camera_link} on {mount_link} through fixed joints, and no --nominal-mount was given: "
                      "the mount could not be checked against the bracket")
    return nominal, ""


def _own_base_from_camera(touched_m: np.ndarray, located: list, target: Target, options: SolveOptions) -> np.ndarray:
    """(K, 4, 4) each capture's own calibration from its cloud (NaN where it gives none): independent of the joints."""
    out = np.full((len(located), 4, 4), np.nan)
    for k, loc in enumerate(located):
        if isinstance(loc, CalibrationError):
            continue
        try:
            out[k] = calibrate_located(touched_m, loc, target=target, options=options).base_from_camera
        except CalibrationError:
            pass  # no calibration from this cloud: left out of the readings' comparison
    return out


_VERDICT_RANK = {"ok": 0, "poor": 1, "fail": 2}


def _at_least_poor(report: dict, reason: str) -> dict:
    verdict = report["verdict"] if _VERDICT_RANK[report["verdict"]] >= _VERDICT_RANK["poor"] else "poor"
    return report | {"verdict": verdict, "verdict_reasons": [*report["verdict_reasons"], reason]}


def _with_nominal_check(report: dict, check: NominalMountCheck) -> dict:
    """The report with its ``nominal_mount_check``, and a verdict at best ``poor`` when the mount is beyond the tolerance."""
    report = report | {"nominal_mount_check": check.as_dict()}
    if check.done and not check.within:
        report = _at_least_poor(report, check.poor_reason())
    return report


def _with_capture_agreement(report: dict, mounted: MountCalibration, located: list, check: NominalMountCheck, outlier_k: float) -> dict:
    """The verdict at best ``poor`` when the captures' own mounts disagree, naming the capture that is off.

    A capture left out because its own estimate disagrees with the others' (three or more captures): the distance of
    its own mount from the others' stacked fit (camera origin, mm; rotation, deg), and how many sigma that is on the
    target's vertices, sigma being the bad-capture limit over ``outlier_k`` (the captures' typical disagreement, the
    camera's stated per-capture error, or the floor, whichever is largest). Two captures that disagree: the one whose
    own mount is beyond the nominal tolerance, if exactly one is; else both are suspect.
    """
    fit = mounted.mount_from_camera
    sigma = mounted.capture_threshold_m / outlier_k if np.isfinite(mounted.capture_threshold_m) else float("nan")
    for k, c in enumerate(mounted.captures):
        if c.used or not c.reason.startswith(POSE_DISAGREES) or c.mount_from_camera_own is None:
            continue
        own = c.mount_from_camera_own
        distance = float(np.linalg.norm(own[:3, 3] - fit[:3, 3]))
        angle = rotation_angle_rad(fit[:3, :3].T @ own[:3, :3])
        vertices = located[k].vertices_camera
        vertices = vertices[np.all(np.isfinite(vertices), axis=1)]
        on_target = float(np.sqrt(np.mean(np.sum((apply_transform(own, vertices) - apply_transform(fit, vertices)) ** 2, axis=1))))
        sigmas = f" (about {on_target / sigma:.0f} sigma)" if np.isfinite(sigma) and sigma > 0 else ""
        report = _at_least_poor(report, f"capture {k + 1} ({c.name}): its own mount is {distance * 1e3:.1f} mm / {np.degrees(angle):.2f} deg from the others'"
                                        f"{sigmas}; its joints or its cloud are wrong")
    for w in mounted.warnings:
        if w.startswith("the two captures' own estimates"):
            off = [(k, n, d, a) for k, n, d, a in check.captures if d > check.tolerance.translation_m or a > check.tolerance.rotation_rad] if check.done else []
            if len(off) == 1 and len(check.captures) == 2:
                k, n, d, a = off[0]
                report = _at_least_poor(report, f"capture {k + 1} ({n}): its own mount is {d * 1e3:.1f} mm / {np.degrees(a):.2f} deg from nominal, the other's within "
                                                "the tolerance; its joints or its cloud are wrong")
            else:
                report = _at_least_poor(report, w)
    return report
