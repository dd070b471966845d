"""File formats: points files, matrix files, clouds. Units are converted here, at the edge.

Points file: one touched vertex per line, ``x y z`` (whitespace or commas), robot
``base`` frame, millimetres unless a header line ``# units: m`` says otherwise.
Matrix file: 4 lines of 4 numbers, ``base_from_camera`` with its translation in mm.
Every writer writes a temporary file beside the target and renames it, so a
failed run leaves no partial file and never truncates an existing one.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from ._errors import InputError

__all__ = [
    "read_points",
    "write_points",
    "read_matrix",
    "write_matrix",
    "read_cloud",
    "write_cloud",
    "write_json",
    "atomic_write",
]

_UNITS = {"mm": 1e-3, "m": 1.0}
_UNITS_RE = re.compile(r"^#\s*units\s*:\s*(\S+)\s*$", re.IGNORECASE)


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path`` (same folder, same suffix)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise InputError(f"output {path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise InputError(f"output {path}: is a folder, expected a file name")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
    try:
        write(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def _write_text(path: str | Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text))


def write_json(path: str | Path, obj: object) -> None:
    """Write JSON atomically."""
    _write_text(path, json.dumps(obj, indent=2) + "\n")


def _read_lines(path: Path, what: str) -> list[str]:
    if not path.exists():
        raise InputError(f"{what} {path}: file not found")
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a text file")
    try:
        return path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path}: cannot be read as text ({exc.__class__.__name__})") from None


def _parse_table(path: Path, lines: list[str], what: str, ncols: int, default_units: str) -> tuple[np.ndarray, str]:
    units = default_units
    rows: list[list[float]] = []
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            m = _UNITS_RE.match(line)
            if m:
                units = m.group(1).lower()
                if units not in _UNITS:
                    raise InputError(f"{what} {path}, line {lineno}: unknown unit {units!r}; expected 'mm' or 'm'")
            continue
        fields = [f for f in re.split(r"[,\s;]+", line) if f]
        if len(fields) != ncols:
            raise InputError(f"{what} {path}, line {lineno}: {len(fields)} values, expected {ncols} ({raw.strip()[:60]!r})")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(f"{what} {path}, line {lineno}: not a number in {raw.strip()[:60]!r}") from None
        if not all(np.isfinite(values)):
            raise InputError(f"{what} {path}, line {lineno}: NaN or infinite value")
        rows.append(values)
    if not rows:
        raise InputError(f"{what} {path}: no data rows (empty file?)")
    return np.array(rows, float), units


def read_points(path: str | Path) -> np.ndarray:
    """Read touched points. Returns (N, 3) float array, metres, robot base frame."""
    path = Path(path)
    table, units = _parse_table(path, _read_lines(path, "points file"), "points file", 3, "mm")
    return table * _UNITS[units]


def write_points(path: str | Path, points_m: np.ndarray, *, frame: str = "base", units: str = "mm", comment: str = "") -> None:
    """Write points (N,3, metres) as a points file in ``units``."""
    scale = 1.0 / _UNITS[units]
    decimals = 6 if units == "mm" else 9  # 1 nm either way
    head = f"# touched vertices in the robot {frame} frame, in touch order\n# units: {units}\n"
    if comment:
        head += "".join(f"# {c}\n" for c in comment.splitlines())
    body = "".join(f"{x:.{decimals}f} {y:.{decimals}f} {z:.{decimals}f}\n" for x, y, z in np.asarray(points_m) * scale)
    _write_text(path, head + body)


def write_matrix(path: str | Path, base_from_camera: np.ndarray, *, comment: str = "") -> None:
    """Write ``base_from_camera`` (4x4, metres) with its translation in mm, loadable by numpy.loadtxt."""
    m = np.array(base_from_camera, float)
    m[:3, 3] *= 1e3
    head = (
        "# base_from_camera: maps camera optical-frame coordinates (x right, y down, z forward) to robot base coordinates\n"
        "# 4x4 homogeneous matrix, rotation unitless, translation in mm\n"
    )
    if comment:
        head += "".join(f"# {c}\n" for c in comment.splitlines())
    body = "".join(" ".join(f"{v: .12g}" for v in row) + "\n" for row in m)
    _write_text(path, head + body)


def read_matrix(path: str | Path) -> np.ndarray:
    """Read a matrix file. Returns ``base_from_camera`` (4x4) with its translation in metres."""
    path = Path(path)
    table, units = _parse_table(path, _read_lines(path, "matrix file"), "matrix file", 4, "mm")
    if table.shape != (4, 4):
        raise InputError(f"matrix file {path}: {len(table)} rows, expected 4 rows of 4 numbers")
    if not np.allclose(table[3], [0, 0, 0, 1], atol=1e-9):
        raise InputError(f"matrix file {path}: last row is {table[3].tolist()}, expected 0 0 0 1")
    r = table[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise InputError(f"matrix file {path}: the upper-left 3x3 is not a rotation")
    table[:3, 3] *= _UNITS[units]
    return table


_CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".npy")


def _check_magic(path: Path, suffix: str) -> None:
    """Refuse files that are not what their suffix says before Open3D's C reader prints to stderr."""
    with open(path, "rb") as fh:
        head = fh.read(512)
    if suffix == ".ply" and not head.startswith(b"ply"):
        raise InputError(f"cloud {path}: not a PLY file (it does not start with 'ply')")
    if suffix == ".pcd" and not (b"VERSION" in head or head.startswith(b"#")):
        raise InputError(f"cloud {path}: not a PCD file (no PCD header)")
    if suffix in (".xyz", ".xyzn", ".xyzrgb", ".pts"):
        try:
            head.decode("ascii")
        except UnicodeDecodeError:
            raise InputError(f"cloud {path}: not a text point file (binary content)") from None


def read_cloud(path: str | Path, *, units: str = "m") -> np.ndarray:
    """Read a point cloud. Returns (N, 3) float64, metres; NaN, infinite and all-zero points dropped."""
    from ._o3d import o3d

    path = Path(path)
    if units not in _UNITS:
        raise InputError(f"cloud units {units!r}: expected 'm' or 'mm'")
    if not path.exists():
        raise InputError(f"cloud {path}: file not found")
    suffix = path.suffix.lower()
    if suffix not in _CLOUD_SUFFIXES:
        raise InputError(f"cloud {path}: unknown format {suffix!r}; expected one of {', '.join(_CLOUD_SUFFIXES)}")
    if path.stat().st_size == 0:
        raise InputError(f"cloud {path}: empty file")
    if suffix == ".npy":
        try:
            pts = np.load(path, allow_pickle=False)
            pts = np.asarray(pts, float)
        except (ValueError, OSError, TypeError) as exc:
            raise InputError(f"cloud {path}: not a numeric numpy array file, expected an (N, 3) array of numbers ({str(exc).splitlines()[0][:80]})") from None
        pts = pts.reshape(-1, pts.shape[-1]) if pts.ndim >= 2 else pts
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"cloud {path}: array of shape {pts.shape}, expected (N, 3)")
    else:
        _check_magic(path, suffix)
        cloud = o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
        pts = np.asarray(cloud.points, dtype=float)
        if len(pts) == 0:
            raise InputError(f"cloud {path}: no points could be read (not a valid {suffix[1:].upper()} cloud?)")
    keep = np.all(np.isfinite(pts), axis=1) & np.any(pts != 0, axis=1)
    pts = pts[keep] * _UNITS[units]
    if len(pts) == 0:
        raise InputError(f"cloud {path}: every point is NaN, infinite or zero")
    return np.ascontiguousarray(pts)


def write_cloud(path: str | Path, points_m: np.ndarray, *, colors: np.ndarray | None = None, units: str = "m") -> None:
    """Write (N,3) points (metres) as PLY/PCD in ``units``, binary, atomically."""
    from ._o3d import o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_m, float) / _UNITS[units]))
    if colors is not None:
        cloud.colors = o3d.utility.Vector3dVector(np.asarray(colors, float))

    def write(tmp: Path) -> None:
        if not o3d.io.write_point_cloud(str(tmp), cloud, write_ascii=False):
            raise InputError(f"cloud {path}: could not be written")

    atomic_write(path, write)
