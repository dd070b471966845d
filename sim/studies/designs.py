"""Which target, and how many points, for which camera? Generated designs calibrated in the twin with every error source on.

The paper's conclusions leave the question open ("realizar un análisis de la influencia del patrón de calibración en
la precisión del método, aplicando diferentes distribuciones y con variadas cantidades de puntos"). Here every
arrangement of ``calib.TARGET_ARRANGEMENTS`` (the podium of today, a staircase, an L, a pyramid, a centred tower and an offset
stack) is generated with 2 to 5 cubes (:data:`DESIGN_EDGES`), which gives 6 to 30 touchable vertices. Each design is

1. checked for turns that map it onto itself (``calib.target_symmetries``: such a piece cannot be matched to its
   model unambiguously) and in the cell for each camera (:func:`sim.twin.design.check_design_in_cell`: in view,
   every vertex located by a noise-free capture, every vertex touched); a design a camera cannot use is a row
   saying why, and is not calibrated;
2. calibrated in N seeded twin trials per camera with the twin's default error sources (touch, repeatability,
   the camera's random and correlated errors), every vertex touched, as one sweep trial each
   (:func:`sim.sweeps.run_trial` with the ``target`` factor: placed for the robot's default view).

It writes ``target_design.csv`` (one row per design and camera: the design, family, cubes, vertices, faces seen, the
work-volume error's median and 10-90 % over the trials, the predicted sigma's median, and the status),
``target_design_trials.csv`` (every trial), ``target_design.png`` (error against the number of points per family,
per camera), ``designs/<design>.json`` and ``designs/<design>.png`` (each piece with its numbered vertices).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from calib import InputError

__all__ = ["DESIGN_EDGES", "DESIGN_CAMERAS", "design_set", "run_target_design", "print_target_design"]

#: The cube edges (mm) of the generated designs, by number of cubes.
DESIGN_EDGES = {2: (60.0, 40.0), 3: (60.0, 45.0, 30.0), 4: (60.0, 45.0, 30.0, 20.0), 5: (60.0, 50.0, 40.0, 30.0, 20.0)}
DESIGN_CAMERAS = ("zivid-one-plus-m", "kinect360")
#: ``--quick``: these families and cube counts, and trials per design and camera.
QUICK = {"families": ("podium", "staircase"), "cubes": (3, 4), "trials": 2}
SUMMARY_COLUMNS = ("design", "family", "cubes", "edges_mm", "camera", "vertices", "faces_seen", "trials", "calibrated", "work_volume_rms_median_mm",
                   "work_volume_rms_p10_mm", "work_volume_rms_p90_mm", "error_at_working_point_median_mm", "predicted_sigma_median_mm", "status")
TRIAL_COLUMNS = ("design", "camera", "trial", "seed", "status", "vertices_used", "work_volume_rms_mm", "error_at_working_point_mm", "predicted_sigma_mm",
                 "residual_rms_mm", "verdict", "wall_s")


def design_set(families: tuple[str, ...] | None = None, cubes: tuple[int, ...] = tuple(DESIGN_EDGES)) -> list[dict]:
    """The generated designs: ``{"design": name, "family", "cubes", "edges_mm", "doc"}``, family by family."""
    from calib import TARGET_ARRANGEMENTS as ARRANGEMENTS, design_target

    out = []
    for family in families or tuple(ARRANGEMENTS):
        for n in cubes:
            edges = DESIGN_EDGES[n]
            name = f"{family}-{n}"
            out.append({"design": name, "family": family, "cubes": n, "edges_mm": "/".join(f"{e:g}" for e in edges),
                        "doc": design_target(family, edges, name=f"{family} {'/'.join(f'{e:g}' for e in edges)}")})
    return out


def check_trial(spec: dict) -> dict:
    """The cell check of one design and camera (a module-level function, for the pool)."""
    from ..twin.design import check_design_in_cell

    return {"design": spec["design"], "camera": spec["camera"], **check_design_in_cell(spec["path"], robot=spec["robot"], camera=spec["camera"]).as_dict()}


def run_target_design(out: Path, *, trials: int = 5, seed: int = 0, workers: int = 1, families: tuple[str, ...] | None = None,
                      cubes: tuple[int, ...] = tuple(DESIGN_EDGES), cameras: tuple[str, ...] = DESIGN_CAMERAS, robot: str = "lrmate200id",
                      progress: bool = True) -> dict:
    """Generate, check and calibrate the designs into ``out`` (module docstring); returns ``{"summary": rows, "trials": rows, "checks": rows}``."""
    from tqdm import tqdm

    from calib import atomic_write, load_target

    from ..cell.figures import plot_target
    from ..sweeps.sweep import FACTORS, executor_map, trial_seed
    from .common import write_csv

    if trials < 1:
        raise InputError(f"--trials must be at least 1, got {trials}")
    designs = design_set(families, cubes)
    folder = out / "designs"
    folder.mkdir(parents=True, exist_ok=True)
    for d in designs:
        path = folder / f"{d['design']}.json"
        atomic_write(path, lambda tmp, doc=d["doc"]: tmp.write_text(json.dumps(doc, indent=1)))
        d["path"] = str(path.resolve())
        d["vertices"] = len(d["doc"]["vertices"])
        plot_target(load_target(path), folder / f"{d['design']}.png")

    from calib import target_symmetries as symmetries

    for d in designs:
        turns = symmetries(d["doc"])
        d["symmetric"] = f"the piece looks the same turned by {turns[0].tolist()}: faces and touches cannot be matched unambiguously" if turns else None
    checks_specs = [{"design": d["design"], "path": d["path"], "camera": c, "robot": robot} for d in designs for c in cameras]
    checks: dict[tuple[str, str], dict] = {}
    with tqdm(total=len(checks_specs), desc="cell checks", unit="design", disable=not progress, file=sys.stderr) as bar:
        for row in executor_map(checks_specs, workers=workers, executor="process", scheduler=None, fn=check_trial):
            checks[(row["design"], row["camera"])] = row
            bar.update(1)

    specs = []
    for d in designs:
        for c in cameras:
            if not checks[(d["design"], c)]["ok"] or d["symmetric"]:
                continue
            cell = {name: default for name, (_, default) in FACTORS.items()}
            cell.update(camera=c, robot=robot, target=d["path"], vertices=d["vertices"])
            specs += [{"cell": cell, "trial": t, "seed": trial_seed(seed, t), "vertex_ids": None, "design": d["design"]} for t in range(trials)]
    rows = []
    with tqdm(total=len(specs), desc="trials", unit="trial", disable=not progress, file=sys.stderr) as bar:
        for row in executor_map(specs, workers=workers, executor="process", scheduler=None):
            rows.append(row)
            bar.update(1)
    by_path = {d["path"]: d["design"] for d in designs}
    for r in rows:
        r["design"] = by_path[r["target"]]
    rows.sort(key=lambda r: ([d["design"] for d in designs].index(r["design"]), cameras.index(r["camera"]), r["trial"]))

    summary = []
    for d in designs:
        for c in cameras:
            check = checks[(d["design"], c)]
            mine = [r for r in rows if r["design"] == d["design"] and r["camera"] == c]
            ok = [r for r in mine if r["status"] == "ok"]
            work = np.array([r["work_volume_rms_mm"] for r in ok])
            why = [p for p in (d["symmetric"], check["view_problem"], check["touch_problem"],
                               f"vertices {check['vertices_lost']} not located" if check["vertices_lost"] else None) if p]
            status = "not usable: " + "; ".join(why) if why else "ok"
            summary.append({"design": d["design"], "family": d["family"], "cubes": d["cubes"], "edges_mm": d["edges_mm"], "camera": c,
                            "vertices": d["vertices"], "faces_seen": len(check["faces_measured"]), "trials": len(mine), "calibrated": len(ok),
                            "work_volume_rms_median_mm": float(np.median(work)) if len(work) else float("nan"),
                            "work_volume_rms_p10_mm": float(np.percentile(work, 10)) if len(work) else float("nan"),
                            "work_volume_rms_p90_mm": float(np.percentile(work, 90)) if len(work) else float("nan"),
                            "error_at_working_point_median_mm": float(np.median([r["error_at_working_point_mm"] for r in ok])) if ok else float("nan"),
                            "predicted_sigma_median_mm": float(np.median([r["predicted_sigma_mm"] for r in ok])) if ok else float("nan"),
                            "status": status})
    write_csv(out / "target_design.csv", list(SUMMARY_COLUMNS), [tuple(s[k] for k in SUMMARY_COLUMNS) for s in summary])
    write_csv(out / "target_design_trials.csv", list(TRIAL_COLUMNS), [tuple(r.get(k) for k in TRIAL_COLUMNS) for r in rows])
    _plot(out / "target_design.png", summary, cameras)
    return {"summary": summary, "trials": rows, "checks": list(checks.values())}


def print_target_design(result: dict, out: Path | None = None) -> None:
    """The summary on stdout, and the best usable design per camera."""
    print(f"{'design':<15} {'camera':<17} {'vertices':>8} {'faces':>5} {'ok/trials':>9} {'work_median':>11} {'work_10-90 %':>15} {'pred_sigma':>10}  status")
    for s in result["summary"]:
        print(f"{s['design']:<15} {s['camera']:<17} {s['vertices']:>8} {s['faces_seen']:>5} {s['calibrated']:>4}/{s['trials']:<4} {s['work_volume_rms_median_mm']:>11.4f} "
              f"{s['work_volume_rms_p10_mm']:>7.4f}-{s['work_volume_rms_p90_mm']:<7.4f} {s['predicted_sigma_median_mm']:>10.4f}  {s['status'][:90]}")
    for camera in dict.fromkeys(s["camera"] for s in result["summary"]):
        usable = [s for s in result["summary"] if s["camera"] == camera and s["calibrated"]]
        if usable:
            best = min(usable, key=lambda s: s["work_volume_rms_median_mm"])
            print(f"  {camera}: lowest median work-volume error {best['work_volume_rms_median_mm']:.4f} mm with {best['design']} ({best['vertices']} vertices)")
    if out is not None:
        print(f"  wrote {out / 'target_design.csv'}, {out / 'target_design_trials.csv'}, {out / 'target_design.png'} and {out / 'designs'}/")


def replot_target_design(out: Path) -> None:
    """Redraw ``target_design.png`` in ``out`` from its ``target_design.csv`` (the cameras in the table's order), writing nothing else;
    the designs' own pictures in ``designs/`` are not redrawn (``cubecal target --figure`` draws a design).

    Raises
    ------
    calib.InputError
        ``out`` lacks ``target_design.csv``.
    """
    from .common import read_csv, replot_folder

    def draw() -> None:
        summary = read_csv(out / "target_design.csv", numbers=("vertices", "calibrated", "work_volume_rms_median_mm", "work_volume_rms_p10_mm",
                                                               "work_volume_rms_p90_mm"))
        _plot(out / "target_design.png", summary, tuple(dict.fromkeys(s["camera"] for s in summary)))

    replot_folder(out, command="cubecal study target-design", needs=("target_design.csv",), draw=draw)


def _plot(path: Path, summary: list[dict], cameras) -> None:
    from .common import plt as pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(cameras), figsize=(5.6 * len(cameras), 4.8), squeeze=False, layout="constrained")
    markers = "osD^v<>"
    families = list(dict.fromkeys(s["family"] for s in summary))
    for ax, camera in zip(axes[0], cameras):
        for i, (family, marker) in enumerate(zip(families, markers)):
            mine = [s for s in summary if s["camera"] == camera and s["family"] == family and s["calibrated"]]
            if not mine:  # (a family none of whose designs calibrated: none drawn; each family keeps its colour in every panel)
                continue
            x = np.array([s["vertices"] for s in mine], float)
            y = np.array([s["work_volume_rms_median_mm"] for s in mine])
            lo = y - np.array([s["work_volume_rms_p10_mm"] for s in mine])
            hi = np.array([s["work_volume_rms_p90_mm"] for s in mine]) - y
            ax.errorbar(x, y, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], marker=marker, color=f"C{i}", capsize=3, label=family, alpha=0.85)
        ax.set_xlabel("touched vertices of the design")
        ax.set_ylabel("work-volume mapping error,\nmedian RMS of the trials (mm)")
        ax.set_title(camera)
        ax.grid(alpha=0.3)
    shown = {}
    for ax in axes[0]:
        shown.update(zip(*reversed(ax.get_legend_handles_labels())))
    fig.legend(list(shown.values()), [f"family {f}" for f in shown], loc="outside lower center", ncol=len(shown), fontsize=8)
    fig.suptitle("target designs: error against the number of touched vertices (every error source on; bars: 10-90 % of the trials)")
    save_figure(fig, path, dpi=110, format="png")
