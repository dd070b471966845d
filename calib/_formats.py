"""Writers (and readers) of a calibration in the formats robotics tools take.

The calibration is ``base_from_camera`` (4x4): it maps camera optical-frame
coordinates (x right, y down, z forward) to robot base coordinates, i.e. it is
the pose of the camera frame (the tf *child*) in the base frame (the tf *parent*).
Every format here is in ROS units: metres and radians. (The project's own matrix
file, :func:`calib._io.write_matrix`, is in millimetres.)

- ``write_transform_json``: a ``geometry_msgs/TransformStamped``-shaped JSON with
  the ``ros2 run tf2_ros static_transform_publisher`` command line;
- ``write_easy_handeye_yaml``: the calibration file of easy_handeye (ROS 1),
  ``~/.ros/easy_handeye/<namespace>.yaml``, loadable by its ``publish.launch``;
- ``write_urdf_snippet``: a fixed ``<joint>`` to paste into a URDF or xacro.

Every writer writes a temporary file beside the target and renames it, so a
failed write leaves no partial file and never truncates an existing one.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from ._errors import InputError
from ._io import atomic_write
from ._rotations import matrix_from_quat_xyzw, quat_xyzw_from_matrix, rpy_from_matrix

__all__ = [
    "transform_json_dict",
    "write_transform_json",
    "read_transform_json",
    "static_transform_publisher_command",
    "easy_handeye_yaml",
    "write_easy_handeye_yaml",
    "read_easy_handeye_yaml",
    "urdf_origin_snippet",
    "write_urdf_snippet",
]

_OPTICAL_FRAME_NOTE = "camera optical frame: x right, y down, z forward"
_TRANSLATION_DECIMALS = 12  # metres: 1 pm, well below the 1 nm the files promise
_ROTATION_DECIMALS = 15  # quaternion components and radians: 1e-15
_QUAT_NORM_TOL = 1e-3  # a file's quaternion is normalised if its norm is this close to 1
_NAME_RE = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_./-]*$")
_EASY_HANDEYE_TRANSFORM_KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")


# --- shared helpers -----------------------------------------------------------------------------


def _check_name(name: str, what: str) -> str:
    """A tf frame / URDF link or joint name: safe unquoted in YAML, XML and a shell command line."""
    if not isinstance(name, str) or not _NAME_RE.match(name) or "--" in name:
        raise InputError(
            f"{what} {name!r}: expected a ROS frame name of letters, digits and _ . / - "
            "(no spaces, quotes or '--')"
        )
    return name


def _check_transform(base_from_camera: np.ndarray) -> np.ndarray:
    """Validate a 4x4 rigid transform (metres) and return it as a float array."""
    try:
        m = np.asarray(base_from_camera, dtype=float)
    except (TypeError, ValueError):
        raise InputError("base_from_camera: expected a 4x4 array of numbers") from None
    if m.shape != (4, 4):
        raise InputError(f"base_from_camera: expected shape (4, 4), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError("base_from_camera: expected finite numbers, got NaN or infinity")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise InputError(f"base_from_camera: last row is {m[3].tolist()}, expected [0, 0, 0, 1]")
    return m


def _pose_parts(base_from_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation_m (3,), quat_xyzw (4,), rpy_rad (3,)) of a validated transform."""
    m = _check_transform(base_from_camera)
    try:
        quat = quat_xyzw_from_matrix(m[:3, :3])
        rpy = rpy_from_matrix(m[:3, :3])
    except ValueError as exc:
        raise InputError(f"base_from_camera: the upper-left 3x3 is not a rotation ({exc})") from None
    return m[:3, 3] + 0.0, quat, rpy


def _fmt(value: float, decimals: int) -> str:
    """Fixed-point text with trailing zeros dropped (``0.25``, ``-1.0``); never ``1e-05`` or ``-0.0``."""
    text = f"{float(value) + 0.0:.{decimals}f}".rstrip("0")
    if text.endswith("."):
        text += "0"
    return "0.0" if text in ("-0.0", "0.0") else text


def _fmt_m(value: float) -> str:
    return _fmt(value, _TRANSLATION_DECIMALS)


def _fmt_rad(value: float) -> str:
    return _fmt(value, _ROTATION_DECIMALS)


def _transform_from_parts(translation_m: list[float], quat_xyzw: list[float], where: str) -> np.ndarray:
    quat = np.asarray(quat_xyzw, float)
    norm = float(np.linalg.norm(quat))
    if not abs(norm - 1.0) <= _QUAT_NORM_TOL:
        raise InputError(f"{where}: quaternion {quat.tolist()} has norm {norm:.6g}, expected a unit quaternion")
    out = np.eye(4)
    out[:3, :3] = matrix_from_quat_xyzw(quat)
    out[:3, 3] = translation_m
    return out


def _write_text(path: str | Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _read_text(path: str | Path, what: str) -> str:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} {path}: file not found")
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a file")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path}: cannot be read as text ({exc.__class__.__name__})") from None


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


# --- tf2 JSON -----------------------------------------------------------------------------------


def static_transform_publisher_command(
    base_from_camera: np.ndarray, *, parent_frame: str = "base", child_frame: str = "camera_optical"
) -> str:
    """The ROS 2 command line that publishes the calibration on ``/tf_static``.

    Parameters
    ----------
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame : str
        tf frame names (``--frame-id``, ``--child-frame-id``).

    Returns
    -------
    str
        ``ros2 run tf2_ros static_transform_publisher --x .. --y .. --z .. --qx .. --qy ..
        --qz .. --qw .. --frame-id <parent> --child-frame-id <child>`` (metres, unit quaternion).
    """
    translation, quat, _ = _pose_parts(base_from_camera)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    args = [f"--{k} {_fmt_m(v)}" for k, v in zip("xyz", translation)]
    args += [f"--q{k} {_fmt_rad(v)}" for k, v in zip("xyzw", quat)]
    args += [f"--frame-id {parent_frame}", f"--child-frame-id {child_frame}"]
    return "ros2 run tf2_ros static_transform_publisher " + " ".join(args)


def transform_json_dict(
    base_from_camera: np.ndarray, *, parent_frame: str = "base", child_frame: str = "camera_optical"
) -> dict:
    """The calibration as a ``geometry_msgs/TransformStamped``-shaped dictionary.

    Parameters
    ----------
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame`` (maps child coordinates to
        parent coordinates); translation in metres.
    parent_frame : str
        ``header.frame_id``, the robot base frame.
    child_frame : str
        ``child_frame_id``, the camera optical frame (x right, y down, z forward).

    Returns
    -------
    dict
        ``header.frame_id``, ``child_frame_id``, ``transform.translation.{x,y,z}``
        (metres) and ``transform.rotation.{x,y,z,w}`` as tf2 takes them, plus the
        same numbers as lists (``translation_m``, ``quaternion_xyzw``, ``rpy_rad``:
        URDF fixed-axis roll, pitch, yaw in radians), ``units``, and the
        ``static_transform_publisher`` command line.

    Raises
    ------
    InputError
        If the transform is not a finite rigid 4x4 or a frame name is not a plain ROS name.
    """
    translation, quat, rpy = _pose_parts(base_from_camera)
    command = static_transform_publisher_command(base_from_camera, parent_frame=parent_frame, child_frame=child_frame)
    t, q = [float(v) for v in translation], [float(v) for v in quat]
    return {
        "description": (
            f"{parent_frame}_from_{child_frame}: pose of {child_frame} in {parent_frame}, mapping {child_frame} "
            f"coordinates to {parent_frame} coordinates ({child_frame} is the {_OPTICAL_FRAME_NOTE})"
        ),
        "header": {"frame_id": parent_frame},
        "child_frame_id": child_frame,
        "transform": {
            "translation": dict(zip("xyz", t)),
            "rotation": dict(zip("xyzw", q)),
        },
        "translation_m": t,
        "quaternion_xyzw": q,
        "rpy_rad": [float(v) for v in rpy],
        "units": {
            "translation": "m",
            "rotation": "quaternion xyzw",
            "rpy": "rad, fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll)",
        },
        "static_transform_publisher": command,
    }


def write_transform_json(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    extra: dict | None = None,
) -> None:
    """Write :func:`transform_json_dict` as JSON, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame : str
        tf frame names (the child is the camera optical frame: x right, y down, z forward).
    extra : dict, optional
        More JSON-serialisable top-level entries (residuals, date, ...); they may
        not replace the transform's own keys.

    Raises
    ------
    InputError
        Bad transform or frame name, an ``extra`` key that clashes or is not
        serialisable, or a missing output folder. Nothing is written then.
    """
    obj = transform_json_dict(base_from_camera, parent_frame=parent_frame, child_frame=child_frame)
    if extra:
        clash = sorted(set(extra) & set(obj))
        if clash:
            raise InputError(f"extra: keys {clash} would replace the transform's own entries; rename them")
        obj.update(extra)
    try:
        text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise InputError(f"extra: not serialisable as JSON ({exc})") from None
    _write_text(path, text)


def read_transform_json(path: str | Path) -> np.ndarray:
    """Read back :func:`write_transform_json`'s file (or any TransformStamped-shaped JSON).

    Parameters
    ----------
    path : str or Path
        JSON file with ``transform.translation.{x,y,z}`` (metres) and
        ``transform.rotation.{x,y,z,w}``, or else ``translation_m`` and ``quaternion_xyzw``.

    Returns
    -------
    (4, 4) float array
        ``parent_from_child`` (``base_from_camera``), translation in metres.

    Raises
    ------
    InputError
        Missing file, invalid JSON, missing or non-numeric entries, or a
        quaternion whose norm is not 1 within 1e-3.
    """
    text = _read_text(path, "transform JSON")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"transform JSON {path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(obj, dict):
        raise InputError(f"transform JSON {path}: expected a JSON object at the top level")
    where = f"transform JSON {path}"
    tf = obj.get("transform")
    if isinstance(tf, dict) and isinstance(tf.get("translation"), dict) and isinstance(tf.get("rotation"), dict):
        try:
            translation = [_number(tf["translation"][k], f"{where}, transform.translation.{k}") for k in "xyz"]
            quat = [_number(tf["rotation"][k], f"{where}, transform.rotation.{k}") for k in "xyzw"]
        except KeyError as exc:
            raise InputError(f"{where}: transform has no {exc.args[0]!r} entry") from None
    elif isinstance(obj.get("translation_m"), list) and isinstance(obj.get("quaternion_xyzw"), list):
        if len(obj["translation_m"]) != 3 or len(obj["quaternion_xyzw"]) != 4:
            raise InputError(f"{where}: expected translation_m of 3 and quaternion_xyzw of 4 numbers")
        translation = [_number(v, f"{where}, translation_m") for v in obj["translation_m"]]
        quat = [_number(v, f"{where}, quaternion_xyzw") for v in obj["quaternion_xyzw"]]
    else:
        raise InputError(
            f"{where}: expected transform.translation.{{x,y,z}} and transform.rotation.{{x,y,z,w}} "
            "(or translation_m and quaternion_xyzw)"
        )
    return _transform_from_parts(translation, quat, where)


# --- easy_handeye YAML --------------------------------------------------------------------------


def _yaml_str(value: str) -> str:
    """A YAML scalar string: bare when plain, else single-quoted (``''`` for the empty string)."""
    if re.fullmatch(r"[A-Za-z_/][A-Za-z0-9_./-]*", value) and value.lower() not in (
        "true", "false", "yes", "no", "on", "off", "null", "y", "n",
    ):
        return value
    return "'" + value.replace("'", "''") + "'"


def easy_handeye_yaml(
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    eye_on_hand: bool = False,
    namespace: str = "cubecal_eye_on_base",
) -> str:
    """The calibration as the text of an easy_handeye (ROS 1) calibration file.

    Parameters
    ----------
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame : str
        ``robot_base_frame`` (eye on base) or ``robot_effector_frame`` (eye on hand):
        the tf parent that easy_handeye's publisher uses.
    child_frame : str
        ``tracking_base_frame``, the camera optical frame (x right, y down, z forward).
    eye_on_hand : bool
        False for a fixed camera (eye on base, eye-to-hand).
    namespace : str
        easy_handeye's calibration name; its publisher looks for
        ``~/.ros/easy_handeye/<namespace>.yaml``.

    Returns
    -------
    str
        ``#`` header naming frames and units, then ``parameters:`` (keys as
        easy_handeye writes them, sorted; the robot frame not used and
        ``tracking_marker_frame`` are ``''``) and ``transformation:`` with
        ``qw qx qy qz`` (unit quaternion) and ``x y z`` (metres).
    """
    translation, quat, _ = _pose_parts(base_from_camera)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    _check_name(namespace, "namespace")
    mode = "eye on hand" if eye_on_hand else "eye on base"
    params = {
        "eye_on_hand": "true" if eye_on_hand else "false",
        "move_group": "manipulator",
        "move_group_namespace": "/",
        "namespace": _yaml_str("/" + namespace.strip("/") + "/"),
        "robot_base_frame": _yaml_str("" if eye_on_hand else parent_frame),
        "robot_effector_frame": _yaml_str(parent_frame if eye_on_hand else ""),
        "tracking_base_frame": _yaml_str(child_frame),
        "tracking_marker_frame": "''",
    }
    values = dict(zip(("x", "y", "z"), (_fmt_m(v) for v in translation)))
    values.update(zip(("qx", "qy", "qz", "qw"), (_fmt_rad(v) for v in quat)))
    lines = [
        f"# easy_handeye calibration written by cubecal ({mode})",
        f"# transformation: pose of {child_frame} (tracking_base_frame) in {parent_frame}, "
        f"i.e. {parent_frame}_from_{child_frame}",
        f"# {child_frame} is the {_OPTICAL_FRAME_NOTE}",
        "# units: x y z in metres (m); qx qy qz qw a unit quaternion",
        "parameters:",
        *(f"  {k}: {v}" for k, v in params.items()),
        "transformation:",
        *(f"  {k}: {values[k]}" for k in ("qw", "qx", "qy", "qz", "x", "y", "z")),
    ]
    return "\n".join(lines) + "\n"


def write_easy_handeye_yaml(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    eye_on_hand: bool = False,
    namespace: str | None = None,
) -> None:
    """Write :func:`easy_handeye_yaml` to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist. For easy_handeye's publisher, name it
        ``~/.ros/easy_handeye/<namespace>.yaml`` (or pass it as ``calibration_file``).
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame, eye_on_hand
        As in :func:`easy_handeye_yaml`.
    namespace : str, optional
        Defaults to the file name without its suffix.

    Raises
    ------
    InputError
        Bad transform or frame name, or a missing output folder. Nothing is written then.
    """
    text = easy_handeye_yaml(
        base_from_camera,
        parent_frame=parent_frame,
        child_frame=child_frame,
        eye_on_hand=eye_on_hand,
        namespace=Path(path).stem if namespace is None else namespace,
    )
    _write_text(path, text)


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


def read_easy_handeye_yaml(path: str | Path) -> np.ndarray:
    """Read the transformation of an easy_handeye (or easy_handeye2) calibration file.

    A line parser for the block style that easy_handeye writes (and
    :func:`write_easy_handeye_yaml` writes): a top-level ``transformation:`` whose
    indented entries are ``x y z`` (metres) and ``qx qy qz qw``. The flow style
    ``transformation: {x: 0.1, ...}`` on one line is accepted too.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    (4, 4) float array
        ``parent_from_child``: ``robot_base_frame_from_tracking_base_frame`` (eye on
        base) or ``robot_effector_frame_from_tracking_base_frame`` (eye on hand),
        translation in metres.

    Raises
    ------
    InputError
        Missing file, no ``transformation:`` block, a missing, repeated or
        non-numeric entry, or a quaternion whose norm is not 1 within 1e-3.
    """
    text = _read_text(path, "easy_handeye YAML")
    where = f"easy_handeye YAML {path}"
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
    return _transform_from_parts(
        [numbers[k] for k in ("x", "y", "z")], [numbers[k] for k in ("qx", "qy", "qz", "qw")], where
    )


def _add_entry(entries: dict[str, tuple[str, int]], key: str, value: str, lineno: int, where: str) -> None:
    if key in entries:
        raise InputError(f"{where}, line {lineno}: transformation entry {key!r} appears twice")
    entries[key] = (value, lineno)


# --- URDF ---------------------------------------------------------------------------------------


def urdf_origin_snippet(
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    joint_name: str = "base_to_camera_optical",
) -> str:
    """A fixed URDF joint placing ``child_frame`` in ``parent_frame``.

    Parameters
    ----------
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame : str
        URDF link names (the child is the camera optical frame: x right, y down,
        z forward).
    joint_name : str
        The joint's name.

    Returns
    -------
    str
        An XML comment naming the frames and units, then ``<joint name=..
        type="fixed">`` with ``<parent link/>``, ``<child link/>`` and ``<origin
        xyz="x y z" rpy="roll pitch yaw"/>``: metres, and radians about the fixed
        x, y, z axes, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` as URDF defines.
    """
    translation, _, rpy = _pose_parts(base_from_camera)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    _check_name(joint_name, "joint_name")
    xyz = " ".join(_fmt_m(v) for v in translation)
    rpy_text = " ".join(_fmt_rad(v) for v in rpy)
    return (
        f"<!-- cubecal calibration: pose of {child_frame} in {parent_frame} ({parent_frame}_from_{child_frame}).\n"
        f"     {child_frame} is the {_OPTICAL_FRAME_NOTE}.\n"
        "     origin xyz in metres; rpy in radians, fixed-axis roll (x), pitch (y), yaw (z):\n"
        "     R = Rz(yaw) Ry(pitch) Rx(roll), as URDF defines. -->\n"
        f'<joint name="{joint_name}" type="fixed">\n'
        f'  <parent link="{parent_frame}"/>\n'
        f'  <child link="{child_frame}"/>\n'
        f'  <origin xyz="{xyz}" rpy="{rpy_text}"/>\n'
        "</joint>\n"
    )


def write_urdf_snippet(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    joint_name: str = "base_to_camera_optical",
) -> None:
    """Write :func:`urdf_origin_snippet` to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame : str
        URDF link names (the child is the camera optical frame: x right, y down,
        z forward).
    joint_name : str
        The joint's name.

    Raises
    ------
    InputError
        Bad transform or name, or a missing output folder. Nothing is written then.
    """
    text = urdf_origin_snippet(base_from_camera, parent_frame=parent_frame, child_frame=child_frame, joint_name=joint_name)
    _write_text(path, text)
