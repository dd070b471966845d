"""The pybullet world of the twin: a table, the arm and the three-cube target.

World frame: the robot's URDF root link, ``base_link`` (on the table top, z
up). The LR Mate's FANUC ``base`` frame is 0.330 m above it; a UR's ``base``
is ``base_link`` turned 180 deg about z. Everything in metres and radians.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib import InputError, Target, transform_from_rt
from robots import Robot

from .board import BoardPlacement, BoardSpec
from .mesh import target_mesh, write_obj
from .bullet import p


class SetupError(InputError):
    """The twin cannot set up the cell it was asked for: a view out of the arm's reach, a capture pose that collides or does
    not show the target. A study that draws its cells redraws one (``sim.studies.trust``); a user's command refuses it as
    bad input (exit code 2)."""

__all__ = ["TargetPlacement", "Scene", "SceneBoard", "SetupError"]


def _rot_z(yaw_rad: float) -> np.ndarray:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quat_xyzw_from_matrix(r: np.ndarray) -> list[float]:
    # Not calib.quat_xyzw_from_matrix: scipy's and calib's quaternions differ in the last bit for 2 of 3 yaws,
    # and pybullet's target pose (its collision checks) would change with them.
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat().tolist()


@dataclass(frozen=True)
class TargetPlacement:
    """Where the target stands on the table: its footprint centre (world x, y, metres) and yaw about z.

    Attributes
    ----------
    center_xy_m : (float, float), metres, world frame (the robot's URDF root link)
        x and y of the centre of the target's footprint (its bounding box's bottom face) on the table top.
    yaw_deg : float, degrees
        Rotation of the target frame about the world z axis.
    """

    center_xy_m: tuple[float, float] = (0.50, -0.10)
    yaw_deg: float = 112.5

    def world_from_target(self, target: Target) -> np.ndarray:
        lo, hi = target.bounds_m()
        r = _rot_z(np.radians(self.yaw_deg))
        footprint = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        t = np.array([self.center_xy_m[0], self.center_xy_m[1], 0.0]) - r @ footprint
        return transform_from_rt(r, t)


#: Background of the cell (world frame, metres): a wall behind the table and a tote beside the target.
#: A real cell is not a bare table; the structure also gives KinectFusion's tracking all six degrees of freedom.
BACKGROUND_BOXES = (
    ("wall", (1.25, 0.0, 0.35), (0.02, 1.0, 0.35)),
    ("tote", (0.62, 0.32, 0.07), (0.12, 0.09, 0.07)),
    ("fixture", (0.58, -0.42, 0.09), (0.12, 0.03, 0.09)),
)


@dataclass(frozen=True, eq=False)
class SceneBoard:
    """A ChArUco board lying on the table of a ``Scene``, printed face up (``sim.cell.board``).

    Attributes
    ----------
    spec : BoardSpec
        The board's pattern and plate.
    placement : BoardPlacement
        Where it lies (world frame, metres, degrees).
    world_from_board : (4, 4) float array, metres
        OpenCV's board frame in the world: origin at the first square's outer corner on the printed (top) face,
        x along ``squares_x``, y along ``squares_y``, z into the plate (world -z).
    world_from_plate : (4, 4) float array, metres
        The plate box's centre frame (axes along the board's x and y, z up).
    body_id : int
        The plate's pybullet body id (a static box, collision and visual).
    """

    spec: BoardSpec
    placement: BoardPlacement
    world_from_board: np.ndarray
    world_from_plate: np.ndarray
    body_id: int

    @property
    def half_extents_m(self) -> tuple[float, float, float]:
        """Half extents of the plate box along its frame's axes, metres."""
        ox, oy = self.spec.outline_m
        return (ox / 2, oy / 2, self.spec.thickness_m / 2)


class Scene:
    """A headless pybullet world (DIRECT) holding the table, the robot, the target and the cell's background.

    The world frame is the robot's URDF root link (``base_link``, on the table top, z up); metres and radians.
    Close it (``close()`` or a ``with`` block) to disconnect pybullet and remove the target's mesh file.

    Parameters
    ----------
    robot : robots.Robot
        The arm, loaded from its URDF with a fixed base at the world origin.
    target : calib.Target
        The calibration target (target frame, metres), added as a static triangle mesh.
    placement : TargetPlacement
        Where the target stands on the table.
    background : bool
        Add the cell's background boxes (``BACKGROUND_BOXES``: a wall, a tote and a fixture).
    board : (BoardSpec, BoardPlacement), optional
        A ChArUco board plate lying on the table, printed face up, added last as a static box (collision and
        visual). None (the default) leaves the world exactly as without it: the same bodies, ids and meshes.

    Attributes
    ----------
    robot : robots.Robot
    target : calib.Target
    placement : TargetPlacement
    client : int or None
        The pybullet physics client id (None once closed).
    table_id, robot_id, target_id : int
        pybullet body ids.
    static_boxes : list of (str, (3,) tuple, (3,) tuple, int)
        ``(name, centre, half extents, body id)`` of the table and the background boxes, metres, world frame.
    joint_indices : list of int
        pybullet joint index of each of ``robot.joint_names``, in that order.
    link_index : dict of str to int
        pybullet link index of each URDF link name.
    world_from_target : (4, 4) float array, metres
        The target frame in the world.
    mesh_vertices : (M, 3) float array, metres, target frame
        The target's mesh (``sim.cell.mesh.target_mesh``).
    mesh_triangles : (K, 3) int array
        Its triangles, counter-clockwise seen from outside.
    world_from_base : (4, 4) float array, metres
        The robot's ``base`` frame in the world (0.330 m above ``base_link`` for the LR Mate).
    board : SceneBoard or None
        The board, if one was given: its spec, placement, ``world_from_board`` and body id.
    table_top_z_m : float, metres, world frame (property)
        Height of the table top (0).
    TABLE_HALF_EXTENTS_M, TABLE_CENTER_M : (3,) tuple, metres, world frame
        The table box.
    """

    TABLE_HALF_EXTENTS_M = (0.8, 0.8, 0.025)
    TABLE_CENTER_M = (0.4, 0.0, -0.025)

    def __init__(self, robot: Robot, target: Target, placement: TargetPlacement = TargetPlacement(), *, background: bool = True,
                 board: tuple[BoardSpec, BoardPlacement] | None = None):
        if board is not None and not (isinstance(board, tuple) and len(board) == 2 and isinstance(board[0], BoardSpec)
                                      and isinstance(board[1], BoardPlacement)):
            raise InputError(f"board must be a (BoardSpec, BoardPlacement) pair or None; got {board!r}")
        self.robot = robot
        self.target = target
        self.placement = placement
        self.client = p.connect(p.DIRECT)
        cid = self.client
        self.table_id = p.createMultiBody(
            0,
            p.createCollisionShape(p.GEOM_BOX, halfExtents=self.TABLE_HALF_EXTENTS_M, physicsClientId=cid),
            p.createVisualShape(p.GEOM_BOX, halfExtents=self.TABLE_HALF_EXTENTS_M, rgbaColor=[0.55, 0.45, 0.35, 1], physicsClientId=cid),
            basePosition=self.TABLE_CENTER_M,
            physicsClientId=cid,
        )
        #: static boxes: (name, centre, half extents, body id), the table first
        self.static_boxes = [("table", self.TABLE_CENTER_M, self.TABLE_HALF_EXTENTS_M, self.table_id)]
        for name, centre, half in BACKGROUND_BOXES if background else ():
            body = p.createMultiBody(
                0,
                p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid),
                p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.5, 0.55, 0.6, 1], physicsClientId=cid),
                basePosition=centre,
                physicsClientId=cid,
            )
            self.static_boxes.append((name, centre, half, body))
        self.robot_id = p.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=cid)
        self.joint_indices = []
        self.link_index: dict[str, int] = {}
        for j in range(p.getNumJoints(self.robot_id, physicsClientId=cid)):
            info = p.getJointInfo(self.robot_id, j, physicsClientId=cid)
            self.link_index[info[12].decode()] = j
            if info[1].decode() in robot.joint_names:
                self.joint_indices.append(j)
        order = [p.getJointInfo(self.robot_id, j, physicsClientId=cid)[1].decode() for j in self.joint_indices]
        self.joint_indices = [self.joint_indices[order.index(n)] for n in robot.joint_names]

        # The target: one static triangle mesh generated from its data, for collisions, rays and visuals.
        # (Bullet's convex boxes carry a collision margin that rounds their edges; a static mesh is exact.)
        self.world_from_target = placement.world_from_target(target)
        self._mesh_dir = tempfile.TemporaryDirectory(prefix="cubecal-mesh-")
        mesh_path = Path(self._mesh_dir.name) / "target.obj"
        self.mesh_vertices, self.mesh_triangles = target_mesh(target)
        write_obj(mesh_path, self.mesh_vertices, self.mesh_triangles)
        col = p.createCollisionShape(
            p.GEOM_MESH, vertices=self.mesh_vertices.tolist(), indices=self.mesh_triangles.reshape(-1).tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid,
        )
        vis = p.createVisualShape(p.GEOM_MESH, fileName=str(mesh_path), rgbaColor=[0.85, 0.85, 0.9, 1], physicsClientId=cid)
        self.target_id = p.createMultiBody(
            0, col, vis, basePosition=self.world_from_target[:3, 3].tolist(),
            baseOrientation=_quat_xyzw_from_matrix(self.world_from_target[:3, :3]), physicsClientId=cid,
        )
        # The world is the URDF root (base_link for the LR Mate and the UR arms), on the table top.
        self.world_from_base = robot.fk(np.zeros(len(robot.joint_names)), "base", reference=robot.root_frame)
        self.board = self._add_board(*board) if board is not None else None

    def fingerprint(self) -> str:
        """A hash of everything in this world that a path planned in it depends on: the robot (its URDF's bytes, its
        pinocchio model's joint and frame placements, its joint names and ready pose), the target (its vertices,
        approach directions, ids and mesh), where it stands, the static boxes and the board. Two scenes with the same
        fingerprint give the same IK solutions and the same clearances (``sim.cell.touch`` caches a program by it)."""
        import hashlib

        h = hashlib.sha256()

        def add(*parts) -> None:
            for part in parts:
                h.update(np.ascontiguousarray(part, float).tobytes() if isinstance(part, np.ndarray) else repr(part).encode())
                h.update(b"|")

        robot, target = self.robot, self.target
        h.update(Path(robot.urdf_path).read_bytes())
        add(robot.joint_names, np.asarray(robot.ready_rad), robot.lower_rad, robot.upper_rad)
        add(*(np.asarray(m.homogeneous) for m in robot.model.jointPlacements), *(np.asarray(f.placement.homogeneous) for f in robot.model.frames))
        add(np.asarray(target.vertices_target), np.asarray(target.approach_target), tuple(int(v) for v in target.vertex_ids))
        add(self.mesh_vertices, np.asarray(self.mesh_triangles, float), self.world_from_target, self.world_from_base)
        add(tuple((name, tuple(map(float, c)), tuple(map(float, e))) for name, c, e, _ in self.static_boxes))
        add(None if self.board is None else (self.board.spec, self.board.placement))
        return h.hexdigest()

    def _add_board(self, spec: BoardSpec, placement: BoardPlacement) -> SceneBoard:
        """Add the board's plate (a static box lying on the table top, printed face up) after every other body."""
        cid = self.client
        world_from_plate = placement.world_from_plate(spec, self.table_top_z_m)
        ox, oy = spec.outline_m
        half = [ox / 2, oy / 2, spec.thickness_m / 2]
        body = p.createMultiBody(
            0,
            p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid),
            p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.9, 0.9, 0.9, 1], physicsClientId=cid),
            basePosition=world_from_plate[:3, 3].tolist(),
            baseOrientation=_quat_xyzw_from_matrix(world_from_plate[:3, :3]),
            physicsClientId=cid,
        )
        return SceneBoard(spec, placement, placement.world_from_board(spec, self.table_top_z_m), world_from_plate, body)

    def require_board(self) -> SceneBoard:
        """The scene's board, or :class:`calib.InputError` naming how to give one."""
        if self.board is None:
            raise InputError("the scene has no calibration board; build it with Scene(..., board=(BoardSpec(), BoardPlacement(...)))")
        return self.board

    @property
    def table_top_z_m(self) -> float:
        """Height of the table top in the world frame."""
        return float(self.TABLE_CENTER_M[2] + self.TABLE_HALF_EXTENTS_M[2])

    # -- robot state -----------------------------------------------------------------
    def set_joints(self, q_rad: np.ndarray) -> None:
        for j, a in zip(self.joint_indices, q_rad):
            p.resetJointState(self.robot_id, j, float(a), physicsClientId=self.client)

    def joints(self) -> np.ndarray:
        return np.array([p.getJointState(self.robot_id, j, physicsClientId=self.client)[0] for j in self.joint_indices])

    def world_from_link(self, link: str) -> np.ndarray:
        st = p.getLinkState(self.robot_id, self.link_index[link], computeForwardKinematics=True, physicsClientId=self.client)
        r = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        return transform_from_rt(r, np.array(st[4]))

    def clearance_m(self, *, links: list[str] | None = None, max_distance_m: float = 0.05) -> dict[str, float]:
        """Smallest distance from each robot link to the target and the table (negative = penetration)."""
        self._update_collisions()
        out = {}
        names = links if links is not None else [n for n in self.link_index if self._has_collision(n)]
        for name in names:
            d = max_distance_m
            others = (self.target_id, *(b[3] for b in self.static_boxes), *((self.board.body_id,) if self.board is not None else ()))
            for other in others:
                pts = p.getClosestPoints(self.robot_id, other, max_distance_m, linkIndexA=self.link_index[name], physicsClientId=self.client)
                if pts:
                    d = min(d, min(pt[8] for pt in pts))
            out[name] = d
        return out

    def _update_collisions(self) -> None:
        p.performCollisionDetection(physicsClientId=self.client)

    def _has_collision(self, link: str) -> bool:
        return bool(p.getCollisionShapeData(self.robot_id, self.link_index[link], physicsClientId=self.client))

    def close(self) -> None:
        if self.client is not None:
            p.disconnect(physicsClientId=self.client)
            self.client = None
        self._mesh_dir.cleanup()

    def __enter__(self) -> "Scene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
