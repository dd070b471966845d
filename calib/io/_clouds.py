"""Clouds: reading a cloud file (:func:`read_cloud_file`, the file as stored), deciding its unit, writing one.

A cloud: PLY or PCD (ascii or binary), a text point file (``.xyz``, ``.xyzn``, ``.xyzrgb``, ``.pts``, ``.csv``),
an ``.npy`` array, or a 16-bit depth PNG with an intrinsics JSON (the parsers are in ``_cloud_formats``); points
in the camera optical frame (x right, y down, z forward). :func:`calib.load_cloud` (``_loaded``) is the reading
function the calibrator uses: this file's :func:`read_cloud_file` is its first step, then the unit is decided
(:func:`detect_cloud_units`) and the cloud checked. Units are converted here, at the edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._cloud_formats import _load_depth_png, _load_intrinsics, _load_npy, _load_ply_pcd, _load_text
from ._manifest import atomic_write
from ._text import LENGTH_UNITS

__all__ = [
    "read_cloud",
    "write_cloud",
    "MAX_CLOUD_POINTS",
    "CloudData",
    "read_cloud_file",
    "detect_cloud_units",
]


# ----------------------------------------------------------------- clouds

MAX_CLOUD_POINTS = 30_000_000  # a full Zivid frame is 2.3 M points; 30 M float64 points are 720 MB

_PLY_PCD_SUFFIXES = (".ply", ".pcd")
_TEXT_CLOUD_SUFFIXES = (".xyz", ".xyzn", ".xyzrgb", ".pts", ".csv")
_CLOUD_SUFFIXES = (*_PLY_PCD_SUFFIXES, *_TEXT_CLOUD_SUFFIXES, ".npy", ".png")


@dataclass(frozen=True, eq=False)
class CloudData:
    """A point cloud as read from a file, before any unit conversion.

    Attributes
    ----------
    points : (N, 3) float64 array, the file's units, camera optical frame (x right, y down, z forward)
        The points in file order, NaN, infinite and all-zero points dropped.
    units : str or None
        ``"m"`` or ``"mm"`` when the file states it (a PLY ``comment units: mm``, a PCD or
        text ``# units: mm``, a text column header ``x_mm``; always ``"m"`` for a depth
        PNG), None when the file does not say (see :func:`detect_cloud_units`).
    n_read : int
        Points in the file before dropping (pixels for a depth PNG).
    n_dropped : int
        Points dropped as NaN, infinite or all zero (depth count 0 for a depth PNG).
    organised_shape : (int, int) or None
        ``(height, width)`` of an organised cloud (PCD with HEIGHT > 1, (H, W, 3) npy,
        depth PNG), else None.
    has_colors, has_normals : bool
        Whether the file carries colours / normals (they are not loaded).
    format : str
        ``"ply"``, ``"pcd"``, ``"xyz"``, ``"xyzn"``, ``"xyzrgb"``, ``"pts"``, ``"csv"``,
        ``"npy"`` or ``"depth-png"``.
    source : str
        The path the cloud was read from.
    """

    points: np.ndarray
    units: str | None
    n_read: int
    n_dropped: int
    organised_shape: tuple[int, int] | None
    has_colors: bool
    has_normals: bool
    format: str
    source: str


# --- text rows (text clouds and the ascii bodies of PLY and PCD)


# --- PLY and PCD headers


# --- numpy arrays and depth images


def read_cloud_file(path: str | Path, *, intrinsics: str | Path | None = None, max_points: int = MAX_CLOUD_POINTS) -> CloudData:
    """Read a point cloud in the file's own units: the first step of :func:`calib.load_cloud`, which then decides the unit.

    Formats, by suffix:

    - ``.ply``, ``.pcd``: ascii or binary (PCD also binary_compressed), with or without
      colours and normals, organised PCD (HEIGHT > 1) too. The header is parsed first:
      its point count is checked against ``max_points``, binary data against the file
      size; ascii bodies are parsed here (line-numbered errors), binary ones by Open3D.
    - ``.xyz``, ``.xyzn``, ``.xyzrgb``, ``.pts``, ``.csv``: text, whitespace, comma or
      semicolon separated, ``#`` comments, at least 3 columns with x y z first; further
      columns (intensity, r g b, nx ny nz) must be numeric and every row must have the
      column count of the first. A ``.pts`` file may start with a point-count line; any
      file may start with a header of column names with x y z first (``x_mm`` or
      ``x[mm]`` also sets the units). Parsed in blocks of ~8 MiB; a file larger than
      ``max_points`` x 128 bytes is refused before reading, and reading stops as soon
      as the rows pass ``max_points``.
    - ``.npy``: an (N, 3) or organised (H, W, 3) numeric array; the shape is read
      (memory-mapped) and checked before the data.
    - ``.png``: a single-channel 16-bit depth image; its intrinsics JSON is
      ``intrinsics`` or the PNG's path with suffix ``.json``, holding fx, fy, cx, cy,
      width, height (``*_px`` aliases accepted) and depth_scale: counts per metre if
      >= 1 (Open3D's convention, 1000 = mm), metres per count if < 1 (what ``cubecal
      capture --depth-out`` writes), unless ``depth_scale_unit`` says "metres per
      count" or "counts per metre". Count 0 is no data. Pixel (row v, column u) with
      depth z back-projects to ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy`` (pixel
      centres at whole numbers, as OpenCV), in metres.

    Parameters
    ----------
    path : str or Path
        The cloud file.
    intrinsics : str or Path, optional
        The intrinsics JSON of a depth PNG (default: beside it, same name, ``.json``).
    max_points : int
        Refuse clouds with more points than this (default :data:`MAX_CLOUD_POINTS`).

    Returns
    -------
    CloudData
        ``points`` (N, 3) float64 in the file's units, camera optical frame (x right,
        y down, z forward), NaN, infinite and all-zero points dropped.

    Raises
    ------
    InputError
        Missing file, folder, empty file, unknown suffix, a header or content that is not
        the format, more than ``max_points`` points, no points, or every point NaN,
        infinite or zero. One line naming the file, the problem and what was expected.
    """
    path = Path(path)
    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 1:
        raise InputError(f"cloud {path}: max_points {max_points!r}, expected a whole number >= 1")
    if not path.exists():
        raise InputError(f"cloud {path}: file not found")
    if path.is_dir():
        raise InputError(f"cloud {path}: is a folder, expected a cloud file")
    suffix = path.suffix.lower()
    if suffix not in _CLOUD_SUFFIXES:
        raise InputError(f"cloud {path}: unknown format {suffix!r}; expected one of {', '.join(_CLOUD_SUFFIXES)}")
    if intrinsics is not None and suffix != ".png":
        raise InputError(f"cloud {path}: intrinsics {intrinsics} given, but only a depth image (.png) takes intrinsics")
    if path.stat().st_size == 0:
        raise InputError(f"cloud {path}: empty file")
    if suffix in _PLY_PCD_SUFFIXES:
        raw, fmt = _load_ply_pcd(path, suffix, max_points), suffix[1:]
    elif suffix in _TEXT_CLOUD_SUFFIXES:
        raw, fmt = _load_text(path, suffix, max_points), suffix[1:]
    elif suffix == ".npy":
        raw, fmt = _load_npy(path, max_points), "npy"
    else:
        raw, fmt = _load_depth_png(path, None if intrinsics is None else Path(intrinsics), max_points), "depth-png"
    n_read = len(raw.points)
    if n_read == 0:
        raise InputError(f"cloud {path}: no points could be read; expected at least one point")
    keep = np.all(np.isfinite(raw.points), axis=1) & np.any(raw.points != 0, axis=1)
    points = np.ascontiguousarray(raw.points[keep])
    if len(points) == 0:
        raise InputError(f"cloud {path}: every point is NaN, infinite or zero ({n_read} read); expected a cloud with valid points")
    return CloudData(
        points=points, units=raw.units, n_read=n_read, n_dropped=n_read - len(points), organised_shape=raw.organised_shape,
        has_colors=raw.has_colors, has_normals=raw.has_normals, format=fmt, source=str(path),
    )


def read_cloud(path: str | Path, *, units: str = "m") -> np.ndarray:
    """Read a point cloud (any format :func:`read_cloud_file` reads) in metres.

    Parameters
    ----------
    path : str or Path
        The cloud file.
    units : {"m", "mm"}
        The unit of the file's numbers. A file that states its units (see
        :class:`CloudData`) must agree, or this raises.

    Returns
    -------
    (N, 3) float64 array, metres, camera optical frame (x right, y down, z forward)
        NaN, infinite and all-zero points dropped.
    """
    if units not in LENGTH_UNITS:
        raise InputError(f"cloud units {units!r}: expected 'm' or 'mm'")
    data = read_cloud_file(path)
    if data.units is not None and data.units != units:
        raise InputError(f"cloud {path}: the file says its units are {data.units!r} but {units!r} was given; expected them to agree (pass --cloud-units {data.units})")
    return np.ascontiguousarray(data.points * LENGTH_UNITS[units])


# --- units from the scene's size

#: Where a depth camera looking at the target usually is (metres): outside it, a depth PNG's scale is suspect.
DEPTH_PNG_USUAL_RANGE_M = (0.2, 5.0)


def depth_scale_hint(depth_m: np.ndarray, png_path: str | Path, intrinsics: str | Path | None = None) -> str:
    """A hint naming the likely right ``depth_scale`` of a depth PNG whose depths look 10, 100 or 1000 times off.

    Parameters
    ----------
    depth_m : (N,) float array, metres
        The depths (z, camera optical frame) the PNG gave with its stated ``depth_scale``.
    png_path, intrinsics : path
        The PNG and its intrinsics JSON (default: the PNG's name with ``.json``).

    Returns
    -------
    str
        ``""`` when the median depth lies within ``DEPTH_PNG_USUAL_RANGE_M``; else a clause such as
        "its median depth is 9.8 m with depth_scale 0.001 (metres per count) in depth.json; if the camera was
        about 0.98 m away, depth_scale should be 0.0001 (metres per count, 10 times smaller)"; ``""`` also when no
        power of ten up to 1000 brings the median depth into that range, or the JSON cannot be read.
    """
    depth = np.asarray(depth_m, float)
    depth = depth[np.isfinite(depth) & (depth > 0)]
    if not len(depth):
        return ""
    median = float(np.median(depth))
    lo, hi = DEPTH_PNG_USUAL_RANGE_M
    if lo <= median <= hi:
        return ""
    candidates = [k for k in (-3, -2, -1, 1, 2, 3) if lo <= median * 10.0**k <= hi]
    if not candidates:
        return ""
    k = min(candidates, key=lambda c: abs(math.log10(median) + c))  # the one nearest 1 m
    json_path = Path(intrinsics) if intrinsics is not None else Path(png_path).with_suffix(".json")
    try:
        intr = _load_intrinsics(json_path, Path(png_path))
    except InputError:
        return ""
    per_count = intr["per_count"]
    stated = intr["metres_per_count"] if per_count else intr["counts_per_metre"]
    right = stated * 10.0**k if per_count else stated / 10.0**k
    unit = "metres per count" if per_count else "counts per metre"
    factor = 10**abs(k)
    direction = ("larger" if k > 0 else "smaller") if per_count else ("smaller" if k > 0 else "larger")
    return (f"its median depth is {median:.3g} m with depth_scale {stated:g} ({unit}) in {json_path.name}; if the camera was about "
            f"{median * 10.0**k:.2g} m away, depth_scale should be {right:g} ({unit}, {factor} times {direction})")


DETECT_MIN_RANGE_M = 0.05  # no depth camera measures closer than this
DETECT_MAX_RANGE_M = 20.0  # nor farther than this
DETECT_MIN_EXTENT_OF_TARGET = 0.5  # the scene spans at least half the target


def detect_cloud_units(points_raw: np.ndarray, *, target_size_m: float, source: str | Path | None = None) -> tuple[str, str]:
    """Decide whether a cloud's numbers are metres or millimetres.

    Rule: a unit is plausible if, read in that unit, (a) the cloud's extent -- the
    diagonal of the box spanned by the 1st to 99th percentile of each axis, robust to
    stray points -- is at least half of ``target_size_m`` (the target must fit in the
    scene), and (b) the median distance of the points from the origin (the camera) is
    between 0.05 m and 20 m (what a depth camera measures). Exactly one plausible unit
    is the answer; none or both is an error.

    Parameters
    ----------
    points_raw : (N, 3) float array, unknown units, camera optical frame
        The cloud as read (:attr:`CloudData.points`); non-finite rows are ignored.
    target_size_m : float
        The target's size, metres (e.g. the diagonal of its bounding box).
    source : str or Path, optional
        The file the cloud came from, named in the error message.

    Returns
    -------
    units : {"m", "mm"}
    reason : str
        A short sentence with the numbers used, e.g. "extent 0.81 m and median range
        0.93 m fit metres; as mm the scene would be 0.81 mm across, less than half the
        146 mm target".

    Raises
    ------
    InputError
        If neither or both units are plausible; the message says to pass --cloud-units m|mm.
    """
    name = f"cloud {source}: " if source is not None else ""  # no prefix: a caller adds its own
    points = np.asarray(points_raw, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{name}points of shape {points.shape}, expected (N, 3)")
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        raise InputError(f"{name}no finite points to tell the units from; pass --cloud-units m|mm")
    if not (isinstance(target_size_m, (int, float, np.floating)) and math.isfinite(target_size_m) and target_size_m > 0):
        raise InputError(f"target size {target_size_m!r}: expected a positive number of metres")
    lo, hi = np.percentile(points, [1.0, 99.0], axis=0)
    extent = float(np.linalg.norm(hi - lo))
    median_range = float(np.median(np.linalg.norm(points, axis=1)))
    target_mm = target_size_m * 1e3
    verdicts: dict[str, list[str]] = {}
    for unit, scale in (("m", 1.0), ("mm", 1e-3)):
        problems = []
        if extent * scale < DETECT_MIN_EXTENT_OF_TARGET * target_size_m:
            problems.append(f"the scene would be {extent:.3g} {unit} across, less than half the {target_mm:.0f} mm target")
        if median_range * scale < DETECT_MIN_RANGE_M:
            problems.append(f"the median range would be {median_range:.3g} {unit}, closer than the {DETECT_MIN_RANGE_M:g} m a depth camera sees")
        elif median_range * scale > DETECT_MAX_RANGE_M:
            problems.append(f"the median range would be {median_range:.3g} {unit}, beyond the {DETECT_MAX_RANGE_M:g} m a depth camera sees")
        verdicts[unit] = problems
    word = {"m": "metres", "mm": "millimetres"}
    plausible = [u for u, problems in verdicts.items() if not problems]
    if len(plausible) == 1:
        unit = plausible[0]
        other = "mm" if unit == "m" else "m"
        reason = f"extent {extent:.3g} {unit} and median range {median_range:.3g} {unit} fit {word[unit]}; as {other} {' and '.join(verdicts[other])}"
        return unit, reason
    if not plausible:
        why = "; ".join(f"as {u}, {' and '.join(p)}" for u, p in verdicts.items())
        raise InputError(f"{name}the numbers fit neither metres nor millimetres ({why}); pass --cloud-units m|mm")
    raise InputError(  # pragma: no cover - the range rule keeps m and mm apart
        f"{name}extent {extent:.3g} and median range {median_range:.3g} fit both metres and millimetres; pass --cloud-units m|mm"
    )


def write_cloud(path: str | Path, points_m: np.ndarray, *, colors: np.ndarray | None = None, units: str = "m") -> None:
    """Write (N,3) points (metres) as PLY/PCD in ``units``, binary, atomically.

    Parameters
    ----------
    path : str or Path
        The file to write; its suffix (``.ply``, ``.pcd``) picks Open3D's writer; its folder must exist.
    points_m : (N, 3) float array, metres, any frame (camera optical frame for a capture: x right, y down, z forward)
    colors : (N, 3) float array, optional
        RGB in ``[0, 1]``.
    units : {"m", "mm"}
        The unit of the numbers written (not stated in the file: PLY and PCD have no unit field).

    Raises
    ------
    InputError
        Open3D could not write the file, the folder does not exist or ``path`` is a folder.
    """
    from ..o3d_loader import o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_m, float) / LENGTH_UNITS[units]))
    if colors is not None:
        cloud.colors = o3d.utility.Vector3dVector(np.asarray(colors, float))

    def write(tmp: Path) -> None:
        if not o3d.io.write_point_cloud(str(tmp), cloud, write_ascii=False):
            raise InputError(f"cloud {path}: could not be written")

    atomic_write(path, write)
