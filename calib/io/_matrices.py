"""Matrix files: a 4x4 transform as 4 lines of 4 numbers, translation in mm, under a header that says what it is.

Every matrix file cubecal writes starts with ``#`` lines (so ``numpy.loadtxt`` reads the numbers), the same
for every kind::

    # mount_from_camera: maps camera optical-frame coordinates (x right, y down, z forward) to the coordinates of link_3, the mount link
    # 4x4 homogeneous matrix, rotation unitless, translation in mm
    # kind: mount_from_camera
    # frames: camera_optical (x right, y down, z forward) -> link_3
    # units: translation mm, rotation unitless
    # written by: cubecal calibrate 0.1.0
    # mount_link: link_3
    # camera_link: camera_optical
    # robot: lrmate200id (...)
    # ...more lines of the kind's own facts, then free comment lines

``# kind:`` names the transform ``target_from_source``; the commands that read a matrix refuse a file of
another kind, saying which kind it holds and which option takes that kind. A file without a kind line (a
matrix of the user's own) is read as the kind the option names, and the command says the kind was not
checked. A file from before kind lines is recognised by its first line (``# mount_from_camera: maps ...``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..geometry import RIGID_LAST_ROW_ATOL, RIGID_ROTATION_ATOL, check_rigid
from ._text import LENGTH_UNITS, _parse_table, _read_lines, write_text

__all__ = [
    "MATRIX_KINDS",
    "MatrixKind",
    "MatrixFile",
    "write_matrix",
    "read_matrix",
    "load_matrix",
    "check_matrix_kind",
    "written_by",
]

CAMERA_AXES = "x right, y down, z forward"
_MATRIX_DIGITS = 12  # significant digits of each number in the file: 1e-12 relative, 1 nm at 1000 km
_KIND_RE = re.compile(r"^[A-Za-z0-9]+(?:_[A-Za-z0-9]+)*_from_[A-Za-z0-9]+(?:_[A-Za-z0-9]+)*$")
_ENTRY_RE = re.compile(r"^#\s*([A-Za-z][A-Za-z0-9_ ]*?)\s*:\s*(.*?)\s*$")
_UNITS_VALUE_RE = re.compile(r"^(?:(mm|m)|.*\btranslation\s+(?:in\s+)?(mm|m)\b.*)$", re.IGNORECASE)
#: The ``written by`` of a file written from Python (a command names itself: ``cubecal calibrate``).
PYTHON_PROGRAM = "calib (Python)"
#: Below this, a translation in a file without a kind line looks like metres read as mm (a warning only).
PLAUSIBLE_MIN_TRANSLATION_M = 1e-3


@dataclass(frozen=True)
class MatrixKind:
    """A kind of matrix file: the transform ``target_from_source`` it holds.

    Attributes
    ----------
    name : str
        ``target_from_source``: ``base_from_camera``, ``mount_from_camera``, ``camera_from_target``.
    source, target : str or None
        The default frame names (``camera_optical``, ``base``); None where the writer must name it (the mount link).
    maps : str
        What the transform maps, for the header's first line (``{target}`` stands for the target frame's name).
    takes : str
        The option and commands that take it (``--matrix (verify, transform)``), or ``""`` if none does.
    """

    name: str
    source: str
    target: str | None
    maps: str
    takes: str


MATRIX_KINDS: dict[str, MatrixKind] = {k.name: k for k in (
    MatrixKind("base_from_camera", "camera_optical", "base",
               f"camera optical-frame coordinates ({CAMERA_AXES}) to robot base coordinates", "--matrix (verify, transform)"),
    MatrixKind("mount_from_camera", "camera_optical", None,
               f"camera optical-frame coordinates ({CAMERA_AXES}) to the coordinates of {{target}}, the mount link",
               "--mount (verify, camera-pose)"),
    MatrixKind("camera_from_target", "target", "camera_optical",
               f"the target's coordinates to camera optical-frame coordinates ({CAMERA_AXES})", ""),
)}


def written_by(program: str) -> str:
    """The ``written by`` text of a file: ``cubecal calibrate 0.1.0``, or ``calib (Python), cubecal 0.1.0``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("cubecal")
    except PackageNotFoundError:  # a checkout on sys.path, not installed
        v = "(version unknown)"
    return f"{program} {v}" if program.startswith("cubecal ") else f"{program}, cubecal {v}"


def _frame_text(name: str, side: str) -> str:
    """A frame name with the camera axes when the kind's ``side`` word is the camera."""
    return f"{name} ({CAMERA_AXES})" if side == "camera" else name


def frames_line(kind: str, source: str, target: str) -> str:
    target_word, _, source_word = kind.partition("_from_")
    return f"{_frame_text(source, source_word)} -> {_frame_text(target, target_word)}"


def _inverse_kind(kind: str) -> str:
    target, _, source = kind.partition("_from_")
    return f"{source}_from_{target}"


def write_matrix(path: str | Path, base_from_camera: np.ndarray, *, kind: str = "base_from_camera", source_frame: str | None = None,
                 target_frame: str | None = None, program: str = PYTHON_PROGRAM, entries: Sequence[tuple[str, str]] = (),
                 comment: str = "") -> None:
    """Write a 4x4 transform (metres) as a matrix file: translation in mm, under a header naming its kind, frames, units and writer.

    One writer for every kind; the file is loadable by ``numpy.loadtxt`` (the header lines start with ``#``).

    Parameters
    ----------
    path : str or Path
        The file to write, atomically; its folder must exist.
    base_from_camera : (4, 4) float array, translation in metres
        The transform ``kind`` names (by default ``base_from_camera``: camera optical frame, x right, y down,
        z forward -> robot ``base``).
    kind : str
        A name of :data:`MATRIX_KINDS`: ``base_from_camera``, ``mount_from_camera``, ``camera_from_target``.
    source_frame, target_frame : str, optional
        The frames' names for the ``# frames:`` line; default the kind's (``camera_optical``, ``base``).
        ``mount_from_camera`` needs ``target_frame``, the mount link.
    program : str
        What writes the file, for the ``# written by:`` line: ``cubecal calibrate`` (the version is added).
    entries : sequence of (key, value) str pairs
        The kind's own facts, one ``# key: value`` line each after the fixed ones (``mount_link``, ``valid at``).
    comment : str
        More header lines, each written after ``#`` and a space.

    Raises
    ------
    InputError
        Not a rigid 4x4 transform, a missing frame name, or the folder does not exist (nothing is written then).
    ValueError
        ``kind`` is not one of :data:`MATRIX_KINDS` (a programming error).
    """
    if kind not in MATRIX_KINDS:
        raise ValueError(f"kind {kind!r}: expected one of {', '.join(MATRIX_KINDS)}")
    spec = MATRIX_KINDS[kind]
    source, target = source_frame or spec.source, target_frame or spec.target
    if not target:
        raise InputError(f"matrix file {path}: a {kind} file needs the target frame's name (the mount link)")
    m = check_rigid(base_from_camera, kind)
    m[:3, 3] *= 1e3
    lines = [
        f"{kind}: maps {spec.maps.format(target=target)}",
        "4x4 homogeneous matrix, rotation unitless, translation in mm",
        f"kind: {kind}",
        f"frames: {frames_line(kind, source, target)}",
        "units: translation mm, rotation unitless",
        f"written by: {written_by(program)}",
        *(f"{key}: {value}" for key, value in entries),
        *(comment.splitlines() if comment else []),
    ]
    head = "".join(f"# {line}\n" for line in lines)
    body = "".join(" ".join(f"{v: .{_MATRIX_DIGITS}g}" for v in row) + "\n" for row in m)
    write_text(path, head + body)


@dataclass(frozen=True, eq=False)
class MatrixFile:
    """A matrix file read back: the transform and what its header says about it.

    Attributes
    ----------
    path : Path
        The file.
    matrix : (4, 4) float array, translation in metres
        The transform ``kind`` names (or, without a kind line, the kind the reader was asked for).
    kind : str or None
        The ``target_from_source`` the file says it holds (its ``# kind:`` line, or the first line of a cubecal file
        from before kind lines); None when it does not say (a matrix of the user's own): then the kind is not checked.
    kind_how : str
        How ``kind`` was found: ``"kind line"``, ``"first line"`` or ``"not stated"``.
    frames : str or None
        The ``# frames:`` line (``camera_optical (x right, y down, z forward) -> base``).
    units : str
        The unit of the file's translation, ``"mm"`` (the default) or ``"m"``.
    written_by : str or None
        The ``# written by:`` line (``cubecal calibrate 0.1.0``).
    entries : tuple of (str, str)
        Every ``# key: value`` header line, in order (keys as written).
    header : tuple of str
        Every ``#`` line, without the ``#`` and the space after it.
    """

    path: Path
    matrix: np.ndarray
    kind: str | None
    kind_how: str
    frames: str | None
    units: str
    written_by: str | None
    entries: tuple[tuple[str, str], ...]
    header: tuple[str, ...]

    @property
    def kind_checked(self) -> bool:
        """Whether the file says its kind (so a reader asking for a kind has checked it)."""
        return self.kind is not None

    def entry(self, key: str) -> str | None:
        """The value of the first ``# key: value`` line with this key (case-insensitive), or None."""
        return next((v for k, v in self.entries if k.lower() == key.lower()), None)

    def kind_report(self, expected: str, option: str) -> dict:
        """What a command's report says of the kind check: ``{"file", "kind", "checked", "how"}``."""
        how = (f"the file's {self.kind_how} says {self.kind}" if self.kind_checked else
               f"the file does not say its kind: read as the {expected} that {option} takes, not checked")
        return {"file": str(self.path), "kind": self.kind or expected, "checked": self.kind_checked, "how": how}


def _header_kind(path: Path, header: list[tuple[int, str]], entries: list[tuple[str, str, int]]) -> tuple[str | None, str]:
    kinds = [(value, lineno) for key, value, lineno in entries if key.lower() == "kind"]
    if len(kinds) > 1:
        raise InputError(f"matrix file {path}, line {kinds[1][1]}: a second kind line; a matrix file holds one kind")
    if kinds:
        value, lineno = kinds[0]
        if not _KIND_RE.match(value):
            raise InputError(f"matrix file {path}, line {lineno}: kind {value!r} is not a name target_from_source (base_from_camera, mount_from_camera)")
        return value, "kind line"
    if header:
        lineno, first = header[0]
        name = first.split(":", 1)[0].strip() if ":" in first else ""
        if name in MATRIX_KINDS:  # cubecal's first line before kind lines: "# mount_from_camera: maps ..."
            return name, "first line"
    return None, "not stated"


def _header_units(path: Path, entries: list[tuple[str, str, int]]) -> str:
    units = "mm"
    for key, value, lineno in entries:
        if key.lower() != "units":
            continue
        m = _UNITS_VALUE_RE.match(value)
        if not m:
            raise InputError(f"matrix file {path}, line {lineno}: unknown units {value!r}; expected 'mm' or 'm' (or 'translation mm, rotation unitless')")
        units = (m.group(1) or m.group(2)).lower()
    return units


def load_matrix(path: str | Path, *, kind: str | None = None, option: str | None = None) -> MatrixFile:
    """Read a matrix file with its header, and refuse one of another kind than ``kind``.

    Parameters
    ----------
    path : str or Path
        4 rows of 4 numbers, translation in mm unless a ``# units: m`` line says otherwise, under ``#`` lines.
    kind : str, optional
        The kind expected (``base_from_camera``). A file that says another kind is refused; one that says none
        is read as this kind, with ``kind`` None in the result (not checked).
    option : str, optional
        The option that took the file (``--matrix``), for the refusal's message.

    Returns
    -------
    MatrixFile
        The transform (translation in metres) and its header facts.

    Raises
    ------
    InputError
        A missing or unreadable file, not 4 rows of 4 numbers, a last row other than ``0 0 0 1``, an upper-left
        3x3 that is not a rotation, an unknown unit or kind line, or a file of another kind than ``kind``.
    """
    path = Path(path)
    lines = _read_lines(path, "matrix file")
    header = [(n, raw.strip().lstrip("#").strip()) for n, raw in enumerate(lines, start=1) if raw.strip().startswith("#")]
    entries = [(m.group(1).strip(), m.group(2), n) for n, raw in enumerate(lines, start=1) if (m := _ENTRY_RE.match(raw.strip()))]
    file_kind, kind_how = _header_kind(path, header, entries)
    units = _header_units(path, entries)
    # _parse_table also honours a plain "# units: m" line; a "units: translation mm, ..." line it leaves to the default.
    table, units = _parse_table(path, lines, "matrix file", 4, units)
    if table.shape != (4, 4):
        raise InputError(f"matrix file {path}: {len(table)} rows, expected 4 rows of 4 numbers")
    if not np.allclose(table[3], [0, 0, 0, 1], atol=RIGID_LAST_ROW_ATOL):
        raise InputError(f"matrix file {path}: last row is {table[3].tolist()}, expected 0 0 0 1")
    r = table[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=RIGID_ROTATION_ATOL) or np.linalg.det(r) < 0:
        raise InputError(f"matrix file {path}: the upper-left 3x3 is not a rotation")
    table[:3, 3] *= LENGTH_UNITS[units]
    get = {k.lower(): v for k, v, _ in reversed(entries)}
    out = MatrixFile(path, table, file_kind, kind_how, get.get("frames"), units, get.get("written by"),
                     tuple((k, v) for k, v, _ in entries), tuple(text for _, text in header))
    if kind is not None:
        check_matrix_kind(out, kind, option)
    return out


def kind_refusal(where: str, got: str | None, kind: str, option: str | None = None, *, commands: bool = True) -> str | None:
    """The refusal of a file ``where`` that says it holds ``got`` where ``kind`` is expected, or None if it may pass.

    ``got`` None (the file does not say) passes. ``commands``: name the option that takes ``got`` (for matrix files).
    """
    if got is None or got == kind:
        return None
    if got == _inverse_kind(kind):
        takes = f"the {kind} that {option} takes" if option else f"the {kind} expected"
        hint = "invert it first (calib.invert_transform)" + ("; transform --inverse maps base -> camera with a base_from_camera file"
                                                            if kind == "base_from_camera" and commands else "")
        return f"{where} holds {got}, the inverse of {takes}; {hint}"
    takes = f"{option} takes {kind}" if option else f"{kind} was expected"
    if not commands:
        return f"{where} holds {got}, but {takes}"
    spec = MATRIX_KINDS.get(got)
    hint = f"give it to {spec.takes}" if spec and spec.takes else f"no cubecal command takes {got}"
    return f"{where} holds {got}, but {takes}; {hint}"


def check_matrix_kind(matrix_file: MatrixFile, kind: str, option: str | None = None) -> None:
    """Refuse a matrix file that says it holds another kind than ``kind``; a file that says none passes (unchecked).

    Parameters
    ----------
    matrix_file : MatrixFile
        What :func:`load_matrix` read.
    kind : str
        The kind expected (``base_from_camera``).
    option : str, optional
        The option that took the file (``--matrix``), for the message.

    Raises
    ------
    InputError
        ``matrix file F holds mount_from_camera, but --matrix takes base_from_camera; give it to --mount (verify,
        camera-pose)``; for the inverse kind (``camera_from_base``), that it is the inverse and how to invert it.
    """
    message = kind_refusal(f"matrix file {matrix_file.path}", matrix_file.kind, kind, option)
    if message:
        raise InputError(message)


def read_matrix(path: str | Path, *, kind: str | None = None) -> np.ndarray:
    """Read a matrix file. Returns its transform (4x4) with the translation in metres.

    Parameters
    ----------
    path : str or Path
        4 rows of 4 numbers, translation in mm unless a ``# units: m`` line says otherwise.
    kind : str, optional
        If given (``base_from_camera``), a file whose header says another kind is refused; a file that says none
        is read as this kind. :func:`load_matrix` also returns the header.

    Returns
    -------
    (4, 4) float array
        The transform, translation in metres: for cubecal's ``--out`` file ``base_from_camera`` (camera optical
        frame, x right, y down, z forward -> robot ``base``).

    Raises
    ------
    InputError
        A missing or unreadable file, not 4 rows of 4 numbers, a last row other than ``0 0 0 1``, an upper-left
        3x3 that is not a rotation, or (with ``kind``) a file of another kind.
    """
    return load_matrix(path, kind=kind).matrix


def plausibility_warnings(matrix_file: MatrixFile) -> list[str]:
    """Warnings about a file whose kind was not checked: a translation so short it looks like metres read as mm.

    Only warnings: no such rule may refuse a valid file.
    """
    if matrix_file.kind_checked:
        return []
    t_m = float(np.linalg.norm(matrix_file.matrix[:3, 3]))
    if matrix_file.units == "mm" and 0.0 < t_m < PLAUSIBLE_MIN_TRANSLATION_M:
        return [f"matrix file {matrix_file.path}: translation {t_m * 1e3:.4g} mm, read as mm (the default); if the file is in metres, add a line '# units: m'"]
    return []
