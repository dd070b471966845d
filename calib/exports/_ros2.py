"""ROS 2 exports: a tf2 transform as JSON (with the ``static_transform_publisher`` line that publishes it), for
``base_from_camera`` or ``mount_from_camera``, and its reader.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import PYTHON_PROGRAM
from ._api import ExportFormat, documented, kind_functions, one_writer
from ._common import (
    BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _BASE_FRAME, _CAMERA_FRAME, _CAPTURE_POSE_WARNING, _OPTICAL_FRAME_NOTE, _check_name,
    _export_parts, _fmt_m, _fmt_rad, _kind_lines, _number, _pose_parts, _read_text, _refuse_kind, _transform_from_parts,
    _write_text,
)

__all__ = ["export_json_dict", "write_export_json", "static_transform_publisher_command", "transform_json_dict", "write_transform_json", "mount_transform_json_dict",
           "write_mount_transform_json", "read_transform_json"]


def static_transform_publisher_command(
    base_from_camera: np.ndarray, *, parent_frame: str = _BASE_FRAME, child_frame: str = _CAMERA_FRAME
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
    return _static_command(base_from_camera, parent_frame, child_frame, BASE_FROM_CAMERA)


def _static_command(parent_from_child: np.ndarray, parent_frame: str, child_frame: str, what: str) -> str:
    translation, quat, _ = _pose_parts(parent_from_child, what)
    _check_name(parent_frame, "parent_frame")
    _check_name(child_frame, "child_frame")
    args = [f"--{k} {_fmt_m(v)}" for k, v in zip("xyz", translation)]
    args += [f"--q{k} {_fmt_rad(v)}" for k, v in zip("xyzw", quat)]
    args += [f"--frame-id {parent_frame}", f"--child-frame-id {child_frame}"]
    return "ros2 run tf2_ros static_transform_publisher " + " ".join(args)


_JSON = ExportFormat(
    parent_field="``header.frame_id``",
    child_field="``child_frame_id``",
    written_by_field="``written_by``",
    replaces=(
        "stated (``replaces_urdf_joint``) so that the user removes it, since tf would otherwise see two parents of "
        "``child_frame``"
    ),
    returns={
        BASE_FROM_CAMERA: (
            "``kind`` (``base_from_camera``), ``frames`` (``camera_optical (x right, y down, z forward) -> base``), "
            "``written_by``, ``header.frame_id``, ``child_frame_id``, ``transform.translation.{x,y,z}`` (metres) and "
            "``transform.rotation.{x,y,z,w}`` as tf2 takes them, plus the same numbers as lists (``translation_m``, "
            "``quaternion_xyzw``, ``rpy_rad``: URDF fixed-axis roll, pitch, yaw in radians), ``units``, the "
            "``static_transform_publisher`` command line, ``valid_at_capture_pose_only`` and (if so) ``warning``."
        ),
        MOUNT_FROM_CAMERA: (
            "The entries of :func:`transform_json_dict` (``kind`` = ``mount_from_camera``, ``header.frame_id`` = ``mount_link``, the "
            "``static_transform_publisher`` command from ``mount_link``), plus ``moves_with_joints: true``, "
            "``mount_link``, ``valid_at_capture_pose_only: false``, ``replaces_urdf_joint`` (``None`` if not given) "
            "and ``usage``."
        ),
    },
    entries={
        "capture_pose_only": (
            "bool\n{base_only}True (default): the camera rides the arm (cubecal's forearm camera), so the transform "
            "holds at the capture pose only; the dictionary says so (``valid_at_capture_pose_only: true`` and a "
            "``warning`` that names the command giving the mount-parented calibration). False: a camera fixed in the "
            "cell; ``valid_at_capture_pose_only: false`` and no warning."
        ),
        "extra": (
            "dict\nMore JSON-serialisable top-level entries (residuals, date, ...); they may not replace the transform's "
            "own keys."
        ),
    },
)


@documented(_JSON)
def export_json_dict(
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = _CAMERA_FRAME,
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
) -> dict:
    """The one builder of the tf2 JSON: a calibration of either kind as a ``geometry_msgs/TransformStamped``-shaped dictionary."""
    mount, translation, quat, rpy = _export_parts(parent_from_child, kind, parent_frame, child_frame, replaces_joint)
    command = _static_command(parent_from_child, parent_frame, child_frame, kind)
    t, q = [float(v) for v in translation], [float(v) for v in quat]
    facts = dict(line.split(": ", 1) for line in _kind_lines(kind, parent_frame, child_frame, program))
    obj = {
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
    if not mount:
        obj["valid_at_capture_pose_only"] = bool(capture_pose_only)
        if capture_pose_only:
            obj["warning"] = _CAPTURE_POSE_WARNING
        return obj
    nominal = (
        f"the robot description's joint {replaces_joint!r}, which also gives {child_frame} a parent "
        "(cubecal's URDF joint of that name takes its place)"
        if replaces_joint else f"any other joint or static transform whose child is {child_frame}"
    )
    obj.update({
        "moves_with_joints": True,
        "mount_link": parent_frame,
        "valid_at_capture_pose_only": False,
        "replaces_urdf_joint": replaces_joint,
        "usage": (
            f"{child_frame} rides {parent_frame}, so it moves with the arm's joints; this transform is constant for all "
            f"joint angles. robot_state_publisher publishes {parent_frame} from the joint states, so the static "
            f"transform {parent_frame} -> {child_frame} (the static_transform_publisher command) is right at every pose. "
            f"First remove {nominal}: a frame has one parent."
        ),
    })
    return obj


@one_writer(export_json_dict, _JSON)
def write_export_json(path: str | Path, parent_from_child: np.ndarray, *, extra: dict | None = None, **options) -> None:
    """The one writer of the tf2 JSON: :func:`export_json_dict` of either kind, written to ``path`` with ``extra``."""
    obj = export_json_dict(parent_from_child, **options)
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


transform_json_dict, write_transform_json = kind_functions(
    export_json_dict, write_export_json, BASE_FROM_CAMERA, _JSON, names=("transform_json_dict", "write_transform_json"),
    doc="The calibration as a ``geometry_msgs/TransformStamped``-shaped dictionary.",
)

mount_transform_json_dict, write_mount_transform_json = kind_functions(
    export_json_dict, write_export_json, MOUNT_FROM_CAMERA, _JSON, names=("mount_transform_json_dict", "write_mount_transform_json"),
    doc="""The mount-parented calibration as a ``geometry_msgs/TransformStamped``-shaped dictionary.

    robot_state_publisher publishes ``mount_link`` from the joint states, so a static transform
    ``mount_link -> child_frame`` is right at every pose.
    """,
)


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
