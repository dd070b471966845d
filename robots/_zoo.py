"""The robot zoo: 6-axis arms of the ``example-robot-data`` package, with the twin's camera and tool.

What is kept, what is generated
-------------------------------
The package's URDF gives the **kinematics**, kept exactly: every ``<joint>``
element of the arm (origin, axis, limits) is copied verbatim, so pinocchio's
model of the generated URDF is the package's own (a test compares the two).
Three things are removed: the meshes (every ``<visual>`` and ``<collision>``),
an identity ``world`` root above the arm's base (so that the arm's base link is
the root, the world frame of the twin, as ``base_link`` is for the LR Mate),
and joints that are not one of the six arm axes (a gripper's jaw, named in
:attr:`ZooArm.drop_joints`) with the links they carry. Gazebo and transmission elements are dropped as well.

The geometry is generated from the link lengths, in primitives that pybullet's
collision queries and the twin's ray caster both understand (cylinders and
spheres; the ray caster skips meshes and capsules):

- every link gets a joint housing: a cylinder along its joint axis, centred on
  the joint, radius ``r`` and length ``2 r``;
- every link gets a tube from its origin to the next joint's origin (the last
  one to ``tool0``): the offset is split into its components along the link's
  axes, largest first, each a cylinder of radius ``0.8 r``, with a sphere of
  radius ``0.8 r`` at each bend (an axis-aligned capsule chain);
- the base link is a cylinder of radius ``1.1 r`` from the floor to the first
  joint's origin;
- ``r`` is ``PROXIMAL_RADIUS_PER_M`` times the arm's total link length ``S``
  (the sum of the joint-origin offsets from the second joint to ``tool0``) for
  the base, shoulder, upper arm and forearm, and ``WRIST_RADIUS_PER_M`` times
  ``S`` for the wrist links, but at most ``WRIST_RADIUS_CAP`` times the
  shortest wrist offset, so that neighbouring wrist housings never overlap.
  For the UR5 (S = 1.24 m) this is 56 mm and 37 mm, about the sizes of its
  real joint housings.

Added frames, as the LR Mate has them
-------------------------------------
``base``
    The controller's world frame; the package's ``base`` where it has one (UR:
    ``base_link`` turned 180 deg about z), else ``base`` = the root link.
``tool0``
    The flange, z out of it; the package's where it has one (UR), else where
    :attr:`ZooArm.tool0_parent` and ``tool0_xyz``/``tool0_rpy`` put it.
``torch``, ``torch_tip``, ``tcp``
    The pointed tool on ``tool0`` (:class:`TorchTool`: body along tool0 z,
    neck bent 35 deg toward tool0 +x so that the wrist stays bent when the tip
    points down). ``tcp`` is the tip, z along the neck. Only ``torch_tip`` may
    touch the piece. Each arm's tool is the first of a few candidates (the LR
    Mate's 205 mm torch, then longer, then shorter) with which
    ``sim._views.choose_tool`` finds a default cell; :data:`ZOO_ARMS` records
    the result (for the URs, the LR Mate's torch) and a test checks it.
``camera_mount``, ``camera_optical``
    The camera on the link before the wrist (UR: ``forearm_link``), placed by
    :class:`CameraBracket`'s rule (:func:`camera_mount_placement`): a quarter
    of the way along the forearm, cantilevered to the side away from the
    wrist, pitched 45 deg down, on a mast that puts the optical centre 0.8 m
    above the floor at the ready pose. ``camera_mount`` is the camera body
    frame (x forward along the view, y left, z up; a 60 x 200 x 60 mm box
    behind the optical centre, as the LR Mate's), ``camera_optical`` the
    optical frame: x right, y down, z forward (RDF).

The ready pose (:attr:`ZooArm.ready_deg`, then the last joint turned by
:func:`align_tool_roll`) points the tool down in front of the arm with its
bend away from the base, as the touching program holds it. Inertial elements
are the package's (a massless link gets 1 g).

Every generated URDF is written once into a cache folder under a name that
holds the hash of its text (``<name>-<sha12>.urdf``), so the same package and
the same code always give the same file and the same path.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.metadata
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

__all__ = [
    "CameraBracket",
    "TorchTool",
    "ZooArm",
    "ZOO_ARMS",
    "LRMATE_TORCH",
    "align_tool_roll",
    "camera_mount_placement",
    "example_robot_data_dir",
    "generated_urdf_path",
    "generated_urdf_text",
    "source_urdf_path",
]

DISTRIBUTION = "example-robot-data"
#: Where a cmeel wheel puts the package's data, relative to its install prefix.
ROBOTS_SUBDIR = "share/example-robot-data/robots"
#: Joint housing radius per metre of total link length (see the module docstring).
PROXIMAL_RADIUS_PER_M = 0.045
WRIST_RADIUS_PER_M = 0.032
WRIST_RADIUS_CAP = 0.45
TUBE_RADIUS_FRACTION = 0.8
BASE_RADIUS_FRACTION = 1.1
#: Offsets components shorter than this get no tube (metres).
MIN_TUBE_LENGTH_M = 1e-3
CACHE_ENV = "CUBECAL_CACHE_DIR"


@dataclass(frozen=True)
class TorchTool:
    """A welding-torch-like pointer on ``tool0`` (metres, degrees).

    A straight body along tool0 z from the flange, then a neck bent by
    ``bend_deg`` toward tool0 +x, then the pointed tip; ``tcp`` is the end of
    the tip, z along the neck, x toward the outside of the bend (the
    touching program holds it pointing away from the robot, so the neck
    bends outward and the flange is steeper than the tip).
    :data:`LRMATE_TORCH` is the LR Mate's.

    Attributes
    ----------
    body_radius_m, body_length_m : float, metres
        The straight body along tool0 z from the flange.
    neck_radius_m, neck_length_m : float, metres
        The neck, bent toward tool0 +x.
    tip_radius_m, tip_length_m : float, metres
        The pointed tip at the end of the neck; ``tcp`` is its end.
    bend_deg : float, degrees
        Angle between the body (tool0 z) and the neck.
    length_m : float, metres (property)
        Flange-to-tip length along the tool (body + neck + tip).
    """

    body_radius_m: float = 0.022
    body_length_m: float = 0.12
    neck_radius_m: float = 0.009
    neck_length_m: float = 0.06
    tip_radius_m: float = 0.0015
    tip_length_m: float = 0.025
    bend_deg: float = 35.0

    @property
    def length_m(self) -> float:
        """Flange-to-tip length along the tool (body + neck + tip)."""
        return self.body_length_m + self.neck_length_m + self.tip_length_m

    def scaled(self, factor: float) -> "TorchTool":
        """The same torch with its lengths times ``factor`` (radii and bend unchanged)."""
        return TorchTool(self.body_radius_m, self.body_length_m * factor, self.neck_radius_m, self.neck_length_m * factor,
                         self.tip_radius_m, self.tip_length_m * factor, self.bend_deg)


#: The LR Mate's torch (205 mm from flange to tip, its neck bent 35 deg); a zoo arm's pointer is it, scaled (``TorchTool.scaled``).
LRMATE_TORCH = TorchTool()


@dataclass(frozen=True)
class CameraBracket:
    """Where the camera sits on the link before the wrist (lengths in metres, angles in degrees).

    The frame it is expressed in is built from the link itself: ``along`` is
    the unit vector from the link's origin to the next joint, ``side`` is the
    link's joint axis, turned to point away from the wrist's lateral offset,
    and ``up`` completes them, pointing up at the arm's ready pose. The camera
    sits ``along_fraction`` of the link's length along it, ``side_m`` to the
    side and ``up_m`` above the link axis, and looks along ``along`` pitched
    ``pitch_deg`` down. Lengths left at ``None`` follow from the arm's size:
    ``side_m`` = tube radius + half the camera's width + 20 mm, ``up_m`` = tube
    radius + half the camera's height + a mast, as long as it takes for the
    optical centre to stand ``min_height_m`` above the floor at the ready pose
    (upper arm upright, forearm level), so that the camera can see the target
    from the Zivid's working range (0.6-1.6 m) while the target stays within
    a small arm's reach; no mast when it is that high already.
    """

    along_fraction: float = 0.25
    side_m: float | None = None
    up_m: float | None = None
    min_height_m: float = 0.80
    pitch_deg: float = 45.0


#: The camera body box (x depth, y width, z height), metres, as the LR Mate's.
CAMERA_BOX_M = (0.06, 0.20, 0.06)
CAMERA_BOX_CENTRE_X_M = -0.04
CAMERA_SIDE_CLEARANCE_M = 0.02
#: Radius of the bracket's arm and post (metres).
BRACKET_RADIUS_M = 0.012


@dataclass(frozen=True)
class ZooArm:
    """One arm of the zoo.

    Attributes
    ----------
    source : str
        The URDF, relative to the package's ``robots`` folder.
    camera_link : str
        The link before the wrist, which carries the camera.
    ready_deg : (6,) tuple, degrees, URDF joint angles
        The default IK start and the start of the touching program: the tool
        points down in front of the arm, the wrist bent.
    drop_joints : tuple of str
        Joints removed with everything they carry (not arm axes).
    tool0_parent, tool0_xyz, tool0_rpy
        Where to add ``tool0`` when the package has none.
    tool : TorchTool
        The pointer, as ``sim._views.choose_tool`` found it (module docstring).
    bracket : CameraBracket
    description : str
    """

    source: str
    camera_link: str
    ready_deg: tuple[float, ...]
    description: str
    drop_joints: tuple[str, ...] = ()
    tool0_parent: str | None = None
    tool0_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool0_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool: TorchTool = LRMATE_TORCH
    bracket: CameraBracket = field(default_factory=CameraBracket)


# UR ready: upper arm upright, forearm level (the UR3's raised 20 deg, its tool would hang low), wrist_1 so that tool0
# points straight down, wrist_2 at -90 deg (far from the wrist singularity at 0), the torch's bend pointing forward.
ZOO_ARMS: dict[str, ZooArm] = {
    "ur3": ZooArm(
        source="ur_description/urdf/ur3_robot.urdf",
        camera_link="forearm_link",
        ready_deg=(0.0, -90.0, 70.0, -70.0, -90.0, -90.0),
        description="Universal Robots UR3",
    ),
    "ur5": ZooArm(
        source="ur_description/urdf/ur5_robot.urdf",
        camera_link="forearm_link",
        ready_deg=(0.0, -90.0, 90.0, -90.0, -90.0, -90.0),
        description="Universal Robots UR5",
    ),
    "ur10": ZooArm(
        source="ur_description/urdf/ur10_robot.urdf",
        camera_link="forearm_link",
        ready_deg=(0.0, -90.0, 90.0, -90.0, -90.0, -90.0),
        description="Universal Robots UR10",
    ),
}


# ------------------------------------------------------------------ locating


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` package.

    Found through the package's install prefix: the wheel's file list
    (``importlib.metadata``), then ``cmeel``'s prefix in site-packages.

    Raises
    ------
    FileNotFoundError
        If the package is not installed or has no ``robots`` folder; the
        message lists every place searched.
    """
    searched: list[str] = []
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        dist = None
        searched.append(f"importlib.metadata: no distribution {DISTRIBUTION!r} installed")
    candidates: list[Path] = []
    if dist is not None:
        for file in dist.files or ():
            posix = file.as_posix()
            marker = ROBOTS_SUBDIR + "/"
            if marker in posix:
                candidates.append(Path(dist.locate_file(posix[: posix.index(marker) + len(ROBOTS_SUBDIR)])))
                break
        candidates.append(Path(dist.locate_file("cmeel.prefix")) / ROBOTS_SUBDIR)
    try:
        import cmeel.consts

        candidates.append(Path(cmeel.consts.SITELIB) / cmeel.consts.CMEEL_PREFIX / ROBOTS_SUBDIR)
    except (ImportError, AttributeError):
        searched.append("cmeel: not importable")
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
        searched.append(str(candidate))
    raise FileNotFoundError(
        f"the robot zoo needs the {DISTRIBUTION!r} package's URDFs (pip install example-robot-data); "
        f"searched: {'; '.join(searched)}"
    )


def source_urdf_path(name: str) -> Path:
    """The package's own URDF of a zoo arm.

    Raises
    ------
    ValueError
        If ``name`` is not a zoo arm.
    FileNotFoundError
        If the package or the file is missing (the message says where it looked).
    """
    arm = _arm(name)
    path = example_robot_data_dir() / arm.source
    if not path.is_file():
        raise FileNotFoundError(f"{DISTRIBUTION} is installed but has no {arm.source} for robot {name!r}: searched {path}")
    return path


def _arm(name: str) -> ZooArm:
    arm = ZOO_ARMS.get(name)
    if arm is None:
        raise ValueError(f"unknown zoo arm {name!r}; zoo arms: {', '.join(sorted(ZOO_ARMS))}")
    return arm


# ------------------------------------------------------------------ geometry helpers


def _fmt(values) -> str:
    return " ".join(repr(float(v)) if v != 0 else "0" for v in values)


def _vec(text: str | None, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.array(default, float)


def _origin_matrix(element: ET.Element | None) -> np.ndarray:
    """parent_from_child of a URDF ``<origin>`` (fixed-axis rpy, R = Rz Ry Rx)."""
    m = np.eye(4)
    if element is None:
        return m
    m[:3, :3] = pin.rpy.rpyToMatrix(*_vec(element.get("rpy")))
    m[:3, 3] = _vec(element.get("xyz"))
    return m


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z to ``direction`` (unit); the smallest one."""
    z = np.array([0.0, 0.0, 1.0])
    d = direction / np.linalg.norm(direction)
    axis = np.cross(z, d)
    s, c = np.linalg.norm(axis), float(z @ d)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return pin.exp3(axis / s * math.atan2(s, c))


def _shape(parent: ET.Element, kind: str, xyz, rotation: np.ndarray, dims: dict[str, float | str], material: str) -> None:
    """Append a ``<visual>`` and an identical ``<collision>`` primitive to a link."""
    for tag in ("visual", "collision"):
        element = ET.SubElement(parent, tag)
        ET.SubElement(element, "origin", xyz=_fmt(xyz), rpy=_fmt(pin.rpy.matrixToRpy(rotation)))
        geometry = ET.SubElement(element, "geometry")
        ET.SubElement(geometry, kind, {k: v if isinstance(v, str) else repr(float(v)) for k, v in dims.items()})
        if tag == "visual":
            ET.SubElement(element, "material", name=material)


def _inertial(link: ET.Element, mass_kg: float) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value=repr(mass_kg))
    i = repr(max(mass_kg * 1e-4, 1e-7))
    ET.SubElement(inertial, "inertia", ixx=i, ixy="0", ixz="0", iyy=i, iyz="0", izz=i)


def _link(robot: ET.Element, name: str, *, mass_kg: float = 0.001) -> ET.Element:
    link = ET.SubElement(robot, "link", name=name)
    _inertial(link, mass_kg)
    return link


def _fixed(robot: ET.Element, parent: str, child: str, xyz=(0.0, 0.0, 0.0), rotation: np.ndarray | None = None) -> None:
    joint = ET.SubElement(robot, "joint", name=f"{parent}-{child}", type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    rpy = (0.0, 0.0, 0.0) if rotation is None else pin.rpy.matrixToRpy(rotation)
    ET.SubElement(joint, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


# ------------------------------------------------------------------ the tree


@dataclass
class _Tree:
    root: ET.Element
    links: dict[str, ET.Element]
    joints: dict[str, ET.Element]  # by child link
    children: dict[str, list[ET.Element]]  # joints by parent link
    root_link: str

    @classmethod
    def parse(cls, path: Path) -> "_Tree":
        root = ET.parse(path).getroot()
        links = {link.get("name"): link for link in root.findall("link")}
        joints = {j.find("child").get("link"): j for j in root.findall("joint")}
        children: dict[str, list[ET.Element]] = {}
        for j in root.findall("joint"):
            children.setdefault(j.find("parent").get("link"), []).append(j)
        roots = [name for name in links if name not in joints]
        if len(roots) != 1:
            raise ValueError(f"{path}: expected one root link, found {roots}")
        return cls(root, links, joints, children, roots[0])

    def subtree(self, link: str) -> list[str]:
        out = [link]
        for j in self.children.get(link, []):
            out += self.subtree(j.find("child").get("link"))
        return out


def _is_actuated(joint: ET.Element) -> bool:
    return joint.get("type") in ("revolute", "continuous", "prismatic")


def _chain(tree: _Tree) -> list[ET.Element]:
    """The actuated joints from the root outward (a serial arm: one actuated child per link)."""
    chain: list[ET.Element] = []
    frontier = [tree.root_link]
    while frontier:
        link = frontier.pop()
        for j in tree.children.get(link, []):
            if _is_actuated(j):
                chain.append(j)
            frontier.append(j.find("child").get("link"))
    return chain


def _static_offset(tree: _Tree, ancestor: str, descendant: str) -> np.ndarray:
    """ancestor_from_descendant at zero joint angles along fixed joints only."""
    m = np.eye(4)
    link = descendant
    while link != ancestor:
        joint = tree.joints[link]
        if _is_actuated(joint):
            raise ValueError(f"{descendant} is not fixed to {ancestor}")
        m = _origin_matrix(joint.find("origin")) @ m
        link = joint.find("parent").get("link")
    return m


# ------------------------------------------------------------------ generation


def _bracket_axes(along_m: np.ndarray, joint_axis: np.ndarray, up_hint: np.ndarray, lateral_hint: np.ndarray):
    """(along, side, up) unit vectors of :class:`CameraBracket`, camera link frame."""
    along = along_m / np.linalg.norm(along_m)
    side = joint_axis - (joint_axis @ along) * along
    side /= np.linalg.norm(side)
    if side @ lateral_hint > 0:
        side = -side
    up = np.cross(along, side)
    if up @ up_hint < 0:
        up = -up
    return along, side, up


def camera_mount_placement(
    *, along_m: np.ndarray, joint_axis: np.ndarray, up_hint: np.ndarray, lateral_hint: np.ndarray, link_length_m: float,
    tube_radius_m: float, bracket: CameraBracket, camera_height_m=None,
) -> np.ndarray:
    """``camera_link_from_camera_mount`` (4, 4), metres, for a :class:`CameraBracket`.

    Parameters
    ----------
    along_m : (3,) float array, camera link frame
        Direction from the link's origin to the next joint.
    joint_axis : (3,) float array, camera link frame
        The link's joint axis (the elbow axis).
    up_hint : (3,) float array, camera link frame
        A direction that is up at the ready pose; ``up`` is the unit vector
        perpendicular to ``along`` and ``side`` on its side.
    lateral_hint : (3,) float array, camera link frame
        Where the wrist sits sideways; ``side`` points away from it.
    camera_height_m : callable((3,) camera link frame point) -> float, optional
        Height above the floor at the ready pose, for the mast (see :class:`CameraBracket`).
    """
    along, side, up = _bracket_axes(along_m, joint_axis, up_hint, lateral_hint)
    side_m = bracket.side_m if bracket.side_m is not None else tube_radius_m + CAMERA_BOX_M[1] / 2 + CAMERA_SIDE_CLEARANCE_M
    up_m = bracket.up_m if bracket.up_m is not None else tube_radius_m + CAMERA_BOX_M[2] / 2
    pitch = math.radians(bracket.pitch_deg)
    view = math.cos(pitch) * along - math.sin(pitch) * up
    camera_up = math.sin(pitch) * along + math.cos(pitch) * up
    m = np.eye(4)
    m[:3, 0] = view
    m[:3, 2] = camera_up
    m[:3, 1] = np.cross(camera_up, view)
    m[:3, 3] = bracket.along_fraction * link_length_m * along + side_m * side + up_m * up
    if bracket.up_m is None and camera_height_m is not None:
        m[:3, 3] += max(0.0, bracket.min_height_m - camera_height_m(m[:3, 3])) * up
    return m


def generated_urdf_text(name: str, *, tool: TorchTool | None = None) -> str:
    """The generated URDF of a zoo arm (see the module docstring), as text.

    Parameters
    ----------
    name : str
        A key of :data:`ZOO_ARMS`.
    tool : TorchTool, optional
        Instead of the arm's default tool (``sim._views.choose_tool`` tries candidates so).

    Raises
    ------
    ValueError, FileNotFoundError
        Unknown arm, or the package's URDF is missing.
    """
    arm = _arm(name)
    source = source_urdf_path(name)
    tree = _Tree.parse(source)

    # Drop what is not the arm: extra actuated joints with their subtree.
    dropped: set[str] = set()
    for jname in arm.drop_joints:
        joint = next((j for j in tree.joints.values() if j.get("name") == jname), None)
        if joint is None:
            raise ValueError(f"{source}: no joint {jname!r} to drop")
        dropped.update(tree.subtree(joint.find("child").get("link")))
    # An identity fixed joint from a root without geometry ("world") is dropped too.
    root_link = tree.root_link
    root_children = tree.children.get(root_link, [])
    if (len(root_children) == 1 and root_children[0].get("type") == "fixed"
            and np.array_equal(_origin_matrix(root_children[0].find("origin")), np.eye(4))
            and tree.links[root_link].find("collision") is None and tree.links[root_link].find("visual") is None):
        dropped.add(root_link)
        root_link = root_children[0].find("child").get("link")

    robot = ET.Element("robot", name=tree.root.get("name"))
    for material, rgba in (("zoo_blue", "0.30 0.55 0.80 1"), ("zoo_grey", "0.25 0.25 0.25 1"),
                           ("copper", "0.72 0.45 0.20 1"), ("camera_black", "0.08 0.08 0.08 1")):
        ET.SubElement(ET.SubElement(robot, "material", name=material), "color", rgba=rgba)
    kept_links: dict[str, ET.Element] = {}
    for lname, link in tree.links.items():
        if lname in dropped:
            continue
        new = ET.SubElement(robot, "link", name=lname)
        inertial = link.find("inertial")
        if inertial is not None and float(inertial.find("mass").get("value")) > 0:
            new.append(copy.deepcopy(inertial))
        else:
            _inertial(new, 0.001)
        kept_links[lname] = new
    for joint in tree.root.findall("joint"):
        if joint.find("child").get("link") in dropped or joint.find("parent").get("link") in dropped:
            continue
        kept = copy.deepcopy(joint)
        robot.append(kept)

    # Kinematic structure at zero for the sizing.
    chain = [j for j in _chain(tree) if j.find("child").get("link") not in dropped]
    if len(chain) != 6:
        raise ValueError(f"{source}: robot {name!r} has {len(chain)} arm joints after dropping {arm.drop_joints}; expected 6")
    chain_links = [j.find("child").get("link") for j in chain]
    has_tool0 = "tool0" in tree.links and "tool0" not in dropped
    if not has_tool0:
        if arm.tool0_parent is None:
            raise ValueError(f"{source} has no tool0 and robot {name!r} names no tool0_parent")
    tool0_parent = tree.joints["tool0"].find("parent").get("link") if has_tool0 else arm.tool0_parent
    last = chain_links[-1]
    if has_tool0:
        last_from_tool0 = _static_offset(tree, last, "tool0")
    else:
        last_from_tool0 = _static_offset(tree, last, tool0_parent) @ _origin_matrix(
            ET.Element("origin", xyz=_fmt(arm.tool0_xyz), rpy=_fmt(arm.tool0_rpy)))
    # offset of each chain link to the next joint (the last: to tool0), in its own frame
    offsets = []
    for i, link in enumerate(chain_links):
        if i + 1 < len(chain_links):
            nxt = chain[i + 1]
            parent_of_next = nxt.find("parent").get("link")
            m = _static_offset(tree, link, parent_of_next) @ _origin_matrix(nxt.find("origin"))
        else:
            m = last_from_tool0
        offsets.append(m[:3, 3])
    total_length_m = float(sum(np.linalg.norm(o) for o in offsets[1:]) + np.linalg.norm(_origin_matrix(chain[1].find("origin"))[:3, 3]))
    r_proximal = PROXIMAL_RADIUS_PER_M * total_length_m
    # The wrist housings may not reach into each other's or the forearm's: at most WRIST_RADIUS_CAP of the
    # shortest wrist offset (the UR10's would otherwise overlap its forearm by 6 mm).
    wrist_offsets = [float(np.linalg.norm(o)) for o in offsets[3:] if np.linalg.norm(o) > MIN_TUBE_LENGTH_M]
    r_wrist = min(WRIST_RADIUS_PER_M * total_length_m, WRIST_RADIUS_CAP * min(wrist_offsets, default=np.inf))
    if arm.camera_link not in chain_links:
        raise ValueError(f"{source}: camera link {arm.camera_link!r} is not one of the arm links {chain_links}")
    camera_index = chain_links.index(arm.camera_link)

    # Base: a pillar from the floor to the first joint.
    first_origin = _static_offset(tree, root_link, chain[0].find("parent").get("link")) @ _origin_matrix(chain[0].find("origin"))
    height = float(first_origin[2, 3])
    if height > MIN_TUBE_LENGTH_M:
        _shape(kept_links[root_link], "cylinder", (first_origin[0, 3], first_origin[1, 3], height / 2), np.eye(3),
               {"radius": BASE_RADIUS_FRACTION * r_proximal, "length": height}, "zoo_grey")
    for i, (joint, link) in enumerate(zip(chain, chain_links)):
        r = r_proximal if i <= camera_index else r_wrist
        axis = _vec(joint.find("axis").get("xyz") if joint.find("axis") is not None else "1 0 0")
        _shape(kept_links[link], "cylinder", (0, 0, 0), _rotation_z_to(axis), {"radius": r, "length": 2 * r}, "zoo_blue")
        start = np.zeros(3)
        offset = offsets[i]
        order = np.argsort(-np.abs(offset), kind="stable")
        for k, a in enumerate(order):
            if abs(offset[a]) < MIN_TUBE_LENGTH_M:
                continue
            end = start.copy()
            end[a] = offset[a]
            direction = np.zeros(3)
            direction[a] = np.sign(offset[a])
            _shape(kept_links[link], "cylinder", (start + end) / 2, _rotation_z_to(direction),
                   {"radius": TUBE_RADIUS_FRACTION * r, "length": abs(offset[a])}, "zoo_blue")
            if np.linalg.norm(end - offset) > MIN_TUBE_LENGTH_M:  # a bend: round it
                _shape(kept_links[link], "sphere", end, np.eye(3), {"radius": TUBE_RADIUS_FRACTION * r}, "zoo_blue")
            start = end

    # base and tool0, where the package has none.
    if "base" not in kept_links:
        kept_links["base"] = _link(robot, "base")
        _fixed(robot, root_link, "base")
    if not has_tool0:
        kept_links["tool0"] = _link(robot, "tool0")
        _fixed(robot, arm.tool0_parent, "tool0", arm.tool0_xyz, pin.rpy.rpyToMatrix(*arm.tool0_rpy))

    _add_torch(robot, arm.tool if tool is None else tool)

    # The camera on the link before the wrist.
    source_model = pin.buildModelFromUrdf(str(source))
    source_data = source_model.createData()
    q_ready = _ready_for_model(source_model, chain, arm)
    pin.framesForwardKinematics(source_model, source_data, q_ready)
    world_from_camera_link = source_data.oMf[source_model.getFrameId(arm.camera_link, pin.FrameType.BODY)]
    up_hint = world_from_camera_link.rotation.T @ np.array([0.0, 0.0, 1.0])
    camera_axis = _vec(chain[camera_index].find("axis").get("xyz"))
    wrist_link = chain_links[min(camera_index + 2, len(chain_links) - 1)]
    camera_link_from_wrist = world_from_camera_link.inverse() * source_data.oMf[source_model.getFrameId(wrist_link, pin.FrameType.BODY)]
    along, side, _ = _bracket_axes(offsets[camera_index], camera_axis, up_hint, camera_link_from_wrist.translation)
    mount = camera_mount_placement(
        along_m=offsets[camera_index], joint_axis=camera_axis, up_hint=up_hint, lateral_hint=camera_link_from_wrist.translation,
        link_length_m=float(np.linalg.norm(offsets[camera_index])), tube_radius_m=TUBE_RADIUS_FRACTION * r_proximal, bracket=arm.bracket,
        camera_height_m=lambda point: float((world_from_camera_link.act(point))[2]),
    )
    camera = _link(robot, "camera_mount", mass_kg=0.75)
    _shape(camera, "box", (CAMERA_BOX_CENTRE_X_M, 0, 0), np.eye(3), {"size": _fmt(CAMERA_BOX_M)}, "camera_black")
    _fixed(robot, arm.camera_link, "camera_mount", mount[:3, 3], mount[:3, :3])
    # The bracket, on the camera link: an arm out to the side from the link's axis, and a post up to the camera body.
    foot = float(mount[:3, 3] @ along) * along + float(mount[:3, 3] @ side) * side
    body_bottom = mount[:3, :3] @ np.array([CAMERA_BOX_CENTRE_X_M, 0.0, -CAMERA_BOX_M[2] / 2]) + mount[:3, 3]
    for start, end in ((float(mount[:3, 3] @ along) * along, foot), (foot, body_bottom)):
        if np.linalg.norm(end - start) > MIN_TUBE_LENGTH_M:
            _shape(kept_links[arm.camera_link], "cylinder", (start + end) / 2, _rotation_z_to(end - start),
                   {"radius": BRACKET_RADIUS_M, "length": float(np.linalg.norm(end - start))}, "zoo_grey")
    _link(robot, "camera_optical")
    _fixed(robot, "camera_mount", "camera_optical", rotation=pin.rpy.rpyToMatrix(-math.pi / 2, 0.0, -math.pi / 2))

    ET.indent(robot)
    header = (
        f"\n  Generated by cubecal (robots/_zoo.py) for the twin: robot {name!r}, {arm.description}.\n"
        f"  Kinematics: every <joint> of {DISTRIBUTION} {_version()} robots/{arm.source}, copied verbatim.\n"
        "  Geometry: cylinders and spheres sized from the link lengths (see robots/_zoo.py); the meshes are dropped.\n"
        f"  Added: base, tool0 (if missing), torch/torch_tip/tcp, camera_mount/camera_optical on {arm.camera_link}.\n"
        "  camera_optical: x right, y down, z forward. Units: metres, radians, kilograms.\n  "
    )
    return '<?xml version="1.0"?>\n<!--' + header + "-->\n" + ET.tostring(robot, encoding="unicode") + "\n"


def _version() -> str:
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - the source was found by path
        return "(version unknown)"


def _ready_for_model(model: pin.Model, chain: list[ET.Element], arm: ZooArm) -> np.ndarray:
    """The arm's ready angles as a configuration of ``model`` (which may have more joints)."""
    q = pin.neutral(model)
    for joint, angle_deg in zip(chain, arm.ready_deg):
        jid = model.getJointId(joint.get("name"))
        q[model.idx_qs[jid]] = math.radians(angle_deg)
    return q


def _add_torch(robot: ET.Element, tool: TorchTool) -> None:
    """The torch, torch_tip and tcp links on tool0 (see :class:`TorchTool`)."""
    bend = math.radians(tool.bend_deg)
    neck_dir = np.array([math.sin(bend), 0.0, math.cos(bend)])
    body_end = np.array([0.0, 0.0, tool.body_length_m])
    neck_rot = pin.rpy.rpyToMatrix(0.0, bend, 0.0)
    torch = _link(robot, "torch", mass_kg=0.5)
    _shape(torch, "cylinder", body_end / 2, np.eye(3), {"radius": tool.body_radius_m, "length": tool.body_length_m}, "zoo_grey")
    _shape(torch, "cylinder", body_end + neck_dir * tool.neck_length_m / 2, neck_rot,
           {"radius": tool.neck_radius_m, "length": tool.neck_length_m}, "copper")
    _fixed(robot, "tool0", "torch")
    tip = _link(robot, "torch_tip", mass_kg=0.01)
    _shape(tip, "cylinder", body_end + neck_dir * (tool.neck_length_m + tool.tip_length_m / 2), neck_rot,
           {"radius": tool.tip_radius_m, "length": tool.tip_length_m}, "copper")
    _fixed(robot, "torch", "torch_tip")
    _link(robot, "tcp")
    _fixed(robot, "torch_tip", "tcp", body_end + neck_dir * (tool.neck_length_m + tool.tip_length_m), neck_rot)


def align_tool_roll(tcp_in_root, q_rad: np.ndarray) -> np.ndarray:
    """``q_rad`` with the last joint turned so that the tcp's x axis points away from the first joint's axis.

    The touching program holds the tool so (``sim._touch``); a ready pose that
    already does makes its first move a straight lift. ``tcp_in_root(q)`` gives
    root_from_tcp (4, 4). The turn is the root of the bearing difference
    within +-45 deg of the given angle.
    """
    from scipy.optimize import brentq

    def mismatch(delta: float) -> float:
        q = np.array(q_rad, float)
        q[-1] += delta
        m = tcp_in_root(q)
        return math.remainder(math.atan2(m[1, 0], m[0, 0]) - math.atan2(m[1, 3], m[0, 3]), 2 * math.pi)

    limit = math.radians(45.0)
    if mismatch(-limit) * mismatch(limit) > 0:
        return np.array(q_rad, float)
    q = np.array(q_rad, float)
    q[-1] += brentq(mismatch, -limit, limit, xtol=1e-14)
    return q


# ------------------------------------------------------------------ the cache


def _cache_dir() -> Path:
    base = os.environ.get(CACHE_ENV)
    if base:
        return Path(base) / "robots"
    xdg = os.environ.get("XDG_CACHE_HOME")
    home = Path(xdg) if xdg else Path.home() / ".cache"
    return home / "cubecal" / "robots"


def generated_urdf_path(name: str, *, tool: TorchTool | None = None) -> Path:
    """Path of the generated URDF of a zoo arm, written on first use.

    The file is ``<cache>/robots/<name>-<sha256[:12]>.urdf`` where ``<cache>``
    is ``$CUBECAL_CACHE_DIR``, else ``$XDG_CACHE_HOME/cubecal``, else
    ``~/.cache/cubecal`` (the system's temporary folder if that is not
    writable). It is written atomically, so concurrent processes are safe.
    """
    text = generated_urdf_text(name, tool=tool)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    for folder in (_cache_dir(), Path(tempfile.gettempdir()) / f"cubecal-{os.getuid() if hasattr(os, 'getuid') else 'user'}" / "robots"):
        path = folder / f"{name}-{digest}.urdf"
        if path.is_file() and path.read_text() == text:
            return path
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{name}-", suffix=".urdf", dir=folder)
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, path)
            return path
        except OSError:
            continue
    raise OSError(f"could not write the generated URDF of {name!r} to {_cache_dir()} or the temporary folder")
