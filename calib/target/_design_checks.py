"""Checks of a target design: can the tool touch every vertex, which faces a camera sees, and the piece's symmetries.

Dimensions in mm (a design's JSON) unless the name says otherwise; directions in the target frame.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from ._design import COORD_TOL_MM, MAX_VIEW_ANGLE_DEG, MIN_SEPARATION_MM, TOOL_LENGTH_MM, _boundary_cells, _Grid, _grid
from ._target import Target, load_target

__all__ = ["design_checks", "faces_visible", "design_summary", "symmetries"]


def _load_design(doc: dict) -> Target:
    """The design as the calibrator reads it: written to a temporary file and loaded with load_target."""
    if not isinstance(doc, dict):
        raise InputError(f"design: expected a target description (dict), got a {type(doc).__name__}")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "design.json"
        path.write_text(json.dumps(doc))
        try:
            return load_target(path)
        except InputError as exc:
            raise InputError(str(exc).replace(f"target file {path}", f"design {doc.get('name', '')!r}")) from None


def _target_grid(target: Target) -> _Grid:
    lo = np.array([c.min_corner_m for c in target.cubes], float)
    hi = lo + np.array([c.edge_m for c in target.cubes], float)[:, None]
    return _grid(lo, hi, tol=COORD_TOL_MM * 1e-3)


def design_checks(doc: dict, *, tool_length_mm: float = TOOL_LENGTH_MM, min_separation_mm: float = MIN_SEPARATION_MM,
                  step_mm: float = 1.0) -> list[dict]:
    """Geometric checks of a design's vertices that need no simulator, one row per vertex.

    Parameters
    ----------
    doc : dict
        A target description (as :func:`design_target` returns, or read from a target JSON); it is loaded with
        :func:`calib.load_target`, so it must pass that function's checks.
    tool_length_mm : float, mm
        Length of the tool along its approach: the ray from the vertex is sampled every ``step_mm`` up to it.
    min_separation_mm : float, mm
        Vertices closer than this to another are flagged (hard to touch apart).
    step_mm : float, mm
        Sampling step along the approach ray.

    Returns
    -------
    list of dict, one per vertex in touch order
        ``id``; ``vertex_mm`` (x, y, z in mm, target frame); ``faces`` (the three face names);
        ``condition_number`` (2-norm, of the 3x3 matrix of the face normals; 1 for mutually perpendicular faces);
        ``approach_clear`` (no sample of the approach ray within ``tool_length_mm`` lies in the piece, by
        :meth:`Target.contains`, or below the table, z < 0); ``nearest_id`` and ``nearest_distance_mm`` (the
        nearest other vertex; ``None`` and ``inf`` for a lone vertex); ``too_close`` (nearer than ``min_separation_mm``).

    Raises
    ------
    InputError
        A document :func:`calib.load_target` refuses, or a non-positive tool length or step.
    """
    if not (tool_length_mm > 0 and step_mm > 0):
        raise InputError(f"design checks: tool length and step must be positive mm, got {tool_length_mm!r} and {step_mm!r}")
    target = _load_design(doc)
    vertices_m = target.vertices_target
    normals = target.face_normals[target.vertex_faces]  # (V, 3, 3)
    condition = np.linalg.cond(normals)
    t_m = np.arange(step_mm, tool_length_mm + step_mm / 2, step_mm) * 1e-3
    ray_m = vertices_m[:, None, :] + t_m[None, :, None] * target.approach_target[:, None, :]  # (V, T, 3)
    blocked = target.contains(ray_m.reshape(-1, 3)).reshape(ray_m.shape[:2]) | (ray_m[..., 2] < 0)
    distance_mm = np.linalg.norm(vertices_m[:, None] - vertices_m[None], axis=-1) * 1e3
    np.fill_diagonal(distance_mm, np.inf)
    rows = []
    for k, vid in enumerate(target.vertex_ids):
        nearest = int(np.argmin(distance_mm[k])) if len(vertices_m) > 1 else None
        nearest_mm = float(distance_mm[k, nearest]) if nearest is not None else math.inf
        rows.append({
            "id": int(vid),
            "vertex_mm": [float(v) + 0.0 for v in vertices_m[k] * 1e3],  # + 0.0: no -0.0
            "faces": [target.face_names[f] for f in target.vertex_faces[k]],
            "condition_number": float(condition[k]),
            "approach_clear": bool(not blocked[k].any()),
            "nearest_id": int(target.vertex_ids[nearest]) if nearest is not None else None,
            "nearest_distance_mm": nearest_mm,
            "too_close": bool(nearest_mm < min_separation_mm - COORD_TOL_MM),  # exactly 10 mm apart is not too close
        })
    return rows


def _ray_blocked(origins: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether rays ``origins + t direction`` (t > 0) pass through any box ``[lo, hi]`` (slab test).

    origins : (P, 3); direction : (3,); lo, hi : (M, 3); returns (P,) bool. A ray that only grazes a box
    (zero length inside) is not blocked.
    """
    o = origins[:, None, :]
    parallel = direction == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo[None] - o) / direction
        t2 = (hi[None] - o) / direction
    near, far = np.minimum(t1, t2), np.maximum(t1, t2)
    inside = (o >= lo[None]) & (o <= hi[None])
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), near)
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), far)
    t_in, t_out = np.max(near, axis=-1), np.min(far, axis=-1)
    return np.any(t_out > np.maximum(t_in, 0.0) + 1e-12, axis=1)


def faces_visible(doc: dict, view_dir_target: Sequence[float], *, samples_per_cell: int = 4,
                  max_angle_deg: float = MAX_VIEW_ANGLE_DEG) -> list[str]:
    """The faces a camera looking from ``view_dir_target`` sees, at least in part.

    A face counts when its outward normal is within ``max_angle_deg`` of the view direction
    (``n . v > cos(max_angle_deg)``) and not fully occluded. The occlusion test is approximate: the camera is at
    infinity (parallel rays along ``view_dir_target``); each face's boundary region (the boundary cell faces of
    the cubes' grid in its plane) is sampled on a ``samples_per_cell`` x ``samples_per_cell`` grid per cell face,
    just off the face, and a sample sees the camera when its ray toward the viewer meets no cube and does not
    go below the table (z = 0). A face visible only through gaps narrower than the sample spacing is missed;
    the camera's own perspective and field of view are ignored.

    Parameters
    ----------
    doc : dict
        A target description (loaded with :func:`calib.load_target`).
    view_dir_target : (3,) float sequence, target frame
        Direction from the piece toward the camera (need not be unit length), such as ``(1, 1, 1)``: in front
        (+x, +y) and above.
    samples_per_cell : int
        Samples per side of each boundary cell face.
    max_angle_deg : float, degrees
        Largest angle between a face's normal and the view direction.

    Returns
    -------
    list of str
        The visible faces' names, in the document's face order.

    Raises
    ------
    InputError
        A document :func:`calib.load_target` refuses, a zero or non-finite view direction, or fewer than one sample per cell.
    """
    view = np.asarray(view_dir_target, float)
    if view.shape != (3,) or not np.all(np.isfinite(view)) or not np.any(view):
        raise InputError(f"view direction must be a non-zero 3-vector in the target frame, got {view_dir_target!r}")
    if int(samples_per_cell) < 1:
        raise InputError(f"samples per cell must be at least 1, got {samples_per_cell!r}")
    view = view / np.linalg.norm(view)
    target = _load_design(doc)
    grid = _target_grid(target)
    cells_by_plane = _boundary_cells(grid)
    lo = np.array([c.min_corner_m for c in target.cubes], float)
    hi = lo + np.array([c.edge_m for c in target.cubes], float)[:, None]
    s = int(samples_per_cell)
    fractions = (np.arange(s) + 0.5) / s
    eps_m = 1e-6
    seen = []
    for face_name, normal, offset_m in zip(target.face_names, target.face_normals, target.face_offsets_m):
        if normal @ view <= math.cos(math.radians(max_angle_deg)):
            continue
        axis = int(np.argmax(np.abs(normal)))
        if abs(abs(normal[axis]) - 1.0) > 1e-9:
            continue  # not an axis-aligned plane: no boundary of a union of axis-aligned cubes lies in it
        sign = int(np.sign(normal[axis]))
        coordinate = sign * offset_m
        plane = np.nonzero(np.abs(grid.coords[axis] - coordinate) < 1e-9)[0]
        cells = cells_by_plane.get((axis, sign, int(plane[0]))) if len(plane) else None
        if cells is None:
            continue
        a1, a2 = (axis + 1) % 3, (axis + 2) % 3
        points = np.empty((len(cells), s, s, 3))
        points[..., axis] = coordinate + sign * eps_m
        for a, shape in ((a1, (-1, s, 1)), (a2, (-1, 1, s))):
            c_lo, c_hi = grid.coords[a][cells[:, a]], grid.coords[a][cells[:, a] + 1]
            points[..., a] = (c_lo[:, None] + fractions[None] * (c_hi - c_lo)[:, None]).reshape(shape)
        points = points.reshape(-1, 3)
        blocked = _ray_blocked(points, view, lo, hi) | (view[2] < 0)
        if not np.all(blocked):
            seen.append(face_name)
    return seen


def design_summary(doc: dict, *, view_dir_target: Sequence[float] = (1.0, 1.0, 1.0), tool_length_mm: float = TOOL_LENGTH_MM,
                   min_separation_mm: float = MIN_SEPARATION_MM) -> dict:
    """Counts and flags of a design: its size, the faces a view sees and the vertices :func:`design_checks` flags.

    Parameters
    ----------
    doc : dict
        A target description (loaded with :func:`calib.load_target`).
    view_dir_target : (3,) float sequence, target frame
        Direction toward the camera for :func:`faces_visible`; default ``(1, 1, 1)``, in front and above.
    tool_length_mm, min_separation_mm : float, mm
        As for :func:`design_checks`.

    Returns
    -------
    dict
        ``name``; ``n_cubes``, ``n_faces``, ``n_vertices``; ``bounds_mm`` ({``min``, ``max``, ``size``}: 3 floats
        each, mm, target frame); ``visible_faces`` (names) and ``n_visible_faces``; ``vertices_on_visible_faces``
        (ids of the vertices whose three faces are all visible); ``max_condition_number``; ``blocked_approach``
        (ids whose approach ray meets the piece); ``too_close`` (ids nearer than ``min_separation_mm`` to another);
        ``min_vertex_distance_mm``.

    Raises
    ------
    InputError
        As :func:`design_checks` and :func:`faces_visible`.
    """
    target = _load_design(doc)
    rows = design_checks(doc, tool_length_mm=tool_length_mm, min_separation_mm=min_separation_mm)
    visible = faces_visible(doc, view_dir_target)
    lo_m, hi_m = target.bounds_m()
    return {
        "name": target.name,
        "n_cubes": len(target.cubes),
        "n_faces": target.n_faces,
        "n_vertices": target.n_vertices,
        "bounds_mm": {"min": [float(v) for v in lo_m * 1e3], "max": [float(v) for v in hi_m * 1e3],
                      "size": [float(v) for v in (hi_m - lo_m) * 1e3]},
        "visible_faces": visible,
        "n_visible_faces": len(visible),
        "vertices_on_visible_faces": [r["id"] for r in rows if all(f in visible for f in r["faces"])],
        "max_condition_number": max((r["condition_number"] for r in rows), default=math.nan),
        "blocked_approach": [r["id"] for r in rows if not r["approach_clear"]],
        "too_close": [r["id"] for r in rows if r["too_close"]],
        "min_vertex_distance_mm": min((r["nearest_distance_mm"] for r in rows), default=math.inf),
    }


def _proper_rotations() -> list[np.ndarray]:
    """The 23 rotations other than the identity that map the axes onto the axes (signed permutation matrices, det +1)."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            r = np.zeros((3, 3), int)
            r[range(3), perm] = signs
            if round(np.linalg.det(r)) == 1 and not np.array_equal(r, np.eye(3, dtype=int)):
                out.append(r)
    return out


def symmetries(doc: dict) -> list[np.ndarray]:
    """The proper rotations (other than the identity) that map the design's solid onto itself, up to a shift.

    A piece that looks the same turned cannot be calibrated: its faces in the cloud and its touched vertices are each
    matched to the model up to that turn, independently, and the two matchings need not agree (the centred tower,
    turned by 90 degrees about z, gave a calibration 90 degrees off with residuals of 0.03 um in the noise-free twin).
    A mirror symmetry does no harm (the podium is mirror-symmetric in x and y): no rigid motion realises it.

    Parameters
    ----------
    doc : dict
        A target description (loaded with :func:`calib.load_target`).

    Returns
    -------
    list of (3, 3) int arrays
        Each rotation R, target frame, with R (solid) = solid + t for some t; empty for an unambiguous piece.
    """
    target = _load_design(doc)
    lo = np.array([c.min_corner_m for c in target.cubes], float) * 1e3
    hi = lo + np.array([c.edge_m for c in target.cubes], float)[:, None] * 1e3

    def normalised(lo_: np.ndarray, hi_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shift = lo_.min(axis=0)
        return lo_ - shift, hi_ - shift

    lo0, hi0 = normalised(lo, hi)

    def occupied(boxes_lo: np.ndarray, boxes_hi: np.ndarray, points: np.ndarray) -> np.ndarray:
        inside = (points[:, None, :] > boxes_lo[None] - 1e-9) & (points[:, None, :] < boxes_hi[None] + 1e-9)
        return inside.all(axis=2).any(axis=1)

    found = []
    for r in _proper_rotations():
        a, b = lo0 @ r.T, hi0 @ r.T
        lo1, hi1 = normalised(np.minimum(a, b), np.maximum(a, b))
        if not np.allclose(np.sort(hi1.max(axis=0)), np.sort(hi0.max(axis=0))) or not np.allclose(hi1.max(axis=0), hi0.max(axis=0)):
            continue
        # Both solids are unions of grid cells on their joint coordinates: compare every cell's centre.
        axes = [np.unique(np.round(np.concatenate([lo0[:, k], hi0[:, k], lo1[:, k], hi1[:, k]]), 6)) for k in range(3)]
        centres = np.stack(np.meshgrid(*[(c[:-1] + c[1:]) / 2 for c in axes], indexing="ij"), axis=-1).reshape(-1, 3)
        if np.array_equal(occupied(lo0, hi0, centres), occupied(lo1, hi1, centres)):
            found.append(r)
    return found
