"""The cloud file formats, read as they are stored: PLY and PCD (ascii or binary), text point files
(``.xyz``, ``.xyzn``, ``.xyzrgb``, ``.pts``, ``.csv``), ``.npy`` arrays, and 16-bit depth PNGs with their intrinsics JSON.

Each parser returns the file's numbers in the file's own unit, with the unit it states if it states one;
:func:`calib.io.read_cloud_file` dispatches on the suffix. Points in the camera optical frame (x right, y down,
z forward). Every parser raises :class:`InputError` with one line naming the file, the problem and what was
expected; no C reader is allowed to print to stderr.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import struct
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ._text import _is_number, _split_fields, numbered_lines

__all__ = []


_HEADER_MAX_BYTES = 1 << 16  # a PLY or PCD header longer than 64 KiB is not one


_TEXT_BLOCK_BYTES = 8 << 20  # text clouds are parsed in blocks of about 8 MiB of lines


# A text line of a point is at most this long in any writer we know (x y z r g b nx ny nz at
# 10 decimals is ~110 bytes), so a text file above MAX_POINTS * 128 bytes certainly holds
# more points than the limit and is refused before reading. Below that, rows are counted while
# reading and the read stops as soon as they pass the limit.
_TEXT_MAX_BYTES_PER_POINT = 128


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


_PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"


_PNG_COLOUR_TYPES = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale+alpha", 6: "RGBA"}


_UNIT_WORDS = {
    "m": "m", "metre": "m", "metres": "m", "meter": "m", "meters": "m",
    "mm": "mm", "millimetre": "mm", "millimetres": "mm", "millimeter": "mm", "millimeters": "mm",
}


_CLOUD_UNITS_RE = re.compile(r"^[ \t]*#[ \t]*units[ \t]*[:=][ \t]*(\S+)[ \t]*$", re.IGNORECASE | re.MULTILINE)


_CLOUD_COLUMN_RE = re.compile(r"^(?:point_|pos_|position_)?([xyz])(?:_(mm|m)|\[(mm|m)\]|\((mm|m)\))?$")


_WORD_RE = re.compile(r"^/*[A-Za-z_][\w\[\]().\-/]*$")


@dataclass(frozen=True)
class _Raw:
    """What a format reader returns: points before dropping, and what the file says about them."""

    points: np.ndarray  # (n, 3) float64, file units
    units: str | None = None
    organised_shape: tuple[int, int] | None = None
    has_colors: bool = False
    has_normals: bool = False


def _cloud_unit(path: Path, where: str, word: str) -> str:
    unit = _UNIT_WORDS.get(word.lower())
    if unit is None:
        raise InputError(f"cloud {path}, {where}: unknown unit {word!r}; expected 'mm' or 'm'")
    return unit


def _merge_units(path: Path, found: list[tuple[str, str]]) -> str | None:
    """One unit from ``[(unit, where), ...]``, or an error if they disagree."""
    units = {u for u, _ in found}
    if len(units) > 1:
        said = ", ".join(f"{u!r} ({w})" for u, w in found)
        raise InputError(f"cloud {path}: contradicting units {said}; expected one unit")
    return found[0][0] if found else None


def _too_many(path: Path, n: int, max_points: int) -> InputError:
    return InputError(f"cloud {path}: {n} points, more than the limit of {max_points} points; crop or downsample it first")


def _call_quietly(fn: Callable[[], object]) -> tuple[object, str]:
    """Call ``fn`` with file descriptor 2 sent to a temporary file; return its result and what C code printed there.

    Open3D's readers (RPly, libpng) print straight to fd 2, past ``sys.stderr``. The
    redirection is process-wide for the duration of the call.
    """
    try:
        saved = os.dup(2)
    except OSError:  # pragma: no cover - no stderr at all
        return fn(), ""
    with tempfile.TemporaryFile() as tmp:
        with contextlib.suppress(AttributeError, ValueError, OSError):
            sys.stderr.flush()
        os.dup2(tmp.fileno(), 2)
        try:
            result = fn()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        printed = tmp.read().decode("utf-8", "replace").strip()
    return result, printed


def _read_with_open3d(path: Path, n_expected: int, kind: str) -> np.ndarray:
    from ..o3d_loader import o3d

    def read():
        return o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)

    try:
        cloud, printed = _call_quietly(read)
    except RuntimeError as exc:
        raise InputError(f"cloud {path}: not a valid {kind} cloud ({str(exc).strip().splitlines()[0][:100]})") from None
    if printed:
        raise InputError(f"cloud {path}: not a valid {kind} cloud (the reader says: {printed.splitlines()[0][:100]})")
    points = np.asarray(cloud.points, dtype=np.float64)
    if len(points) != n_expected:
        raise InputError(f"cloud {path}: the header declares {n_expected} points but {len(points)} could be read; expected a complete {kind} file (truncated?)")
    return points


def _cloud_header_names(path: Path, lineno: int, fields: list[str]) -> tuple[list[str], str | None] | None:
    """``(names, unit)`` if ``fields`` is a header of column names with x y z first, None if it is not a header."""
    if len(fields) < 3 or not all(_WORD_RE.match(f) for f in fields):
        return None
    names = [f.lstrip("/").lower() for f in fields]
    matches = [_CLOUD_COLUMN_RE.match(n) for n in names]
    coords = [m.group(1) if m else None for m in matches]
    if coords[:3] != ["x", "y", "z"]:
        if {"x", "y", "z"} <= set(coords):
            raise InputError(f"cloud {path}, line {lineno}: columns named {' '.join(fields)!r}; expected x y z as the first three")
        return None
    units = [(_cloud_unit(path, f"line {lineno}", u), f"line {lineno}") for m in matches[:3] for u in m.groups()[1:] if u]
    return names, _merge_units(path, units)


def _raise_bad_row(path: Path, text: str, start: int, ncols: int | None, expected: str, rows_before: int, exc: Exception, *, ncols_why: str = "like the rows before it") -> None:
    """Find the first bad line of a block ``numpy.loadtxt`` refused, and raise an error naming it."""
    for i, raw in enumerate(text.splitlines()):
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        fields = _split_fields(s)
        lineno = start + i
        if not all(_is_number(f) for f in fields):
            nothing = "; no points could be read" if rows_before == 0 else ""
            raise InputError(f"cloud {path}, line {lineno}: not a number in {raw.strip()[:60]!r}{nothing}; expected {expected}")
        if ncols is None:
            if len(fields) < 3:
                raise InputError(f"cloud {path}, line {lineno}: {len(fields)} values, expected 3 (x y z) or more")
            ncols = len(fields)
        elif len(fields) != ncols:
            raise InputError(f"cloud {path}, line {lineno}: {len(fields)} values, expected {ncols} {ncols_why}")
        rows_before += 1
    raise InputError(f"cloud {path}, lines {start}-{start + text.count(chr(10))}: cannot be read as numbers ({str(exc).splitlines()[0][:80]}); expected {expected}")


def _parse_text_rows(
    path: Path,
    fh,
    *,
    first_lineno: int,
    max_points: int,
    n_rows: int | None = None,
    ncols: int | None = None,
    xyz_cols: tuple[int, int, int] = (0, 1, 2),
    expected: str = "x y z numbers per line",
    allow_header: bool = False,
    allow_count_line: bool = False,
    ncols_why: str = "like the rows before it",
) -> tuple[np.ndarray, list[tuple[str, str]], list[str] | None]:
    """Parse numeric rows from the binary file ``fh``, a block of lines at a time.

    Returns ``(xyz (n, 3) float64, [(unit, where), ...] from '# units:' comments and the
    header, header names or None)``. With ``n_rows``, reads exactly that many lines (an
    ascii PLY/PCD body) and stops; with ``ncols``, every row must have that many values,
    else the first row sets the count (at least 3).
    """
    chunks: list[np.ndarray] = []
    units: list[tuple[str, str]] = []
    names: list[str] | None = None
    total = 0
    last_lineno = first_lineno - 1
    looking = allow_header or allow_count_line  # for the first content line
    at_file_start = first_lineno == 1
    while n_rows is None or total < n_rows:
        lines = fh.readlines(_TEXT_BLOCK_BYTES)
        if not lines:
            break
        if n_rows is not None:
            lines = lines[: n_rows - total]
        start = last_lineno + 1
        last_lineno += len(lines)
        if at_file_start:
            lines[0] = lines[0].removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark
            at_file_start = False
        i = 0
        while looking and i < len(lines):  # a .pts count line, then a header of column names
            s = lines[i].split(b"#", 1)[0].strip()
            if s:
                fields = _split_fields(s.decode("utf-8", "replace"))
                if allow_count_line and len(fields) == 1 and fields[0].isdigit():
                    lines[i], allow_count_line = b"\n", False
                elif allow_header and (parsed := _cloud_header_names(path, start + i, fields)) is not None:
                    names = parsed[0]
                    if parsed[1] is not None:
                        units.append((parsed[1], f"header on line {start + i}"))
                    lines[i], looking = b"\n", False
                else:
                    looking = False
            i += 1
        block = b"".join(lines)
        try:
            text = block.decode("utf-8")
        except UnicodeDecodeError as exc:
            bad = start + block[: exc.start].count(b"\n")
            raise InputError(f"cloud {path}, line {bad}: binary content; expected a text file of {expected}") from None
        if "#" in text:
            for m in _CLOUD_UNITS_RE.finditer(text):
                where = f"line {start + text.count(chr(10), 0, m.start())}"
                units.append((_cloud_unit(path, where, m.group(1)), where))
        numbers = text.replace(",", " ").replace(";", " ") if ("," in text or ";" in text) else text
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "input contained no data" for a block of comments
                table = np.loadtxt(io.StringIO(numbers), dtype=np.float64, comments="#", ndmin=2)
        except ValueError as exc:
            _raise_bad_row(path, text, start, ncols, expected, total, exc, ncols_why=ncols_why)
            raise  # pragma: no cover - _raise_bad_row always raises
        if table.size == 0:
            continue
        if ncols is None and table.shape[1] >= 3:
            ncols = table.shape[1]
        if table.shape[1] != ncols:
            _raise_bad_row(path, text, start, ncols, expected, total, ValueError(f"{table.shape[1]} columns"), ncols_why=ncols_why)
        total += len(table)
        if total > max_points:
            raise InputError(f"cloud {path}: more than the limit of {max_points} points (line {last_lineno} is past it); crop or downsample it first")
        chunks.append(table[:, list(xyz_cols)])
    xyz = np.concatenate(chunks) if chunks else np.empty((0, 3))
    return xyz, units, names


def _load_text(path: Path, suffix: str, max_points: int) -> _Raw:
    size = path.stat().st_size
    if size > max_points * _TEXT_MAX_BYTES_PER_POINT:
        raise InputError(
            f"cloud {path}: {size / 1e6:.0f} MB of text holds more than the limit of {max_points} points "
            f"even at {_TEXT_MAX_BYTES_PER_POINT} bytes a line; crop or downsample it first"
        )
    with open(path, "rb") as fh:
        xyz, units, names = _parse_text_rows(path, fh, first_lineno=1, max_points=max_points, allow_header=True, allow_count_line=suffix == ".pts")
    if len(xyz) == 0:
        raise InputError(f"cloud {path}: no points could be read (only comments or blank lines); expected x y z numbers per line")
    named = set(names or ())
    has_colors = suffix == ".xyzrgb" or {"r", "g", "b"} <= named or {"red", "green", "blue"} <= named
    has_normals = suffix == ".xyzn" or {"nx", "ny", "nz"} <= named or {"normal_x", "normal_y", "normal_z"} <= named
    return _Raw(xyz, units=_merge_units(path, units), has_colors=has_colors, has_normals=has_normals)


_PLY_TYPE_BYTES = {
    "char": 1, "int8": 1, "uchar": 1, "uint8": 1, "short": 2, "int16": 2, "ushort": 2, "uint16": 2,
    "int": 4, "int32": 4, "uint": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8,
}


@dataclass(frozen=True)
class _Header:
    kind: str  # "PLY" or "PCD"
    encoding: str  # "ascii", "binary" or "binary_compressed"
    n_points: int
    data_offset: int  # bytes from the start of the file to the first data byte
    n_lines: int  # header lines
    skip: int | None  # ascii: lines, binary: bytes of data before the points (None: not known)
    ncols: int | None  # ascii values per point row (None: variable)
    stride: int | None  # binary bytes per point (None: variable)
    xyz_cols: tuple[int, int, int]
    units: str | None
    organised_shape: tuple[int, int] | None
    has_colors: bool
    has_normals: bool


def _header_lines(path: Path, kind: str, end: re.Pattern[bytes]) -> tuple[list[str], int]:
    with open(path, "rb") as fh:
        head = fh.read(_HEADER_MAX_BYTES)
    m = end.search(head)
    if m is None:
        raise InputError(f"cloud {path}: no end of the {kind} header in its first 64 KiB; not a {kind} file?")
    try:
        text = head[: m.end()].decode("ascii")
    except UnicodeDecodeError:
        raise InputError(f"cloud {path}: the {kind} header is not ASCII text; not a {kind} file?") from None
    return text.splitlines(), m.end()


def _ply_header(path: Path) -> _Header:
    with open(path, "rb") as fh:
        magic = fh.read(5)
    if not (magic.startswith(b"ply\n") or magic.startswith(b"ply\r\n")):
        raise InputError(f"cloud {path}: not a PLY file (it does not start with 'ply')")
    lines, offset = _header_lines(path, "PLY", re.compile(rb"(?m)^end_header[ \t]*\r?\n"))
    encoding: str | None = None
    units: list[tuple[str, str]] = []
    elements: list[tuple[str, int, list[tuple[str, str | None]]]] = []  # (name, count, [(property, type or None for a list)])
    for lineno, line in enumerate(lines[1:], start=2):
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key in ("comment", "obj_info"):
            m = re.match(r"^\s*(?:comment|obj_info)\s+units\s*[:=]?\s*(\S+)\s*$", line, re.IGNORECASE)
            if m:
                units.append((_cloud_unit(path, f"header line {lineno}", m.group(1)), f"header line {lineno}"))
        elif key == "format":
            if len(parts) < 2 or parts[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise InputError(f"cloud {path}, header line {lineno}: {line.strip()!r}; expected format ascii, binary_little_endian or binary_big_endian")
            encoding = "ascii" if parts[1] == "ascii" else "binary"
        elif key == "element":
            if len(parts) != 3 or not parts[2].isdigit():
                raise InputError(f"cloud {path}, header line {lineno}: {line.strip()!r}; expected 'element <name> <count>'")
            elements.append((parts[1], int(parts[2]), []))
        elif key == "property":
            ok = elements and (
                (len(parts) == 5 and parts[1] == "list" and parts[2] in _PLY_TYPE_BYTES and parts[3] in _PLY_TYPE_BYTES)
                or (len(parts) == 3 and parts[1] in _PLY_TYPE_BYTES)
            )
            if not ok:
                raise InputError(f"cloud {path}, header line {lineno}: {line.strip()!r}; expected 'property <type> <name>' after an element")
            elements[-1][2].append((parts[-1], None if parts[1] == "list" else parts[1]))
        elif key != "end_header":
            raise InputError(f"cloud {path}, header line {lineno}: {line.strip()!r} is not a PLY header line")
    if encoding is None:
        raise InputError(f"cloud {path}: no 'format' line in the PLY header; expected 'format ascii 1.0' or a binary format")
    index = next((i for i, e in enumerate(elements) if e[0] == "vertex"), None)
    if index is None:
        raise InputError(f"cloud {path}: the PLY header has no 'element vertex'; expected a point cloud")
    _, n_points, props = elements[index]
    names = [p for p, _ in props]
    if not {"x", "y", "z"} <= set(names) or any(t is None for p, t in props if p in ("x", "y", "z")):
        raise InputError(f"cloud {path}: the PLY vertex properties are {' '.join(names) or 'none'}; expected x, y and z")
    fixed = all(t is not None for _, t in props)
    before = elements[:index]
    if encoding == "ascii":
        skip = sum(count for _, count, _ in before)
    else:
        skip = sum(count * sum(_PLY_TYPE_BYTES[t] for _, t in p) for _, count, p in before) if all(t is not None for _, _, p in before for _, t in p) else None
    named = set(names)
    return _Header(
        kind="PLY", encoding=encoding, n_points=n_points, data_offset=offset, n_lines=len(lines), skip=skip,
        ncols=len(props) if fixed else None, stride=sum(_PLY_TYPE_BYTES[t] for _, t in props) if fixed else None,
        xyz_cols=(names.index("x"), names.index("y"), names.index("z")), units=_merge_units(path, units), organised_shape=None,
        has_colors=any(set(c) <= named for c in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))),
        has_normals=any(set(c) <= named for c in (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))),
    )


def _pcd_header(path: Path) -> _Header:
    with open(path, "rb") as fh:
        head = fh.read(_HEADER_MAX_BYTES)
    first = next((ln.strip() for ln in head.splitlines() if ln.strip() and not ln.strip().startswith(b"#")), b"")
    if not (first.startswith(b"VERSION") or first.startswith(b"FIELDS")):
        raise InputError(f"cloud {path}: not a PCD file (no PCD header)")
    lines, offset = _header_lines(path, "PCD", re.compile(rb"(?m)^DATA[^\n]*\n"))
    units: list[tuple[str, str]] = []
    entries: dict[str, list[str]] = {}
    for lineno, s in numbered_lines(lines):
        if s.startswith("#"):
            m = _CLOUD_UNITS_RE.match(s)
            if m:
                units.append((_cloud_unit(path, f"header line {lineno}", m.group(1)), f"header line {lineno}"))
            continue
        key, *values = s.split()
        if key not in ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA"):
            raise InputError(f"cloud {path}, header line {lineno}: {s[:60]!r} is not a PCD header line")
        entries[key] = values

    def ints(key: str, default: list[int] | None = None) -> list[int]:
        if key not in entries:
            if default is None:
                raise InputError(f"cloud {path}: no {key} line in the PCD header")
            return default
        if not all(v.isdigit() for v in entries[key]) or not entries[key]:
            raise InputError(f"cloud {path}: PCD {key} {' '.join(entries[key])!r}; expected whole numbers")
        return [int(v) for v in entries[key]]

    fields = entries.get("FIELDS", [])
    sizes = ints("SIZE")
    counts = ints("COUNT", [1] * len(fields))
    width, height = ints("WIDTH")[0], ints("HEIGHT")[0]
    n_points = ints("POINTS", [width * height])[0]
    encoding = (entries.get("DATA") or [""])[0]
    if encoding not in ("ascii", "binary", "binary_compressed"):
        raise InputError(f"cloud {path}: PCD DATA {encoding!r}; expected ascii, binary or binary_compressed")
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"cloud {path}: the PCD fields are {' '.join(fields) or 'none'}; expected x, y and z")
    if not len(sizes) == len(counts) == len(entries.get("TYPE", [])) == len(fields):
        raise InputError(f"cloud {path}: PCD FIELDS, SIZE, TYPE and COUNT have different lengths; expected one entry per field")
    if n_points != width * height:
        raise InputError(f"cloud {path}: PCD POINTS {n_points} but WIDTH {width} x HEIGHT {height} = {width * height}; expected them to agree")
    column = np.concatenate([[0], np.cumsum(counts)])
    named = set(fields)
    return _Header(
        kind="PCD", encoding=encoding, n_points=n_points, data_offset=offset, n_lines=len(lines), skip=0,
        ncols=int(column[-1]), stride=sum(s * c for s, c in zip(sizes, counts)),
        xyz_cols=tuple(int(column[fields.index(c)]) for c in "xyz"), units=_merge_units(path, units),
        organised_shape=(height, width) if height > 1 else None,
        has_colors=bool(named & {"rgb", "rgba"}) or {"r", "g", "b"} <= named,
        has_normals={"normal_x", "normal_y", "normal_z"} <= named,
    )


def _load_ply_pcd(path: Path, suffix: str, max_points: int) -> _Raw:
    header = _ply_header(path) if suffix == ".ply" else _pcd_header(path)
    kind, n = header.kind, header.n_points
    if n > max_points:
        raise _too_many(path, n, max_points)
    if n == 0:
        raise InputError(f"cloud {path}: the header declares 0 points; no points could be read (not a valid {kind} cloud?)")
    available = path.stat().st_size - header.data_offset
    if header.encoding == "ascii" and header.ncols is not None and header.skip is not None:
        with open(path, "rb") as fh:
            fh.seek(header.data_offset)
            for _ in range(header.skip):
                fh.readline()
            points, _, _ = _parse_text_rows(
                path, fh, first_lineno=header.n_lines + header.skip + 1, max_points=max_points, n_rows=n, ncols=header.ncols,
                xyz_cols=header.xyz_cols, expected=f"{header.ncols} numbers per point as the {kind} header declares", ncols_why=f"as the {kind} header declares",
            )
        if len(points) != n:
            raise InputError(f"cloud {path}: the header declares {n} points but the file holds {len(points)}; expected a complete {kind} file (truncated?)")
    else:
        if header.encoding == "binary" and header.stride is not None and header.skip is not None:
            needed = header.skip + n * header.stride
            if available < needed:
                raise InputError(f"cloud {path}: the header declares {n} points ({needed} bytes) but {available} bytes follow it; expected a complete {kind} file (truncated?)")
        if header.encoding == "binary_compressed":
            with open(path, "rb") as fh:
                fh.seek(header.data_offset)
                sizes = fh.read(8)
            compressed, uncompressed = struct.unpack("<II", sizes) if len(sizes) == 8 else (available, -1)
            if uncompressed != n * header.stride or compressed > available - 8:
                raise InputError(f"cloud {path}: compressed data does not hold the {n} points the header declares; expected a complete PCD file (truncated?)")
        points = _read_with_open3d(path, n, kind)
    return _Raw(points, units=header.units, organised_shape=header.organised_shape, has_colors=header.has_colors, has_normals=header.has_normals)


def _load_npy(path: Path, max_points: int) -> _Raw:
    expected = "expected an (N, 3) or (H, W, 3) array of numbers"
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic != b"\x93NUMPY":
        raise InputError(f"cloud {path}: not a numeric numpy array file (no .npy header), {expected}")
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, TypeError, EOFError) as exc:
        raise InputError(f"cloud {path}: not a numeric numpy array file, {expected} ({str(exc).splitlines()[0][:80]})") from None
    if array.dtype.kind not in "iuf":
        raise InputError(f"cloud {path}: array of dtype {array.dtype}, {expected}")
    if array.ndim == 2 and array.shape[1] == 3:
        organised = None
    elif array.ndim == 3 and array.shape[2] == 3:
        organised = (int(array.shape[0]), int(array.shape[1]))
    else:
        raise InputError(f"cloud {path}: array of shape {tuple(array.shape)}, expected (N, 3) or (H, W, 3)")
    n = int(np.prod(array.shape[:-1]))
    if n > max_points:
        raise _too_many(path, n, max_points)
    return _Raw(np.array(array, dtype=np.float64).reshape(-1, 3), organised_shape=organised)


def _intrinsics_number(json_path: Path, obj: dict, key: str) -> float:
    present = [k for k in (key, f"{key}_px") if k in obj]
    if not present:
        raise InputError(f"intrinsics {json_path}: no {key!r} (or {key + '_px'!r}); expected fx, fy, cx, cy, width, height and depth_scale")
    values = [obj[k] for k in present]
    for k, v in zip(present, values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"intrinsics {json_path}: {k!r} is {v!r}, expected a finite number")
    if len(values) == 2 and values[0] != values[1]:
        raise InputError(f"intrinsics {json_path}: {key!r} is {values[0]} but {key + '_px'!r} is {values[1]}; expected one value")
    return float(values[0])


def _load_intrinsics(json_path: Path, png_path: Path) -> dict[str, float]:
    """fx, fy, cx, cy (px), width, height (px) and metres_per_count from an intrinsics JSON."""
    if not json_path.exists():
        raise InputError(
            f"cloud {png_path}: its intrinsics file {json_path} is not found; "
            "expected a JSON with fx, fy, cx, cy, width, height and depth_scale (beside the PNG, same name, or given explicitly)"
        )
    if json_path.is_dir():
        raise InputError(f"intrinsics {json_path}: is a folder, expected a JSON file")
    try:
        obj = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"intrinsics {json_path}: cannot be read as JSON ({exc.__class__.__name__}); expected an object with fx, fy, cx, cy, width, height and depth_scale") from None
    if not isinstance(obj, dict):
        raise InputError(f"intrinsics {json_path}: a JSON {type(obj).__name__}, expected an object with fx, fy, cx, cy, width, height and depth_scale")
    out = {key: _intrinsics_number(json_path, obj, key) for key in ("fx", "fy", "cx", "cy", "width", "height")}
    for key in ("fx", "fy"):
        if out[key] <= 0:
            raise InputError(f"intrinsics {json_path}: {key} is {out[key]:g}, expected a positive focal length in pixels")
    for key in ("width", "height"):
        if out[key] <= 0 or out[key] != int(out[key]):
            raise InputError(f"intrinsics {json_path}: {key} is {out[key]:g}, expected a positive whole number of pixels")
    scale = obj.get("depth_scale")
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise InputError(f"intrinsics {json_path}: depth_scale is {scale!r}, expected a positive number (>= 1: counts per metre, < 1: metres per count)")
    unit = obj.get("depth_scale_unit")
    if unit is None:
        per_count = scale < 1.0  # Open3D's counts per metre is >= 1 (1000 = mm); below 1 it can only be metres per count
    else:
        words = " ".join(str(unit).lower().replace("meter", "metre").replace("/", " per ").split())
        if words in ("metres per count", "metre per count", "m per count"):
            per_count = True
        elif words in ("counts per metre", "count per metre", "counts per m"):
            per_count = False
        else:
            raise InputError(f"intrinsics {json_path}: depth_scale_unit {unit!r}; expected 'metres per count' or 'counts per metre'")
    out["metres_per_count"] = float(scale) if per_count else 1.0 / float(scale)
    out["counts_per_metre"] = 1.0 / float(scale) if per_count else float(scale)
    out["per_count"] = per_count
    return out


def _load_depth_png(path: Path, intrinsics: Path | None, max_points: int) -> _Raw:
    from ..o3d_loader import o3d

    with open(path, "rb") as fh:
        head = fh.read(33)
        fh.seek(max(path.stat().st_size - len(_PNG_IEND), 0))
        tail = fh.read()
    if not head.startswith(_PNG_SIGNATURE):
        raise InputError(f"cloud {path}: not a PNG file (no PNG signature); expected a 16-bit depth PNG")
    if len(head) < 29 or head[12:16] != b"IHDR":
        raise InputError(f"cloud {path}: not a valid PNG (no IHDR chunk); expected a 16-bit depth PNG")
    width, height, bit_depth, colour_type = struct.unpack(">IIBB", head[16:26])
    if tail != _PNG_IEND:
        raise InputError(f"cloud {path}: truncated PNG (it does not end with an IEND chunk); expected a complete 16-bit depth PNG")
    if (bit_depth, colour_type) != (16, 0):
        kind = f"{bit_depth}-bit {_PNG_COLOUR_TYPES.get(colour_type, f'colour type {colour_type}')}"
        raise InputError(f"cloud {path}: {kind} PNG, expected a single-channel 16-bit depth PNG")
    json_path = Path(intrinsics) if intrinsics is not None else path.with_suffix(".json")
    k = _load_intrinsics(json_path, path)
    if (width, height) != (int(k["width"]), int(k["height"])):
        raise InputError(f"cloud {path}: {width}x{height} pixels but {json_path} says {int(k['width'])}x{int(k['height'])}; expected the image size the intrinsics describe")
    if width * height > max_points:
        raise _too_many(path, width * height, max_points)
    try:
        image, printed = _call_quietly(lambda: o3d.io.read_image(str(path)))
    except RuntimeError as exc:
        raise InputError(f"cloud {path}: the PNG cannot be decoded ({str(exc).strip().splitlines()[0][:100]})") from None
    counts = np.asarray(image)
    if printed or counts.dtype != np.uint16 or counts.shape != (height, width):
        reason = printed.splitlines()[0][:100] if printed else f"decoded as {counts.dtype} {counts.shape}"
        raise InputError(f"cloud {path}: the PNG cannot be decoded ({reason}); expected a {width}x{height} 16-bit depth image")
    depth_m = counts / k["counts_per_metre"] if not k["per_count"] else counts * k["metres_per_count"]
    u = np.arange(width, dtype=np.float64)[None, :]  # column index: pixel centres at whole numbers (OpenCV)
    v = np.arange(height, dtype=np.float64)[:, None]  # row index
    points_camera = np.stack([(u - k["cx"]) * depth_m / k["fx"], (v - k["cy"]) * depth_m / k["fy"], depth_m], axis=-1)
    return _Raw(points_camera.reshape(-1, 3), units="m", organised_shape=(height, width))
