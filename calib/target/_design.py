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

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import InputError

__all__ = [
    "ARRANGEMENTS",
    "arrangement_cubes",
    "design_from_cubes",
    "design_target",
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


