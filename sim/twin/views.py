"""Camera views of the target, and each robot's default capture pose and target placement.

A **view** puts the camera's optical centre (``camera_optical``: x right, y
down, z forward) at ``distance_m`` from the target's centre (the centre of its
bounding box), looking at it (the optical axis through the centre), from
``elevation_deg`` above the table plane, at ``azimuth_deg`` about the vertical.
The azimuth is measured in the target's frame, from the side the robot's
default view sees it from: 0 is the default view's side, positive turns the
camera counter-clockwise (seen from above) around the target.

Degrees of freedom
------------------
The camera sits on the link before the wrist, so only the first three joints
move it; the wrist joints keep their starting angles. A view fixes five
numbers (the position, three, and the optical axis, two; the roll about the
axis is free). With the target where a scene has it, three joints reach only
the views along a curve: :func:`capture_joints_for_view` solves them exactly
when the view is on it and raises ``ValueError`` otherwise. What is always
possible is the converse: hold the camera at the view's elevation and put the
target where the camera then sees it at the view's distance and azimuth
(:func:`placement_for_view`, three joints for three conditions, the target's
position and yaw for the rest). ``TwinConfig(camera_view=...)`` does that when
it is given no placement (:func:`resolve_cell`).

Defaults
--------
:func:`robot_defaults` gives each robot's capture joints, target placement and
view. The LR Mate's are hand-chosen (README, "The camera bracket and the
capture pose"). A zoo arm's are found by :func:`derive_defaults`, a search in a
fixed order (so the same every run): views from ``SEARCH_DISTANCES_M`` x
``SEARCH_ELEVATIONS_DEG``, nearest to (``PREFERRED_DISTANCE_M``,
``PREFERRED_ELEVATION_DEG``) first; for each, the target is placed for the view
straight in front of the robot (:func:`placement_for_view`, front faces toward
the camera; of the solutions, the first in order of distance from
``PREFERRED_REACH_FRACTION`` of the reach that passes 1.), and the view is
accepted when

1. the target stands on the table, clear of the cell's background boxes and
   within the arm's reach;
2. :func:`capture_joints_for_view` reaches it with every link at least
   ``CAPTURE_CLEARANCE_M`` from the world and no two non-adjacent links of
   the arm within ``SELF_CLEARANCE_M`` (wrist postures tried in order);
3. the camera sees the whole target: every corner of its mesh in the image
   (``IMAGE_MARGIN_FRACTION`` from the border) and within the camera's
   working range (the Zivid's 0.6-1.6 m, ``RANGE_MARGIN_M`` inside), and no
   ray to the target's camera-facing faces is blocked by the robot;
4. the touching program (``sim.cell.touch``) touches all 15 vertices from the
   ready pose without a collision, and the arm never hits itself on the way.

The results are cached in memory and on disk (beside the generated URDFs,
keyed by a hash of the URDF, the target and the search's settings); the cache
only saves time, the search gives the same answer every run.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import calib
from calib import InputError, apply_transform, invert_transform
from robots import Robot, load_robot

from ..sensors.camera import CameraProfile, get_profile
from ..cell.bullet import p
from ..cell.scene import BACKGROUND_BOXES, Scene, SetupError, TargetPlacement

__all__ = [
    "View",
    "RobotDefaults",
    "capture_joints_for_view",
    "placement_for_view",
    "measure_view",
    "robot_defaults",
    "derive_defaults",
    "choose_tool",
    "target_visibility",
    "table_view",
    "TABLE_DOMINANCE_RATIO",
    "capture_problems",
    "self_collisions",
    "target_centre_world",
    "check_default_view",
    "check_view_range",
    "default_cell",
    "check_camera_view",
    "ResolvedCell",
    "resolve_cell",
    "DEFAULT_CAPTURE_JOINTS_DEG",
]

#: Every link must stay this far from the table, the target and the background at a capture pose (metres).
CAPTURE_CLEARANCE_M = 0.005
#: Links of the arm that are not neighbours must stay this far apart (metres).
SELF_CLEARANCE_M = 0.001
#: The camera's IK tolerances (metres, radians).
VIEW_TOL_M = 1e-10
VIEW_TOL_RAD = 1e-9
#: Seed of the IK restarts of a view solve.
VIEW_IK_SEED = 20240611
#: The default view's bearing seen from the target, in the target frame, for the zoo: the front faces' bisector.
FRONT_BEARING_DEG = 45.0

# The search (module docstring). The camera profile whose working range the view must respect:
SEARCH_CAMERA = "zivid-one-plus-m"
SEARCH_DISTANCES_M = tuple(round(0.65 + 0.05 * i, 2) for i in range(18))  # 0.65 .. 1.50
SEARCH_ELEVATIONS_DEG = tuple(float(e) for e in range(30, 71, 5))
PREFERRED_DISTANCE_M = 0.9
PREFERRED_ELEVATION_DEG = 45.0
#: One 0.1 m of distance weighs like 5 degrees of elevation in the search order.
DISTANCE_STEP_M = 0.1
ELEVATION_STEP_DEG = 5.0
#: Wrist postures tried at the capture pose: offsets of the first wrist joint from the ready pose, degrees.
WRIST_OFFSETS_DEG = (0.0, 90.0, -90.0, 180.0)
#: Where the target may stand (metres): its centre this far inside the table's edge and from background boxes,
#: and between these fractions of the arm's reach from the first joint's axis.
TABLE_MARGIN_M = 0.10
BACKGROUND_MARGIN_M = 0.08
REACH_FRACTION = (0.30, 0.85)
#: Of several placements for a view, the search takes the one nearest this fraction of the reach.
PREFERRED_REACH_FRACTION = 0.55
IMAGE_MARGIN_FRACTION = 0.05
RANGE_MARGIN_M = 0.02
#: A ray to a face sample counts as reaching it if it hits the target within this of the sample (metres).
RAY_HIT_TOL_M = 1e-4
#: Part of the disk cache's key: bump it whenever the search's logic changes.
SEARCH_VERSION = 2


@dataclass(frozen=True)
class View:
    """A camera view of the target (see the module docstring). Metres and degrees.

    Attributes
    ----------
    distance_m : float, metres
        From the target's centre (its bounding box's centre) to the camera's optical centre (``camera_optical``:
        x right, y down, z forward), the optical axis through the target's centre.
    elevation_deg : float, degrees
        Above the table plane, in (0, 90).
    azimuth_deg : float, degrees
        About the vertical, in the target's frame, from the robot's default view's side (0); positive turns the
        camera counter-clockwise seen from above.

    Raises
    ------
    ValueError
        A distance that is not positive, an elevation outside (0, 90) degrees, or a non-finite value.
    """

    distance_m: float
    elevation_deg: float
    azimuth_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.distance_m) and self.distance_m > 0):
            raise InputError(f"a view's distance must be a positive number of metres; got {self.distance_m!r}")
        if not (math.isfinite(self.elevation_deg) and 0.0 < self.elevation_deg < 90.0):
            raise InputError(f"a view's elevation must be between 0 and 90 degrees above the table; got {self.elevation_deg!r}")
        if not math.isfinite(self.azimuth_deg):
            raise InputError(f"a view's azimuth must be a finite number of degrees; got {self.azimuth_deg!r}")

    def __str__(self) -> str:
        return f"view (distance {self.distance_m:.4g} m, elevation {self.elevation_deg:.4g} deg, azimuth {self.azimuth_deg:.4g} deg)"


@dataclass(frozen=True, eq=False)
class RobotDefaults:
    """A robot's default capture pose and target placement.

    Attributes
    ----------
    robot : str
    capture_joints_deg : (6,) tuple, degrees, URDF joint angles
    placement : TargetPlacement
    view : View
        The view at those joints (the LR Mate's is measured: its optical axis passes ``off_axis_deg`` from the centre).
    bearing_from_target_deg : float
        Bearing of the camera seen from the target's centre, in the target frame, at the default view: azimuth 0.
    off_axis_deg : float
        Angle between the optical axis and the direction to the target's centre at the default pose.
    derivation : str
    """

    robot: str
    capture_joints_deg: tuple[float, ...]
    placement: TargetPlacement
    view: View
    bearing_from_target_deg: float
    off_axis_deg: float
    derivation: str


# ------------------------------------------------------------------ geometry


def _target_centre_target(target: calib.Target) -> np.ndarray:
    lo, hi = target.bounds_m()
    return (lo + hi) / 2


def target_centre_world(target: calib.Target, placement: TargetPlacement) -> np.ndarray:
    """(3,) the centre of the target's bounding box, world frame (the robot's root link), metres."""
    return apply_transform(placement.world_from_target(target), _target_centre_target(target)[None])[0]


def _bearing_deg(vector: np.ndarray) -> float:
    return math.degrees(math.atan2(vector[1], vector[0]))


def _wrap_deg(angle_deg: float) -> float:
    return (angle_deg + 180.0) % 360.0 - 180.0


def _world_from_camera(robot: Robot, q_rad: np.ndarray) -> np.ndarray:
    return robot.fk(q_rad, "camera_optical", reference=robot.root_frame)


def measure_view(robot: Robot, target: calib.Target, placement: TargetPlacement, q_rad: np.ndarray, *,
                 bearing_from_target_deg: float | None = None) -> tuple[View, float]:
    """The view the camera has at ``q_rad``, and how far its optical axis passes from the target's centre.

    Parameters
    ----------
    q_rad : (6,) float array, radians, URDF joint angles
    bearing_from_target_deg : float, optional
        Azimuth 0 (see the module docstring); the robot's default if omitted.

    Returns
    -------
    view : View
        Distance and elevation of the optical centre seen from the target's centre; azimuth from the default side.
    off_axis_deg : float
        Angle between the optical axis and the direction from the optical centre to the target's centre.
    """
    if bearing_from_target_deg is None:
        bearing_from_target_deg = robot_defaults(robot.name).bearing_from_target_deg
    world_from_camera = _world_from_camera(robot, q_rad)
    centre = target_centre_world(target, placement)
    offset = world_from_camera[:3, 3] - centre
    distance = float(np.linalg.norm(offset))
    elevation = math.degrees(math.asin(offset[2] / distance))
    azimuth = _wrap_deg(_bearing_deg(offset) - placement.yaw_deg - bearing_from_target_deg)
    axis = world_from_camera[:3, 2]
    off_axis = math.degrees(math.atan2(float(np.linalg.norm(np.cross(-offset, axis))), float(-offset @ axis)))
    return View(distance, elevation, azimuth), off_axis


def _view_goal(target: calib.Target, placement: TargetPlacement, view: View, bearing_from_target_deg: float) -> np.ndarray:
    """world_from_camera_optical (4, 4) of a view; its roll (x, y about z) is arbitrary: x horizontal."""
    centre = target_centre_world(target, placement)
    bearing = math.radians(placement.yaw_deg + bearing_from_target_deg + view.azimuth_deg)
    elevation = math.radians(view.elevation_deg)
    out = np.array([math.cos(elevation) * math.cos(bearing), math.cos(elevation) * math.sin(bearing), math.sin(elevation)])
    z = -out
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    goal = np.eye(4)
    goal[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    goal[:3, 3] = centre + view.distance_m * out
    return goal


# ------------------------------------------------------------------ collisions and visibility


def _rigid_groups(scene: Scene) -> tuple[dict[int, int], dict[int, int]]:
    """pybullet link index -> rigid group id (links joined by fixed joints), and group -> parent group."""
    cid = scene.client
    parent = {}
    fixed = {}
    for j in range(p.getNumJoints(scene.robot_id, physicsClientId=cid)):
        info = p.getJointInfo(scene.robot_id, j, physicsClientId=cid)
        parent[j] = info[16]
        fixed[j] = info[2] == p.JOINT_FIXED
    group: dict[int, int] = {-1: -1}

    def group_of(link: int) -> int:
        if link not in group:
            group[link] = group_of(parent[link]) if fixed[link] else link
        return group[link]

    for j in parent:
        group_of(j)
    group_parent = {g: (group[parent[g]] if g >= 0 else None) for g in set(group.values())}
    return group, group_parent


def self_collisions(scene: Scene, *, clearance_m: float = SELF_CLEARANCE_M) -> list[tuple[str, str, float]]:
    """Pairs of robot links closer than ``clearance_m`` at the scene's current joints: (link, link, distance m).

    Links joined by fixed joints form one rigid body; a body and its parent or child body are neighbours and are
    not checked (their housings meet at the joint by design), nor are the robot's ``allowed_self_contacts``.
    """
    cid = scene.client
    group, group_parent = _rigid_groups(scene)
    names = {i: n for n, i in scene.link_index.items()}
    names[-1] = scene.robot.root_frame
    shaped = [i for i in sorted(names) if p.getCollisionShapeData(scene.robot_id, i, physicsClientId=cid)]
    out = []
    for a_k, a in enumerate(shaped):
        for b in shaped[a_k + 1:]:
            ga, gb = group[a], group[b]
            if ga == gb or group_parent.get(ga) == gb or group_parent.get(gb) == ga:
                continue
            if frozenset((names[a], names[b])) in scene.robot.allowed_self_contacts:
                continue
            pts = p.getClosestPoints(scene.robot_id, scene.robot_id, clearance_m, linkIndexA=a, linkIndexB=b, physicsClientId=cid)
            if pts:
                out.append((names[a], names[b], float(min(pt[8] for pt in pts))))
    return out


def capture_problems(scene: Scene, q_rad: np.ndarray) -> list[str]:
    """Why a capture pose is not collision-free (empty if it is): links near the world, links near each other."""
    scene.set_joints(q_rad)
    problems = [f"link {name} is {d * 1e3:.1f} mm from the table, the target or the background"
                for name, d in scene.clearance_m(max_distance_m=CAPTURE_CLEARANCE_M).items() if d < CAPTURE_CLEARANCE_M]
    problems += [f"links {a} and {b} are {d * 1e3:.1f} mm apart" for a, b, d in self_collisions(scene)]
    return problems


def target_visibility(scene: Scene, q_rad: np.ndarray, *, camera: str = SEARCH_CAMERA) -> dict:
    """How the camera sees the target at ``q_rad``.

    Returns
    -------
    dict
        ``in_image`` (every mesh corner inside the image, ``IMAGE_MARGIN_FRACTION`` from the border),
        ``depth_min_m`` / ``depth_max_m`` (of the mesh corners, optical z), ``in_range`` (within the camera's
        working range, ``RANGE_MARGIN_M`` inside), ``rays`` (rays cast to samples of the camera-facing faces),
        ``blocked_by_robot`` (of those, how many hit the robot first) and ``visible`` (all of it).
    """
    from .render import raycast_world

    profile = get_profile(camera)
    intr = profile.intrinsics
    scene.set_joints(q_rad)
    world_from_camera = scene.world_from_link("camera_optical")
    camera_from_world = invert_transform(world_from_camera)
    camera_from_target = camera_from_world @ scene.world_from_target
    corners = apply_transform(camera_from_target, scene.mesh_vertices)
    z = corners[:, 2]
    u = intr.fx_px * corners[:, 0] / z + intr.cx_px
    v = intr.fy_px * corners[:, 1] / z + intr.cy_px
    mu, mv = IMAGE_MARGIN_FRACTION * intr.width_px, IMAGE_MARGIN_FRACTION * intr.height_px
    in_image = bool(np.all(z > 0) and np.all((u >= mu) & (u <= intr.width_px - 1 - mu) & (v >= mv) & (v <= intr.height_px - 1 - mv)))
    in_range = bool(z.min() >= profile.min_range_m + RANGE_MARGIN_M and z.max() <= profile.max_range_m - RANGE_MARGIN_M)
    # Samples on each camera-facing triangle of the mesh (barycentric grid), in the camera frame.
    a, b, c = (corners[scene.mesh_triangles[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    facing = np.einsum("ij,ij->i", normals, -a) > 0
    weights = np.array([(i, j, 6 - i - j) for i in range(1, 6) for j in range(1, 6 - i)], float) / 6.0
    samples = np.concatenate([w[0] * a[facing] + w[1] * b[facing] + w[2] * c[facing] for w in weights])
    world = raycast_world(scene, camera_from_world)
    distance = np.linalg.norm(samples, axis=1)
    t, _, body = world.cast(np.zeros_like(samples), samples / distance[:, None])
    blocked = int(np.count_nonzero((body == scene.robot_id) & (t < distance - RAY_HIT_TOL_M)))
    return {"in_image": in_image, "in_range": in_range, "depth_min_m": float(z.min()), "depth_max_m": float(z.max()),
            "rays": int(len(samples)), "blocked_by_robot": blocked, "visible": in_image and in_range and blocked == 0}


#: A capture pose must show the table over at least this many times the pixels of any other static body (a wall, a tote):
#: the calibrator takes the cloud's dominant plane for the table (``--table-candidates 1``), and a fused cloud samples
#: surfaces by area, not by pixel, so a margin over 1 keeps a table seen at a grazing angle from losing to a wall.
TABLE_DOMINANCE_RATIO = 1.5
#: The coarse grid of pixel rays (columns, rows) that :func:`table_view` casts.
TABLE_VIEW_GRID = (64, 48)


def table_view(scene: Scene, q_rad: np.ndarray, *, camera: str = SEARCH_CAMERA) -> dict:
    """How much of the camera's image the table fills at ``q_rad``, against the other static bodies.

    Casts a coarse grid of pixel rays (``TABLE_VIEW_GRID``) within the camera's range. Returns a dict: ``rays``,
    ``table`` (rays that meet the table first), ``largest_other`` (the most rays any other static body meets first),
    ``largest_other_name`` and ``table_dominates`` (``table >= TABLE_DOMINANCE_RATIO * largest_other``).
    """
    from .render import raycast_world

    profile = get_profile(camera)
    intr = profile.intrinsics
    scene.set_joints(q_rad)
    camera_from_world = invert_transform(scene.world_from_link("camera_optical"))
    columns, rows = TABLE_VIEW_GRID
    u, v = np.meshgrid(np.linspace(0.0, intr.width_px - 1.0, columns), np.linspace(0.0, intr.height_px - 1.0, rows))
    rays = np.stack([(u - intr.cx_px) / intr.fx_px, (v - intr.cy_px) / intr.fy_px, np.ones_like(u)], axis=-1).reshape(-1, 3)
    t, _, body = raycast_world(scene, camera_from_world).cast(np.zeros_like(rays), rays / np.linalg.norm(rays, axis=1)[:, None])
    depth = t / np.linalg.norm(rays, axis=1)  # the ray's z: t along a unit ray over the ray's length at unit z
    body = np.where(np.isfinite(t) & (depth <= profile.max_range_m), body, -1)
    counts = {name: int(np.count_nonzero(body == b)) for name, _, _, b in scene.static_boxes}
    table = counts.pop("table")
    other_name = max(counts, key=counts.get) if counts else ""
    other = counts.get(other_name, 0)
    return {"rays": int(len(rays)), "table": table, "largest_other": other, "largest_other_name": other_name,
            "table_dominates": bool(table >= TABLE_DOMINANCE_RATIO * other)}


# ------------------------------------------------------------------ capture joints for a view


def _check_camera_joints(robot: Robot) -> tuple[int, ...]:
    moving = robot.joints_moving("camera_optical")
    if not moving:
        raise InputError(f"robot {robot.name!r}: camera_optical does not move with any joint")
    return moving


def _solve_view(robot: Robot, scene: Scene, view: View, *, bearing_from_target_deg: float, q0_rad: np.ndarray) -> np.ndarray:
    goal = _view_goal(scene.target, scene.placement, view, bearing_from_target_deg)
    moving = _check_camera_joints(robot)
    result = robot.ik(goal, frame="camera_optical", reference=robot.root_frame, q0_rad=q0_rad, free_z_rotation=True,
                      tol_m=VIEW_TOL_M, tol_rad=VIEW_TOL_RAD, rng=np.random.default_rng(VIEW_IK_SEED))
    if not result.converged:
        names = ", ".join(robot.joint_names[i] for i in moving)
        hint = ""
        if len(moving) < 5:
            hint = (f"; camera_optical moves with {len(moving)} joints ({names}) and a view fixes 5 numbers, so with the target "
                    "where the scene has it only the views along one curve are reachable: let the target be placed for the "
                    "view (sim.twin.views.placement_for_view, or TwinConfig(camera_view=...) without a placement)")
        raise SetupError(
            f"{view} is unreachable for robot {robot.name!r} with the target at {tuple(round(c, 4) for c in scene.placement.center_xy_m)} m, "
            f"yaw {scene.placement.yaw_deg:.4g} deg: the closest camera pose found misses it by {result.position_error_m * 1e3:.3g} mm "
            f"and {math.degrees(result.rotation_error_rad):.3g} deg{hint}"
        )
    q = np.array(q0_rad, float)
    q[list(moving)] = result.q_rad[list(moving)]  # the wrist keeps its starting angles
    problems = capture_problems(scene, q)
    if problems:
        raise SetupError(f"{view} of robot {robot.name!r} collides at joints {np.degrees(q).round(2).tolist()} deg: {'; '.join(problems)}")
    return q


def capture_joints_for_view(robot: Robot, scene: Scene, *, distance_m: float, elevation_deg: float, azimuth_deg: float = 0.0,
                            q0_rad=None) -> np.ndarray:
    """URDF joint angles that give the camera a view of the scene's target, collision-free.

    Solved by the robot's IK on ``camera_optical`` (x right, y down, z forward) with the roll about the optical
    axis free; the joints that do not move the camera (the wrist) keep ``q0_rad``'s angles.

    Parameters
    ----------
    robot : Robot
        The scene's robot.
    scene : Scene
        Gives the target's placement and the world to check collisions against.
    distance_m : float, metres
        From the optical centre to the target's centre (the centre of its bounding box).
    elevation_deg : float, degrees
        Of the optical centre above the table plane, seen from the target's centre (0-90).
    azimuth_deg : float, degrees
        About the vertical, in the target's frame, from the side of the robot's default view (module docstring).
    q0_rad : (6,) float array, radians, URDF joint angles, optional
        IK start and the wrist's angles; the robot's default capture joints if omitted.

    Returns
    -------
    (6,) float array, radians, URDF joint angles
        Within the joint limits; every link at least ``CAPTURE_CLEARANCE_M`` from the world, no self-collision.

    Raises
    ------
    ValueError
        If the view is invalid, unreachable (the message names it and says how close the IK came, and why a camera
        on the link before the wrist reaches few views of a fixed target) or collides.
    """
    view = View(float(distance_m), float(elevation_deg), float(azimuth_deg))
    defaults = robot_defaults(robot.name)
    q0 = np.radians(defaults.capture_joints_deg) if q0_rad is None else np.asarray(q0_rad, float)
    return _solve_view(robot, scene, view, bearing_from_target_deg=defaults.bearing_from_target_deg, q0_rad=q0)


# ------------------------------------------------------------------ target placement for a view


def _check_first_joint_vertical(robot: Robot) -> None:
    """The search turns the arm about its first joint: that must be the world's z axis through the origin."""
    q = np.asarray(robot.ready_rad)
    jac = robot.jacobian(q, "camera_optical", reference=robot.root_frame)
    position = robot.fk(q, "camera_optical", reference=robot.root_frame)[:3, 3]
    if not (np.allclose(jac[3:, 0], [0, 0, 1], atol=1e-12) and np.allclose(jac[:3, 0], np.cross([0, 0, 1], position), atol=1e-12)):
        raise InputError(f"robot {robot.name!r}: placing the target for a view needs the first joint to turn about the world's z axis")


def _placements_for_view(robot: Robot, target: calib.Target, view: View, *, bearing_deg: float, bearing_from_target_deg: float,
                         q0_rad: np.ndarray, preferred_radius_m: float) -> list[tuple[TargetPlacement, np.ndarray]]:
    """Every (placement, joints) that realises the view, the target's distance from the first axis nearest ``preferred_radius_m`` first.

    The shoulder and elbow angles are solved from ``q0_rad`` and from a 5 x 5 grid over their ranges (within
    +-180 deg), so that every branch (upper arm leaning forward or back) is found.
    """
    from scipy.optimize import least_squares

    moving = _check_camera_joints(robot)
    if moving != (0, 1, 2):
        raise InputError(f"robot {robot.name!r}: placing the target for a view needs the camera on the third link; it moves with joints {moving}")
    _check_first_joint_vertical(robot)
    lo, _ = target.bounds_m()
    centre_height = float(_target_centre_target(target)[2] - lo[2]) + Scene.TABLE_CENTER_M[2] + Scene.TABLE_HALF_EXTENTS_M[2]
    elevation = math.radians(view.elevation_deg)
    q_start = np.array(q0_rad, float)
    q = q_start.copy()

    def residual(x: np.ndarray) -> np.ndarray:
        q[1:3] = x
        world_from_camera = _world_from_camera(robot, q)
        axis_elevation = math.asin(float(np.clip(-world_from_camera[2, 2], -1, 1)))
        return np.array([axis_elevation - elevation, (world_from_camera[2, 3] - view.distance_m * math.sin(elevation) - centre_height) / view.distance_m])

    lower, upper = np.asarray(robot.lower_rad)[1:3], np.asarray(robot.upper_rad)[1:3]
    span_lo, span_hi = np.maximum(lower, -math.pi), np.minimum(upper, math.pi)
    grid = [np.array([a, b]) for a in np.linspace(span_lo[0], span_hi[0], 5) for b in np.linspace(span_lo[1], span_hi[1], 5)]
    seeds = [np.clip(q_start[1:3], lower, upper)] + grid
    solutions: list[np.ndarray] = []
    for seed in seeds:
        fit = least_squares(residual, seed, bounds=(lower, upper), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.max(np.abs(fit.fun)) >= 1e-12:
            continue
        # A joint that may turn more than a revolution stands at its equivalent angle nearest zero.
        x = np.array([a - 2 * math.pi * round(a / (2 * math.pi)) if lo_ <= a - 2 * math.pi * round(a / (2 * math.pi)) <= hi_ else a
                      for a, lo_, hi_ in zip(fit.x, lower, upper)])
        if not any(np.allclose(x, s_, atol=1e-6) for s_ in solutions):
            solutions.append(x)
    out = []
    for x in solutions:
        q = q_start.copy()
        q[1:3] = x
        world_from_camera = _world_from_camera(robot, q)
        centre = world_from_camera[:3, 3] + view.distance_m * world_from_camera[:3, 2]
        q[0] = q[0] + math.radians(_wrap_deg(bearing_deg - _bearing_deg(centre)))
        if not robot.lower_rad[0] <= q[0] <= robot.upper_rad[0]:
            continue
        world_from_camera = _world_from_camera(robot, q)
        centre = world_from_camera[:3, 3] + view.distance_m * world_from_camera[:3, 2]
        # On the bearing exactly (the turn leaves ~1e-16 m); the IK then solves the view for this placement.
        radius = math.hypot(centre[0], centre[1])
        centre[:2] = radius * math.cos(math.radians(bearing_deg)), radius * math.sin(math.radians(bearing_deg))
        camera_bearing = _bearing_deg(world_from_camera[:3, 3] - centre)
        placement = TargetPlacement(center_xy_m=(float(centre[0]), float(centre[1])),
                                    yaw_deg=_wrap_deg(camera_bearing - bearing_from_target_deg - view.azimuth_deg))
        out.append((placement, q))
    out.sort(key=lambda pq: abs(math.hypot(*pq[0].center_xy_m) - preferred_radius_m))
    return out


def placement_for_view(robot: Robot, target: calib.Target, *, distance_m: float, elevation_deg: float, azimuth_deg: float = 0.0,
                       bearing_deg: float | None = None, q0_rad=None) -> tuple[TargetPlacement, np.ndarray]:
    """Where to put the target so that the camera sees it at a view, and the joints that hold the camera there.

    The shoulder and elbow angles hold the optical axis at the view's elevation with the point ``distance_m`` along
    it at the height of the target's centre; the first joint turns the arm so that this point lies at
    ``bearing_deg``; the target's centre goes there, turned so that the camera sees it from ``azimuth_deg``.
    Of several solutions (the upper arm leaning forward or back), the one that puts the target nearest the
    robot's default distance from the first joint's axis.

    Parameters
    ----------
    robot : Robot
    target : calib.Target
    distance_m, elevation_deg, azimuth_deg : float
        The view (module docstring), metres and degrees.
    bearing_deg : float, optional
        Direction of the target's centre from the first joint's axis, about world z, degrees; the robot's default
        placement's if omitted.
    q0_rad : (6,) float array, radians, optional
        Start of the solve and the wrist's angles; the robot's default capture joints if omitted.

    Returns
    -------
    placement : TargetPlacement
    q_rad : (6,) float array, radians, URDF joint angles
        The camera's joints for the view (not yet checked for collisions; :func:`capture_joints_for_view` does).

    Raises
    ------
    ValueError
        If no joint angles within the limits hold the camera so.
    """
    view = View(float(distance_m), float(elevation_deg), float(azimuth_deg))
    defaults = robot_defaults(robot.name)
    if bearing_deg is None:
        bearing_deg = _bearing_deg(np.array(defaults.placement.center_xy_m))
    q0 = np.radians(defaults.capture_joints_deg) if q0_rad is None else np.asarray(q0_rad, float)
    found = _placements_for_view(robot, target, view, bearing_deg=float(bearing_deg), bearing_from_target_deg=defaults.bearing_from_target_deg,
                                 q0_rad=q0, preferred_radius_m=math.hypot(*defaults.placement.center_xy_m))
    if not found:
        raise SetupError(f"{view} is out of reach for robot {robot.name!r}: no joint angles within the limits hold the camera at that "
                         "elevation with the target's centre on the table at that distance")
    return found[0]


# ------------------------------------------------------------------ defaults


#: The LR Mate's capture pose (URDF joint angles, degrees): the forearm camera sees the target from about 0.92 m.
DEFAULT_CAPTURE_JOINTS_DEG = (-9.0, -32.0, -32.0, 0.0, 10.0, 0.0)
_DEFAULTS: dict[str, RobotDefaults] = {}
_LRMATE_PLACEMENT = TargetPlacement()


def robot_defaults(name: str) -> RobotDefaults:
    """The robot's default capture joints, target placement and view (module docstring), for the default target.

    Parameters
    ----------
    name : str
        One of ``robots.available_robots()``.

    Returns
    -------
    RobotDefaults
        ``capture_joints_deg`` (6,), degrees, URDF joint angles; ``placement`` (world frame: the robot's URDF
        root link, metres, degrees); the ``view`` (metres, degrees) at those joints. Cached in memory (and,
        for a zoo arm, on disk).

    Raises
    ------
    ValueError
        Unknown robot, or the search found no capture pose (the message says what was tried).
    """
    cached = _DEFAULTS.get(name)
    if cached is not None:
        return cached
    if name == "lrmate200id":
        robot = load_robot(name)
        target = calib.load_target()
        q = np.radians(DEFAULT_CAPTURE_JOINTS_DEG)
        world_from_camera = _world_from_camera(robot, q)
        offset = world_from_camera[:3, 3] - target_centre_world(target, _LRMATE_PLACEMENT)
        bearing = _bearing_deg(offset) - _LRMATE_PLACEMENT.yaw_deg
        view, off_axis = measure_view(robot, target, _LRMATE_PLACEMENT, q, bearing_from_target_deg=bearing)
        defaults = RobotDefaults(name, DEFAULT_CAPTURE_JOINTS_DEG, _LRMATE_PLACEMENT, view, bearing, off_axis,
                                 "hand-chosen (README: the camera bracket and the capture pose)")
    else:
        defaults = _cached_derivation(name)
    return _DEFAULTS.setdefault(name, defaults)


def _search_key(robot: Robot, target: calib.Target) -> str:
    settings = {
        "version": SEARCH_VERSION, "camera": SEARCH_CAMERA, "distances": SEARCH_DISTANCES_M, "elevations": SEARCH_ELEVATIONS_DEG,
        "preferred": (PREFERRED_DISTANCE_M, PREFERRED_ELEVATION_DEG, DISTANCE_STEP_M, ELEVATION_STEP_DEG), "wrist": WRIST_OFFSETS_DEG,
        "margins": (PREFERRED_REACH_FRACTION, TABLE_MARGIN_M, BACKGROUND_MARGIN_M, REACH_FRACTION, IMAGE_MARGIN_FRACTION, RANGE_MARGIN_M, CAPTURE_CLEARANCE_M, SELF_CLEARANCE_M),
        "background": BACKGROUND_BOXES, "table": (Scene.TABLE_CENTER_M, Scene.TABLE_HALF_EXTENTS_M),
    }
    text = robot.urdf_path.read_text() + Path(target.source).read_text() + json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _cached_derivation(name: str, *, robot: Robot | None = None) -> RobotDefaults:
    """:func:`derive_defaults` for the default target, through the disk cache (a failure is not cached)."""
    robot = robot or load_robot(name)
    target = calib.load_target()
    path = robot.urdf_path.parent / f"{name}-defaults-{_search_key(robot, target)}.json"
    if path.is_file():
        doc = json.loads(path.read_text())
        return RobotDefaults(name, tuple(doc["capture_joints_deg"]), TargetPlacement(tuple(doc["center_xy_m"]), doc["yaw_deg"]),
                             View(*doc["view"]), doc["bearing_from_target_deg"], doc["off_axis_deg"], doc["derivation"])
    defaults = derive_defaults(robot, target)
    doc = {"capture_joints_deg": list(defaults.capture_joints_deg), "center_xy_m": list(defaults.placement.center_xy_m),
           "yaw_deg": defaults.placement.yaw_deg, "view": [defaults.view.distance_m, defaults.view.elevation_deg, defaults.view.azimuth_deg],
           "bearing_from_target_deg": defaults.bearing_from_target_deg, "off_axis_deg": defaults.off_axis_deg, "derivation": defaults.derivation}
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-defaults-", suffix=".json", dir=path.parent)
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp, path)
    except OSError:
        pass  # the cache only saves time
    return defaults


def _search_order() -> list[View]:
    views = [View(d, e) for d in SEARCH_DISTANCES_M for e in SEARCH_ELEVATIONS_DEG]
    return sorted(views, key=lambda v: (abs(v.distance_m - PREFERRED_DISTANCE_M) / DISTANCE_STEP_M
                                        + abs(v.elevation_deg - PREFERRED_ELEVATION_DEG) / ELEVATION_STEP_DEG, v.distance_m, v.elevation_deg))


def _placement_problem(robot: Robot, placement: TargetPlacement) -> str | None:
    x, y = placement.center_xy_m
    (tx, ty, _), (hx, hy, _) = Scene.TABLE_CENTER_M, Scene.TABLE_HALF_EXTENTS_M
    if not (abs(x - tx) <= hx - TABLE_MARGIN_M and abs(y - ty) <= hy - TABLE_MARGIN_M):
        return f"the target at ({x:.3f}, {y:.3f}) m is off the table"
    for box, centre, half in BACKGROUND_BOXES:
        if abs(x - centre[0]) < half[0] + BACKGROUND_MARGIN_M and abs(y - centre[1]) < half[1] + BACKGROUND_MARGIN_M:
            return f"the target at ({x:.3f}, {y:.3f}) m stands on the {box}"
    radius = math.hypot(x, y)
    lo, hi = REACH_FRACTION[0] * robot.reach_m, REACH_FRACTION[1] * robot.reach_m
    if not lo <= radius <= hi:
        return f"the target is {radius:.3f} m from the first joint's axis, outside [{lo:.3f}, {hi:.3f}] m"
    return None


def derive_defaults(robot: Robot, target: calib.Target | None = None, *, cameras: tuple[str, ...] = (SEARCH_CAMERA,), progress=None) -> RobotDefaults:
    """Search a robot's default view, target placement and capture joints (module docstring).

    Parameters
    ----------
    robot : Robot
    target : calib.Target, optional
        The default three-cube target if omitted.
    cameras : the camera profiles that must all see the whole target from the view (the defaults use the Zivid's)
    progress : callable(str), optional
        Told about every view tried and why it was turned down.

    Raises
    ------
    ValueError
        If no view passes; the message gives the reasons of the views tried.
    """
    from ..cell.touch import TouchError, touch_vertices

    target = target or calib.load_target()
    say = progress or (lambda msg: None)
    q_ready = np.asarray(robot.ready_rad, float)
    reasons: dict[str, int] = {}
    tried = 0
    for view in _search_order():
        tried += 1
        found = _placements_for_view(robot, target, view, bearing_deg=0.0, bearing_from_target_deg=FRONT_BEARING_DEG, q0_rad=q_ready,
                                     preferred_radius_m=PREFERRED_REACH_FRACTION * robot.reach_m)
        if not found:
            reasons["no shoulder/elbow angles"] = reasons.get("no shoulder/elbow angles", 0) + 1
            continue
        problems = [_placement_problem(robot, placement) for placement, _ in found]
        if all(problems):
            reasons["target placement"] = reasons.get("target placement", 0) + 1
            say(f"{view}: {'; '.join(problems)}")
            continue
        placement, q_view = next(pq for pq, problem in zip(found, problems) if problem is None)
        with Scene(robot, target, placement) as scene:
            q_capture, why = None, []
            for offset_deg in WRIST_OFFSETS_DEG:
                q0 = q_view.copy()
                q0[3] = np.clip(q_ready[3] + math.radians(offset_deg), robot.lower_rad[3], robot.upper_rad[3])
                try:
                    q = _solve_view(robot, scene, view, bearing_from_target_deg=FRONT_BEARING_DEG, q0_rad=q0)
                except ValueError as exc:
                    why.append(f"wrist {offset_deg:+.0f}: {str(exc).split(': ', 1)[-1]}")
                    continue
                unseen = {camera: seen for camera in cameras if not (seen := target_visibility(scene, q, camera=camera))["visible"]}
                if not unseen:
                    q_capture = q
                    break
                why.append(f"wrist {offset_deg:+.0f}: not fully visible ({unseen})")
            if q_capture is None:
                reasons["capture pose"] = reasons.get("capture pose", 0) + 1
                say(f"{view}: {' | '.join(why)}")
                continue
            scene.set_joints(q_ready)
            try:
                program = touch_vertices(scene, q_start_rad=q_ready)
            except TouchError as exc:
                reasons["touches"] = reasons.get("touches", 0) + 1
                say(f"{view}: touching failed: {exc}")
                continue
            hits = []
            for q, label in program.trajectory:
                scene.set_joints(q)
                hits = self_collisions(scene)
                if hits:
                    break
            if hits:
                reasons["self-collision while touching"] = reasons.get("self-collision while touching", 0) + 1
                say(f"{view}: the arm hits itself while touching ({label}: {hits[0]})")
                continue
        _, off_axis = measure_view(robot, target, placement, q_capture, bearing_from_target_deg=FRONT_BEARING_DEG)
        return RobotDefaults(
            robot.name, tuple(float(a) for a in np.degrees(q_capture)), placement, view, FRONT_BEARING_DEG, off_axis,
            f"search: view {tried} of {len(SEARCH_DISTANCES_M) * len(SEARCH_ELEVATIONS_DEG)} in order passed ({view}); "
            f"turned down before it: {', '.join(f'{k} {v}' for k, v in reasons.items()) or 'none'}",
        )
    raise InputError(f"no default capture pose for robot {robot.name!r}: none of the {tried} views passed "
                     f"({', '.join(f'{k}: {v}' for k, v in reasons.items())})")


# ------------------------------------------------------------------ TwinConfig


def check_camera_view(camera_view) -> View:
    """The :class:`View` of a ``TwinConfig.camera_view``, (distance_m, elevation_deg), azimuth 0.

    Raises
    ------
    ValueError
        If it is not two numbers, or not a valid view.
    """
    try:
        distance_m, elevation_deg = (float(v) for v in camera_view)
    except (TypeError, ValueError):
        raise InputError(f"camera_view must be (distance_m, elevation_deg); got {camera_view!r}") from None
    return View(distance_m, elevation_deg)


@dataclass(frozen=True, eq=False)
class ResolvedCell:
    """The cell of one twin run: a ``TwinConfig`` with its robot's defaults resolved, once (:func:`resolve_cell`).

    Attributes
    ----------
    robot : robots.Robot
    target : calib.Target
    placement : TargetPlacement
        Where the target stands (world frame: the robot's URDF root link, metres, degrees).
    capture_joints_rad : (6,) float array, radians, URDF joint angles
        The capture pose.
    camera : CameraProfile
    view : View or None
        The view asked for (``camera_view``), the robot's default view at its default pose, or None for
        capture joints given by hand.
    default_pose : bool
        The capture joints are the robot's default ones (:func:`check_default_view` applies to them).
    """

    robot: Robot
    target: calib.Target
    placement: TargetPlacement
    capture_joints_rad: np.ndarray
    camera: CameraProfile
    view: View | None
    default_pose: bool

    @property
    def capture_joints_deg(self) -> tuple[float, ...]:
        """The capture pose, URDF joint angles in degrees."""
        return tuple(float(a) for a in np.degrees(self.capture_joints_rad))


def resolve_cell(config) -> ResolvedCell:
    """Resolve a ``TwinConfig``'s robot, target, camera, placement and capture joints into a :class:`ResolvedCell`.

    ``capture_joints_deg`` and ``placement`` left at None become the robot's defaults (:func:`robot_defaults`).
    With ``camera_view`` = (distance_m, elevation_deg), the capture joints are solved for the view
    (:func:`capture_joints_for_view`, in a scene of their own) and, without a placement, the target is placed
    for the view first (:func:`placement_for_view`). A ``target_path`` with none of the three given is placed for the
    robot's default view, since the default placement and joints were found for the default target. The config is not
    changed: ``dataclasses.replace(config, robot="ur5")`` resolves to the UR5's defaults.

    Parameters
    ----------
    config : TwinConfig
        The run's configuration (not changed).

    Returns
    -------
    ResolvedCell
        The robot, the target (target frame, metres), the placement (world frame: the robot's URDF root link,
        metres, degrees), ``capture_joints_rad`` (6,), radians, URDF joint angles, the camera profile, the view
        (None for capture joints given by hand) and whether the pose is the robot's default one.

    Raises
    ------
    ValueError
        An unknown robot or camera, or a view the arm cannot reach.
    """
    robot = load_robot(config.robot)
    target = calib.load_target(config.target_path)
    camera = get_profile(config.camera)
    if config.target_path is not None and config.camera_view is None and config.capture_joints_deg is None and config.placement is None:
        # The default cell places the default target; another target is placed for the robot's default view.
        d = robot_defaults(config.robot).view
        config = replace(config, camera_view=(d.distance_m, d.elevation_deg))
    if config.camera_view is None:
        defaults = robot_defaults(config.robot)
        joints_deg = defaults.capture_joints_deg if config.capture_joints_deg is None else config.capture_joints_deg
        placement = defaults.placement if config.placement is None else config.placement
        default_pose = tuple(joints_deg) == tuple(defaults.capture_joints_deg)
        return ResolvedCell(robot, target, placement, np.radians(joints_deg), camera, defaults.view if default_pose else None, default_pose)
    view = check_camera_view(config.camera_view)
    q0 = None
    if config.placement is None:  # placed for the view: start from the joints that placed it
        placement, q0 = placement_for_view(robot, target, distance_m=view.distance_m, elevation_deg=view.elevation_deg)
    else:
        placement = config.placement
    with Scene(robot, target, placement) as scene:
        q_capture = capture_joints_for_view(robot, scene, distance_m=view.distance_m, elevation_deg=view.elevation_deg, q0_rad=q0)
    return ResolvedCell(robot, target, placement, q_capture, camera, view, False)


def check_view_range(scene: Scene, q_rad: np.ndarray, camera: str) -> None:
    """Refuse a capture pose from which ``camera`` sees the target (some mesh corner) outside its working range.

    Raises
    ------
    ValueError
        Naming the robot, the target's depths at the pose and the camera's range.
    """
    seen = target_visibility(scene, q_rad, camera=camera)
    if not seen["in_range"]:
        profile = get_profile(camera)
        raise InputError(
            f"robot {scene.robot.name!r}: its capture pose sees the target at {seen['depth_min_m']:.3f}-{seen['depth_max_m']:.3f} m, "
            f"outside the {profile.name} working range {profile.min_range_m:.2f}-{profile.max_range_m:.2f} m\n"
            f"the range is less a {RANGE_MARGIN_M * 1e3:.0f} mm margin at each end; give a camera view the arm can reach in that range, if any")


def check_default_view(cell: ResolvedCell, scene: Scene) -> None:
    """Refuse a cell that uses its robot's default capture pose with a camera that cannot see the target from it.

    The default cell is searched for the Zivid (``SEARCH_CAMERA``); the LR Mate's, the UR5's and the UR10's also lie
    within the Kinect's 0.8-4.0 m, the UR3's (0.75 m) does not, and ``derive_defaults(ur3, cameras=("kinect360",))``
    passes none of the views it tries: the arm cannot hold its forearm camera that far from a piece it can still touch.
    User-given capture joints are not checked: the calibrator judges what the camera saw.
    """
    if not cell.default_pose:
        return
    check_view_range(scene, cell.capture_joints_rad, cell.camera.name)


def default_cell(robot_name: str) -> tuple[Robot, TargetPlacement, np.ndarray]:
    """The robot, its default target placement and its default capture joints (radians), for the studies and ``cubecal capture``."""
    d = robot_defaults(robot_name)
    return load_robot(robot_name), d.placement, np.radians(d.capture_joints_deg)


# ------------------------------------------------------------------ the default tool


#: The tools :func:`choose_tool` tries, in order: the LR Mate's torch, then longer, then shorter (length factors).
TOOL_SCALES = (1.0, 1.25, 0.8)


def choose_tool(name: str, *, progress=None):
    """The default pointer of a zoo arm: the first of ``TOOL_SCALES`` times the LR Mate's torch with a default cell.

    A longer pointer keeps the wrist farther from the piece; a shorter one lifts the tip higher for a small arm.
    The zoo (``robots._zoo.ZOO_ARMS``) holds the result for each arm (a test checks it); this function is how it was found.

    Returns
    -------
    tool : robots.TorchTool
    defaults : RobotDefaults
        The cell found with it.

    Raises
    ------
    ValueError
        If no candidate tool gives a cell; the message gives each one's reason.
    """
    from robots import LRMATE_TORCH

    reasons = []
    for scale in TOOL_SCALES:
        tool = LRMATE_TORCH.scaled(scale)
        robot = load_robot(name, tool=tool)
        try:
            return tool, _cached_derivation(name, robot=robot)
        except ValueError as exc:
            reasons.append(f"torch x{scale:g}: {exc}")
            if progress:
                progress(reasons[-1])
    raise InputError(f"no tool gives robot {name!r} a default cell: {'; '.join(reasons)}")
