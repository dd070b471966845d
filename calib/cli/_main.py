"""The calibrator's commands: ``cubecal calibrate``, ``cubecal verify`` and ``cubecal transform``.

Only numpy and Open3D are needed to run them. Exit codes: 0 ok, 1 poor (the
matrix is written, with a warning), 2 fail or bad input (nothing is written).
Every output is checked before any work and written atomically.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..arm import ARM_ACCURACY_CLASSES_M, ARM_ACCURACY_SOURCE, ARM_KINEMATICS, DEFAULT_STACKED_FIT, STACKED_FITS, arm_accuracy_m
from ..cameras import CAMERA_MODELS, CapturePrior, camera_model, camera_model_doubt
from ..detect import DETECTORS, RANSAC_BACKENDS, PlaneDetectionOptions
from ..errors import CalibrationError, InputError
from ..geometry import apply_transform, invert_transform
from ..io import LENGTH_UNITS, detect_cloud_units, load_cloud, load_points_table, load_touched, read_cloud_file, write_json, write_matrix
from ..pipeline import calibrate_files, locate_in_cloud
from ..solve import (
    ASSIGN_TOL_M, DEFAULT_ESTIMATOR, ESTIMATORS, SolveOptions, VerdictThresholds, assign_vertices, check_touched, parse_vertex_ids,
    verdict_of,
)
from ..target import load_target
from ._common import FORCE_FILES_HELP, _unchecked_hint, _warn, check_output, read_matrix_option

__all__ = ["add_calibrator_commands", "add_calibrate_command"]

EXIT_OK, EXIT_POOR, EXIT_FAIL = 0, 1, 2
FORMATS = ("json", "yaml", "urdf")
PROGRAM_CALIBRATE = "cubecal calibrate"  # the "written by" of calibrate's files


class VerdictFailed(CalibrationError):
    """The calibration ran but its verdict is ``fail``: nothing is written."""


def _verdict_failed_text(reasons: list[str]) -> str:
    """A failed verdict's refusal: its likeliest cause first (a named capture, a frame, a mount, before the residuals it causes), the rest as hints."""
    ordered = sorted(reasons, key=lambda r: r.startswith("residual"))
    return "\n".join([f"verdict fail, nothing written: {ordered[0]}", *ordered[1:]])


# ----------------------------------------------------------------- the parser


# ----------------------------------------------------------------- shared input handling


def _parse_roi(text: str | None) -> np.ndarray | None:
    if not text:
        return None
    try:
        v = np.array([float(x) for x in text.split(",")], float)
    except ValueError:
        raise InputError(f"--roi {text!r}: expected six numbers x0,x1,y0,y1,z0,z1 in camera metres") from None
    if v.shape != (6,) or not np.all(np.isfinite(v)) or np.any(v[1::2] <= v[0::2]):
        raise InputError(f"--roi {text!r}: expected six numbers x0,x1,y0,y1,z0,z1 in camera metres with x0 < x1, y0 < y1, z0 < z1")
    return v.reshape(3, 2)


def _solve_options(args: argparse.Namespace, vertex_ids) -> SolveOptions:
    if getattr(args, "robot_accuracy_mm", None) is not None and not (np.isfinite(args.robot_accuracy_mm) and args.robot_accuracy_mm >= 0):
        raise InputError(f"--robot-accuracy-mm must be a number >= 0, got {args.robot_accuracy_mm}")
    accuracy_m, accuracy_source = _stated_arm_accuracy(args)
    for name in ("outlier_mm", "working_distance_mm"):
        v = getattr(args, name, None)
        if v is not None and not v > 0:
            raise InputError(f"--{name.replace('_', '-')} must be positive, got {v}")
    if args.min_vertices < 4:
        raise InputError(f"--min-vertices must be at least 4 (a rigid fit with residuals), got {args.min_vertices}")
    prior_args = (args.camera_rotation_sigma_deg, args.camera_translation_sigma_mm, args.camera_scale_sigma_ppm)
    if not all(v is None or (np.isfinite(v) and v >= 0) for v in prior_args):
        raise InputError("--camera-rotation-sigma-deg, --camera-translation-sigma-mm and --camera-scale-sigma-ppm must be numbers >= 0")
    model, prior = None, None
    if getattr(args, "camera_model", None):
        # The datasheet's preset; an explicit sigma replaces its value (the scale's replaces the depth offset's share too: the
        # prior states the offset as a scale, CameraModel.capture_prior).
        model = camera_model(args.camera_model)
        changes = {}
        if prior_args[0] is not None:
            changes["rotation_sigma_rad"] = float(np.radians(prior_args[0]))
        if prior_args[1] is not None:
            changes["translation_sigma_m"] = prior_args[1] * 1e-3
        if prior_args[2] is not None:
            changes.update(scale_sigma=prior_args[2] * 1e-6, disparity_offset_sigma_px=0.0)
        model = replace(model, **changes)
    elif any(v is not None for v in prior_args):
        prior = CapturePrior(rotation_sigma_rad=float(np.radians(prior_args[0] or 0.0)), translation_sigma_m=(prior_args[1] or 0.0) * 1e-3,
                             scale_sigma=(prior_args[2] or 0.0) * 1e-6)
    return SolveOptions(vertex_ids=vertex_ids, strict_order=getattr(args, "strict_order", False), min_vertices=args.min_vertices,
                        max_excluded=getattr(args, "max_excluded", 2), outlier_floor_m=getattr(args, "outlier_mm", 0.5) * 1e-3,
                        working_distance_m=None if args.working_distance_mm is None else args.working_distance_mm * 1e-3, capture_prior=prior,
                        camera_model=model, estimator=getattr(args, "estimator", DEFAULT_ESTIMATOR), robot_accuracy_sigma_m=accuracy_m,
                        robot_accuracy_source=accuracy_source,
                        stacked_fit=getattr(args, "stacked_fit", DEFAULT_STACKED_FIT), fit_scale=bool(getattr(args, "fit_scale", False)))


def _stated_arm_accuracy(args: argparse.Namespace) -> tuple[float, str]:
    """The arm's absolute accuracy (metres per axis) the bound takes, and where it came from, for the report."""
    if not getattr(args, "uncertainty_options", False):
        return 0.0, "not used (no transform is estimated)"
    if args.robot_accuracy_mm is not None:
        return args.robot_accuracy_mm * 1e-3, "--robot-accuracy-mm"
    return arm_accuracy_m(args.arm_kinematics), f"the class value of an arm with {args.arm_kinematics} kinematics (--arm-kinematics; {ARM_ACCURACY_SOURCE})"


def _detection_options(args: argparse.Namespace) -> PlaneDetectionOptions:
    if args.table_candidates < 1:
        raise InputError(f"--table-candidates must be at least 1 (the planes that may be the table, largest first), got {args.table_candidates}")
    return PlaneDetectionOptions(ransac=args.ransac, detector=args.planes, table_candidates=args.table_candidates)


def _thresholds(args: argparse.Namespace) -> VerdictThresholds:
    t = VerdictThresholds(ok_rms_m=args.ok_rms_mm * 1e-3, ok_max_m=args.ok_max_mm * 1e-3, poor_rms_m=args.poor_rms_mm * 1e-3, poor_max_m=args.poor_max_mm * 1e-3)
    if not (0 < t.ok_rms_m <= t.poor_rms_m and 0 < t.ok_max_m <= t.poor_max_m):
        raise InputError("verdict thresholds: expected 0 < --ok-rms-mm <= --poor-rms-mm and 0 < --ok-max-mm <= --poor-max-mm")
    return t


def _read_inputs(args: argparse.Namespace):
    """The target, the touched points (checked) and the cloud (in metres), as :func:`calib.calibrate_files` reads them."""
    options = _solve_options(args, None)
    target = load_target(args.target)
    touched = load_touched(args.points, target=target, vertex_ids=parse_vertex_ids(args.vertex_ids, target) if args.vertex_ids else None)
    options = replace(options, vertex_ids=touched.vertex_ids)
    touched_m, declared = check_touched(touched.points_m, target, options, what=f"points file {args.points}")
    cloud = load_cloud(args.cloud, target=target, units=args.cloud_units, intrinsics=getattr(args, "intrinsics", None), roi_m=_parse_roi(getattr(args, "roi", None)))
    return target, touched, options, touched_m, declared, cloud


# ----------------------------------------------------------------- calibrate


def _format_paths(out: Path, formats: list[str], *, mount_out: Path | None = None, forearm: bool = False) -> dict[str, Path]:
    """The --format files, named for what they hold.

    Without joints they hold base_from_camera: beside --out, with its stem. With joints they hold mount_from_camera:
    beside --mount-out with its stem, or without it ``mount_from_camera.<ext>`` beside --out; never after --out.
    """
    suffix = {"json": ".json", "yaml": ".yaml", "urdf": ".urdf"}
    named_after = (mount_out or out.parent / "mount_from_camera.txt") if forearm else out
    paths = {f: named_after.with_suffix(suffix[f]) for f in formats}
    for f, p in paths.items():
        if p == out:
            raise InputError(f"--out {out}: its suffix is that of the --format {f} file; name the matrix file .txt")
        if p == mount_out:
            raise InputError(f"--mount-out {mount_out}: its suffix is that of the --format {f} file; name the mount matrix file .txt")
    return paths


def _check_output_names(out: Path, mount_out: Path | None) -> None:
    """A matrix file named for the other kind would be taken for it: refuse --out mount_from_camera.txt and --mount-out base_from_camera.txt."""
    if out.stem == "mount_from_camera":
        raise InputError(f"--out {out}: --out holds base_from_camera, so a file named mount_from_camera would be taken for the mount; name it base_from_camera.txt")
    if mount_out is not None and mount_out.stem == "base_from_camera":
        raise InputError(f"--mount-out {mount_out}: it holds mount_from_camera, so a file named base_from_camera would be taken for the camera pose; name it mount_from_camera.txt")


def _parse_formats(text: str | None) -> list[str]:
    if not text:
        return []
    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise InputError(f"--format {text!r}: unknown format {bad[0]!r}; expected a comma list of {', '.join(FORMATS)}")
    return list(dict.fromkeys(formats))


def _print_points(info: dict) -> None:
    """The ``points:`` line of a report's points fields (:meth:`calib.TouchedPoints.info`), and one line per group of columns read past."""
    print(f"points: {info['points_rows']} rows read, units {info['points_units']} ({info['points_units_how']}), {info['points_separator']}-separated"
          + (", decimal comma" if info["points_decimal_comma"] else "") + f", {info['points_ids']}")
    for note in info["points_notes"]:
        print(f"points: {note}")


def _print_calibration(report: dict, cloud_info: dict) -> None:
    print(f"verdict: {report['verdict']}" + (f" ({'; '.join(report['verdict_reasons'])})" if report["verdict_reasons"] else ""))
    if "points_rows" in report:
        _print_points(report)
    print(f"cloud: {cloud_info['cloud_points_read']} points read, {cloud_info['cloud_points_dropped']} NaN/zero dropped, units {cloud_info['cloud_units']} ({cloud_info['cloud_units_how']})"
          + (f", {cloud_info['roi_points']} inside the ROI" if "roi_points" in cloud_info else ""))
    corr = report["correspondence"]
    if corr["relabelled"]:
        print("touch order: rows reassigned from geometry: " + ", ".join(f"row {r['row']} is vertex {r['found']} (declared {r['declared']})" for r in corr["relabelled"]))
    else:
        print("touch order: as declared")
    for e in report["excluded"]:
        print(f"excluded: vertex {e['vertex']} (row {e['row']}): {e['reason']}")
    for lv in report["lost_vertices"]:
        print(f"lost: vertex {lv['vertex']}: {lv['reason']}")
    print(f"vertices used: {report['vertices_used']}, residual RMS {report['vertex_rms_mm']:.4f} mm, max {report['vertex_max_mm']:.4f} mm"
          + (f", outlier limit {report['outlier_threshold_mm']:.3f} mm" if report.get("outlier_threshold_mm") is not None else ""))
    print(f"{'vertex':>6} {'row':>4} {'residual_mm':>12} {'loo_mm':>9} {'condition':>10}  derived faces")
    for v in report["vertices"]:
        print(f"{v['id']:>6} {v['row']:>4} {v['residual_mm']:>12.4f} {v['loo_residual_mm']:>9.4f} {v['condition']:>10.3f}  {', '.join(v['derived_faces']) or '-'}")
    print(f"{'face':>8} {'inliers':>8} {'rms_mm':>8}  derived from")
    for f in report["faces"]:
        print(f"{f['name']:>8} {f['inliers']:>8} {'-' if f['rms_mm'] is None else format(f['rms_mm'], '.4f'):>8}  {', '.join(f['derived_from']) or '-'}")
    u = report["uncertainty"]
    if u:
        print(f"uncertainty (from the residuals, sigma {u['sigma_per_axis_mm']:.4f} mm per axis): rotation {u['rotation_sigma_deg']:.4f} deg, "
              f"camera origin {u['translation_sigma_mm']:.4f} mm; a point {u['working_distance_mm']:.0f} mm along the optical axis: "
              f"{u['predicted_error_at_working_distance_mm']:.4f} mm RMS, 95 % within {u['predicted_error_bound95_at_working_distance_mm']:.4f} mm")
        _print_prior(u)


def _print_prior(u: dict) -> None:
    """How the uncertainty's prior was arrived at: stated, widened (why), and what it assumes."""
    prior = u["capture_prior"]
    if not any(prior.values()):
        print("  (residuals only: blind to the camera's per-capture errors; state them with --camera-model, or --camera-rotation-sigma-deg, "
              "--camera-translation-sigma-mm, --camera-scale-sigma-ppm)")
    else:
        local = prior.get("local_rotation_sigma_deg") or 0.0
        turn = f", the scene's own turn {local:.4g} deg (a fused cloud's)" if local else ""
        print(f"  (with the camera's per-capture errors: rotation {prior['rotation_sigma_deg']:.4g} deg, shift {prior['translation_sigma_mm']:.4g} mm, "
              f"scale {prior['scale_sigma_ppm']:.4g} ppm{turn}; residuals alone: {u['predicted_error_from_residuals_alone_mm']:.4f} mm)")
    terms = u.get("terms_at_working_distance_rms_mm")
    if terms:
        print("  terms at that point (RMS): " + ", ".join(f"{k.replace('_', ' ')} {v:.4f} mm" for k, v in terms.items())
              + f"; the largest: {u['dominant_term'].replace('_', ' ')}")
        print(f"  the arm's absolute accuracy in it: {u['robot_accuracy_sigma_mm']:.3g} mm per axis; without it, 95 % within "
              f"{u['predicted_error_bound95_without_arm_mm']:.4f} mm")
    for c in u.get("scale_checks", []):
        print(f"  scale against the target: {c['scale_error_ppm']:+.0f} ppm (+-{c['sigma_ppm']:.0f}, {c['vertices']} vertices on measured faces)"
              + (f", stated trueness +-{c['stated_trueness_ppm']:.0f} ppm" if c["stated_trueness_ppm"] is not None else "")
              + (" (corrected, --fit-scale)" if c["corrected"] else ""))
    if u.get("cloud_noise_over_datasheet") is not None:
        print(f"  the cloud's faces: fit residuals {u['cloud_noise_over_datasheet']:.2f} x the datasheet's point noise")
    for why in u.get("prior_inflation_reasons", []):
        print(f"  widened: {why}")
    for a in u.get("assumptions", []):
        print(f"  assumes: {a}")


def _print_mounted(report: dict) -> None:
    """The several-captures part of a forearm calibration's printout."""
    print(f"verdict: {report['verdict']}" + (f" ({'; '.join(report['verdict_reasons'])})" if report["verdict_reasons"] else ""))
    if "points_rows" in report:
        _print_points(report)
    print(f"captures: {report['captures_used']} of {report['captures_given']} used" + (f", fit {report['stacked_fit']}" if report.get("stacked_fit") else "") +
          (f", bad-capture limit {report['capture_threshold_mm']:.3f} mm" if report.get("capture_threshold_mm") is not None else ""))
    print(f"{'capture':>7} {'used':>4} {'vertices':>8} {'residual_mm':>11} {'loco_mm':>8} {'own_dev_mm':>10} {'own_dev_deg':>11}  cloud")
    for c in report["captures"]:
        def f(v, spec):
            return "-" if v is None else format(v, spec)
        print(f"{c['capture']:>7} {'yes' if c['used'] else 'no':>4} {c['vertices']:>8} {f(c['residual_rms_mm'], '.4f'):>11} {f(c['loco_rms_mm'], '.4f'):>8} "
              f"{f(c['own_deviation_working_point_mm'], '.4f'):>10} {f(c['own_deviation_rotation_deg'], '.4f'):>11}  {c['name']}" + (f"  ({c['reason']})" if c["reason"] else ""))
    s = report["spread"]
    if s["working_point_sd_mm"] is not None:
        print(f"spread of the captures' own estimates at {report['working_distance_mm']:.0f} mm along the optical axis: sd {s['working_point_sd_mm']:.4f} mm, "
              f"standard error of their mean {s['working_point_se_mm']:.4f} mm; rotation RMS {s['rotation_rms_deg']:.4f} deg")
    for e in report["excluded"]:
        print(f"excluded: vertex {e['vertex']} (row {e['row']}): {e['reason']}")
    print(f"touches used: {len(report['touches'])}, stacked residual RMS {report['vertex_rms_mm']:.4f} mm, max {report['vertex_max_mm']:.4f} mm")
    u = report["uncertainty"]
    print(f"uncertainty at capture 1's pose (sigma {u['sigma_per_axis_mm']:.4f} mm per axis): rotation {u['rotation_sigma_deg']:.4f} deg, "
          f"camera origin {u['translation_sigma_mm']:.4f} mm; a point {u['working_distance_mm']:.0f} mm along the optical axis: "
          f"{u['predicted_error_at_working_distance_mm']:.4f} mm RMS, 95 % within {u['predicted_error_bound95_at_working_distance_mm']:.4f} mm")
    _print_prior(u)


def _run_calibrate(args: argparse.Namespace) -> int:
    from ..pipeline import calibrate_mounted_files
    from ..arm import parse_joints
    from ._arm import arm_from_args, joints_from_args, mount_check_from_args
    from ..arm import write_mount_matrix
    from ..exports import write_easy_handeye_yaml, write_transform_json, write_urdf_snippet

    forearm = bool(args.joints or args.captures)
    if args.cloud and args.captures:
        raise InputError("give --cloud (one capture) or --captures (a file of several), not both")
    if not args.cloud and not args.captures:
        raise InputError("missing the capture: give --cloud FILE, or --captures CSV with --robot")
    if forearm and not args.robot:
        raise InputError(f"{'--joints' if args.joints else '--captures'} needs --robot (a robot name or its URDF), to map the joints to the camera's mount")
    if args.robot and not forearm:
        raise InputError("--robot needs --joints (the capture pose's joint angles) or --captures")
    if args.joints and args.captures:
        raise InputError("--joints is for one --cloud; a --captures file carries each capture's joints")
    if args.mount_out and not forearm:
        raise InputError("--mount-out needs the capture joints: give --robot and --joints (or --captures)")
    if args.nominal_mount and not forearm:
        raise InputError("--nominal-mount checks mount_from_camera, which needs the capture joints: give --robot and --joints (or --captures)")
    out = Path(args.out)
    mount_out = Path(args.mount_out) if args.mount_out else None
    _check_output_names(out, mount_out)
    check_output(out, args.force, "matrix file")
    formats = _parse_formats(args.format)
    format_paths = _format_paths(out, formats, mount_out=mount_out, forearm=forearm)
    outputs = [(Path(args.report), "report file")] if args.report else []
    outputs += [(Path(args.mount_out), "mount matrix file")] if args.mount_out else []
    outputs += [(p, f"{f} file") for f, p in format_paths.items()]
    for p, what in outputs:
        check_output(p, args.force, what)
        if p == out or sum(q == p for q, _ in outputs) > 1:
            raise InputError(f"{what} {p}: the same file as another output")
    thresholds = _thresholds(args)
    target = load_target(args.target)
    vertex_ids = parse_vertex_ids(args.vertex_ids, target) if args.vertex_ids else None
    detection = _detection_options(args)
    mount = None
    if forearm:
        arm = arm_from_args(args)
        mount_link = args.mount_link or arm.default_mount_link(args.camera_link)
        nominal_mount, mount_tolerance = mount_check_from_args(args)
        joints_line_in = None
        if args.joints:
            # The joint limits are checked with the other readings of the numbers, against the nominal mount.
            given, _, convention, unit = joints_from_args(args, arm, args.joints, check_limits=False)
            captures = [(args.cloud, given)]
            if any(parse_joints(args.joints)[1:]):
                joints_line_in = args.joints
        else:
            captures, convention, unit = args.captures, args.joint_convention, args.joint_units
        if args.roi and args.captures:
            raise InputError("--roi crops one --cloud; crop each capture's cloud before listing it in --captures")
        touched = load_touched(args.points, target=target, vertex_ids=vertex_ids)
        mounted = calibrate_mounted_files(touched, captures, arm=arm, mount_link=mount_link, camera_link=args.camera_link, convention=convention, unit=unit,
                                          target=target, seed=args.seed, cloud_units=args.cloud_units, intrinsics=args.intrinsics, vertex_ids=vertex_ids,
                                          options=_solve_options(args, None), detection=detection, thresholds=thresholds, roi_m=_parse_roi(args.roi),
                                          nominal_mount=nominal_mount, mount_tolerance=mount_tolerance, joints_line_in=joints_line_in)
        report, base_from_camera, mount = touched.info() | mounted.report, mounted.base_from_camera, mounted.mount_from_camera
        if mounted.single is not None:
            cal = mounted.single.calibration
            _print_calibration(report, mounted.single.cloud.info())
            excluded = [(e.vertex, e.row, e.reason) for e in cal.excluded]
            lost = list(cal.lost)
            relabelled = cal.assignment is not None and cal.assignment.relabelled
        else:
            _print_mounted(report)
            excluded = [(e["vertex"], e["row"], e["reason"]) for e in report["excluded"]]
            lost = []
            relabelled = bool(mounted.mounted.assignment.relabelled)
            for w in report["warnings"]:
                _warn("calibrate", w)
            for c in report["captures"]:
                if not c["used"]:
                    _warn("calibrate", f"capture {c['capture']} ({c['name']}) excluded: {c['reason']}")
        q = report["capture_joints"]
        print(f"capture joints ({q['convention']}, {q['unit']}): " + "; ".join(", ".join(f"{v:g}" for v in row) for row in q["as_given"]))
        nominal = report["nominal_mount_check"]
        if nominal["done"]:
            print(f"mount_from_camera vs the nominal mount ({nominal['nominal']}): {nominal['distance_mm']:.2f} mm / {nominal['angle_deg']:.3f} deg, "
                  f"{'within' if nominal['within'] else 'beyond'} the tolerance {nominal['tolerance_mm']:g} mm / {nominal['tolerance_deg']:g} deg")
        else:
            _warn("calibrate", f"mount not checked against a nominal one: {nominal['reason']}")
    else:
        # The touches are read and checked before the cloud, so that a bad points file fails before the long read.
        result = calibrate_files(args.points, args.cloud, target=target, seed=args.seed, cloud_units=args.cloud_units, intrinsics=args.intrinsics,
                                 roi_m=_parse_roi(args.roi), vertex_ids=vertex_ids, options=_solve_options(args, None), detection=detection, thresholds=thresholds)
        cal, report, base_from_camera = result.calibration, result.report, result.calibration.base_from_camera
        _print_calibration(report, result.cloud.info())
        excluded = [(e.vertex, e.row, e.reason) for e in cal.excluded]
        lost = list(cal.lost)
        relabelled = cal.assignment is not None and cal.assignment.relabelled
    for vertex, row, reason in excluded:
        _warn("calibrate", f"touch of vertex {vertex} (row {row} of {args.points}) excluded: {reason}")
    if relabelled:
        _warn("calibrate", f"points file {args.points} is not in the declared order; the correspondence was recovered from geometry (see 'touch order')")
    for v, why in lost:
        _warn("calibrate", f"vertex {v} left out: {why}")
    u = report.get("uncertainty") or {}
    doubt = camera_model_doubt(u.get("cloud_noise_over_datasheet"), args.camera_model) if args.camera_model else None
    if doubt:
        _warn("calibrate", doubt)
    if report["verdict"] == "fail":
        raise VerdictFailed(_verdict_failed_text(report["verdict_reasons"]))
    if not forearm:
        print("note: the camera rides on the forearm, so this base_from_camera holds at the capture pose only; "
              "give --robot and --joints (the capture pose) for mount_from_camera, which holds at every pose")
    # Write the report and the extra formats first, the matrix last: a matrix file exists only if everything was written.
    if args.report:
        write_json(args.report, report)
    if forearm:
        q = report["capture_joints"]
        joints_note = f"capture joints read as {q['convention']} angles in {q['unit']}"
        _write_mount_formats(format_paths, mount, arm=arm, mount_link=mount_link, camera_link=args.camera_link, joints={"convention": q["convention"], "unit": q["unit"]})
        if args.mount_out:
            write_mount_matrix(args.mount_out, mount, mount_link=mount_link, camera_link=args.camera_link, robot=f"{arm.name} ({arm.source})",
                               comment=f"from {args.points} and {args.cloud or args.captures}, seed {args.seed}, verdict {report['verdict']}\n{joints_note}", program=PROGRAM_CALIBRATE)
    else:
        frames = {"parent_frame": args.parent_frame, "child_frame": args.child_frame}
        writers = {"json": write_transform_json, "yaml": write_easy_handeye_yaml, "urdf": write_urdf_snippet}
        for f, p in format_paths.items():
            writers[f](p, base_from_camera, **frames, capture_pose_only=True, program=PROGRAM_CALIBRATE)
    source = f"{args.points} and {args.cloud or args.captures}"
    if forearm:
        q = report["capture_joints"]
        valid_at = f"the capture joints {', '.join(f'{v:g}' for v in q['as_given'][0])} ({q['convention']}, {q['unit']}) of {arm.name} only"
    else:
        valid_at = "the capture pose only (the camera rides the forearm; its joints were not given)"
    write_matrix(out, base_from_camera, program=PROGRAM_CALIBRATE, entries=[("valid at", valid_at)],
                 comment=f"from {source}, seed {args.seed}, verdict {report['verdict']}")
    held = "mount_from_camera" if forearm else "base_from_camera"
    print(f"base_from_camera written to {out} (translation in mm)" + (f", mount_from_camera ({mount_link} -> {args.camera_link}) to {args.mount_out}" if args.mount_out else "")
          + (f"; {held} exported to {', '.join(str(p) for p in format_paths.values())}" if format_paths else ""))
    if report["verdict"] == "poor":
        _warn("calibrate", f"verdict poor ({'; '.join(report['verdict_reasons'])}); the matrix was written, check the setup before relying on it")
        return EXIT_POOR
    return EXIT_OK


def _write_mount_formats(format_paths: dict, mount_from_camera, *, arm, mount_link: str, camera_link: str, joints: dict | None = None) -> None:
    """The --format files of a forearm calibration: mount_from_camera with the mount link as parent, and how the capture joints were read
    (``joints``: convention and unit; a ``capture_joints`` entry of the JSON, a comment line of the YAML and URDF)."""
    from ..exports import write_mount_easy_handeye_yaml, write_mount_transform_json, write_mount_urdf_snippet

    writers = {"json": write_mount_transform_json, "yaml": write_mount_easy_handeye_yaml, "urdf": write_mount_urdf_snippet}
    replaces, _ = arm.parent_joint(camera_link)
    for f, p in format_paths.items():
        extra = {}
        if joints:
            extra = ({"extra": {"capture_joints": dict(joints)}} if f == "json" else
                     {"note": f"calibrated from capture joints read as {joints['convention']} angles in {joints['unit']}"})
        writers[f](p, mount_from_camera, mount_link=mount_link, child_frame=camera_link, replaces_joint=replaces, program=PROGRAM_CALIBRATE, **extra)


# ----------------------------------------------------------------- verify


def _run_verify(args: argparse.Namespace) -> int:
    if args.report:
        check_output(Path(args.report), args.force, "report file")
    thresholds = _thresholds(args)
    if bool(args.matrix) == bool(args.mount):
        raise InputError("give --matrix (base_from_camera at this capture's pose) or --mount with --robot and --joints (a forearm calibration), one of them")
    if args.matrix:
        if args.robot or args.joints:
            raise InputError("--robot and --joints go with --mount; a --matrix holds at its own capture pose only")
        matrix_file = read_matrix_option(args.matrix, kind="base_from_camera", option="--matrix", command="verify")
        base_from_camera = matrix_file.matrix
        pose_info = {"matrix_file": str(args.matrix), "matrix_kind": matrix_file.kind_report("base_from_camera", "--matrix")}
    else:
        from ._arm import base_from_camera_at

        base_from_camera, pose_info = base_from_camera_at(args, command="verify")
    target, points, _, touched, declared, cloud = _read_inputs(args)
    cloud_info = cloud.info()
    located = locate_in_cloud(cloud, target=target, rng=np.random.default_rng(args.seed), detection=_detection_options(args), intrinsics=args.intrinsics,
                               estimator=args.estimator)
    assignment = assign_vertices(touched, declared, target)
    vertices = located.vertices_camera
    rows = []
    for r, vid in enumerate(assignment.vertex_of_row, start=1):
        if vid == 0:
            rows.append({"row": r, "vertex": int(declared[r - 1]), "distance_mm": None, "note": f"no vertex of the target within {ASSIGN_TOL_M * 1e3:.0f} mm of this touch"})
        elif not np.isfinite(vertices[vid - 1, 0]):
            rows.append({"row": r, "vertex": int(vid), "distance_mm": None, "note": "vertex not determined by the cloud (faces missing)"})
        else:
            mapped = apply_transform(base_from_camera, vertices[vid - 1:vid])[0]
            d = touched[r - 1] - mapped
            rows.append({"row": r, "vertex": int(vid), "distance_mm": float(np.linalg.norm(d) * 1e3), "delta_xyz_mm": (d * 1e3).tolist(),
                         "note": "" if vid == declared[r - 1] else f"declared vertex {declared[r - 1]}"})
    measured = np.array([x["distance_mm"] for x in rows if x["distance_mm"] is not None], float) * 1e-3
    if len(measured) < 3:
        raise CalibrationError(f"only {len(measured)} touched vertices could be compared with cloud {args.cloud}; a verification needs at least 3")
    rms, mx = float(np.sqrt(np.mean(measured**2))), float(measured.max())
    verdict, reasons = verdict_of(rms, mx, thresholds)
    report = {"verdict": verdict, "verdict_reasons": reasons, **pose_info, "points_file": str(args.points), "cloud_file": str(args.cloud),
              "distance_rms_mm": rms * 1e3, "distance_max_mm": mx * 1e3, "points": rows, "units": {"distances": "mm"}, **points.info(), **cloud_info,
              "thresholds_mm": {k[:-2]: v * 1e3 for k, v in vars(thresholds).items()}}
    what = args.matrix or f"{args.mount} at joints {args.joints}"
    print(f"verify {what}: verdict {verdict}" + (f" ({'; '.join(reasons)})" if reasons else ""))
    _print_points(points.info())
    print(f"cloud: units {cloud_info['cloud_units']} ({cloud_info['cloud_units_how']})")
    print(f"{len(measured)} touched vertices compared: distance RMS {rms * 1e3:.4f} mm, max {mx * 1e3:.4f} mm")
    print(f"{'vertex':>6} {'row':>4} {'distance_mm':>12}  note")
    for x in rows:
        print(f"{x['vertex']:>6} {x['row']:>4} {'-' if x['distance_mm'] is None else format(x['distance_mm'], '.4f'):>12}  {x['note']}")
    if args.report:
        write_json(args.report, report)
    if verdict == "fail":
        hint = _unchecked_hint(pose_info["matrix_kind"], "--matrix") if args.matrix else _unchecked_hint(pose_info["mount_kind"], "--mount")
        print(f"cubecal verify: error: the touches disagree with {what} ({'; '.join(reasons)}){hint}", file=sys.stderr)
        return EXIT_FAIL
    if verdict == "poor":
        _warn("verify", f"verdict poor ({'; '.join(reasons)})")
        return EXIT_POOR
    return EXIT_OK


# ----------------------------------------------------------------- transform

_POINT_SUFFIXES = (".txt", ".csv")
_CLOUD_OUT_SUFFIXES = (".ply", ".pcd", ".npy", ".xyz")


def _run_transform(args: argparse.Namespace) -> int:
    from ..io import write_points
    from ..o3d_loader import o3d

    src, dst = Path(args.input), Path(args.output)
    check_output(dst, args.force, "output")
    if src.resolve() == dst.resolve():
        raise InputError(f"output {dst}: the same file as the input; write to a new file")
    base_from_camera = read_matrix_option(args.matrix, kind="base_from_camera", option="--matrix", command="transform").matrix
    out_from_in = invert_transform(base_from_camera) if args.inverse else base_from_camera
    frames = ("base", "camera optical") if args.inverse else ("camera optical", "base")
    if src.suffix.lower() in _POINT_SUFFIXES:
        if dst.suffix.lower() not in _POINT_SUFFIXES:
            raise InputError(f"output {dst}: a points file is written as .txt or .csv, got {dst.suffix!r}")
        table = load_points_table(src)
        mapped = apply_transform(out_from_in, table.points_m)
        title = ("points in the camera optical frame (x right, y down, z forward), mapped from the robot base frame" if args.inverse
                 else "points in the robot base frame, mapped from the camera optical frame (x right, y down, z forward)")
        write_points(dst, mapped, title=title, units=table.units, comment=f"{src} mapped {frames[0]} -> {frames[1]} by {args.matrix}" + (" (inverse)" if args.inverse else ""))
        print(f"{len(mapped)} points mapped {frames[0]} -> {frames[1]}, written to {dst} ({table.units})")
        return EXIT_OK
    if dst.suffix.lower() not in _CLOUD_OUT_SUFFIXES:
        raise InputError(f"output {dst}: unknown cloud format {dst.suffix!r}; expected one of {', '.join(_CLOUD_OUT_SUFFIXES)}")
    data = read_cloud_file(src, intrinsics=args.intrinsics)
    if args.cloud_units != "auto":
        units = args.cloud_units
    elif data.units is not None:
        units = data.units
    else:
        units, _ = detect_cloud_units(data.points, target_size_m=load_target().size_m())
    scale = LENGTH_UNITS[units]
    in_to_out = out_from_in.copy()
    in_to_out[:3, 3] /= scale  # the cloud stays in its own unit
    keep_attributes = data.format in ("ply", "pcd") and dst.suffix.lower() in (".ply", ".pcd")
    from ..io import atomic_write

    if keep_attributes:
        pcd = o3d.io.read_point_cloud(str(src), remove_nan_points=True, remove_infinite_points=True)
        pcd.transform(in_to_out)  # rotates normals too; colours stay

        def write(tmp: Path) -> None:
            if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
                raise InputError(f"output {dst}: could not be written")

        atomic_write(dst, write)
        n = len(pcd.points)
    else:
        mapped = apply_transform(in_to_out, data.points)
        n = len(mapped)
        if dst.suffix.lower() == ".npy":
            atomic_write(dst, lambda tmp: np.save(tmp, mapped))
        elif dst.suffix.lower() == ".xyz":
            atomic_write(dst, lambda tmp: np.savetxt(tmp, mapped, fmt="%.9g", header=f"units: {units}; {frames[1]} frame", comments="# "))
        else:
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(mapped))

            def write(tmp: Path) -> None:
                if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
                    raise InputError(f"output {dst}: could not be written")

            atomic_write(dst, write)
    print(f"{n} cloud points mapped {frames[0]} -> {frames[1]} ({units}), written to {dst}")
    return EXIT_OK


# ----------------------------------------------------------------- argument parsers


class _DeprecatedAlias(argparse.Action):
    """An old option name kept working, with a warning naming the new one."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog}: warning: {option_string} is deprecated; use --{self.dest.replace('_', '-')}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def _add_common(p: argparse.ArgumentParser, *, uncertainty: bool = True, captures_help: str | None = None, inputs_required: bool = True,
                points_help: str = "touched vertices in the robot base frame: 'x y z' or 'id x y z' per line, spaces or commas (mm unless '# units: m')",
                cloud_help: str = "point cloud in the camera optical frame: PLY, PCD, XYZ/PTS/CSV text, NPY, or a 16-bit depth PNG with --intrinsics") -> None:
    """The options calibrate, verify and check share. ``captures_help``: ``--captures`` too, one of it and ``--cloud`` required (calibrate).
    ``inputs_required=False``: ``--points`` and ``--cloud`` are checked by the command (check, whose report may name the points)."""
    p.add_argument("--points", required=inputs_required, help=points_help)
    capture = p.add_mutually_exclusive_group(required=True) if captures_help else p
    if captures_help:
        capture.add_argument("--captures", help=captures_help)
    capture.add_argument("--cloud", required=inputs_required and not captures_help, help=cloud_help)
    p.add_argument("--intrinsics", help="intrinsics JSON of a depth PNG (fx, fy, cx, cy, width, height, depth_scale); default: the PNG's name with .json")
    p.add_argument("--cloud-units", choices=("auto", "m", "mm"), default="auto", help="unit of the cloud's coordinates (default auto: detected from the target's size and the camera's range)")
    p.add_argument("--roi", help="keep only the cloud inside x0,x1,y0,y1,z0,z1 (camera optical frame, metres); optional")
    p.add_argument("--vertex-ids", help="which vertex each row is, when fewer than all were touched: a comma list like 1,2,5 or ranges 1-9 (default: rows are vertices 1..15 in touch order)")
    p.add_argument("--seed", type=int, default=0, help="seed of the RANSAC sampling (default 0)")
    p.add_argument("--ransac", choices=RANSAC_BACKENDS, default="numpy",
                   help="RANSAC backend: numpy (default, the faster here) or open3d (Open3D's segment_plane); both reproducible from --seed")
    p.add_argument("--planes", choices=DETECTORS, default="ransac",
                   help="plane detector: ransac (default, the paper's), hough (randomized 3-D Hough transform, ball accumulator) or "
                        "patches (Open3D's robust planar patches); all feed the same labelling and refits")
    p.add_argument("--table-candidates", type=int, default=1,
                   help="planes, largest first, that may be the table: 1 (default) takes the cloud's dominant plane; 3 passes over a wall "
                        "(or another plane) larger than the table in the view when nothing of the target's size stands on it "
                        "(README 'Calibrating a real cell')")
    p.add_argument("--target", help="target description JSON (default: the three-cube target, calib/targets/three_cubes.json)")
    p.add_argument("--estimator", choices=ESTIMATORS, default=DEFAULT_ESTIMATOR,
                   help="how the vertices are found: model (default: the target's pose fitted jointly to every face's points) or intersect "
                        "(the paper's: each face's plane alone, vertices by intersection); README 'Two estimators and the physical limit'")
    p.add_argument("--report", help="JSON report to write")
    p.add_argument("--min-vertices", type=int, default=9, help="fewest vertices the result may rest on (default 9, the paper's recommendation)")
    if uncertainty:  # the predicted error: calibrate only (verify does not estimate a transform)
        p.add_argument("--working-distance-mm", type=float, help="where along the camera's optical axis to predict the error (default: the target's depth)")
        p.add_argument("--camera-model", choices=sorted(CAMERA_MODELS),
                       help="the camera's datasheet (README, 'Camera models'): presets the per-capture sigmas below, and the point noise the cloud is checked against")
        p.add_argument("--camera-rotation-sigma-deg", type=float, help="the camera's per-capture rotation error, per axis (its datasheet trueness; default: the --camera-model's, else 0)")
        p.add_argument("--camera-translation-sigma-mm", type=float, help="the camera's per-capture shift, per axis (default: the --camera-model's, else 0)")
        p.add_argument("--camera-scale-sigma-ppm", type=float, help="the camera's per-capture scale error (default: the --camera-model's, else 0)")
        p.add_argument("--arm-kinematics", choices=ARM_KINEMATICS, default="uncalibrated",
                       help="whether the arm's kinematic parameters were calibrated (a maker's option or a laser-tracker calibration): sets the "
                            "arm's absolute accuracy in the bound to its class value, " + ", ".join(f"{k} {v * 1e3:g} mm" for k, v in ARM_ACCURACY_CLASSES_M.items())
                            + " per axis (default uncalibrated)")
        p.add_argument("--robot-accuracy-mm", type=float, default=None,
                       help="the arm's absolute accuracy at the touches, per axis, as its calibration certificate states it: an error common to every "
                            "touch, which no residual shows (default: --arm-kinematics's class value; 0 states an exact arm)")
        p.add_argument("--fit-scale", action="store_true",
                       help="correct each cloud's scale by the one measured against the target's known size before the fit (a camera whose scale "
                            "has drifted); the report says by how much. Without it the scale is measured and checked against --camera-model's trueness")
        p.set_defaults(uncertainty_options=True)
    else:
        p.set_defaults(uncertainty_options=False, fit_scale=False, robot_accuracy_mm=None, arm_kinematics="uncalibrated", working_distance_mm=None, camera_model=None, camera_rotation_sigma_deg=None, camera_translation_sigma_mm=None, camera_scale_sigma_ppm=None)
    v = VerdictThresholds()
    p.add_argument("--ok-rms-mm", type=float, default=v.ok_rms_m * 1e3, help=f"verdict ok up to this residual RMS (default {v.ok_rms_m * 1e3:g})")
    p.add_argument("--ok-max-mm", type=float, default=v.ok_max_m * 1e3, help=f"verdict ok up to this largest residual (default {v.ok_max_m * 1e3:g})")
    p.add_argument("--poor-rms-mm", type=float, default=v.poor_rms_m * 1e3, help=f"verdict poor up to this residual RMS, fail beyond (default {v.poor_rms_m * 1e3:g})")
    p.add_argument("--poor-max-mm", type=float, default=v.poor_max_m * 1e3, help=f"verdict poor up to this largest residual, fail beyond (default {v.poor_max_m * 1e3:g})")
    p.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)


def add_calibrate_command(sub: "argparse._SubParsersAction", *, robot_resolver=None) -> None:
    from ._arm import add_arm_options, add_mount_check_options

    p = sub.add_parser(
        "calibrate",
        help="calibrate camera -> robot base from a points file and a cloud (the real-data path)",
        description="Run the paper's method on files: RANSAC planes in the cloud, labelled faces, vertices by plane intersection, the touch "
        "correspondence from geometry, bad touches by leave-one-out residuals, and the rigid transform by SVD. Writes base_from_camera "
        "(4x4, translation in mm), which holds at the capture pose. With --robot and --joints (or --captures, several captures at their joints) "
        "also mount_from_camera, the camera on its forearm link, which holds at every pose (--mount-out). "
        "Exit 0 ok, 1 poor (written, with a warning), 2 fail or bad input (nothing written).",
    )
    _add_common(p, captures_help="several captures of the unmoved target instead of --cloud: a CSV with a header cloud,j1,...,j6 and one row per capture "
                                 "(the cloud's path relative to the CSV, then the joints); needs --robot")
    p.add_argument("--stacked-fit", choices=STACKED_FITS, default=DEFAULT_STACKED_FIT,
                   help="with --captures: auto (default: gls for a fused camera model such as the Kinect's, kabsch for a single shot such as the "
                        "Zivid's), kabsch (the stacked pairs as one rigid registration) or gls (each capture's own camera error estimated too, under "
                        "the camera's per-capture prior)")
    add_arm_options(p, joints_help="the capture pose's joint angles, J1,...,J6 (or a file of them), in --joint-convention and --joint-units; with --robot, "
                                   "the calibration also gives mount_from_camera", resolver=robot_resolver)
    add_mount_check_options(p)
    p.add_argument("--out", required=True, help="matrix file to write (base_from_camera at the (first) capture pose, translation in mm)")
    p.add_argument("--mount-out", help="matrix file to write mount_from_camera to (camera optical frame -> the mount link, translation in mm); needs --joints or --captures")
    p.add_argument("--format", help="also write: comma list of json (ROS tf2 / static_transform_publisher), yaml (easy_handeye), urdf (<joint> snippet), named for what they hold: "
                                    "without joints base_from_camera, beside --out with its name; with joints mount_from_camera with the mount link as parent, "
                                    "beside --mount-out with its name (or mount_from_camera.json ... beside --out)")
    p.add_argument("--parent-frame", default="base", help="parent frame name in the json/yaml/urdf files without joints (default base)")
    p.add_argument("--child-frame", default="camera_optical", help="child frame name in the json/yaml/urdf files without joints (default camera_optical)")
    p.add_argument("--strict-order", action="store_true", help="refuse, rather than reorder, points touched out of the declared order")
    p.add_argument("--max-excluded", type=int, default=2, help="most bad touches excluded before refusing (default 2)")
    p.add_argument("--outlier-mm", type=float, default=0.5, help="a touch is bad when its leave-one-out residual exceeds the larger of this and 5 sigma (default 0.5)")
    p.set_defaults(func=_run_calibrate)


def add_calibrator_commands(sub: "argparse._SubParsersAction", *, robot_resolver=None) -> None:
    """The calibrator's subcommands on ``sub``: calibrate, verify, camera-pose and transform (``calib.cli`` adds check after them).

    ``robot_resolver``: a callable from a robot name to its URDF path, for ``--robot NAME`` (without it, ``--robot``
    takes URDF paths only).
    """
    from ._arm import add_arm_options, add_camera_pose_command

    add_calibrate_command(sub, robot_resolver=robot_resolver)
    p = sub.add_parser("verify", help="touch test: compare touched vertices with a capture mapped by an existing calibration",
                       description="Locate the target's vertices in the cloud, map them to the base frame with --matrix (base_from_camera at the capture pose), "
                       "or with --mount and the capture's --joints (a forearm calibration at a new pose), and report the distance to each "
                       "touched vertex, without recalibrating. Exit 0 ok, 1 poor, 2 fail or bad input.")
    calibration = p.add_mutually_exclusive_group(required=True)
    calibration.add_argument("--matrix", help="matrix file base_from_camera (translation in mm), valid at this capture's pose; a file of another kind is refused")
    calibration.add_argument("--mount", help="matrix file mount_from_camera (cubecal calibrate --mount-out), with --robot and --joints of this capture; a file of another kind is refused")
    _add_common(p, uncertainty=False)
    add_arm_options(p, joints_help="this capture's joint angles, J1,...,J6 (or a file of them), with --mount", resolver=robot_resolver)
    p.set_defaults(func=_run_verify)
    add_camera_pose_command(sub, resolver=robot_resolver)
    t = sub.add_parser("transform", help="apply a calibration to points or a cloud (camera -> base, or --inverse)",
                       description="Map a points file (.txt/.csv, its unit kept) or a cloud (PLY/PCD keep colours and normals; XYZ, NPY, depth PNG) "
                       "from the camera optical frame to the robot base frame with base_from_camera, or back with --inverse.")
    t.add_argument("--matrix", required=True, help="matrix file base_from_camera (translation in mm); a file of another kind is refused")
    t.add_argument("input", help="points file (.txt, .csv) or cloud (.ply, .pcd, .xyz, .pts, .npy, .png)")
    t.add_argument("output", help="file to write: .txt/.csv for points; .ply, .pcd, .npy or .xyz for clouds")
    t.add_argument("--inverse", action="store_true", help="map base -> camera optical instead")
    t.add_argument("--cloud-units", choices=("auto", "m", "mm"), default="auto", help="unit of a cloud's coordinates (default auto); points files state theirs")
    t.add_argument("--units", dest="cloud_units", choices=("auto", "m", "mm"), default=argparse.SUPPRESS, action=_DeprecatedAlias, help=argparse.SUPPRESS)  # the old name
    t.add_argument("--intrinsics", help="intrinsics JSON of a depth PNG input")
    t.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)
    t.set_defaults(func=_run_transform)
