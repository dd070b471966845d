"""URDF exports: a fixed camera's ``<joint>`` snippet from a parent frame, a camera on the arm's joint that replaces the
URDF's nominal camera joint (parent the mount link), and :func:`replace_urdf_joint`, which does the replacing.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.sax.saxutils import unescape

import numpy as np

from ..errors import InputError
from ..io import PYTHON_PROGRAM
from ._common import (
    BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _CAPTURE_POSE_URDF, _OPTICAL_FRAME_NOTE, _check_frames, _check_kind, _check_name, _fmt_m,
    _fmt_rad, _kind_lines, _pose_parts, _write_text,
)

__all__ = ["export_urdf_text", "write_export_urdf", "urdf_origin_snippet", "write_urdf_snippet", "mount_urdf_joint_snippet", "write_mount_urdf_snippet", "replace_urdf_joint"]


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


def export_urdf_text(
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = "camera_optical",
    joint_name: str | None = None,
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> str:
    """The one builder of the URDF ``<joint>`` snippet (with its XML comment), for a calibration of either kind.

    Parameters
    ----------
    parent_from_child : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    kind : str
        What it holds: ``base_from_camera`` (valid at the capture pose) or ``mount_from_camera`` (valid at every
        pose; ``parent_frame`` the mount link, and the joint replaces the URDF's joint ``replaces_joint``).
    parent_frame, child_frame : str
        The ``<parent link>`` and ``<child link>`` (the camera optical frame: x right, y down, z forward).
    joint_name : str, optional
        ``base_from_camera``: the joint's name (default ``base_to_camera_optical``). ``mount_from_camera``: the joint
        is named ``replaces_joint``; a different ``joint_name`` is refused.
    capture_pose_only : bool
        ``base_from_camera`` only: True (default) adds the comment that it holds at the capture pose only.
    replaces_joint : str
        ``mount_from_camera`` only (and required there): the robot URDF's nominal joint whose child is ``child_frame``.
    program : str
        What writes it, for the comment's ``written by:`` line.
    note : str
        More comment lines, last (no ``--``).

    Returns
    -------
    str
        As :func:`urdf_origin_snippet` (``base_from_camera``) or :func:`mount_urdf_joint_snippet` (``mount_from_camera``).

    Raises
    ------
    InputError
        An unknown kind, a transform that is not a finite rigid 4x4, a name that is not a plain ROS name, a mount
        link that is the child frame, a ``mount_from_camera`` without ``replaces_joint``, or a comment with ``--``.
    """
    mount = _check_kind(kind)
    translation, _, rpy = _pose_parts(parent_from_child, kind)
    _check_frames(kind, parent_frame, child_frame, replaces_joint)
    if mount:
        if replaces_joint is None:
            raise InputError("mount_from_camera URDF joint: replaces_joint is missing; expected the name of the URDF's joint it replaces")
        if joint_name not in (None, replaces_joint):
            raise InputError(f"joint_name {joint_name!r}: a mount_from_camera joint is named as the joint it replaces, {replaces_joint!r}")
        joint_name = replaces_joint
        lines = [
            f"cubecal calibration, mount-parented: pose of {child_frame} in {parent_frame}",
            f"({parent_frame}_from_{child_frame}, mount_from_camera), constant for all joint angles.",
            *_kind_lines(kind, parent_frame, child_frame, program),
            f"{child_frame} rides {parent_frame}: it moves with the arm's joints, and robot_state_publisher",
            "places it from the joint states.",
            f'This joint REPLACES the joint named "{replaces_joint}" of the robot\'s URDF: delete that',
            "joint and put this one in its place (a link has exactly one parent), or let",
            "calib.replace_urdf_joint(urdf_text, this_snippet) do it.",
        ]
    else:
        joint_name = "base_to_camera_optical" if joint_name is None else joint_name
        _check_name(joint_name, "joint_name")
        lines = [
            f"cubecal calibration: pose of {child_frame} in {parent_frame} ({parent_frame}_from_{child_frame}).",
            *_kind_lines(kind, parent_frame, child_frame, program),
        ]
    lines += [f"{child_frame} is the {_OPTICAL_FRAME_NOTE}.", *_URDF_ORIGIN_NOTE]
    if capture_pose_only and not mount:
        lines += ["", *_CAPTURE_POSE_URDF]
    lines += note.splitlines()
    return _xml_comment(lines) + _urdf_joint(joint_name, parent_frame, child_frame, translation, rpy)


def write_export_urdf(
    path: str | Path,
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = "camera_optical",
    joint_name: str | None = None,
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> None:
    """The one writer of the URDF ``<joint>`` snippet: :func:`export_urdf_text` of either kind, written atomically.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    parent_from_child : (4, 4) float array
        Pose of ``child_frame`` in ``parent_frame``; translation in metres.
    kind, parent_frame, child_frame, joint_name, capture_pose_only, replaces_joint, program, note
        As in :func:`export_urdf_text`.

    Raises
    ------
    InputError
        As :func:`export_urdf_text`, or a missing output folder. Nothing is written then.
    """
    text = export_urdf_text(
        parent_from_child, kind=kind, parent_frame=parent_frame, child_frame=child_frame, joint_name=joint_name,
        capture_pose_only=capture_pose_only, replaces_joint=replaces_joint, program=program, note=note,
    )
    _write_text(path, text)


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
    return export_urdf_text(
        base_from_camera, kind=BASE_FROM_CAMERA, parent_frame=parent_frame, child_frame=child_frame, joint_name=joint_name,
        capture_pose_only=capture_pose_only, program=program,
    )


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
    write_export_urdf(
        path, base_from_camera, kind=BASE_FROM_CAMERA, parent_frame=parent_frame, child_frame=child_frame,
        joint_name=joint_name, capture_pose_only=capture_pose_only, program=program,
    )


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
    return export_urdf_text(
        mount_from_camera, kind=MOUNT_FROM_CAMERA, parent_frame=mount_link, child_frame=child_frame,
        replaces_joint=replaces_joint, program=program, note=note,
    )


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
    write_export_urdf(
        path, mount_from_camera, kind=MOUNT_FROM_CAMERA, parent_frame=mount_link, child_frame=child_frame,
        replaces_joint=replaces_joint, program=program, note=note,
    )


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
