"""Text files at the edge: atomic writes, text and JSON writers, and the line and table helpers the readers share.

Every writer writes a temporary file beside the target and renames it, so a failed run leaves no partial file
and never truncates an existing one (:func:`atomic_write`), and records it in its folder's manifest when cubecal
is writing that folder.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._manifest import atomic_write

__all__ = ["LENGTH_UNITS", "write_text", "write_json", "numbered_lines"]


#: Metres per unit, for the length units files may state.
LENGTH_UNITS = {"mm": 1e-3, "m": 1.0}


_UNITS_RE = re.compile(r"^#\s*units\s*:\s*(\S+)\s*$", re.IGNORECASE)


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
    """Write JSON atomically: :func:`write_text` of ``obj`` as JSON.

    Parameters
    ----------
    path : str or Path
        As for :func:`write_text`.
    obj : object
        JSON-serialisable; written with an indent of 2 and a final newline. Units are the caller's
        (name them in the keys, as ``_mm`` or ``_m``).

    Raises
    ------
    InputError
        As :func:`write_text` raises it.
    """
    write_text(path, json.dumps(obj, indent=2) + "\n")


def numbered_lines(lines: Iterable):
    """``(line number from 1, stripped line)`` of every line that is not blank, for the readers of line-based text files
    (``str`` or ``bytes`` lines), which then tell a comment from data themselves."""
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if line:
            yield lineno, line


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
    if unit not in LENGTH_UNITS:
        raise InputError(f"{what} {path}, line {lineno}: unknown unit {unit!r}; expected 'mm' or 'm'")
    return unit


def _parse_table(path: Path, lines: list[str], what: str, ncols: int, default_units: str) -> tuple[np.ndarray, str]:
    units = default_units
    rows: list[list[float]] = []
    for lineno, line in numbered_lines(lines):
        if line.startswith("#"):
            units = _units_comment(line, path, what, lineno) or units
            continue
        fields = [f for f in re.split(r"[,\s;]+", line) if f]
        if len(fields) != ncols:
            raise InputError(f"{what} {path}, line {lineno}: {len(fields)} values, expected {ncols} ({line[:60]!r})")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(f"{what} {path}, line {lineno}: not a number in {line[:60]!r}") from None
        if not all(np.isfinite(values)):
            raise InputError(f"{what} {path}, line {lineno}: NaN or infinite value")
        rows.append(values)
    if not rows:
        raise InputError(f"{what} {path}: no data rows (empty file?)")
    return np.array(rows, float), units


_NUMBER_RE = re.compile(r"^[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)$", re.IGNORECASE)


_SPLIT_RE = re.compile(r"[,\s;]+")


def _is_number(field: str) -> bool:
    return _NUMBER_RE.match(field) is not None


def _split_fields(line: str) -> list[str]:
    return [f for f in _SPLIT_RE.split(line.strip()) if f]
