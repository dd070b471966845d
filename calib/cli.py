"""The calibrator's commands (``cubecal calibrate``). Only numpy and Open3D are needed to run them."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ._calibrate import calibrate, report_dict
from ._errors import CalibrationError, InputError, PlaneDetectionError
from ._io import read_cloud, read_points, write_json, write_matrix
from ._target import load_target

__all__ = ["add_calibrate_command", "refuse_overwrite"]


def refuse_overwrite(path: Path, force: bool, what: str) -> None:
    if path.exists() and not force:
        raise InputError(f"{what} {path} already exists; pass --force to replace it")


def check_output(path: Path, force: bool, what: str) -> None:
    """Refuse an output that would replace a file without --force, or that cannot be written, before any work."""
    refuse_overwrite(path, force, what)
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a file name")
    if not path.parent.exists():
        raise InputError(f"{what} {path}: folder {path.parent} does not exist")


def _run_calibrate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    check_output(out, args.force, "matrix file")
    if args.report:
        check_output(Path(args.report), args.force, "report file")
    target = load_target(args.target)
    touched = read_points(args.points)
    if len(touched) != target.n_vertices:
        raise InputError(f"points file {args.points} has {len(touched)} rows; the target {target.name!r} needs {target.n_vertices}, one per vertex in touch order")
    cloud = read_cloud(args.cloud, units=args.cloud_units)
    try:
        cal = calibrate(touched, cloud, target=target, rng=np.random.default_rng(args.seed))
    except CalibrationError as exc:
        raise type(exc)(f"cloud {args.cloud}: {exc}") if not isinstance(exc, PlaneDetectionError) else PlaneDetectionError(f"cloud {args.cloud}: {exc}", found=exc.found, needed=exc.needed) from None
    report = report_dict(cal) | {"points_file": str(args.points), "cloud_file": str(args.cloud), "seed": args.seed, "target": target.source}
    # Write the report first: if anything fails, no matrix claims a success.
    if args.report:
        write_json(args.report, report)
    write_matrix(out, cal.base_from_camera, comment=f"from {args.points} and {args.cloud}, seed {args.seed}")
    print(f"base_from_camera written to {out} (translation in mm)")
    print(f"vertices: {len(cal.vertex_ids)}, residual RMS {cal.rms_m * 1e3:.4f} mm, max {cal.residual_norms_m.max() * 1e3:.4f} mm")
    print(f"{'vertex':>6} {'residual_mm':>12} {'condition':>10}  derived faces")
    for vid, r, c, d in zip(cal.vertex_ids, cal.residual_norms_m, cal.vertex_conditions, cal.vertex_derived):
        print(f"{vid:>6} {r * 1e3:>12.4f} {c:>10.3f}  {', '.join(d) or '-'}")
    return 0


def add_calibrate_command(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser(
        "calibrate",
        help="calibrate camera -> robot base from a points file and a cloud (the real-data path)",
        description="Run the paper's method on files: RANSAC planes in the cloud, labelled faces, vertices by plane "
        "intersection, and the rigid transform by SVD. Writes base_from_camera (4x4, translation in mm).",
    )
    p.add_argument("--points", required=True, help="touched vertices in the robot base frame, one 'x y z' per line in touch order (mm unless '# units: m')")
    p.add_argument("--cloud", required=True, help="point cloud in the camera optical frame (PLY, PCD, XYZ, NPY)")
    p.add_argument("--out", required=True, help="matrix file to write (base_from_camera, translation in mm)")
    p.add_argument("--report", help="JSON report to write (residuals, conditioning, planes)")
    p.add_argument("--seed", type=int, default=0, help="seed of the RANSAC sampling (default 0)")
    p.add_argument("--cloud-units", choices=("m", "mm"), default="m", help="unit of the cloud's coordinates (default m; Zivid exports mm)")
    p.add_argument("--target", help="target description JSON (default: assets/targets/three_cubes.json)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.set_defaults(func=_run_calibrate)
