"""Writers (and readers) of a calibration in the formats robotics tools take.

The calibration is ``base_from_camera`` (4x4): it maps camera optical-frame
coordinates (x right, y down, z forward) to robot base coordinates, i.e. it is
the pose of the camera frame (the tf *child*) in the base frame (the tf *parent*).
Every format here is in ROS units: metres and radians. (The project's own matrix
file, :func:`calib.write_matrix`, is in millimetres.)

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

Every file says what it holds, as the matrix files do (:mod:`calib.io`): its kind
(``base_from_camera`` or ``mount_from_camera``), its frames (child -> parent), its units and
what wrote it (JSON keys ``kind``, ``frames``, ``units``, ``written_by``; ``# kind:`` ... comment
lines in the YAML, lines of the URDF's comment). ``read_transform_json`` and
``read_easy_handeye_yaml`` take ``kind=`` and refuse a file that states another.

Every writer writes a temporary file beside the target and renames it, so a
failed write leaves no partial file and never truncates an existing one.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import check_rigid, matrix_from_quat_xyzw, quat_xyzw_from_matrix, rpy_from_matrix
from ..io import MATRIX_KINDS, atomic_write, frames_line, kind_refusal, written_by

__all__ = [
]

_OPTICAL_FRAME_NOTE = "camera optical frame: x right, y down, z forward"
_TRANSLATION_DECIMALS = 12  # metres: 1 pm, well below the 1 nm the files promise
_ROTATION_DECIMALS = 15  # quaternion components and radians: 1e-15
_QUAT_NORM_TOL = 1e-3  # a file's quaternion is normalised if its norm is this close to 1
_NAME_RE = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_./-]*$")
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


def _pose_parts(parent_from_child: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation_m (3,), quat_xyzw (4,), rpy_rad (3,)) of a transform that :func:`calib.geometry.check_rigid` passes."""
    m = check_rigid(parent_from_child, what)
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


#: What an export holds: a ``base_from_camera`` valid at the capture pose, or a ``mount_from_camera`` valid at every pose.
BASE_FROM_CAMERA = "base_from_camera"
MOUNT_FROM_CAMERA = "mount_from_camera"
EXPORT_KINDS = (BASE_FROM_CAMERA, MOUNT_FROM_CAMERA)
#: The frames an export names by default, as the matrix files do: the camera optical frame, and the robot base.
_CAMERA_FRAME = MATRIX_KINDS[BASE_FROM_CAMERA].source
_BASE_FRAME = MATRIX_KINDS[BASE_FROM_CAMERA].target


def _check_kind(kind: str) -> bool:
    """True for ``mount_from_camera``, False for ``base_from_camera``; InputError for anything else."""
    if kind not in EXPORT_KINDS:
        raise InputError(f"kind {kind!r}: expected one of {', '.join(EXPORT_KINDS)}")
    return kind == MOUNT_FROM_CAMERA


def _check_frames(kind: str, parent_frame: str, child_frame: str, replaces_joint: str | None) -> None:
    """The frame names of an export of ``kind``: a mount-parented one's parent is the mount link (not the camera)."""
    if _check_kind(kind):
        _check_mount_names(parent_frame, child_frame, replaces_joint)
    else:
        _check_name(parent_frame, "parent_frame")
        _check_name(child_frame, "child_frame")


def _export_parts(
    parent_from_child: np.ndarray, kind: str, parent_frame: str, child_frame: str, replaces_joint: str | None
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
    """What every export checks first, in this order: its kind, its transform, its frames' names.

    Returns (whether it is ``mount_from_camera``, translation_m (3,), quat_xyzw (4,), rpy_rad (3,)).
    """
    mount = _check_kind(kind)
    translation, quat, rpy = _pose_parts(parent_from_child, kind)
    _check_frames(kind, parent_frame, child_frame, replaces_joint)
    return mount, translation, quat, rpy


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


# --- easy_handeye YAML --------------------------------------------------------------------------


# --- URDF ---------------------------------------------------------------------------------------


# --- splicing a joint into a URDF ---------------------------------------------------------------


