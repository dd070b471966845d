"""Sets of capture poses for a calibration from several views, and unseen poses to verify it on.

The camera rides on the forearm, so only the joints that move ``camera_optical``
(``robot.joints_moving("camera_optical")``: J1-J3 on the LR Mate and the zoo
arms) change its view; the wrist keeps the default pose's angles in every pose.

Candidates
----------
The candidates are the default capture joints plus offsets on a regular grid,
``GRID_STEP_DEG`` apart, in the box of +-``max_offset_deg`` about the default
on each camera joint (``DEFAULT_MAX_OFFSET_DEG`` = 15 deg: 13 x 13 x 13 = 2197
candidates). Of those, the checks below pass 945 for the LR Mate with the
Zivid ONE+ M (0.6-1.6 m) and 1503 with the Kinect (0.8-4.0 m), and 969, 717
and 799 for the UR5, UR3 and UR10 with the Zivid: room for spread sets, whose
optical centres range over 0.24-0.40 m and turn by up to 19-27 deg from the
default. A wider box adds more and more poses from which the arm hides part
of the target: at +-20 deg the LR Mate's links block 165 of the Zivid's 1623
in-image candidates (3 of 948 at +-15 deg), and 487 of the Kinect's 2735.

Checks
------
A pose is valid when it passes, in this order (cheapest first, each result
cached for the call):

1. every joint within the robot's limits;
2. every corner of the target's mesh in the image and within the camera's
   working range (the projection test of :func:`sim.twin.views.target_visibility`,
   done on the pinocchio forward kinematics of all candidates at once, with a
   slack of ``PREFILTER_SLACK_PX`` and ``PREFILTER_SLACK_M`` so that it only
   discards what the full test would refuse);
3. :func:`sim.twin.views.capture_problems` empty: every link at least
   ``CAPTURE_CLEARANCE_M`` from the table, the target and the background, and
   no self-collision (about 1 ms a pose);
4. :func:`sim.twin.views.target_visibility` ``["visible"]``: in the image
   ``IMAGE_MARGIN_FRACTION`` from the border, within the range
   ``RANGE_MARGIN_M`` inside, and no ray to the target's camera-facing faces
   blocked by the robot (about 5-10 ms a pose: it casts rays);
5. capture poses only (not the unseen poses, which are never captured):
   :func:`sim.twin.views.table_view` ``["table_dominates"]``, the table fills
   at least ``TABLE_DOMINANCE_RATIO`` times the image of any other static
   body. The calibrator takes the cloud's dominant plane for the table; from
   a low view the Kinect sees more wall than table (at the LR Mate's second
   pose of the grid, 1112 wall rays against 847 table rays of 3072), and that
   capture gave no calibration, so a set of two captures used one.

Checks 3-5 run only on the candidates the selection reaches.

Selection
---------
Greedy farthest-point selection in camera pose space: the first pose is the
default; each next one is, of the candidates not yet refused, the one whose
camera pose is farthest from the nearest pose already chosen; it is checked
(3, 4) and, if refused, the next farthest is tried. The distance between two
camera poses is ``sqrt(|dp|^2 + (d0 * angle)^2)``: ``dp`` the move of the
optical centre (metres, world frame), ``angle`` the rotation between the two
optical frames (radians), and ``d0`` the default view's distance from the
optical centre to the target's centre, so that a turn weighs like the sweep it
gives the line of sight at the target. :func:`unseen_pose_set` starts the same
selection from the capture poses (not returned, never chosen again), so the
unseen poses are those farthest from every pose the fit saw, and from each
other.

Determinism
-----------
No randomness: the grid, the checks and the selection (ties go to the first
candidate in grid order) give the same poses, bit for bit, for the same call.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from calib import InputError, apply_transform, invert_transform

from ..cell.scene import Scene, SetupError
from ..sensors.camera import CameraProfile, get_profile
from .views import IMAGE_MARGIN_FRACTION, RANGE_MARGIN_M, RAY_HIT_TOL_M, capture_problems, table_view, target_visibility

__all__ = ["capture_pose_set", "unseen_pose_set", "board_pose_set", "board_view_pose", "board_visibility", "DEFAULT_MAX_OFFSET_DEG", "GRID_STEP_DEG",
           "MIN_SQUARE_PX", "MAX_BOARD_TILT_DEG"]

#: Half-width of the box of offsets on each camera joint about the default capture pose (degrees).
DEFAULT_MAX_OFFSET_DEG = 15.0
#: Spacing of the candidates' grid of offsets (degrees).
GRID_STEP_DEG = 2.5
#: The image and range prefilter is this much more lenient than target_visibility (pixels, metres).
PREFILTER_SLACK_PX = 0.5
PREFILTER_SLACK_M = 1e-4
#: Two poses whose joint angles all agree within this are the same pose (radians).
SAME_POSE_ATOL_RAD = 1e-9
#: Refuse a grid larger than this (more camera joints or a finer grid).
MAX_CANDIDATES = 100_000


def _camera_name(camera: str | CameraProfile) -> str:
    if isinstance(camera, CameraProfile):
        return camera.name
    return get_profile(camera).name  # raises for an unknown camera


def _check_q(q_rad, name: str) -> np.ndarray:
    q = np.array(q_rad, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be 6 finite URDF joint angles in radians; got shape {q.shape}")
    return q


def _check_rows(rows_rad, name: str) -> np.ndarray:
    if rows_rad is None:
        return np.zeros((0, 6))
    rows = np.array(rows_rad, dtype=float)
    if rows.ndim == 1 and rows.size == 6:
        rows = rows[None]
    if rows.ndim != 2 or rows.shape[1] != 6 or not np.all(np.isfinite(rows)):
        raise ValueError(f"{name} must be an (N, 6) array of finite URDF joint angles in radians; got shape {rows.shape}")
    return rows


def _check_count(count) -> int:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"count must be a positive whole number of poses; got {count!r}")
    return int(count)


def _check_offset(max_offset_deg) -> float:
    try:
        value = float(max_offset_deg)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"max_offset_deg must be a positive number of degrees; got {max_offset_deg!r}")
    return value


def _grid_offsets_rad(n_joints: int, max_offset_deg: float) -> np.ndarray:
    """(N, n_joints) offsets, radians: the multiples of GRID_STEP_DEG within +-max_offset_deg, in lexicographic order."""
    k = int(math.floor(max_offset_deg / GRID_STEP_DEG + 1e-9))
    steps = np.arange(-k, k + 1) * GRID_STEP_DEG
    if len(steps) ** n_joints > MAX_CANDIDATES:
        raise InputError(f"a grid of {len(steps)} offsets on each of {n_joints} camera joints is {len(steps) ** n_joints} candidates, "
                         f"more than {MAX_CANDIDATES}; ask for a smaller max_offset_deg")
    return np.radians(np.array(list(itertools.product(steps, repeat=n_joints)), float).reshape(-1, n_joints))


def _in_image(frame_from_points: np.ndarray, points: np.ndarray, intr) -> tuple[np.ndarray, np.ndarray]:
    """Depths (N, M) of M points seen from N camera frames, and whether all of a frame's points are in its image
    (``IMAGE_MARGIN_FRACTION`` from the border, less ``PREFILTER_SLACK_PX``), (N,) bool."""
    pts = np.einsum("nij,mj->nmi", frame_from_points[:, :3, :3], points) + frame_from_points[:, None, :3, 3]
    z = pts[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx_px * pts[..., 0] / z + intr.cx_px
        v = intr.fy_px * pts[..., 1] / z + intr.cy_px
    mu = IMAGE_MARGIN_FRACTION * intr.width_px - PREFILTER_SLACK_PX
    mv = IMAGE_MARGIN_FRACTION * intr.height_px - PREFILTER_SLACK_PX
    return z, np.all((z > 0) & (u >= mu) & (u <= intr.width_px - 1 - mu) & (v >= mv) & (v <= intr.height_px - 1 - mv), axis=1)


class _Selector:
    """The candidates of one call, their camera poses and their cached checks."""

    def __init__(self, scene: Scene, q_default: np.ndarray, camera: str, max_offset_deg: float, *, for_capture: bool = True):
        robot = scene.robot
        self.scene, self.camera, self.robot = scene, camera, robot
        self.for_capture = for_capture  # check 5: the table dominates the view (capture poses only)
        moving = robot.joints_moving("camera_optical")
        if not moving:
            raise InputError(f"robot {robot.name!r}: camera_optical does not move with any joint, so there is only one view")
        self.moving = moving
        offsets = _grid_offsets_rad(len(moving), max_offset_deg)
        q = np.repeat(q_default[None], len(offsets), axis=0)
        q[:, list(moving)] += offsets
        # 1. joint limits
        lower, upper = np.asarray(robot.lower_rad), np.asarray(robot.upper_rad)
        q = q[np.all((q >= lower) & (q <= upper), axis=1)]
        self.q = q
        self.world_from_camera = np.array([self._fk(row) for row in q]).reshape(-1, 4, 4)
        # 2. image and range, all candidates at once
        self.prefilter = self._in_image_and_range(self.world_from_camera)
        self._checked: dict[int, bool] = {}
        self.checked_count = 0
        world_from_default = self._fk(q_default)
        lo, hi = scene.target.bounds_m()
        centre = apply_transform(scene.world_from_target, ((lo + hi) / 2)[None])[0]
        #: metres per radian of turn in the pose distance (module docstring)
        self.rotation_weight_m = float(np.linalg.norm(world_from_default[:3, 3] - centre))

    def _fk(self, q_rad: np.ndarray) -> np.ndarray:
        return self.robot.fk(q_rad, "camera_optical", reference=self.robot.root_frame)

    def _in_image_and_range(self, world_from_camera: np.ndarray) -> np.ndarray:
        profile = get_profile(self.camera)
        intr = profile.intrinsics
        if len(world_from_camera) == 0:
            return np.zeros(0, bool)
        camera_from_world = np.array([invert_transform(m) for m in world_from_camera])
        camera_from_target = camera_from_world @ self.scene.world_from_target
        z, in_image = _in_image(camera_from_target, self.scene.mesh_vertices, intr)
        in_range = ((z.min(axis=1) >= profile.min_range_m + RANGE_MARGIN_M - PREFILTER_SLACK_M)
                    & (z.max(axis=1) <= profile.max_range_m - RANGE_MARGIN_M + PREFILTER_SLACK_M))
        return in_image & in_range

    def valid(self, i: int) -> bool:
        """Checks 3-5 of candidate i (module docstring), cached."""
        if i not in self._checked:
            self.checked_count += 1
            q = self.q[i]
            self._checked[i] = (not capture_problems(self.scene, q) and self._visible(q)
                                and (not self.for_capture or table_view(self.scene, q, camera=self.camera)["table_dominates"]))
        return self._checked[i]

    def _visible(self, q_rad: np.ndarray) -> bool:
        """Check 4 at joints ``q_rad``: the target is seen (:func:`target_visibility`)."""
        return bool(target_visibility(self.scene, q_rad, camera=self.camera)["visible"])

    def distances_m(self, world_from_camera: np.ndarray) -> np.ndarray:
        """(N,) pose distance of every candidate's camera from one camera pose (module docstring), metres."""
        dp = np.linalg.norm(self.world_from_camera[:, :3, 3] - world_from_camera[:3, 3], axis=1)
        # |Ra - Rb|_F = 2 sqrt(2) sin(angle / 2): exact for small angles, unlike the trace formula.
        frobenius = np.linalg.norm(self.world_from_camera[:, :3, :3] - world_from_camera[:3, :3], axis=(1, 2))
        angle = 2.0 * np.arcsin(np.clip(frobenius / (2.0 * math.sqrt(2.0)), 0.0, 1.0))
        return np.hypot(dp, self.rotation_weight_m * angle)

    def same_as(self, rows_rad: np.ndarray) -> np.ndarray:
        """(N,) bool: the candidate equals one of the rows."""
        if len(rows_rad) == 0 or len(self.q) == 0:
            return np.zeros(len(self.q), bool)
        return np.any(np.all(np.abs(self.q[:, None, :] - rows_rad[None]) <= SAME_POSE_ATOL_RAD, axis=2), axis=1)

    def select(self, count: int, *, start_rad: np.ndarray, exclude_rad: np.ndarray) -> tuple[np.ndarray, int, bool]:
        """Up to ``count`` candidates by farthest-point selection from the poses ``start_rad``.

        Returns the chosen joints, how many valid candidates were found, and whether that count is exact (False:
        fewer candidates passed the prefilter than ``count``, so none was checked further and the count is a bound).
        """
        nearest = np.full(len(self.q), np.inf)
        for row in start_rad:
            nearest = np.minimum(nearest, self.distances_m(self._fk(row)))
        open_ = self.prefilter & ~self.same_as(np.concatenate([start_rad, exclude_rad]))
        if open_.sum() < count:
            return self.q[:0], int(open_.sum()), False
        chosen: list[int] = []
        while len(chosen) < count and open_.any():
            i = int(np.argmax(np.where(open_, nearest, -np.inf)))
            open_[i] = False
            if self.valid(i):
                chosen.append(i)
                nearest = np.minimum(nearest, self.distances_m(self.world_from_camera[i]))
        return self.q[chosen], len(chosen), True


def _refuse(scene: Scene, camera: str, what: str, needed: int, found: int, exact: bool, selector: _Selector, max_offset_deg: float,
            hint: str) -> SetupError:
    """Too few valid poses in the box: the twin cannot set up the cell (a study redraws it; a command refuses it, exit 2)."""
    prefiltered = int(selector.prefilter.sum())
    how = f"found {found}" if exact else f"at most {found} exist"
    small = (f"; a box narrower than the grid's step, {GRID_STEP_DEG:g} deg, holds no pose but the default"
             if max_offset_deg < GRID_STEP_DEG else "")
    return SetupError(
        f"robot {scene.robot.name!r} with camera {camera!r}: {what} needs {needed} poses and {how}: of {len(selector.q)} "
        f"candidates within the joint limits in the +-{max_offset_deg:g} deg box on the camera joints, {prefiltered} see the "
        f"target in the image and in range, {selector.checked_count} were checked for the robot blocking the view and for "
        f"collisions{small}; {hint}")


def _default_problem(scene: Scene, q_default: np.ndarray, camera: str) -> str | None:
    robot = scene.robot
    if np.any(q_default < robot.lower_rad) or np.any(q_default > robot.upper_rad):
        return "is outside the joint limits"
    seen = target_visibility(scene, q_default, camera=camera)
    if not seen["visible"]:
        return (f"does not show the whole target (in image {seen['in_image']}, in range {seen['in_range']} at "
                f"{seen['depth_min_m']:.3f}-{seen['depth_max_m']:.3f} m, {seen['blocked_by_robot']} of {seen['rays']} rays blocked by the robot)")
    problems = capture_problems(scene, q_default)
    if problems:
        return f"collides: {'; '.join(problems)}"
    return None


def capture_pose_set(scene: Scene, q_default_rad, count: int, *, camera: str | CameraProfile,
                     max_offset_deg: float = DEFAULT_MAX_OFFSET_DEG, exclude_rad=None) -> np.ndarray:
    """``count`` capture poses, spread, from which ``camera`` sees the whole target, collision-free (module docstring).

    Parameters
    ----------
    scene : Scene
        The cell: its robot, target and placement, and the world to check rays and collisions against. Its joints
        are restored when the call returns.
    q_default_rad : (6,) float array, radians, URDF joint angles
        The default capture pose: the first row; the wrist's angles of every row.
    count : int
        How many poses (at least 1).
    camera : str or CameraProfile
        The camera profile (``"zivid-one-plus-m"``, ``"kinect360"``) whose image and working range must hold the target.
    max_offset_deg : float, degrees
        Half-width of the box of offsets on each camera joint (J1-J3) about the default.
    exclude_rad : (N, 6) float array, radians, URDF joint angles, optional
        Poses that must not be chosen (equal within ``SAME_POSE_ATOL_RAD``).

    Returns
    -------
    (count, 6) float array, radians, URDF joint angles
        Row 0 is ``q_default_rad``; the others differ from it on the camera joints only, by multiples of
        ``GRID_STEP_DEG`` within +-``max_offset_deg``, in the order they were chosen. All within the joint limits,
        the target visible (``target_visibility(...)["visible"]``), no capture problem (``capture_problems``) and the
        table the view's dominant body (``table_view(...)["table_dominates"]``; the default pose is taken as given).

    Raises
    ------
    ValueError
        Bad arguments; a default pose that is excluded, outside the limits, does not show the target or collides;
        or fewer than ``count`` valid poses in the box (the message says how many were found, for which robot
        and camera, and what to change).
    """
    q_default = _check_q(q_default_rad, "q_default_rad")
    count = _check_count(count)
    max_offset_deg = _check_offset(max_offset_deg)
    exclude = _check_rows(exclude_rad, "exclude_rad")
    name = _camera_name(camera)
    if len(exclude) and np.any(np.all(np.abs(exclude - q_default) <= SAME_POSE_ATOL_RAD, axis=1)):
        raise InputError("the default capture pose q_default_rad is in exclude_rad, but it is the first capture pose; "
                         "exclude only other poses")
    q_before = scene.joints()
    try:
        problem = _default_problem(scene, q_default, name)
        if problem:
            raise SetupError(f"robot {scene.robot.name!r} with camera {name!r}: the default capture pose "
                             f"{np.degrees(q_default).round(3).tolist()} deg {problem}; start from a pose that shows the target")
        if count == 1:
            return q_default[None].copy()
        selector = _Selector(scene, q_default, name, max_offset_deg)
        chosen, found, exact = selector.select(count - 1, start_rad=q_default[None], exclude_rad=exclude)
        if found < count - 1:
            raise _refuse(scene, name, "a capture set", count, found + 1, exact, selector, max_offset_deg,
                          "ask for fewer poses, a larger max_offset_deg, or a camera with a wider view or range")
        return np.vstack([q_default[None], chosen])
    finally:
        scene.set_joints(q_before)


def unseen_pose_set(scene: Scene, q_default_rad, count: int, *, camera: str | CameraProfile, capture_poses_rad,
                    max_offset_deg: float = DEFAULT_MAX_OFFSET_DEG) -> np.ndarray:
    """``count`` verification poses that no capture pose equals, the farthest from the capture poses (module docstring).

    Parameters
    ----------
    scene : Scene
        As for :func:`capture_pose_set`; its joints are restored when the call returns.
    q_default_rad : (6,) float array, radians, URDF joint angles
        The default capture pose: the centre of the box and the wrist's angles of every row.
    count : int
        How many poses (at least 1).
    camera : str or CameraProfile
        The camera profile whose image and working range must hold the target.
    capture_poses_rad : (K, 6) float array, radians, URDF joint angles
        The poses the fit saw (:func:`capture_pose_set`): none is chosen again, and the selection starts from them.
    max_offset_deg : float, degrees
        Half-width of the box of offsets on each camera joint about the default.

    Returns
    -------
    (count, 6) float array, radians, URDF joint angles
        Valid by the same checks as :func:`capture_pose_set`, none within ``SAME_POSE_ATOL_RAD`` of a capture pose,
        in the order they were chosen (the farthest from the capture poses first).

    Raises
    ------
    ValueError
        Bad arguments, no capture poses, or fewer than ``count`` valid poses besides the capture poses (the message
        says how many were found, for which robot and camera, and what to change).
    """
    q_default = _check_q(q_default_rad, "q_default_rad")
    count = _check_count(count)
    max_offset_deg = _check_offset(max_offset_deg)
    captures = _check_rows(capture_poses_rad, "capture_poses_rad")
    if len(captures) == 0:
        raise InputError("capture_poses_rad is empty; give the poses the fit saw (capture_pose_set)")
    name = _camera_name(camera)
    q_before = scene.joints()
    try:
        selector = _Selector(scene, q_default, name, max_offset_deg, for_capture=False)
        chosen, found, exact = selector.select(count, start_rad=captures, exclude_rad=np.zeros((0, 6)))
        if found < count:
            raise _refuse(scene, name, f"an unseen set beside {len(captures)} capture poses", count, found, exact, selector, max_offset_deg,
                          "ask for fewer unseen or capture poses, or a larger max_offset_deg")
        return chosen
    finally:
        scene.set_joints(q_before)


# ------------------------------------------------------------------ poses that see a calibration board
#
# The standard hand-eye calibration (``sim.studies.peers``) sees a ChArUco board lying on the table from N poses of
# the arm. The rule is that of the capture poses above (the same grid on J1-J3 about a default pose, the wrist at the
# default's angles, the same collision checks and the same farthest-point selection in camera pose space, which
# spreads the rotations that AX=XB needs), with the target's visibility replaced by the board's, in the profile's
# 2D camera (``sim.sensors.color``: the Zivid's own sensor, the Kinect's RGB camera 25 mm beside its IR camera):
#
# 2. every chessboard corner and the board's four outer corners in the image, ``IMAGE_MARGIN_FRACTION`` from the
#    border; every square at least ``MIN_SQUARE_PX`` across along the image's rows at its farthest corner's depth
#    (the default board's 70 mm square is 26 px in the Kinect's RGB image at 1.4 m, the farthest at which its
#    detector was measured to read the board: ``sim.cell.board.BoardSpec``); the line of sight to the board's
#    centre within ``MAX_BOARD_TILT_DEG`` of its normal;
# 3. ``capture_problems`` empty;
# 4. no ray from the 2D camera to a chessboard or outer corner meets anything before the board (the arm, the target).

#: A square of the board must span at least this many pixels of the 2D camera (see above).
MIN_SQUARE_PX = 26.0
#: The board is seen at most this far from face-on (the angle between its normal and the line of sight, degrees).
MAX_BOARD_TILT_DEG = 65.0


def _board_points(scene: Scene) -> np.ndarray:
    """(M, 3) the board's chessboard corners and its four outer corners, world frame, metres."""
    board = scene.board
    spec = board.spec
    sx, sy = spec.squares_size_m
    outer = np.array([[0.0, 0.0, 0.0], [sx, 0.0, 0.0], [sx, sy, 0.0], [0.0, sy, 0.0]])
    return apply_transform(board.world_from_board, np.vstack([spec.corners_board_m(), outer]))


def board_visibility(scene: Scene, q_rad: np.ndarray, *, camera: str) -> dict:
    """How the 2D camera of profile ``camera`` sees the scene's board at ``q_rad`` (the checks 2 and 4 above).

    Returns
    -------
    dict
        ``in_image``, ``min_square_px`` (the smallest square's width in pixels), ``large_enough``, ``tilt_deg``,
        ``tilt_ok``, ``rays``, ``blocked`` (rays that meet something before the board) and ``visible`` (all of it).

    Raises
    ------
    InputError
        The scene has no board.
    """
    from ..sensors.color import get_color_camera
    from .render import raycast_world

    scene.require_board()
    color = get_color_camera(camera)
    intr = color.intrinsics
    scene.set_joints(q_rad)
    world_from_color = scene.world_from_link("camera_optical") @ color.depth_from_color
    color_from_world = invert_transform(world_from_color)
    points = apply_transform(color_from_world, _board_points(scene))
    z = points[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx_px * points[:, 0] / z + intr.cx_px
        v = intr.fy_px * points[:, 1] / z + intr.cy_px
    mu, mv = IMAGE_MARGIN_FRACTION * intr.width_px, IMAGE_MARGIN_FRACTION * intr.height_px
    in_image = bool(np.all(z > 0) and np.all((u >= mu) & (u <= intr.width_px - 1 - mu) & (v >= mv) & (v <= intr.height_px - 1 - mv)))
    min_square_px = float(intr.fx_px * scene.board.spec.square_m / z.max()) if np.all(z > 0) else 0.0
    centre = points.mean(axis=0)
    normal = color_from_world[:3, :3] @ (-scene.board.world_from_board[:3, 2])  # the printed face's outward normal
    tilt_deg = float(np.degrees(np.arccos(np.clip(normal @ (-centre) / np.linalg.norm(centre), -1.0, 1.0))))
    world = raycast_world(scene, color_from_world)
    distance = np.linalg.norm(points, axis=1)
    t, _, body = world.cast(np.zeros_like(points), points / distance[:, None])
    blocked = int(np.count_nonzero(t < distance - RAY_HIT_TOL_M))
    large_enough, tilt_ok = min_square_px >= MIN_SQUARE_PX, tilt_deg <= MAX_BOARD_TILT_DEG
    return {"in_image": in_image, "min_square_px": min_square_px, "large_enough": large_enough, "tilt_deg": tilt_deg, "tilt_ok": tilt_ok,
            "rays": int(len(points)), "blocked": blocked, "visible": in_image and large_enough and tilt_ok and blocked == 0}


class _BoardSelector(_Selector):
    """The candidates of one board pose set: the capture poses' grid and selection, the board's checks."""

    def __init__(self, scene: Scene, q_default: np.ndarray, camera: str, max_offset_deg: float):
        from ..sensors.color import get_color_camera

        self._color = get_color_camera(camera)
        self._board_world = _board_points(scene)
        super().__init__(scene, q_default, camera, max_offset_deg, for_capture=False)  # a board's views: its own checks, no table rule
        world_from_default = self._fk(q_default)
        self.rotation_weight_m = float(np.linalg.norm(world_from_default[:3, 3] - self._board_world.mean(axis=0)))

    def _in_image_and_range(self, world_from_camera: np.ndarray) -> np.ndarray:
        intr = self._color.intrinsics
        if len(world_from_camera) == 0:
            return np.zeros(0, bool)
        color_from_world = np.array([invert_transform(m @ self._color.depth_from_color) for m in world_from_camera])
        z, in_image = _in_image(color_from_world, self._board_world, intr)
        with np.errstate(divide="ignore", invalid="ignore"):
            square_px = intr.fx_px * self.scene.board.spec.square_m / z.max(axis=1)
        return in_image & (square_px >= MIN_SQUARE_PX - PREFILTER_SLACK_PX)

    def _visible(self, q_rad: np.ndarray) -> bool:
        """The board is seen (:func:`board_visibility`)."""
        return bool(board_visibility(self.scene, q_rad, camera=self.camera)["visible"])

    def off_centre(self) -> np.ndarray:
        """(N,) how far each candidate's view puts the board from the image's centre: the largest of its corners'
        offsets, as a fraction of the half width or half height (1: at the border)."""
        intr = self._color.intrinsics
        color_from_world = np.array([invert_transform(m @ self._color.depth_from_color) for m in self.world_from_camera]).reshape(-1, 4, 4)
        pts = np.einsum("nij,mj->nmi", color_from_world[:, :3, :3], self._board_world) + color_from_world[:, None, :3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            du = np.abs(intr.fx_px * pts[..., 0] / pts[..., 2]) / (intr.width_px / 2)
            dv = np.abs(intr.fy_px * pts[..., 1] / pts[..., 2]) / (intr.height_px / 2)
        return np.where(np.all(pts[..., 2] > 0, axis=1), np.maximum(du, dv).max(axis=1), np.inf)


def board_view_pose(scene: Scene, q_near_rad, *, camera: str | CameraProfile, max_offset_deg: float = DEFAULT_MAX_OFFSET_DEG) -> np.ndarray:
    """The pose of the J1-J3 grid about ``q_near_rad`` that shows the board closest to the image's centre.

    Of the grid's candidates (:func:`board_pose_set`'s), those whose board corners are all in the image are ranked by
    how far their farthest corner lies from the image's centre; the first that passes the collision and occlusion
    checks is returned. A view centred on the board leaves room for the pose set's spread around it.

    Parameters
    ----------
    scene : Scene
        The cell, with a board; its joints are restored when the call returns.
    q_near_rad : (6,) float array, radians, URDF joint angles
        The centre of the grid (the capture pose) and the wrist's angles.
    camera : str or CameraProfile
        The profile whose 2D camera sees the board.
    max_offset_deg : float, degrees
        Half-width of the box of offsets on each camera joint.

    Returns
    -------
    (6,) float array, radians, URDF joint angles

    Raises
    ------
    InputError
        No board, or no pose of the grid sees the whole board without collision or occlusion.
    """
    q_near = _check_q(q_near_rad, "q_near_rad")
    max_offset_deg = _check_offset(max_offset_deg)
    name = _camera_name(camera)
    scene.require_board()
    q_before = scene.joints()
    try:
        selector = _BoardSelector(scene, q_near, name, max_offset_deg)
        off = np.where(selector.prefilter, selector.off_centre(), np.inf)
        for i in np.argsort(off, kind="stable"):
            if not np.isfinite(off[i]):
                break
            if selector.valid(int(i)):
                return selector.q[int(i)].copy()
        raise InputError(f"robot {scene.robot.name!r} with camera {name!r}: no pose in the +-{max_offset_deg:g} deg box about "
                         f"{np.degrees(q_near).round(3).tolist()} deg sees the whole board ({int(selector.prefilter.sum())} of "
                         f"{len(selector.q)} have it in the image, {selector.checked_count} checked for collisions and occlusion); "
                         f"place the board nearer the camera's view")
    finally:
        scene.set_joints(q_before)


def board_pose_set(scene: Scene, q_default_rad, count: int, *, camera: str | CameraProfile,
                   max_offset_deg: float = DEFAULT_MAX_OFFSET_DEG) -> np.ndarray:
    """``count`` poses from which the 2D camera of ``camera`` sees the scene's whole board, collision-free, spread.

    The rule is the capture poses' (:func:`capture_pose_set`) with the board's checks (this section's comment):
    deterministic, the first row the default, the others on the J1-J3 grid about it, chosen farthest-first in camera
    pose space (a turn weighted by the distance to the board's centre).

    Parameters
    ----------
    scene : Scene
        The cell, with a board (``Scene(..., board=...)``); its joints are restored when the call returns.
    q_default_rad : (6,) float array, radians, URDF joint angles
        A pose that sees the board: the first row, and the wrist's angles of every row.
    count : int
        How many poses (at least 1).
    camera : str or CameraProfile
        The profile whose 2D camera sees the board.
    max_offset_deg : float, degrees
        Half-width of the box of offsets on each camera joint about the default.

    Returns
    -------
    (count, 6) float array, radians, URDF joint angles

    Raises
    ------
    InputError
        No board, bad arguments, a default pose that does not see the board or collides, or fewer than ``count``
        valid poses in the box (the message says how many were found and what to change).
    """
    q_default = _check_q(q_default_rad, "q_default_rad")
    count = _check_count(count)
    max_offset_deg = _check_offset(max_offset_deg)
    name = _camera_name(camera)
    q_before = scene.joints()
    try:
        seen = board_visibility(scene, q_default, camera=name)
        problems = capture_problems(scene, q_default)
        if not seen["visible"] or problems:
            raise InputError(f"robot {scene.robot.name!r} with camera {name!r}: the default board pose {np.degrees(q_default).round(3).tolist()} deg "
                             f"does not see the whole board or collides ({seen}; {'; '.join(problems) or 'no collision'}); "
                             f"place the board where the camera sees it")
        if count == 1:
            return q_default[None].copy()
        selector = _BoardSelector(scene, q_default, name, max_offset_deg)
        chosen, found, exact = selector.select(count - 1, start_rad=q_default[None], exclude_rad=np.zeros((0, len(q_default))))
        if found < count - 1:
            raise InputError(f"robot {scene.robot.name!r} with camera {name!r}: a board pose set needs {count} poses and "
                             f"{'found' if exact else 'at most'} {found + 1} exist among {len(selector.q)} candidates in the "
                             f"+-{max_offset_deg:g} deg box ({int(selector.prefilter.sum())} see the board in the image, "
                             f"{selector.checked_count} checked for collisions and occlusion); ask for fewer poses or a larger box")
        return np.vstack([q_default[None], chosen])
    finally:
        scene.set_joints(q_before)
