"""``cubecal study ...``: the paper's studies and the error budget, as commands.

Each writes its raw data (CSV) and a figure into ``--out`` and prints its headline figures.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from calib import DEFAULT_ESTIMATOR, DEFAULT_STACKED_FIT, ESTIMATORS, STACKED_FITS, CalibrationError

from ..twin.scan_frames import SCAN_FRAMES

#: Trial counts of ``cubecal study all`` by default and with --quick (the wall times are in the README).
ALL_DEFAULTS = {"captures": 7, "repetitions": 10, "budget_trials": 5, "frames": SCAN_FRAMES}
ALL_QUICK = {"captures": 3, "repetitions": 10, "budget_trials": 2, "frames": 6}  # half the default scan, as before


def _say(msg: str) -> None:
    print(f"[cubecal] {msg} ...", file=sys.stderr, flush=True)


def _scan(args):
    from ..twin.capture import ScanOptions

    return ScanOptions(frames=args.frames, voxel_m=args.voxel_mm * 1e-3)


def _check_out(out: Path) -> Path:
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"--out {out} exists and is not a folder")
    return out


def _print_wrote(out: Path | None, stem: str) -> None:
    """The closing line of a study that wrote ``<stem>.csv`` and ``<stem>.png`` into ``out`` (nothing when ``out`` is None)."""
    if out is not None:
        print(f"  wrote {out / (stem + '.csv')} and {out / (stem + '.png')}")


def print_camera(s: dict, out: Path | None) -> None:
    lo, hi = s["paper_band_mm"]
    print(f"camera repeatability, {s['camera']}: {s['distances']} distances from {s['captures']} captures")
    for f in s.get("failed_captures", []):
        print(f"  capture {f['capture']} failed, its vertices undetermined: {f['reason']}")
    print(f"  median {s['median_mm']:.4f} mm, mean {s['mean_mm']:.4f} mm, 10-90 % {s['p10_mm']:.4f}-{s['p90_mm']:.4f} mm")
    print(f"  share in the paper's band {lo}-{hi} mm: {s['share_in_paper_band']:.0%} (paper: about {s['paper_share']:.0%}; "
          f"the most any Gaussian per-capture error can give: {s['gaussian_max_share_in_band']:.1%})")
    _print_wrote(out, "camera_repeatability")


def print_robot(s: dict, out: Path | None) -> None:
    print(f"robot repeatability: {s['distances']} distances from {s['repetitions']} replays of {s['points']} taught points")
    print(f"  mean {s['mean_mm']:.4f} mm (paper: {s['paper_mean_mm']} mm), median {s['median_mm']:.4f} mm, max {s['max_mm']:.4f} mm "
          f"(FANUC specifies +-{s['fanuc_spec_mm']} mm)")
    _print_wrote(out, "robot_repeatability")


def print_calibration(s: dict, out: Path | None) -> None:
    print(f"calibration error, {s['camera']} (seed {s['seed']}): touched point vs camera point mapped to base, {s['points']} points")
    print(f"  mean {s['mean_mm']:.4f} mm, RMS {s['rms_mm']:.4f} mm, max {s['max_mm']:.4f} mm")
    print(f"  against the ground truth: rotation {s['rotation_error_deg']:.4f} deg, camera origin {s['translation_error_mm']:.4f} mm, "
          f"work-volume mapping RMS {s['work_volume_mapping_error_rms_mm']:.4f} mm, max {s['work_volume_mapping_error_max_mm']:.4f} mm")
    _print_wrote(out, "calibration_error")


def print_budget(b: dict, out: Path | None) -> None:
    print(f"error budget, {b['camera']}: {b['trials']} trials per source, seed {b['seed']}")
    for f in b.get("failed_trials", []):
        print(f"  trial {f['trial']} dropped: the calibrator refused a capture ({f['error']})")
    m = b["magnitudes"]
    print(f"  magnitudes: touch {m['touch_sigma_mm']} mm/axis, repeatability {m['repeatability_sigma_mm']:.4f} mm/axis, "
          f"kinematics {m['link_sigma_mm']} mm and {m['joint_zero_sigma_deg']} deg per joint "
          f"(TCP position error RMS {b['absolute_accuracy_tcp_rms_mm']:.3f} mm at the touches), TCP offset {m['tcp_error_mm']} mm")
    print(f"  {'source':<20} {'mapped RMS (mm)':>16} {'min-max (mm)':>18} {'share':>8} {'rotation (deg)':>15} {'origin (mm)':>12}")
    for name in [*b["sources"], "all"]:
        p = b["parts"][name]
        share = f"{p['share']:.1%}" if name != "all" else ""
        print(f"  {name:<20} {p['mapped_rms_mm']:>16.4f} {p['mapped_rms_min_mm']:>8.4f}-{p['mapped_rms_max_mm']:<9.4f} {share:>8} "
              f"{p['rotation_deg']:>15.4f} {p['translation_mm']:>12.4f}")
    print(f"  parts in quadrature {b['quadrature_sum_mm']:.4f} mm vs all together {b['total_mm']:.4f} mm (ratio {b['quadrature_over_total']:.2f})")
    print(f"  improve first: {b['largest_source'].replace('_', ' ')} ({b['parts'][b['largest_source']]['share']:.0%} of the sum of squares)")
    _print_wrote(out, "error_budget")


def print_compare(res: dict, out: Path | None) -> None:
    print(res["table_markdown"], end="")
    print(f"same touches for both cameras: {'yes' if res['same_touches'] else 'NO'}")
    if out is not None:
        print(f"wrote {out / 'compare_cameras.md'} and {out / 'compare_cameras.png'} (each study's CSV and figure in {out}/<camera>/)")


def _floats(text: str | None, flag: str, default: tuple[float, ...]) -> tuple[float, ...]:
    """A comma list of positive numbers (``None``: the default)."""
    if text is None:
        return tuple(default)
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    if not values or any(not math.isfinite(v) or v <= 0 for v in values):
        raise CalibrationError(f"{flag} {text!r}: expected a comma list of positive numbers, e.g. 0.5,1,2")
    return values


def _counts(text: str | None, flag: str, default: tuple[int, ...]) -> tuple[int, ...]:
    """A comma list of pose counts of at least 3 (``None``: the default), in increasing order."""
    if text is None:
        return tuple(default)
    try:
        values = tuple(sorted({int(v) for v in text.split(",") if v.strip()}))
    except ValueError:
        values = ()
    if not values or min(values) < 3:
        raise CalibrationError(f"{flag} {text!r}: expected a comma list of pose counts of at least 3, e.g. 5,10,20")
    return values


def _executor_and_cameras(args: argparse.Namespace, known: tuple[str, ...]) -> tuple[str, ...]:
    """A study's ``--executor``/``--scheduler`` and ``--workers`` checked, and its ``--cameras`` comma list, each one of ``known``."""
    if args.executor == "dask" and not args.scheduler:
        raise CalibrationError("--executor dask needs --scheduler ADDRESS (an existing Dask scheduler, e.g. tcp://10.0.0.5:8786)")
    _check_workers(args)
    cameras = tuple(c.strip() for c in args.cameras.split(",") if c.strip())
    if not cameras or any(c not in known for c in cameras):
        raise CalibrationError(f"--cameras {args.cameras!r}: expected a comma list of {', '.join(known)}")
    return cameras


def _check_workers(args: argparse.Namespace) -> None:
    if args.workers < 1:
        raise CalibrationError(f"--workers must be at least 1, got {args.workers}")


def _count(args: argparse.Namespace, name: str, quick: dict, default: int) -> int:
    """``--NAME`` as given, else its ``--quick`` count (``quick[name]``) or its default."""
    value = getattr(args, name)
    if value is not None:
        return value
    return quick[name] if args.quick else default


def _efficiency_trials(text: str, cameras: tuple[str, ...]) -> dict[str, int]:
    """``--trials`` of the efficiency study: ``N`` for every camera, or ``CAMERA=N,...`` naming each camera once."""
    expected = f"--trials {text!r}: expected a count of at least 2, or {','.join(c + '=N' for c in cameras)}"
    try:
        if "=" not in text:
            counts = {c: int(text) for c in cameras}
        else:
            pairs = [item.split("=") for item in text.split(",") if item.strip()]
            counts = {name.strip(): int(n) for name, n in pairs}
            if len(counts) != len(pairs):
                raise CalibrationError(expected)
    except ValueError:
        raise CalibrationError(expected) from None
    if set(counts) != set(cameras) or min(counts.values()) < 2:
        raise CalibrationError(expected)
    return counts


def run_study(args: argparse.Namespace) -> int:
    """Run ``args.study`` into ``--out``: refused, before any work, if the folder holds a file cubecal did not write."""
    import calib

    if args.study == "trust-compare":  # reads two folders, writes nothing
        return _run_study(args)
    if getattr(args, "replot", False):
        return _replot(args)
    with calib.output_folder(_check_out(Path(args.out)), command=f"cubecal study {args.study}", force_option=False):
        return _run_study(args)


#: The studies whose figures ``--replot`` redraws from their folder's data: study -> (module under sim.studies, its replot function).
REPLOTS = {"trust": ("trust", "replot_trust"), "efficiency": ("efficiency", "replot_efficiency"), "plane-detection": ("planes", "replot_plane_detection"),
           "target-design": ("designs", "replot_target_design"), "peers": ("peers", "replot_peers"), "drift": ("drift", "replot_drift")}


def _replot(args: argparse.Namespace) -> int:
    """``--replot``: redraw the study's figures from the CSV and JSON in ``--out``; the data files are left as they are."""
    import importlib

    out = Path(args.out)
    if not out.is_dir():
        raise CalibrationError(f"--out {out} is not a folder: --replot redraws the figures of a folder cubecal study {args.study} wrote")
    module, name = REPLOTS[args.study]
    getattr(importlib.import_module(f"..studies.{module}", __package__), name)(out)
    print(f"redrew the figures of {out} from its data")
    return 0


def _run_study(args: argparse.Namespace) -> int:
    from ..studies.budget import error_budget
    from ..studies.compare import compare_cameras
    from ..cell.robot_errors import RobotErrorModel
    from ..studies.paper import calibration_error, camera_repeatability, robot_repeatability

    out = _check_out(Path(args.out))
    t0 = time.perf_counter()
    if args.study == "camera-repeatability":
        res = camera_repeatability(args.camera, captures=args.captures, seed=args.seed, out_dir=out, scan=_scan(args), robot=args.robot,
                                   target_path=args.target)
        print_camera(res["summary"], out)
    elif args.study == "robot-repeatability":
        model = RobotErrorModel.from_mm(repeatability_sigma_mm=args.repeatability_sigma_mm)
        res = robot_repeatability(repetitions=args.repetitions, seed=args.seed, out_dir=out, robot_errors=model, robot=args.robot,
                                  target_path=args.target)
        print_robot(res["summary"], out)
    elif args.study == "calibration-error":
        model = RobotErrorModel.from_mm(touch_sigma_mm=args.touch_sigma_mm, repeatability_sigma_mm=args.repeatability_sigma_mm,
                                        absolute_accuracy=args.absolute_accuracy, tcp_error_mm=args.tcp_error_mm)
        res = calibration_error(args.camera, seed=args.seed, out_dir=out, robot_errors=model, scan=_scan(args), robot=args.robot,
                                target_path=args.target, progress=_say)
        print_calibration(res["summary"], out)
    elif args.study == "compare-cameras":
        res = compare_cameras(seed=args.seed, captures=args.captures, out_dir=out, scan=_scan(args), robot_name=args.robot,
                              target_path=args.target, progress=_say)
        print_compare(res, out)
    elif args.study == "error-budget":
        model = RobotErrorModel.from_mm(touch_sigma_mm=args.touch_sigma_mm, repeatability_sigma_mm=args.repeatability_sigma_mm, absolute_accuracy=True,
                                        link_sigma_mm=args.link_sigma_mm, joint_zero_sigma_deg=args.joint_zero_sigma_deg, tcp_error_mm=args.tcp_error_mm)
        res = error_budget(args.camera, trials=args.trials, seed=args.seed, out_dir=out, robot_errors=model, scan=_scan(args), robot=args.robot,
                           target_path=args.target)
        print_budget(res["budget"], out)
    elif args.study == "trust":
        from ..studies.trust import print_trust, run_trust

        from ..studies.trust import TRUST_CAMERAS

        cameras = _executor_and_cameras(args, TRUST_CAMERAS)
        # A folder holding another study, or a bad count, is an InputError (exit 2, one line); nothing else is caught.
        summary = run_trust(out, trials=args.trials, seed=args.seed, workers=args.workers, executor=args.executor, scheduler=args.scheduler,
                            cameras=cameras, estimator=args.estimator, target_path=args.target, stacked_fit=args.stacked_fit)
        print_trust(summary, out)
    elif args.study == "drift":
        from ..studies.drift import DRIFT_CAMERAS, QUICK_DRIFT, print_drift, run_drift

        cameras = _executor_and_cameras(args, DRIFT_CAMERAS)
        sizes = {"translations_mm": QUICK_DRIFT["translations_mm"], "rotations_deg": QUICK_DRIFT["rotations_deg"]} if args.quick else {}
        seeds = args.seeds if args.seeds is not None else (QUICK_DRIFT["seeds"] if args.quick else 20)
        print_drift(run_drift(out, seeds=seeds, seed=args.seed, cameras=cameras, workers=args.workers, executor=args.executor, scheduler=args.scheduler, **sizes), out)
    elif args.study == "trust-compare":
        from ..studies.trust import compare_trust, print_trust_comparison

        print_trust_comparison(compare_trust(Path(args.a), Path(args.b)), Path(args.a), Path(args.b))
        return 0
    elif args.study == "efficiency":
        from ..studies.efficiency import CAMERAS, print_efficiency, run_efficiency

        trials = _efficiency_trials(args.trials, CAMERAS)
        _check_workers(args)
        table = run_efficiency(out, trials=trials, seed=args.seed, workers=args.workers, target_path=args.target)
        print_efficiency(table, out)
    elif args.study == "plane-detection":
        from ..studies.planes import PLANE_NOISE_SCALES, QUICK, print_plane_detection, run_plane_detection

        _check_workers(args)
        scales = QUICK["noise_scales"] if args.quick and args.noise_scales is None else _floats(args.noise_scales, "--noise-scales", PLANE_NOISE_SCALES)
        trials = _count(args, "trials", QUICK, 10)
        res = run_plane_detection(out, trials=trials, noise_scales=scales, seed=args.seed, workers=args.workers, target_path=args.target)
        print_plane_detection(res, out)
    elif args.study == "target-design":
        from ..studies.designs import QUICK, print_target_design, run_target_design

        _check_workers(args)
        trials = _count(args, "trials", QUICK, 5)
        kwargs = {"families": QUICK["families"], "cubes": QUICK["cubes"]} if args.quick else {}
        res = run_target_design(out, trials=trials, seed=args.seed, workers=args.workers, robot=args.robot, **kwargs)
        print_target_design(res, out)
    elif args.study == "peers":
        from ..studies.peers import PEER_CAMERAS, POSE_COUNTS, QUICK, print_peers, run_peers

        _check_workers(args)
        poses = QUICK["poses"] if args.quick and args.poses is None else _counts(args.poses, "--poses", POSE_COUNTS)
        trials = _count(args, "trials", QUICK, 10)
        frames = _count(args, "frames", QUICK, SCAN_FRAMES)
        cameras = tuple(c.strip() for c in args.cameras.split(",") if c.strip())
        if not cameras or any(c not in PEER_CAMERAS for c in cameras):
            raise CalibrationError(f"--cameras {args.cameras!r}: expected a comma list of {', '.join(PEER_CAMERAS)}")
        res = run_peers(out, trials=trials, poses=poses, cameras=cameras, seed=args.seed, noise=not args.no_noise, frames=frames, workers=args.workers)
        print_peers(res, out)
    elif args.study == "all":
        counts = ALL_QUICK if args.quick else ALL_DEFAULTS
        from ..twin.capture import ScanOptions

        scan = ScanOptions(frames=counts["frames"])
        res = compare_cameras(seed=args.seed, captures=counts["captures"], repetitions=counts["repetitions"], out_dir=out, scan=scan,
                              robot_name=args.robot, target_path=args.target, progress=_say)
        print_compare(res, out)
        for camera in ("zivid-one-plus-m", "kinect360"):
            b = error_budget(camera, trials=counts["budget_trials"], seed=args.seed, out_dir=out / camera, scan=scan, robot=args.robot,
                             target_path=args.target)
            print_budget(b["budget"], out / camera)
        print(f"cubecal study all ({'quick' if args.quick else 'default'} counts: {counts}) took {time.perf_counter() - t0:.0f} s")
        return 0
    else:
        raise CalibrationError(f"unknown study {args.study!r}")
    if getattr(args, "target", None):
        print(f"  target: {args.target}")
    print(f"  took {time.perf_counter() - t0:.1f} s")
    return 0


def add_study_commands(sub, *, cameras: list[str], add_robot_error_options) -> None:
    from ..studies.common import BUDGET_TCP_ERROR_MM
    from ..studies.designs import QUICK as QUICK_DESIGNS
    from ..studies.planes import QUICK as QUICK_PLANES
    from ..cell.robot_errors import DEFAULT_JOINT_ZERO_SIGMA_DEG, DEFAULT_LINK_SIGMA_MM, DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM

    study = sub.add_parser("study", help="the paper's error studies and the error budget, on the twin",
                           description="Each study writes its raw data (CSV) and a figure into --out and prints its headline figures.")
    ssub = study.add_subparsers(dest="study", required=True)

    def add_robot(p) -> None:
        p.add_argument("--robot", default="lrmate200id", help="the arm: lrmate200id (default, the paper's) or a zoo arm ('cubecal robots'), at its default cell")

    def add_target(p) -> None:
        p.add_argument("--target", help="target description JSON (default: the three-cube target); another target is placed for the robot's "
                                        "default view (`cubecal target --design` writes one)")

    def common(p, *, camera: bool = False, scan: bool = True, default_out: str = "cubecal-study"):
        if camera:
            p.add_argument("--camera", choices=cameras, required=True, help="camera profile")
        p.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
        p.add_argument("--out", default=default_out, help=f"output folder (default ./{default_out})")
        add_robot(p)
        add_target(p)
        if scan:
            p.add_argument("--frames", type=int, default=SCAN_FRAMES, help=f"frames per KinectFusion scan (Kinect; default {SCAN_FRAMES})")
            p.add_argument("--voxel-mm", type=float, default=2.0, help="TSDF voxel size of the KinectFusion scans (default 2 mm)")
        p.set_defaults(func=run_study)

    def add_replot(p) -> None:
        p.add_argument("--replot", action="store_true", help="only redraw the figures of --out from the data the study wrote there "
                                                              "(nothing is run, no data file changes; the other options are ignored)")

    def trial_common(p, *, default_out: str, target: bool = True) -> None:
        """The options a study of trials over worker processes ends with: --workers, --target, --seed, --out."""
        p.add_argument("--workers", type=int, default=1, help="worker processes (default 1: in this process)")
        if target:
            add_target(p)
        p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
        p.add_argument("--out", default=default_out, help=f"output folder (default ./{default_out})")
        add_replot(p)
        p.set_defaults(func=run_study)

    rep = ssub.add_parser("camera-repeatability", help="the paper's figure 7: captures in a row, pairwise vertex distances",
                          description="Capture the target several times without moving anything and compare the vertices found in each pair of captures.")
    common(rep, camera=True)
    rep.add_argument("--captures", type=int, default=7, help="captures in a row, each compared with every other (default 7, the paper's)")

    rob = ssub.add_parser("robot-repeatability", help="the paper's figure 9: 15 taught points replayed, pairwise distances",
                          description="Teach the target's vertices (the paper's 15) once, replay the program, and measure the distances between the tip's positions in every pair of replays.")
    common(rob, scan=False)
    rob.add_argument("--repetitions", type=int, default=10, help="replays of the taught program (default 10, the paper's)")
    rob.add_argument("--repeatability-sigma-mm", type=float, default=DEFAULT_REPEATABILITY_SIGMA_MM,
                     help=f"robot repeatability, per axis (default {DEFAULT_REPEATABILITY_SIGMA_MM:.4f} mm)")

    cal = ssub.add_parser("calibration-error", help="the paper's figure 8: per-point error of the full method, and its true error",
                          description="Run the full method with manual touches; per point, the distance between the touched point and the camera's point mapped to base.")
    common(cal, camera=True)
    add_robot_error_options(cal)

    cmp_ = ssub.add_parser("compare-cameras", help="both cameras through the studies, with the same touches and seeds",
                           description="Camera repeatability and calibration error for both cameras, robot repeatability once; a side-by-side figure and a markdown table.")
    common(cmp_)
    cmp_.add_argument("--captures", type=int, default=7, help="captures per camera for the repeatability study (default 7)")

    bud = ssub.add_parser("error-budget", help="each error source alone, then all together: what to improve first",
                          description="Turn on one error source at a time (touch, robot repeatability, absolute accuracy, TCP, camera random, "
                                      "camera correlated, fusion drift), then all together, over several trials.")
    common(bud, camera=True)
    # The budget's magnitudes (BUDGET_ROBOT_ERRORS), in the CLI's units.
    bud.add_argument("--trials", type=int, default=5, help="trials per source (default 5)")
    bud.add_argument("--touch-sigma-mm", type=float, default=DEFAULT_TOUCH_SIGMA_MM, help=f"touch error when on, per axis (default {DEFAULT_TOUCH_SIGMA_MM} mm)")
    bud.add_argument("--repeatability-sigma-mm", type=float, default=DEFAULT_REPEATABILITY_SIGMA_MM, help=f"per axis (default {DEFAULT_REPEATABILITY_SIGMA_MM:.4f} mm)")
    bud.add_argument("--link-sigma-mm", type=float, default=DEFAULT_LINK_SIGMA_MM, help=f"joint origin errors when on, per axis (default {DEFAULT_LINK_SIGMA_MM} mm)")
    bud.add_argument("--joint-zero-sigma-deg", type=float, default=DEFAULT_JOINT_ZERO_SIGMA_DEG, help=f"joint zero errors when on (default {DEFAULT_JOINT_ZERO_SIGMA_DEG} deg)")
    bud.add_argument("--tcp-error-mm", type=float, default=BUDGET_TCP_ERROR_MM, help=f"TCP offset when on (default {BUDGET_TCP_ERROR_MM} mm)")

    tr = ssub.add_parser("trust", help="does the error bar hold? randomised trials, every factor drawn, the calibrator told none of them",
                         description="Each trial draws the camera, robot, the camera's true noise scale (0.5-3x its datasheet), the touch sigma (0-0.3 mm), "
                                     "9-15 vertices, the view, the arm's absolute accuracy and 1-4 captures; the calibrator has only the camera's datasheet. "
                                     "Writes trust.csv, summary.json (coverage of the 95 % bound overall and per factor level, ok verdicts beyond 3 sigma, "
                                     "a confusion table), reliability.png and coverage_noise.png. Resumable: run again with more --trials.")
    tr.add_argument("--trials", type=int, default=500, help="trials (default 500)")
    tr.add_argument("--workers", type=int, default=1, help="worker processes (default 1: in this process)")
    tr.add_argument("--executor", choices=("process", "dask"), default="process", help="process pool (default) or an existing Dask cluster")
    tr.add_argument("--scheduler", help="Dask scheduler address, with --executor dask")
    tr.add_argument("--cameras", default="zivid-one-plus-m,kinect360", help="cameras drawn from (default both)")
    tr.add_argument("--estimator", choices=ESTIMATORS, default=DEFAULT_ESTIMATOR, help=f"the calibrator's vertex estimator in every trial (default {DEFAULT_ESTIMATOR})")
    tr.add_argument("--stacked-fit", choices=STACKED_FITS, default=DEFAULT_STACKED_FIT,
                    help="the fit of a trial's several captures: auto (default: gls for the Kinect, kabsch for the Zivid), kabsch, or gls "
                         "(each capture's own camera error estimated too)")
    add_target(tr)
    tr.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    tr.add_argument("--out", default="cubecal-trust", help="output folder (default ./cubecal-trust)")
    add_replot(tr)
    tr.set_defaults(func=run_study)

    dr = ssub.add_parser("drift", help="how small a bump of the camera cubecal check sees: detection against the bump's size, per camera",
                         description="Per camera and seed the twin calibrates the default cell, then bumps the camera on its mount by each size "
                                     "(translations 0-5 mm, rotations 0.02-1 deg, in drawn directions) and checks one new capture at the calibration's pose "
                                     "with calib.check_drift. Writes drift.csv (camera, bump_mm, bump_deg, trials, detected, false_alarm, the detection rate, "
                                     "the median estimated and true shift, the share within the bound), drift_trials.csv, drift.png (the power curves) "
                                     "and summary.json (the goals).")
    dr.add_argument("--seeds", type=int, default=None, help="calibrations per camera, each checked at every size (default 20; 2 with --quick)")
    from ..studies.drift import QUICK_DRIFT

    dr.add_argument("--quick", action="store_true", help=f"{QUICK_DRIFT['seeds']} seeds per camera, translations {QUICK_DRIFT['translations_mm']} mm "
                                                        f"and rotations {QUICK_DRIFT['rotations_deg']} deg")
    dr.add_argument("--workers", type=int, default=1, help="worker processes (default 1: in this process)")
    dr.add_argument("--executor", choices=("process", "dask"), default="process", help="process pool (default) or an existing Dask cluster")
    dr.add_argument("--scheduler", help="Dask scheduler address, with --executor dask")
    dr.add_argument("--cameras", default="zivid-one-plus-m,kinect360", help="cameras (default both)")
    dr.add_argument("--seed", type=int, default=0, help="the first calibration's seed (default 0)")
    dr.add_argument("--out", default="cubecal-drift", help="output folder (default ./cubecal-drift)")
    add_replot(dr)
    dr.set_defaults(func=run_study)

    tc = ssub.add_parser("trust-compare", help="two trust studies of the same seed (two estimators, say) compared trial by trial",
                         description="Reads both folders' trust.csv; prints, per camera and over the trials both calibrated, the true error's RMS, "
                                     "the work-volume error's median, the 95 % bound's coverage and how often B's error is the smaller.")
    tc.add_argument("a", help="a trust study's folder")
    tc.add_argument("b", help="another trust study's folder, of the same --seed")
    tc.set_defaults(func=run_study, out=".")

    ef = ssub.add_parser("efficiency", help="the estimators' error against the Cramer-Rao bound, per camera and noise setting",
                         description="Per camera and noise setting (camera random; random with touch error; all sources), N twin cells captured once and "
                                     "calibrated by both estimators (intersect, model); their RMS error at the working point over the bound computed for "
                                     "the configured noise. Writes efficiency.csv, efficiency_trials.csv and efficiency.png.")
    ef.add_argument("--trials", default="80", help="cells per camera and noise setting, N or per camera as CAMERA=N,CAMERA=N "
                                                   "(default 80; the printed ratio_se tells whether they were enough)")
    trial_common(ef, default_out="cubecal-efficiency")

    pd = ssub.add_parser("plane-detection", help="RANSAC, the 3-D Hough transform and planar patches on the same captures, both cameras, several noise scales",
                         description="Per camera and noise scale, N twin cells captured once with every error source on; each plane detector "
                                     "(ransac, hough, patches) feeds the same labelling, refits and Kabsch. Writes plane_detection.csv (detector, camera, "
                                     "noise scale, trial, faces found, vertex detection error, work-volume mapping error, time, status), summary.json "
                                     "and plane_detection.png.")
    pd.add_argument("--quick", action="store_true", help=f"{QUICK_PLANES['trials']} trials at noise scales {QUICK_PLANES['noise_scales']}")
    pd.add_argument("--trials", type=int, help="cells per camera and noise scale (default 10)")
    pd.add_argument("--noise-scales", help="the cameras' true noise, times their datasheets (default 0.5,1,2,3)")
    trial_common(pd, default_out="cubecal-plane-detection")

    td = ssub.add_parser("target-design", help="generated targets (podium, staircase, L, pyramid, tower, offset stack; 2-5 cubes) for both cameras",
                         description="Each design is checked in the cell (in view, every vertex located by a noise-free capture and touched) and "
                                     "calibrated in N twin trials per camera with every error source on. Writes target_design.csv, "
                                     "target_design_trials.csv, target_design.png and each design's JSON and picture in designs/.")
    td.add_argument("--quick", action="store_true", help=f"families {QUICK_DESIGNS['families']} with {QUICK_DESIGNS['cubes']} cubes, {QUICK_DESIGNS['trials']} trials")
    td.add_argument("--trials", type=int, help="trials per design and camera (default 5)")
    add_robot(td)
    trial_common(td, default_out="cubecal-target-design", target=False)

    from ..studies.peers import CUBECAL_CAPTURES, POSE_COUNTS, QUICK as QUICK_PEERS

    pe = ssub.add_parser("peers", help="the standard method side by side: OpenCV's 7 hand-eye solvers with a ChArUco board, cubecal, and a touch-free cube variant",
                         description="Per camera, N twin cells with every error source on (the arm's absolute accuracy, the camera's noise and "
                                     "per-capture errors, the touch error for cubecal's touches): cubecal with 1 capture and with "
                                     f"{CUBECAL_CAPTURES}, a ChArUco board seen from each pose count through OpenCV's calibrateHandEye (tsai, park, "
                                     "horaud, andreff, daniilidis) and calibrateRobotWorldHandEye (shah, li), and the touch-free variant (the piece's "
                                     "pose in each capture by the model fit, the same 7 solvers). Writes peers.csv, summary.json and peers.png.")
    pe.add_argument("--quick", action="store_true", help=f"poses {QUICK_PEERS['poses']}, {QUICK_PEERS['trials']} trial per camera")
    pe.add_argument("--no-noise", action="store_true", help="every error source off: what each method recovers from perfect data")
    pe.add_argument("--poses", help=f"pose counts of the board and touch-free methods (default {','.join(map(str, POSE_COUNTS))})")
    pe.add_argument("--trials", type=int, help="cells per camera (default 10)")
    pe.add_argument("--cameras", default="zivid-one-plus-m,kinect360", help="cameras (default both)")
    pe.add_argument("--frames", type=int, help=f"frames per KinectFusion scan (default {SCAN_FRAMES})")
    trial_common(pe, default_out="cubecal-peers", target=False)

    every = ssub.add_parser("all", help="every study for both cameras (compare-cameras, then the error budget per camera)",
                            description=f"Default counts {ALL_DEFAULTS}; --quick uses {ALL_QUICK}.")
    every.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    every.add_argument("--out", default="cubecal-study", help="output folder (default ./cubecal-study)")
    every.add_argument("--quick", action="store_true", help=f"reduced counts for CI: {ALL_QUICK}")
    add_robot(every)
    add_target(every)
    every.set_defaults(func=run_study)
