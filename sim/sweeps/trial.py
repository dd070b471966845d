"""One sweep trial, kept in a module with light imports.

A process pool (or a Dask worker) unpickles ``run_trial`` by importing this module;
nothing heavy is imported at module level, so that ``limit_threads`` can cap
the native thread pools before numpy, Open3D and pybullet load.
"""

from __future__ import annotations

import os
import time

__all__ = ["run_trial", "limit_threads", "init_worker", "trial_key"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS", "TBB_NUM_THREADS", "NUMBA_NUM_THREADS")


def limit_threads(n: int = 1) -> None:
    """Pool initialiser: one native thread per worker, so that N workers use N cores without oversubscription."""
    for var in _THREAD_VARS:
        os.environ[var] = str(n)


def init_worker(counter, threads: int = 1) -> None:
    """Pool initialiser: ``threads`` native threads, and the worker pinned to one core of its own.

    ``counter`` is a shared ``multiprocessing.Value`` that numbers the workers as they start; worker ``i``
    runs on the ``i``-th core this process may use (modulo their count). Capping the thread variables
    alone leaves the ray casting's task scheduler (Embree's, under Open3D) free to start a thread per
    core in every worker, so two workers on two cores ran four busy threads and each capture took
    27 % longer than alone. Pinned, each worker's libraries see one core and start one thread.
    """
    limit_threads(threads)
    if not hasattr(os, "sched_setaffinity"):  # not Linux: threads capped, not pinned
        return
    with counter.get_lock():
        index = counter.value
        counter.value += 1
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[index % len(cores)]})


#: Factors added after sweep folders were first written, with their defaults: at the default they are left out of a trial's
#: key, so that a folder written before them resumes instead of running every trial again.
LATER_FACTORS = {"frames": 24, "noisy_frames": 0, "estimator": "intersect", "target": None, "stacked_fit": "kabsch", "table_candidates": 1, "arm": None,
                 "robot_accuracy_mm": None, "scale_error_ppm": 0.0}


def trial_key(cell: dict, trial: int) -> str:
    """A stable key of a trial: the cell's factor values and the trial number."""
    import json

    kept = {k: v for k, v in cell.items() if not (k in LATER_FACTORS and v == LATER_FACTORS[k])}
    return json.dumps({"cell": kept, "trial": trial}, sort_keys=True)


#: A what-if a row records beside the bound: the 95 % bound had the user stated an uncalibrated arm's absolute accuracy
#: (mm per axis at the touches; the error budget's 0.675 mm RMS over the work volume for the twin's kinematic errors, over sqrt 3).
ARM_ACCURACY_WHAT_IF_MM = 0.4
#: The nominal levels (besides 95 %) whose predicted bound a row records, for reliability diagrams.
BOUND_LEVELS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.99)


def _nan() -> float:
    return float("nan")


def run_trial(spec: dict) -> dict:
    """Run one twin trial from a JSON-ready spec and return its row (inputs, truth errors, the calibrator's own view).

    ``spec``: ``{"cell": {factor: value}, "trial": int, "seed": int, "vertex_ids": [..] | None}``.
    A trial the calibrator refuses is a row with ``status`` ``"refused: <why>"`` and NaN errors: refusals are results too.
    A cell the twin cannot set up (a view out of the arm's reach or colliding, a target the tool cannot touch at every
    vertex, a scan KinectFusion cannot fuse) is a row with ``status`` ``"setup: <why>"``: not the calibrator's doing,
    which a study that draws its cells redraws (``sim.studies.trust``).
    """
    from dataclasses import replace

    import numpy as np

    import calib

    from ..cell.robot_errors import RobotErrorModel
    from ..cell.scene import SetupError, TargetPlacement
    from ..cell.touch import TouchError
    from ..sensors.fusion import FusionError
    from ..twin.run import TwinConfig, run_twin

    cell = spec["cell"]
    row: dict = {**cell, "trial": spec["trial"], "seed": spec["seed"], "vertex_ids": ",".join(map(str, spec["vertex_ids"])) if spec["vertex_ids"] else "all"}
    row.update(_scans(()))  # filled in once the twin has captured (run_twin's on_simulated), a refused trial's too
    t0 = time.perf_counter()
    try:
        kwargs: dict = {}
        if cell.get("distance_mm") is not None or cell.get("elevation_deg") is not None:
            if cell.get("distance_mm") is None or cell.get("elevation_deg") is None:
                raise calib.InputError("a camera view needs both distance_mm and elevation_deg")
            kwargs["camera_view"] = (cell["distance_mm"] * 1e-3, cell["elevation_deg"])
        if cell.get("target_x_mm") is not None or cell.get("target_y_mm") is not None or cell.get("target_yaw_deg") is not None:
            from ..twin.views import robot_defaults

            default = robot_defaults(cell["robot"]).placement
            kwargs["placement"] = TargetPlacement(
                center_xy_m=(default.center_xy_m[0] if cell.get("target_x_mm") is None else cell["target_x_mm"] * 1e-3,
                             default.center_xy_m[1] if cell.get("target_y_mm") is None else cell["target_y_mm"] * 1e-3),
                yaw_deg=default.yaw_deg if cell.get("target_yaw_deg") is None else cell["target_yaw_deg"])
        magnitudes = dict(touch_sigma_mm=cell["touch_sigma_mm"], repeatability_sigma_mm=cell["repeatability_sigma_mm"], tcp_error_mm=cell["tcp_error_mm"])
        if cell.get("arm") is not None:  # an arm with calibrated or uncalibrated kinematics, as a user would name it
            errors_model = RobotErrorModel.of_arm(cell["arm"], **magnitudes)
        else:
            errors_model = RobotErrorModel.from_mm(absolute_accuracy=bool(cell.get("absolute_accuracy", 0)), **magnitudes)
        if cell.get("frames") is not None or cell.get("noisy_frames") is not None:
            from ..twin.capture import ScanOptions

            scan = ScanOptions()
            if cell.get("frames") is not None:
                scan = replace(scan, frames=int(cell["frames"]), static_frames=min(scan.static_frames, int(cell["frames"]) - 1))
            # A cell without the factor (a row written before it) scanned as long as its frames said: LATER_FACTORS.
            noisy = int(cell.get("noisy_frames", LATER_FACTORS["noisy_frames"]))
            kwargs["scan"] = replace(scan, noisy_frames=noisy or None)
        config = TwinConfig(camera=cell["camera"], robot=cell["robot"], seed=spec["seed"], robot_errors=errors_model, noise_scale=cell["noise_scale"],
                            vertex_ids=tuple(spec["vertex_ids"]) if spec["vertex_ids"] else None, detection_voxel_mm=cell.get("detect_voxel_mm"),
                            captures=int(cell.get("captures", 1)), estimator=cell.get("estimator", LATER_FACTORS["estimator"]), target_path=cell.get("target"),
                            stacked_fit=cell.get("stacked_fit", LATER_FACTORS["stacked_fit"]), table_candidates=int(cell.get("table_candidates", LATER_FACTORS["table_candidates"])),
                            robot_accuracy_mm=cell.get("robot_accuracy_mm"), scale_error_ppm=float(cell.get("scale_error_ppm") or 0.0), **kwargs)
        result = run_twin(config, capture_cache=spec.get("capture_cache"), on_simulated=lambda sim_cell: row.update(_scans(sim_cell.captures)))
        cal, mounted = result.calibration, result.mounted
        u = cal.uncertainty if mounted is None else mounted.uncertainty
        work = np.array([[0.0, 0.0, u.working_distance_m]])
        true_at_work_mm = float(np.linalg.norm(calib.apply_transform(result.base_from_camera_estimate, work) - calib.apply_transform(result.base_from_camera_true, work)) * 1e3)
        verdict, _ = calib.calibration_verdict(cal if mounted is None else mounted)  # the verdict the user reads (the report's)
        scales = [c for c in u.scale_checks]
        if mounted is None:
            vertices_used, excluded = int(len(cal.vertex_ids)), ",".join(str(x.vertex) for x in cal.excluded)
            captures_used, spread_mm = 1, None  # none to spread (None, not NaN: rows compare equal after a JSON round trip)
        else:
            vertices_used, excluded = int(len(mounted.touch_rows)), ",".join(str(x[1]) for x in mounted.excluded)
            sd = mounted.spread["working_point_sd_m"]
            captures_used, spread_mm = mounted.n_used, (float(sd) * 1e3 if np.isfinite(sd) else None)
        e = result.errors
        row.update(status="ok", rotation_error_deg=e["rotation_error_deg"], translation_error_mm=e["translation_error_mm"],
                   work_volume_rms_mm=e["work_volume_mapping_error_rms_mm"], work_volume_max_mm=e["work_volume_mapping_error_max_mm"],
                   target_max_mm=e["target_mapping_error_max_mm"], error_at_working_point_mm=true_at_work_mm,
                   residual_rms_mm=e["vertex_rms_mm"], residual_max_mm=e["vertex_max_mm"],
                   predicted_sigma_mm=u.working_point_sigma_m * 1e3, predicted_bound95_mm=u.working_point_bound95_m * 1e3,
                   predicted_rotation_sigma_deg=float(np.degrees(u.rotation_sigma_rad)), within_bound95=bool(true_at_work_mm <= u.working_point_bound95_m * 1e3),
                   verdict=verdict, vertices_used=vertices_used, excluded=excluded, unseen_pose_rms_mm=e["unseen_pose_mapping_error_rms_mm"],
                   unseen_pose_max_mm=e["unseen_pose_mapping_error_max_mm"], captures_used=captures_used, capture_spread_sd_mm=spread_mm,
                   mount_rotation_error_deg=float(np.degrees(calib.rotation_angle_rad((calib.invert_transform(result.mount_from_camera_true) @ result.mount_from_camera_estimate)[:3, :3]))),
                   capture_s=float(result.timings_s["capture_s"]), frames_dropped=result.capture.stats.get("frames_dropped"),
                   noise_scale_estimated=result.capture.stats.get("noise_scale_estimated"), prior_inflation=float(u.inflation),
                   cloud_noise_over_datasheet=float(u.noise_ratio) if np.isfinite(u.noise_ratio) else None,
                   **{f"predicted_bound{int(round(q * 100))}_mm": u.bound_m(q) * 1e3 for q in BOUND_LEVELS},
                   predicted_bound95_arm_mm=u.bound_m(0.95, extra_cov_m2=(ARM_ACCURACY_WHAT_IF_MM * 1e-3) ** 2 * np.eye(3)) * 1e3,
                   robot_accuracy_stated_mm=u.robot_accuracy_sigma_m * 1e3, predicted_bound95_without_arm_mm=replace(u, robot_accuracy_sigma_m=0.0).bound_m(0.95) * 1e3,
                   dominant_term=u.dominant_term, scale_measured_ppm=max((c.scale_error * 1e6 for c in scales), key=abs, default=None),
                   scale_sigma_ppm=max((c.sigma * 1e6 for c in scales), default=None))
        row["within_bound95_arm"] = bool(true_at_work_mm <= row["predicted_bound95_arm_mm"])
    except (SetupError, FusionError, TouchError) as exc:  # the twin's own set-up: a view out of reach, a target the tool cannot touch, a scan it cannot fuse
        _failed(row, "setup: " + (str(exc).splitlines()[0] if str(exc) else type(exc).__name__))
    except calib.CalibrationError as exc:  # the calibrator's refusal: a result too
        _failed(row, "refused: " + (str(exc).splitlines()[0] if str(exc) else type(exc).__name__))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _scans(captures) -> dict:
    """What a trial's KinectFusion scans were, from their captures' ``stats``: ``scan_frames``, the frames of its longest scan
    (its ``frames``, or ``noisy_frames`` where the first frame was noisier than ``noisy_above``), and ``scan_noise_scale``,
    the largest noise scale a scan measured (its fusion's estimate from its first frame); both None for a single shot."""
    frames = [c.stats["frames"] for c in captures if "frames" in c.stats]
    noise = [c.stats["noise_scale_estimated"] for c in captures if "noise_scale_estimated" in c.stats]
    return {"scan_frames": max(frames) if frames else None, "scan_noise_scale": max(noise) if noise else None}


def _failed(row: dict, status: str) -> None:
    """A row without a calibration: ``status`` and NaN (or empty) results."""
    row.update(status=status, rotation_error_deg=_nan(), translation_error_mm=_nan(),
               work_volume_rms_mm=_nan(), work_volume_max_mm=_nan(), target_max_mm=_nan(), error_at_working_point_mm=_nan(),
               residual_rms_mm=_nan(), residual_max_mm=_nan(), predicted_sigma_mm=_nan(), predicted_bound95_mm=_nan(),
               predicted_rotation_sigma_deg=_nan(), within_bound95=False, verdict="fail", vertices_used=0, excluded="", unseen_pose_rms_mm=_nan(),
               unseen_pose_max_mm=_nan(), captures_used=0, capture_spread_sd_mm=None, mount_rotation_error_deg=_nan(), capture_s=_nan(),
               frames_dropped=None, noise_scale_estimated=None, prior_inflation=_nan(), cloud_noise_over_datasheet=None,
               **{f"predicted_bound{int(round(q * 100))}_mm": _nan() for q in BOUND_LEVELS}, predicted_bound95_arm_mm=_nan(), within_bound95_arm=False,
               robot_accuracy_stated_mm=_nan(), predicted_bound95_without_arm_mm=_nan(), dominant_term=None, scale_measured_ppm=None, scale_sigma_ppm=None)
