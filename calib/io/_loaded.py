"""A cell's files read as the calibrator uses them: a cloud in metres with its unit decided, touched points with their vertex numbers.

- :func:`load_cloud`: a cloud file in metres, with its unit detected from the target's size as ``cubecal calibrate`` does
  (the one reading function for clouds; :func:`read_cloud_file` is its first step);
- :func:`load_touched`: a points file in metres, with its vertex numbers.

Frames: clouds are in the camera optical frame (x right, y down, z forward), touched points in the robot's
``base`` frame. Everything returned is in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..target import Target, check_vertex_ids, load_target
from ._clouds import detect_cloud_units, read_cloud_file
from ._points import PointsLayout, load_points_table
from ._text import LENGTH_UNITS

__all__ = ["LoadedCloud", "TouchedPoints", "MIN_CLOUD_POINTS", "MAX_SHARE_BEHIND_CAMERA", "load_cloud", "load_touched"]


#: Fewer points than this cannot hold the target's faces.
MIN_CLOUD_POINTS = 1000


@dataclass(frozen=True, eq=False)
class LoadedCloud:
    """A cloud file read in metres, with how its unit was decided.

    Attributes
    ----------
    points_m : (N, 3) float64 array, metres, camera optical frame (x right, y down, z forward)
        NaN, infinite and all-zero points dropped; cropped to ``roi_m`` if given.
    units : {"m", "mm"}
        The unit of the file's numbers.
    units_how : str
        Why: given by the caller, stated by the file, or detected (with the reason).
    units_note : str
        Non-empty when a unit given by the caller disagrees with what the cloud looks like.
    n_read, n_dropped : int
        Points in the file, and points dropped as NaN, infinite or zero.
    format : str
        The file's format (``"ply"``, ``"pcd"``, ``"depth-png"``, ...).
    source : str
        The path read.
    roi_m : (3, 2) float array or None
        The crop box ``[[x0, x1], [y0, y1], [z0, z1]]``, metres, camera optical frame.
    units_detected : {"m", "mm"} or None
        The unit the cloud looks like when it disagrees with the one given (``units_note`` says why); else None.
    """

    points_m: np.ndarray
    units: str
    units_how: str
    units_note: str
    n_read: int
    n_dropped: int
    format: str
    source: str
    roi_m: np.ndarray | None = None
    units_detected: str | None = None

    def info(self) -> dict:
        """The report's fields about the cloud (as ``cubecal calibrate --report`` writes them)."""
        info = {"cloud_units": self.units, "cloud_units_how": self.units_how, "cloud_units_note": self.units_note,
                "cloud_points_read": self.n_read, "cloud_points_dropped": self.n_dropped, "cloud_format": self.format}
        if self.roi_m is not None:
            info["roi_m"] = np.asarray(self.roi_m).tolist()
            info["roi_points"] = int(len(self.points_m))
        return info


@dataclass(frozen=True, eq=False)
class TouchedPoints:
    """A points file read in metres.

    Attributes
    ----------
    points_m : (K, 3) float64 array, metres, robot ``base`` frame, in the file's row order
    vertex_ids : tuple of int or None
        The vertex number (1-based) of each row, from ``vertex_ids=`` or the file's id column (the rows may
        then come in any order); None: the rows are the vertices in touch order.
    units : {"m", "mm"}
        The unit of the file's numbers.
    source : str
        The path read.
    layout : PointsLayout
        How the file was read: separator, decimal comma, id column, the orientation and other columns read
        past (``layout.notes``: one line each), and where the unit came from.
    ids_from : {"column", "given", "order"}
        Where ``vertex_ids`` came from: the file's id column, ``vertex_ids=`` (``--vertex-ids``), or neither.
    """

    points_m: np.ndarray
    vertex_ids: tuple[int, ...] | None
    units: str
    source: str
    layout: PointsLayout = PointsLayout()
    ids_from: str = "order"

    def ids_how(self) -> str:
        """Where each row's vertex number comes from, in words (as the ``points:`` line prints it)."""
        if self.ids_from == "given":
            return "vertex ids given (--vertex-ids)"
        if self.ids_from == "column":
            return f'vertex ids from column "{self.layout.id_column}"' if self.layout.id_column else "vertex ids from the first column"
        return "rows in touch order (vertex 1 first)"

    def info(self) -> dict:
        """The report's fields about the points file (as ``cubecal calibrate --report`` writes them)."""
        return {"points_units": self.units, "points_units_how": self.layout.units_how, "points_rows": int(len(self.points_m)),
                "points_separator": self.layout.separator, "points_decimal_comma": self.layout.decimal_comma, "points_encoding": self.layout.encoding,
                "points_ids": self.ids_how(),
                "points_orientation_columns": list(self.layout.orientation_columns), "points_ignored_columns": list(self.layout.ignored_columns),
                "points_notes": list(self.layout.notes)}


def _target(target: Target | None) -> Target:
    return load_target() if target is None else target


def load_cloud(path: str | Path, *, target: Target | None = None, units: str = "auto", intrinsics: str | Path | None = None,
               roi_m: np.ndarray | None = None) -> LoadedCloud:
    """Read a cloud file in metres, deciding its unit as ``cubecal calibrate`` does.

    Parameters
    ----------
    path : str or Path
        PLY, PCD, XYZ/XYZN/XYZRGB/PTS/CSV text, NPY, or a 16-bit depth PNG (with its intrinsics JSON).
    target : Target, optional
        The calibration target, whose size decides the unit (default: the three-cube target).
    units : {"auto", "m", "mm"}
        ``"auto"``: as the file states, else detected from the target's size and the camera's range
        (:func:`calib.detect_cloud_units`). A unit given here wins, and a disagreement is noted.
    intrinsics : str or Path, optional
        The intrinsics JSON of a depth PNG (default: the PNG's path with ``.json``).
    roi_m : (3, 2) float array, optional
        Crop box ``[[x0, x1], [y0, y1], [z0, z1]]``, metres, camera optical frame.

    Returns
    -------
    LoadedCloud
        ``points_m``: (N, 3) float64 array, metres, camera optical frame (x right, y down, z forward), cropped
        to ``roi_m`` if given; with the unit decided and how (``units``, ``units_how``, ``units_note``).

    Raises
    ------
    InputError
        Unreadable or unsupported file, too few points, an undecidable unit, an empty crop.
    """
    target = _target(target)
    if units not in ("auto", *LENGTH_UNITS):
        raise InputError(f"cloud units {units!r}: expected 'auto', 'm' or 'mm'")
    data = read_cloud_file(path, intrinsics=intrinsics)
    if len(data.points) < MIN_CLOUD_POINTS:
        raise InputError(f"cloud {path} has {len(data.points)} points; a capture of the target needs at least {MIN_CLOUD_POINTS}")
    note, disagrees = "", None
    if units != "auto":
        how = "given by --cloud-units"
        try:
            detected, reason = detect_cloud_units(data.points, target_size_m=target.size_m())
            if detected != units:
                note, disagrees = f"the cloud looks like {detected} ({reason}), but --cloud-units {units} was given", detected
        except InputError:
            pass
    elif data.units is not None:
        units, how = data.units, f"stated by the {data.format} file"
    else:
        try:
            units, reason = detect_cloud_units(data.points, target_size_m=target.size_m())
        except InputError as exc:
            raise InputError(f"cloud {path}: {exc}") from None
        how = f"detected: {reason}"
    cloud = data.points * LENGTH_UNITS[units]
    _check_in_front_of_the_camera(cloud, path)
    roi = None
    if roi_m is not None:
        roi = np.asarray(roi_m, float)
        if roi.shape != (3, 2) or not np.all(np.isfinite(roi)) or np.any(roi[:, 1] <= roi[:, 0]):
            raise InputError(f"roi {roi_m!r}: expected [[x0, x1], [y0, y1], [z0, z1]] in camera metres with x0 < x1, y0 < y1, z0 < z1")
        inside = np.all((cloud >= roi[:, 0]) & (cloud <= roi[:, 1]), axis=1)
        cloud = cloud[inside]
        if len(cloud) == 0:
            raise InputError(f"roi {roi.ravel().tolist()}: no point of cloud {path} lies inside it (camera optical frame, metres)")
    return LoadedCloud(np.ascontiguousarray(cloud), units, how, note, data.n_read, data.n_dropped, data.format, str(path), roi, disagrees)


# A depth camera measures only what lies in front of it: in the camera optical frame (z forward) every point has
# z > 0. A few stray points may not; a cloud with more than this share behind the camera is in another frame.
MAX_SHARE_BEHIND_CAMERA = 0.05


def _check_in_front_of_the_camera(cloud_m: np.ndarray, path: str | Path) -> None:
    """Refuse a cloud that is not in a camera optical frame: too many points at z <= 0 (behind the camera)."""
    behind = float(np.mean(cloud_m[:, 2] <= 0.0))
    if behind > MAX_SHARE_BEHIND_CAMERA:
        guess = ("is it already in the robot's base frame (cubecal transform's output), or in a z-backward camera frame (OpenGL's)? "
                 "give the camera's own cloud")
        raise InputError(f"cloud {path}: {behind:.0%} of its points have z <= 0, behind the camera; a cloud in the camera optical frame "
                         f"(x right, y down, z forward) has none\n{guess}")


def load_touched(path: str | Path, *, target: Target | None = None, vertex_ids: tuple[int, ...] | list[int] | None = None) -> TouchedPoints:
    """Read a points file of touched vertices in metres, with each row's vertex number.

    Parameters
    ----------
    path : str or Path
        ``x y z`` or ``id x y z`` per line, or a controller's or spreadsheet's export with a header line
        (FANUC ``No,Comment,X,Y,Z,W,P,R``; ABB ``Name;X;Y;Z;q1;q2;q3;q4`` with a decimal comma; KUKA
        ``Point;X;Y;Z;A;B;C``; UR ``id,x[m],y[m],z[m],rx,ry,rz``; ``Vertex<tab>X (mm)...``): see
        :func:`calib.io.load_points_table`. Robot ``base`` frame, mm unless the header or ``# units: m`` says m.
    target : Target, optional
        Checks the vertex numbers (default: the three-cube target).
    vertex_ids : sequence of int, optional
        The vertex number of each row (as ``--vertex-ids``); must agree with an id column if the file has one.

    Returns
    -------
    TouchedPoints
        ``points_m``: (K, 3) float64 array, metres, robot ``base`` frame, in the file's row order;
        ``vertex_ids``: the id column's or the given ones, None if neither; ``layout``: how the file was read.

    Raises
    ------
    InputError
        Unreadable file, bad rows (naming the line and column), vertex numbers out of range or
        disagreeing with the id column.
    """
    target = _target(target)
    table = load_points_table(path)
    given = None if vertex_ids is None else check_vertex_ids(np.array(vertex_ids, int), target, what="vertex ids")
    ids_from = "order" if given is None else "given"
    if table.ids is not None:
        column = f'column "{table.layout.id_column}"' if table.layout.id_column else "index column"
        file_ids = check_vertex_ids(table.ids, target, what=f"points file {path}, {column}")
        if given is not None and not np.array_equal(given, file_ids):
            raise InputError(f"--vertex-ids {','.join(map(str, given))} disagrees with the {column} of points file {path} ({','.join(map(str, file_ids))}); give one or the other")
        given, ids_from = file_ids, "column"
    if given is not None and len(given) != len(table.points_m):
        raise InputError(f"points file {path} has {len(table.points_m)} rows but {len(given)} vertex ids were given; expected one id per row")
    return TouchedPoints(table.points_m, None if given is None else tuple(int(i) for i in given), table.units, str(path), layout=table.layout, ids_from=ids_from)
