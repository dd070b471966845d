"""How close do the estimators come to the physical limit? Their error against the Cramér-Rao bound, on the twin.

Per camera and noise setting, N seeded twin cells are touched and captured once (:func:`sim.twin.run.simulate_cell`),
and both vertex estimators calibrate the same data (``calib.locate_vertices(..., estimator=...)``):

- ``intersect``: the paper's, each face's plane alone, vertices by intersection, Kabsch on equal weights;
- ``model``: ``camera_from_target`` fitted jointly to every face's inliers (``calib.fit_target_pose``).

The bound is computed for the configured noise, from each trial's own inliers (``calib.crlb_camera_from_target``,
each point's sigma along its face's normal from the camera's noise model at the twin's noise scale) and touches
(``calib.crlb_touch``), composed at the true ``base_from_camera`` (``calib.compose_base_from_camera_covariance``) and
evaluated at the working point (the vertices' mean depth on the optical axis). ``rms_mm`` is the estimator's RMS 3-D
error there over the N trials, ``crlb_mm`` the RMS of the trials' bounds, ``ratio`` their quotient (1: efficient).

Noise settings: ``camera random`` (the sensor's random errors, no touch error: the estimators' own part),
``random`` (the sensor's random errors and the touch and repeatability errors), ``all`` (correlated camera errors
on too).

The Cramér-Rao bound counts the random errors only: the cloud's point noise and the touches. Two more errors of
the trial are beyond any one-capture estimator, and the *complete bound* (``complete_mm``, ``ratio_complete``) adds
them, each as the trial draws it:

- the per-capture frame error, as the camera's datasheet prior states it (``CameraModel.capture_prior`` at the
  working depth: rotation, shift, disparity offset and scale), when the setting draws correlated errors;
- for a fused scan, KinectFusion's drift: the rigid move between the scan fused along its ICP-tracked poses (the
  cloud the calibrator gets) and the same frames fused at their true poses (``tracking="both"``), fitted by Open3D's
  point-to-plane ICP on the points within ``DRIFT_RADIUS_M`` of the target's centre, and taken at the working point.

The arm adds nothing here: the study's arm has no absolute-accuracy error (the trust study draws one).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import InputError

__all__ = ["NOISE_SETTINGS", "efficiency_trial", "run_efficiency", "print_efficiency"]

#: The drift of a fused scan is fitted on the points within this distance of the target's centre (metres): the target and
#: the table around it, what the calibrator's fit sees.
DRIFT_RADIUS_M = 0.25
#: Noise setting -> (correlated camera errors, touch error and repeatability on).
NOISE_SETTINGS = {"camera random": (False, False), "random": (False, True), "all": (True, True)}
CAMERAS = ("zivid-one-plus-m", "kinect360")


def efficiency_trial(spec: dict) -> dict:
    """One cell, both estimators: ``spec`` = ``{"camera", "noise", "seed"}`` and optionally ``"target"`` (a file); returns the errors and bounds at the working point (mm)."""
    import calib

    from ..cell.robot_errors import DEFAULT_REPEATABILITY_SIGMA_MM, DEFAULT_TOUCH_SIGMA_MM, RobotErrorModel
    from ..sensors.camera import get_profile
    from ..sensors.fusion import FusionError
    from ..twin.run import TwinConfig, simulate_cell

    correlated, touch_on = NOISE_SETTINGS[spec["noise"]]
    touch_mm, repeat_mm = (DEFAULT_TOUCH_SIGMA_MM, DEFAULT_REPEATABILITY_SIGMA_MM) if touch_on else (0.0, 0.0)
    config = TwinConfig(camera=spec["camera"], seed=spec["seed"], correlated_errors=correlated,
                        robot_errors=RobotErrorModel.from_mm(touch_sigma_mm=touch_mm, repeatability_sigma_mm=repeat_mm), unseen_poses=0,
                        target_path=spec.get("target"))
    row = {**spec, "status": "ok"}
    fused = bool(get_profile(spec["camera"]).fusion)
    try:
        cell, sim_cell = simulate_cell(config, tracking="both" if fused else "icp")
    except FusionError as exc:
        return {**row, "status": f"refused: {exc}"}
    target, profile = cell.target, cell.camera
    touched = sim_cell.touch.touched_base
    truth = sim_cell.base_from_camera_true
    cloud = sim_cell.capture.cloud_camera
    drift_move = (_fusion_drift(cloud, sim_cell.capture.oracle_cloud_camera, np.mean(sim_cell.vertices_camera_true, axis=0))
                  if fused and sim_cell.capture.oracle_cloud_camera is not None else np.eye(4))

    def drift_at(point_camera: np.ndarray) -> float:
        moved = drift_move[:3, :3] @ point_camera + drift_move[:3, 3]
        return float(np.sum((moved - point_camera) ** 2))
    options = calib.SolveOptions(camera_model=profile.datasheet)
    sigma_t_m = float(np.hypot(touch_mm, repeat_mm)) * 1e-3
    for estimator in calib.ESTIMATORS:
        try:
            located = calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(spec["seed"]), estimator=estimator)
            cal = calib.calibrate_located(touched, located, target=target, options=options)
        except calib.CalibrationError as exc:
            row[f"{estimator}_status"] = f"refused: {str(exc).splitlines()[0]}"
            continue
        depth = float(np.mean(cal.vertices_camera[:, 2]))
        work_camera = np.array([[0.0, 0.0, depth]])
        work_base = calib.apply_transform(truth, work_camera)[0]
        error = calib.apply_transform(cal.base_from_camera, work_camera)[0] - work_base
        # The bound for the configured noise, on this trial's own inliers and touches (the same for both estimators' data).
        faces = [(located.face_points[f], face.normal, config.noise_scale * profile.datasheet.plane_noise_m(located.face_points[f], face.normal))
                 for f, face in enumerate(located.faces) if face is not None and not face.derived_from]
        cov_camera = calib.crlb_camera_from_target(faces)
        cov_touch = calib.crlb_touch(cal.touched_base, sigma_t_m) if sigma_t_m > 0 else np.zeros((6, 6))
        cov = calib.compose_base_from_camera_covariance(cov_touch, cov_camera, truth)
        crlb_m2 = float(np.trace(calib.point_covariance(cov, work_base)))
        # The complete bound (module docstring): the datasheet's per-capture frame error (a rigid map: the trace is the same in
        # the base frame) when the setting draws it, and a fused scan's drift at the working point.
        prior_m2 = (float(np.trace(profile.datasheet.capture_prior(depth).covariance_camera_m2(work_camera[0], np.mean(cal.vertices_camera, axis=0))))
                    if correlated else 0.0)
        drift_m2 = drift_at(work_camera[0]) if fused else 0.0
        row.update({f"{estimator}_status": "ok", f"{estimator}_error_m2": float(error @ error), f"{estimator}_crlb_m2": crlb_m2,
                    f"{estimator}_prior_m2": prior_m2, f"{estimator}_drift_m2": drift_m2, f"{estimator}_complete_m2": crlb_m2 + prior_m2 + drift_m2})
    return row


def _fusion_drift(tracked_camera: np.ndarray, oracle_camera: np.ndarray, centre_camera: np.ndarray) -> np.ndarray:
    """(4, 4) the rigid move from a scan fused along its tracked poses to the same frames fused at the true poses, metres.

    Open3D's point-to-plane ICP (normals of the true-pose cloud, 10 mm neighbourhoods) on the points of both clouds
    within ``DRIFT_RADIUS_M`` of ``centre_camera``, from the identity, pairs within 5 mm.
    """
    from calib.o3d_loader import o3d

    def near(points: np.ndarray):
        keep = np.linalg.norm(points - centre_camera, axis=1) <= DRIFT_RADIUS_M
        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points[keep], float))
        return cloud

    source, target = near(tracked_camera), near(oracle_camera)
    target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.01, max_nn=30))
    result = o3d.pipelines.registration.registration_icp(
        source, target, 0.005, np.eye(4), o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(relative_fitness=1e-9, relative_rmse=1e-9, max_iteration=60))
    return np.asarray(result.transformation, float)


def run_efficiency(out: Path, *, trials: int | dict[str, int] = 80, seed: int = 0, workers: int = 1, cameras: tuple[str, ...] = CAMERAS,
                   noises: tuple[str, ...] = tuple(NOISE_SETTINGS), target_path: str | Path | None = None, progress: bool = True) -> list[dict]:
    """Run the efficiency study into ``out``: ``efficiency.csv``, ``efficiency_trials.csv`` and ``efficiency.png``.

    Parameters
    ----------
    out : Path
        Output folder.
    trials : int or dict
        Cells per camera and noise setting, or per camera (``{camera: N}``). The RMS of a 3-D Gaussian error from N
        draws has a relative standard error of about 0.41 / sqrt(N), so 80 would give the ratio to about +-5 %; heavier
        tails need more (the printed ``ratio_se`` is measured, not assumed).
    seed : int
        Trial t of every setting runs with seed ``SeedSequence((seed, t))``'s (common random numbers).
    workers : int
        Process-pool workers (1: in this process).
    cameras, noises : tuple of str
        The cameras and noise settings (keys of :data:`NOISE_SETTINGS`).
    target_path, progress :
        As every study takes them (:mod:`sim.studies.common`).

    Returns
    -------
    list of dict
        One row per estimator, camera and noise: ``trials``, ``rms_mm``, ``crlb_mm``, ``ratio`` and its standard error ``ratio_se``.
    """
    import sys

    from tqdm import tqdm

    import calib

    from .common import write_csv

    from ..sweeps.sweep import executor_map, trial_seed

    per_camera = dict(trials) if isinstance(trials, dict) else {c: int(trials) for c in cameras}
    if set(per_camera) != set(cameras) or min(per_camera.values()) < 2:
        raise InputError(f"--trials: expected at least 2 trials for each of {', '.join(cameras)}, got {per_camera}")
    if target_path is not None:
        calib.load_target(target_path)  # a missing or malformed file: its InputError, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    specs = [{"camera": c, "noise": n, "trial": t, "seed": trial_seed(seed, t)} for c in cameras for n in noises for t in range(per_camera[c])]
    if target_path is not None:
        specs = [{**s, "target": str(target_path)} for s in specs]
    rows = []
    with tqdm(total=len(specs), unit="trial", disable=not progress, file=sys.stderr) as bar:
        for row in executor_map(specs, workers=workers, executor="process", scheduler=None, fn=efficiency_trial):
            rows.append(row)
            bar.update(1)
    rows.sort(key=lambda r: (cameras.index(r["camera"]), noises.index(r["noise"]), r["trial"]))
    table = []
    for c in cameras:
        for n in noises:
            for est in calib.ESTIMATORS:
                mine = [r for r in rows if r["camera"] == c and r["noise"] == n and r.get(f"{est}_status") == "ok"]
                e2 = np.array([r[f"{est}_error_m2"] for r in mine])
                b2 = np.array([r[f"{est}_crlb_m2"] for r in mine])
                c2 = np.array([r[f"{est}_complete_m2"] for r in mine])
                rms, crlb = float(np.sqrt(e2.mean())) if len(e2) else float("nan"), float(np.sqrt(b2.mean())) if len(b2) else float("nan")
                complete = float(np.sqrt(c2.mean())) if len(c2) else float("nan")
                # The ratio's standard error: the delta method on the mean of |e|^2 (the bound's mean is nearly exact).
                rel = float(0.5 * e2.std(ddof=1) / e2.mean() / np.sqrt(len(e2))) if len(e2) > 1 else float("nan")
                table.append({"estimator": est, "camera": c, "noise": n, "trials": len(mine), "refused": per_camera[c] - len(mine),
                              "rms_mm": rms * 1e3, "crlb_mm": crlb * 1e3, "ratio": rms / crlb, "ratio_se": rel * rms / crlb,
                              "complete_mm": complete * 1e3, "ratio_complete": rms / complete, "ratio_complete_se": rel * rms / complete})

    def write(path: Path, data: list[dict], columns: list[str]) -> None:
        write_csv(path, columns, [tuple(r.get(c) for c in columns) for r in data])

    write(out / "efficiency.csv", table, ["estimator", "camera", "noise", "trials", "refused", "rms_mm", "crlb_mm", "ratio", "ratio_se",
                                          "complete_mm", "ratio_complete", "ratio_complete_se"])
    trial_columns = ["camera", "noise", "trial", "seed", "status"] + [f"{e}_{k}" for e in calib.ESTIMATORS
                                                                       for k in ("status", "error_m2", "crlb_m2", "prior_m2", "drift_m2", "complete_m2")]
    write(out / "efficiency_trials.csv", rows, trial_columns)
    _plot(out / "efficiency.png", table, cameras, noises)
    return table


def print_efficiency(table: list[dict], out: Path | None = None) -> None:
    """The table on stdout."""
    print(f"{'estimator':<10} {'camera':<17} {'noise':<14} {'trials':>6} {'rms_mm':>9} {'crlb_mm':>9} {'ratio':>14} {'complete_mm':>11} {'ratio_complete':>15}")
    for r in table:
        print(f"{r['estimator']:<10} {r['camera']:<17} {r['noise']:<14} {r['trials']:>6} {r['rms_mm']:>9.4f} {r['crlb_mm']:>9.4f} {r['ratio']:>7.3f} +-{r['ratio_se']:.3f} "
              f"{r['complete_mm']:>11.4f} {r['ratio_complete']:>8.3f} +-{r['ratio_complete_se']:.3f}")
    if out is not None:
        print(f"wrote {out / 'efficiency.csv'}, {out / 'efficiency_trials.csv'} and {out / 'efficiency.png'}")


def replot_efficiency(out: Path) -> None:
    """Redraw ``efficiency.png`` in ``out`` from its ``efficiency.csv`` (the cameras and noise settings in the table's order), writing nothing else.

    Raises
    ------
    calib.InputError
        ``out`` lacks ``efficiency.csv``.
    """
    from .common import read_csv, replot_folder

    def draw() -> None:
        table = read_csv(out / "efficiency.csv", numbers=("ratio", "ratio_se", "ratio_complete", "ratio_complete_se"))
        _plot(out / "efficiency.png", table, tuple(dict.fromkeys(r["camera"] for r in table)), tuple(dict.fromkeys(r["noise"] for r in table)))

    replot_folder(out, command="cubecal study efficiency", needs=("efficiency.csv",), draw=draw)


#: The noise settings of the efficiency study, in words on the figure's axis.
NOISE_NAMES = {"camera random": "the camera's\nrandom noise", "random": "random noise\nand touches", "all": "every\nerror source"}


def _plot(path: Path, table: list[dict], cameras, noises) -> None:
    import calib

    from .common import plain_log_ticks, plt as pyplot, save_figure

    plt = pyplot()

    fig, axes = plt.subplots(1, len(cameras), figsize=(5.0 * len(cameras), 4.6), squeeze=False, layout="constrained")
    complete = all(np.isfinite(float(r.get("ratio_complete", np.nan))) for r in table)  # (tables written before the complete bound lack it)
    for ax, c in zip(axes[0], cameras):
        x = np.arange(len(noises))
        for i, est in enumerate(calib.ESTIMATORS):
            mine = [next(r for r in table if r["camera"] == c and r["noise"] == n and r["estimator"] == est) for n in noises]
            key = "ratio_complete" if complete else "ratio"
            bars = ax.bar(x + (i - 0.5) * 0.38, [r[key] for r in mine], 0.36, yerr=[r[f"{key}_se"] for r in mine], capsize=3,
                          label=f"estimator {est}" + (", over the complete bound" if complete else ""))
            if complete:
                ax.plot(x + (i - 0.5) * 0.38, [r["ratio"] for r in mine], "v", color=bars.patches[0].get_facecolor(), mec="k", ms=6,
                        label=f"estimator {est}, over the Cramér-Rao bound alone")
        ax.axhline(1.0, color="k", lw=0.8, label="the physical limit (1)")
        ax.axhline(1.1, color="r", lw=0.8, ls="--", label="goal (1.1)")
        ax.set_yscale("log")
        plain_log_ticks(ax.yaxis)
        ax.set_xticks(x, [NOISE_NAMES.get(n, n) for n in noises])
        ax.set_xlabel("error sources on")
        ax.set_ylabel("RMS error at the working point,\nover its bound" if complete else "RMS error at the working point,\nover its Cramér-Rao bound")
        ax.set_title(c)
        ax.grid(alpha=0.3, axis="y", which="both")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2 if complete else len(labels), fontsize=8)
    fig.suptitle("estimator efficiency (1 = at the physical limit; bars: standard errors)")
    save_figure(fig, path, dpi=110, format="png")
