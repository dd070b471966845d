"""URDF exports: a fixed camera's ``<joint>`` snippet from a parent frame, a camera on the arm's joint that replaces the
URDF's nominal camera joint (parent the mount link), and :func:`replace_urdf_joint`, which does the replacing.
"""

from __future__ import annotations

import inspect
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.sax.saxutils import unescape

import numpy as np

from ..errors import InputError
from ..io import PYTHON_PROGRAM
from ._api import ExportFormat, documented, kind_functions, one_writer
from ._common import (
    BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _CAMERA_FRAME, _CAPTURE_POSE_URDF, _OPTICAL_FRAME_NOTE, _check_name, _export_parts, _fmt_m,
    _fmt_rad, _kind_lines, _write_text,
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


_BASE_JOINT_NAME = "base_to_camera_optical"  # the base-parented joint's name unless the caller names it

_URDF = ExportFormat(
    parent_field="The ``<parent link>``",
    child_field="The ``<child link>``",
    written_by_field="the comment's ``written by:`` line",
    replaces=(
        "the new joint's name, so that it takes the nominal joint's place (a link has one parent: "
        ":func:`replace_urdf_joint` does the swap). Required for a ``mount_from_camera`` joint"
    ),
    returns={
        BASE_FROM_CAMERA: (
            "An XML comment naming the kind (``kind: base_from_camera``), frames, units and writer (and the capture-pose "
            'warning), then ``<joint name=.. type="fixed">`` with ``<parent link/>``, ``<child link/>`` and '
            '``<origin xyz="x y z" rpy="roll pitch yaw"/>``: metres, and radians about the fixed x, y, z axes, '
            "``R = Rz(yaw) Ry(pitch) Rx(roll)`` as URDF defines."
        ),
        MOUNT_FROM_CAMERA: (
            "An XML comment (the joint REPLACES the joint of that name, it moves with the arm's joints, frames and "
            'units), then ``<joint name=<replaces_joint> type="fixed">`` with ``<parent link=<mount_link>/>``, '
            '``<child link=<child_frame>/>`` and ``<origin xyz="x y z" rpy="roll pitch yaw"/>`` (metres; radians, '
            "``R = Rz(yaw) Ry(pitch) Rx(roll)``)."
        ),
    },
    entries={
        "joint_name": f"str\n{{base_only}}The joint's name; ``{_BASE_JOINT_NAME}`` by default.",
        "capture_pose_only": (
            "bool\n{base_only}True (default): the camera rides the forearm, so the joint holds at the capture pose only; "
            "the XML comment says so, that pasting it into a URDF that already has ``child_frame`` gives that link two "
            "parents, and how to get the mount-parented joint (:func:`mount_urdf_joint_snippet`). False: a camera fixed "
            "in the cell; no such warning."
        ),
    },
    note_rule="; no ``--`` (an XML comment cannot hold it)",
    raises=("a comment text with ``--``",),
    raises_one=("a ``mount_from_camera`` joint without ``replaces_joint`` or with another ``joint_name``",),
)


@documented(_URDF)
def export_urdf_text(
    parent_from_child: np.ndarray,
    *,
    kind: str,
    parent_frame: str,
    child_frame: str = _CAMERA_FRAME,
    joint_name: str | None = None,
    capture_pose_only: bool = True,
    replaces_joint: str | None = None,
    program: str = PYTHON_PROGRAM,
    note: str = "",
) -> str:
    """The one builder of the URDF ``<joint>`` snippet (with its XML comment), for a calibration of either kind.

    A ``mount_from_camera`` joint is named ``replaces_joint``: it takes the place of the robot URDF's joint of that
    name.
    """
    mount, translation, _, rpy = _export_parts(parent_from_child, kind, parent_frame, child_frame, replaces_joint)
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
        joint_name = _BASE_JOINT_NAME if joint_name is None else joint_name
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


@one_writer(export_urdf_text, _URDF)
def write_export_urdf(path: str | Path, parent_from_child: np.ndarray, **options) -> None:
    """The one writer of the URDF ``<joint>`` snippet: :func:`export_urdf_text` of either kind, written to ``path``."""
    _write_text(path, export_urdf_text(parent_from_child, **options))


urdf_origin_snippet, write_urdf_snippet = kind_functions(
    export_urdf_text, write_export_urdf, BASE_FROM_CAMERA, _URDF, names=("urdf_origin_snippet", "write_urdf_snippet"),
    defaults={"joint_name": _BASE_JOINT_NAME},
    doc="A fixed URDF joint placing ``child_frame`` in ``parent_frame``.",
)

mount_urdf_joint_snippet, write_mount_urdf_snippet = kind_functions(
    export_urdf_text, write_export_urdf, MOUNT_FROM_CAMERA, _URDF, names=("mount_urdf_joint_snippet", "write_mount_urdf_snippet"),
    defaults={"replaces_joint": inspect.Parameter.empty},
    doc="""The fixed URDF joint that hangs ``child_frame`` off ``mount_link``, replacing the robot's nominal one.

    Its name is ``replaces_joint``, so that it takes the nominal joint's place: a link has one parent, so the nominal
    joint must go (:func:`replace_urdf_joint` does the swap).
    """,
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
