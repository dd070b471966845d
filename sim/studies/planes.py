"""Which plane detector finds the target's faces best? RANSAC, the 3-D Hough transform and planar patches on the same captures.

The paper finds the faces by RANSAC and leaves open how the Hough transform would do ("se debería hacer un estudio
sobre el método propuesto para verificar el resultado que se obtendría con la Transformada de Hough"); Xu et al.
(2019) used Hough. Per camera and noise scale, N seeded twin cells are touched and captured once with every error
source on (:func:`sim.twin.run.simulate_cell`), and each detector (``calib.PlaneDetectionOptions.detector``) finds the
planes of the same cloud, which then go through the same labelling, refits, intersection and Kabsch:

- ``ransac``: the paper's, sequential RANSAC within groups of points whose normals agree;
- ``hough``: the randomized 3-D Hough transform with Borrmann et al.'s (2011) ball accumulator (``calib.detect``, ``_hough``);
- ``patches``: Open3D's robust planar patches (Araujo & Oliveira 2020).

Each row: the detector, camera, noise scale, trial, the faces measured (not derived), the located vertices' error
against the truth in the camera frame (RMS), the calibration's mapping error over the work volume (RMS), the
detector's wall time (``locate_vertices``: detection, labelling, refits and intersections), the verdict and the status
(a ``fail`` verdict is a refusal, as ``cubecal calibrate`` writes no matrix then).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from calib import InputError

__all__ = ["PLANE_CAMERAS", "PLANE_NOISE_SCALES", "plane_detection_trial", "run_plane_detection", "print_plane_detection"]

PLANE_CAMERAS = ("zivid-one-plus-m", "kinect360")
#: The noise scales (times each camera's datasheet) of the full study and of ``--quick``.
PLANE_NOISE_SCALES = (0.5, 1.0, 2.0, 3.0)
QUICK = {"trials": 3, "noise_scales": (1.0, 2.0)}
CSV_COLUMNS = ("detector", "camera", "noise_scale", "trial", "seed", "faces_found", "planes_detected", "vertices_used", "vertex_detection_error_rms_mm",
               "work_volume_mapping_error_rms_mm", "time_s", "verdict", "status")


def plane_detection_trial(spec: dict) -> list[dict]:
    """One cell, every detector on its cloud: ``spec`` = ``{"camera", "noise_scale", "trial", "seed"}`` and optionally ``"target"``
    (a file); one row per detector."""
    import calib

    from ..cell.scene import Scene
    from ..sensors.fusion import FusionError
    from ..twin.metrics import calibration_errors, work_volume_base
    from ..twin.run import TwinConfig, simulate_cell

    base = {"camera": spec["camera"], "noise_scale": spec["noise_scale"], "trial": spec["trial"], "seed": spec["seed"]}
    config = TwinConfig(camera=spec["camera"], seed=spec["seed"], noise_scale=spec["noise_scale"], unseen_poses=0, target_path=spec.get("target"))
    try:
        cell, sim_cell = simulate_cell(config)
    except FusionError as exc:  # a scan at this noise that KinectFusion cannot fuse: no cloud for any detector
        return [{**base, "detector": d, "status": f"refused: {str(exc).splitlines()[0]}"} for d in calib.DETECTORS]
    with Scene(cell.robot, cell.target, cell.placement) as scene:
        work = work_volume_base(scene)
    options = calib.SolveOptions(camera_model=cell.camera.datasheet)
    rows = []
    for detector in calib.DETECTORS:
        row = {**base, "detector": detector}
        t0 = time.perf_counter()
        try:
            located = calib.locate_vertices(sim_cell.capture.cloud_camera, target=cell.target, rng=np.random.default_rng(spec["seed"]),
                                            detection=calib.PlaneDetectionOptions(detector=detector))
            row["time_s"] = time.perf_counter() - t0
            cal = calib.calibrate_located(sim_cell.touch.touched_base, located, target=cell.target, options=options)
        except calib.CalibrationError as exc:  # the detector's planes gave no calibration: a result of this study
            rows.append({**row, "time_s": row.get("time_s", time.perf_counter() - t0), "status": f"refused: {str(exc).splitlines()[0]}"})
            continue
        verdict, _ = calib.verdict_of(cal.rms_m, float(cal.residual_norms_m.max()))
        if verdict == "fail":  # cubecal calibrate writes no matrix then: the user gets a refusal
            rows.append({**row, "status": f"refused: verdict fail (residual RMS {cal.rms_m * 1e3:.2f} mm)"})
            continue
        errors = calibration_errors(cal, sim_cell.base_from_camera_true, sim_cell.vertices_camera_true, work)
        row.update(status="ok", verdict=verdict, faces_found=sum(1 for f in located.faces if f is not None and not f.derived_from),
                   planes_detected=len(located.planes), vertices_used=len(cal.vertex_ids),
                   vertex_detection_error_rms_mm=errors["vertex_detection_error_rms_mm"],
                   work_volume_mapping_error_rms_mm=errors["work_volume_mapping_error_rms_mm"])
        rows.append(row)
    return rows


def run_plane_detection(out: Path, *, trials: int = 10, noise_scales: tuple[float, ...] = PLANE_NOISE_SCALES, cameras: tuple[str, ...] = PLANE_CAMERAS,
                        seed: int = 0, workers: int = 1, target_path: str | Path | None = None, progress: bool = True) -> dict:
    """Run the study into ``out``: ``plane_detection.csv``, ``plane_detection.png`` and ``summary.json``.

    Parameters
    ----------
    out : Path
        Output folder.
    trials : int
        Cells per camera and noise scale; trial t has the same seed at every noise scale (common random numbers).
    noise_scales : tuple of float
        The cameras' true noise, times their datasheets (every random and correlated sigma).
    cameras : tuple of str
        Camera profiles.
    seed : int
        Trial t runs with seed ``SeedSequence((seed, t))``'s.
    workers : int
        Process-pool workers (1: in this process).
    target_path, progress :
        As every study takes them (:mod:`sim.studies.common`).

    Returns
    -------
    dict
        ``rows`` (one per detector and cell) and ``table`` (per detector, camera and noise scale: trials, refused, the
        medians of the faces found, vertex error, work-volume error and time).
    """
    from tqdm import tqdm

    import calib
    from calib import write_json

    from ..sweeps.sweep import executor_map, trial_seed
    from .common import write_csv

    if trials < 1 or not noise_scales or not cameras:
        raise InputError(f"--trials must be at least 1 and --noise-scales and --cameras non-empty, got {trials}, {noise_scales} and {cameras}")
    if target_path is not None:
        calib.load_target(target_path)  # a missing or malformed file: its InputError, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    specs = [{"camera": c, "noise_scale": float(s), "trial": t, "seed": trial_seed(seed, t)} for c in cameras for s in noise_scales for t in range(trials)]
    if target_path is not None:
        specs = [{**s, "target": str(target_path)} for s in specs]
    rows: list[dict] = []
    with tqdm(total=len(specs), unit="cell", disable=not progress, file=sys.stderr) as bar:
        for result in executor_map(specs, workers=workers, executor="process", scheduler=None, fn=plane_detection_trial):
            rows.extend(result)
            bar.update(1)
    order = {d: i for i, d in enumerate(calib.DETECTORS)}
    rows.sort(key=lambda r: (cameras.index(r["camera"]), r["noise_scale"], r["trial"], order[r["detector"]]))
    table = []
    for c in cameras:
        for s in noise_scales:
            for d in calib.DETECTORS:
                mine = [r for r in rows if r["camera"] == c and r["noise_scale"] == s and r["detector"] == d]
                ok = [r for r in mine if r["status"] == "ok"]

                def med(key: str, rows_=ok) -> float:
                    return float(np.median([r[key] for r in rows_])) if rows_ else float("nan")

                table.append({"detector": d, "camera": c, "noise_scale": s, "trials": len(mine), "refused": len(mine) - len(ok),
                              "faces_found": med("faces_found"), "vertex_error_mm": med("vertex_detection_error_rms_mm"),
                              "work_volume_error_mm": med("work_volume_mapping_error_rms_mm"),
                              "work_volume_error_p90_mm": float(np.percentile([r["work_volume_mapping_error_rms_mm"] for r in ok], 90)) if ok else float("nan"),
                              "time_s": float(np.median([r["time_s"] for r in mine if r.get("time_s") is not None])) if mine else float("nan")})
    write_csv(out / "plane_detection.csv", list(CSV_COLUMNS), [tuple(r.get(k) for k in CSV_COLUMNS) for r in rows])
    write_json(out / "summary.json", {"table": table, "trials": trials, "seed": seed, "noise_scales": list(noise_scales), "cameras": list(cameras),
                                       **({"target": str(target_path)} if target_path is not None else {})})
    _plot(out / "plane_detection.png", table, cameras, noise_scales)
    return {"rows": rows, "table": table}


def print_plane_detection(result: dict, out: Path | None = None) -> None:
    """The table on stdout: medians per detector, camera and noise scale."""
    print(f"{'detector':<9} {'camera':<17} {'noise':>5} {'trials':>6} {'refused':>7} {'faces':>5} {'vertex_mm':>9} {'work_mm':>8} {'work_p90':>8} {'time_s':>7}")
    for r in result["table"]:
        print(f"{r['detector']:<9} {r['camera']:<17} {r['noise_scale']:>5g} {r['trials']:>6} {r['refused']:>7} {r['faces_found']:>5g} {r['vertex_error_mm']:>9.4f} "
              f"{r['work_volume_error_mm']:>8.4f} {r['work_volume_error_p90_mm']:>8.4f} {r['time_s']:>7.3f}")
    if out is not None:
        print(f"wrote {out / 'plane_detection.csv'}, {out / 'summary.json'} and {out / 'plane_detection.png'}")


def replot_plane_detection(out: Path) -> None:
    """Redraw ``plane_detection.png`` in ``out`` from its ``summary.json`` (the medians per detector, camera and noise scale), writing nothing else.

    Raises
    ------
    calib.InputError
        ``out`` lacks ``summary.json``.
    """
    import json

    from .common import replot_folder

    def draw() -> None:
        s = json.loads((out / "summary.json").read_text())
        _plot(out / "plane_detection.png", s["table"], s["cameras"], s["noise_scales"])

    replot_folder(out, command="cubecal study plane-detection", needs=("summary.json",), draw=draw)


def _plot(path: Path, table: list[dict], cameras, noise_scales) -> None:
    import calib

    from .common import plain_log_ticks, plt as pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(2, len(cameras), figsize=(5.0 * len(cameras), 7.8), squeeze=False, layout="constrained")
    for col, c in enumerate(cameras):
        for d, (marker, ls) in zip(calib.DETECTORS, (("o", "-"), ("s", "--"), ("^", ":"))):
            # (the detectors' lines lie on one another where they agree: dashes and dots keep each in view)
            mine = [next(r for r in table if r["camera"] == c and r["noise_scale"] == s and r["detector"] == d) for s in noise_scales]
            axes[0, col].plot(noise_scales, [r["work_volume_error_mm"] for r in mine], marker=marker, ls=ls, label=d)
            axes[1, col].plot(noise_scales, [r["vertex_error_mm"] for r in mine], marker=marker, ls=ls, label=d)
        axes[0, col].set_title(c)
        axes[0, col].set_ylabel("work-volume mapping error,\nmedian RMS of the trials (mm)")
        axes[1, col].set_ylabel("located vertices' error,\nmedian RMS of the trials (mm)")
        for ax in axes[:, col]:
            ax.set_xlabel("the camera's noise, times its datasheet's")
            ax.set_yscale("log")
            plain_log_ticks(ax.yaxis)
            ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, [f"plane detector {lab}" for lab in labels], loc="outside lower center", ncol=len(labels), fontsize=8)
    fig.suptitle("plane detectors on the same captures (every error source on)")
    save_figure(fig, path, dpi=110, format="png")
