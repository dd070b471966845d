"""``cubecal check``: is a forearm calibration still good? A touch-free drift check from one new capture (issue 31).

The calibration comes as ``cubecal calibrate``'s report (``--calibration``: the mount, the touched points, the robot and
the calibration's uncertainty) or as its matrix file (``--mount``, with ``--points`` and ``--robot``; the bound then
leaves the calibration's own uncertainty out, and says so). The new capture is a cloud and its joints. The check itself
is :func:`calib.check_drift`. ``--history FILE`` appends one row per check to a CSV that only this command writes;
``--plot FILE`` draws such a history as a PNG with its bounds.

Exit codes follow ``verify``'s: 0 the calibration holds, 1 cannot tell, 2 the camera moved or bad input.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..arm import DRIFT_VERDICTS, arm_accuracy_m, check_drift
from ..cameras import CAMERA_MODELS, camera_model
from ..errors import InputError
from ..geometry import check_rigid, invert_transform
from ..io import atomic_write, check_output_file, file_owner, write_json
from ..pipeline import locate_in_cloud
from ._arm import add_arm_options, arm_from_args, camera_at_joints, mounted_camera_at
from ._common import _warn, check_output
from ._main import _add_common, _detection_options, _read_inputs

__all__ = ["add_check_command", "HISTORY_COLUMNS", "ReportedUncertainty", "read_history"]

EXIT_HOLDS, EXIT_CANNOT_TELL, EXIT_MOVED = 0, 1, 2
#: The command that writes a history, as the folder's manifest records it: a history of another origin is not appended to.
_COMMAND = "cubecal check"
#: The history CSV's columns, in order (lengths in mm, angles in degrees, time in UTC).
HISTORY_COLUMNS = ("time_utc", "cloud", "joints", "joint_convention", "joint_unit", "verdict", "working_point_shift_mm", "bound_working_point_mm",
                   "rotation_deg", "bound_rotation_deg", "move_x_mount_mm", "move_y_mount_mm", "move_z_mount_mm", "move_translation_mm",
                   "vertices_used", "target_moved_mm", "calibration_uncertainty")


class ReportedUncertainty:
    """A calibration's uncertainty as its report states it: the covariance at its working point (base frame) and of its
    rotation. The target has not moved, so the new capture's working point (the target's place) is the calibration's,
    and the point covariance is taken there whatever point is asked."""

    def __init__(self, cov_working_point_m2: np.ndarray, cov_rotation_rad2: np.ndarray, cov_rotation_total_rad2: np.ndarray | None = None) -> None:
        self.cov_working_point_m2 = cov_working_point_m2
        self.cov_rotation_rad2 = cov_rotation_rad2
        # The rotation with the camera's per-capture error and the model fit's (a report written before it held only the residuals').
        self.cov_rotation_total_rad2 = cov_rotation_rad2 if cov_rotation_total_rad2 is None else cov_rotation_total_rad2

    def point_covariance_m2(self, point_base: np.ndarray) -> np.ndarray:
        return self.cov_working_point_m2


def _matrix3(value, what: str) -> np.ndarray:
    a = np.asarray(value, float)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)) or np.any(np.linalg.eigvalsh(0.5 * (a + a.T)) < -1e-12 * max(1.0, float(np.abs(a).max()))):
        raise InputError(f"{what}: expected a 3x3 covariance (symmetric, not negative)")
    return a


def _read_calibration_report(path: str) -> dict:
    """The parts of ``cubecal calibrate --report`` a check needs, checked: a forearm calibration with its uncertainty."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--calibration {path}: file not found; give cubecal calibrate's --report JSON of a forearm calibration")
    try:
        report = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--calibration {path}: not a JSON report ({exc.__class__.__name__}); give cubecal calibrate's --report JSON") from None
    if not isinstance(report, dict) or "base_from_camera" not in report or "uncertainty" not in report:
        raise InputError(f"--calibration {path}: not a cubecal calibrate report (no base_from_camera and uncertainty); give its --report JSON")
    if "mount_from_camera" not in report or not isinstance(report.get("robot"), dict):
        raise InputError(f"--calibration {path}: a calibration without capture joints (no mount_from_camera); a check needs a forearm calibration "
                         "(cubecal calibrate --robot ... --joints ...)")
    if report.get("units", {}).get("translation") != "mm":
        raise InputError(f"--calibration {path}: the report's translations are not in mm as cubecal writes them")
    u = report["uncertainty"]
    if "working_point_covariance_mm2" not in u:
        raise InputError(f"--calibration {path}: the report has no working_point_covariance_mm2 (written by an older cubecal); calibrate again, "
                         "or give --mount and --points to check without the calibration's uncertainty")

    def matrix(key: str) -> np.ndarray:
        m = np.asarray(report[key], float)
        if m.shape != (4, 4):
            raise InputError(f"--calibration {path}: {key} is not a 4x4 matrix")
        m = m.copy()
        m[:3, 3] *= 1e-3
        return check_rigid(m, f"--calibration {path}: {key}")

    return {"base_from_camera": matrix("base_from_camera"), "mount_from_camera": matrix("mount_from_camera"), "robot": report["robot"],
            "points_file": report.get("points_file"), "target": report.get("target"),
            "uncertainty": ReportedUncertainty(_matrix3(u["working_point_covariance_mm2"], f"--calibration {path}: working_point_covariance_mm2") * 1e-6,
                                               _matrix3(u["rotation_covariance_rad2"], f"--calibration {path}: rotation_covariance_rad2"),
                                               None if "rotation_covariance_total_rad2" not in u else
                                               _matrix3(u["rotation_covariance_total_rad2"], f"--calibration {path}: rotation_covariance_total_rad2")),
            "robot_accuracy_sigma_m": float(u.get("robot_accuracy_sigma_mm") or 0.0) * 1e-3}


def _history_check(path: Path) -> bytes:
    """The history's bytes so far (empty for a new file); a file that this command did not write is refused."""
    if path.is_dir():
        raise InputError(f"--history {path}: is a folder, expected a CSV file name")
    if not path.parent.is_dir():
        raise InputError(f"--history {path}: folder {path.parent} does not exist")
    if not path.exists():
        return b""
    owner = file_owner(path)
    if owner != _COMMAND:
        who = f"written by {owner}" if owner else "not written by cubecal check, or changed since"
        raise InputError(f"--history {path}: {who}; cubecal check appends only to its own history: give a new file")
    data = path.read_bytes()
    first = data.decode("utf-8").splitlines()[:1]
    if first != [",".join(HISTORY_COLUMNS)]:
        raise InputError(f"--history {path}: its columns are not a check history's ({', '.join(HISTORY_COLUMNS[:3])}, ...); give a new file")
    return data


def read_history(path: str | Path) -> list[dict]:
    """The rows of a check history CSV (``--history``), values as written (strings)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--plot {path}: file not found; give a history CSV written by cubecal check --history")
    with open(p, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != HISTORY_COLUMNS:
            raise InputError(f"--plot {path}: not a check history (its columns are not {', '.join(HISTORY_COLUMNS[:3])}, ...)")
        rows = list(reader)
    if not rows:
        raise InputError(f"--plot {path}: the history has no checks yet")
    return rows


def _plot_history(src: str, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_history(src)
    x = np.arange(1, len(rows) + 1)

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] not in ("", "nan") else np.nan for r in rows])

    colours = {"holds": "tab:green", "moved": "tab:red", "cannot tell": "tab:gray"}
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    for ax, value, bound, label in ((axes[0], "working_point_shift_mm", "bound_working_point_mm", "apparent move at the working point (mm)"),
                                    (axes[1], "rotation_deg", "bound_rotation_deg", "apparent rotation (degrees)")):
        ax.step(x, col(bound), where="mid", color="black", linestyle="--", linewidth=1, label="bound (a camera that has not moved)")
        for verdict in DRIFT_VERDICTS:
            pick = np.array([r["verdict"] == verdict for r in rows])
            if pick.any():
                ax.plot(x[pick], col(value)[pick], "o", color=colours[verdict], label=verdict)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8, framealpha=0.9)
    axes[1].set_xlabel("check (in the order of the history)")
    axes[1].set_xticks(x if len(x) <= 20 else np.linspace(1, len(x), 10).round().astype(int))
    fig.suptitle(f"is the calibration still good? {len(rows)} checks ({Path(src).name})", fontsize=10)
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def _history_row(result, *, cloud: str, joints: dict, with_calibration: bool) -> dict:
    d = result.as_dict()
    move = d["move_translation_mount_mm"]
    return {"time_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"), "cloud": cloud,
            "joints": " ".join(f"{v:g}" for v in joints["as_given"]), "joint_convention": joints["convention"], "joint_unit": joints["unit"],
            "verdict": d["verdict"], "working_point_shift_mm": f"{d['working_point_shift_mm']:.4f}", "bound_working_point_mm": f"{d['bound95_working_point_mm']:.4f}",
            "rotation_deg": f"{d['move_rotation_deg']:.5f}", "bound_rotation_deg": f"{d['bound95_rotation_deg']:.5f}",
            "move_x_mount_mm": f"{move[0]:.4f}", "move_y_mount_mm": f"{move[1]:.4f}", "move_z_mount_mm": f"{move[2]:.4f}",
            "move_translation_mm": f"{d['move_translation_mm']:.4f}", "vertices_used": d["vertices_used"],
            "target_moved_mm": "" if d["target_moved_mm"] is None else f"{d['target_moved_mm']:.4f}",
            "calibration_uncertainty": "included" if with_calibration else "left out"}


def _run_check(args: argparse.Namespace) -> int:
    if args.plot:
        others = [f for f, v in (("--calibration", args.calibration), ("--mount", args.mount), ("--cloud", args.cloud), ("--history", args.history),
                                 ("--report", args.report)) if v]
        if others:
            raise InputError(f"--plot draws a history and checks nothing: leave out {', '.join(others)}")
        out = Path(args.plot_out) if args.plot_out else Path(args.plot).with_suffix(".png")
        if out.resolve() == Path(args.plot).resolve():
            raise InputError(f"--plot-out {out}: the same file as the history")
        check_output(out, args.force, "figure")
        _plot_history(args.plot, out)
        print(f"history of {len(read_history(args.plot))} checks drawn to {out}")
        return EXIT_HOLDS
    if bool(args.calibration) == bool(args.mount):
        raise InputError("give --calibration (cubecal calibrate's --report of a forearm calibration) or --mount with --points and --robot, one of them")
    if not 0.5 <= args.level < 1.0:
        raise InputError(f"--level {args.level:g}: expected the bounds' probability, at least 0.5 and below 1 (default 0.95)")
    if not args.cloud or not args.joints:
        raise InputError("a check needs the new capture: --cloud (its point cloud) and --joints (the arm's joints when it was taken)")
    if args.report:
        check_output(Path(args.report), args.force, "report file")
    history = Path(args.history) if args.history else None
    if history is not None:
        if args.report and history.resolve() == Path(args.report).resolve():
            raise InputError(f"--history {history}: the same file as --report")
        before = _history_check(history)
    reported = None
    if args.calibration:
        reported = _read_calibration_report(args.calibration)
        robot = reported["robot"]
        args.robot = args.robot or robot["name"]
        if args.mount_link and args.mount_link != robot["mount_link"]:
            raise InputError(f"--mount-link {args.mount_link}: the calibration's mount link is {robot['mount_link']}")
        args.mount_link = robot["mount_link"]
        if args.points is None:
            args.points = reported["points_file"]
            if not args.points or not Path(args.points).is_file():
                raise InputError(f"--calibration {args.calibration}: its points file {args.points} is not there; give the touched points with --points")
        if args.target is None:
            args.target = reported["target"]
    elif not args.points or not args.robot:
        raise InputError("--mount needs --points (the touched vertices of the calibration) and --robot (the arm)")
    if not args.camera_model:
        raise InputError(f"--camera-model: the camera's datasheet is needed for the new capture's own errors ({', '.join(sorted(CAMERA_MODELS))})")
    model = camera_model(args.camera_model)
    if reported is not None:  # the mount as the report states it, written where base_from_camera_at reads it
        mount_from_camera = reported["mount_from_camera"]
        base_from_camera_now, pose = camera_at_joints(args, arm_from_args(args), mount_from_camera, args.mount_link)
    else:
        mount_from_camera, base_from_camera_now, pose = mounted_camera_at(args, command="check")
    base_from_mount = base_from_camera_now @ invert_transform(mount_from_camera)
    target, points, _, touched, declared, cloud = _read_inputs(args)
    located = locate_in_cloud(cloud, target=target, rng=np.random.default_rng(args.seed), detection=_detection_options(args), intrinsics=args.intrinsics,
                              estimator=args.estimator)
    if args.robot_accuracy_mm is not None:
        accuracy, accuracy_source = args.robot_accuracy_mm * 1e-3, "--robot-accuracy-mm"
    elif reported is not None:
        accuracy, accuracy_source = reported["robot_accuracy_sigma_m"], "the calibration's report"
    else:
        accuracy, accuracy_source = arm_accuracy_m(args.arm_kinematics), f"the class value of an arm with {args.arm_kinematics} kinematics (--arm-kinematics)"
    if reported is None:
        _warn("check", "--mount carries no uncertainty of the calibration: the bound leaves it out (give --calibration, the calibrate report, to include it)")
    result = check_drift(touched, declared, located, base_from_mount, mount_from_camera, target=target,
                         calibration_uncertainty=None if reported is None else reported["uncertainty"],
                         base_from_camera_calibrated=None if reported is None else reported["base_from_camera"], camera_model=model,
                         robot_accuracy_sigma_m=accuracy, level=args.level)
    d = result.as_dict()
    print(f"check of {args.calibration or args.mount} at joints {', '.join(f'{v:g}' for v in pose['joints']['as_given'])} "
          f"({pose['joints']['convention']}, {pose['joints']['unit']}): verdict {result.verdict}")
    for reason in result.reasons:
        print(f"  {reason}")
    if np.isfinite(result.working_point_shift_m):
        m = d["move_translation_mount_mm"]
        print(f"  apparent move: {d['working_point_shift_mm']:.3f} mm at the working point ({d['working_distance_mm']:.0f} mm away), "
              f"camera origin {d['move_translation_mm']:.3f} mm (mount frame x {m[0]:.3f}, y {m[1]:.3f}, z {m[2]:.3f}), rotation {d['move_rotation_deg']:.4f} deg")
        print(f"  bounds ({args.level * 100:g} % together, for a camera that has not moved): {d['bound95_working_point_mm']:.3f} mm, {d['bound95_rotation_deg']:.4f} deg; "
              f"{result.vertices_used} vertices, residual RMS {d['residual_rms_mm']:.3f} mm")
    print(f"  the arm's absolute accuracy in the bound: {accuracy * 1e3:.3g} mm per axis ({accuracy_source})")
    report = {"verdict": result.verdict, "check": d, "calibration": str(args.calibration or args.mount), "calibration_uncertainty_included": reported is not None,
              "cloud_file": str(args.cloud), "points_file": str(args.points), **pose, "camera_model": args.camera_model, "level": args.level,
              "robot_accuracy_sigma_mm": accuracy * 1e3, "robot_accuracy_source": accuracy_source, **points.info(), **cloud.info(),
              "units": {"lengths": "mm", "angles": "deg"}}
    if args.report:
        write_json(args.report, report)
    if history is not None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
        if not before:
            writer.writeheader()
        writer.writerow(_history_row(result, cloud=str(args.cloud), joints=pose["joints"], with_calibration=reported is not None))
        check_output_file(history, force=True, what="history")  # this command's own file (checked above): recorded, then replaced whole
        data = before + buf.getvalue().encode("utf-8")
        atomic_write(history, lambda tmp: tmp.write_bytes(data))
        print(f"  history: row {len(data.decode('utf-8').splitlines()) - 1} appended to {history}")
    if result.verdict == "moved":
        print(f"cubecal check: error: the camera moved: {result.reasons[0]}; recalibrate (cubecal calibrate) before relying on it", file=sys.stderr)
        return EXIT_MOVED
    if result.verdict == "cannot tell":
        _warn("check", f"cannot tell ({'; '.join(result.reasons)})")
        return EXIT_CANNOT_TELL
    return EXIT_HOLDS


def add_check_command(sub: "argparse._SubParsersAction", *, robot_resolver=None) -> None:
    """``cubecal check``: the drift check of a forearm calibration (module docstring)."""
    p = sub.add_parser("check", help="is the calibration still good? a touch-free check of a forearm camera from one new capture of the unmoved target",
                       description="Find the target in a new capture, predict where the calibration says it should be (from the touched vertices and the "
                                   "arm's joints), and report the camera's apparent move on its mount, with a bound for a camera that has not moved. "
                                   "The target must not have moved since it was touched. Exit 0 holds, 1 cannot tell, 2 moved or bad input. "
                                   "--plot draws a --history file instead.")
    p.add_argument("--calibration", help="cubecal calibrate's --report JSON of a forearm calibration (the mount, the touched points, the robot, "
                                         "and the calibration's uncertainty, which the bound then includes)")
    p.add_argument("--mount", help="or the mount_from_camera matrix file (cubecal calibrate --mount-out), with --points and --robot; the bound then "
                                   "leaves the calibration's own uncertainty out")
    p.add_argument("--camera-model", choices=sorted(CAMERA_MODELS), help="the camera's datasheet: the new capture's own per-capture errors and its noise limit (required)")
    p.add_argument("--robot-accuracy-mm", type=float, default=None,
                   help="the arm's absolute accuracy at the new pose, per axis (default: the calibration report's, else --arm-kinematics's class value)")
    p.add_argument("--arm-kinematics", choices=("uncalibrated", "calibrated"), default="uncalibrated",
                   help="with --mount and no --robot-accuracy-mm: the class value of the arm's absolute accuracy (default uncalibrated)")
    p.add_argument("--level", type=float, default=0.95, help="the bounds' joint probability for a camera that has not moved (default 0.95)")
    p.add_argument("--history", help="CSV file to append this check to (created if missing; only a history cubecal check wrote is appended to)")
    p.add_argument("--plot", metavar="HISTORY", help="draw the history CSV HISTORY as a PNG with its bounds (--plot-out, default HISTORY with .png), and check nothing")
    p.add_argument("--plot-out", help="the PNG --plot writes (default: the history's name with .png)")
    # The capture's options as calibrate and verify read them; --points defaults to the calibration report's.
    _add_common(p, uncertainty=False, inputs_required=False,
                points_help="touched vertices of the calibration in the robot base frame (default: the --calibration report's points file)",
                cloud_help="the new capture's point cloud (camera optical frame), taken at --joints")
    add_arm_options(p, joints_help="the new capture's joint angles, J1,...,J6 (or a file of them)", resolver=robot_resolver)
    p.set_defaults(func=_run_check)
