"""The error budget the paper left as future work: each error source's share of the calibration error.

Every source is turned on alone, then all together, over several seeded trials:

- robot side: ``touch`` (operator), ``repeatability``, ``absolute_accuracy``
  (perturbed kinematics), ``tcp`` (TCP calibration offset);
- camera side: ``camera_random`` (per-pixel noise, quantisation, edges,
  grazing), ``camera_correlated`` (distortion field, apparent pose, trueness),
  and for a fused scan ``fusion_drift`` (KinectFusion's tracking error).

Each trial draws every source from its own stream (``SeedSequence([seed, trial])``),
so a source draws the same errors alone and in the ``all`` run (common random
numbers): the parts and the total are compared trial by trial, not just in
distribution.

How each part is isolated:

- robot sources calibrate one noise-free capture (located once) against touches
  with that source alone;
- camera sources calibrate captures with that part of the sensor model against
  exact touches. A scan's camera parts are fused at the true frame poses, so that
  they hold no tracking error;
- ``fusion_drift`` fuses the same fully noisy frames twice, tracked by ICP and at
  the true poses, and measures the tracked calibration against the other one:
  exactly what the tracking adds (drift does not exist without noise, so it
  cannot be turned on alone);
- ``all`` is the full twin: every robot source and the full sensor with ICP tracking.

Metrics of each calibration against the truth: rotation error (deg), camera
origin error (mm), and the mapping error over the work volume (RMS and max, mm,
``sim.twin.metrics.work_volume_base``). A part's size is the root mean square of its
work-volume RMS over the trials; independent sources add in quadrature, so the
shares are of the sum of squares, and the report compares the quadrature sum of
the parts with the total.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import calib

from calib import InputError

from ..sensors.camera import get_profile
from ..twin.capture import ScanOptions, capture
from ..sensors.fusion import FusionError
from ..cell.robot_errors import ROBOT_SOURCES, RobotErrorModel, absolute_error_rms_mm, make_arm, robot_streams, touch_with_errors
from ..cell.scene import Scene
from ..twin.metrics import mapping_errors, pose_errors, work_volume_base
from .common import BUDGET_TCP_ERROR_MM, PAPER_ESTIMATOR, save_figure, study_cell, plt as _plt, progress_bar as _progress_bar, write_csv as _write_csv

__all__ = ["BUDGET_ROBOT_ERRORS", "BUDGET_TCP_ERROR_MM", "error_budget", "budget_sources", "plot_budget"]

#: Magnitudes used when a robot source is on in the budget: the twin's defaults, plus the documented typical
#: absolute accuracy of an uncalibrated arm and a typical TCP error of a four-point TCP teach.
BUDGET_ROBOT_ERRORS = RobotErrorModel.from_mm(absolute_accuracy=True, tcp_error_mm=BUDGET_TCP_ERROR_MM)
CAMERA_SOURCES = ("camera_random", "camera_correlated", "fusion_drift")


def budget_sources(fused: bool) -> tuple[str, ...]:
    return ROBOT_SOURCES + CAMERA_SOURCES[: 3 if fused else 2]


def _metrics(estimate: np.ndarray, truth: np.ndarray, work_base: np.ndarray) -> dict:
    m = mapping_errors(estimate, truth, work_base)
    return {
        **pose_errors(estimate, truth),
        "mapped_rms_mm": m["rms_mm"],
        "mapped_max_mm": m["max_mm"],
    }


def error_budget(
    camera: str,
    *,
    trials: int = 5,
    seed: int = 0,
    out_dir: str | Path | None = None,
    robot_errors: RobotErrorModel = BUDGET_ROBOT_ERRORS,
    scan: ScanOptions = ScanOptions(),
    robot: str = "lrmate200id",
    target_path: str | Path | None = None,
    show_progress: bool = True,
) -> dict:
    """Run the error budget for one camera; returns per-trial rows and the budget.

    Writes ``error_budget.csv`` (source, trial, rotation_deg, translation_mm, mapped_rms_mm,
    mapped_max_mm) and ``error_budget.png`` into ``out_dir`` when given.

    Parameters
    ----------
    camera : str
        A camera profile (``sim.PROFILES``).
    trials : int
        Seeded trials per source, at least 1.
    seed : int
        Trial t draws from ``SeedSequence([seed, t])``; the plane detection uses ``default_rng(seed)``.
    robot_errors : RobotErrorModel
        Magnitudes of the robot sources when on, SI units (default: ``BUDGET_ROBOT_ERRORS``).
    out_dir, scan, robot, target_path, show_progress :
        As every study takes them (:mod:`sim.studies.common`).

    Returns
    -------
    dict
        ``rows``: list of (source, trial, rotation_deg, translation_mm, mapped_rms_mm, mapped_max_mm), trials
        1-based, degrees and mm against the true ``base_from_camera``; ``budget``: :func:`summarise`'s dict (per
        source the RMS over trials, mm and degrees, and the quadrature shares) with ``camera``, ``robot``,
        ``trials`` (those that succeeded), ``failed_trials``, ``seed``, ``absolute_accuracy_tcp_rms_mm`` and the
        ``magnitudes`` (mm).

    Raises
    ------
    ValueError
        Fewer than 1 trial, an unknown camera or robot, or a default pose outside the camera's range.
    calib.CalibrationError
        Every trial failed (a trial the calibrator refuses is dropped whole and reported in ``failed_trials``).
    """
    from ..cell.touch import touch_vertices
    from ..twin.views import check_view_range

    if trials < 1:
        raise InputError(f"--trials must be at least 1, got {trials}")
    profile = get_profile(camera)
    fused = profile.fusion
    sources = budget_sources(fused)
    nominal, target, placement, q_capture = study_cell(robot, target_path)
    rows: list[tuple] = []
    n_captures = 1 + trials * 3
    bar = None

    def tick() -> None:
        if bar is not None:
            bar.update(1)

    with Scene(nominal, target, placement) as scene:
        check_view_range(scene, q_capture, camera)
        bar = _progress_bar(n_captures, f"{camera} error budget") if show_progress else None
        scene.set_joints(nominal.ready_rad)
        program = touch_vertices(scene, q_start_rad=np.asarray(nominal.ready_rad))
        corners = program.true_touch_base
        work = work_volume_base(scene)
        exact = capture(scene, profile, q_capture, rng=np.random.default_rng(seed), model=profile.sensor.without_noise(), fusion=False)
        base_from_camera_true = calib.invert_transform(scene.world_from_base) @ exact.world_from_camera
        located0 = calib.locate_vertices(exact.cloud_camera, target=target, rng=np.random.default_rng(seed), estimator=PAPER_ESTIMATOR)
        tick()
        abs_rms = []
        failed: list[dict] = []
        for t in range(trials):
            robot_ss, sensor_ss = np.random.SeedSequence([seed, t]).spawn(2)

            def touches(model: RobotErrorModel):
                streams = robot_streams(robot_ss)  # fresh generators: the same draws for every configuration
                arm = make_arm(nominal, model, streams)
                return arm, touch_with_errors(arm, program.joints_rad, corners, model, streams).reported_base

            def record(source: str, estimate: np.ndarray, truth: np.ndarray = base_from_camera_true) -> None:
                m = _metrics(estimate, truth, work)
                rows.append((source, t + 1, m["rotation_deg"], m["translation_mm"], m["mapped_rms_mm"], m["mapped_max_mm"]))

            mark = len(rows)
            try:
                for source in ROBOT_SOURCES:
                    arm, touched = touches(robot_errors.only(source))
                    record(source, calib.calibrate_located(touched, located0, target=target).base_from_camera)
                    if source == "absolute_accuracy":
                        abs_rms.append(absolute_error_rms_mm(arm, program.joints_rad))

                def located(model, tracking="true"):
                    cap = capture(scene, profile, q_capture, rng=np.random.default_rng(sensor_ss), model=model, scan=scan, tracking=tracking if fused else "icp")
                    tick()
                    loc = calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng(seed), estimator=PAPER_ESTIMATOR)
                    return cap, loc

                _, loc = located(profile.sensor.random_only())
                record("camera_random", calib.calibrate_located(corners, loc, target=target).base_from_camera)
                _, loc = located(profile.sensor.correlated_only())
                record("camera_correlated", calib.calibrate_located(corners, loc, target=target).base_from_camera)
                cap, loc = located(profile.sensor, tracking="both")
                if fused:
                    oracle = calib.locate_vertices(cap.oracle_cloud_camera, target=target, rng=np.random.default_rng(seed), estimator=PAPER_ESTIMATOR)
                    tracked = calib.calibrate_located(corners, loc, target=target).base_from_camera
                    record("fusion_drift", tracked, calib.calibrate_located(corners, oracle, target=target).base_from_camera)
                record("all", calib.calibrate_located(touches(robot_errors)[1], loc, target=target).base_from_camera)
            except (calib.CalibrationError, FusionError) as error:
                # A capture the calibrator refuses is an outcome too: the trial is dropped whole (its parts and
                # its total stay paired) and reported.
                del rows[mark:]
                failed.append({"trial": t + 1, "error": str(error).splitlines()[0]})
                while bar is not None and bar.n < 1 + 3 * (t + 1):
                    tick()
    if bar is not None:
        bar.close()
    if len(failed) == trials:
        raise calib.CalibrationError(f"every trial of the {camera} error budget failed; the first: {failed[0]['error']}")
    budget = summarise(rows, sources)
    budget.update({"camera": camera, "robot": robot, "trials": trials - len(failed), "failed_trials": failed, "seed": seed,
                   "absolute_accuracy_tcp_rms_mm": float(np.mean(abs_rms)) if abs_rms else None,
                   "magnitudes": robot_errors.as_mm()})
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "error_budget.csv", ["source", "trial", "rotation_deg", "translation_mm", "mapped_rms_mm", "mapped_max_mm"], rows)
        plot_budget(budget, out / "error_budget.png")
    return {"rows": rows, "budget": budget}


def summarise(rows: list[tuple], sources: tuple[str, ...]) -> dict:
    """Per source: RMS over trials of each metric, the spread (min-max) of the mapped RMS, and the quadrature shares."""
    parts = {}
    for source in (*sources, "all"):
        sel = np.array([r[2:] for r in rows if r[0] == source], float)
        parts[source] = {
            "rotation_deg": float(np.sqrt(np.mean(sel[:, 0] ** 2))),
            "translation_mm": float(np.sqrt(np.mean(sel[:, 1] ** 2))),
            "mapped_rms_mm": float(np.sqrt(np.mean(sel[:, 2] ** 2))),
            "mapped_rms_min_mm": float(sel[:, 2].min()),
            "mapped_rms_max_mm": float(sel[:, 2].max()),
        }
    squares = {s: parts[s]["mapped_rms_mm"] ** 2 for s in sources}
    total_sq = sum(squares.values())
    for s in sources:
        parts[s]["share"] = squares[s] / total_sq if total_sq > 0 else 0.0
    quadrature = float(np.sqrt(total_sq))
    return {
        "parts": parts,
        "sources": list(sources),
        "quadrature_sum_mm": quadrature,
        "total_mm": parts["all"]["mapped_rms_mm"],
        "quadrature_over_total": quadrature / parts["all"]["mapped_rms_mm"] if parts["all"]["mapped_rms_mm"] > 0 else float("nan"),
        "largest_source": max(sources, key=lambda s: squares[s]),
    }


def plot_budget(budget: dict, path: str | Path, ax=None) -> None:
    """Horizontal bars: each source's work-volume mapping error (RMS over trials, min-max spread) and share."""
    plt = _plt()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(8.5, 4.6), dpi=120)
    parts = budget["parts"]
    names = [*budget["sources"], "all"]
    y = np.arange(len(names))[::-1]
    vals = np.array([parts[n]["mapped_rms_mm"] for n in names])
    lo = vals - np.array([parts[n]["mapped_rms_min_mm"] for n in names])
    hi = np.array([parts[n]["mapped_rms_max_mm"] for n in names]) - vals
    colors = ["#3a78b5" if n in ROBOT_SOURCES else "#d9822b" for n in budget["sources"]] + ["#555555"]
    ax.barh(y, vals, xerr=np.clip([lo, hi], 0, None), color=colors, capsize=3)
    right = max(vals.max(), (vals + hi).max())
    for yi, n, v, h in zip(y, names, vals, hi):
        label = f"{v:.4f} mm" + (f"  ({parts[n]['share']:.1%})" if n != "all" else f"  (parts in quadrature {budget['quadrature_sum_mm']:.4f} mm)")
        ax.text(v + max(h, 0) + 0.02 * right, yi, label, va="center", fontsize=8)
    ax.set_yticks(y, [n.replace("_", " ") for n in names])
    ax.set_xlabel("mapping error over the work volume, RMS over trials (mm); bars: min-max of trials")
    ax.set_title(f"error budget, {budget['camera']}: {budget['trials']} trials per source")
    ax.set_xlim(0, right * 1.6)
    if own:
        save_figure(fig, path)
