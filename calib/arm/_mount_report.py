"""The mount's report (JSON, mm and degrees, as the keys say) and its matrix file (``mount_from_camera``, translation in mm,
under a header naming the mount link, the camera link and the robot).
"""

from __future__ import annotations

import numpy as np

from ..geometry import check_rigid
from ..io import PYTHON_PROGRAM, load_matrix, write_matrix
from ..solve import VerdictThresholds, exclusion_entry, matrix_mm as _matrix_mm, mm_or_none, report_dict, residual_entries, calibration_verdict
from ._mounted import MountCalibration

__all__ = ["mount_report_dict", "write_mount_matrix", "read_mount_matrix"]


def mount_report_dict(mc: MountCalibration, thresholds: VerdictThresholds = VerdictThresholds()) -> dict:
    """:func:`calib.report_dict` of a forearm-mounted calibration (the one report builder; this name is kept for its callers).

    Parameters
    ----------
    mc : MountCalibration
        The calibration (SI units).
    thresholds : VerdictThresholds
        The verdict's limits (metres), applied to all the used captures' stacked residuals.

    Returns
    -------
    dict
        ``report_dict(mc, thresholds)``.
    """
    return report_dict(mc, thresholds)


@report_dict.register
def _report_of_a_mount(mc: MountCalibration, thresholds: VerdictThresholds = VerdictThresholds()) -> dict:
    norms = np.linalg.norm(mc.residuals_m, axis=1)
    verdict, reasons = calibration_verdict(mc, thresholds)
    s = mc.spread
    return {
        "verdict": verdict,
        "verdict_reasons": reasons,
        "mount_from_camera": _matrix_mm(mc.mount_from_camera),
        "base_from_camera": _matrix_mm(mc.base_from_camera),
        "base_from_camera_at": f"the joints of capture {mc.reference + 1} ({mc.captures[mc.reference].name})",
        "frames": "mount_from_camera maps the camera optical frame (x right, y down, z forward) to the mount link's frame, the same at every joint vector; "
                  "base_from_camera = base_from_mount(joints) @ mount_from_camera",
        "units": {"translation": "mm", "residuals": "mm", "angles": "deg"},
        "captures_given": len(mc.captures),
        "captures_used": mc.n_used,
        "stacked_fit": mc.stacked_fit,
        **residual_entries(mc.rms_m, norms),
        "captures": [
            {"capture": k + 1, "name": c.name, "used": c.used, "reason": c.reason,
             "vertices": len(c.vertex_ids), "residual_rms_mm": mm_or_none(c.residual_rms_m), "loco_rms_mm": mm_or_none(c.loco_rms_m),
             "own_residual_rms_mm": None if c.calibration is None else c.calibration.rms_m * 1e3,
             "own_deviation_rotation_deg": None if not np.isfinite(c.deviation_rotation_rad) else float(np.degrees(c.deviation_rotation_rad)),
             "own_deviation_working_point_mm": mm_or_none(c.deviation_working_point_m),
             "own_mount_from_camera": None if c.mount_from_camera_own is None else _matrix_mm(c.mount_from_camera_own),
             "base_from_mount": _matrix_mm(c.base_from_mount)}
            for k, c in enumerate(mc.captures)],
        "capture_threshold_mm": mm_or_none(mc.capture_threshold_m),
        "spread": {"captures": s["captures"],
                   "rotation_rms_deg": None if not np.isfinite(s["rotation_rms_rad"]) else float(np.degrees(s["rotation_rms_rad"])),
                   "working_point_rms_mm": mm_or_none(s["working_point_rms_m"]), "working_point_sd_mm": mm_or_none(s["working_point_sd_m"]),
                   "working_point_se_mm": mm_or_none(s["working_point_se_m"]),
                   "meaning": "how far each capture's own mount_from_camera lies from the stacked fit (RMS), their sample standard deviation "
                              "and its standard error of the mean, at the working point: an empirical measure of the camera's per-capture error"},
        "working_distance_mm": mc.working_distance_m * 1e3,
        "touches": [{"row": int(r), "vertex": int(v), "residual_rms_mm": float(x * 1e3), "loo_residual_mm": mm_or_none(lo)}
                    for r, v, x, lo in zip(mc.touch_rows, mc.touch_vertex_ids, mc.touch_rms_m, mc.touch_loo_m)],
        "excluded": [exclusion_entry(r, v, why, lo) for r, v, why, lo in mc.excluded],
        "outlier_threshold_mm": mm_or_none(mc.outlier_threshold_m),
        "uncertainty": mc.uncertainty.as_dict() | {
            "model_mounted": "sigma from all stacked residuals, geometry of the distinct touches; the camera's per-capture prior averaged over the captures used; "
                             "at the reference capture's pose, without the arm's absolute accuracy at other poses"},
        "warnings": list(mc.warnings),
        "timings_s": mc.timings_s,
    }


def write_mount_matrix(path, mount_from_camera: np.ndarray, *, mount_link: str, camera_link: str = "camera_optical", robot: str = "", comment: str = "",
                       program: str = PYTHON_PROGRAM) -> None:
    """Write ``mount_from_camera`` as a matrix file (translation in mm) of kind ``mount_from_camera``, whose header names the mount link, the camera link and the robot.

    :func:`calib.write_matrix` with ``kind="mount_from_camera"``.

    Parameters
    ----------
    path : str or Path
        The file to write, atomically; its folder must exist.
    mount_from_camera : (4, 4) float array, metres
        Camera optical frame (x right, y down, z forward) -> the mount link.
    mount_link, camera_link : str
        The URDF links it joins (``camera-pose`` and ``verify`` check ``mount_link``).
    robot : str
        The robot (name and URDF), for the header.
    comment : str
        More header lines.
    program : str
        What writes it, for the ``# written by:`` line (``cubecal calibrate``).

    Raises
    ------
    InputError
        Not a rigid transform, or the folder does not exist.
    """
    entries = [("mount_link", mount_link), ("camera_link", camera_link)] + ([("robot", robot)] if robot else [])
    lines = ["base_from_camera(q) = base_from_mount(q) @ this matrix, at every joint vector q"] + ([comment] if comment else [])
    write_matrix(path, check_rigid(mount_from_camera, "mount_from_camera"), kind="mount_from_camera", source_frame=camera_link, target_frame=mount_link,
                 program=program, entries=entries, comment="\n".join(lines))


def read_mount_matrix(path) -> tuple[np.ndarray, str | None]:
    """Read a ``mount_from_camera`` matrix file: ``(matrix (4, 4), translation in metres; the mount link its header names, or None)``.

    A file of another kind (``base_from_camera``) is refused; one that does not say its kind is read as
    ``mount_from_camera`` (:func:`calib.load_matrix` tells the two apart).

    Parameters
    ----------
    path : str or Path
        A file :func:`write_mount_matrix` wrote (or any matrix file, translation in mm).

    Returns
    -------
    matrix : (4, 4) float array, metres
    mount_link : str or None

    Raises
    ------
    InputError
        Unreadable, not a 4x4 matrix file, or a file of another kind.
    """
    mf = load_matrix(path, kind="mount_from_camera")
    return mf.matrix, mf.entry("mount_link")
