"""The calibration's verdict and its JSON report (mm and degrees, as the keys say), as ``cubecal calibrate --report`` writes it.
"""

from __future__ import annotations

from functools import singledispatch

import numpy as np

from ..geometry import rotation_angle_rad
from ._calibrate import Calibration, VerdictThresholds

__all__ = ["verdict_of", "SAME_FRAME_TRANSLATION_M", "SAME_FRAME_ROTATION_RAD", "same_frame_reason", "mm_or_none", "matrix_mm",
           "residual_verdict", "residual_entries", "exclusion_entry", "report_dict"]


def verdict_of(rms_m: float, max_m: float, thresholds: VerdictThresholds = VerdictThresholds()) -> tuple[str, list[str]]:
    """``("ok" | "poor" | "fail", reasons)`` for residuals of RMS ``rms_m`` and maximum ``max_m``.

    Parameters
    ----------
    rms_m : float, metres
        RMS of the residual norms.
    max_m : float, metres
        Largest residual norm.
    thresholds : VerdictThresholds
        The limits, metres.

    Returns
    -------
    verdict : {"ok", "poor", "fail"}
        ``fail`` beyond a poor limit, ``poor`` beyond an ok limit, else ``ok``.
    reasons : list of str
        One line per limit exceeded, values in mm (empty for ``ok``).
    """
    reasons = []
    if rms_m > thresholds.poor_rms_m or max_m > thresholds.poor_max_m:
        if rms_m > thresholds.poor_rms_m:
            reasons.append(f"residual RMS {rms_m * 1e3:.3f} mm > {thresholds.poor_rms_m * 1e3:g} mm")
        if max_m > thresholds.poor_max_m:
            reasons.append(f"residual max {max_m * 1e3:.3f} mm > {thresholds.poor_max_m * 1e3:g} mm")
        return "fail", reasons
    if rms_m > thresholds.ok_rms_m:
        reasons.append(f"residual RMS {rms_m * 1e3:.3f} mm > {thresholds.ok_rms_m * 1e3:g} mm")
    if max_m > thresholds.ok_max_m:
        reasons.append(f"residual max {max_m * 1e3:.3f} mm > {thresholds.ok_max_m * 1e3:g} mm")
    return ("poor" if reasons else "ok"), reasons


# A camera's optical frame cannot sit within a centimetre of the robot's base frame, turned less than a degree
# from it: the camera would be inside the robot's base. A base_from_camera that close to the identity says that
# the cloud and the touched points were in one frame (a cloud already mapped to the base, or points in the camera frame).
SAME_FRAME_TRANSLATION_M = 0.010


SAME_FRAME_ROTATION_RAD = np.radians(1.0)


def same_frame_reason(base_from_camera: np.ndarray) -> str | None:
    """Why ``base_from_camera`` (4, 4), metres, cannot be a camera's pose because it is the identity; ``None`` if it is not.

    The touched points and the cloud in one frame calibrate to the identity with small residuals, which the
    residual verdict alone would call ``ok``.

    Parameters
    ----------
    base_from_camera : (4, 4) float array
        The calibration; translation in metres.

    Returns
    -------
    str or None
        The reason (within ``SAME_FRAME_TRANSLATION_M`` and ``SAME_FRAME_ROTATION_RAD`` of the identity), or ``None``.
    """
    t = float(np.linalg.norm(base_from_camera[:3, 3]))
    angle = rotation_angle_rad(base_from_camera[:3, :3])
    if t < SAME_FRAME_TRANSLATION_M and angle < SAME_FRAME_ROTATION_RAD:
        return f"base_from_camera is the identity to {t * 1e3:.2f} mm, {np.degrees(angle):.3f} deg: the cloud and the touched points are in one frame"
    return None


def mm_or_none(v: float | None) -> float | None:
    """Metres to mm for a report; None (JSON null) for None, NaN or infinity."""
    return None if v is None or not np.isfinite(v) else float(v) * 1e3


def matrix_mm(m: np.ndarray) -> list:
    """A 4x4 transform (translation in metres) as a report writes it: 4 lists of 4 floats, translation in mm."""
    m = np.array(m, float)
    m[:3, 3] *= 1e3
    return m.tolist()


def residual_verdict(rms_m: float, norms_m: np.ndarray, thresholds: VerdictThresholds = VerdictThresholds()) -> tuple[str, list[str]]:
    """:func:`verdict_of` for residuals of RMS ``rms_m`` and norms ``norms_m`` (metres; none: a maximum of NaN)."""
    return verdict_of(rms_m, float(norms_m.max()) if len(norms_m) else float("nan"), thresholds)


_VERDICT_ORDER = ("ok", "poor", "fail")


def uncertainty_verdict(verdict: str, reasons: list[str], uncertainty) -> tuple[str, list[str]]:
    """The residuals' verdict and reasons, made at least ``poor`` by what the uncertainty shows that no residual does:
    a cloud's scale beyond its camera's stated trueness (``calib.ScaleCheck.outside_trueness``, not corrected), and a
    cloud noisier than its camera model's ``noise_ratio_limit``.

    Parameters
    ----------
    verdict : {"ok", "poor", "fail"}
        The residuals' verdict (:func:`verdict_of`).
    reasons : list of str
        Its reasons.
    uncertainty : Uncertainty or None
        The calibration's uncertainty (its ``scale_checks``).
    """
    if uncertainty is None:
        return verdict, reasons
    extra = []
    off = [c for c in uncertainty.scale_checks if c.outside_trueness and not c.corrected]
    if off:
        extra.append(max(off, key=lambda c: abs(c.scale_error)).reason("the camera"))
    if np.isfinite(uncertainty.noise_ratio) and uncertainty.noise_ratio > uncertainty.noise_ratio_limit:
        extra.append(f"the cloud is {uncertainty.noise_ratio:.2f} x noisier than the camera's datasheet, beyond the {uncertainty.noise_ratio_limit:g} x "
                     "for which its error model is known to hold (a fused scan this noisy can drift by more than the bound): clean the lens, "
                     "shade the cell, or scan again")
    if not extra:
        return verdict, reasons
    return _VERDICT_ORDER[max(_VERDICT_ORDER.index(verdict), 1)], [*reasons, *extra]


def calibration_verdict(calibration, thresholds: VerdictThresholds = VerdictThresholds()) -> tuple[str, list[str]]:
    """The verdict and its reasons that :func:`report_dict` gives ``calibration`` (a ``Calibration`` or a
    ``calib.MountCalibration``), without building the report: the residuals' (:func:`verdict_of`), lowered by what the
    uncertainty shows (:func:`uncertainty_verdict`), and for one capture ``fail`` when its result is the identity
    (:func:`same_frame_reason`).

    Parameters
    ----------
    calibration : Calibration or MountCalibration
        The calibration (SI units).
    thresholds : VerdictThresholds
        The residual limits, metres.

    Returns
    -------
    verdict : {"ok", "poor", "fail"}
    reasons : list of str
    """
    norms = np.linalg.norm(calibration.residuals_m, axis=1)
    verdict, reasons = uncertainty_verdict(*residual_verdict(calibration.rms_m, norms, thresholds), calibration.uncertainty)
    if isinstance(calibration, Calibration):
        same_frame = same_frame_reason(calibration.base_from_camera)
        if same_frame:
            verdict, reasons = "fail", [same_frame, *reasons]
    return verdict, reasons


def residual_entries(rms_m: float, norms_m: np.ndarray) -> dict:
    """A report's ``vertex_rms_mm`` and ``vertex_max_mm`` (``None`` without residuals) from metres."""
    return {"vertex_rms_mm": rms_m * 1e3, "vertex_max_mm": float(norms_m.max() * 1e3) if len(norms_m) else None}


def exclusion_entry(row: int, vertex: int | None, reason: str, loo_residual_m: float | None) -> dict:
    """A report's entry of an excluded touch: its row, vertex, reason and leave-one-out residual (mm, or ``None``)."""
    return {"row": row, "vertex": vertex, "reason": reason, "loo_residual_mm": mm_or_none(loo_residual_m)}


@singledispatch
def report_dict(calibration, thresholds: VerdictThresholds = VerdictThresholds()) -> dict:
    """A JSON-ready report of a calibration (lengths in mm, angles in degrees), with its verdict: the one report builder
    of every kind of calibration, as ``cubecal calibrate --report`` writes it.

    Parameters
    ----------
    calibration : Calibration or MountCalibration
        The calibration (SI units): ``base_from_camera`` from one capture (:class:`Calibration`), or ``mount_from_camera``
        from the captures of a forearm camera (``calib.MountCalibration``, whose builder ``calib.arm`` registers here).
    thresholds : VerdictThresholds
        The verdict's limits, metres; with several captures they apply to all the used captures' stacked residuals.

    Returns
    -------
    dict
        Both kinds: ``verdict`` and ``verdict_reasons`` (:func:`verdict_of`), ``base_from_camera`` (4 lists of 4 floats,
        camera optical frame (x right, y down, z forward) -> robot ``base``, translation in mm; for a mount, at the
        reference capture), ``frames``, ``units``, the residuals' RMS and maximum (mm), ``excluded``,
        ``outlier_threshold_mm``, ``uncertainty`` (:meth:`Uncertainty.as_dict`, mm and degrees) and ``timings_s``
        (seconds).

        One capture adds ``thresholds_mm``, per-vertex residuals and coordinates in mm (``camera_xyz_mm`` camera
        optical frame, ``touched_base_mm`` and ``residual_xyz_mm`` base frame), the correspondence, lost vertices,
        faces and detection information (``_m`` keys converted to ``_mm``).

        A mount adds ``mount_from_camera`` (translation in mm), ``captures`` (per capture: used, reason, vertices,
        residual RMS, leave-one-capture-out RMS, its own estimate's deviation), ``spread`` (mm, degrees), ``touches``
        and ``warnings``.

    Raises
    ------
    TypeError
        If ``calibration`` is neither kind.
    """
    raise TypeError(f"report_dict: expected a calib.Calibration or a calib.MountCalibration, got {type(calibration).__name__}")


@report_dict.register
def _report_of_one_capture(cal: Calibration, thresholds: VerdictThresholds = VerdictThresholds()) -> dict:
    verdict, reasons = calibration_verdict(cal, thresholds)
    a = cal.assignment
    return {
        "verdict": verdict,
        "verdict_reasons": reasons,
        "thresholds_mm": {k[:-2]: v * 1e3 for k, v in vars(thresholds).items()},
        "base_from_camera": matrix_mm(cal.base_from_camera),
        "units": {"translation": "mm", "residuals": "mm"},
        "frames": "base_from_camera maps camera optical frame (x right, y down, z forward) to robot base",
        "vertices_used": len(cal.vertex_ids),
        **residual_entries(cal.rms_m, cal.residual_norms_m),
        "vertices": [
            {"id": int(i), "row": int(r), "residual_mm": float(n * 1e3), "residual_xyz_mm": (v * 1e3).tolist(), "loo_residual_mm": float(lo * 1e3),
             "condition": float(c), "derived_faces": list(d), "camera_xyz_mm": (x * 1e3).tolist(), "touched_base_mm": (t * 1e3).tolist()}
            for i, r, n, v, lo, c, d, x, t in zip(cal.vertex_ids, cal.rows, cal.residual_norms_m, cal.residuals_m, cal.loo_residuals_m,
                                                   cal.vertex_conditions, cal.vertex_derived, cal.vertices_camera, cal.touched_base)
        ],
        "correspondence": {
            "declared_vertex_of_row": None if a is None else a.declared.tolist(),
            "found_vertex_of_row": None if a is None else a.vertex_of_row.tolist(),
            "in_declared_order": None if a is None else a.in_declared_order,
            "relabelled": [] if a is None else [{"row": r, "declared": d, "found": f} for r, d, f in a.relabelled],
        },
        "excluded": [exclusion_entry(e.row, e.vertex, e.reason, e.loo_residual_m) for e in cal.excluded],
        "outlier_threshold_mm": mm_or_none(cal.outlier_threshold_m),
        "lost_vertices": [{"vertex": v, "reason": why} for v, why in cal.lost],
        "uncertainty": None if cal.uncertainty is None else cal.uncertainty.as_dict(),
        "faces": [
            {"name": f.name, "inliers": f.n_inliers, "rms_mm": None if np.isnan(f.rms_m) else f.rms_m * 1e3, "derived_from": list(f.derived_from)}
            for f in cal.faces
        ],
        "detection": {(k[:-2] + "_mm" if k.endswith("_m") else k): (v * 1e3 if k.endswith("_m") else v) for k, v in cal.detection_info.items() if k != "table"}
        | {"table_found": cal.detection_info.get("table") is not None},
        "timings_s": cal.timings_s,
    }
