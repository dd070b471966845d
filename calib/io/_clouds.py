"""File formats: points files, matrix files, clouds. Units are converted here, at the edge.

Points file: one touched vertex per line, ``x y z`` or ``index x y z`` (whitespace,
commas, semicolons or tabs), robot ``base`` frame, millimetres unless a comment line
``# units: m`` (or a column header such as ``X (m)``) says otherwise; or a robot
controller's or spreadsheet's export, with a header naming its columns (an id column,
orientation columns read past, a decimal comma with ``;`` or tabs): see
:func:`load_points_table`.
Matrix files (4 lines of 4 numbers, translation in mm, under a header naming their kind) are
:mod:`calib._matrices`'s.
Cloud: PLY or PCD (ascii or binary), a text point file (``.xyz``, ``.xyzn``,
``.xyzrgb``, ``.pts``, ``.csv``), an ``.npy`` array, or a 16-bit depth PNG with an
intrinsics JSON; points in the camera optical frame (x right, y down, z forward).
Every writer writes a temporary file beside the target and renames it, so a
failed run leaves no partial file and never truncates an existing one.
Every reader raises :class:`InputError` with one line naming the file, the
problem and what was expected; no C reader is allowed to print to stderr.
"""

from __future__ import annotations

import contextlib
import csv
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

__all__ = [
    "read_points",
    "write_points",
    "read_cloud",
    "write_cloud",
    "write_json",
    "atomic_write",
    "write_text",
    "MAX_CLOUD_POINTS",
    "CloudData",
    "load_cloud",
    "detect_cloud_units",
    "PointsTable",
    "PointsLayout",
    "load_points_table",
]

_UNITS = {"mm": 1e-3, "m": 1.0}
_UNITS_RE = re.compile(r"^#\s*units\s*:\s*(\S+)\s*$", re.IGNORECASE)


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path`` (same folder, same suffix).

    A reader never sees a half-written file, and a failed ``write`` leaves ``path`` as it was. Inside an output folder
    (:func:`calib.output_folder`), or for an output checked by :func:`calib.check_output_file`, the file is recorded in
    its folder's ``cubecal-manifest.json`` (before the rename, so that a crash leaves it cubecal's).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    write : callable(Path)
        Writes the whole file at the temporary path it is given.

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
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
        from ._manifest import _after_replace, _before_replace  # record it in its folder's manifest, if cubecal is writing that folder

        token = _before_replace(path, tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    _after_replace(token)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file in the same folder, renamed onto it).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    text : str
        The whole content.

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
    atomic_write(path, lambda p: p.write_text(text))


def write_json(path: str | Path, obj: object) -> None:
    """Write JSON atomically.

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    obj : object
        JSON-serialisable; written with an indent of 2 and a final newline. Units are the caller's
        (name them in the keys, as ``_mm`` or ``_m``).

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
    write_text(path, json.dumps(obj, indent=2) + "\n")


def _read_lines(path: Path, what: str) -> list[str]:
    if not path.exists():
        raise InputError(f"{what} {path}: file not found")
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a text file")
    try:
        return path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path}: cannot be read as text ({exc.__class__.__name__})") from None


def _units_comment(line: str, path: Path, what: str, lineno: int) -> str | None:
    """The unit a ``# units: mm`` comment line sets, or None for another comment; an unknown unit is an error."""
    m = _UNITS_RE.match(line)
    if not m:
        return None
    unit = m.group(1).lower()
    if unit not in _UNITS:
        raise InputError(f"{what} {path}, line {lineno}: unknown unit {unit!r}; expected 'mm' or 'm'")
    return unit


def _parse_table(path: Path, lines: list[str], what: str, ncols: int, default_units: str) -> tuple[np.ndarray, str]:
    units = default_units
    rows: list[list[float]] = []
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            units = _units_comment(line, path, what, lineno) or units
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


# ----------------------------------------------------------------- points tables

POINTS_FILE_MAX_BYTES = 1 << 20  # 1 MiB: a points file holds at most a few hundred rows
DUPLICATE_POINT_TOL_M = 1e-6  # two touched rows closer than this are the same vertex touched twice

_NUMBER_RE = re.compile(r"^[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)$", re.IGNORECASE)
_SPLIT_RE = re.compile(r"[,\s;]+")

# A points file's header: each column's name, lower-cased, with its unit split off ("X (mm)", "x[m]", "x_mm", "X/mm").
_COLUMN_UNIT_RE = re.compile(r"^(.*?)\s*(?:[(\[]\s*([^)\]]*?)\s*[)\]]|[_/]\s*(mm|m|cm|dm|um|µm|nm|km|in|inch|inches|ft|deg|degrees?|rad|°))$")
_COORD_COLUMN_RE = re.compile(r"^(?:(?:pos|position|tcp|point)[ _]?)?([xyz])$")
_ID_COLUMNS = frozenset({"id", "index", "idx", "vertex", "vertex_id", "vertex id", "vertex no", "vertex_no", "vertex nr", "vertex number", "v",
                         "point", "point_id", "point id", "point no", "point_no", "point nr", "pt", "no", "no.", "nr", "nr.", "n", "num", "number",
                         "name", "label", "punkt"})
_USER_FRAME_COLUMNS = frozenset({"uf", "uframe", "user frame", "user_frame", "userframe"})
# FANUC W P R, KUKA A B C, UR Rx Ry Rz (a rotation vector), ABB q1-q4 (a quaternion), roll pitch yaw.
_ORIENTATION_COLUMN_RE = re.compile(r"^(?:[wprabc]|r[xyz]|rot[ _]?[xyz]|q[0-4]|q[wxyz]|roll|pitch|yaw)$")
# Comments, arm configuration (FANUC Conf, ABB cf1 cf4 cf6 cfx, KUKA S T), external axes (KUKA E1-E6, ABB eax_a-f), tool, time.
_OTHER_COLUMN_RE = re.compile(r"^(?:comments?|notes?|description|desc|remarks?|conf|config|configuration|cfg|cf[146x]|s|t|status|turn|e[1-6]|"
                              r"eax[ _]?[a-f]|ut|utool|tool|time|timestamp|date|group|grp)$")
# A vertex id: a number, or one number after a vertex word: 3, V3, P3, P[3], PR[3], Vertex_3, vertex 3, XP3 (a KUKA point).
_VERTEX_NAME_RE = re.compile(r"^(?:p|pt|pnt|point|punkt|v|vtx|vert|vertex|xp|pr|id|no|nr)?\s*[_\-.#:]?\s*\[?\s*(\d+)\s*\]?$", re.IGNORECASE)
_ID_EXAMPLES = "3, V3, P[3], Vertex_3"
_SEPARATOR_NAMES = {";": "semicolon", "\t": "tab", ",": "comma", " ": "whitespace"}
_UNIT_IN_BRACKETS_RE = re.compile(r"^[(\[][^()\[\]]*[)\]]$")


def _is_number(field: str) -> bool:
    return _NUMBER_RE.match(field) is not None


def _split_fields(line: str) -> list[str]:
    return [f for f in _SPLIT_RE.split(line.strip()) if f]


@dataclass(frozen=True)
class PointsLayout:
    """How a points file was read: its separator, decimal mark, columns, and where its unit came from.

    Attributes
    ----------
    separator : {"whitespace", "comma", "semicolon", "tab"}
        What separates the columns (a file's lines written with spaces in a file of another separator are read too).
    decimal_comma : bool
        True when the numbers are written with a decimal comma (``499,98``); only with ``;`` or tab separators.
    columns : tuple of str
        The header's column names as written (``"X (mm)"``); empty when the file has no header line.
    id_column : str or None
        The header name of the column that gives each row's vertex number; None without a header (a headerless
        file's ids, if any, are its first column) or without ids.
    orientation_columns : tuple of str
        Header names of the orientation columns read past (FANUC W P R, KUKA A B C, UR Rx Ry Rz, ABB q1-q4):
        a touch gives a position only.
    ignored_columns : tuple of str
        Header names of the other columns read past: comments, arm configuration, external axes, user frame 0.
    units_how : str
        Where the unit came from: the header, a ``# units:`` line, or the default (mm).
    encoding : str
        ``"UTF-8"`` (ASCII included), ``"UTF-8 with a byte-order mark"``, ``"UTF-16"`` (with a byte-order mark, as
        Excel's "Unicode Text") or ``"Windows-1252"`` (a file that is not UTF-8, as Excel's "Text").
    """

    separator: str = "whitespace"
    decimal_comma: bool = False
    columns: tuple[str, ...] = ()
    id_column: str | None = None
    orientation_columns: tuple[str, ...] = ()
    ignored_columns: tuple[str, ...] = ()
    units_how: str = "not stated; mm assumed"
    encoding: str = "UTF-8"

    @property
    def notes(self) -> tuple[str, ...]:
        """One line per group of columns read past (what ``cubecal calibrate`` prints after ``points:``)."""
        notes = []
        if self.orientation_columns:
            notes.append(f"orientation columns {', '.join(self.orientation_columns)} ignored: a touch gives a position only")
        if self.ignored_columns:
            names = ", ".join(f'"{c}"' for c in self.ignored_columns)
            notes.append(f"column{'s' if len(self.ignored_columns) > 1 else ''} {names} ignored: not a position")
        return tuple(notes)


@dataclass(frozen=True, eq=False)
class PointsTable:
    """A points file as read.

    Attributes
    ----------
    points_m : (N, 3) float64 array, metres, robot base frame
        The touched vertices in file order.
    ids : (N,) int64 array or None
        Each row's vertex number from the id column (integers >= 1, unique), or None when the file has none.
    units : str
        The unit the file's numbers are in: ``"mm"`` (the default) or ``"m"``.
    source : str
        The path the table was read from.
    layout : PointsLayout
        Its separator, decimal mark, id column, the columns read past, and where the unit came from.
    """

    points_m: np.ndarray
    ids: np.ndarray | None
    units: str
    source: str
    layout: PointsLayout = PointsLayout()


def _check_input_file(path: Path, what: str) -> None:
    if not path.exists():
        raise InputError(f"{what} {path}: file not found")
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a file")


def _read_points_lines(path: Path, what: str) -> tuple[list[str], str]:
    """The lines of a points file and its encoding: UTF-8 (a byte-order mark dropped), UTF-16 with a byte-order mark
    (Excel's "Unicode Text"), or Windows-1252 (Excel's "Text", with a degree or micro sign) when it is not UTF-8."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} {path}: cannot be read as text ({exc.__class__.__name__})") from None
    for bom, codec, name in ((b"\xef\xbb\xbf", "utf-8", "UTF-8 with a byte-order mark"), (b"\xff\xfe", "utf-16-le", "UTF-16"), (b"\xfe\xff", "utf-16-be", "UTF-16")):
        if data.startswith(bom):
            try:
                return data[len(bom):].decode(codec).splitlines(), name
            except UnicodeDecodeError as exc:
                raise InputError(f"{what} {path}: cannot be read as {name} text ({exc.__class__.__name__})") from None
    try:
        return data.decode("utf-8").splitlines(), "UTF-8"
    except UnicodeDecodeError as exc:
        if b"\0" not in data:
            with contextlib.suppress(UnicodeDecodeError):
                return data.decode("cp1252").splitlines(), "Windows-1252"
        raise InputError(f"{what} {path}: cannot be read as text ({exc.__class__.__name__})") from None


def _column_role(name: str) -> tuple[str | None, str | None]:
    """``(role, unit)`` of a header name: role x, y, z, id, uframe, orientation or other (None: unknown); unit as written, or None."""
    text = name.strip().lower()
    m = _COLUMN_UNIT_RE.match(text)
    base, unit = text, None
    if m and m.group(1).strip():
        base, unit = m.group(1).strip(), (m.group(2) if m.group(2) is not None else m.group(3))
    if c := _COORD_COLUMN_RE.match(base):
        return c.group(1), unit
    if base in _ID_COLUMNS:
        return "id", None
    if base in _USER_FRAME_COLUMNS:
        return "uframe", None
    if _ORIENTATION_COLUMN_RE.match(base):
        return "orientation", None
    if _OTHER_COLUMN_RE.match(base):
        return "other", None
    return None, None


def _split_points_line(text: str, sep: str, where: str) -> list[str]:
    """The fields of one line; ``sep`` is ``" "`` (any whitespace) or one character, with double quotes honoured."""
    if sep != "\t":
        text = text.strip()
    if sep == " ":
        fields: list[str] = []
        for f in text.split():
            if fields and _UNIT_IN_BRACKETS_RE.match(f):  # "X (mm)" in a whitespace-separated header: the unit joins its name
                fields[-1] += " " + f
            else:
                fields.append(f)
        return [f.strip('"') for f in fields]
    try:
        fields = next(csv.reader([text], delimiter=sep, skipinitialspace=True))
    except csv.Error as exc:
        raise InputError(f"{where}: cannot be split into columns ({exc})") from None
    out = []
    for f in fields:
        f = f.strip()
        parts = f.split()
        out.extend(parts if len(parts) > 1 and all(_is_number(p) for p in parts) else [f])  # a line written with spaces
    return out


@dataclass(frozen=True)
class _Columns:
    """Where a points file's values are: column indices, names, and the unit the header states."""

    xyz: tuple[int, int, int]
    id: int | None
    uframe: int | None
    names: tuple[str, ...]
    unit: tuple[str, str] | None  # (unit, the column that states it)
    orientation: tuple[str, ...] = ()
    other: tuple[str, ...] = ()


def _points_header(path: Path, lineno: int, fields: list[str]) -> _Columns:
    """The columns a header line names; refuses unknown names, units and layouts."""
    where = f"points file {path}, line {lineno}"
    while fields and not fields[-1]:  # a trailing separator
        fields = fields[:-1]
    layout = " ".join(fields)
    roles: dict[str, list[int]] = {}
    units: dict[str, str] = {}
    for k, name in enumerate(fields):
        if not name:
            raise InputError(f"{where}, column {k + 1}: no name; expected every column of the header named")
        role, unit = _column_role(name)
        if role is None:
            raise InputError(f'{where}, column "{name}": unknown column; expected x y z (unit in brackets), an id (no, name, vertex), '
                             "orientation (w p r, a b c, rx ry rz, q1-q4) or a comment")
        roles.setdefault(role, []).append(k)
        if role in ("x", "y", "z") and unit is not None:
            if unit.lower() not in _UNITS:
                raise InputError(f"{where}, column \"{name}\": unknown unit {unit!r}; expected 'mm' or 'm'")
            units.setdefault(unit.lower(), name)
    xyz = [roles.get(c, []) for c in "xyz"]
    if any(len(k) != 1 for k in xyz) or not xyz[0][0] < xyz[1][0] < xyz[2][0]:
        raise InputError(f"{where}: column header {layout!r}; expected 'x y z' or 'index x y z' (one of each, in that order; "
                         "other columns may be an id, orientation or comments)")
    if len(units) > 1:
        raise InputError(f"{where}: column header {layout!r} mixes units {sorted(units)}; expected one unit")
    early = [fields[k] for k in roles.get("orientation", []) if k < xyz[0][0]]
    if early:  # every controller writes its angles after x y z; a "P" or "A" before them may be a point's name, which must not be skipped
        raise InputError(f'{where}, column "{early[0]}": an orientation name before x y z; expected orientation after them, and an id column '
                         "named id, no, name or vertex")
    for role, what in (("id", "the vertex id"), ("uframe", "the user frame")):
        if len(roles.get(role, [])) > 1:
            a, b = (fields[k] for k in roles[role][:2])
            raise InputError(f'{where}: columns "{a}" and "{b}" both look like {what}; expected one such column (rename or delete the other)')
    return _Columns(xyz=(xyz[0][0], xyz[1][0], xyz[2][0]), id=roles.get("id", [None])[0], uframe=roles.get("uframe", [None])[0], names=tuple(fields),
                    unit=next(iter(units.items()), None), orientation=tuple(fields[k] for k in roles.get("orientation", [])),
                    other=tuple(fields[k] for k in roles.get("other", [])))


def _vertex_number(field: str, decimal_comma: bool) -> int | str:
    """The vertex number an id field names, or why it names none (a phrase after the quoted field)."""
    number = field.replace(",", ".") if decimal_comma else field
    if _is_number(number):
        v = float(number)
        return int(v) if math.isfinite(v) and v == int(v) and v >= 1 else "is not a whole number >= 1"
    m = _VERTEX_NAME_RE.match(field.strip())
    if m:
        return int(m.group(1)) if int(m.group(1)) >= 1 else "is not a whole number >= 1"
    k = len(re.findall(r"\d+", field))
    if k > 1:
        return f"holds {k} numbers; expected one vertex number ({_ID_EXAMPLES})"
    if k == 0:
        return f"names no vertex number; expected a number, alone or after P, V, Point or Vertex ({_ID_EXAMPLES})"
    return f"is not a vertex name; expected a number, alone or after P, V, Point or Vertex ({_ID_EXAMPLES})"


def _first_duplicate_pair(points: np.ndarray, tol: float) -> tuple[int, int, float] | None:
    """The lowest pair ``(i, j, distance)`` with ``i < j`` of rows closer than ``tol``, or None.

    Sort-and-sweep along the axis of largest spread, so it stays fast for big tables.
    """
    if len(points) < 2:
        return None
    axis = int(np.argmax(np.ptp(points, axis=0)))
    order = np.argsort(points[:, axis], kind="stable")
    keys = points[order, axis]
    reach = np.searchsorted(keys, keys + tol, side="right")  # rows order[k+1 : reach[k]] are within tol on this axis
    best: tuple[int, int, float] | None = None
    k = 1
    while True:
        starts = np.nonzero(reach - np.arange(len(keys)) > k)[0]
        if len(starts) == 0:
            break
        a, b = order[starts], order[starts + k]
        dist = np.linalg.norm(points[a] - points[b], axis=1)
        for s in np.nonzero(dist < tol)[0]:
            pair = (int(min(a[s], b[s])), int(max(a[s], b[s])), float(dist[s]))
            if best is None or pair[:2] < best[:2]:
                best = pair
        k += 1
    return best


def load_points_table(path: str | Path) -> PointsTable:
    """Read a points file of touched vertices, as robot controllers and spreadsheets export them.

    Format: one vertex per line; ``#`` starts a comment; a comment ``# units: mm`` or
    ``# units: m`` sets the unit (default mm).

    - Without a header: ``x y z`` or ``id x y z`` per line.
    - With a header (the first non-comment line, names in any case): one column each named
      x, y and z, in that order, whose unit may follow in brackets or after ``_``
      (``X (mm)``, ``x[m]``, ``x_mm``) and sets the file's unit (mm or m; another unit,
      two units, or a ``# units:`` line that says otherwise is refused); at most one id
      column (id, index, no, nr, name, label, vertex, point, ...); other columns are read
      past and named in :attr:`PointsLayout.notes`: orientation (FANUC W P R, KUKA A B C,
      UR Rx Ry Rz, ABB q1-q4), comments, arm configuration and external axes (Conf, cf1,
      S, T, E1, eax_a, ...). A user-frame column (UF) must hold 0. Any other name is refused.
    - Separators: whitespace, ``,``, ``;`` or tab (the first of ``;``, tab, ``,`` that the
      first line holds), with double-quoted fields; a decimal comma (``499,98``) is read
      when the separator is ``;`` or a tab, and refused with ``,`` or whitespace
      (ambiguous). One decimal mark per file.
    - Ids: a whole number >= 1, or one number after P, V, Point, Vertex, PR or XP
      (``3``, ``V3``, ``P[3]``, ``Vertex_3``, ``vertex 3``); the rows may come in any order.
      A name without a number, with two numbers, or after another word (``Target_10``)
      is refused, as is an id given twice.

    Parameters
    ----------
    path : str or Path
        The points file, at most 1 MiB (:data:`POINTS_FILE_MAX_BYTES`).

    Returns
    -------
    PointsTable
        ``points_m`` (N, 3) float64, metres, robot base frame; ``ids`` (N,) or None;
        ``layout``: separator, decimal mark, columns read past, where the unit came from.

    Raises
    ------
    InputError
        One line naming the line, the column (by its header name) and what was expected:
        a missing file, folder, file over 1 MiB, binary content, unknown or contradicting
        units, an unknown column, a non-numeric value, a row with the wrong column count,
        NaN or infinite values, a bad or repeated id, a user frame other than 0, two rows
        closer than :data:`DUPLICATE_POINT_TOL_M` (1e-6 m), or no data rows.
    """
    path = Path(path)
    what = "points file"
    _check_input_file(path, what)
    size = path.stat().st_size
    if size > POINTS_FILE_MAX_BYTES:
        raise InputError(f"{what} {path}: {size / 1e6:.3g} MB; a points file holds at most a few hundred rows (limit 1 MiB)")
    lines, encoding = _read_points_lines(path, what)
    comment_units: tuple[str, int] | None = None  # (unit, line)
    content: list[tuple[int, str]] = []
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            unit = _units_comment(line, path, what, lineno)
            if unit is not None:
                if comment_units is not None and comment_units[0] != unit:
                    raise InputError(f"{what} {path}, line {lineno}: units {unit!r} contradict {comment_units[0]!r} on line {comment_units[1]}; expected one unit")
                comment_units = (unit, lineno)
            continue
        if line.split("#", 1)[0].strip():
            content.append((lineno, raw.split("#", 1)[0].strip(" \r\n")))  # tabs kept: a tab file's first or last field may be empty
    if not content:
        raise InputError(f"{what} {path}: no data rows (empty file?)")
    sep = next((s for s in (";", "\t", ",") if s in content[0][1]), None) or next((s for s in (";", "\t", ",") if any(s in t for _, t in content)), " ")
    split = [(lineno, text, _split_points_line(text, sep, f"{what} {path}, line {lineno}")) for lineno, text in content]

    # The header, if the first line names columns.
    header_line, first_fields = split[0][0], split[0][2]
    roles = [_column_role(f)[0] for f in first_fields]
    cols: _Columns | None = None
    if any(r in ("x", "y", "z") for r in roles) or (all(r is not None for r in roles) and not any(_is_number(f) for f in first_fields)):
        cols = _points_header(path, header_line, first_fields)
        split = split[1:]
    if not split:
        raise InputError(f"{what} {path}: no data rows (empty file?)")

    # Every row's fields, checked against the header or the first row.
    rows: list[tuple[int, str, list[str]]] = []
    for lineno, text, fields in split:
        where = f"{what} {path}, line {lineno}"
        if cols is not None:
            ncols = len(cols.names)
            while len(fields) > ncols and not fields[-1]:  # a trailing separator
                fields = fields[:-1]
            if len(fields) != ncols:
                hint = ""
                if sep == "," and len(fields) > ncols:
                    hint = "; a decimal comma needs ';' or tab separators"
                elif sep == " " and cols.id is not None and len(fields) > ncols:
                    hint = "; an id with a space in it ('vertex 3') needs ';', ',' or tabs between the columns"
                raise InputError(f"{where}: {len(fields)} values, expected {ncols} as the header on line {header_line} names{hint}")
        else:
            while fields and not fields[-1]:
                fields = fields[:-1]
            if not rows:
                if len(fields) not in (3, 4):
                    hint = ""
                    if len(fields) > 4:
                        hint = ("; a decimal comma needs ';' or tab separators; more columns, a header line" if sep == ","
                                else "; more columns need a header line naming them (e.g. 'id x y z w p r')")
                    raise InputError(f"{where}: {len(fields)} values, expected 3 (x y z) or 4 (index x y z) ({text[:60]!r}){hint}")
                cols = None
            elif len(fields) != len(rows[0][2]):
                hint = "; a decimal comma needs ';' or tab separators" if sep == "," and len(fields) > len(rows[0][2]) else ""
                raise InputError(f"{where}: {len(fields)} values, expected {len(rows[0][2])} like line {rows[0][0]} ({text[:60]!r}){hint}")
        rows.append((lineno, text, fields))
    if cols is None:
        n = len(rows[0][2])
        cols_used = _Columns(xyz=(n - 3, n - 2, n - 1), id=0 if n == 4 else None, uframe=None, names=(), unit=None)
    else:
        cols_used = cols
    headed = cols is not None

    def where(lineno: int, k: int) -> str:
        return f"{what} {path}, line {lineno}" + (f', column "{cols_used.names[k]}"' if headed else "")

    # One decimal mark per file; a decimal comma only where a comma cannot separate the columns.
    mark: tuple[str, int, int, str] | None = None  # (mark, line, column, field)
    for lineno, _, fields in rows:
        for k in cols_used.xyz:
            f = fields[k]
            has_comma, has_point = "," in f, "." in f
            if has_comma and has_point:
                raise InputError(f'{where(lineno, k)}: "{f}" has both "," and "."; expected one decimal mark and no thousands separator')
            m = "," if has_comma else "." if has_point else None
            if m is None:
                continue
            if mark is None:
                mark = (m, lineno, k, f)
            elif m != mark[0]:
                name = {",": "comma", ".": "point"}
                raise InputError(f'{where(lineno, k)}: "{f}" has a decimal {name[m]}, but "{mark[3]}" on line {mark[1]} has a decimal {name[mark[0]]}; '
                                 "expected one decimal mark")
    decimal_comma = mark is not None and mark[0] == ","
    if decimal_comma and sep not in (";", "\t"):
        raise InputError(f'{where(mark[1], mark[2])}: "{mark[3]}" has a decimal comma, ambiguous in a {_SEPARATOR_NAMES[sep]}-separated file; '
                         "separate the columns with ';' or tabs, or use a decimal point")

    # The unit.
    units, units_how = "mm", "not stated; mm assumed"
    if cols_used.unit is not None:
        if comment_units is not None and comment_units[0] != cols_used.unit[0]:
            raise InputError(f"{what} {path}, line {header_line}: column header says {cols_used.unit[0]!r} but line {comment_units[1]} says units "
                             f"{comment_units[0]!r}; expected one unit")
        units, units_how = cols_used.unit[0], f'stated by the header, "{cols_used.unit[1]}"'
    elif comment_units is not None:
        units, units_how = comment_units[0], f'stated on line {comment_units[1]}, "# units: {comment_units[0]}"'

    # The values.
    values: list[list[float]] = []
    ids: list[int] = []
    for lineno, text, fields in rows:
        row = []
        for k in cols_used.xyz:
            f = fields[k].replace(",", ".") if decimal_comma else fields[k]
            if not _is_number(f):
                if not headed:
                    raise InputError(f"{what} {path}, line {lineno}: not a number in {text[:60]!r} (column {k + 1}: {fields[k]!r}; expected x y z or index x y z)")
                got = "empty" if not f else f'"{fields[k]}" is not a number'
                raise InputError(f"{where(lineno, k)}: {got}; expected a coordinate in {units}" + (" with a decimal comma" if decimal_comma else ""))
            v = float(f)
            if not math.isfinite(v):
                raise InputError(f"{where(lineno, k)}: NaN or infinite value")
            row.append(v)
        values.append(row)
        if cols_used.id is not None:
            k = cols_used.id
            vid = _vertex_number(fields[k], decimal_comma) if fields[k] else f"empty; expected a vertex id ({_ID_EXAMPLES})"
            if isinstance(vid, str):
                if headed:
                    raise InputError(f'{where(lineno, k)}: ' + (vid if not fields[k] else f'"{fields[k]}" {vid}'))
                raise InputError(f"{what} {path}, line {lineno}: index {fields[k]!r} {vid}")
            ids.append(vid)
        if cols_used.uframe is not None:
            k = cols_used.uframe
            f = fields[k].replace(",", ".") if decimal_comma else fields[k]
            if not (_is_number(f) and float(f) == 0):
                raise InputError(f'{where(lineno, k)}: user frame "{fields[k]}"; expected 0, the robot base frame (record the points in user frame 0)')
    table_ids = None
    if cols_used.id is not None:
        first_line: dict[int, tuple[int, str]] = {}
        for vid, (lineno, _, fields) in zip(ids, rows):
            text = fields[cols_used.id]
            if vid in first_line:
                other = first_line[vid]
                named = f' (column "{cols_used.names[cols_used.id]}": "{other[1]}" and "{text}")' if headed else ""
                raise InputError(f"{what} {path}: id {vid} on lines {other[0]} and {lineno}; each vertex id may appear once{named}")
            first_line[vid] = (lineno, text)
        table_ids = np.array(ids, np.int64)
    points_m = np.ascontiguousarray(np.array(values, float) * _UNITS[units])
    dup = _first_duplicate_pair(points_m, DUPLICATE_POINT_TOL_M)
    if dup is not None:
        i, j, dist = dup
        raise InputError(f"{what} {path}: lines {rows[i][0]} and {rows[j][0]} hold the same point ({dist * 1e3:.3f} mm apart); each vertex is touched once")
    ignored = cols_used.other + ((cols_used.names[cols_used.uframe],) if cols_used.uframe is not None else ())
    layout = PointsLayout(separator=_SEPARATOR_NAMES[sep], decimal_comma=decimal_comma, columns=cols_used.names,
                          id_column=cols_used.names[cols_used.id] if headed and cols_used.id is not None else None,
                          orientation_columns=cols_used.orientation, ignored_columns=ignored, units_how=units_how,
                          encoding=encoding)
    return PointsTable(points_m=points_m, ids=table_ids, units=units, source=str(path), layout=layout)


def read_points(path: str | Path) -> np.ndarray:
    """Read touched points (see :func:`load_points_table`). Returns (N, 3) float array, metres, robot base frame.

    Parameters
    ----------
    path : str or Path
        A points file: ``x y z`` or ``index x y z`` per line, or a controller's export with a header
        line (see :func:`load_points_table`), robot ``base`` frame, mm unless it says ``# units: m``
        (or a column header names the unit).

    Returns
    -------
    (N, 3) float64 array, metres, robot ``base`` frame
        The touched vertices in file order (an id column is read but not returned: use
        :func:`load_points_table` or :func:`calib.load_touched` to match rows by id).

    Raises
    ------
    InputError
        As :func:`load_points_table`: a missing or unreadable file, bad units, rows or index column.
    """
    return load_points_table(path).points_m


def write_points(path: str | Path, points_m: np.ndarray, *, frame: str = "base", units: str = "mm", comment: str = "", title: str | None = None) -> None:
    """Write points (N,3, metres) as a points file in ``units``; ``title`` replaces the first header line (touched vertices in the robot ``frame`` frame).

    Parameters
    ----------
    path : str or Path
        The file to write, atomically; its folder must exist.
    points_m : (N, 3) float array, metres, in the robot frame named by ``frame``
    frame : str
        The frame named in the default first header line (``"base"``).
    units : {"mm", "m"}
        The unit of the numbers written (6 decimals in mm, 9 in m: 1 nm); stated in a ``# units:`` line.
    comment : str
        More header lines, each written after ``# ``.
    title : str, optional
        Replaces the first header line.

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
    scale = 1.0 / _UNITS[units]
    decimals = 6 if units == "mm" else 9  # 1 nm either way
    head = f"# {title or f'touched vertices in the robot {frame} frame, in touch order'}\n# units: {units}\n"
    if comment:
        head += "".join(f"# {c}\n" for c in comment.splitlines())
    body = "".join(f"{x:.{decimals}f} {y:.{decimals}f} {z:.{decimals}f}\n" for x, y, z in np.asarray(points_m) * scale)
    write_text(path, head + body)


# ----------------------------------------------------------------- clouds

MAX_CLOUD_POINTS = 30_000_000  # a full Zivid frame is 2.3 M points; 30 M float64 points are 720 MB

_PLY_PCD_SUFFIXES = (".ply", ".pcd")
_TEXT_CLOUD_SUFFIXES = (".xyz", ".xyzn", ".xyzrgb", ".pts", ".csv")
_CLOUD_SUFFIXES = (*_PLY_PCD_SUFFIXES, *_TEXT_CLOUD_SUFFIXES, ".npy", ".png")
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


# --- text rows (text clouds and the ascii bodies of PLY and PCD)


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


# --- PLY and PCD headers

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
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            continue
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


# --- numpy arrays and depth images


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


def load_cloud(path: str | Path, *, intrinsics: str | Path | None = None, max_points: int = MAX_CLOUD_POINTS) -> CloudData:
    """Read a point cloud in the file's own units.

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
    """Read a point cloud (any format :func:`load_cloud` reads) in metres.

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
    if units not in _UNITS:
        raise InputError(f"cloud units {units!r}: expected 'm' or 'mm'")
    data = load_cloud(path)
    if data.units is not None and data.units != units:
        raise InputError(f"cloud {path}: the file says its units are {data.units!r} but {units!r} was given; expected them to agree (pass --cloud-units {data.units})")
    return np.ascontiguousarray(data.points * _UNITS[units])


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

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_m, float) / _UNITS[units]))
    if colors is not None:
        cloud.colors = o3d.utility.Vector3dVector(np.asarray(colors, float))

    def write(tmp: Path) -> None:
        if not o3d.io.write_point_cloud(str(tmp), cloud, write_ascii=False):
            raise InputError(f"cloud {path}: could not be written")

    atomic_write(path, write)
