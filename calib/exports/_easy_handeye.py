"""easy_handeye's calibration YAML: written for a fixed camera (``eye_on_hand: false``) or a camera on the arm
(``eye_on_hand: true``, effector frame the mount link), and read back with its frames checked.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import PYTHON_PROGRAM
from ._api import ExportFormat, documented, kind_functions, one_writer
from ._common import (
    BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _CAMERA_FRAME, _CAPTURE_POSE_LINES, _KIND_COMMENT_RE, _OPTICAL_FRAME_NOTE, _check_name,
    _export_parts, _fmt_m, _fmt_rad, _kind_lines, _read_text, _refuse_kind, _transform_from_parts, _write_text,
)

__all__ = ["export_yaml_text", "write_export_yaml", "easy_handeye_yaml", "write_easy_handeye_yaml", "mount_easy_handeye_yaml", "write_mount_easy_handeye_yaml",
           "read_easy_handeye_yaml"]


_EASY_HANDEYE_TRANSFORM_KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def _yaml_str(value: str) -> str:
    """A YAML scalar string: bare when plain, else single-quoted (``''`` for the empty string)."""
    if re.fullmatch(r"[A-Za-z_/][A-Za-z0-9_./-]*", value) and value.lower() not in (
        "true", "false", "yes", "no", "on", "off", "null", "y", "n",
    ):
        return value
    return "'" + value.replace("'", "''") + "'"


def _easy_handeye_params(
    *, eye_on_hand: bool, base_frame: str, effector_frame: str, child_frame: str, namespace: str
) -> dict[str, str]:
    """easy_handeye's ``parameters:`` entries (sorted as its PyYAML dump writes them), as YAML text."""
    return {
        "eye_on_hand": "true" if eye_on_hand else "false",
        "move_group": "manipulator",
        "move_group_namespace": "/",
        "namespace": _yaml_str("/" + namespace.strip("/") + "/"),
        "robot_base_frame": _yaml_str(base_frame),
        "robot_effector_frame": _yaml_str(effector_frame),
        "tracking_base_frame": _yaml_str(child_frame),
        "tracking_marker_frame": "''",
    }


def _easy_handeye_text(translation: np.ndarray, quat: np.ndarray, comments: list[str], params: dict[str, str]) -> str:
    values = dict(zip(("x", "y", "z"), (_fmt_m(v) for v in translation)))
    values.update(zip(("qx", "qy", "qz", "qw"), (_fmt_rad(v) for v in quat)))
    lines = [
        *(f"# {line}".rstrip() for line in comments),
        "parameters:",
        *(f"  {k}: {v}" for k, v in params.items()),
        "transformation:",
        *(f"  {k}: {values[k]}" for k in ("qw", "qx", "qy", "qz", "x", "y", "z")),
    ]
    return "\n".join(lines) + "\n"


_DEFAULT_NAMESPACE = {BASE_FROM_CAMERA: "cubecal_eye_on_base", MOUNT_FROM_CAMERA: "cubecal_eye_on_mount"}

_YAML = ExportFormat(
    parent_field={
        None: "``robot_base_frame`` (or ``robot_effector_frame`` if eye on hand, as a ``mount_from_camera`` always "
              "is), the tf parent",
        BASE_FROM_CAMERA: "``robot_base_frame`` (or ``robot_effector_frame`` if ``eye_on_hand``), the tf parent that "
                          "easy_handeye's publisher uses",
        MOUNT_FROM_CAMERA: "``robot_effector_frame``",
    },
    child_field="``tracking_base_frame``",
    written_by_field="the ``# written by:`` comment",
    replaces="the comment says to remove it (cubecal's URDF joint of that name takes its place)",
    returns={
        BASE_FROM_CAMERA: (
            "``#`` header naming the kind (``# kind: base_from_camera``), frames, units and writer (and the "
            "capture-pose warning), then ``parameters:`` (keys as easy_handeye writes them, sorted; the robot frame not "
            "used and ``tracking_marker_frame`` are ``''``) and ``transformation:`` with ``qw qx qy qz`` (unit "
            "quaternion) and ``x y z`` (metres)."
        ),
        MOUNT_FROM_CAMERA: (
            "``#`` comments (kind, frames, units, why eye on hand with the mount link, ``note``), then ``parameters:`` "
            "(``eye_on_hand: true``, ``robot_base_frame: ''``, ``robot_effector_frame: <mount_link>``, "
            "``tracking_base_frame: <child_frame>``, ...) and ``transformation:`` with ``qw qx qy qz`` (unit "
            "quaternion) and ``x y z`` (metres)."
        ),
    },
    entries={
        "eye_on_hand": "bool\n{base_only}False (default) for a fixed camera (eye on base, eye-to-hand).",
        "namespace": (
            "str\neasy_handeye's calibration name; its publisher looks for ``~/.ros/easy_handeye/<namespace>.yaml`` "
            "(or takes the file as ``calibration_file``). By default the output file's name without its suffix when "
            f"written, and ``{_DEFAULT_NAMESPACE[BASE_FROM_CAMERA]}`` or ``{_DEFAULT_NAMESPACE[MOUNT_FROM_CAMERA]}`` "
            "(by kind) in the text alone."
        ),
        "capture_pose_only": (
            "bool\n{base_only}True (default): the camera rides the forearm, so the transform holds at the capture pose "
            "only; a ``#`` comment block says so and names the command that gives the mount-parented calibration (see "
            ":func:`mount_easy_handeye_yaml`). False: no such comment."
        ),
    },
)


@documented(_YAML)
def export_yaml_text(
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = _CAMERA_FRAME,
    eye_on_hand: bool = False,
    namespace: str | None = None,
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> str:
    """The one builder of easy_handeye's calibration YAML, for a calibration of either kind.

    A ``mount_from_camera`` file is eye on hand, with ``parent_frame`` (the mount link) as ``robot_effector_frame``.
    """
    mount, translation, quat, _ = _export_parts(parent_from_child, kind, parent_frame, child_frame, replaces_joint)
    namespace = _DEFAULT_NAMESPACE[kind] if namespace is None else namespace
    _check_name(namespace, "namespace")
    eye_on_hand = mount or eye_on_hand
    params = _easy_handeye_params(
        eye_on_hand=eye_on_hand,
        base_frame="" if eye_on_hand else parent_frame,
        effector_frame=parent_frame if eye_on_hand else "",
        child_frame=child_frame,
        namespace=namespace,
    )
    if mount:
        nominal = (
            f"  remove its joint {replaces_joint!r} (cubecal's URDF joint of that name takes its place)."
            if replaces_joint else f"  remove any other joint whose child is {child_frame}."
        )
        title = (
            f"easy_handeye calibration written by cubecal (camera on the arm link {parent_frame}: eye on hand, "
            f"effector {parent_frame})"
        )
        what = [
            f"transformation: pose of {child_frame} (tracking_base_frame) in {parent_frame},",
            f"  i.e. {parent_frame}_from_{child_frame} (mount_from_camera), constant for all joint angles:",
            f"  the camera rides {parent_frame} and moves with the arm's joints.",
            "Neither easy_handeye mode fits a camera on the forearm as such: eye on base (eye_on_hand: false)",
            "  would publish a fixed robot_base_frame -> camera, which holds at one pose only, and eye on hand",
            "  usually means a camera on the flange. Here eye_on_hand: true with robot_effector_frame:",
            f"  {parent_frame} makes easy_handeye's publisher publish {parent_frame} -> {child_frame}, which is",
            f"  exactly this transform; robot_state_publisher moves {parent_frame} with the joint states.",
            f"The robot description must not give {child_frame} another parent:",
            nominal,
        ]
    else:
        title = f"easy_handeye calibration written by cubecal ({'eye on hand' if eye_on_hand else 'eye on base'})"
        what = [
            f"transformation: pose of {child_frame} (tracking_base_frame) in {parent_frame}, "
            f"i.e. {parent_frame}_from_{child_frame}",
        ]
    comments = [
        title,
        *_kind_lines(kind, parent_frame, child_frame, program),
        *what,
        f"{child_frame} is the {_OPTICAL_FRAME_NOTE}",
        "units: x y z in metres (m); qx qy qz qw a unit quaternion",
    ]
    if capture_pose_only and not mount:
        comments += ["", *_CAPTURE_POSE_LINES]
    comments += note.splitlines()
    return _easy_handeye_text(translation, quat, comments, params)


@one_writer(export_yaml_text, _YAML)
def write_export_yaml(path: str | Path, parent_from_child: np.ndarray, *, namespace: str | None = None, **options) -> None:
    """The one writer of easy_handeye's calibration YAML: :func:`export_yaml_text` of either kind, written to ``path``."""
    text = export_yaml_text(parent_from_child, namespace=Path(path).stem if namespace is None else namespace, **options)
    _write_text(path, text)


easy_handeye_yaml, write_easy_handeye_yaml = kind_functions(
    export_yaml_text, write_export_yaml, BASE_FROM_CAMERA, _YAML, names=("easy_handeye_yaml", "write_easy_handeye_yaml"),
    defaults={"namespace": _DEFAULT_NAMESPACE[BASE_FROM_CAMERA]},  # the text's; the writer's is the file's name
    doc="The calibration as the text of an easy_handeye (ROS 1) calibration file.",
)

mount_easy_handeye_yaml, write_mount_easy_handeye_yaml = kind_functions(
    export_yaml_text, write_export_yaml, MOUNT_FROM_CAMERA, _YAML, names=("mount_easy_handeye_yaml", "write_mount_easy_handeye_yaml"),
    defaults={"namespace": _DEFAULT_NAMESPACE[MOUNT_FROM_CAMERA]},
    doc="""The mount-parented calibration as the text of an easy_handeye (ROS 1) calibration file.

    A forearm camera is neither easy_handeye's eye-on-base (a camera fixed in the cell) nor its usual eye-on-hand (a
    camera on the flange). The file says ``eye_on_hand: true`` with ``robot_effector_frame: <mount_link>``: the
    eye-on-hand publisher publishes ``robot_effector_frame -> tracking_base_frame``, which with the mount link as
    effector is exactly ``mount_from_camera``. A comment block explains this.
    """,
)


def _yaml_value(raw: str) -> str:
    """Strip a trailing comment and quotes from a simple YAML scalar."""
    raw = raw.strip()
    if raw.startswith("#"):
        return ""
    if raw[:1] in ("'", '"'):
        quote = raw[0]
        end = raw.find(quote, 1)
        return raw[1:end] if end > 0 else raw[1:]
    return re.split(r"\s+#", raw, maxsplit=1)[0].strip()


def read_easy_handeye_yaml(
    path: str | Path, *, parent_frame: str | None = None, child_frame: str | None = None, kind: str | None = None
) -> np.ndarray:
    """Read the transformation of an easy_handeye (or easy_handeye2) calibration file.

    A line parser for the block style that easy_handeye writes (and
    :func:`write_easy_handeye_yaml` and :func:`write_mount_easy_handeye_yaml`
    write): a top-level ``transformation:`` whose indented entries are ``x y z``
    (metres) and ``qx qy qz qw``. The flow style ``transformation: {x: 0.1, ...}``
    on one line is accepted too.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    parent_frame, child_frame : str, optional
        If given, the file's ``parameters:`` must name this parent (its
        ``robot_effector_frame`` if ``eye_on_hand`` is true or easy_handeye2's
        ``calibration_type`` is ``eye_in_hand``, else its ``robot_base_frame``)
        and this ``tracking_base_frame``: ``parent_frame="link_3"`` refuses a
        base-parented file where a mount-parented one is expected.
    kind : str, optional
        If given (``base_from_camera``, ``mount_from_camera``), a file whose
        ``# kind:`` comment names another kind is refused; a file without one is
        not checked.

    Returns
    -------
    (4, 4) float array
        ``parent_from_child``: ``robot_base_frame_from_tracking_base_frame`` (eye on
        base) or ``robot_effector_frame_from_tracking_base_frame`` (eye on hand, and
        ``mount_from_camera`` for a mount-parented file), translation in metres.

    Raises
    ------
    InputError
        Missing file, no ``transformation:`` block, a missing, repeated or
        non-numeric entry, a quaternion whose norm is not 1 within 1e-3,
        frames other than those expected, or a file of another kind than ``kind``.
    """
    text = _read_text(path, "easy_handeye YAML")
    where = f"easy_handeye YAML {path}"
    stated = [m.group(1) for line in text.splitlines() if (m := _KIND_COMMENT_RE.match(line.strip()))]
    _refuse_kind(where, stated[0] if stated else None, kind)
    entries: dict[str, tuple[str, int]] = {}
    in_block = False
    found_block = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        indented = raw[:1] in (" ", "\t")
        if not indented:
            key, sep, rest = raw.partition(":")
            in_block = key.strip() == "transformation" and bool(sep)
            if in_block:
                if found_block:
                    raise InputError(f"{where}, line {lineno}: a second 'transformation:' block")
                found_block = True
                rest = rest.strip()
                rest = re.split(r"\s+#", rest, maxsplit=1)[0].strip() if rest.startswith("{") else _yaml_value(rest)
                if rest.startswith("{"):
                    if not rest.endswith("}"):
                        raise InputError(f"{where}, line {lineno}: expected the flow mapping on one line")
                    for item in rest[1:-1].split(","):
                        k, sep2, v = item.partition(":")
                        if not sep2:
                            raise InputError(f"{where}, line {lineno}: expected 'key: value' in {item.strip()!r}")
                        _add_entry(entries, k.strip(), _yaml_value(v), lineno, where)
                    in_block = False
                elif rest:
                    raise InputError(f"{where}, line {lineno}: expected the transformation entries below it")
            continue
        if in_block:
            key, sep, rest = raw.strip().partition(":")
            if not sep:
                raise InputError(f"{where}, line {lineno}: expected 'key: value', got {raw.strip()[:60]!r}")
            _add_entry(entries, key.strip(), _yaml_value(rest), lineno, where)
    if not found_block:
        raise InputError(f"{where}: no 'transformation:' block (expected x, y, z, qx, qy, qz, qw)")
    missing = [k for k in _EASY_HANDEYE_TRANSFORM_KEYS if k not in entries]
    if missing:
        raise InputError(f"{where}: transformation has no {', '.join(missing)} (expected x, y, z, qx, qy, qz, qw)")
    numbers = {}
    for key in _EASY_HANDEYE_TRANSFORM_KEYS:
        value, lineno = entries[key]
        try:
            numbers[key] = float(value)
        except ValueError:
            raise InputError(f"{where}, line {lineno}: {key} is {value!r}, expected a number") from None
        if not math.isfinite(numbers[key]):
            raise InputError(f"{where}, line {lineno}: {key} is {value!r}, expected a finite number")
    if parent_frame is not None or child_frame is not None:
        _check_yaml_frames(_yaml_parameters(text, where), parent_frame, child_frame, where)
    return _transform_from_parts(
        [numbers[k] for k in ("x", "y", "z")], [numbers[k] for k in ("qx", "qy", "qz", "qw")], where
    )


def _yaml_parameters(text: str, where: str) -> dict[str, tuple[str, int]]:
    """The scalar entries of the top-level block-style ``parameters:`` mapping (empty if there is none)."""
    entries: dict[str, tuple[str, int]] = {}
    in_block = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        if raw[:1] not in (" ", "\t"):
            key, sep, _ = raw.partition(":")
            in_block = key.strip() == "parameters" and bool(sep)
            continue
        if in_block:
            key, sep, rest = raw.strip().partition(":")
            if sep:
                if key.strip() in entries:
                    raise InputError(f"{where}, line {lineno}: parameter {key.strip()!r} appears twice")
                entries[key.strip()] = (_yaml_value(rest), lineno)
    return entries


def _check_yaml_frames(
    params: dict[str, tuple[str, int]], parent_frame: str | None, child_frame: str | None, where: str
) -> None:
    eye_on_hand = params.get("eye_on_hand", ("", 0))[0].lower()
    calibration_type = params.get("calibration_type", ("", 0))[0].lower()
    if eye_on_hand in ("true", "yes", "on") or calibration_type == "eye_in_hand":
        parent_key = "robot_effector_frame"
    elif eye_on_hand in ("false", "no", "off") or calibration_type == "eye_on_base":
        parent_key = "robot_base_frame"
    else:
        parent_key = None
    checks = [("tracking_base_frame", child_frame)]
    if parent_frame is not None:
        if parent_key is None:
            raise InputError(
                f"{where}: cannot tell the parent frame: parameters has no eye_on_hand (true/false) "
                "or calibration_type (eye_in_hand/eye_on_base)"
            )
        checks.insert(0, (parent_key, parent_frame))
    for key, expected in checks:
        if expected is None:
            continue
        found = params.get(key, (None, 0))[0]
        if found != expected:
            raise InputError(f"{where}: parameters.{key} is {found!r}, expected {expected!r}")


def _add_entry(entries: dict[str, tuple[str, int]], key: str, value: str, lineno: int, where: str) -> None:
    if key in entries:
        raise InputError(f"{where}, line {lineno}: transformation entry {key!r} appears twice")
    entries[key] = (value, lineno)
