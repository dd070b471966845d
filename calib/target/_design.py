"""Target designs generated from cubes: the JSON description of a union of axis-aligned cubes.

A design is the document :func:`calib.load_target` reads (the schema of ``calib/targets/three_cubes.json``,
lengths in mm): cubes, the planar faces of the union's boundary and its touchable vertices, each with an
approach direction. :func:`design_from_cubes` computes it from cubes placed by hand, :func:`design_target`
from a named arrangement (:data:`ARRANGEMENTS`) of 2 to 5 edges; :func:`design_checks`,
:func:`design_summary` and :func:`faces_visible` judge a design without the simulator.

Lengths are in millimetres throughout this module (every name says so): a design is a file document, whose
unit is mm; the checks load it with :func:`calib.load_target` (metres) and report in mm.

The geometry is exact on the grid of the cubes' distinct coordinates (as ``sim/cell/mesh.py`` builds the
mesh): the union is a set of grid cells, its boundary every cell face between an occupied and an empty
cell, and the table (z <= 0) counts as empty.

Faces
    Every distinct oriented plane (outward normal +-x, +-y, +-z, and offset) that carries part of the
    boundary, the bottom (z = 0, on the table) included. ``cube`` lists the cubes whose faces carry that part
    of the boundary, in the order the cubes were given: their names joined (``"ABC"``), or joined with
    ``"+"`` when a cube's name is longer than one character. Names, with ``<cubes>`` that string:

    - ``<cubes>_x``, ``<cubes>_y``, ``<cubes>_top``: the +x, +y and +z faces (``A_x``, ``AB_top``);
    - ``back_x``, ``back_y``: the -x and -y faces in the planes of the piece's back, its bounding box's
      smallest x and y; other -x and -y faces are ``<cubes>_back_x``, ``<cubes>_back_y``;
    - ``bottom``: the -z face at z = 0; an underside higher up (an overhang) is ``<cubes>_bottom``.

    Order: x, y, then z; per axis the - side (back or bottom first) then the + side, each by the first
    cube listed, then by offset.

Vertices
    A grid point is a corner when the occupancy of its 8 surrounding cells (octants) changes across each of
    the three axis planes through it: not on a flat face (one axis) nor on a straight edge (two). Per axis,
    its face is the plane through it whose outward normal points to the free side. Left out: points on
    the table (z = 0); points where one axis has free sides both ways (a saddle where two cubes meet along
    an edge only: no single face per axis); underside corners with all four octants above occupied (no
    approach from above); and, unless ``back_corners=True``, the back corners, whose x and y faces are both
    back faces (-x and -y normals), which a capture from the front sees neither of (the three-cube target
    leaves out its corner (0, 0, 135 mm) so). Touch order: top down by z, then by the Chebyshev distance
    from the piece's back edge (x, y smallest) in the table plane, then the outer corner (largest x + y)
    first, then larger x first: a step's outer corner, its corner toward back_y, its corner toward back_x.

Approach directions
    ``(h_x, h_y, 1)`` (stated unnormalised, as in the three-cube file): always tilted up, toward the
    front (+x, +y) where it can. Of the four octants above the vertex, the tool takes the front one
    (+x, +y) if it is free, else the free one closest to the mean direction of the free ones (ties in the
    order (+,+), (+,-), (-,+), (-,-)); ``h`` points into that quadrant. Along an axis, ``|h|`` is 1 (leaning
    away from a wall by 45 degrees) where the quadrant across that axis is occupied, or where the only
    occupied quadrant above is the diagonal one (the corner of a higher cube); else 0.35 (mostly up). So a
    convex top corner gets (0.35, 0.35, 1) and a concave one (1, 1, 1) or (1, 0.35, 1), as in the three-cube
    file. (The plain mean of the free octants' directions would give (1, 1, 1) at every convex corner and
    (1, -3, 1) at that file's vertex 5.) If that ray meets a cube within ``TOOL_LENGTH_MM`` (a higher
    cube in front), the first of these that clears is taken instead: the other leans into the same
    quadrant ((1, 1), (0.35, 0.35), (1, 0.35), (0.35, 1)), then all the leans into the other free
    quadrants, in the order above. Every candidate lies in a free octant, so the approach never points
    into the piece; :func:`design_checks` reports the rays that stay blocked.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import InputError
from ._target import Target, load_target

__all__ = [
    "ARRANGEMENTS",
    "arrangement_cubes",
    "design_from_cubes",
    "design_target",
    "design_checks",
    "design_summary",
    "faces_visible",
]

#: Horizontal component of an approach direction that leans on no wall (its vertical component is 1).
APPROACH_TILT = 0.35
#: Coordinates closer than this (mm) are one plane (floating-point noise of a computed placement).
COORD_TOL_MM = 1e-7
#: Distinct coordinates closer than this (mm) would make sliver faces; refused.
MIN_STEP_MM = 0.1
#: Vertices closer than this (mm) to another are hard to touch apart (flagged by design_checks).
MIN_SEPARATION_MM = 10.0
#: Length of the touching tool along its approach (mm), for design_checks.
TOOL_LENGTH_MM = 80.0
#: A face is seen when its outward normal is within this angle of the view direction (degrees).
MAX_VIEW_ANGLE_DEG = 80.0

#: The named layouts of design_target: name -> rule. Edges are taken largest first: cube A is the largest.
ARRANGEMENTS: dict[str, str] = {
    "podium": "stacked, largest at the bottom, every cube flush with the one below at x = 0 and y = 0 "
              "(60/45/30 is calib/targets/three_cubes.json)",
    "staircase": "side by side along +x in decreasing size, flush at the back (y = 0), all on the table",
    "l": "an L on the table: A at the corner, the others alternately along +x (B, D) and +y (C, E), each "
         "flush at y = 0 (x arm) or x = 0 (y arm) against the previous cube of its arm; with 2 cubes, A and B along x",
    "pyramid": "a row along x with the largest cube A in the middle, B on its +x side and C on its -x side, "
               "all centred on A's mid-line in y; D stands centred on A's top and E centred on D's",
    "tower": "stacked, largest at the bottom, each cube centred on the one below",
    "offset-stack": "stacked, largest at the bottom, flush at the back x = 0 and centred in y on the one below "
                    "(breaks the podium's x <-> y mirror symmetry)",
}
_MIN_CUBES, _MAX_CUBES = 2, 5
_CUBE_NAMES = "ABCDE"
_AXES = "xyz"
# Quadrants (sign x, sign y) above a vertex, in the order of preference for ties.
_QUADRANTS = ((1, 1), (1, -1), (-1, 1), (-1, -1))


# --------------------------------------------------------------------------------------------------
# The grid of a union of cubes


@dataclass(frozen=True, eq=False)
class _Grid:
    """A union of axis-aligned boxes as occupied cells of the grid of their distinct coordinates.

    Attributes
    ----------
    coords : tuple of three (n_a + 1,) float arrays, the distinct coordinates per axis (any one length unit)
    occupied : (n_x, n_y, n_z) bool array, cells inside the union
    owner : (n_x, n_y, n_z) int array, the box each cell belongs to (-1: empty)
    lo_index, hi_index : (N, 3) int arrays, each box's grid extent (cells lo_index..hi_index - 1)
    """

    coords: tuple[np.ndarray, np.ndarray, np.ndarray]
    occupied: np.ndarray
    owner: np.ndarray
    lo_index: np.ndarray
    hi_index: np.ndarray


def _merge_coordinates(values: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Distinct values (those within ``tol`` of the previous one merged) and each value's index among them."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    new = np.concatenate([[True], np.diff(ordered) > tol])
    distinct = ordered[new]
    index = np.empty(len(values), int)
    index[order] = np.cumsum(new) - 1
    return distinct, index


def _grid(lo: np.ndarray, hi: np.ndarray, *, tol: float, min_step: float | None = None, unit: str = "mm") -> _Grid:
    """The grid of boxes ``[lo, hi]`` ((N, 3) arrays); with ``min_step``, refuse distinct coordinates closer than it."""
    coords, lo_index, hi_index = [], np.empty(lo.shape, int), np.empty(lo.shape, int)
    for axis in range(3):
        distinct, index = _merge_coordinates(np.concatenate([lo[:, axis], hi[:, axis]]), tol)
        if min_step is not None and len(distinct) > 1 and np.min(np.diff(distinct)) < min_step:
            k = int(np.argmin(np.diff(distinct)))
            raise InputError(f"cube faces at {_AXES[axis]} = {distinct[k]:g} and {distinct[k + 1]:g} {unit} are closer than "
                             f"{min_step:g} {unit}: they would make sliver faces; make them coplanar or move them apart")
        coords.append(distinct)
        lo_index[:, axis], hi_index[:, axis] = index[: len(lo)], index[len(lo):]
    shape = tuple(len(c) - 1 for c in coords)
    owner = np.full(shape, -1, int)
    for k, (a, b) in enumerate(zip(lo_index, hi_index)):
        owner[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = k
    return _Grid(tuple(coords), owner >= 0, owner, lo_index, hi_index)


def _boundary_cells(grid: _Grid) -> dict[tuple[int, int, int], np.ndarray]:
    """Boundary cell faces grouped by oriented plane.

    Returns
    -------
    dict
        ``(axis, sign, plane index) -> (K, 3) int array`` of the occupied cells whose face on the ``sign``
        side along ``axis`` is boundary (its neighbour there is empty, or off the grid).
    """
    padded = np.pad(grid.occupied, 1)
    out: dict[tuple[int, int, int], np.ndarray] = {}
    for axis in range(3):
        for sign in (-1, 1):
            neighbour = np.roll(padded, -sign, axis=axis)[1:-1, 1:-1, 1:-1]
            cells = np.argwhere(grid.occupied & ~neighbour)
            planes = cells[:, axis] + (1 if sign > 0 else 0)
            for plane in np.unique(planes):
                out[(axis, sign, int(plane))] = cells[planes == plane]
    return out


def _octants(grid: _Grid) -> np.ndarray:
    """Occupancy of the 8 cells around every grid point.

    Returns
    -------
    (n_x + 1, n_y + 1, n_z + 1, 2, 2, 2) bool array
        ``[i, j, k, dx, dy, dz]``: the cell on the - (0) or + (1) side of grid point (i, j, k) along each axis.
    """
    padded = np.pad(grid.occupied, 1)
    nx, ny, nz = (len(c) for c in grid.coords)
    out = np.empty((nx, ny, nz, 2, 2, 2), bool)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                out[..., dx, dy, dz] = padded[dx:dx + nx, dy:dy + ny, dz:dz + nz]
    return out


def _corner_sides(octants: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per grid point and axis, whether a boundary face through it has its outward normal toward + and toward -.

    Returns
    -------
    plus, minus : (n_x + 1, n_y + 1, n_z + 1, 3) bool arrays
    """
    plus, minus = [], []
    for axis in range(3):
        low, high = np.take(octants, 0, axis=3 + axis), np.take(octants, 1, axis=3 + axis)
        plus.append(np.any(low & ~high, axis=(-2, -1)))
        minus.append(np.any(~low & high, axis=(-2, -1)))
    return np.stack(plus, axis=-1), np.stack(minus, axis=-1)


def _approach_candidates(upper: np.ndarray) -> list[tuple[float, float, float]]:
    """Approach directions ``(h_x, h_y, 1)`` for a vertex, in order of preference (the rule is in the module's docstring).

    Parameters
    ----------
    upper : (2, 2) bool array, occupancy of the four octants above the vertex, ``[dx, dy]`` with 0 the - side
        and 1 the + side; not all occupied

    Returns
    -------
    list of (float, float, float), unnormalised, z component 1
        First the rule's direction; then, for a tool that this one would not clear, the other leans into the
        same quadrant, then those into the other free quadrants. Each lies in a free octant.
    """
    def occupied(q: tuple[int, int]) -> bool:
        return bool(upper[(q[0] + 1) // 2, (q[1] + 1) // 2])

    free = [q for q in _QUADRANTS if not occupied(q)]
    mean = np.mean(free, axis=0)
    # The front quadrant first if free, then by closeness to the mean free direction (stable: ties keep _QUADRANTS' order).
    ranked = sorted(free, key=lambda q: (q != (1, 1), -float(np.dot(q, mean))))
    out: list[tuple[float, float, float]] = []
    for qx, qy in ranked:
        across_x, across_y, diagonal = occupied((-qx, qy)), occupied((qx, -qy)), occupied((-qx, -qy))
        only_diagonal = diagonal and not across_x and not across_y
        lean_x = 1.0 if across_x or only_diagonal else APPROACH_TILT
        lean_y = 1.0 if across_y or only_diagonal else APPROACH_TILT
        for hx, hy in ((lean_x, lean_y), (1.0, 1.0), (APPROACH_TILT, APPROACH_TILT), (1.0, APPROACH_TILT), (APPROACH_TILT, 1.0)):
            if (qx * hx, qy * hy, 1.0) not in out:
                out.append((qx * hx, qy * hy, 1.0))
    return out


def _first_clear(vertex_mm: np.ndarray, candidates: list[tuple[float, float, float]], lo_mm: np.ndarray, hi_mm: np.ndarray,
                 *, tool_length_mm: float) -> tuple[float, float, float]:
    """The first candidate direction whose ray from the vertex clears the cubes for ``tool_length_mm`` (else the first)."""
    directions = np.array(candidates)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    t_mm = np.arange(1.0, tool_length_mm + 0.5, 1.0)
    ray = vertex_mm + t_mm[None, :, None] * directions[:, None, :]  # (C, T, 3)
    inside = np.all((ray[..., None, :] >= lo_mm - COORD_TOL_MM) & (ray[..., None, :] <= hi_mm + COORD_TOL_MM), axis=-1)
    clear = ~np.any(inside, axis=(1, 2))
    return candidates[int(np.argmax(clear))] if clear.any() else candidates[0]


# --------------------------------------------------------------------------------------------------
# Designs from cubes


def _number(value: float) -> int | float:
    """A JSON number: an int where the value is integral (``60``, not ``60.0``; never ``-0``)."""
    value = float(value)
    return int(value) if value.is_integer() else value


def _parse_cubes(cubes: Sequence) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, edges (N,) and min corners (N, 3) in mm, checked one by one."""
    if isinstance(cubes, (str, bytes)) or not isinstance(cubes, Sequence) or len(cubes) == 0:
        raise InputError(f"cubes: expected a non-empty list of (name, edge_mm, (x, y, z) min_corner_mm), got {cubes!r}")
    names, edges, corners = [], [], []
    for k, item in enumerate(cubes):
        try:
            name, edge, corner = item
            edge = float(edge)
            corner = [float(v) for v in corner]
        except (TypeError, ValueError):
            raise InputError(f"cube {k}: expected (name, edge_mm, (x, y, z) min_corner_mm), got {item!r}") from None
        if not isinstance(name, str) or not name.isalnum():
            raise InputError(f"cube {k}: its name must be a non-empty string of letters and digits, got {name!r}")
        if len(corner) != 3:
            raise InputError(f"cube {name!r}: min corner must be (x, y, z) in mm, got {item[2]!r}")
        if not (math.isfinite(edge) and edge > 0):
            raise InputError(f"cube {name!r}: edge must be a positive number of mm, got {edge!r}")
        if not all(math.isfinite(v) for v in corner):
            raise InputError(f"cube {name!r}: min corner must be finite, got {corner!r}")
        if name in names:
            raise InputError(f"cube names must be unique; {name!r} is given twice")
        names.append(name)
        edges.append(edge)
        corners.append(corner)
    return names, np.array(edges), np.array(corners)


def _check_piece(names: list[str], grid: _Grid, lo_mm: np.ndarray) -> None:
    """Refuse overlapping cubes, a piece not on the table, and cubes not joined through shared face area."""
    lo_i, hi_i = grid.lo_index, grid.hi_index
    # Overlap lengths (in grid steps) of every pair of cubes along each axis: > 0 overlap, 0 touch, < 0 apart.
    overlap = np.minimum(hi_i[:, None], hi_i[None]) - np.maximum(lo_i[:, None], lo_i[None])
    n = len(names)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    for i, j in pairs:
        if np.all(overlap[i, j] > 0):
            raise InputError(f"cubes {names[i]!r} and {names[j]!r} overlap in volume; the cubes of a piece may share faces, not volume")
    z_min = float(lo_mm[:, 2].min())
    if abs(z_min) > COORD_TOL_MM:
        raise InputError(f"the piece must rest on the table: its lowest cube bottom must be at z = 0 mm, got z = {z_min:g} mm")
    # Joined through a shared face: touching along one axis and overlapping with positive length along the others.
    positive = overlap > 0
    face = (np.sum(overlap == 0, axis=-1) == 1) & (np.sum(positive, axis=-1) == 2)
    component = list(range(n))

    def root(k: int) -> int:
        while component[k] != k:
            k = component[k]
        return k

    for i, j in pairs:
        if face[i, j]:
            component[root(j)] = root(i)
    main = root(int(np.argmin(lo_mm[:, 2])))
    for k in range(n):
        if root(k) == main:
            continue
        touching = [names[j] for j in range(n) if root(j) == main and np.all(overlap[k, j] >= 0)]
        if touching:
            raise InputError(f"cube {names[k]!r} touches {', '.join(repr(t) for t in touching)} only along an edge or at a corner; "
                             "the cubes must be joined through shared face area")
        where = "floating" if lo_mm[k, 2] > COORD_TOL_MM else "apart"
        raise InputError(f"cube {names[k]!r} is {where}: it shares no face area with the rest of the piece "
                         f"(its bottom at z = {lo_mm[k, 2]:g} mm); the cubes must form one piece joined through shared faces")


def _face_name(axis: int, sign: int, cubes: str, *, back: bool, on_table: bool) -> str:
    if sign > 0:
        return f"{cubes}_{('x', 'y', 'top')[axis]}"
    if axis == 2:
        return "bottom" if on_table else f"{cubes}_bottom"
    return f"back_{_AXES[axis]}" if back else f"{cubes}_back_{_AXES[axis]}"


def _default_description(names: list[str], edges: np.ndarray) -> str:
    listed = ", ".join(f"{n} {_number(e)}" for n, e in zip(names, edges))
    return (f"{len(names)} axis-aligned cube{'s' if len(names) > 1 else ''} (edges in mm: {listed}) joined into one rigid piece, "
            "generated by calib._design. Target frame: x and y horizontal, z up, the piece resting on the table at z = 0. "
            "Faces are planes n.x = offset with outward unit normals n. Each vertex is the intersection of three faces and "
            "lists an approach direction for the touching tool (outward, tip to tool body). Lengths are in the unit named by \"units\".")


def design_from_cubes(cubes: Sequence, *, name: str, description: str | None = None, back_corners: bool = False) -> dict:
    """The target description of a union of axis-aligned cubes: cubes, boundary faces, vertices and approaches.

    Parameters
    ----------
    cubes : sequence of (str, float, (float, float, float))
        ``(name, edge_mm, min_corner_mm)`` per cube, mm, target frame (x, y horizontal, z up): each cube spans
        ``min_corner_mm + [0, edge_mm]`` on each axis (so it is axis-aligned by construction). Names are
        letters and digits, unique. The cubes must not overlap in volume, must be joined through shared face
        area (not an edge or corner only), and the lowest must rest on the table (bottom at z = 0).
    name : str
        The target's name.
    description : str, optional
        Free text; by default one listing the cubes and the conventions.
    back_corners : bool
        Also list the back corners, whose x and y faces are both back faces (-x and -y normals); by default
        they are left out, as the three-cube target does (see the module's docstring).

    Returns
    -------
    dict
        The JSON document :func:`calib.load_target` reads, lengths in mm (``"units": "mm"``): ``name``,
        ``description``, ``units``, ``cubes`` [{name, edge, min_corner}], ``faces`` [{name, normal, cube,
        note?, offset}] and ``vertices`` [{id, faces [x face, y face, z face], approach}] in touch order,
        ids 1..V. Naming, order and the approach rule are in the module's docstring.

    Raises
    ------
    InputError
        Malformed cubes, non-positive edges, overlapping cubes, a piece not on the table, cubes not joined
        through shared face area, cube faces closer than ``MIN_STEP_MM`` without being coplanar, or cube
        names that make two faces' names equal.
    """
    names, edges, lo_mm = _parse_cubes(cubes)
    hi_mm = lo_mm + edges[:, None]
    grid = _grid(lo_mm, hi_mm, tol=COORD_TOL_MM, min_step=MIN_STEP_MM)
    _check_piece(names, grid, lo_mm)
    join = "".join if all(len(n) == 1 for n in names) else "+".join

    # Faces: the oriented planes that carry boundary, with the cubes whose faces carry it.
    faces: dict[tuple[int, int, int], dict[str, Any]] = {}
    for (axis, sign, plane), cells in _boundary_cells(grid).items():
        owners = np.unique(grid.owner[tuple(cells.T)])
        coordinate = float(grid.coords[axis][plane])
        back = sign < 0 and axis < 2 and plane == 0
        on_table = axis == 2 and sign < 0 and plane == 0
        cube_str = join(names[k] for k in owners)
        face: dict[str, Any] = {"name": _face_name(axis, sign, cube_str, back=back, on_table=on_table),
                                "normal": [sign if a == axis else 0 for a in range(3)], "cube": cube_str}
        if on_table:
            face["note"] = "rests on the table"
        elif back:
            face["note"] = (f"{'shared ' if len(owners) > 1 else ''}back face {_AXES[axis]}={_number(coordinate)}, "
                            "not seen by the default capture")
        elif sign < 0:
            face["note"] = "underside, faces the table" if axis == 2 else f"faces back (-{_AXES[axis]}), away from a capture from the front"
        face["offset"] = _number(sign * coordinate)
        face["_order"] = (axis, 0 if sign < 0 else 1, not (back or on_table), int(owners[0]), coordinate)
        faces[(axis, sign, plane)] = face
    face_names = [f["name"] for f in faces.values()]
    if len(set(face_names)) != len(face_names):
        duplicated = sorted({n for n in face_names if face_names.count(n) > 1})
        raise InputError(f"cube names {names} give two faces the same name ({', '.join(duplicated)}); rename the cubes")

    # Vertices: corners of the boundary, with one face per axis.
    octants = _octants(grid)
    plus, minus = _corner_sides(octants)
    corner = np.all(plus | minus, axis=-1) & ~np.any(plus & minus, axis=-1)
    corner[:, :, 0] = False  # on the table
    corner &= ~np.all(octants[..., 1], axis=(-2, -1))  # underside corners: nothing free above
    if not back_corners:
        corner &= ~(minus[..., 0] & minus[..., 1])
    points = np.argwhere(corner)
    xyz = np.stack([grid.coords[a][points[:, a]] for a in range(3)], axis=1)
    back_xy = np.array([grid.coords[0][0], grid.coords[1][0]])
    chebyshev = np.max(xyz[:, :2] - back_xy, axis=1)
    order = np.lexsort((-xyz[:, 0], -(xyz[:, 0] + xyz[:, 1]), chebyshev, -xyz[:, 2]))
    vertices = []
    for vid, k in enumerate(order, start=1):
        i = tuple(points[k])
        vertex_faces = [faces[(a, 1 if plus[i][a] else -1, i[a])]["name"] for a in range(3)]
        approach = _first_clear(xyz[k], _approach_candidates(octants[i][:, :, 1]), lo_mm, hi_mm, tool_length_mm=TOOL_LENGTH_MM)
        vertices.append({"id": vid, "faces": vertex_faces, "approach": [_number(v) for v in approach]})

    ordered_faces = sorted(faces.values(), key=lambda f: f["_order"])
    for f in ordered_faces:
        del f["_order"]
    return {
        "name": name,
        "description": description if description is not None else _default_description(names, edges),
        "units": "mm",
        "cubes": [{"name": n, "edge": _number(e), "min_corner": [_number(v) for v in c]} for n, e, c in zip(names, edges, lo_mm)],
        "faces": ordered_faces,
        "vertices": vertices,
    }


# --------------------------------------------------------------------------------------------------
# Named arrangements


def _check_arrangement(arrangement: str, edges_mm: Sequence[float]) -> list[float]:
    if arrangement not in ARRANGEMENTS:
        raise InputError(f"unknown arrangement {arrangement!r}; expected one of: {', '.join(ARRANGEMENTS)}")
    try:
        edges = [float(e) for e in edges_mm]
    except (TypeError, ValueError):
        raise InputError(f"arrangement {arrangement!r}: edges must be a list of {_MIN_CUBES} to {_MAX_CUBES} numbers of mm, got {edges_mm!r}") from None
    if not _MIN_CUBES <= len(edges) <= _MAX_CUBES:
        raise InputError(f"arrangement {arrangement!r} needs {_MIN_CUBES} to {_MAX_CUBES} cube edges, got {len(edges)} ({edges_mm!r})")
    if not all(math.isfinite(e) and e > 0 for e in edges):
        raise InputError(f"arrangement {arrangement!r}: edges must be positive numbers of mm, got {edges_mm!r}")
    return sorted(edges, reverse=True)


def arrangement_cubes(arrangement: str, edges_mm: Sequence[float]) -> list[tuple[str, float, tuple[float, float, float]]]:
    """The cubes of a named arrangement, as :func:`design_from_cubes` takes them.

    Parameters
    ----------
    arrangement : str
        A key of :data:`ARRANGEMENTS` (``"podium"``, ``"staircase"``, ``"l"``, ``"pyramid"``, ``"tower"``, ``"offset-stack"``).
    edges_mm : sequence of float, mm
        2 to 5 positive edges, in any order: they are taken largest first, named A, B, C, D, E.

    Returns
    -------
    list of (str, float, (float, float, float))
        ``(name, edge_mm, min_corner_mm)`` per cube, target frame, mm; the piece's bounding box starts at
        x = y = z = 0 (its back-bottom corner).

    Raises
    ------
    InputError
        An unknown arrangement (the message lists the valid ones), fewer than 2 or more than 5 edges, or an edge
        that is not a positive number.
    """
    e = _check_arrangement(arrangement, edges_mm)
    n = len(e)
    corners: list[tuple[float, float, float]] = []
    if arrangement == "podium":
        corners = [(0.0, 0.0, sum(e[:k])) for k in range(n)]
    elif arrangement == "staircase":
        corners = [(sum(e[:k]), 0.0, 0.0) for k in range(n)]
    elif arrangement == "l":
        arm_end = {0: e[0], 1: e[0]}  # where the next cube of the x arm (0) and the y arm (1) starts
        corners = [(0.0, 0.0, 0.0)]
        for k in range(1, n):
            arm = (k - 1) % 2
            corners.append((arm_end[0], 0.0, 0.0) if arm == 0 else (0.0, arm_end[1], 0.0))
            arm_end[arm] += e[k]
    elif arrangement == "pyramid":
        x_a = e[2] if n >= 3 else 0.0
        corners = [(x_a, 0.0, 0.0), (x_a + e[0], (e[0] - e[1]) / 2, 0.0)]
        if n >= 3:
            corners.append((0.0, (e[0] - e[2]) / 2, 0.0))
        z = e[0]
        for k in range(3, n):
            corners.append((x_a + (e[0] - e[k]) / 2, (e[0] - e[k]) / 2, z))
            z += e[k]
    elif arrangement == "tower":
        corners = [((e[0] - e[k]) / 2, (e[0] - e[k]) / 2, sum(e[:k])) for k in range(n)]
    elif arrangement == "offset-stack":
        corners = [(0.0, (e[0] - e[k]) / 2, sum(e[:k])) for k in range(n)]
    return [(_CUBE_NAMES[k], e[k], corners[k]) for k in range(n)]


def design_target(arrangement: str, edges_mm: Sequence[float], *, name: str | None = None, back_corners: bool = False) -> dict:
    """The target description of a named arrangement of 2 to 5 cubes.

    Parameters
    ----------
    arrangement : str
        A key of :data:`ARRANGEMENTS`; the rules are its values.
    edges_mm : sequence of float, mm
        2 to 5 positive cube edges, taken largest first (cube A is the largest).
    name : str, optional
        The target's name; default ``"<arrangement> <edges joined by />"``, such as ``"podium 60/45/30"``.
    back_corners : bool
        Also list the back corners (see :func:`design_from_cubes`).

    Returns
    -------
    dict
        The JSON document (mm) of :func:`design_from_cubes`.

    Raises
    ------
    InputError
        An unknown arrangement (the message lists the valid ones), or not 2 to 5 positive edges.
    """
    cubes = arrangement_cubes(arrangement, edges_mm)
    label = "/".join(f"{_number(edge)}" for _, edge, _ in cubes)
    description = (f"{len(cubes)} axis-aligned cubes (edges {label} mm) joined into one rigid piece, arrangement "
                   f"{arrangement!r}: {ARRANGEMENTS[arrangement]}. Target frame: origin at the back-bottom corner of the "
                   "bounding box, x and y along its back edges, z up, the piece resting on the table at z = 0. Faces are "
                   "planes n.x = offset with outward unit normals n. Each vertex is the intersection of three faces and lists "
                   "an approach direction for the touching tool (outward, tip to tool body). Lengths are in the unit named by \"units\".")
    return design_from_cubes(cubes, name=name if name is not None else f"{arrangement} {label}", description=description,
                             back_corners=back_corners)


# --------------------------------------------------------------------------------------------------
# Checks without a simulator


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
