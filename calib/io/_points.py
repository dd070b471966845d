"""Points files: touched vertices, robot base frame, one per line, or a robot controller's or spreadsheet's export.

``x y z`` or ``index x y z`` (whitespace, commas, semicolons or tabs), millimetres unless a comment line
``# units: m`` (or a column header such as ``X (m)``) says otherwise; or an export with a header naming its
columns (an id column, orientation columns read past, a decimal comma with ``;`` or tabs): see
:func:`load_points_table`. Every reader raises :class:`InputError` with one line naming the file, the line and the column.
"""

from __future__ import annotations

import contextlib
import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._text import LENGTH_UNITS, _is_number, _units_comment, write_text

__all__ = ["POINTS_FILE_MAX_BYTES", "DUPLICATE_POINT_TOL_M", "PointsLayout", "PointsTable", "load_points_table", "read_points",
           "write_points"]


POINTS_FILE_MAX_BYTES = 1 << 20  # 1 MiB: a points file holds at most a few hundred rows


DUPLICATE_POINT_TOL_M = 1e-6  # two touched rows closer than this are the same vertex touched twice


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
            if unit.lower() not in LENGTH_UNITS:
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
    points_m = np.ascontiguousarray(np.array(values, float) * LENGTH_UNITS[units])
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
        More header lines, each written after ``#`` and a space.
    title : str, optional
        Replaces the first header line.

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
    scale = 1.0 / LENGTH_UNITS[units]
    decimals = 6 if units == "mm" else 9  # 1 nm either way
    head = f"# {title or f'touched vertices in the robot {frame} frame, in touch order'}\n# units: {units}\n"
    if comment:
        head += "".join(f"# {c}\n" for c in comment.splitlines())
    body = "".join(f"{x:.{decimals}f} {y:.{decimals}f} {z:.{decimals}f}\n" for x, y, z in np.asarray(points_m) * scale)
    write_text(path, head + body)
