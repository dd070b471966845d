"""Forward kinematics of a serial arm from its URDF, in numpy only.

The camera rides on the arm's forearm (``link_3`` of the LR Mate, ``forearm_link`` of the UR arms), so a
calibration at the capture joints gives ``base_from_camera`` only for those joints; the constant is
``mount_from_camera``, and ``base_from_camera = base_from_mount(q) @ mount_from_camera`` at any other joints.
This module gives ``base_from_mount(q)`` from the arm's URDF on a cell PC that has only the calibrator's
dependencies (numpy, scipy, Open3D and the standard library).

Why a parser of our own
-----------------------
No maintained package does URDF forward kinematics within those dependencies: yourdfpy needs trimesh and
lxml, pytransform3d's URDF support needs lxml, beautifulsoup4 and matplotlib, and urdfpy is unmaintained. The
kinematic part of a URDF is small, so :class:`UrdfArm` reads it with :mod:`xml.etree.ElementTree`.

What is read
------------
Every ``<link name>`` and every ``<joint>``: its ``type`` (``fixed``, ``revolute``, ``continuous`` or
``prismatic``), ``<parent link>``, ``<child link>``, ``<origin xyz rpy>`` (default identity; rpy is URDF's
fixed-axis convention, ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``), ``<axis xyz>`` (default ``1 0 0``, normalised)
and ``<limit lower upper>`` (URDF's default 0 for a missing attribute; NaN where the joint has no ``<limit>``,
and for a ``continuous`` joint, which has no position limits). Visual, collision, inertial, Gazebo,
transmission, dynamics and other elements are ignored. The file must be one tree whose actuated joints lie on
one chain from the root (a serial arm; fixed branches such as a camera or a tool are fine); it is refused
otherwise, as are ``mimic`` joints, ``planar`` and ``floating`` joints, and unexpanded xacro.

Joint conventions
-----------------
:class:`UrdfArm` takes URDF joint angles in radians. A FANUC R-30iB controller shows other numbers: it
couples J2 and J3, measuring J3 against the base, so ``joint_3 (URDF) = J3 + J2`` and the other joints map
one to one. :func:`urdf_joints_rad` converts a controller's (or a URDF's) angles, in degrees or radians, to
URDF radians, and :func:`joints_in_convention` converts back. :func:`default_joint_convention` says which one
an arm's controller uses, from the URDF's robot name.

Frames and units
----------------
Frames are URDF link names. Poses are ``reference_from_link`` (4, 4) transforms in metres. The default
reference is the link named ``base`` when the URDF has one (the FANUC world frame; ROS-Industrial's ``base``),
else the root link. The camera optical frame, where one appears, is x right, y down, z forward.
"""

from __future__ import annotations

import difflib
import math
import types
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import check_rigid, invert_transform, matrix_from_rpy

__all__ = [
    "JOINT_CONVENTIONS",
    "UrdfArm",
    "camera_pose",
    "default_joint_convention",
    "joints_in_convention",
    "urdf_joints_rad",
]

#: Joint-angle conventions of :func:`urdf_joints_rad`: FANUC controller angles (J2/J3 coupled) and URDF angles.
JOINT_CONVENTIONS = ("fanuc", "urdf")
#: Angle units of :func:`urdf_joints_rad` and :func:`joints_in_convention`.
_JOINT_UNITS = ("deg", "rad")
#: Joints of a FANUC arm in the "fanuc" convention, and the columns of J2 and J3.
_FANUC_N_JOINTS = 6
_J2, _J3 = 1, 2

_ACTUATED = ("revolute", "continuous", "prismatic")
_SUPPORTED = ("fixed", *_ACTUATED)
_REFUSED = ("planar", "floating")
_XACRO_NAMESPACE = "{http://www.ros.org/wiki/xacro}"
#: Valid names listed in an unknown-name message.
_NAMES_LISTED = 8


@dataclass(frozen=True, eq=False)
class _Joint:
    """One ``<joint>``: its placement in the parent link and its motion."""

    name: str
    kind: str
    parent: str
    child: str
    parent_from_joint: np.ndarray  # (4, 4), metres: the <origin>
    axis: np.ndarray  # (3,) unit, joint frame
    limits_rad: tuple[float, float]  # (lower, upper), NaN where none (metres for a prismatic joint)


@dataclass(frozen=True, eq=False)
class _Chain:
    """``root_from_link = head @ motion(q[i0]) @ after[0] @ motion(q[i1]) @ after[1] ...``, fixed parts merged."""

    head: np.ndarray  # (4, 4)
    steps: tuple[tuple[int, str, np.ndarray, np.ndarray], ...]  # (joint index, kind, axis (3,), after (4, 4))


def _listing(names: tuple[str, ...] | list[str], wanted: str | None = None) -> str:
    """A few valid names (close matches of ``wanted`` first), for a one-line message."""
    names = list(names)
    close = difflib.get_close_matches(wanted, names, n=3) if wanted else []
    shown = close + [n for n in names if n not in close][: max(0, _NAMES_LISTED - len(close))]
    more = f", ... ({len(names)} in all)" if len(names) > len(shown) else ""
    return ", ".join(shown) + more


def _floats(text: str | None, *, default: tuple[float, ...], what: str, source: str) -> np.ndarray:
    """Three finite numbers of an ``xyz`` or ``rpy`` attribute (``default`` when absent)."""
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        raise InputError(f"{source}: {what} is {text!r}; expected {len(default)} numbers") from None
    if values.shape != (len(default),) or not np.all(np.isfinite(values)):
        raise InputError(f"{source}: {what} is {text!r}; expected {len(default)} finite numbers")
    return values


def _limit(element: ET.Element, attribute: str, *, what: str, source: str) -> float:
    text = element.get(attribute)
    if text is None:
        return 0.0  # URDF's default for a missing lower/upper
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{source}: {what} {attribute}={text!r}; expected a number") from None
    if math.isnan(value):
        raise InputError(f"{source}: {what} {attribute}={text!r}; expected a number")
    return value


def _parse_joint(element: ET.Element, *, links: set[str], source: str) -> _Joint:
    name = element.get("name")
    if not name:
        raise InputError(f"{source}: a <joint> has no name attribute")
    kind = element.get("type")
    if kind in _REFUSED:
        raise InputError(f"{source}: joint {name!r} is {kind}; only fixed, revolute, continuous and prismatic joints are supported")
    if kind not in _SUPPORTED:
        raise InputError(f"{source}: joint {name!r} has type {kind!r}; expected one of {', '.join(_SUPPORTED)}")
    if element.find("mimic") is not None:
        raise InputError(f"{source}: joint {name!r} is a mimic joint; mimic joints are not supported (a serial arm has none)")
    ends = {}
    for end in ("parent", "child"):
        sub = element.find(end)
        link = sub.get("link") if sub is not None else None
        if not link:
            raise InputError(f"{source}: joint {name!r} has no <{end} link=...>")
        if link not in links:
            raise InputError(f"{source}: joint {name!r} names unknown {end} link {link!r}; links are {_listing(sorted(links), link)}")
        ends[end] = link
    if ends["parent"] == ends["child"]:
        raise InputError(f"{source}: joint {name!r} joins link {ends['parent']!r} to itself (a cycle)")
    origin = element.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, default=(0.0, 0.0, 0.0), what=f"joint {name!r} origin xyz", source=source)
    rpy = _floats(origin.get("rpy") if origin is not None else None, default=(0.0, 0.0, 0.0), what=f"joint {name!r} origin rpy", source=source)
    parent_from_joint = np.eye(4)
    parent_from_joint[:3, :3] = matrix_from_rpy(rpy)
    parent_from_joint[:3, 3] = xyz
    axis_element = element.find("axis")
    axis = np.array([1.0, 0.0, 0.0])
    if kind != "fixed" and axis_element is not None:
        axis = _floats(axis_element.get("xyz"), default=(1.0, 0.0, 0.0), what=f"joint {name!r} axis xyz", source=source)
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise InputError(f"{source}: joint {name!r} has axis xyz {axis_element.get('xyz')!r}; expected a non-zero vector")
        axis = axis / norm
    limit = element.find("limit")
    if kind == "fixed" or kind == "continuous" or limit is None:
        limits = (math.nan, math.nan)
    else:
        limits = (_limit(limit, "lower", what=f"joint {name!r} limit", source=source),
                  _limit(limit, "upper", what=f"joint {name!r} limit", source=source))
    parent_from_joint.setflags(write=False)
    axis.setflags(write=False)
    return _Joint(name, kind, ends["parent"], ends["child"], parent_from_joint, axis, limits)


def _motion(kind: str, axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``joint_from_child`` of a joint at positions ``q`` (N,), radians or metres."""
    out = np.zeros((len(q), 4, 4))
    out[:, 3, 3] = 1.0
    if kind == "prismatic":
        out[:, 0, 0] = out[:, 1, 1] = out[:, 2, 2] = 1.0
        out[:, :3, 3] = q[:, None] * axis
        return out
    # Rodrigues: R = c I + s [a]x + (1 - c) a a^T.
    c, s = np.cos(q), np.sin(q)
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out[:, :3, :3] = (c[:, None, None] * np.eye(3) + s[:, None, None] * skew
                      + (1.0 - c)[:, None, None] * np.outer(axis, axis))
    return out


@dataclass(frozen=True, eq=False)
class UrdfArm:
    """The kinematics of a serial arm, read from its URDF: forward kinematics in numpy.

    Build it with :meth:`from_urdf` or :meth:`from_urdf_text`. Joint angles are URDF angles in radians
    (metres for a prismatic joint); convert a controller's with :func:`urdf_joints_rad`. Lengths are metres;
    frames are URDF link names. Nothing mutates it.

    Attributes
    ----------
    name : str
        The ``<robot name>``, e.g. ``"lrmate200id"``.
    source : str
        Where the URDF came from (its path, or the ``source`` given to :meth:`from_urdf_text`); errors name it.
    root_link : str
        The link that is no joint's child, e.g. ``"base_link"``.
    link_names : tuple of str
        Every link, root first, each before its children (depth first, in the file's joint order).
    joint_names : tuple of str
        The actuated joints (revolute, continuous, prismatic), from the root outwards: the arm's joint
        vector ``q_rad`` is in this order (6 joints for a 6-axis arm).
    joint_limits_rad : (n, 2) float array, radians (metres for a prismatic joint), read-only
        ``[lower, upper]`` of each joint of :attr:`joint_names`; NaN where the URDF gives none (and for a
        continuous joint).
    reference_frame : str
        The default reference of :meth:`fk`: ``"base"`` if the URDF has a link of that name (the FANUC
        world frame, ROS-Industrial's ``base``), else :attr:`root_link`.
    """

    name: str
    source: str
    root_link: str
    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_limits_rad: np.ndarray
    _joints: Mapping[str, _Joint] = field(repr=False)
    _parent_joint_of: Mapping[str, str] = field(repr=False)
    _chains: Mapping[str, _Chain] = field(repr=False)

    def __repr__(self) -> str:
        return f"UrdfArm(name={self.name!r}, source={self.source!r}, joint_names={self.joint_names!r})"

    # ------------------------------------------------------------ building

    @classmethod
    def from_urdf(cls, path: str | Path) -> UrdfArm:
        """Read an arm from a URDF file.

        Parameters
        ----------
        path : str or pathlib.Path
            The URDF (expanded, not xacro). Meshes are not read, so no package paths need resolving.

        Returns
        -------
        UrdfArm
            Its :attr:`source` is ``str(path)``.

        Raises
        ------
        InputError
            The file is missing or unreadable, or not a URDF of a serial arm (see :meth:`from_urdf_text`).
        """
        path = Path(path)
        if not path.is_file():
            raise InputError(f"URDF {path}: file not found" if not path.exists() else f"URDF {path}: is a folder, expected a file")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(f"URDF {path}: cannot be read ({exc.__class__.__name__})") from None
        return cls._from_xml(data, source=str(path))

    @classmethod
    def from_urdf_text(cls, text: str, *, source: str = "<text>") -> UrdfArm:
        """Read an arm from the text of a URDF.

        Parameters
        ----------
        text : str
            The URDF's XML.
        source : str
            What to call it in error messages and :attr:`source`.

        Returns
        -------
        UrdfArm

        Raises
        ------
        InputError
            In one line naming ``source``: the text is not XML or not a ``<robot>``; it is unexpanded xacro; a
            link or joint lacks a name or repeats one; a joint names an unknown link, has a type other than
            fixed, revolute, continuous or prismatic (``planar`` and ``floating`` are refused), is a ``mimic``
            joint, or has a malformed origin, axis or limit; a link has two parents; the joints form a cycle;
            there is more than one root; there is no actuated joint; or the actuated joints do not lie on one
            chain from the root.
        """
        return cls._from_xml(text, source=source)

    @classmethod
    def _from_xml(cls, data: str | bytes, *, source: str) -> UrdfArm:
        try:
            robot = ET.fromstring(data)
        except ET.ParseError as exc:
            raise InputError(f"{source}: not XML ({exc})") from None
        if robot.tag != "robot":
            raise InputError(f"{source}: the root element is <{robot.tag}>; a URDF is a <robot>")
        if any(isinstance(e.tag, str) and e.tag.startswith(_XACRO_NAMESPACE) for e in robot.iter()):
            raise InputError(f"{source}: is xacro, not URDF; expand it first (xacro file.urdf.xacro > file.urdf)")
        name = robot.get("name") or ""

        links: list[str] = []
        for element in robot.findall("link"):
            link = element.get("name")
            if not link:
                raise InputError(f"{source}: a <link> has no name attribute")
            if link in links:
                raise InputError(f"{source}: link {link!r} is defined twice")
            links.append(link)
        if not links:
            raise InputError(f"{source}: has no <link>; a URDF has at least one")
        link_set = set(links)

        joints: dict[str, _Joint] = {}
        parent_joint_of: dict[str, str] = {}
        for element in robot.findall("joint"):
            joint = _parse_joint(element, links=link_set, source=source)
            if joint.name in joints:
                raise InputError(f"{source}: joint {joint.name!r} is defined twice")
            if joint.child in parent_joint_of:
                other = joints[parent_joint_of[joint.child]]
                raise InputError(
                    f"{source}: link {joint.child!r} has two parents: joint {other.name!r} (from {other.parent!r}) "
                    f"and joint {joint.name!r} (from {joint.parent!r}); a URDF is a tree"
                )
            joints[joint.name] = joint
            parent_joint_of[joint.child] = joint.name

        # A cycle: walking up from some link comes back to it (every link has one parent at most).
        for start in links:
            seen = [start]
            link = start
            while link in parent_joint_of:
                link = joints[parent_joint_of[link]].parent
                if link in seen:
                    loop = seen[seen.index(link):] + [link]
                    raise InputError(f"{source}: the joints form a cycle through links {' -> '.join(reversed(loop))}")
                seen.append(link)
        roots = [link for link in links if link not in parent_joint_of]
        if len(roots) > 1:
            raise InputError(f"{source}: more than one root link ({_listing(roots)}); a URDF is one tree")
        root = roots[0]

        children: dict[str, list[_Joint]] = {link: [] for link in links}
        for joint in joints.values():
            children[joint.parent].append(joint)
        order: list[str] = []
        paths: dict[str, tuple[_Joint, ...]] = {root: ()}
        stack = [root]
        while stack:
            link = stack.pop()
            order.append(link)
            for joint in reversed(children[link]):
                paths[joint.child] = paths[link] + (joint,)
                stack.append(joint.child)

        actuated = [j for j in joints.values() if j.kind != "fixed"]
        if not actuated:
            raise InputError(f"{source}: has no actuated joint (revolute, continuous or prismatic); an arm needs at least one")
        deepest = max(actuated, key=lambda j: len(paths[j.child]))
        chain = [j for j in paths[deepest.child] if j.kind != "fixed"]
        off_chain = [j for j in actuated if j not in chain]
        if off_chain:
            joint = off_chain[0]
            raise InputError(
                f"{source}: actuated joints {joint.name!r} and {deepest.name!r} lie on different branches; "
                "the actuated joints of an arm must lie on one chain from the root"
            )
        joint_names = tuple(j.name for j in chain)
        index = {j: i for i, j in enumerate(joint_names)}
        limits = np.array([j.limits_rad for j in chain], dtype=float).reshape(len(chain), 2)
        limits.setflags(write=False)

        chains = {}
        for link, path in paths.items():
            head = np.eye(4)
            steps: list[tuple[int, str, np.ndarray, np.ndarray]] = []
            for joint in path:
                if steps:
                    i, kind, axis, after = steps[-1]
                    steps[-1] = (i, kind, axis, after @ joint.parent_from_joint)
                else:
                    head = head @ joint.parent_from_joint
                if joint.kind != "fixed":
                    steps.append((index[joint.name], joint.kind, joint.axis, np.eye(4)))
            chains[link] = _Chain(head, tuple(steps))

        return cls(
            name=name,
            source=source,
            root_link=root,
            link_names=tuple(order),
            joint_names=joint_names,
            joint_limits_rad=limits,
            _joints=types.MappingProxyType(joints),
            _parent_joint_of=types.MappingProxyType(parent_joint_of),
            _chains=types.MappingProxyType(chains),
        )

    # ------------------------------------------------------------ queries

    @property
    def reference_frame(self) -> str:
        """The default reference of :meth:`fk`: ``"base"`` if the URDF has that link, else the root link."""
        return "base" if "base" in self._chains else self.root_link

    def _check_link(self, link: object, *, role: str = "link") -> str:
        if not isinstance(link, str) or link not in self._chains:
            raise InputError(
                f"unknown {role} {link!r} of {self.name or 'the arm'} ({self.source}); "
                f"links include {_listing(self.link_names, link if isinstance(link, str) else None)}"
            )
        return link

    def _check_q(self, q_rad: object) -> tuple[np.ndarray, bool]:
        """(N, n) float copy of ``q_rad`` and whether it was a single (n,) vector."""
        n = len(self.joint_names)
        try:
            q = np.array(q_rad, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"q_rad: expected ({n},) or (N, {n}) URDF joint angles in radians, got {type(q_rad).__name__}") from None
        if q.ndim not in (1, 2) or q.shape[-1] != n:
            raise InputError(
                f"q_rad: expected shape ({n},) or (N, {n}) (URDF joint angles of {self.name or 'the arm'}, radians: "
                f"{', '.join(self.joint_names)}), got {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise InputError(f"q_rad: expected finite joint angles, got NaN or infinity in {q.tolist()}")
        return (q[None], True) if q.ndim == 1 else (q, False)

    def _root_from(self, link: str, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) ``root_from_link`` at URDF joint positions ``q`` (N, n)."""
        chain = self._chains[link]
        out = np.broadcast_to(chain.head, (len(q), 4, 4)).copy()
        for i, kind, axis, after in chain.steps:
            out = out @ _motion(kind, axis, q[:, i]) @ after
        return out

    def fk(self, q_rad: np.ndarray, link: str, *, reference: str | None = None) -> np.ndarray:
        """Forward kinematics: the pose of ``link`` in ``reference`` at URDF joint angles ``q_rad``.

        Parameters
        ----------
        q_rad : (n,) or (N, n) float array, radians (metres for a prismatic joint), URDF convention
            The joints of :attr:`joint_names`, in that order; N joint vectors at once in the second form.
            Limits are not enforced.
        link : str
            URDF link name of the frame to place, e.g. ``"camera_optical"``.
        reference : str, optional
            URDF link name of the frame to express it in (it may move too); default :attr:`reference_frame`.

        Returns
        -------
        reference_from_link : (4, 4) float array, metres, or (N, 4, 4) for an (N, n) ``q_rad``
            Maps coordinates in ``link`` to coordinates in ``reference``.

        Raises
        ------
        InputError
            ``q_rad`` not of shape (n,) or (N, n) or not finite; an unknown link or reference (the message
            lists valid names).
        """
        link = self._check_link(link)
        reference = self._check_link(self.reference_frame if reference is None else reference, role="reference")
        q, single = self._check_q(q_rad)
        out = self._root_from(link, q)
        if reference != self.root_link:
            out = invert_transform(self._root_from(reference, q)) @ out
        return out[0] if single else out

    def joints_moving(self, link: str) -> tuple[int, ...]:
        """Indices into :attr:`joint_names` of the actuated joints between the root and ``link``.

        Parameters
        ----------
        link : str
            URDF link name.

        Returns
        -------
        tuple of int
            Increasing; e.g. ``(0, 1, 2)`` for a camera on the forearm of a 6-axis arm (the wrist does not
            move it), ``()`` for the root.

        Raises
        ------
        InputError
            An unknown link.
        """
        link = self._check_link(link)
        return tuple(step[0] for step in self._chains[link].steps)

    def default_mount_link(self, camera_link: str = "camera_optical") -> str:
        """The link the camera's bracket hangs on: the first moving link above ``camera_link``.

        Walks up from ``camera_link`` through fixed joints to the first link that is the child of an
        actuated joint (``link_3`` of the LR Mate, ``forearm_link`` of the UR arms).

        Parameters
        ----------
        camera_link : str
            URDF link name of the camera frame (optical frame: x right, y down, z forward).

        Returns
        -------
        str
            The mount link; ``camera_link`` itself if an actuated joint moves it directly.

        Raises
        ------
        InputError
            ``camera_link`` is not a link of the URDF, or no actuated joint lies between it and the root (a
            camera fixed to the base is not on the arm).
        """
        link = self._check_link(camera_link, role="camera link")
        while link in self._parent_joint_of:
            joint = self._joints[self._parent_joint_of[link]]
            if joint.kind != "fixed":
                return link
            link = joint.parent
        raise InputError(
            f"camera link {camera_link!r} of {self.name or 'the arm'} ({self.source}) never moves: only fixed joints "
            f"lie between it and the root {self.root_link!r}; it is not on the arm"
        )

    def parent_joint(self, link: str) -> tuple[str, str]:
        """The joint whose child is ``link``, and its parent link.

        Parameters
        ----------
        link : str
            URDF link name, not the root.

        Returns
        -------
        joint_name : str
        parent_link : str

        Raises
        ------
        InputError
            An unknown link, or the root link (which has no parent joint).
        """
        link = self._check_link(link)
        if link not in self._parent_joint_of:
            raise InputError(f"link {link!r} is the root of {self.name or 'the arm'} ({self.source}); it has no parent joint")
        joint = self._joints[self._parent_joint_of[link]]
        return joint.name, joint.parent


# ---------------------------------------------------------------- joint conventions


def _check_choice(value: object, choices: tuple[str, ...], what: str) -> str:
    if value not in choices:
        raise InputError(f"{what} {value!r}: expected one of {', '.join(repr(c) for c in choices)}")
    return value  # type: ignore[return-value]


def _joint_array(values: object, *, convention: str, name: str, unit: str) -> np.ndarray:
    """Float copy of (n,) or (N, n) joint values, checked (n = 6 for the "fanuc" convention)."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected (n,) or (N, n) joint angles in {unit}, got {type(values).__name__}") from None
    if convention == "fanuc":
        if array.ndim not in (1, 2) or array.shape[-1] != _FANUC_N_JOINTS:
            raise InputError(f"{name}: the 'fanuc' convention takes J1..J6, shape (6,) or (N, 6) in {unit}; got shape {array.shape}")
    elif array.ndim not in (1, 2) or array.shape[-1] == 0:
        raise InputError(f"{name}: expected shape (n,) or (N, n) joint angles in {unit}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name}: expected finite joint angles, got NaN or infinity in {array.tolist()}")
    return array


def urdf_joints_rad(values: np.ndarray, *, convention: str, unit: str) -> np.ndarray:
    """URDF joint angles in radians from joint values in a controller's convention and unit.

    Parameters
    ----------
    values : (n,) or (N, n) float array, in ``unit``
        Joint values as the controller (or file) gives them. For ``"fanuc"``, J1..J6 (n = 6) as an R-30iB
        controller shows them, J3 measured against the base.
    convention : str
        One of :data:`JOINT_CONVENTIONS`: ``"urdf"`` (the URDF's joint angles as they are) or ``"fanuc"``
        (``joint_3 = J3 + J2``, the other joints one to one).
    unit : str
        ``"deg"`` or ``"rad"``.

    Returns
    -------
    q_rad : (n,) or (N, n) float array, radians, URDF convention
        A new array.

    Raises
    ------
    InputError
        An unknown convention or unit (the message names the choices), a shape other than (n,) or (N, n)
        ((6,) or (N, 6) for ``"fanuc"``), or a value that is not finite.
    """
    _check_choice(convention, JOINT_CONVENTIONS, "joint convention")
    _check_choice(unit, _JOINT_UNITS, "joint unit")
    q_rad = _joint_array(values, convention=convention, name="joint values", unit=unit)
    if unit == "deg":
        q_rad = np.deg2rad(q_rad)
    if convention == "fanuc":
        q_rad[..., _J3] += q_rad[..., _J2]
    return q_rad


def joints_in_convention(q_urdf_rad: np.ndarray, *, convention: str, unit: str) -> np.ndarray:
    """Joint values in a controller's convention and unit from URDF joint angles: the inverse of :func:`urdf_joints_rad`.

    Parameters
    ----------
    q_urdf_rad : (n,) or (N, n) float array, radians, URDF convention
    convention : str
        One of :data:`JOINT_CONVENTIONS`; ``"fanuc"`` gives ``J3 = joint_3 - joint_2`` (n = 6).
    unit : str
        ``"deg"`` or ``"rad"``: the unit of the result.

    Returns
    -------
    values : (n,) or (N, n) float array, in ``unit``
        A new array.

    Raises
    ------
    InputError
        An unknown convention or unit, a bad shape, or a value that is not finite.
    """
    _check_choice(convention, JOINT_CONVENTIONS, "joint convention")
    _check_choice(unit, _JOINT_UNITS, "joint unit")
    values = _joint_array(q_urdf_rad, convention=convention, name="q_urdf_rad", unit="radians")
    if convention == "fanuc":
        values[..., _J3] -= values[..., _J2]
    if unit == "deg":
        values = np.rad2deg(values)
    return values


def default_joint_convention(arm: UrdfArm) -> str:
    """The joint convention of an arm's controller, from its URDF's robot name.

    ``"fanuc"`` when the ``<robot name>`` is a FANUC arm's (it starts with ``fanuc``, as ROS-Industrial's
    ``fanuc_lrmate200id`` does, or with ``lrmate``, as ``lrmate200id`` does; case-insensitive) and the arm
    has 6 joints; ``"urdf"`` otherwise (a UR controller shows its URDF's angles). A cell whose controller
    differs says so explicitly.

    Parameters
    ----------
    arm : UrdfArm

    Returns
    -------
    str
        ``"fanuc"`` or ``"urdf"``, one of :data:`JOINT_CONVENTIONS`.
    """
    if not isinstance(arm, UrdfArm):
        raise TypeError(f"arm: expected a UrdfArm, got {type(arm).__name__}")
    name = arm.name.lower()
    is_fanuc = name.startswith("fanuc") or name.startswith("lrmate")
    return "fanuc" if is_fanuc and len(arm.joint_names) == _FANUC_N_JOINTS else "urdf"


def camera_pose(arm: UrdfArm, mount_from_camera: np.ndarray, q_rad: np.ndarray, *, mount_link: str,
                reference: str | None = None) -> np.ndarray:
    """The camera's pose at joint angles ``q_rad``: ``reference_from_mount(q) @ mount_from_camera``.

    Parameters
    ----------
    arm : UrdfArm
    mount_from_camera : (4, 4) float array, metres
        The camera optical frame (x right, y down, z forward) in ``mount_link``: the constant of a forearm
        camera.
    q_rad : (n,) or (N, n) float array, radians, URDF convention
        Joint angles (:func:`urdf_joints_rad` converts a controller's).
    mount_link : str
        URDF link the camera is fixed to (:meth:`UrdfArm.default_mount_link`).
    reference : str, optional
        URDF link name of the frame to express the pose in; default :attr:`UrdfArm.reference_frame` (``base``).

    Returns
    -------
    base_from_camera : (4, 4) float array, metres, or (N, 4, 4) for an (N, n) ``q_rad``
        Maps camera optical-frame coordinates to ``reference`` coordinates.

    Raises
    ------
    InputError
        ``mount_from_camera`` is not a finite rigid 4x4 (rotation orthonormal within
        ``RIGID_ROTATION_ATOL``, det +1, last row ``0 0 0 1``); a bad ``q_rad``; an unknown link.
    """
    if not isinstance(arm, UrdfArm):
        raise TypeError(f"arm: expected a UrdfArm, got {type(arm).__name__}")
    mount_from_camera = check_rigid(mount_from_camera, "mount_from_camera")
    reference_from_mount = arm.fk(q_rad, mount_link, reference=reference)
    return reference_from_mount @ mount_from_camera
