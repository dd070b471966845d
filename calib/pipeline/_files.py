"""The calibrator on a real cell's files, as ``cubecal calibrate`` runs it: the same loading, unit detection and checks.

- :func:`locate_in_cloud`: steps 1-3 on a cloud read by :func:`calib.load_cloud`, with errors naming the file and any unit doubt;
- :func:`calibrate_files`: the files read (:func:`calib.load_touched`, :func:`calib.load_cloud`), then the calibration and its report.

Frames: clouds are in the camera optical frame (x right, y down, z forward), touched points in the robot's
``base`` frame. Everything returned is in metres; the report is in mm and degrees, as its keys say.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..detect import PlaneDetectionOptions
from ..errors import CalibrationError, PlaneDetectionError
from ..io import LoadedCloud, TouchedPoints, depth_scale_hint, load_cloud, load_touched
from ..solve import (
    DEFAULT_ESTIMATOR, Calibration, LocatedVertices, SolveOptions, VerdictThresholds, calibrate_located, check_touched, locate_vertices, report_dict,
)
from ..target import Target, load_target

__all__ = ["FileCalibration", "calibrate_files", "locate_in_cloud"]


@dataclass(frozen=True, eq=False)
class FileCalibration:
    """What :func:`calibrate_files` answers.

    Attributes
    ----------
    calibration : Calibration
        ``calibration.base_from_camera`` is the (4, 4) transform, metres, camera optical frame -> ``base``;
        residuals, exclusions, lost vertices and the uncertainty are beside it.
    report : dict
        The JSON report ``cubecal calibrate --report`` writes (mm and degrees), with ``verdict``.
    cloud : LoadedCloud
    touched : TouchedPoints
    """

    calibration: Calibration
    report: dict
    cloud: LoadedCloud
    touched: TouchedPoints

    @property
    def verdict(self) -> str:
        """``"ok"``, ``"poor"`` or ``"fail"`` (see :class:`VerdictThresholds`)."""
        return self.report["verdict"]


def locate_in_cloud(loaded: LoadedCloud, *, target: Target, rng: np.random.Generator, detection: PlaneDetectionOptions,
                    intrinsics: str | Path | None = None, estimator: str = DEFAULT_ESTIMATOR) -> LocatedVertices:
    """Steps 1-3 on a loaded cloud (:func:`calib.locate_vertices`), with errors that name the file and any unit or depth-scale doubt.

    Parameters
    ----------
    loaded : LoadedCloud
        The cloud (``points_m``: (N, 3), metres, camera optical frame, x right, y down, z forward).
    target : Target
    rng : numpy.random.Generator
        Seeds RANSAC and the clustering (``cubecal calibrate --seed S`` uses ``numpy.random.default_rng(S)``).
    detection : PlaneDetectionOptions
    intrinsics : path, optional
        The depth PNG's intrinsics file, named in a depth-scale hint.
    estimator : {"intersect", "model"}
        As for :func:`calib.locate_vertices`.

    Returns
    -------
    LocatedVertices
    """
    # A unit or depth scale in doubt is the likelier cause of a target not found than anything detection could
    # tune: it leads the message, and detection's own hints (a wall, say) are dropped.
    cause, doubt = "", ""
    if loaded.units_detected:
        detected = loaded.units_detected
        cause = f"--cloud-units {loaded.units} was given, but the cloud looks like {detected}"
        doubt = f"{loaded.units_note}; drop --cloud-units (auto) or pass --cloud-units {detected}"
    elif loaded.format == "depth-png":
        doubt = depth_scale_hint(loaded.points_m[:, 2], loaded.source, intrinsics)
        cause = "its depth_scale looks wrong" if doubt else ""
    try:
        return locate_vertices(loaded.points_m, target=target, rng=rng, detection=detection, estimator=estimator)
    except PlaneDetectionError as exc:
        if cause:
            raise PlaneDetectionError(f"cloud {loaded.source}: {cause}; {exc.cause}", found=exc.found, needed=exc.needed, hint=doubt) from None
        raise PlaneDetectionError(f"cloud {loaded.source}: {exc.cause}", found=exc.found, needed=exc.needed, hint=exc.hint) from None
    except CalibrationError as exc:
        if cause:
            raise type(exc)(f"cloud {loaded.source}: {cause}; {str(exc).splitlines()[0]}\n{doubt}") from None
        raise type(exc)(f"cloud {loaded.source}: {exc}") from None


def calibrate_files(points: str | Path | TouchedPoints, cloud: str | Path | LoadedCloud, *, target: Target | None = None, seed: int = 0,
                    cloud_units: str = "auto", intrinsics: str | Path | None = None, roi_m: np.ndarray | None = None,
                    vertex_ids: tuple[int, ...] | list[int] | None = None, options: SolveOptions = SolveOptions(),
                    detection: PlaneDetectionOptions = PlaneDetectionOptions(), thresholds: VerdictThresholds = VerdictThresholds()) -> FileCalibration:
    """Calibrate from a real cell's files exactly as ``cubecal calibrate`` does (the CLI calls this).

    Parameters
    ----------
    points : path or TouchedPoints
        The touched vertices (see :func:`load_touched`).
    cloud : path or LoadedCloud
        The capture (see :func:`load_cloud`).
    target : Target, optional
        Default: the three-cube target.
    seed : int
        Seeds RANSAC (``numpy.random.default_rng(seed)``), as ``--seed``; the report records it, so that the run can be
        repeated from the report alone (a Generator's state could not be recorded so).
    cloud_units, intrinsics, roi_m : see :func:`load_cloud` (used when ``cloud`` is a path).
    vertex_ids : see :func:`load_touched` (used when ``points`` is a path).
    options : SolveOptions
        Correspondence, bad-touch and uncertainty options; its ``vertex_ids`` are replaced by the file's.
    detection : PlaneDetectionOptions
    thresholds : VerdictThresholds
        What the report's verdict compares the residuals with.

    Returns
    -------
    FileCalibration
        The calibration, its report and what was read. A ``"fail"`` verdict is returned, not raised:
        the caller decides what to write (the CLI writes nothing then).

    Raises
    ------
    InputError, PlaneDetectionError, DegenerateGeometryError, CalibrationError
        Bad input, or data that cannot support a calibration; messages name the file.
    """
    target = load_target() if target is None else target
    touched = points if isinstance(points, TouchedPoints) else load_touched(points, target=target, vertex_ids=vertex_ids)
    solve = replace(options, vertex_ids=touched.vertex_ids)
    touched_m, declared = check_touched(touched.points_m, target, solve, what=f"points file {touched.source}")
    loaded = cloud if isinstance(cloud, LoadedCloud) else load_cloud(cloud, target=target, units=cloud_units, intrinsics=intrinsics, roi_m=roi_m)
    located = locate_in_cloud(loaded, target=target, rng=np.random.default_rng(seed), detection=detection, intrinsics=intrinsics, estimator=options.estimator)
    cal = calibrate_located(touched_m, located, target=target, options=replace(solve, vertex_ids=tuple(int(i) for i in declared)))
    report = report_dict(cal, thresholds) | {"points_file": touched.source, "cloud_file": loaded.source, "seed": seed, "ransac": detection.ransac,
                                             "target": target.source, **touched.info(), **loaded.info()}
    return FileCalibration(cal, report, loaded, touched)
