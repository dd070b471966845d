"""Which target vertex each touched point is: checks of the touched points and recovery of the touch order.

The touched points' distance pattern is the target's (up to the touch error), so
the correspondence follows from geometry alone: a hypothesis maps three touched
points onto three target vertices whose distances agree, Kabsch gives the
target's pose in the base frame, and every other touched point is assigned to
the posed vertex nearest to it. The hypothesis that explains the most touched
points (then with the smallest residual) wins. Proper rotations only: the
three-cube piece is mirror-symmetric (x <-> y) and its mirror image would
match the distances just as well, but not a rigid motion. A touch that no
posed vertex explains is a bad touch (a slipped tip); a vertex claimed by two
touched points keeps the nearer one.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import DegenerateGeometryError, InputError
from ..geometry import apply_transform, rigid_transform_kabsch
from ..target import Target, check_vertex_ids

__all__ = ["VertexAssignment", "assign_vertices", "check_touched_geometry", "parse_vertex_ids"]

#: A touched point is the posed vertex nearest to it if it lies this close (the nearest other vertex is >= 15 mm away).
ASSIGN_TOL_M = 4e-3
#: Touched points whose out-of-plane RMS is below this are called coplanar.
COPLANAR_RMS_M = 1e-3
#: Relative scale error of the touched points' distances that the unit check tolerates.
SCALE_TOL = 0.05
#: Row triples tried as hypotheses, best spread first.
MAX_ROW_TRIPLES = 12

_UNIT_FACTORS = {1e-3: "the file's numbers look like metres read as mm: add a line '# units: m'",
                 1e3: "the file's numbers look like mm read as metres: remove '# units: m' (mm is the default)",
                 1 / 25.4: "the file's numbers look like inches? write them in mm",
                 25.4: "the file's numbers are 25.4 times too large (inches?); write them in mm"}


def parse_vertex_ids(text: str, target: Target) -> np.ndarray:
    """``"1,2,5"`` -> array([1, 2, 5]); ranges ``"1-9"`` too. Raises InputError naming what was wrong.

    Parameters
    ----------
    text : str
        Comma-separated vertex numbers (1-based) and inclusive ranges ``a-b``, as ``--vertex-ids`` takes them.
    target : Target
        The target whose vertex numbers they must be.

    Returns
    -------
    (K,) int array
        The vertex numbers, in the order given.

    Raises
    ------
    InputError
        A part that is not a number or range, a vertex out of ``1..V``, or a vertex named twice.
    """
    ids: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            if "-" in part.lstrip("-"):
                a, b = part.rsplit("-", 1)
                ids.extend(range(int(a), int(b) + 1))
            else:
                ids.append(int(part))
        except ValueError:
            raise InputError(f"--vertex-ids {text!r}: {part!r} is not a vertex number; expected a comma list like 1,2,5 or a range 1-9") from None
    return check_vertex_ids(np.array(ids, int), target, what=f"--vertex-ids {text!r}")


def check_touched_geometry(touched_base: np.ndarray, ids: np.ndarray, target: Target, *, what: str) -> float:
    """Refuse touched points that cannot be the named vertices: collinear, coplanar, or in the wrong unit.

    Parameters
    ----------
    touched_base : (N, 3) metres, robot base frame
    ids : (N,) the vertex numbers the user says they are (1-based)

    Returns the scale of the touched points' distances relative to the target's (1 for a good file).
    The check is on sorted pairwise distances, so it holds whatever the touch order.
    """
    p = np.asarray(touched_base, float)
    model = target.vertices_target[ids - 1]
    iu = np.triu_indices(len(p), 1)
    d_touch = np.sort(np.linalg.norm(p[:, None] - p[None], axis=2)[iu])
    d_model = np.sort(np.linalg.norm(model[:, None] - model[None], axis=2)[iu])
    scale = float(np.median(d_touch / np.maximum(d_model, 1e-9)))
    if abs(scale - 1.0) > SCALE_TOL:  # a unit mistake first: it also makes the points look collinear
        for factor, hint in _UNIT_FACTORS.items():
            if abs(scale / factor - 1.0) < 0.1:
                raise InputError(f"{what}: the touched points are {scale:.4g} times the target's size; {hint}")
    centred = p - p.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(p))
    if sv[1] < COPLANAR_RMS_M:
        raise DegenerateGeometryError(f"{what}: the touched points lie on one line (RMS off the line {sv[1] * 1e3:.3f} mm); the target's vertices span a volume")
    model_sv = np.linalg.svd(model - model.mean(axis=0), compute_uv=False) / np.sqrt(len(model))
    if sv[2] < COPLANAR_RMS_M and model_sv[2] > 3 * COPLANAR_RMS_M:
        raise DegenerateGeometryError(f"{what}: the touched points lie in one plane (RMS off the plane {sv[2] * 1e3:.3f} mm); vertices {', '.join(map(str, ids))} of the target do not")
    if abs(scale - 1.0) > SCALE_TOL:
        raise InputError(f"{what}: the touched points' distances are {scale:.3f} times the target's (expected 1 within {SCALE_TOL:.0%}): not the vertices of target {target.name!r}?")
    return scale


@dataclass(frozen=True)
class VertexAssignment:
    """Which target vertex each touched point is.

    Attributes
    ----------
    vertex_of_row : (N,) int array
        Vertex number (1-based) found for each touched row, 0 where none.
    declared : (N,) int array
        The vertex numbers the file (or --vertex-ids, or the touch order) gave.
    distance_m : (N,) float array, metres, robot ``base`` frame
        Distance from each touched point to its vertex under the fitted pose (inf if none).
    relabelled : tuple of (int, int, int)
        Rows whose found vertex differs from the declared one, as ``(row, declared, found)``, rows 1-based.
    unexplained : tuple of int
        Rows (1-based) that no vertex explains (bad touches).
    base_from_target : (4, 4) float array, metres
        The target's pose in the robot ``base`` frame (target frame -> ``base``) from the touched points alone.
    in_declared_order : bool (property)
        True when no row was relabelled.
    """

    vertex_of_row: np.ndarray
    declared: np.ndarray
    distance_m: np.ndarray
    relabelled: tuple[tuple[int, int, int], ...]
    unexplained: tuple[int, ...]
    base_from_target: np.ndarray

    @property
    def in_declared_order(self) -> bool:
        return not self.relabelled


def _row_triples(p: np.ndarray, limit: int) -> list[tuple[int, int, int]]:
    triples = list(itertools.combinations(range(len(p)), 3))
    area = np.array([np.linalg.norm(np.cross(p[j] - p[i], p[k] - p[i])) for i, j, k in triples])
    order = np.argsort(-area, kind="stable")
    # Spread the hypotheses over different rows, so that one bad touch cannot spoil all of them.
    chosen, uses = [], np.zeros(len(p), int)
    for idx in order:
        t = triples[idx]
        if uses[list(t)].max() < 3:
            chosen.append(t)
            uses[list(t)] += 1
        if len(chosen) >= limit:
            break
    return chosen


def _explain(p: np.ndarray, posed: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one nearest assignment of rows to posed vertices within ``tol``: (vertex index or -1, distance)."""
    d = np.linalg.norm(p[:, None] - posed[None], axis=2)
    vertex = np.full(len(p), -1)
    dist = np.full(len(p), np.inf)
    for flat in np.argsort(d, axis=None, kind="stable"):
        r, v = divmod(int(flat), posed.shape[0])
        if d[r, v] > tol:
            break
        if vertex[r] < 0 and v not in vertex:
            vertex[r], dist[r] = v, d[r, v]
    return vertex, dist


def assign_vertices(touched_base: np.ndarray, declared: np.ndarray, target: Target, *, tol_m: float = ASSIGN_TOL_M) -> VertexAssignment:
    """Find which target vertex each touched point is, from the points' geometry alone (see the module docstring).

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot base frame, N >= 4
    declared : (N,) int array
        The vertex numbers the user gave (1-based).
    target : Target
        The target's geometry (vertices in the target frame, metres).
    tol_m : float, metres
        A touched point is a posed vertex only within this distance (default ``ASSIGN_TOL_M``, 4 mm).

    Returns
    -------
    VertexAssignment
        The vertex of each row (0 for a bad touch), its distance (metres), the relabelled and unexplained
        rows, and ``base_from_target`` (4, 4), metres. The declared labels stand when they explain every touch.

    Raises
    ------
    InputError
        No rigid placement of the target explains more than three of the touched points (or all of them, when fewer than 4).
    """
    p = np.asarray(touched_base, float)
    v = target.vertices_target
    nv = len(v)
    declared = np.asarray(declared, int)
    # The declared labels first: if they explain every touch, they stand (a symmetric subset cannot mislead then).
    try:
        base_from_target = rigid_transform_kabsch(v[declared - 1], p)
        dist = np.linalg.norm(apply_transform(base_from_target, v[declared - 1]) - p, axis=1)
        if np.all(dist < tol_m):
            return VertexAssignment(declared.copy(), declared, dist, (), (), base_from_target)
    except DegenerateGeometryError:
        pass
    dv = np.linalg.norm(v[:, None] - v[None], axis=2)
    vt = np.array(list(itertools.permutations(range(nv), 3)))
    best = None
    for i, j, k in _row_triples(p, MAX_ROW_TRIPLES):
        dij, dik, djk = (np.linalg.norm(p[a] - p[b]) for a, b in ((i, j), (i, k), (j, k)))
        ok = (np.abs(dv[vt[:, 0], vt[:, 1]] - dij) < 2 * tol_m) & (np.abs(dv[vt[:, 0], vt[:, 2]] - dik) < 2 * tol_m) & (np.abs(dv[vt[:, 1], vt[:, 2]] - djk) < 2 * tol_m)
        for a, b, c in vt[ok]:
            try:
                base_from_target = rigid_transform_kabsch(v[[a, b, c]], p[[i, j, k]])
            except DegenerateGeometryError:
                continue
            vertex, dist = _explain(p, apply_transform(base_from_target, v), tol_m)
            n = int((vertex >= 0).sum())
            if n < 3:
                continue
            # Refine on every explained row and re-explain.
            sel = vertex >= 0
            base_from_target = rigid_transform_kabsch(v[vertex[sel]], p[sel])
            vertex, dist = _explain(p, apply_transform(base_from_target, v), tol_m)
            sel = vertex >= 0
            key = (int(sel.sum()), -float(np.sqrt(np.mean(dist[sel] ** 2))))
            if best is None or key > best[0]:
                best = (key, vertex, dist, base_from_target)
        if best is not None and best[0][0] == len(p):
            break
    if best is None or best[0][0] < min(len(p), 4):
        raise InputError("the touched points do not match the target's geometry: no rigid placement of the target explains more than three of them")
    _, vertex, dist, base_from_target = best
    found = np.where(vertex >= 0, vertex + 1, 0)
    relabelled = tuple((r + 1, int(declared[r]), int(found[r])) for r in range(len(p)) if found[r] and found[r] != declared[r])
    unexplained = tuple(r + 1 for r in range(len(p)) if not found[r])
    return VertexAssignment(found, declared, dist, relabelled, unexplained, base_from_target)
