"""The ``cubecal`` command line: the twin (``demo``) and the calibrator (``calibrate``).

Bad input ends with one line on stderr and exit code 2; nothing partial is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from calib import CalibrationError
from calib.cli import add_calibrate_command


def _progress(msg: str) -> None:
    print(f"[cubecal] {msg} ...", file=sys.stderr, flush=True)


def _run_demo(args: argparse.Namespace) -> int:
    from ._twin import TwinConfig, run_twin

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"--out {out} exists and is not a folder")
    mine = ["points.txt", "cloud.ply", "base_from_camera.txt", "report.json", "recording.rrd"]
    existing = [n for n in mine if (out / n).exists()]
    if existing:
        if not (out / "report.json").exists() and not args.force:
            raise CalibrationError(f"{out} holds {', '.join(existing)} not written by a cubecal demo; pass --force to replace them")
        print(f"[cubecal] replacing the previous demo's files in {out}", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    config = TwinConfig(camera=args.camera, seed=args.seed, noise=not args.no_noise, touch_sigma_mm=args.touch_sigma_mm, repeatability_sigma_mm=args.repeatability_sigma_mm)
    t0 = time.perf_counter()
    result = run_twin(config, out_dir=out, record=True, progress=_progress)
    wall = time.perf_counter() - t0
    e = result.errors
    print(f"cubecal demo: camera {config.camera}, seed {config.seed}, noise {'on' if config.noise else 'off'}, {len(result.capture.cloud_camera)} cloud points")
    print(f"  {'error against ground truth':<38} {'value':>12}")
    print(f"  {'rotation of base_from_camera (deg)':<38} {e['rotation_error_deg']:>12.6f}")
    print(f"  {'camera origin position (mm)':<38} {e['translation_error_mm']:>12.6f}")
    print(f"  {'mapping error at the target, max (mm)':<38} {e['target_mapping_error_max_mm']:>12.6f}")
    print(f"  {'vertex residual RMS (mm)':<38} {e['vertex_rms_mm']:>12.6f}")
    print(f"  {'vertex residual max (mm)':<38} {e['vertex_max_mm']:>12.6f}")
    print(f"  {'vertex detection error RMS (mm)':<38} {e['vertex_detection_error_rms_mm']:>12.6f}")
    print(f"  wall time {wall:.2f} s (touch {result.timings_s['touch_s']:.2f}, capture {result.timings_s['capture_s']:.2f}, calibrate {result.timings_s['calibrate_s']:.2f})")
    print(f"  wrote {', '.join(mine)} to {out}")
    if args.spawn:
        import subprocess

        # The rerun-sdk wheel ships the viewer; `python -m rerun FILE` opens it on the recording.
        subprocess.Popen([sys.executable, "-m", "rerun", str(out / "recording.rrd")])
    return 0


def _run_target(args: argparse.Namespace) -> int:
    import calib

    from ._figures import plot_target

    target = calib.load_target(args.target)
    print(f"{target.name}: {target.n_faces} faces, {target.n_vertices} vertices (target frame, mm)")
    print(f"{'vertex':>6} {'x':>8} {'y':>8} {'z':>8}  faces")
    for vid, p, f in zip(target.vertex_ids, target.vertices_target * 1e3, target.vertex_faces):
        print(f"{vid:>6} {p[0]:>8.2f} {p[1]:>8.2f} {p[2]:>8.2f}  {', '.join(target.face_names[i] for i in f)}")
    if args.figure:
        plot_target(target, args.figure)
        print(f"figure written to {args.figure}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from ._camera import PROFILES
    from ._twin import DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM

    parser = argparse.ArgumentParser(prog="cubecal", description="Eye-to-hand calibration of a robot arm with a forearm 3D camera and a three-cube target, with its digital twin.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the digital twin end to end and check the calibration against ground truth",
                          description="Touch the 15 vertices with the simulated arm, capture the target with the forearm camera, calibrate, and compare with the ground truth.")
    demo.add_argument("--camera", choices=sorted(PROFILES), default="zivid-one-plus-m", help="camera profile (default zivid-one-plus-m)")
    demo.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    demo.add_argument("--out", default="cubecal-demo", help="output folder (default ./cubecal-demo)")
    demo.add_argument("--no-noise", action="store_true", help="turn off every error source: sensor noise, touch error and robot error")
    demo.add_argument("--touch-sigma-mm", type=float, default=DEFAULT_TOUCH_SIGMA_MM, help=f"operator's touch positioning error, per axis (default {DEFAULT_TOUCH_SIGMA_MM} mm)")
    demo.add_argument("--repeatability-sigma-mm", type=float, default=DEFAULT_REPEATABILITY_SIGMA_MM,
                      help=f"robot repeatability, per axis (default {DEFAULT_REPEATABILITY_SIGMA_MM:.4f} mm: the paper's 0.006 mm mean all-vs-all distance)")
    demo.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the recording")
    demo.add_argument("--force", action="store_true", help="replace files in --out that a demo did not write")
    demo.set_defaults(func=_run_demo)
    add_calibrate_command(sub)
    tgt = sub.add_parser("target", help="describe the calibration target and draw it with its numbered vertices",
                         description="Print the target's vertices (touch order) and faces; with --figure, write a PNG of the piece with numbered vertices.")
    tgt.add_argument("--target", help="target description JSON (default: assets/targets/three_cubes.json)")
    tgt.add_argument("--figure", help="PNG to write")
    tgt.set_defaults(func=_run_target)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CalibrationError, ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"cubecal {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cubecal: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
