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

The camera rides the forearm (the link before the wrist: ``link_3`` on the LR Mate,
``forearm_link`` on a UR), so ``base_from_camera`` holds at the capture pose only.
These base-parented files say so in their own text (unless ``capture_pose_only=False``,
for a camera truly fixed in the cell). When the capture joints are known, the
calibration gives ``mount_from_camera`` (4x4: the camera optical frame in the mount
link's frame, constant for all joint angles), and the mount-parented writers put
it where it belongs, parented to the mount link:

- ``write_mount_transform_json``: TransformStamped JSON from the mount link, with the
  static publisher command (robot_state_publisher moves the mount link);
- ``write_mount_easy_handeye_yaml``: easy_handeye file, eye on hand with the mount
  link as ``robot_effector_frame``;
- ``write_mount_urdf_snippet``: the ``<joint>`` that *replaces* the robot's nominal
  joint of the camera frame; :func:`replace_urdf_joint` splices it into a URDF.

Every file says what it holds, as the matrix files do (:mod:`calib._matrices`): its kind
(``base_from_camera`` or ``mount_from_camera``), its frames (child -> parent), its units and
what wrote it (JSON keys ``kind``, ``frames``, ``units``, ``written_by``; ``# kind:`` ... comment
lines in the YAML, lines of the URDF's comment). ``read_transform_json`` and
``read_easy_handeye_yaml`` take ``kind=`` and refuse a file that states another.

Every writer writes a temporary file beside the target and renames it, so a
failed write leaves no partial file and never truncates an existing one.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.sax.saxutils import unescape

import numpy as np

from ..errors import InputError
from ..io._clouds import atomic_write
from ..io._matrices import PYTHON_PROGRAM, frames_line, kind_refusal, written_by
from ..geometry._rotations import matrix_from_quat_xyzw, quat_xyzw_from_matrix, rpy_from_matrix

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
    "mount_transform_json_dict",
    "write_mount_transform_json",
    "mount_easy_handeye_yaml",
    "write_mount_easy_handeye_yaml",
    "mount_urdf_joint_snippet",
    "write_mount_urdf_snippet",
    "replace_urdf_joint",
]

_OPTICAL_FRAME_NOTE = "camera optical frame: x right, y down, z forward"
_TRANSLATION_DECIMALS = 12  # metres: 1 pm, well below the 1 nm the files promise
_ROTATION_DECIMALS = 15  # quaternion components and radians: 1e-15
_QUAT_NORM_TOL = 1e-3  # a file's quaternion is normalised if its norm is this close to 1
_NAME_RE = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_./-]*$")
_EASY_HANDEYE_TRANSFORM_KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")
_KIND_COMMENT_RE = re.compile(r"^#\s*kind\s*:\s*(\S+)\s*$")

#: What every capture-pose-only (base-parented) file says, as lines to wrap into its comments.
#: XML comments may not contain "--", so the URDF text spells the command's options out (see _CAPTURE_POSE_URDF).
_CAPTURE_POSE_LINES = (
    "VALID AT THE CAPTURE POSE ONLY: the camera rides the forearm (the link before the wrist),",
    "so it moves with the arm's joints; this base-parented transform holds only while the arm",
    "stands at the joint angles of the capture. Do not publish it as a static transform while",
    "the arm moves. For the transform that holds at every pose (mount_from_camera, parented to",
    "the mount link), run: cubecal calibrate --robot NAME --joints J1,...,J6",
    "(NAME the robot or its URDF, J1..J6 the capture pose's joint angles in degrees as the controller shows them).",
)
_CAPTURE_POSE_WARNING = " ".join(_CAPTURE_POSE_LINES)
_CAPTURE_POSE_URDF = (
    "VALID AT THE CAPTURE POSE ONLY: the camera rides the forearm (the link before the wrist),",
    "so it moves with the arm's joints; this base-parented joint holds only while the arm stands",
    "at the joint angles of the capture. If the robot's URDF already has this child link (as",
    "cubecal's robots do, on the forearm), pasting this joint gives that link two parents.",
    "For the joint that holds at every pose (mount_from_camera, parented to the mount link),",
    "run cubecal calibrate with the options robot NAME and joints J1,...,J6 (NAME the robot,",
    "J1..J6 the capture pose's joint angles; each option takes two leading hyphens, which an",
    "XML comment cannot contain).",
)


# --- shared helpers -----------------------------------------------------------------------------


def _check_name(name: str, what: str) -> str:
    """A tf frame / URDF link or joint name: safe unquoted in YAML, XML and a shell command line."""
    if not isinstance(name, str) or not _NAME_RE.match(name) or "--" in name:
        raise InputError(
            f"{what} {name!r}: expected a ROS frame name of letters, digits and _ . / - "
            "(no spaces, quotes or '--')"
        )
    return name


def _check_transform(base_from_camera: np.ndarray, what: str = "base_from_camera") -> np.ndarray:
    """Validate a 4x4 rigid transform (metres) and return it as a float array; ``what`` names it in errors."""
    try:
        m = np.asarray(base_from_camera, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a 4x4 array of numbers") from None
    if m.shape != (4, 4):
        raise InputError(f"{what}: expected shape (4, 4), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError(f"{what}: expected finite numbers, got NaN or infinity")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise InputError(f"{what}: last row is {m[3].tolist()}, expected [0, 0, 0, 1]")
    return m


def _pose_parts(base_from_camera: np.ndarray, what: str = "base_from_camera") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation_m (3,), quat_xyzw (4,), rpy_rad (3,)) of a validated transform."""
    m = _check_transform(base_from_camera, what)
    try:
        quat = quat_xyzw_from_matrix(m[:3, :3])
        rpy = rpy_from_matrix(m[:3, :3])
    except ValueError as exc:
        raise InputError(f"{what}: the upper-left 3x3 is not a rotation ({exc})") from None
    return m[:3, 3] + 0.0, quat, rpy


def _check_mount_names(mount_link: str, child_frame: str, replaces_joint: str | None) -> None:
    """The names of a mount-parented calibration: plain ROS names, and the mount is not the camera."""
    _check_name(mount_link, "mount_link")
    _check_name(child_frame, "child_frame")
    if replaces_joint is not None:
        _check_name(replaces_joint, "replaces_joint")
    if mount_link == child_frame:
        raise InputError(f"mount_link {mount_link!r} is the child_frame too; expected the arm link that carries the camera")


def _kind_lines(kind: str, parent_frame: str, child_frame: str, program: str) -> list[str]:
    """What every exported file says of itself, as ``key: value`` lines: its kind, frames (child -> parent) and writer."""
    return [f"kind: {kind}", f"frames: {frames_line(kind, child_frame, parent_frame)}", f"written by: {written_by(program)}"]


def _refuse_kind(where: str, got: str | None, kind: str | None) -> None:
    if kind is not None:
        message = kind_refusal(where, got, kind, commands=False)
        if message:
            raise InputError(message)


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
        Pose of ``child_frame`` in ``parent_frame``; translation in metres. (For a
        mount-parented calibration, pass ``mount_from_camera`` and the mount link as
        ``parent_frame``.)
    parent_frame, child_frame : str
        tf frame names (``--frame-id``, ``--child-frame-id``).

    Returns
    -------
    str
        ``ros2 run tf2_ros static_transform_publisher --x .. --y .. --z .. --qx .. --qy ..
        --qz .. --qw .. --frame-id <parent> --child-frame-id <child>`` (metres, unit quaternion).
    """
    return _static_command(base_from_camera, parent_frame, child_frame, "base_from_camera")


def _static_command(parent_from_child: np.ndarray, parent_frame: str, child_frame: str, what: str) -> str:
    translation, quat, _ = _pose_parts(parent_from_child, what)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    args = [f"--{k} {_fmt_m(v)}" for k, v in zip("xyz", translation)]
    args += [f"--q{k} {_fmt_rad(v)}" for k, v in zip("xyzw", quat)]
    args += [f"--frame-id {parent_frame}", f"--child-frame-id {child_frame}"]
    return "ros2 run tf2_ros static_transform_publisher " + " ".join(args)


def _json_core(parent_from_child: np.ndarray, parent_frame: str, child_frame: str, what: str, program: str) -> dict:
    """The TransformStamped-shaped entries shared by the base- and mount-parented JSON; ``what`` is the kind."""
    translation, quat, rpy = _pose_parts(parent_from_child, what)
    command = _static_command(parent_from_child, parent_frame, child_frame, what)
    t, q = [float(v) for v in translation], [float(v) for v in quat]
    facts = dict(line.split(": ", 1) for line in _kind_lines(what, parent_frame, child_frame, program))
    return {
        "kind": facts["kind"],
        "frames": facts["frames"],
        "written_by": facts["written by"],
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


def transform_json_dict(
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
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
    capture_pose_only : bool
        True (default): the camera rides the arm (cubecal's forearm camera), so the
        transform holds at the capture pose only; the dictionary says so
        (``valid_at_capture_pose_only: true`` and a ``warning`` that names the
        command giving the mount-parented calibration). False: a camera fixed in
        the cell; ``valid_at_capture_pose_only: false`` and no warning.
    program : str
        What writes it, for ``written_by`` (``cubecal calibrate``; the version is added).

    Returns
    -------
    dict
        ``kind`` (``base_from_camera``), ``frames`` (``camera_optical (x right, y down, z forward) -> base``),
        ``written_by``, ``header.frame_id``, ``child_frame_id``, ``transform.translation.{x,y,z}``
        (metres) and ``transform.rotation.{x,y,z,w}`` as tf2 takes them, plus the
        same numbers as lists (``translation_m``, ``quaternion_xyzw``, ``rpy_rad``:
        URDF fixed-axis roll, pitch, yaw in radians), ``units``, the
        ``static_transform_publisher`` command line, ``valid_at_capture_pose_only``
        and (if so) ``warning``.

    Raises
    ------
    InputError
        If the transform is not a finite rigid 4x4 or a frame name is not a plain ROS name.
    """
    obj = _json_core(base_from_camera, parent_frame, child_frame, "base_from_camera", program)
    obj["valid_at_capture_pose_only"] = bool(capture_pose_only)
    if capture_pose_only:
        obj["warning"] = _CAPTURE_POSE_WARNING
    return obj


def _write_json_obj(path: str | Path, obj: dict, extra: dict | None) -> None:
    if extra:
        clash = sorted(set(extra) & set(obj))
        if clash:
            raise InputError(f"extra: keys {clash} would replace the transform's own entries; rename them")
        obj = {**obj, **extra}
    try:
        text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise InputError(f"extra: not serialisable as JSON ({exc})") from None
    _write_text(path, text)


def write_transform_json(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    extra: dict | None = None,
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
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
    capture_pose_only : bool
        As in :func:`transform_json_dict` (default True: the file warns that the
        transform holds at the capture pose only).
    program : str
        What writes it, for ``written_by``.

    Raises
    ------
    InputError
        Bad transform or frame name, an ``extra`` key that clashes or is not
        serialisable, or a missing output folder. Nothing is written then.
    """
    obj = transform_json_dict(
        base_from_camera, parent_frame=parent_frame, child_frame=child_frame, capture_pose_only=capture_pose_only, program=program
    )
    _write_json_obj(path, obj, extra)


def mount_transform_json_dict(
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
) -> dict:
    """The mount-parented calibration as a ``geometry_msgs/TransformStamped``-shaped dictionary.

    robot_state_publisher publishes ``mount_link`` from the joint states, so a
    static transform ``mount_link -> child_frame`` is right at every pose.

    Parameters
    ----------
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``mount_link`` (maps camera optical-frame
        coordinates to mount-link coordinates), constant for all joint angles;
        translation in metres.
    mount_link : str
        ``header.frame_id``: the arm link that carries the camera (``link_3`` on the
        LR Mate, ``forearm_link`` on a UR).
    child_frame : str
        ``child_frame_id``, the camera optical frame (x right, y down, z forward).
    replaces_joint : str, optional
        The robot URDF's nominal joint whose child is ``child_frame``
        (``camera_mount-camera_optical``); stated so that the user removes it, since
        tf would otherwise see two parents of ``child_frame``.
    program : str
        What writes it, for ``written_by``.

    Returns
    -------
    dict
        The entries of :func:`transform_json_dict` (``kind`` = ``mount_from_camera``, ``header.frame_id`` = ``mount_link``,
        the ``static_transform_publisher`` command from ``mount_link``), plus
        ``moves_with_joints: true``, ``mount_link``, ``valid_at_capture_pose_only:
        false``, ``replaces_urdf_joint`` (``None`` if not given) and ``usage``.

    Raises
    ------
    InputError
        If the transform is not a finite rigid 4x4, a name is not a plain ROS name,
        or ``mount_link`` equals ``child_frame``.
    """
    _check_mount_names(mount_link, child_frame, replaces_joint)
    obj = _json_core(mount_from_camera, mount_link, child_frame, "mount_from_camera", program)
    nominal = (
        f"the robot description's joint {replaces_joint!r}, which also gives {child_frame} a parent "
        "(cubecal's URDF joint of that name takes its place)"
        if replaces_joint else f"any other joint or static transform whose child is {child_frame}"
    )
    obj.update({
        "moves_with_joints": True,
        "mount_link": mount_link,
        "valid_at_capture_pose_only": False,
        "replaces_urdf_joint": replaces_joint,
        "usage": (
            f"{child_frame} rides {mount_link}, so it moves with the arm's joints; this transform is constant for all "
            f"joint angles. robot_state_publisher publishes {mount_link} from the joint states, so the static "
            f"transform {mount_link} -> {child_frame} (the static_transform_publisher command) is right at every pose. "
            f"First remove {nominal}: a frame has one parent."
        ),
    })
    return obj


def write_mount_transform_json(
    path: str | Path,
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str | None = None,
    extra: dict | None = None,
    program: str = PYTHON_PROGRAM,
) -> None:
    """Write :func:`mount_transform_json_dict` as JSON, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` (camera optical frame: x right, y down, z forward)
        in ``mount_link``, constant for all joint angles; translation in metres.
    mount_link, child_frame, replaces_joint
        As in :func:`mount_transform_json_dict`.
    extra : dict, optional
        More JSON-serialisable top-level entries; they may not replace the
        transform's own keys.
    program : str
        What writes it, for ``written_by``.

    Raises
    ------
    InputError
        Bad transform or name, an ``extra`` key that clashes or is not
        serialisable, or a missing output folder. Nothing is written then.
    """
    obj = mount_transform_json_dict(
        mount_from_camera, mount_link=mount_link, child_frame=child_frame, replaces_joint=replaces_joint, program=program
    )
    _write_json_obj(path, obj, extra)


def read_transform_json(
    path: str | Path, *, parent_frame: str | None = None, child_frame: str | None = None, kind: str | None = None
) -> np.ndarray:
    """Read back :func:`write_transform_json`'s or :func:`write_mount_transform_json`'s file.

    Any TransformStamped-shaped JSON is accepted.

    Parameters
    ----------
    path : str or Path
        JSON file with ``transform.translation.{x,y,z}`` (metres) and
        ``transform.rotation.{x,y,z,w}``, or else ``translation_m`` and ``quaternion_xyzw``.
    parent_frame, child_frame : str, optional
        If given, the file's ``header.frame_id`` (``child_frame_id``) must be this
        name: ``parent_frame="link_3"`` refuses a base-parented file where a
        mount-parented one is expected.
    kind : str, optional
        If given (``base_from_camera``, ``mount_from_camera``), a file whose ``kind``
        entry names another kind is refused; a file without one is not checked.

    Returns
    -------
    (4, 4) float array
        ``parent_from_child`` (``base_from_camera``, or ``mount_from_camera`` for a
        mount-parented file), translation in metres.

    Raises
    ------
    InputError
        Missing file, invalid JSON, missing or non-numeric entries, a quaternion
        whose norm is not 1 within 1e-3, frames other than those expected, or a
        file of another kind than ``kind``.
    """
    text = _read_text(path, "transform JSON")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"transform JSON {path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(obj, dict):
        raise InputError(f"transform JSON {path}: expected a JSON object at the top level")
    where = f"transform JSON {path}"
    _refuse_kind(where, obj["kind"] if isinstance(obj.get("kind"), str) else None, kind)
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
    header = obj.get("header")
    found = {
        "header.frame_id": header.get("frame_id") if isinstance(header, dict) else None,
        "child_frame_id": obj.get("child_frame_id"),
    }
    for key, expected in (("header.frame_id", parent_frame), ("child_frame_id", child_frame)):
        if expected is not None and found[key] != expected:
            raise InputError(f"{where}: {key} is {found[key]!r}, expected {expected!r}")
    return _transform_from_parts(translation, quat, where)


# --- easy_handeye YAML --------------------------------------------------------------------------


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


def easy_handeye_yaml(
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    eye_on_hand: bool = False,
    namespace: str = "cubecal_eye_on_base",
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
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
    capture_pose_only : bool
        True (default): the camera rides the forearm, so the transform holds at
        the capture pose only; a ``#`` comment block says so and names the command
        that gives the mount-parented calibration (see
        :func:`mount_easy_handeye_yaml`). False: no such comment.
    program : str
        What writes it, for the ``# written by:`` comment (``cubecal calibrate``).

    Returns
    -------
    str
        ``#`` header naming the kind (``# kind: base_from_camera``), frames, units and writer (and the
        capture-pose warning), then
        ``parameters:`` (keys as easy_handeye writes them, sorted; the robot frame
        not used and ``tracking_marker_frame`` are ``''``) and ``transformation:``
        with ``qw qx qy qz`` (unit quaternion) and ``x y z`` (metres).
    """
    translation, quat, _ = _pose_parts(base_from_camera)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    _check_name(namespace, "namespace")
    mode = "eye on hand" if eye_on_hand else "eye on base"
    params = _easy_handeye_params(
        eye_on_hand=eye_on_hand,
        base_frame="" if eye_on_hand else parent_frame,
        effector_frame=parent_frame if eye_on_hand else "",
        child_frame=child_frame,
        namespace=namespace,
    )
    comments = [
        f"easy_handeye calibration written by cubecal ({mode})",
        *_kind_lines("base_from_camera", parent_frame, child_frame, program),
        f"transformation: pose of {child_frame} (tracking_base_frame) in {parent_frame}, "
        f"i.e. {parent_frame}_from_{child_frame}",
        f"{child_frame} is the {_OPTICAL_FRAME_NOTE}",
        "units: x y z in metres (m); qx qy qz qw a unit quaternion",
    ]
    if capture_pose_only:
        comments += ["", *_CAPTURE_POSE_LINES]
    return _easy_handeye_text(translation, quat, comments, params)


def write_easy_handeye_yaml(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    eye_on_hand: bool = False,
    namespace: str | None = None,
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
) -> None:
    """Write :func:`easy_handeye_yaml` to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist. For easy_handeye's publisher, name it
        ``~/.ros/easy_handeye/<namespace>.yaml`` (or pass it as ``calibration_file``).
    base_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    parent_frame, child_frame, eye_on_hand, capture_pose_only, program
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
        capture_pose_only=capture_pose_only,
        program=program,
    )
    _write_text(path, text)


def mount_easy_handeye_yaml(
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str | None = None,
    namespace: str = "cubecal_eye_on_mount",
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> str:
    """The mount-parented calibration as the text of an easy_handeye (ROS 1) calibration file.

    A forearm camera is neither easy_handeye's eye-on-base (a camera fixed in the
    cell) nor its usual eye-on-hand (a camera on the flange). The file says
    ``eye_on_hand: true`` with ``robot_effector_frame: <mount_link>``: the
    eye-on-hand publisher publishes ``robot_effector_frame -> tracking_base_frame``,
    which with the mount link as effector is exactly ``mount_from_camera``. A
    comment block explains this.

    Parameters
    ----------
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``mount_link``, constant for all joint angles;
        translation in metres.
    mount_link : str
        ``robot_effector_frame``: the arm link that carries the camera (``link_3``,
        ``forearm_link``).
    child_frame : str
        ``tracking_base_frame``, the camera optical frame (x right, y down, z forward).
    replaces_joint : str, optional
        The robot URDF's nominal joint whose child is ``child_frame``; the comment
        says to remove it.
    namespace : str
        easy_handeye's calibration name (``~/.ros/easy_handeye/<namespace>.yaml``).
    program : str
        What writes it, for the ``# written by:`` comment.
    note : str
        More comment lines (the calibration's provenance: how the capture joints were read).

    Returns
    -------
    str
        ``#`` comments (frames, units, why eye on hand with the mount link, ``note``), then
        ``parameters:`` (``eye_on_hand: true``, ``robot_base_frame: ''``,
        ``robot_effector_frame: <mount_link>``, ``tracking_base_frame:
        <child_frame>``, ...) and ``transformation:`` with ``qw qx qy qz`` (unit
        quaternion) and ``x y z`` (metres).

    Raises
    ------
    InputError
        If the transform is not a finite rigid 4x4, a name is not a plain ROS name,
        or ``mount_link`` equals ``child_frame``.
    """
    translation, quat, _ = _pose_parts(mount_from_camera, "mount_from_camera")
    _check_mount_names(mount_link, child_frame, replaces_joint)
    _check_name(namespace, "namespace")
    params = _easy_handeye_params(
        eye_on_hand=True, base_frame="", effector_frame=mount_link, child_frame=child_frame, namespace=namespace
    )
    nominal = (
        [f"  remove its joint {replaces_joint!r} (cubecal's URDF joint of that name takes its place)."]
        if replaces_joint else [f"  remove any other joint whose child is {child_frame}."]
    )
    comments = [
        f"easy_handeye calibration written by cubecal (camera on the arm link {mount_link}: eye on hand, "
        f"effector {mount_link})",
        *_kind_lines("mount_from_camera", mount_link, child_frame, program),
        f"transformation: pose of {child_frame} (tracking_base_frame) in {mount_link},",
        f"  i.e. {mount_link}_from_{child_frame} (mount_from_camera), constant for all joint angles:",
        f"  the camera rides {mount_link} and moves with the arm's joints.",
        "Neither easy_handeye mode fits a camera on the forearm as such: eye on base (eye_on_hand: false)",
        "  would publish a fixed robot_base_frame -> camera, which holds at one pose only, and eye on hand",
        "  usually means a camera on the flange. Here eye_on_hand: true with robot_effector_frame:",
        f"  {mount_link} makes easy_handeye's publisher publish {mount_link} -> {child_frame}, which is",
        f"  exactly this transform; robot_state_publisher moves {mount_link} with the joint states.",
        f"The robot description must not give {child_frame} another parent:",
        *nominal,
        f"{child_frame} is the {_OPTICAL_FRAME_NOTE}",
        "units: x y z in metres (m); qx qy qz qw a unit quaternion",
        *note.splitlines(),
    ]
    return _easy_handeye_text(translation, quat, comments, params)


def write_mount_easy_handeye_yaml(
    path: str | Path,
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str | None = None,
    namespace: str | None = None,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> None:
    """Write :func:`mount_easy_handeye_yaml` to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist (easy_handeye looks for
        ``~/.ros/easy_handeye/<namespace>.yaml``).
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` (camera optical frame: x right, y down, z forward)
        in ``mount_link``; translation in metres.
    mount_link, child_frame, replaces_joint, program
        As in :func:`mount_easy_handeye_yaml`.
    namespace : str, optional
        Defaults to the file name without its suffix.
    note : str
        More comment lines, as in :func:`mount_easy_handeye_yaml`.

    Raises
    ------
    InputError
        Bad transform or name, or a missing output folder. Nothing is written then.
    """
    text = mount_easy_handeye_yaml(
        mount_from_camera,
        mount_link=mount_link,
        child_frame=child_frame,
        replaces_joint=replaces_joint,
        namespace=Path(path).stem if namespace is None else namespace,
        program=program,
        note=note,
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


# --- URDF ---------------------------------------------------------------------------------------


_URDF_ORIGIN_NOTE = (
    "origin xyz in metres; rpy in radians, fixed-axis roll (x), pitch (y), yaw (z):",
    "R = Rz(yaw) Ry(pitch) Rx(roll), as URDF defines.",
)


def _xml_comment(lines: list[str] | tuple[str, ...]) -> str:
    """``<!-- first line`` / ``     next lines -->``; refuses text that an XML comment cannot hold."""
    body = "\n".join([lines[0], *(f"     {line}" if line else "" for line in lines[1:])])
    if "--" in body:
        raise InputError(f"URDF comment: a name makes the text contain '--', which an XML comment cannot hold: {body[:80]!r}")
    return f"<!-- {body} -->\n"


def _urdf_joint(joint_name: str, parent: str, child: str, translation: np.ndarray, rpy: np.ndarray) -> str:
    xyz = " ".join(_fmt_m(v) for v in translation)
    rpy_text = " ".join(_fmt_rad(v) for v in rpy)
    return (
        f'<joint name="{joint_name}" type="fixed">\n'
        f'  <parent link="{parent}"/>\n'
        f'  <child link="{child}"/>\n'
        f'  <origin xyz="{xyz}" rpy="{rpy_text}"/>\n'
        "</joint>\n"
    )


def urdf_origin_snippet(
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    joint_name: str = "base_to_camera_optical",
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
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
    capture_pose_only : bool
        True (default): the camera rides the forearm, so the joint holds at the
        capture pose only; the XML comment says so, that pasting it into a URDF
        that already has ``child_frame`` gives that link two parents, and how to
        get the mount-parented joint (:func:`mount_urdf_joint_snippet`). False: a
        camera fixed in the cell; no such warning.
    program : str
        What writes it, for the comment's ``written by:`` line (``cubecal calibrate``).

    Returns
    -------
    str
        An XML comment naming the kind (``kind: base_from_camera``), frames, units and writer (and the warning), then
        ``<joint name=.. type="fixed">`` with ``<parent link/>``, ``<child link/>``
        and ``<origin xyz="x y z" rpy="roll pitch yaw"/>``: metres, and radians about
        the fixed x, y, z axes, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` as URDF defines.
    """
    translation, _, rpy = _pose_parts(base_from_camera)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    _check_name(joint_name, "joint_name")
    lines = [
        f"cubecal calibration: pose of {child_frame} in {parent_frame} ({parent_frame}_from_{child_frame}).",
        *_kind_lines("base_from_camera", parent_frame, child_frame, program),
        f"{child_frame} is the {_OPTICAL_FRAME_NOTE}.",
        *_URDF_ORIGIN_NOTE,
    ]
    if capture_pose_only:
        lines += ["", *_CAPTURE_POSE_URDF]
    return _xml_comment(lines) + _urdf_joint(joint_name, parent_frame, child_frame, translation, rpy)


def write_urdf_snippet(
    path: str | Path,
    base_from_camera: np.ndarray,
    *,
    parent_frame: str = "base",
    child_frame: str = "camera_optical",
    joint_name: str = "base_to_camera_optical",
    capture_pose_only: bool = True,
    program: str = PYTHON_PROGRAM,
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
    capture_pose_only : bool
        As in :func:`urdf_origin_snippet` (default True: the comment warns that
        the joint holds at the capture pose only).
    program : str
        What writes it, for the comment's ``written by:`` line.

    Raises
    ------
    InputError
        Bad transform or name, or a missing output folder. Nothing is written then.
    """
    text = urdf_origin_snippet(
        base_from_camera, parent_frame=parent_frame, child_frame=child_frame, joint_name=joint_name,
        capture_pose_only=capture_pose_only, program=program,
    )
    _write_text(path, text)


def mount_urdf_joint_snippet(
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> str:
    """The fixed URDF joint that hangs ``child_frame`` off ``mount_link``, replacing the robot's nominal one.

    Its name is ``replaces_joint``, so that it takes the nominal joint's place: a
    link has one parent, so the nominal joint must go (:func:`replace_urdf_joint`
    does the swap).

    Parameters
    ----------
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` in ``mount_link``, constant for all joint angles;
        translation in metres.
    mount_link : str
        The ``<parent link>``: the arm link that carries the camera (``link_3``,
        ``forearm_link``).
    child_frame : str
        The ``<child link>``, the camera optical frame (x right, y down, z forward).
    replaces_joint : str
        The name of the robot URDF's nominal joint whose child is ``child_frame``
        (``camera_mount-camera_optical`` in cubecal's robots); the new joint's name.
    program : str
        What writes it, for the comment's ``written by:`` line.
    note : str
        More comment lines (the calibration's provenance: how the capture joints were read); no ``--``.

    Returns
    -------
    str
        An XML comment (the joint REPLACES the joint of that name, it moves with
        the arm's joints, frames and units), then ``<joint name=<replaces_joint>
        type="fixed">`` with ``<parent link=<mount_link>/>``, ``<child
        link=<child_frame>/>`` and ``<origin xyz="x y z" rpy="roll pitch yaw"/>``
        (metres; radians, ``R = Rz(yaw) Ry(pitch) Rx(roll)``).

    Raises
    ------
    InputError
        If the transform is not a finite rigid 4x4, a name is not a plain ROS name,
        or ``mount_link`` equals ``child_frame``.
    """
    translation, _, rpy = _pose_parts(mount_from_camera, "mount_from_camera")
    _check_mount_names(mount_link, child_frame, replaces_joint)
    lines = [
        f"cubecal calibration, mount-parented: pose of {child_frame} in {mount_link}",
        f"({mount_link}_from_{child_frame}, mount_from_camera), constant for all joint angles.",
        *_kind_lines("mount_from_camera", mount_link, child_frame, program),
        f"{child_frame} rides {mount_link}: it moves with the arm's joints, and robot_state_publisher",
        "places it from the joint states.",
        f'This joint REPLACES the joint named "{replaces_joint}" of the robot\'s URDF: delete that',
        "joint and put this one in its place (a link has exactly one parent), or let",
        "calib.replace_urdf_joint(urdf_text, this_snippet) do it.",
        f"{child_frame} is the {_OPTICAL_FRAME_NOTE}.",
        *_URDF_ORIGIN_NOTE,
        *note.splitlines(),
    ]
    return _xml_comment(lines) + _urdf_joint(replaces_joint, mount_link, child_frame, translation, rpy)


def write_mount_urdf_snippet(
    path: str | Path,
    mount_from_camera: np.ndarray,
    *,
    mount_link: str,
    child_frame: str = "camera_optical",
    replaces_joint: str,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> None:
    """Write :func:`mount_urdf_joint_snippet` to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    mount_from_camera : (4, 4) float array
        Pose of ``child_frame`` (camera optical frame: x right, y down, z forward)
        in ``mount_link``; translation in metres.
    mount_link, child_frame, replaces_joint, program, note
        As in :func:`mount_urdf_joint_snippet`.

    Raises
    ------
    InputError
        Bad transform or name, or a missing output folder. Nothing is written then.
    """
    text = mount_urdf_joint_snippet(
        mount_from_camera, mount_link=mount_link, child_frame=child_frame, replaces_joint=replaces_joint, program=program, note=note
    )
    _write_text(path, text)


# --- splicing a joint into a URDF ---------------------------------------------------------------

_XML_MASK_RE = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>|<!DOCTYPE[^>]*>", re.S)
_XML_TAG_RE = re.compile(
    r"<(/?)([A-Za-z_][\w:.-]*)((?:\s+[\w:.-]+\s*=\s*(?:\"[^\"]*\"|'[^']*'))*)\s*(/?)>"
)
_XML_NAME_ATTR_RE = re.compile(r"(?:^|\s)name\s*=\s*(?:\"([^\"]*)\"|'([^']*)')")


def _parse_xml(text: str, what: str) -> ET.Element:
    if not isinstance(text, str):
        raise InputError(f"{what}: expected XML text (str), got {type(text).__name__}")
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"{what}: not well-formed XML ({exc})") from None


def _joint_span(urdf_text: str, joint_name: str) -> tuple[int, int] | None:
    """(start, end) offsets of the ``<joint name=joint_name>`` element directly under the root, or None."""
    masked = _XML_MASK_RE.sub(lambda m: " " * len(m.group(0)), urdf_text)
    depth, start = 0, None
    for tag in _XML_TAG_RE.finditer(masked):
        closing, name, attrs, self_closing = tag.groups()
        if closing:
            depth -= 1
            if depth == 1 and start is not None and name == "joint":
                return start, tag.end()
            continue
        if depth == 1 and name == "joint" and start is None:
            found = _XML_NAME_ATTR_RE.search(attrs)
            value = found.group(1) if found and found.group(1) is not None else (found.group(2) if found else None)
            if value is not None and unescape(value, {"&quot;": '"', "&apos;": "'"}) == joint_name:
                if self_closing:
                    return tag.start(), tag.end()
                start = tag.start()
        if not self_closing:
            depth += 1
    return None


def replace_urdf_joint(urdf_text: str, joint_xml: str) -> str:
    """Splice a joint (e.g. :func:`mount_urdf_joint_snippet`) into a robot description, replacing its namesake.

    The robot's ``<joint>`` of the same name (a direct child of ``<robot>``) is
    replaced, text for text, by ``joint_xml`` (with its XML comment), indented as
    the old joint was; the rest of the file (comments, declaration, formatting)
    is kept as it is. The new joint must have the old joint's child, so that the
    child link keeps exactly one parent.

    Parameters
    ----------
    urdf_text : str
        The robot description (URDF XML, root ``<robot>``).
    joint_xml : str
        One ``<joint name=.. >`` element with ``<parent link/>`` and ``<child
        link/>``, optionally preceded by XML comments.

    Returns
    -------
    str
        ``urdf_text`` with the joint replaced; its kinematic tree is unchanged
        except for the replaced joint's parent and origin (metres, radians).

    Raises
    ------
    InputError
        If either text is not well-formed XML, the URDF's root is not ``<robot>``,
        ``joint_xml`` is not one ``<joint>`` with a name, parent and child, the
        URDF has no joint of that name (or several), that joint's child differs
        from the snippet's, the new parent link does not exist or hangs below
        the child (a loop), or the new child would have more than one parent.
    """
    joint = _parse_xml(joint_xml, "joint_xml")
    if joint.tag != "joint":
        raise InputError(f"joint_xml: expected a <joint> element, got <{joint.tag}>")
    name = joint.get("name")
    parent_el, child_el = joint.find("parent"), joint.find("child")
    if not name or parent_el is None or child_el is None or not parent_el.get("link") or not child_el.get("link"):
        raise InputError('joint_xml: expected <joint name=".."> with <parent link=".."/> and <child link=".."/>')
    parent, child = parent_el.get("link"), child_el.get("link")
    robot = _parse_xml(urdf_text, "urdf_text")
    if robot.tag != "robot":
        raise InputError(f"urdf_text: expected a <robot> root element, got <{robot.tag}>")
    joints = robot.findall("joint")
    same_name = [j for j in joints if j.get("name") == name]
    if not same_name:
        with_child = [j.get("name") for j in joints if (c := j.find("child")) is not None and c.get("link") == child]
        raise InputError(
            f"urdf_text: no joint named {name!r} to replace; the joints whose child is {child!r}: {with_child}"
        )
    if len(same_name) > 1:
        raise InputError(f"urdf_text: {len(same_name)} joints are named {name!r}; expected one")
    old_child_el = same_name[0].find("child")
    old_child = None if old_child_el is None else old_child_el.get("link")
    if old_child != child:
        raise InputError(
            f"urdf_text: joint {name!r} has child {old_child!r}, the new joint has child {child!r}; "
            "expected the same child (the new joint replaces that one)"
        )
    links = {link.get("name") for link in robot.findall("link")}
    if parent not in links:
        raise InputError(f"joint_xml: parent link {parent!r} is not a link of the robot")
    children: dict[str, list[str]] = {}
    for j in joints:
        if j is not same_name[0] and j.find("parent") is not None and j.find("child") is not None:
            children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    below, stack = set(), [child]
    while stack:
        link = stack.pop()
        if link not in below:
            below.add(link)
            stack.extend(children.get(link, []))
    if parent in below:
        raise InputError(f"joint_xml: parent link {parent!r} hangs below the child {child!r}; the tree would loop")
    span = _joint_span(urdf_text, name)
    if span is None:
        raise InputError(f"urdf_text: cannot locate the text of joint {name!r} (unusual XML syntax?)")
    start, end = span
    line_start = urdf_text.rfind("\n", 0, start) + 1
    indent = urdf_text[line_start:start] if not urdf_text[line_start:start].strip() else ""
    snippet = joint_xml.strip().replace("\r\n", "\n").split("\n")
    out = urdf_text[:start] + ("\n" + indent).join(snippet) + urdf_text[end:]
    spliced = _parse_xml(out, "the spliced URDF")
    parents = [j for j in spliced.findall("joint") if (c := j.find("child")) is not None and c.get("link") == child]
    if len(parents) != 1:
        raise InputError(f"urdf_text: link {child!r} would have {len(parents)} parent joints; expected one")
    return out
