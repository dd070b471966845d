"""``cubecal sweep``: factors from comma lists or a TOML file, trials in parallel, resumable."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from calib import CalibrationError

from ..twin.scan_frames import NOISY_ABOVE, NOISY_FRAMES, SCAN_FRAMES

__all__ = ["add_sweep_command"]

_FLAGS = {  # CLI flag -> factor
    "camera": "camera", "robot": "robot", "distance_mm": "distance_mm", "elevation_deg": "elevation_deg", "noise_scale": "noise_scale",
    "touch_sigma_mm": "touch_sigma_mm", "repeatability_sigma_mm": "repeatability_sigma_mm", "tcp_error_mm": "tcp_error_mm",
    "vertices": "vertices", "target_x_mm": "target_x_mm", "target_y_mm": "target_y_mm", "target_yaw_deg": "target_yaw_deg",
    "detect_voxel_mm": "detect_voxel_mm", "captures": "captures", "absolute_accuracy": "absolute_accuracy",
    "frames": "frames", "noisy_frames": "noisy_frames", "estimator": "estimator", "target": "target", "stacked_fit": "stacked_fit", "table_candidates": "table_candidates",
    "arm": "arm", "robot_accuracy_mm": "robot_accuracy_mm", "scale_error_ppm": "scale_error_ppm",
}


def _split(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def sweep_spec_from_args(args: argparse.Namespace):
    """The sweep a ``cubecal sweep`` command line asks for (its ``--config`` file, then its factor options over it), and its
    worker count: ``(SweepSpec, workers)``. Refuses fewer than one trial or worker."""
    from ..sweeps.sweep import SweepSpec, check_levels, load_config

    config = load_config(args.config) if args.config else {"levels": {}}
    levels = dict(config["levels"])
    for flag, factor in _FLAGS.items():
        text = getattr(args, flag)
        if text is not None:
            levels[factor] = _split(text)
    levels = check_levels(levels)
    trials = args.trials if args.trials is not None else int(config.get("trials", 5))
    seed = args.seed if args.seed is not None else int(config.get("seed", 0))
    workers = args.workers if args.workers is not None else int(config.get("workers", 1))
    if trials < 1 or workers < 1:
        raise CalibrationError(f"--trials and --workers must be at least 1, got {trials} and {workers}")
    return SweepSpec(levels=levels, trials=trials, seed=seed), workers


def _run_sweep(args: argparse.Namespace) -> int:
    from ..sweeps.sweep import print_summary, replot_sweep, run_sweep

    if args.replot:
        out = Path(args.out)
        if not out.is_dir():
            raise CalibrationError(f"--out {out} is not a folder: --replot redraws the figures of a folder cubecal sweep wrote")
        print(f"redrew {', '.join(replot_sweep(out))} in {out} from its sweep.json and trials")
        return 0

    spec, workers = sweep_spec_from_args(args)
    if args.executor == "dask" and not args.scheduler:
        raise CalibrationError("--executor dask needs --scheduler ADDRESS (an existing Dask scheduler, e.g. tcp://10.0.0.5:8786)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"--out {out} exists and is not a folder")
    import calib

    t0 = time.perf_counter()
    # A folder holding a file cubecal did not write (as its cubecal-manifest.json lists them) is refused here, --force or not.
    with calib.output_folder(out, command="cubecal sweep", force=args.force):
        rows = run_sweep(spec, out, workers=workers, executor=args.executor, scheduler=args.scheduler, csv=args.csv, force=args.force)
    from ..sweeps.sweep import summarise

    print_summary(summarise(spec, rows))
    table = "trials.csv" if args.csv else "trials.parquet"
    print(f"  wrote {table}, trials.jsonl, summary.json, summary.md" + "".join(f", sweep_{f}.png" for f in spec.varied()) + f" to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


def add_sweep_command(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser(
        "sweep", help="accuracy sweep: the product of factor levels, N seeded twin trials per cell, in parallel and resumable",
        description="Each factor takes a comma list of levels (or a TOML file's [factors] table); their product forms cells, each run with "
        "--trials seeded twin trials (trial t has the same seed in every cell). Writes one row per trial (trials.parquet, or trials.csv "
        "with --csv), a summary per cell and one figure per varied factor. Run again with the same arguments, it skips the trials it has.")
    p.add_argument("--config", help="TOML file: [factors] with lists of levels, and optional trials, seed, workers (flags override it)")
    p.add_argument("--camera", help="camera profiles, e.g. zivid-one-plus-m,kinect360")
    p.add_argument("--robot", help="robots (see `cubecal robots`)")
    p.add_argument("--distance-mm", help="camera distances to the target's centre (with --elevation-deg)")
    p.add_argument("--elevation-deg", help="viewing angles above the table plane (with --distance-mm)")
    p.add_argument("--noise-scale", help="multipliers of every sensor error sigma")
    p.add_argument("--touch-sigma-mm", help="touch positioning errors, per axis")
    p.add_argument("--repeatability-sigma-mm", help="robot repeatability, per axis")
    p.add_argument("--tcp-error-mm", help="TCP calibration errors")
    p.add_argument("--vertices", help="numbers of touched vertices (9..15; a subset drawn per trial)")
    p.add_argument("--target-x-mm", help="target placements, world x of its footprint centre")
    p.add_argument("--target-y-mm", help="target placements, world y")
    p.add_argument("--target-yaw-deg", help="target yaws about the vertical")
    p.add_argument("--detect-voxel-mm", help="the calibrator's detection voxels (its refits always use every point; default the target's diagonal / 160)")
    p.add_argument("--captures", help="numbers of captures from different J1-J3 poses, fitted as one mount_from_camera (e.g. 1,2,4,8)")
    p.add_argument("--frames", help=f"frames of a KinectFusion scan (fused cameras only; default {SCAN_FRAMES}), e.g. 6,12,24,48")
    p.add_argument("--noisy-frames", help=f"frames of a scan whose first frame is more than {NOISY_ABOVE:g} times noisier than the "
                                          f"datasheet (default {NOISY_FRAMES}; 0: as long as --frames says), e.g. 0,24")
    p.add_argument("--estimator", help="the calibrator's vertex estimators: model (default: the joint model fit), intersect (the paper's), or both")
    p.add_argument("--stacked-fit", help="several captures' fits: auto (default: gls for the Kinect, kabsch for the Zivid), kabsch, gls (each capture's own camera error estimated too), or a list")
    p.add_argument("--table-candidates", help="planes the calibrator may take for the table, largest first: 1 (default), or e.g. 1,3 (README 'Past the wall')")
    p.add_argument("--target", help="target description files, e.g. a.json,b.json (`cubecal target --design` writes them; default the three-cube target), "
                                    "each placed for the robot's default view; a level is the path as given")
    p.add_argument("--absolute-accuracy", help="the arm's absolute-accuracy errors: 0 off (default), 1 on (sigma 0.1 mm per joint origin, 0.01 deg per joint zero)")
    p.add_argument("--arm", help="the arm's kinematics: calibrated or uncalibrated (kinematic errors drawn at that class; default: as "
                                 "--absolute-accuracy says), e.g. calibrated,uncalibrated")
    p.add_argument("--robot-accuracy-mm", help="the arm's absolute accuracy told to the calibrator, mm per axis (default: the robot description's "
                                               "class value for the arm's kinematics)")
    p.add_argument("--scale-error-ppm", help="the camera's scale drift, every cloud scaled about the camera's origin, ppm (default 0), e.g. 0,1000,3000")
    p.add_argument("--trials", type=int, help="seeded trials per cell (default 5)")
    p.add_argument("--workers", type=int, help="worker processes (default 1: in this process)")
    p.add_argument("--executor", choices=("process", "dask"), default="process", help="process pool (default) or an existing Dask cluster")
    p.add_argument("--scheduler", help="Dask scheduler address, with --executor dask")
    p.add_argument("--seed", type=int, help="sweep seed (default 0)")
    p.add_argument("--out", default="cubecal-sweep", help="output folder (default ./cubecal-sweep)")
    p.add_argument("--csv", action="store_true", help="write trials.csv instead of trials.parquet")
    p.add_argument("--replot", action="store_true", help="only redraw the figures of --out from its sweep.json and trials (nothing is run, no data "
                                                         "file changes; the other options are ignored)")
    p.add_argument("--force", action="store_true", help="start afresh in an --out holding a different sweep, replacing its files (those its "
                                                       "cubecal-manifest.json lists); a file cubecal did not write is never replaced: with one there, "
                                                       "the sweep refuses, --force or not")
    p.set_defaults(func=_run_sweep)
