"""``cubecal study drift``: how small a bump of the camera the touch-free check sees (issue 31).

Per camera and seed, the twin calibrates the default cell once (its touches, its capture, the calibrator's answer), then
bumps the camera on its mount by each size in turn and takes one check capture at the calibration's pose, which
``calib.check_drift`` judges with the calibration's own files (:func:`sim.twin.run.run_twin` with ``TwinConfig.bump``).
Translations and rotations are bumped apart, each in a direction drawn from the seed and the size. The calibration is
the same for every size of a seed (the bump acts after it, and the twin's capture and vertex caches hand it over), and
so is the check capture's noise: the sizes of one seed differ in the bump alone, so the power curve is not jagged by the
draws.

Files: ``drift_trials.csv`` (one row per check), ``drift.csv`` (per camera and size: ``camera, bump_mm, bump_deg,
trials, detected, false_alarm``, the detection rate, the median estimated and true shift of the working point, and the
share of checks whose estimated shift lies within its bound of the true one), ``drift.png`` (the power curves) and
``summary.json`` (the goals, per camera).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from calib import InputError

__all__ = ["DRIFT_TRANSLATIONS_MM", "DRIFT_ROTATIONS_DEG", "DRIFT_CAMERAS", "QUICK_DRIFT", "drift_trial", "run_drift", "summarise_drift", "print_drift", "replot_drift"]

#: Bump sizes: translations (mm, no rotation) and rotations (deg, no translation); 0 is the check of an unmoved camera.
DRIFT_TRANSLATIONS_MM = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0)
DRIFT_ROTATIONS_DEG = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
DRIFT_CAMERAS = ("zivid-one-plus-m", "kinect360")
#: ``--quick``: two seeds per camera, a few sizes.
QUICK_DRIFT = {"seeds": 2, "translations_mm": (0.0, 1.0, 5.0), "rotations_deg": (0.5,)}
TRIAL_COLUMNS = ("camera", "seed", "bump_mm", "bump_deg", "verdict", "detected", "estimated_shift_mm", "true_shift_mm", "bound_mm",
                 "estimate_error_mm", "within_bound", "estimated_rotation_deg", "bound_rotation_deg", "refusal", "wall_s")
SUMMARY_COLUMNS = ("camera", "bump_mm", "bump_deg", "trials", "detected", "false_alarm", "detection_rate", "median_estimated_shift_mm",
                   "median_true_shift_mm", "within_bound")
#: Issue 31's goals.
GOALS = {"false_alarm_max": 0.05, "zivid_2mm_detection_min": 0.95, "within_bound_min": 0.90, "detection_level": 0.95}


def _sizes(translations_mm, rotations_deg) -> list[tuple[float, float]]:
    return [(float(t), 0.0) for t in translations_mm] + [(0.0, float(r)) for r in rotations_deg]


def drift_trial(spec: dict) -> dict:
    """One seed of one camera, every bump size of ``spec["sizes"]`` ((mm, deg) pairs): ``{"rows": [...]}``, one row per check.

    A calibration the calibrator refuses, or a cell the twin cannot set up, gives rows with that reason and no verdict:
    the check had nothing to check."""
    from ..cell.scene import SetupError
    from ..cell.touch import TouchError
    from ..sensors.fusion import FusionError
    from ..twin.bump import Bump
    from ..twin.run import TwinConfig, run_twin

    import calib

    rows = []
    for index, (size_mm, size_deg) in enumerate(spec["sizes"]):
        t0 = time.perf_counter()
        bump = Bump.drawn(size_mm, size_deg, np.random.default_rng([spec["seed"], index]))
        row = {"camera": spec["camera"], "seed": spec["seed"], "bump_mm": size_mm, "bump_deg": size_deg}
        try:
            check = run_twin(TwinConfig(camera=spec["camera"], seed=spec["seed"], bump=bump), capture_cache=spec.get("capture_cache")).check
        except (SetupError, TouchError, FusionError, calib.CalibrationError) as exc:
            check, row["refusal"] = None, "calibration: " + str(exc).splitlines()[0]
        d = None if check is None else check.drift
        if check is not None and d is None:
            row["refusal"] = "check: " + check.refusal
        if d is not None:
            true_vec = check.true_working_point_shift_mount_m
            est_vec = d.working_point_shift_mount_m
            error = float(np.linalg.norm(est_vec - true_vec)) if est_vec is not None else float("nan")
            row.update(verdict=d.verdict, detected=d.verdict == "moved", estimated_shift_mm=d.working_point_shift_m * 1e3,
                       true_shift_mm=float(np.linalg.norm(true_vec)) * 1e3, bound_mm=d.bound_working_point_m * 1e3, estimate_error_mm=error * 1e3,
                       within_bound=bool(error <= d.bound_working_point_m), estimated_rotation_deg=float(np.degrees(d.rotation_rad)),
                       bound_rotation_deg=float(np.degrees(d.bound_rotation_rad)), refusal="")
        row["wall_s"] = time.perf_counter() - t0
        rows.append({k: row.get(k, "") for k in TRIAL_COLUMNS})
    return {"rows": rows}


def run_drift(out: Path, *, seeds: int = 20, seed: int = 0, cameras: tuple[str, ...] = DRIFT_CAMERAS, translations_mm=DRIFT_TRANSLATIONS_MM,
              rotations_deg=DRIFT_ROTATIONS_DEG, workers: int = 1, executor: str = "process", scheduler: str | None = None, progress: bool = True) -> dict:
    """Run the drift study into ``out`` (module docstring) and return its summary.

    Parameters
    ----------
    out : Path
        The study's folder (created).
    seeds : int
        Calibrations per camera (the twin's seeds ``seed``, ``seed + 1``, ...), each checked at every bump size.
    seed : int
        The first seed.
    cameras : tuple of str
        The cameras.
    translations_mm, rotations_deg : sequences of float
        The bump sizes (0 mm: an unmoved camera, for the false alarms).
    workers, executor, scheduler
        As for :func:`sim.sweeps.run_sweep`: one spec per camera and seed.
    progress : bool
        Show a progress bar.
    """
    from calib import write_json

    from ..sensors.camera import PROFILES
    from ..sweeps.sweep import executor_map
    from .common import progress_bar

    if seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {seeds}")
    unknown = [c for c in cameras if c not in PROFILES]
    if unknown:
        raise InputError(f"--cameras: unknown camera {unknown[0]!r}; expected some of {', '.join(PROFILES)}")
    sizes = _sizes(translations_mm, rotations_deg)
    if any(mm < 0 or deg < 0 for mm, deg in sizes) or not sizes:
        raise InputError("bump sizes must be numbers >= 0, at least one")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # The twin's capture cache, so that every size of a seed checks the same calibration (a scan is kept on disk, a single
    # shot in the worker's memory); a scratch folder, removed with its scans when the study is done.
    cache = Path(tempfile.mkdtemp(prefix="cubecal-drift-captures-"))
    try:
        specs = [{"camera": c, "seed": seed + s, "sizes": sizes, "capture_cache": str(cache)} for c in cameras for s in range(seeds)]
        bar = progress_bar(len(specs), "drift", unit="calibration") if progress else None
        rows: list[dict] = []
        for result in executor_map(specs, workers=workers, executor=executor, scheduler=scheduler, fn=drift_trial):
            rows.extend(result["rows"])
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    rows.sort(key=lambda r: (cameras.index(r["camera"]), r["bump_deg"] > 0, r["bump_mm"], r["bump_deg"], r["seed"]))
    _write_csv(out / "drift_trials.csv", TRIAL_COLUMNS, rows)
    summary = summarise_drift(rows)
    summary.update(seed=seed, seeds=seeds, cameras_run=list(cameras))
    _write_csv(out / "drift.csv", SUMMARY_COLUMNS, summary["table"])
    write_json(out / "summary.json", summary)
    plot_drift(summary, out / "drift.png")
    return summary


def _write_csv(path: Path, columns, rows: list[dict]) -> None:
    """``rows`` (dicts) under ``columns`` with the studies' one CSV writer (``sim.studies.common.write_csv``)."""
    from .common import write_csv

    write_csv(path, list(columns), [tuple(r.get(k, "") for k in columns) for r in rows])


def summarise_drift(rows: list[dict]) -> dict:
    """Per camera and bump size: the checks, how many said ``moved``, the false-alarm rate (no bump), the median estimated
    and true shift, the share within the bound; per camera, the smallest translation and rotation detected in at least 95 %
    of the checks and the goals (``GOALS``)."""
    table, cameras = [], list(dict.fromkeys(r["camera"] for r in rows))
    for camera in cameras:
        for mm, deg in dict.fromkeys((r["bump_mm"], r["bump_deg"]) for r in rows if r["camera"] == camera):
            sel = [r for r in rows if r["camera"] == camera and r["bump_mm"] == mm and r["bump_deg"] == deg and r["verdict"] != ""]
            n, detected = len(sel), sum(bool(r["detected"]) for r in sel)
            unmoved = mm == 0 and deg == 0
            table.append({"camera": camera, "bump_mm": mm, "bump_deg": deg, "trials": n, "detected": detected,
                          "false_alarm": (detected / n if n else float("nan")) if unmoved else "",
                          "detection_rate": detected / n if n else float("nan"),
                          "median_estimated_shift_mm": float(np.median([r["estimated_shift_mm"] for r in sel])) if n else float("nan"),
                          "median_true_shift_mm": float(np.median([r["true_shift_mm"] for r in sel])) if n else float("nan"),
                          "within_bound": float(np.mean([bool(r["within_bound"]) for r in sel])) if n else float("nan")})
    per_camera = {}
    for camera in cameras:
        t = [x for x in table if x["camera"] == camera]
        level = GOALS["detection_level"]
        smallest_mm = min((x["bump_mm"] for x in t if x["bump_mm"] > 0 and x["detection_rate"] >= level), default=None)
        smallest_deg = min((x["bump_deg"] for x in t if x["bump_deg"] > 0 and x["detection_rate"] >= level), default=None)
        checks = [r for r in rows if r["camera"] == camera and r["verdict"] != ""]
        zero = next((x for x in t if x["bump_mm"] == 0 and x["bump_deg"] == 0), None)
        two = next((x for x in t if x["bump_mm"] == 2.0 and x["bump_deg"] == 0), None)
        per_camera[camera] = {"checks": len(checks), "refused": sum(1 for r in rows if r["camera"] == camera and r["verdict"] == ""),
                              "false_alarm": None if zero is None else zero["false_alarm"],
                              "detection_at_2mm": None if two is None else two["detection_rate"],
                              "smallest_translation_detected_95_mm": smallest_mm, "smallest_rotation_detected_95_deg": smallest_deg,
                              "within_bound": float(np.mean([bool(r["within_bound"]) for r in checks])) if checks else None,
                              "bound_median_mm": float(np.median([r["bound_mm"] for r in checks])) if checks else None}
    goals = {}
    for camera, c in per_camera.items():
        goals[f"{camera}: false alarms <= 5 %"] = c["false_alarm"] is not None and c["false_alarm"] <= GOALS["false_alarm_max"]
        goals[f"{camera}: estimate within its bound >= 90 %"] = c["within_bound"] is not None and c["within_bound"] >= GOALS["within_bound_min"]
    not_measured = []
    if "zivid-one-plus-m" in per_camera:
        z = per_camera["zivid-one-plus-m"]["detection_at_2mm"]
        if z is None:
            not_measured.append("zivid-one-plus-m: 2 mm detected >= 95 % (no 2 mm bump in this study)")
        else:
            goals["zivid-one-plus-m: 2 mm detected >= 95 %"] = z >= GOALS["zivid_2mm_detection_min"]
    return {"table": table, "cameras": per_camera, "goals": goals, "goals_not_measured": not_measured,
            "goals_met": bool(goals) and all(goals.values()) and not not_measured, "goal_values": GOALS}


def plot_drift(summary: dict, path: Path) -> None:
    """The power curves: the share of checks that said ``moved`` against the bump's size, translations and rotations, one
    line per camera, the 95 % detection and 5 % false-alarm levels drawn."""
    from .common import plt, save_figure

    fig, axes = plt().subplots(1, 2, figsize=(10, 4), sharey=True)
    for camera in dict.fromkeys(x["camera"] for x in summary["table"]):
        t = [x for x in summary["table"] if x["camera"] == camera]
        moves = sorted((x["bump_mm"], x["detection_rate"]) for x in t if x["bump_deg"] == 0)
        turns = sorted((x["bump_deg"], x["detection_rate"]) for x in t if x["bump_deg"] > 0 or x["bump_mm"] == 0)
        if moves:
            axes[0].plot(*zip(*moves), "o-", label=camera)
        if turns:
            axes[1].plot(*zip(*turns), "o-", label=camera)
    for ax, xlabel in zip(axes, ("translation of the camera on its mount (mm)", "rotation of the camera on its mount (deg)")):
        ax.axhline(GOALS["detection_level"], color="grey", ls=":", lw=1)
        ax.axhline(GOALS["false_alarm_max"], color="grey", ls="--", lw=1)
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("checks that said 'moved'")
    axes[0].legend()
    fig.suptitle("cubecal check: detection of a bumped camera (dotted 95 %, dashed 5 % false alarms)")
    save_figure(fig, path, dpi=110, format="png")


def replot_drift(out: Path) -> None:
    """Redraw ``drift.png`` in ``out`` from its ``drift.csv`` (the table the power curves show), writing nothing else.

    Raises
    ------
    calib.InputError
        ``out`` lacks ``drift.csv``.
    """
    from .common import read_csv, replot_folder

    def draw() -> None:
        table = read_csv(out / "drift.csv", numbers=("bump_mm", "bump_deg", "detection_rate"))
        plot_drift({"table": table}, out / "drift.png")

    replot_folder(out, command="cubecal study drift", needs=("drift.csv",), draw=draw)


def print_drift(summary: dict, out: Path) -> None:
    """The study's table and goals, as ``cubecal study drift`` prints them."""
    print(f"{'camera':18s} {'bump':>10s} {'checks':>6s} {'moved':>6s} {'rate':>6s} {'est. shift':>11s} {'true shift':>11s} {'in bound':>8s}")
    for x in summary["table"]:
        size = f"{x['bump_mm']:g} mm" if x["bump_deg"] == 0 else f"{x['bump_deg']:g} deg"
        print(f"{x['camera']:18s} {size:>10s} {x['trials']:6d} {x['detected']:6d} {x['detection_rate']:6.2f} {x['median_estimated_shift_mm']:9.3f} mm "
              f"{x['median_true_shift_mm']:8.3f} mm {x['within_bound']:8.2f}")
    for camera, c in summary["cameras"].items():
        print(f"  {camera}: false alarms {c['false_alarm']}, smallest bump seen in 95 % of checks: {c['smallest_translation_detected_95_mm']} mm, "
              f"{c['smallest_rotation_detected_95_deg']} deg; median bound {c['bound_median_mm']:.3f} mm" if c["bound_median_mm"] is not None else f"  {camera}: no check")
    for goal, met in summary["goals"].items():
        print(f"  goal {goal}: {'met' if met else 'NOT met'}")
    for goal in summary["goals_not_measured"]:
        print(f"  goal {goal}: not measured")
    print(f"  wrote {out / 'drift.csv'}, {out / 'drift_trials.csv'}, {out / 'drift.png'} and {out / 'summary.json'}")
