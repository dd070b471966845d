"""The paper's camera comparison: both cameras through the same studies, with the same touches and seeds.

Runs camera repeatability and calibration error for each camera, and robot
repeatability once. The calibration-error runs of both cameras share their
touches: the robot's error streams depend on the seed only, never on the camera
(the report checks that the touched points are identical). Writes one
side-by-side figure, a markdown table, and each study's CSV in a subfolder per
camera; states the paper's qualitative conclusions and whether the twin agrees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import write_text

from ..twin.capture import ScanOptions
from .common import plt as _plt, save_figure
from .paper import (PAPER_REPEATABILITY_BANDS_MM, calibration_error, camera_repeatability, plot_calibration_error,
                       robot_repeatability)

__all__ = ["CAMERAS", "compare_cameras", "conclusions"]

CAMERAS = ("zivid-one-plus-m", "kinect360")
#: "Far below": the robot's mean repeatability distance is at most this share of the better camera's median.
FAR_BELOW = 0.2


def conclusions(camera_summaries: dict, calibration_summaries: dict, robot_summary: dict) -> list[dict]:
    """The paper's conclusions, each with the twin's evidence and whether it agrees."""
    z, k = CAMERAS
    zc, kc = camera_summaries[z], camera_summaries[k]
    ze, ke = calibration_summaries[z], calibration_summaries[k]
    better = zc["median_mm"] < kc["median_mm"] and ze["mean_mm"] < ke["mean_mm"] and ze["rotation_error_deg"] < ke["rotation_error_deg"]
    best_camera = min(zc["median_mm"], kc["median_mm"])
    below = robot_summary["mean_mm"] <= FAR_BELOW * best_camera
    return [
        {"claim": "the industrial camera (Zivid ONE+ M) is clearly better than the Kinect 360",
         "evidence": f"camera repeatability median {zc['median_mm']:.4f} vs {kc['median_mm']:.4f} mm; mean calibration error "
                     f"{ze['mean_mm']:.4f} vs {ke['mean_mm']:.4f} mm; true rotation error {ze['rotation_error_deg']:.4f} vs {ke['rotation_error_deg']:.4f} deg",
         "agrees": bool(better)},
        {"claim": "the robot's repeatability is far below both cameras' error",
         "evidence": f"robot mean distance {robot_summary['mean_mm']:.4f} mm vs the better camera's median {best_camera:.4f} mm "
                     f"(ratio {robot_summary['mean_mm'] / best_camera:.3f}; 'far below' taken as <= {FAR_BELOW})",
         "agrees": bool(below)},
    ]


def markdown_table(camera_summaries: dict, calibration_summaries: dict, robot_summary: dict, claims: list[dict]) -> str:
    z, k = CAMERAS
    rows = [
        ("camera repeatability: median (mm)", lambda c: f"{camera_summaries[c]['median_mm']:.4f}"),
        ("camera repeatability: 10-90 % (mm)", lambda c: f"{camera_summaries[c]['p10_mm']:.4f}-{camera_summaries[c]['p90_mm']:.4f}"),
        ("camera repeatability: share in the paper's band", lambda c: f"{camera_summaries[c]['share_in_paper_band']:.0%} in "
                                                                     f"{PAPER_REPEATABILITY_BANDS_MM[c][0]}-{PAPER_REPEATABILITY_BANDS_MM[c][1]} mm"),
        ("calibration error per point: mean (mm)", lambda c: f"{calibration_summaries[c]['mean_mm']:.4f}"),
        ("calibration error per point: max (mm)", lambda c: f"{calibration_summaries[c]['max_mm']:.4f}"),
        ("true error: rotation (deg)", lambda c: f"{calibration_summaries[c]['rotation_error_deg']:.4f}"),
        ("true error: camera origin (mm)", lambda c: f"{calibration_summaries[c]['translation_error_mm']:.4f}"),
        ("true error: work-volume mapping RMS (mm)", lambda c: f"{calibration_summaries[c]['work_volume_mapping_error_rms_mm']:.4f}"),
        ("true error: work-volume mapping max (mm)", lambda c: f"{calibration_summaries[c]['work_volume_mapping_error_max_mm']:.4f}"),
    ]
    lines = [f"| | {z} | {k} |", "|---|---|---|"] + [f"| {name} | {f(z)} | {f(k)} |" for name, f in rows]
    lines += ["", f"Robot repeatability (both): mean all-vs-all distance {robot_summary['mean_mm']:.4f} mm over "
                  f"{robot_summary['distances']} distances (paper: {robot_summary['paper_mean_mm']} mm).", "",
              "| the paper concludes | the twin | agrees |", "|---|---|---|"]
    lines += [f"| {c['claim']} | {c['evidence']} | {'yes' if c['agrees'] else 'no'} |" for c in claims]
    return "\n".join(lines) + "\n"


def compare_cameras(*, seed: int = 0, captures: int = 7, repetitions: int = 10, out_dir: str | Path | None = None,
                    scan: ScanOptions = ScanOptions(), robot_name: str = "lrmate200id", target_path: str | Path | None = None,
                    show_progress: bool = True, progress=None) -> dict:
    """Compare the cameras with the robot on the same touches: each camera's repeatability and calibration error
    (figures 7 and 8) beside the robot's repeatability (figure 9), and the conclusions they support.

    Parameters
    ----------
    seed : int
    captures : int
        Captures per camera for the repeatability.
    repetitions : int
        Replays of the taught program for the robot's repeatability.
    out_dir : str or Path, optional
        Writes each study's files (a folder per camera), ``compare_cameras.md`` and ``compare_cameras.png``.
    robot_name : str
        The arm, at its default cell.
    target_path : str or Path, optional
        A target description (``cubecal target --design`` writes one; default: the three-cube target), placed for the
        robot's default view (:func:`sim.studies.common.study_cell`).

    Returns
    -------
    dict
        ``camera_repeatability``, ``calibration_error`` (summaries per camera, mm), ``robot_repeatability``,
        ``conclusions``, ``same_touches`` and ``table_markdown``.
    """
    camera_results, calibration_results = {}, {}
    out = Path(out_dir) if out_dir is not None else None
    robot = robot_repeatability(repetitions=repetitions, seed=seed, out_dir=out, robot=robot_name, target_path=target_path,
                                show_progress=show_progress)
    for camera in CAMERAS:
        sub = out / camera if out is not None else None
        camera_results[camera] = camera_repeatability(camera, captures=captures, seed=seed, out_dir=sub, scan=scan, robot=robot_name,
                                                      target_path=target_path, show_progress=show_progress)
        calibration_results[camera] = calibration_error(camera, seed=seed, out_dir=sub, scan=scan, robot=robot_name, target_path=target_path,
                                                     progress=progress)
    touched = [calibration_results[c]["touched_base"] for c in CAMERAS]
    same_touches = bool(np.array_equal(touched[0], touched[1]))
    cs = {c: camera_results[c]["summary"] for c in CAMERAS}
    es = {c: calibration_results[c]["summary"] for c in CAMERAS}
    claims = conclusions(cs, es, robot["summary"])
    table = markdown_table(cs, es, robot["summary"], claims)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "compare_cameras.md", f"# Camera comparison (seed {seed}, {captures} captures, same touches: {'yes' if same_touches else 'no'})\n\n" + table)
        plot_comparison(camera_results, calibration_results, robot, out / "compare_cameras.png")
    return {"camera_repeatability": cs, "calibration_error": es, "robot_repeatability": robot["summary"], "conclusions": claims,
            "same_touches": same_touches, "table_markdown": table}


def plot_comparison(camera_results: dict, calibration_results: dict, robot: dict, path: str | Path) -> None:
    """Side by side: repeatability distances of the robot and both cameras (log scale), and per-point calibration error."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(14, 4.8), dpi=120)
    data = [robot["distances_mm"]] + [camera_results[c]["distances_mm"] for c in CAMERAS]
    labels = [f"robot ({robot['summary'].get('robot', 'lrmate200id')})"] + list(CAMERAS)
    bins = np.geomspace(max(min(np.min(d[d > 0]) for d in data), 1e-4), max(np.max(d) for d in data) * 1.1, 60)
    for d, label, color in zip(data, labels, ("#4a9a5b", "#3a78b5", "#d9822b")):
        a.hist(d, bins=bins, weights=np.full(len(d), 1.0 / len(d)), alpha=0.6, color=color, label=f"{label}: median {np.median(d):.4f} mm")
    for c, color in zip(CAMERAS, ("#3a78b5", "#d9822b")):
        lo, hi = PAPER_REPEATABILITY_BANDS_MM[c]
        a.axvspan(lo, hi, color=color, alpha=0.12)
    a.set_xscale("log")
    a.set_xlabel("distance between repetitions / captures of the same point (mm, log)")
    a.set_ylabel("probability per bin")
    a.set_title("repeatability: robot vs cameras (shaded: the paper's bands)")
    a.legend(fontsize=8)
    plot_calibration_error({c: calibration_results[c]["rows"] for c in CAMERAS}, path, ax=b)
    save_figure(fig, path)
