"""A forearm camera's calibration from a cell's files: the touches, one or several clouds, their joints and the arm.

- :func:`read_captures_csv`: a captures file, one row per capture: the cloud's path (relative to the file) and the
  arm's joint angles when it was taken;
- :func:`calibrate_mounted_files`: ``mount_from_camera`` (and ``base_from_camera`` at the first capture) from
  those files, as ``cubecal calibrate --robot R --joints ... | --captures CSV`` runs it.

Joint angles are given in a convention (``calib.JOINT_CONVENTIONS``: ``fanuc``, the FANUC controller's J1-J6 with
its J2/J3 coupling, or ``urdf``, the URDF's joint angles) and a unit (``deg`` or ``rad``); everything inside is in
URDF radians and metres.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import numbered_lines
from ._kinematics import JOINT_CONVENTIONS, UrdfArm

__all__ = ["CapturesTable", "read_captures_csv", "write_captures_csv", "parse_joints", "check_joint_limits", "JOINT_UNITS", "check_joint_reading"]

JOINT_UNITS = ("deg", "rad")
_MAX_CAPTURES = 1000
_JOINTS_COMMENT = re.compile(r"^#\s*joints\s*:\s*([A-Za-z]+)\s*[, ]\s*([A-Za-z]+)\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class CapturesTable:
    """A captures file.

    Attributes
    ----------
    clouds : tuple of Path
        Each capture's cloud file (resolved against the captures file's folder).
    joints : (K, n) float array
        Each capture's joint angles as the file gives them, in ``convention`` and ``unit``.
    convention : str or None
        As the file's ``# joints: CONVENTION, UNIT`` line states it; None if it does not.
    unit : str or None
        ``deg`` or ``rad`` as that line states it; None if it does not.
    source : str
        The file read.
    """

    clouds: tuple[Path, ...]
    joints: np.ndarray
    convention: str | None
    unit: str | None
    source: str


def check_joint_reading(convention: str | None, unit: str | None, where: str) -> None:
    """Refuse a joint convention or unit that is not one of ``JOINT_CONVENTIONS`` or ``JOINT_UNITS`` (``None``: not stated)."""
    if convention is not None and convention not in JOINT_CONVENTIONS:
        raise InputError(f"{where}: joint convention {convention!r}; expected one of {', '.join(JOINT_CONVENTIONS)}")
    if unit is not None and unit not in JOINT_UNITS:
        raise InputError(f"{where}: joint unit {unit!r}; expected one of {', '.join(JOINT_UNITS)}")


def read_captures_csv(path: str | Path) -> CapturesTable:
    """Read a captures file: a header ``cloud,j1,...,jn``, then one row per capture (``cloud_path,angle,...``).

    ``#`` starts a comment line; a line ``# joints: urdf, deg`` (or ``fanuc``/``rad``) states the joints'
    convention and unit. Cloud paths are relative to the file's folder (or absolute) and may not contain commas.

    Parameters
    ----------
    path : str or Path
        The captures file.

    Returns
    -------
    CapturesTable
        The clouds (paths), the joints (K, n) as given, and the convention and unit the file states.

    Raises
    ------
    InputError
        Unreadable file, no header or no rows, rows of different lengths, a field that is not a number, a cloud
        file that does not exist or is listed twice, or a bad ``# joints:`` line.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"captures file {path}: not found (expected a CSV of cloud path and joint angles per capture)")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"captures file {path}: cannot be read as UTF-8 text ({exc})") from None
    convention = unit = None
    header: list[str] | None = None
    clouds: list[Path] = []
    joints: list[list[float]] = []
    for lineno, line in numbered_lines(lines):
        if line.startswith("#"):
            m = _JOINTS_COMMENT.match(line)
            if m:
                convention, unit = m.group(1).lower(), m.group(2).lower()
                check_joint_reading(convention, unit, f"captures file {path}, line {lineno}")
            elif line[1:].strip().lower().startswith("joints"):
                raise InputError(f"captures file {path}, line {lineno}: {line!r}; expected '# joints: CONVENTION, UNIT' with CONVENTION one of "
                                 f"{', '.join(JOINT_CONVENTIONS)} and UNIT one of {', '.join(JOINT_UNITS)}")
            continue
        fields = [f.strip() for f in line.split(",")]
        if header is None:
            if fields[0].lower() not in ("cloud", "cloud_path", "path", "file"):
                raise InputError(f"captures file {path}, line {lineno}: expected a header 'cloud,j1,...,j6' first, got {line!r}")
            if len(fields) < 2:
                raise InputError(f"captures file {path}, line {lineno}: the header names no joint column")
            header = fields
            continue
        if len(fields) != len(header):
            raise InputError(f"captures file {path}, line {lineno}: {len(fields)} fields, but the header has {len(header)} ({','.join(header)})")
        try:
            values = [float(v) for v in fields[1:]]
        except ValueError:
            raise InputError(f"captures file {path}, line {lineno}: the joint angles {fields[1:]} are not all numbers") from None
        if not np.all(np.isfinite(values)):
            raise InputError(f"captures file {path}, line {lineno}: joint angles must be finite, got {fields[1:]}")
        cloud = Path(fields[0])
        cloud = cloud if cloud.is_absolute() else path.parent / cloud
        if not cloud.is_file():
            raise InputError(f"captures file {path}, line {lineno}: cloud {fields[0]!r} not found (looked for {cloud}; paths are relative to the captures file)")
        if cloud.resolve() in {c.resolve() for c in clouds}:
            raise InputError(f"captures file {path}, line {lineno}: cloud {fields[0]!r} is listed twice")
        clouds.append(cloud)
        joints.append(values)
        if len(clouds) > _MAX_CAPTURES:
            raise InputError(f"captures file {path}: more than {_MAX_CAPTURES} captures")
    if header is None or not clouds:
        raise InputError(f"captures file {path}: no captures (expected a header 'cloud,j1,...,j6' and one row per capture)")
    return CapturesTable(tuple(clouds), np.array(joints, float), convention, unit, str(path))


def write_captures_csv(path: str | Path, clouds: list[str], joints: np.ndarray, *, convention: str, unit: str, comment: str = "") -> None:
    """Write a captures file that :func:`read_captures_csv` reads (atomically).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    clouds : list of K str
        Each capture's cloud path, relative to the file's folder (no commas).
    joints : (K, n) float array
        The joint angles, in ``convention`` and ``unit``.
    convention, unit : str
        Stated in the file's ``# joints:`` line.
    comment : str
        More header lines.

    Raises
    ------
    InputError
        A path with a comma, mismatched lengths, a bad convention or unit.
    """
    from ..io import write_text

    check_joint_reading(convention, unit, "write_captures_csv")
    q = np.asarray(joints, float)
    if q.ndim != 2 or len(q) != len(clouds):
        raise InputError(f"write_captures_csv: {len(clouds)} clouds but joints of shape {q.shape}")
    if any("," in c for c in clouds):
        raise InputError("write_captures_csv: cloud paths may not contain commas")
    head = "# cubecal captures: one row per capture of the unmoved target; the cloud's path is relative to this file\n"
    head += "".join(f"# {c}\n" for c in comment.splitlines() if c)
    head += f"# joints: {convention}, {unit}\n"
    head += "cloud," + ",".join(f"j{i + 1}" for i in range(q.shape[1])) + "\n"
    body = "".join(c + "," + ",".join(f"{v:.12g}" for v in row) + "\n" for c, row in zip(clouds, q))
    write_text(path, head + body)


#: Joint angles may lie this far outside the URDF's limits (rounding of a controller's display), radians.
JOINT_LIMIT_TOL_RAD = 1e-6


def check_joint_limits(arm: UrdfArm, q_urdf_rad: np.ndarray, *, where: str, convention: str, unit: str) -> None:
    """Refuse joint angles outside the arm's URDF limits: most often the wrong unit or convention.

    Parameters
    ----------
    arm : UrdfArm
        The arm.
    q_urdf_rad : (n,) or (K, n) float array, radians, URDF joint angles
    where : str
        How the message names the joints' source.
    convention, unit : str
        How they were given (for the message).

    Raises
    ------
    InputError
        Naming the first joint outside its limits.
    """
    q = np.atleast_2d(q_urdf_rad)
    lo, hi = arm.joint_limits_rad[:, 0], arm.joint_limits_rad[:, 1]
    for k, row in enumerate(q):
        bad = np.flatnonzero((np.isfinite(lo) & (row < lo - JOINT_LIMIT_TOL_RAD)) | (np.isfinite(hi) & (row > hi + JOINT_LIMIT_TOL_RAD)))
        if len(bad):
            j = int(bad[0])
            raise InputError(f"{where}{f', capture {k + 1}' if len(q) > 1 else ''}: {arm.joint_names[j]} = {np.degrees(row[j]):.4g} deg (URDF) is outside its limits "
                             f"{np.degrees(lo[j]):.4g}..{np.degrees(hi[j]):.4g} deg; the joints were read as {convention} angles in {unit}: "
                             f"check --joint-convention and --joint-units")


def parse_joints(text: str) -> tuple[np.ndarray, str | None, str | None]:
    """Joint angles from ``--joints``: a comma (or space) list of numbers, or a file holding them.

    In a file, ``#`` starts a comment, and a line ``# joints: CONVENTION, UNIT`` (as in a captures file) states how the
    angles are given.

    Parameters
    ----------
    text : str
        ``"-9,-32,-32,0,10,0"`` or the path of a file with those numbers.

    Returns
    -------
    values : (n,) float array
        The numbers as given (no unit or convention applied).
    convention, unit : str or None
        As the file states them (None for a list, or a file without the line).

    Raises
    ------
    InputError
        Not numbers, not finite, or a bad ``# joints:`` line.
    """
    convention = unit = None
    candidate = Path(text)
    if not re.fullmatch(r"[-+0-9.eE, \t;]+", text) and candidate.is_file():
        source = f"joints file {candidate}"
        kept = []
        for lineno, line in enumerate(candidate.read_text(encoding="utf-8").splitlines(), start=1):
            m = _JOINTS_COMMENT.match(line.strip())
            if m:
                convention, unit = m.group(1).lower(), m.group(2).lower()
                check_joint_reading(convention, unit, f"{source}, line {lineno}")
            kept.append(line.split("#", 1)[0])
        text = " ".join(kept)
    else:
        source = f"--joints {text!r}"
    fields = [f for f in re.split(r"[,\s;]+", text.strip()) if f]
    try:
        values = np.array([float(f) for f in fields], float)
    except ValueError:
        raise InputError(f"{source}: expected joint angles as numbers separated by commas (J1,J2,...), or a file of them") from None
    if len(values) == 0 or not np.all(np.isfinite(values)):
        raise InputError(f"{source}: expected finite joint angles, got {fields}")
    return values, convention, unit


