"""The ``cubecal`` command line: the twin (``demo``) and the calibrator (``calibrate``).

Bad input ends with one line on stderr and exit code 2; nothing partial is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import calib
from calib import DEFAULT_ESTIMATOR, DEFAULT_STACKED_FIT, ESTIMATORS, STACKED_FITS, CalibrationError, InputError
from calib.cli import FORCE_FILES_HELP, CommandParser, add_calibrator_commands, refusal_text

from ..twin.scan_frames import SCAN_FRAMES

#: --force of a command that writes a folder; ``what``: whose files it replaces.
FORCE_FOLDER_HELP = ("replace the files in --out that {what} wrote there, as its cubecal-manifest.json lists them; a file cubecal did not "
                     "write (or one changed since) is never replaced: with one there, the command refuses, --force or not")
#: What the calibrator-only install (``pip install cubecal``) runs; every other command needs ``cubecal[twin]``.
CALIBRATOR_COMMANDS = ("calibrate", "verify", "transform", "camera-pose", "target")
#: The twin's dependencies (pyproject.toml, extra ``twin``): distribution -> the module it must make importable
#: (None: data only; example-robot-data ships URDFs, no module).
TWIN_REQUIREMENTS = {"pybullet": "pybullet", "pin": "pinocchio", "example-robot-data": None, "rerun-sdk": "rerun", "tqdm": "tqdm",
                     "pyarrow": "pyarrow", "dask": "dask", "distributed": "distributed", "numba": "numba"}
#: The modules among them.
TWIN_MODULES = tuple(m for m in TWIN_REQUIREMENTS.values() if m is not None)


def missing_twin_dependencies() -> list[str]:
    """The distributions of the extra ``cubecal[twin]`` that are not installed here, or whose module cannot be imported
    (found from the installed metadata and the import system, without importing them)."""
    from importlib.metadata import PackageNotFoundError, distribution
    from importlib.util import find_spec

    def present(dist: str, module: str | None) -> bool:
        try:
            distribution(dist)
        except PackageNotFoundError:
            return False
        if module is None:
            return True
        if module in sys.modules:  # imported already, or blocked (None)
            return sys.modules[module] is not None
        return find_spec(module) is not None

    return sorted(dist for dist, module in TWIN_REQUIREMENTS.items() if not present(dist, module))


def resolve_robot_urdf(name: str) -> Path:
    """The URDF of a project robot, for the calibrator's ``--robot NAME``: the LR Mate's file without the twin, a zoo arm's with it.

    Raises
    ------
    calib.InputError
        An unknown robot, or a zoo arm without the twin's dependencies (the message says how to install them,
        or to pass the URDF's path).
    """
    from calib import InputError
    from robots import robot_urdf_path

    try:
        return robot_urdf_path(name)
    except ImportError:  # a zoo arm's URDF needs pinocchio and example-robot-data
        raise InputError(f"--robot {name!r}: not a URDF file; without the twin's dependencies ({', '.join(missing_twin_dependencies())} missing) the only robot "
                         "name known is lrmate200id (the zoo's ur3, ur5, ur10 need pip install 'cubecal[twin]'); or pass the arm's URDF path") from None
    except ValueError as exc:  # an unknown name: load_robot lists the known ones
        raise InputError(f"--robot {name!r}: not a URDF file nor a known robot ({str(exc).split(';', 1)[-1].strip()})") from None


def _progress(msg: str) -> None:
    print(f"[cubecal] {msg} ...", file=sys.stderr, flush=True)


def _robot_errors_from_args(args: argparse.Namespace):
    from ..cell.robot_errors import RobotErrorModel

    return RobotErrorModel.from_mm(touch_sigma_mm=args.touch_sigma_mm, repeatability_sigma_mm=args.repeatability_sigma_mm,
                                   absolute_accuracy=args.absolute_accuracy, tcp_error_mm=args.tcp_error_mm)


def _add_robot_error_options(parser: argparse.ArgumentParser) -> None:
    from ..cell.robot_errors import DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM, RobotErrorModel

    m = RobotErrorModel().as_mm()
    parser.add_argument("--touch-sigma-mm", type=float, default=DEFAULT_TOUCH_SIGMA_MM, help=f"operator's touch positioning error, per axis (default {DEFAULT_TOUCH_SIGMA_MM} mm)")
    parser.add_argument("--repeatability-sigma-mm", type=float, default=DEFAULT_REPEATABILITY_SIGMA_MM,
                        help=f"robot repeatability, per axis (default {DEFAULT_REPEATABILITY_SIGMA_MM:.4f} mm: the paper's 0.006 mm mean all-vs-all distance)")
    parser.add_argument("--absolute-accuracy", action="store_true",
                        help=f"the arm moves with perturbed kinematics (joint origins {m['link_sigma_mm']} mm, joint zeros {m['joint_zero_sigma_deg']} deg per axis) and reports with the nominal ones")
    parser.add_argument("--tcp-error-mm", type=float, default=0.0, help="the real tool tip is this far from the nominal tcp, in a random direction (default 0)")


def _run_demo(args: argparse.Namespace) -> int:
    from ..twin.metrics import pose_errors
    from ..twin.run import TwinConfig, run_twin

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"--out {out} exists and is not a folder")
    if not 1 <= args.captures <= 64:
        raise CalibrationError(f"--captures must lie in 1..64, got {args.captures}")
    if not 0 <= args.unseen_poses <= 64:
        raise CalibrationError(f"--unseen-poses must lie in 0..64, got {args.unseen_poses}")
    bump = None
    if args.bump_mm is not None or args.bump_deg is not None:
        import numpy as np

        from ..twin.bump import Bump

        size_mm, size_deg = args.bump_mm or 0.0, args.bump_deg or 0.0
        if not (np.isfinite(size_mm) and size_mm >= 0 and np.isfinite(size_deg) and size_deg >= 0):
            raise InputError(f"--bump-mm and --bump-deg must be numbers >= 0, got {args.bump_mm} and {args.bump_deg}")
        bump = Bump.drawn(size_mm, size_deg, np.random.default_rng([args.seed, 31]))  # directions drawn from the seed
    mine = ["points.txt", "cloud.ply", *(f"cloud_{k}.ply" for k in range(2, args.captures + 1)), "captures.csv", "base_from_camera.txt", "mount_from_camera.txt",
            "report.json", "recording.rrd", "summary.png", *(("check_cloud.ply", "check_joints.txt") if bump is not None else ())]
    if args.serve and args.spawn:
        raise InputError("--serve and --spawn both open a viewer; expected one of them")
    if args.recording_points is not None and args.recording_points < 100:
        raise InputError(f"--recording-points must be at least 100, got {args.recording_points}")
    config = TwinConfig(camera=args.camera, seed=args.seed, noise=not args.no_noise, robot_errors=_robot_errors_from_args(args), robot=args.robot,
                        captures=args.captures, unseen_poses=args.unseen_poses, target_path=args.target, estimator=args.estimator,
                        stacked_fit=args.stacked_fit, table_candidates=args.table_candidates, bump=bump)
    # A folder holding any file cubecal did not write (listed, hash matching, in its cubecal-manifest.json) is refused here, before any work.
    with calib.output_folder(out, command="cubecal demo", force=args.force, writes=tuple(mine)):
        if any((out / n).exists() for n in mine):
            print(f"[cubecal] replacing the previous demo's files in {out}", file=sys.stderr)
        t0 = time.perf_counter()
        result = run_twin(config, out_dir=out, record=True, progress=_progress, recording_points=args.recording_points)
    wall = time.perf_counter() - t0
    e = result.errors
    print(f"cubecal demo: {'' if config.robot == 'lrmate200id' else f'robot {config.robot}, '}camera {config.camera}, seed {config.seed}, "
          f"noise {'on' if config.noise else 'off'}, {len(result.capture.cloud_camera)} cloud points"
          + (f", {config.captures} captures ({result.mounted.n_used} used)" if result.mounted is not None else ""))
    print(f"  {'error against ground truth':<38} {'value':>12}")
    print(f"  {'rotation of base_from_camera (deg)':<38} {e['rotation_error_deg']:>12.6f}")
    print(f"  {'camera origin position (mm)':<38} {e['translation_error_mm']:>12.6f}")
    print(f"  {'mapping error at the target, max (mm)':<38} {e['target_mapping_error_max_mm']:>12.6f}")
    print(f"  {'mapping error, work volume RMS (mm)':<38} {e['work_volume_mapping_error_rms_mm']:>12.6f}")
    print(f"  {'vertex residual RMS (mm)':<38} {e['vertex_rms_mm']:>12.6f}")
    print(f"  {'vertex residual max (mm)':<38} {e['vertex_max_mm']:>12.6f}")
    print(f"  {'vertex detection error RMS (mm)':<38} {e['vertex_detection_error_rms_mm']:>12.6f}")
    mount = pose_errors(result.mount_from_camera_estimate, result.mount_from_camera_true)
    print(f"  {'mount_from_camera rotation (deg)':<38} {mount['rotation_deg']:>12.6f}")
    print(f"  {'mount_from_camera translation (mm)':<38} {mount['translation_mm']:>12.6f}")
    if config.unseen_poses:
        print(f"  {f'mapping error, {config.unseen_poses} unseen poses RMS (mm)':<38} {e['unseen_pose_mapping_error_rms_mm']:>12.6f}")
    if result.check is not None:
        import numpy as np

        c = result.check
        print(f"  the camera bumped on its mount by {c.bump.size_mm:g} mm and {c.bump.size_deg:g} deg (directions from the seed), then captured again: "
              + (f"the check says {c.drift.verdict}, shift at the working point {c.drift.working_point_shift_m * 1e3:.3f} mm (bound {c.drift.bound_working_point_m * 1e3:.3f} mm; "
                 f"true {np.linalg.norm(c.true_working_point_shift_mount_m) * 1e3:.3f} mm)" if c.drift is not None else f"the check was refused: {c.refusal}"))
    print(f"  wall time {wall:.2f} s (touch {result.timings_s['touch_s']:.2f}, capture {result.timings_s['capture_s']:.2f}, calibrate {result.timings_s['calibrate_s']:.2f})")
    print(f"  wrote {', '.join(n for n in mine if (out / n).exists())} to {out}")
    if args.serve:
        from .view import serve_recording

        return serve_recording(out / "recording.rrd", web_port=args.port, grpc_port=args.grpc_port)
    if args.spawn:
        import os
        import subprocess

        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            # The demo itself succeeded (exit 0); only the viewer cannot open here.
            print(f"cubecal demo: warning: --spawn: no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so the viewer was not opened; "
                  f"open the recording on a machine with a display: rerun {out / 'recording.rrd'}, or in a browser: cubecal view {out / 'recording.rrd'} --web", file=sys.stderr)
            return 0
        # The rerun-sdk wheel ships the viewer; `python -m rerun FILE` opens it on the recording.
        subprocess.Popen([sys.executable, "-m", "rerun", str(out / "recording.rrd")])
    return 0


def _write_depth_png(path: Path, depth_m, scale_m: float) -> None:
    import numpy as np

    from calib import atomic_write
    from calib import o3d

    counts = np.round(depth_m / scale_m)
    if counts.max(initial=0) > 65535:
        raise CalibrationError(f"depth {path}: depth beyond {65535 * scale_m:.2f} m does not fit a 16-bit PNG at {scale_m * 1e3:g} mm per count")
    img = o3d.geometry.Image(counts.astype(np.uint16))

    def write(tmp: Path) -> None:
        if not o3d.io.write_image(str(tmp), img):
            raise CalibrationError(f"depth {path}: could not be written")

    atomic_write(path, write)


def _run_capture(args: argparse.Namespace) -> int:
    import numpy as np

    import calib
    from calib.cli import check_output

    from ..sensors.camera import get_profile
    from ..twin.capture import ScanOptions, ScanProgress, capture
    from ..cell.scene import Scene
    from ..twin.run import TwinConfig
    from ..twin.views import check_view_range, resolve_cell

    outs = [("cloud", Path(args.out))] + [(w, Path(p)) for w, p in (("depth image", args.depth_out), ("truth file", args.truth_out)) if p]
    if args.depth_out:
        outs.append(("intrinsics file", Path(args.depth_out).with_suffix(".json")))
    for what, path in outs:
        check_output(path, args.force, what)
    if args.frames < 1:
        raise CalibrationError(f"--frames must be at least 1, got {args.frames}")
    if not args.voxel_mm > 0:
        raise CalibrationError(f"--voxel-mm must be positive, got {args.voxel_mm}")
    if args.volume_margin_mm is not None and not (np.isfinite(args.volume_margin_mm) and args.volume_margin_mm >= 0):
        raise CalibrationError(f"--volume-margin-mm must be a number >= 0 (millimetres), got {args.volume_margin_mm}")
    margin_m = None if args.volume_margin_mm is None else args.volume_margin_mm * 1e-3
    scan = ScanOptions(frames=args.frames, voxel_m=args.voxel_mm * 1e-3, volume_margin_m=margin_m)
    profile = get_profile(args.camera)
    cell = resolve_cell(TwinConfig(camera=profile.name, robot=args.robot, target_path=args.target))
    robot, target, placement, q = cell.robot, cell.target, cell.placement, cell.capture_joints_rad
    with Scene(robot, target, placement) as scene:
        check_view_range(scene, q, profile.name)

        cap = capture(scene, profile, q, rng=np.random.default_rng(args.seed), fusion=False if args.no_fusion else None,
                      scan=scan, progress=ScanProgress(_progress))
        base_from_camera = calib.invert_transform(scene.world_from_base) @ cap.world_from_camera
        vertices_camera = calib.apply_transform(calib.invert_transform(cap.world_from_camera) @ scene.world_from_target, target.vertices_target)
    calib.write_cloud(args.out, cap.cloud_camera)
    if args.depth_out:
        _write_depth_png(Path(args.depth_out), cap.depth_m, profile.depth_scale_m)
        i = profile.intrinsics
        calib.write_json(Path(args.depth_out).with_suffix(".json"), {"fx": i.fx_px, "fy": i.fy_px, "cx": i.cx_px, "cy": i.cy_px, "width": i.width_px, "height": i.height_px,
                                                                     "depth_scale": profile.depth_scale_m, "depth_scale_unit": "metres per count", "frame": "camera optical (x right, y down, z forward)"})
    if args.truth_out:
        m = base_from_camera.copy()
        m[:3, 3] *= 1e3
        calib.write_json(args.truth_out, {
            "camera": profile.name, "robot": args.robot, "seed": args.seed, "target": target.source, "base_from_camera": m.tolist(), "base_from_camera_units": "translation in mm",
            "vertices_camera_m": vertices_camera.tolist(), "intrinsics": profile.intrinsics.as_dict(), "baseline_m": profile.baseline_m,
            "capture_joints_rad": q.tolist(), "capture_stats": cap.stats,
        })
    kind = f"KinectFusion scan of {cap.stats['frames']} frames" if cap.fusion is not None else "single frame"
    if cap.fusion is not None and cap.stats["frames"] != cap.stats["frames_planned"]:
        kind += (f" (not {cap.stats['frames_planned']}: the first frame was {cap.stats['noise_scale_estimated']:.2f} times noisier than the datasheet, "
                 f"beyond {scan.noisy_above:g})")
    print(f"{profile.name}: {kind}, {len(cap.cloud_camera)} points written to {args.out}")
    for k, v in cap.stats.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return 0


def _run_robots(args: argparse.Namespace) -> int:
    import numpy as np

    from robots import available_robots, load_robot

    from ..twin.views import robot_defaults

    print(f"{'robot':<12} {'DOF':>3} {'reach (m)':>9} {'capture (m)':>11} {'elev (deg)':>10} {'target (x, y) m':>16}  source URDF")
    for name in available_robots():
        robot = load_robot(name)
        try:
            d = robot_defaults(name)
        except ValueError as exc:  # a zoo arm whose default cell the search cannot find
            print(f"{name:<12} {len(robot.joint_names):>3} {robot.reach_m:>9.3f} {'-':>11} {'-':>10} {'-':>16}  {robot.source_urdf_path} ({exc})")
            continue
        x, y = d.placement.center_xy_m
        print(f"{name:<12} {len(robot.joint_names):>3} {robot.reach_m:>9.3f} {d.view.distance_m:>11.3f} {d.view.elevation_deg:>10.1f} "
              f"{f'({x:.3f}, {y:.3f})':>16}  {robot.source_urdf_path}")
        if args.verbose:
            print(f"    {robot.description}; camera on {robot.camera_link}; default capture joints (URDF, deg) "
                  f"{np.round(d.capture_joints_deg, 2).tolist()}, target yaw {d.placement.yaw_deg:.2f} deg; {d.derivation}")
    print("reach: largest distance from the shoulder (second joint) to tool0; capture: the default view's distance and "
          "elevation of the camera from the target's centre")
    return 0


def _run_bench(args: argparse.Namespace) -> int:
    from .bench import BENCH_GROUPS, run_bench

    only = {g.strip() for g in args.only.split(",") if g.strip()} if args.only else None
    unknown = sorted(only - set(BENCH_GROUPS) - {"sensor_zivid", "sensor_kinect360"}) if only is not None else []
    if only is not None and (unknown or not only):
        raise InputError(f"--only {args.only!r}: {'unknown group ' + ', '.join(unknown) if unknown else 'no group'}; expected a comma list of {', '.join(BENCH_GROUPS)}")
    run_bench(repeats=args.repeats, only=only)
    return 0


def _run_target(args: argparse.Namespace) -> int:
    import numpy as np

    import calib

    from ..cell.figures import plot_target

    if args.design is not None:
        return _run_target_design(args)
    if args.out or args.edges:
        raise CalibrationError("--out and --edges go with --design (cubecal target --design podium --edges 60,45,30 --out design.json)")
    if args.figure:
        from calib.cli import check_output

        check_output(Path(args.figure), args.force, "figure")
    target = calib.load_target(args.target)
    print(f"{target.name}: {target.n_faces} faces, {target.n_vertices} vertices (target frame, mm)")
    print(f"{'vertex':>6} {'x':>8} {'y':>8} {'z':>8}  faces")
    for vid, p, f in zip(target.vertex_ids, np.round(target.vertices_target * 1e3, 2) + 0.0, target.vertex_faces):  # + 0.0: no -0.00
        print(f"{vid:>6} {p[0]:>8.2f} {p[1]:>8.2f} {p[2]:>8.2f}  {', '.join(target.face_names[i] for i in f)}")
    if args.figure:
        plot_target(target, args.figure)
        print(f"figure written to {args.figure}")
    return 0


def _run_target_design(args: argparse.Namespace) -> int:
    """``cubecal target --design``: generate a design, check it without and (with the twin) in the cell, write it."""
    import json
    import tempfile

    import numpy as np

    import calib
    from calib.cli import check_output
    from calib import TARGET_ARRANGEMENTS as ARRANGEMENTS, design_checks, design_target, target_symmetries as symmetries

    from ..cell.figures import plot_target

    if args.target:
        raise CalibrationError("--target and --design exclude each other: --design writes a new target description")
    if not args.out:
        raise CalibrationError("--design needs --out FILE (the design's JSON)")
    if args.design not in ARRANGEMENTS:
        raise CalibrationError(f"--design {args.design!r}: expected one of {', '.join(ARRANGEMENTS)}")
    try:
        edges = [float(e) for e in (args.edges or "60,45,30").split(",") if e.strip()]
    except ValueError:
        raise CalibrationError(f"--edges {args.edges!r}: expected 2 to 5 cube edges in mm, e.g. 60,45,30") from None
    outputs = [("design", Path(args.out))] + ([("figure", Path(args.figure))] if args.figure else [])
    for what, path in outputs:
        check_output(path, args.force, what)
    doc = design_target(args.design, edges, name=args.name)
    rows = design_checks(doc)
    print(f"{doc['name']}: {len(doc['cubes'])} cubes, {len(doc['faces'])} faces, {len(doc['vertices'])} vertices (target frame, mm)")
    print(f"{'vertex':>6} {'x':>8} {'y':>8} {'z':>8}  {'cond':>5} {'approach':>8} {'nearest (mm)':>13}  faces")
    for r in rows:
        p = np.round(np.asarray(r["vertex_mm"], float), 2) + 0.0
        print(f"{r['id']:>6} {p[0]:>8.2f} {p[1]:>8.2f} {p[2]:>8.2f}  {r['condition_number']:>5.2f} {'clear' if r['approach_clear'] else 'BLOCKED':>8} "
              f"{r['nearest_distance_mm']:>9.1f}{' (!)' if r['too_close'] else '    '}  {', '.join(r['faces'])}")
    problems = [f"vertex {r['id']}: its approach is blocked" for r in rows if not r["approach_clear"]]
    problems += [f"vertex {r['id']} lies {r['nearest_distance_mm']:.1f} mm from vertex {r['nearest_id']} (touches are told apart within 4 mm)" for r in rows if r["too_close"]]
    turns = symmetries(doc)
    if turns:
        problems.append(f"the piece looks the same turned ({len(turns)} rotation{'s' if len(turns) > 1 else ''}, e.g. {turns[0].tolist()}): "
                        "its faces and touches cannot be matched to the model unambiguously")
    missing = missing_twin_dependencies()
    cells = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "design.json"
        path.write_text(json.dumps(doc, indent=1))
        if missing:
            print(f"cell checks skipped: they need the twin ({', '.join(missing)} missing; pip install 'cubecal[twin]')")
        else:
            from ..twin.design import check_design_in_cell

            for camera in args.camera or ["zivid-one-plus-m", "kinect360"]:
                _progress(f"checking the design in the {args.robot} cell with the {camera}")
                c = check_design_in_cell(path, robot=args.robot, camera=camera)
                cells.append(c.as_dict())
                print(f"{camera} on {args.robot}: {'ok' if c.ok else 'NOT USABLE'}; in view: {'yes' if c.in_view else 'no (' + str(c.view_problem) + ')'}; "
                      f"faces measured {len(c.faces_measured)}, vertices located {c.vertices_located}/{c.vertices}"
                      + (f" (lost {', '.join(map(str, c.vertices_lost))})" if c.vertices_lost else "")
                      + f"; touched: {'all' if c.touchable else c.touch_problem}")
                if not c.ok:
                    problems.append(f"{camera} on {args.robot}: not usable")
    doc["validation"] = {"vertex_checks": rows, "symmetries": [r.tolist() for r in turns], "cells": cells, "problems": problems}
    calib.write_json(args.out, doc)
    print(f"design written to {args.out}" + (f"; problems: {'; '.join(problems)}" if problems else "; every check passed"))
    if args.figure:
        plot_target(calib.load_target(args.out), args.figure)
        print(f"figure written to {args.figure}")
    return 0


def _run_make_examples(args: argparse.Namespace) -> int:
    from ..twin.examples import write_examples

    out = Path(args.out)
    names = ["points.txt", "cloud_mm.ply", "depth.png", "depth.json", "joints.txt", "truth.json"]
    with calib.output_folder(out, command="cubecal make-examples", force=args.force, writes=tuple(names), own_need_force=True):
        truth = write_examples(out, seed=args.seed, target_path=args.target, progress=_progress)
    print(f"example set written to {out}: {', '.join(names)}")
    for name, what in truth["files"].items():
        print(f"  {name}: {what}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from ..sensors.camera import PROFILES
    parser = CommandParser(prog="cubecal", description="Eye-to-hand calibration of a robot arm with a forearm 3D camera and a three-cube target, with its digital twin.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the digital twin end to end and check the calibration against ground truth",
                          description="Touch the 15 vertices with the simulated arm, capture the target with the forearm camera, calibrate, and compare with the ground truth.")
    demo.add_argument("--camera", choices=sorted(PROFILES), default="zivid-one-plus-m", help="camera profile (default zivid-one-plus-m)")
    demo.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    demo.add_argument("--out", default="cubecal-demo", help="output folder (default ./cubecal-demo)")
    demo.add_argument("--no-noise", action="store_true", help="turn off every error source: sensor noise, touch error and robot error")
    demo.add_argument("--robot", default="lrmate200id", help="the arm: lrmate200id (default) or a zoo arm; 'cubecal robots' lists them")
    demo.add_argument("--captures", type=int, default=1, help="captures of the unmoved target from different J1-J3 poses, fitted as one mount_from_camera (default 1)")
    demo.add_argument("--unseen-poses", type=int, default=5, help="poses the fit never saw, where the mapping error is measured too (default 5)")
    demo.add_argument("--estimator", choices=ESTIMATORS, default=DEFAULT_ESTIMATOR,
                      help="the calibrator's vertex estimator: model (default) or intersect (the paper's plane intersection)")
    demo.add_argument("--stacked-fit", choices=STACKED_FITS, default=DEFAULT_STACKED_FIT,
                      help="with --captures K > 1: auto (default: gls for the Kinect's fused scans, kabsch for the Zivid's single shots), kabsch, "
                           "or gls (each capture's own camera error estimated too, under the datasheet's prior)")
    demo.add_argument("--table-candidates", type=int, default=1,
                      help="planes, largest first, that the calibrator may take for the table (default 1; 3 passes over a wall larger than the table in "
                           "the view, as the Kinect's second capture pose sees; README 'A camera on the forearm')")
    demo.add_argument("--target", help="target description JSON (default: the three-cube target); another target is placed for the robot's default view (`cubecal target --design` writes one)")
    demo.add_argument("--bump-mm", type=float, help="after the calibration, shift the camera on its mount by this much (a direction drawn from the seed) and "
                                                     "capture again at the first capture's pose: check_cloud.ply and check_joints.txt, for cubecal check")
    demo.add_argument("--bump-deg", type=float, help="and turn it about its optical centre by this much (with or without --bump-mm)")
    _add_robot_error_options(demo)
    demo.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the recording")
    demo.add_argument("--serve", action="store_true",
                      help="then serve the recording to web browsers (Rerun's web viewer, shipped in rerun-sdk) and print the URL; Ctrl-C stops it")
    from .view import MAX_POINTS_HELP, add_port_options

    add_port_options(demo)
    demo.add_argument("--recording-points", type=int, default=None,
                      help=MAX_POINTS_HELP)
    demo.add_argument("--force", action="store_true", help=FORCE_FOLDER_HELP.format(what="another cubecal command (calibrate, say)"))
    demo.set_defaults(func=_run_demo)
    add_calibrator_commands(sub, robot_resolver=resolve_robot_urdf)
    cap = sub.add_parser("capture", help="one synthetic capture of the target at the capture pose, with its ground truth",
                         description="Render the target with the camera's full sensor model. The Kinect scans and fuses with KinectFusion unless --no-fusion.")
    cap.add_argument("--camera", choices=sorted(PROFILES), required=True, help="camera profile to capture with")
    cap.add_argument("--out", required=True, help="cloud to write (PLY, camera optical frame, metres)")
    cap.add_argument("--depth-out", help="16-bit depth PNG of the (first) raw frame; its intrinsics and depth scale go to the same name with .json")
    cap.add_argument("--frames", type=int, default=SCAN_FRAMES, help=f"frames of a KinectFusion scan (default {SCAN_FRAMES})")
    cap.add_argument("--no-fusion", action="store_true", help="a single raw frame, for the Kinect too")
    cap.add_argument("--volume-margin-mm", type=float,
                     help="a KinectFusion scan renders, senses and fuses only the pixels that see the target's bounding box grown by this "
                          "much on every side: faster, but its tracking has less to hold on to (default: every pixel)")
    cap.add_argument("--voxel-mm", type=float, default=2.0, help="TSDF voxel size of the KinectFusion scan (default 2 mm)")
    cap.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    cap.add_argument("--robot", default="lrmate200id", help="the arm, at its default cell: lrmate200id (default) or a zoo arm ('cubecal robots')")
    cap.add_argument("--target", help="target description JSON (default: the three-cube target); another target is placed for the robot's default view (`cubecal target --design` writes one)")
    cap.add_argument("--truth-out", help="JSON with the ground truth: base_from_camera (mm), vertices_camera_m, intrinsics, baseline_m")
    cap.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)
    cap.set_defaults(func=_run_capture)
    from .view import add_view_command

    add_view_command(sub)
    from .study import add_study_commands

    add_study_commands(sub, cameras=sorted(PROFILES), add_robot_error_options=_add_robot_error_options)
    from .sweep import add_sweep_command

    add_sweep_command(sub)
    rob = sub.add_parser("robots", help="list the robots the twin can use, with their default capture view",
                         description="The LR Mate 200iD and the zoo's arms (example-robot-data kinematics, generated primitive geometry). "
                                     "A zoo arm's default cell is searched once and cached (sim/_views.py).")
    rob.add_argument("--verbose", "-v", action="store_true", help="also the capture joints, the target's yaw and how the defaults were found")
    rob.set_defaults(func=_run_robots)
    bench = sub.add_parser("bench", help="benchmarks: print one JSON line per figure", description="Sensor-model frame rates, fusion time per frame, vertex location time. Figures are printed, never asserted.")
    bench.add_argument("--repeats", type=int, default=3, help="how often each figure is timed; its median or mean is printed (default 3)")
    bench.add_argument("--only", help="comma list of groups: sensor, render, fusion, scale, calibrate, trial, sweep")
    bench.set_defaults(func=_run_bench)
    ex = sub.add_parser("make-examples", help="write the real-format example set (assets/examples) from the twin",
                        description="A Zivid cell's files as a user would have them: points.txt (mm), cloud_mm.ply (float32, mm), depth.png + depth.json, and truth.json.")
    ex.add_argument("--out", default="assets/examples", help="folder to write (default assets/examples)")
    ex.add_argument("--seed", type=int, default=7, help="seed of the twin run (default 7, the committed set)")
    ex.add_argument("--force", action="store_true", help=FORCE_FOLDER_HELP.format(what="cubecal (an earlier make-examples, say)"))
    ex.add_argument("--target", help="target description JSON (default: the three-cube target); another target is placed for the robot's "
                                     "default view, and cubecal calibrate needs the same --target")
    ex.set_defaults(func=_run_make_examples)
    tgt = sub.add_parser("target", help="describe the calibration target and draw it with its numbered vertices",
                         description="Print the target's vertices (touch order) and faces; with --figure, write a PNG of the piece with numbered vertices.")
    tgt.add_argument("--target", help="target description JSON (default: the three-cube target, calib/targets/three_cubes.json)")
    tgt.add_argument("--figure", help="PNG to write")
    tgt.add_argument("--design", help="generate a target: podium, staircase, l, pyramid, tower or offset-stack (with --edges and --out)")
    tgt.add_argument("--edges", help="the design's cube edges in mm, 2 to 5 of them (default 60,45,30)")
    tgt.add_argument("--name", help="the design's name (default the arrangement and its edges)")
    tgt.add_argument("--out", help="the design's JSON to write (with --design)")
    tgt.add_argument("--robot", default="lrmate200id", help="the arm of the cell checks (default lrmate200id)")
    tgt.add_argument("--camera", action="append", choices=sorted(PROFILES), help="a camera of the cell checks (repeat for several; default both)")
    tgt.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)
    tgt.set_defaults(func=_run_target)
    return parser


def _is_refusal(exc: BaseException) -> bool:
    """Whether ``exc`` is bad input or a capture that cannot be made: a one-line error and exit 2, not a traceback.

    A bare ``ValueError`` is not: numpy raises it for a shape mismatch, which is a programming error and must crash.

    A scan KinectFusion cannot fuse (``sim.sensors.fusion.FusionError``) is one, and so is a target the tool cannot touch
    everywhere (``sim.cell.touch.TouchError``); those modules are only looked up if they were imported, since nothing
    else can have raised their errors.
    """
    if isinstance(exc, (CalibrationError, OSError)):  # calib.InputError, which the twin raises for bad settings too, is one
        return True
    fusion, touch = sys.modules.get("sim.sensors.fusion"), sys.modules.get("sim.cell.touch")
    return (fusion is not None and isinstance(exc, fusion.FusionError)) or (touch is not None and isinstance(exc, touch.TouchError))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command not in CALIBRATOR_COMMANDS:
        missing = missing_twin_dependencies()
        if missing:
            print(f"cubecal {args.command}: error: this command needs the twin, whose dependencies are not installed ({', '.join(missing)}); "
                  "install them with: pip install 'cubecal[twin]'", file=sys.stderr)
            return 2
    try:
        with calib.output_scope(f"cubecal {args.command}"):  # names the command in the manifests of the folders it writes
            return int(args.func(args) or 0)
    except Exception as exc:
        if not _is_refusal(exc):
            raise  # a programming error crashes loudly
        print(refusal_text(f"cubecal {args.command}", exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cubecal: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
