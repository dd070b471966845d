"""Where the standard method's ChArUco board lies in the cell: on the table beside the target, in the camera's view.

:func:`board_placement_in_view` searches the table top around the target on a grid (``SEARCH_STEP_M`` apart, within
``SEARCH_RADIUS_M`` of the target's centre) and over two yaws (the board's x axis along the image's rows as the camera
sees the table, or across them). A candidate is kept when, at the capture pose, with the profile's 2D camera:

- every chessboard corner and outer corner of the board is in the image, ``IMAGE_MARGIN_FRACTION`` from the border,
  a square spans at least ``MIN_SQUARE_PX`` and the board is seen within ``MAX_BOARD_TILT_DEG`` of face-on
  (the checks of ``sim.twin.poses.board_visibility``, here by projection);
- the plate's outline, widened by ``CLEARANCE_M``, meets neither the target's footprint nor a background box, and lies
  on the table;
- then, in a scene with the board, no ray from the camera to a corner meets the piece or the arm first.

Of those, the first whose image is closest to the image's centre and which passes ``board_visibility`` in a scene
with the board (no ray to a corner blocked) is taken. Deterministic: no randomness, ties to the first in grid order.
"""

from __future__ import annotations

import math

import numpy as np

from calib import InputError, apply_transform, invert_transform

from ..cell.board import BoardPlacement, BoardSpec
from ..cell.scene import BACKGROUND_BOXES, Scene
from .poses import MAX_BOARD_TILT_DEG, MIN_SQUARE_PX, board_visibility
from .views import IMAGE_MARGIN_FRACTION

__all__ = ["board_placement_in_view", "SEARCH_STEP_M", "SEARCH_RADIUS_M", "CLEARANCE_M"]

#: Spacing of the candidate board centres on the table (metres).
SEARCH_STEP_M = 0.01
#: Candidates lie within this of the target's footprint centre (metres).
SEARCH_RADIUS_M = 0.6
#: At most this many of the candidates, closest to the image's centre first, are checked with rays.
MAX_RAY_CHECKS = 40
#: The plate keeps this far from the target's footprint, the background boxes and the table's edge (metres).
CLEARANCE_M = 0.03


def _rectangle(centre_xy: np.ndarray, half: tuple[float, float], yaw_rad: float) -> np.ndarray:
    """(4, 2) corners of a rectangle on the table, world xy, metres."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    r = np.array([[c, -s], [s, c]])
    return centre_xy + (np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.asarray(half)) @ r.T


def _separated(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Two convex polygons (k, 2) are at least ``gap`` apart along some edge normal (separating axis test).

    In Python floats, the first separating axis ending the test: the search asks some 50 000 times, and for polygons of
    four corners numpy's per-call overheads made two thirds of the search's time (95 us a call against 10 us here)."""
    pa, pb = a.tolist(), b.tolist()
    for poly in (pa, pb):
        k = len(poly)
        for i in range(k):
            ex, ey = poly[(i + 1) % k][0] - poly[i][0], poly[(i + 1) % k][1] - poly[i][1]
            length = math.sqrt(ex * ex + ey * ey)
            nx, ny = -ey / length, ex / length
            along_a = [x * nx + y * ny for x, y in pa]
            along_b = [x * nx + y * ny for x, y in pb]
            if min(along_a) - max(along_b) >= gap or min(along_b) - max(along_a) >= gap:
                return True
    return False


#: Placements found, by cell (robot, target placement, target, camera, joints, board): deterministic, and a search.
_FOUND: dict = {}


def board_placement_in_view(scene: Scene, q_rad: np.ndarray, *, camera: str, spec: BoardSpec = BoardSpec()) -> BoardPlacement:
    """A placement of ``spec``'s plate on the table that the 2D camera of ``camera`` sees whole at ``q_rad`` (module docstring).

    Parameters
    ----------
    scene : Scene
        The cell without a board: its robot, target and background. Its joints are left at ``q_rad``.
    q_rad : (6,) float array, radians, URDF joint angles
        The capture pose.
    camera : str
        A profile name (``"zivid-one-plus-m"``, ``"kinect360"``).
    spec : BoardSpec
        The board.

    Returns
    -------
    BoardPlacement
        Centre xy (world frame, metres) and yaw (degrees).

    Raises
    ------
    InputError
        No place on the table beside the target where the camera sees the whole board.
    """
    key = (scene.robot.name, repr(scene.placement), scene.target.source, camera, tuple(np.asarray(q_rad, float).tolist()), spec)
    if key not in _FOUND:
        _FOUND[key] = _search(scene, np.asarray(q_rad, float), camera, spec)
    return _FOUND[key]


def _search(scene: Scene, q_rad: np.ndarray, camera: str, spec: BoardSpec) -> BoardPlacement:
    from ..sensors.color import get_color_camera

    color = get_color_camera(camera)
    intr = color.intrinsics
    scene.set_joints(q_rad)
    world_from_color = scene.world_from_link("camera_optical") @ color.depth_from_color
    color_from_world = invert_transform(world_from_color)
    lo, hi = scene.target.bounds_m()
    footprint = apply_transform(scene.world_from_target, np.array([[x, y, 0.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]))[:, :2]
    footprint = footprint[[0, 1, 3, 2]]  # a convex loop
    centre = footprint.mean(axis=0)
    obstacles = [footprint] + [_rectangle(np.array(c[:2]), (h[0], h[1]), 0.0) for _, c, h in BACKGROUND_BOXES]
    table_lo = np.array(Scene.TABLE_CENTER_M[:2]) - np.array(Scene.TABLE_HALF_EXTENTS_M[:2]) + CLEARANCE_M
    table_hi = np.array(Scene.TABLE_CENTER_M[:2]) + np.array(Scene.TABLE_HALF_EXTENTS_M[:2]) - CLEARANCE_M
    # The yaw at which the board's x axis runs along the image's rows, as the camera sees the table.
    right = world_from_color[:3, 0]
    yaw0 = math.degrees(math.atan2(right[1], right[0]))
    n = int(round(SEARCH_RADIUS_M / SEARCH_STEP_M))
    grid = np.arange(-n, n + 1) * SEARCH_STEP_M
    sx, sy = spec.squares_size_m
    outer = np.array([[0.0, 0.0, 0.0], [sx, 0.0, 0.0], [sx, sy, 0.0], [0.0, sy, 0.0]])
    board_points = np.vstack([spec.corners_board_m(), outer])
    half = (spec.outline_m[0] / 2, spec.outline_m[1] / 2)
    best: list[tuple[float, int, BoardPlacement]] = []
    order = 0
    for yaw in (yaw0, yaw0 + 90.0):
        for dx in grid:
            for dy in grid:
                xy = np.round(centre + (dx, dy), 4)
                if math.hypot(dx, dy) > SEARCH_RADIUS_M:
                    continue
                outline = _rectangle(xy, half, math.radians(yaw))
                if np.any(outline < table_lo) or np.any(outline > table_hi):
                    continue
                if not all(_separated(outline, ob, CLEARANCE_M) for ob in obstacles):
                    continue
                placement = BoardPlacement(center_xy_m=(float(xy[0]), float(xy[1])), yaw_deg=float(yaw))
                world_from_board = placement.world_from_board(spec, scene.table_top_z_m)
                pts = apply_transform(color_from_world @ world_from_board, board_points)
                z = pts[:, 2]
                if np.any(z <= 0):
                    continue
                u = intr.fx_px * pts[:, 0] / z + intr.cx_px
                v = intr.fy_px * pts[:, 1] / z + intr.cy_px
                mu, mv = IMAGE_MARGIN_FRACTION * intr.width_px, IMAGE_MARGIN_FRACTION * intr.height_px
                if not np.all((u >= mu) & (u <= intr.width_px - 1 - mu) & (v >= mv) & (v <= intr.height_px - 1 - mv)):
                    continue
                if intr.fx_px * spec.square_m / z.max() < MIN_SQUARE_PX:
                    continue
                normal = color_from_world[:3, :3] @ (-world_from_board[:3, 2])
                mid = pts.mean(axis=0)
                if math.degrees(math.acos(float(np.clip(normal @ (-mid) / np.linalg.norm(mid), -1, 1)))) > MAX_BOARD_TILT_DEG:
                    continue
                offset = float(np.hypot(u.mean() - intr.cx_px, v.mean() - intr.cy_px))
                best.append((offset, order, placement))
                order += 1
    best.sort(key=lambda item: (item[0], item[1]))
    for _, _, placement in best[:MAX_RAY_CHECKS]:
        with Scene(scene.robot, scene.target, scene.placement, board=(spec, placement)) as with_board:
            if board_visibility(with_board, q_rad, camera=camera)["visible"]:
                return placement
    raise InputError(f"robot {scene.robot.name!r} with camera {camera!r}: no place on the table within {SEARCH_RADIUS_M} m of the target "
                     f"where the camera sees the whole {spec.squares_x} x {spec.squares_y} board at the capture pose "
                     f"({len(best)} candidates passed the projection checks)")
