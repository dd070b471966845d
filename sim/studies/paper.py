"""The paper's error studies, run on the twin.

- camera repeatability (paper, figure 7): 7 captures in a row without moving
  the robot or the piece; for each vertex, the distance between its positions
  in every pair of captures (21 pairs x 15 vertices = 315 distances). This is
  camera (and fusion) error alone.
- robot repeatability (figure 9): 15 points taught once, the program replayed
  10 times; per point the distances between every pair of replays (45 x 15 = 675).
- calibration error (figure 8): the full method with manual touches; per point
  the distance between the touched point and the camera's point mapped to base.

The camera comparison and the error budget build on these (``sim.studies.compare``,
``sim.studies.budget``).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

import calib

from calib import InputError

from ..sensors.camera import get_profile
from ..sensors.fusion import FusionError
from ..twin.capture import ScanOptions, capture
from ..cell.scene import Scene
from .common import PAPER_ESTIMATOR, save_figure, study_cell, plt as _plt, progress_bar as _progress_bar, write_csv as _write_csv

__all__ = ["PAPER_REPEATABILITY_BANDS_MM", "camera_repeatability", "max_chi_share", "plot_repeatability", "robot_repeatability",
           "calibration_error", "pairwise_distance_rows"]

#: The paper's figure 7: where most of the pairwise distances lie (mm).
PAPER_REPEATABILITY_BANDS_MM = {"zivid-one-plus-m": (0.1, 0.2), "kinect360": (1.8, 2.0)}
PAPER_REPEATABILITY_SHARES = {"zivid-one-plus-m": 0.80, "kinect360": 0.60}


def camera_repeatability(
    camera: str,
    *,
    captures: int = 7,
    seed: int = 0,
    out_dir: str | Path | None = None,
    scan: ScanOptions = ScanOptions(),
    capture_joints_deg=None,
    robot: str = "lrmate200id",
    target_path: str | Path | None = None,
    show_progress: bool = True,
) -> dict:
    """Run the camera-repeatability study; returns the distances and their summary.

    Writes ``camera_repeatability.csv`` (vertex, capture_a, capture_b, distance_mm), ``camera_repeatability.png`` and
    ``camera_repeatability_poses.csv`` into ``out_dir`` when given. The last holds, per capture, how far the capture put
    the target from where it is (the twin knows it): the model fit's ``camera_from_target`` against the truth, as a
    rotation vector (mrad, camera optical frame) and the shift of the target's vertex centroid (mm). A KinectFusion
    scan turns the scene about itself (``calib.CameraModel.fused_rotation_sigma_rad``); ``tests/test_fused_rotation_prior.py``
    checks the Kinect datasheet's value against these rows.

    Parameters
    ----------
    camera : str
        A camera profile (``sim.PROFILES``).
    captures : int
        Captures in a row, at least 2, without moving the robot or the piece.
    seed : int
        Seeds each capture's stream (``SeedSequence(seed)``) and the plane detection (``default_rng([seed, k])``).
    capture_joints_deg : sequence of 6 float, optional, degrees, URDF joint angles
        The capture pose (default: the robot's default one, checked against the camera's range).
    out_dir, scan, robot, target_path, show_progress :
        As every study takes them (:mod:`sim.studies.common`).

    Returns
    -------
    dict
        ``summary`` (dict: median, mean, 10th and 90th percentiles of the distances and the paper's band, mm;
        shares), ``distances_mm`` ((V * C(captures, 2),) float array, mm, NaN where a vertex was not determined),
        ``vertices_camera`` ((captures, V, 3) float array, metres, camera optical frame: x right, y down,
        z forward) and ``rows`` (list of (vertex, capture_a, capture_b, distance_mm), captures 1-based).

    Raises
    ------
    ValueError
        Fewer than 2 captures, an unknown camera or robot, or a default pose outside the camera's range.
    calib.CalibrationError
        Fewer than 2 captures in which the vertices could be located. A capture that cannot be fused, or in which
        the calibrator cannot locate the vertices, is kept as undetermined vertices and listed in the summary's
        ``failed_captures`` (capture number and reason).
    """
    from ..twin.views import check_view_range

    if captures < 2:
        raise InputError(f"--captures must be at least 2, got {captures}")
    profile = get_profile(camera)
    arm, target, placement, q = study_cell(robot, target_path)
    if capture_joints_deg is not None:
        q = np.radians(capture_joints_deg)
    streams = np.random.SeedSequence(seed).spawn(captures)
    vertices = []
    poses: list[tuple] = []  # (capture, the model fit's target pose against the truth), for camera_repeatability_poses.csv
    failed: list[dict] = []
    with Scene(arm, target, placement) as scene:
        if capture_joints_deg is None:
            check_view_range(scene, q, camera)
        bar = _progress_bar(captures, f"{camera} captures") if show_progress else None
        for k in range(captures):
            try:
                cap = capture(scene, profile, q, rng=np.random.default_rng(streams[k]), scan=scan)
                vertices.append(_paper_vertices(cap, target, seed, k, scene.world_from_target, poses))
            except (FusionError, calib.CalibrationError) as exc:  # a failed capture is a result: its vertices are undetermined
                vertices.append(np.full((target.n_vertices, 3), np.nan))
                failed.append({"capture": k + 1, "reason": str(exc).splitlines()[0] if str(exc) else type(exc).__name__})
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    if len(failed) > captures - 2:
        raise calib.CalibrationError(f"{len(failed)} of {captures} captures failed, fewer than 2 to compare; the first: capture "
                                     f"{failed[0]['capture']}: {failed[0]['reason']}")
    vertices = np.array(vertices)  # (captures, V, 3) metres
    rows = pairwise_distance_rows(vertices, target.vertex_ids)
    dist = np.array([r[3] for r in rows])
    lo, hi = PAPER_REPEATABILITY_BANDS_MM.get(camera, (np.nan, np.nan))
    summary = {
        "camera": camera,
        "robot": robot,
        "captures": captures,
        "distances": len(rows),
        "median_mm": float(np.nanmedian(dist)),
        "mean_mm": float(np.nanmean(dist)),
        "p10_mm": float(np.nanpercentile(dist, 10)),
        "p90_mm": float(np.nanpercentile(dist, 90)),
        "paper_band_mm": [lo, hi],
        "share_in_paper_band": float(np.mean((dist >= lo) & (dist <= hi))),
        "gaussian_max_share_in_band": max_chi_share(lo, hi) if np.isfinite(lo) else None,
        "paper_share": PAPER_REPEATABILITY_SHARES.get(camera),
        "undetermined_vertices": int(np.isnan(vertices[..., 0]).sum()),
        "failed_captures": failed,
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "camera_repeatability.csv", ["vertex", "capture_a", "capture_b", "distance_mm"], rows)
        _write_csv(out / "camera_repeatability_poses.csv", POSE_COLUMNS, poses)
        plot_repeatability({camera: dist}, out / "camera_repeatability.png")
    return {"summary": summary, "distances_mm": dist, "vertices_camera": vertices, "rows": rows}


#: The columns of ``camera_repeatability_poses.csv``.
POSE_COLUMNS = ["capture", "rotation_x_mrad", "rotation_y_mrad", "rotation_z_mrad", "centroid_shift_x_mm", "centroid_shift_y_mm", "centroid_shift_z_mm"]


def _paper_vertices(cap, target, seed: int, k: int, world_from_target: np.ndarray, poses: list) -> np.ndarray:
    """The paper's vertices (the planes' intersections) of capture ``k`` (0-based), and its row of ``poses``.

    One detection serves both: the model fit (``estimator="model"``) keeps the intersected vertices it starts from, which
    are the paper's estimator's, bit for bit (the same detection with the same generator). Should the model fit itself
    refuse where the intersections stand, they come from the paper's estimator alone and the capture has no pose row.
    """
    try:
        loc = calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng([seed, k]), estimator="model")
    except calib.CalibrationError:
        loc = calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng([seed, k]), estimator=PAPER_ESTIMATOR)
        return loc.vertices_camera
    camera_from_target = calib.invert_transform(cap.world_from_camera) @ world_from_target
    error = loc.camera_from_target @ calib.invert_transform(camera_from_target)  # true camera frame -> as captured
    centroid = calib.apply_transform(camera_from_target, target.vertices_target).mean(axis=0)
    shift = calib.apply_transform(error, centroid[None])[0] - centroid
    poses.append((k + 1, *(float(v) for v in calib.rotvec_from_matrix(error[:3, :3]) * 1e3), *(float(v) for v in shift * 1e3)))
    return loc.vertices_camera_intersected


def pairwise_distance_rows(positions: np.ndarray, vertex_ids: np.ndarray) -> list[tuple]:
    """Rows (vertex, a, b, distance_mm) for every vertex and every pair a < b of repetitions (1-based).

    positions : (R, V, 3) metres, the same V points measured R times.
    """
    pairs = list(itertools.combinations(range(len(positions)), 2))
    return [(int(vid), a + 1, b + 1, float(np.linalg.norm(positions[a, k] - positions[b, k]) * 1e3))
            for k, vid in enumerate(vertex_ids) for a, b in pairs]


def max_chi_share(lo_mm: float, hi_mm: float, dof: int = 3) -> float:
    """Largest share of distances in [lo, hi] that Gaussian per-capture errors can give.

    The distance between two independent isotropic 3D Gaussian errors follows a chi distribution with
    3 degrees of freedom (fewer if the errors are confined to a plane or a line). Its shape is fixed,
    so only its scale can be tuned: this is the best share over all scales.
    """
    from scipy.optimize import minimize_scalar
    from scipy.stats import chi

    def neg(log_scale: float) -> float:
        d = chi(dof, scale=np.exp(log_scale))
        return -(d.cdf(hi_mm) - d.cdf(lo_mm))

    res = minimize_scalar(neg, bounds=(np.log(lo_mm / 10), np.log(hi_mm * 10)), method="bounded")
    return float(-res.fun)


def plot_repeatability(distances_mm: dict[str, np.ndarray], path: str | Path) -> None:
    """Probability histogram of the pairwise distances per camera, with the paper's band shaded (figure 7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(distances_mm)
    fig, axes = plt.subplots(1, n, figsize=(6.0 * n, 4.2), dpi=120, squeeze=False)
    for ax, (camera, d) in zip(axes[0], distances_mm.items()):
        d = d[np.isfinite(d)]
        top = max(np.percentile(d, 99.5) * 1.15, PAPER_REPEATABILITY_BANDS_MM.get(camera, (0, 0))[1] * 1.3)
        bins = np.linspace(0, top, 31)
        weights = np.full(len(d), 1.0 / len(d))
        ax.hist(d, bins=bins, weights=weights, color="#3a78b5", edgecolor="white")
        lo, hi = PAPER_REPEATABILITY_BANDS_MM.get(camera, (None, None))
        if lo is not None:
            share = np.mean((d >= lo) & (d <= hi))
            ax.axvspan(lo, hi, color="orange", alpha=0.25, label=f"paper's band {lo}-{hi} mm (twin: {share:.0%} of distances)")
        med = np.median(d)
        ax.axvline(med, color="k", linestyle="--", label=f"median {med:.3f} mm")
        ax.set_xlabel("distance between captures of the same vertex (mm)")
        ax.set_ylabel("probability per bin")
        ax.set_title(f"{camera}: camera repeatability, {len(d)} distances")
        ax.legend(fontsize=8)
    save_figure(fig, path)


# ----------------------------------------------------------------------------- robot repeatability (figure 9)

#: The paper's measured mean all-vs-all distance of the LR Mate (mm), and FANUC's specification (+- mm).
PAPER_ROBOT_REPEATABILITY_MEAN_MM = 0.006
FANUC_REPEATABILITY_SPEC_MM = 0.02


def robot_repeatability(*, repetitions: int = 10, seed: int = 0, out_dir: str | Path | None = None, robot_errors=None,
                        robot: str = "lrmate200id", target_path: str | Path | None = None, show_progress: bool = True) -> dict:
    """The paper's figure 9: its target's vertices (15 on the three cubes) taught once, the program replayed ``repetitions`` times.

    For each point, the distance between the physical tip positions of every pair of
    repetitions (45 pairs for 10 repetitions, 675 distances in all), as a laser tracker
    would measure them. Writes ``robot_repeatability.csv`` (vertex, repetition_a,
    repetition_b, distance_mm) and ``robot_repeatability.png``.

    Parameters
    ----------
    repetitions : int
        Replays of the taught program, at least 2.
    seed : int
        Seeds the teaching and the replays (children of ``SeedSequence(seed)``).
    robot_errors : RobotErrorModel, optional
        The robot's error sources, SI units (default: ``RobotErrorModel()``).
    out_dir, robot, target_path, show_progress :
        As every study takes them (:mod:`sim.studies.common`).

    Returns
    -------
    dict
        ``summary`` (dict: mean, median and max distance, the paper's mean and FANUC's specification, and the
        model's ``repeatability_sigma_mm``; mm), ``distances_mm`` ((V * C(repetitions, 2),) float array, mm),
        ``tips_base`` ((repetitions, V, 3) float array, metres, robot ``base`` frame: the physical tip at each
        replay) and ``rows`` (list of (vertex, repetition_a, repetition_b, distance_mm), repetitions 1-based).

    Raises
    ------
    ValueError
        Fewer than 2 repetitions, or an unknown robot.
    """
    from ..cell.robot_errors import RobotErrorModel, replay_taught_points, robot_streams
    from ..cell.touch import teach_program

    if repetitions < 2:
        raise InputError(f"--repetitions must be at least 2, got {repetitions}")
    model = robot_errors or RobotErrorModel()
    teach_ss, replay_ss = np.random.SeedSequence(seed).spawn(2)
    robot_arm, target, placement, _ = study_cell(robot, target_path)
    # The time goes into teaching (the arm touching each vertex in pybullet); the replays are one draw, well under a millisecond.
    bar = _progress_bar(target.n_vertices, f"teaching, then {repetitions} replays", unit="touch") if show_progress else None
    with Scene(robot_arm, target, placement) as scene:
        _, arm, touches = teach_program(scene, model, robot_streams(teach_ss), progress=(lambda k, n: bar.update(1)) if bar is not None else None)
    tips = replay_taught_points(arm, touches.joints_rad, repetitions, model, np.random.default_rng(replay_ss))  # (R, V, 3) metres
    if bar is not None:
        bar.close()
    rows = pairwise_distance_rows(tips, target.vertex_ids)
    dist = np.array([r[3] for r in rows])
    summary = {
        "robot": robot,
        "repetitions": repetitions,
        "points": target.n_vertices,
        "distances": len(rows),
        "mean_mm": float(dist.mean()),
        "median_mm": float(np.median(dist)),
        "max_mm": float(dist.max()),
        "paper_mean_mm": PAPER_ROBOT_REPEATABILITY_MEAN_MM,
        "fanuc_spec_mm": FANUC_REPEATABILITY_SPEC_MM,
        "repeatability_sigma_mm": model.as_mm()["repeatability_sigma_mm"],
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "robot_repeatability.csv", ["vertex", "repetition_a", "repetition_b", "distance_mm"], rows)
        plot_robot_repeatability(rows, summary, out / "robot_repeatability.png")
    return {"summary": summary, "distances_mm": dist, "tips_base": tips, "rows": rows}


def plot_robot_repeatability(rows: list[tuple], summary: dict, path: str | Path) -> None:
    """Per-point box plot of the pairwise distances, with each distance as a dot (figure 9)."""
    plt = _plt()
    vids = sorted({r[0] for r in rows})
    data = [[r[3] for r in rows if r[0] == v] for v in vids]
    fig, ax = plt.subplots(figsize=(9, 4.2), dpi=120)
    ax.boxplot(data, positions=range(len(vids)), widths=0.6, showfliers=False)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for i, d in enumerate(data):
        ax.plot(i + rng.uniform(-0.18, 0.18, len(d)), d, ".", color="#3a78b5", alpha=0.5, ms=3)
    ax.axhline(summary["mean_mm"], color="k", ls="--", lw=1, label=f"mean {summary['mean_mm']:.4f} mm (paper {summary['paper_mean_mm']} mm)")
    ax.set_xticks(range(len(vids)), [str(v) for v in vids])
    ax.set_xlabel("vertex")
    ax.set_ylabel("distance between repetitions (mm)")
    ax.set_title(f"robot repeatability: {summary['repetitions']} replays, {summary['distances']} distances")
    ax.legend(fontsize=8)
    save_figure(fig, path)


# ----------------------------------------------------------------------------- calibration error (figure 8)


def calibration_error(camera: str, *, seed: int = 0, out_dir: str | Path | None = None, robot_errors=None, scan: ScanOptions = ScanOptions(),
                      robot: str = "lrmate200id", target_path: str | Path | None = None, progress=None) -> dict:
    """The paper's figure 8: the full method with manual touches, then each touched point against the
    camera-estimated point mapped to base. Also the ground-truth error of the transform.

    Writes ``calibration_error.csv`` (vertex, error_mm, error_x_mm, error_y_mm, error_z_mm; the error is
    touched - mapped, base frame) and ``calibration_error.png``.

    Parameters
    ----------
    camera : str
        A camera profile (``sim.PROFILES``).
    seed : int
        The twin run's seed (``TwinConfig.seed``).
    robot_errors : RobotErrorModel, optional
        The robot's error sources, SI units (default: ``RobotErrorModel()``).
    out_dir, scan, robot, target_path :
        As every study takes them (:mod:`sim.studies.common`).
    progress : callable(str), optional
        Called with a line per step of the run.

    Returns
    -------
    dict
        ``summary`` (dict: mean, max and RMS of the residual norms, mm; the transform's rotation error, degrees,
        and translation error, mm; the work-volume mapping error, mm), ``rows`` (list of (vertex, error_mm,
        error_x_mm, error_y_mm, error_z_mm), robot ``base`` frame), ``touched_base`` ((n, 3) float array, metres,
        robot ``base`` frame: the touched vertices the fit used) and ``result`` (the ``TwinResult``).

    Raises
    ------
    ValueError
        An unknown camera or robot, or a default pose outside the camera's range.
    calib.CalibrationError, calib.PlaneDetectionError, calib.InputError
        The calibrator refuses the run's touches or cloud.
    sim.sensors.fusion.FusionError
        A scan's frames cannot be fused.
    """
    from ..cell.robot_errors import RobotErrorModel
    from ..twin.run import TwinConfig, run_twin

    result = run_twin(TwinConfig(camera=camera, seed=seed, robot_errors=robot_errors or RobotErrorModel(), scan=scan, robot=robot, estimator=PAPER_ESTIMATOR,
                                 target_path=None if target_path is None else str(target_path)),
                      progress=progress)
    cal = result.calibration
    res_mm = cal.residuals_m * 1e3
    norms = np.linalg.norm(res_mm, axis=1)
    rows = [(int(v), float(n), float(x), float(y), float(z)) for v, n, (x, y, z) in zip(cal.vertex_ids, norms, res_mm)]
    e = result.errors
    summary = {
        "camera": camera,
        "robot": robot,
        "seed": seed,
        "points": len(rows),
        "mean_mm": float(norms.mean()),
        "max_mm": float(norms.max()),
        "rms_mm": float(np.sqrt(np.mean(norms**2))),
        "rotation_error_deg": e["rotation_error_deg"],
        "translation_error_mm": e["translation_error_mm"],
        "work_volume_mapping_error_rms_mm": e["work_volume_mapping_error_rms_mm"],
        "work_volume_mapping_error_max_mm": e["work_volume_mapping_error_max_mm"],
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "calibration_error.csv", ["vertex", "error_mm", "error_x_mm", "error_y_mm", "error_z_mm"], rows)
        plot_calibration_error({camera: rows}, out / "calibration_error.png")
    return {"summary": summary, "rows": rows, "touched_base": cal.touched_base, "result": result}


def plot_calibration_error(rows_by_camera: dict[str, list[tuple]], path: str | Path, ax=None) -> None:
    """Per-point calibration error (bars) and its x, y, z components (markers), per camera."""
    plt = _plt()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(9, 4.2), dpi=120)
    n = len(rows_by_camera)
    width = 0.8 / n
    colors = ["#3a78b5", "#d9822b", "#4a9a5b"]
    for i, (camera, rows) in enumerate(rows_by_camera.items()):
        vids = np.array([r[0] for r in rows])
        err = np.array([r[1] for r in rows])
        x = np.arange(len(vids)) + (i - (n - 1) / 2) * width
        ax.bar(x, err, width=width, color=colors[i % 3], alpha=0.8, label=f"{camera}: mean {err.mean():.3f} mm, max {err.max():.3f} mm")
        comps = np.abs(np.array([r[2:] for r in rows]))
        for c, m in zip(range(3), ("x", "+", "1")):
            ax.plot(x, comps[:, c], m, color="k", ms=4, alpha=0.7, label=f"|{'xyz'[c]}| component" if i == 0 else None)
    ax.set_xticks(np.arange(len(vids)), [str(v) for v in vids])
    ax.set_xlabel("vertex")
    ax.set_ylabel("touched - mapped camera point (mm)")
    ax.set_title("calibration error per point")
    ax.legend(fontsize=8)
    if own:
        save_figure(fig, path)
