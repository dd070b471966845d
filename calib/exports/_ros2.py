"""ROS 2 exports: a tf2 transform as JSON (with the ``static_transform_publisher`` line that publishes it), for
``base_from_camera`` or ``mount_from_camera``, and its reader.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import PYTHON_PROGRAM
from ._common import (
    BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _CAPTURE_POSE_WARNING, _OPTICAL_FRAME_NOTE, _check_frames, _check_kind, _check_name, _fmt_m,
    _fmt_rad, _kind_lines, _number, _pose_parts, _read_text, _refuse_kind, _transform_from_parts, _write_text,
)

__all__ = ["export_json_dict", "write_export_json", "static_transform_publisher_command", "transform_json_dict", "write_transform_json", "mount_transform_json_dict",
           "write_mount_transform_json", "read_transform_json"]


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


def export_json_dict(
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = "camera_optical",
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
) -> dict:
    """The one builder of the tf2 JSON: a calibration of either kind as a ``geometry_msgs/TransformStamped``-shaped dictionary.

    Parameters
    ----------
    parent_from_child : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame`` (maps child coordinates to parent coordinates); translation in metres.
    kind : str
        What it holds: ``base_from_camera`` (valid at the capture pose; ``parent_frame`` the robot base) or
        ``mount_from_camera`` (valid at every pose; ``parent_frame`` the mount link, which must not be ``child_frame``).
    parent_frame : str
        ``header.frame_id``.
    child_frame : str
        ``child_frame_id``, the camera optical frame (x right, y down, z forward).
    capture_pose_only : bool
        ``base_from_camera`` only: True (default) says the transform holds at the capture pose only (a ``warning``).
    replaces_joint : str, optional
        ``mount_from_camera`` only: the robot URDF's nominal joint whose child is ``child_frame``.
    program : str
        What writes it, for ``written_by``.

    Returns
    -------
    dict
        As :func:`transform_json_dict` (``base_from_camera``) or :func:`mount_transform_json_dict` (``mount_from_camera``).

    Raises
    ------
    InputError
        An unknown kind, a transform that is not a finite rigid 4x4, a name that is not a plain ROS name, or a mount
        link that is the child frame.
    """
    mount = _check_kind(kind)
    if mount:
        _check_frames(kind, parent_frame, child_frame, replaces_joint)
    translation, quat, rpy = _pose_parts(parent_from_child, kind)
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


def write_export_json(
    path: str | Path,
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = "camera_optical",
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    extra: dict | None = None,
    program: str = PYTHON_PROGRAM,
) -> None:
    """The one writer of the tf2 JSON: :func:`export_json_dict` of either kind, written atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    parent_from_child : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    kind, parent_frame, child_frame, capture_pose_only, replaces_joint, program
        As in :func:`export_json_dict`.
    extra : dict, optional
        More JSON-serialisable top-level entries; they may not replace the transform's own keys.

    Raises
    ------
    InputError
        As :func:`export_json_dict`, an ``extra`` key that clashes or is not serialisable, or a missing output
        folder. Nothing is written then.
    """
    obj = export_json_dict(
        parent_from_child, kind=kind, parent_frame=parent_frame, child_frame=child_frame,
        capture_pose_only=capture_pose_only, replaces_joint=replaces_joint, program=program,
    )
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
    return export_json_dict(
        base_from_camera, kind=BASE_FROM_CAMERA, parent_frame=parent_frame, child_frame=child_frame,
        capture_pose_only=capture_pose_only, program=program,
    )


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
    write_export_json(
        path, base_from_camera, kind=BASE_FROM_CAMERA, parent_frame=parent_frame, child_frame=child_frame,
        capture_pose_only=capture_pose_only, extra=extra, program=program,
    )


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
    return export_json_dict(
        mount_from_camera, kind=MOUNT_FROM_CAMERA, parent_frame=mount_link, child_frame=child_frame,
        replaces_joint=replaces_joint, program=program,
    )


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
    write_export_json(
        path, mount_from_camera, kind=MOUNT_FROM_CAMERA, parent_frame=mount_link, child_frame=child_frame,
        replaces_joint=replaces_joint, extra=extra, program=program,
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
