"""The calibration target as data: cubes, planar faces and numbered vertices.

The target frame is the piece's own frame (for the default three-cube target:
origin at the back-bottom corner, x and y along the back edges, z up). Inside
the code everything is in metres; the JSON file states its unit (``"units"``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["Cube", "Target", "load_target", "default_target_path", "check_vertex_ids"]

_UNIT_TO_M = {"mm": 1e-3, "m": 1.0}
#: Faces closer than this to parallel count as parallel (cosine).
_PARALLEL_COS = np.cos(np.radians(1.0))


def default_target_path() -> Path:
    """Path of the default three-cube target description, ``calib/targets/three_cubes.json`` (package data: a wheel carries it).

    Returns
    -------
    Path
        Absolute path of the JSON file (lengths in mm, as its ``"units"`` says).
    """
    return Path(__file__).resolve().parents[1] / "targets" / "three_cubes.json"


@dataclass(frozen=True)
class Cube:
    """One axis-aligned cube of the piece, in the target frame (metres).

    Attributes
    ----------
    name : str
        The cube's name in the target description.
    edge_m : float, metres
        Edge length.
    min_corner_m : (float, float, float), metres, target frame
        The corner with the smallest x, y and z; the cube spans ``min_corner_m + [0, edge_m]`` on each axis.
    """

    name: str
    edge_m: float
    min_corner_m: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class Target:
    """A polyhedral calibration target.

    Attributes
    ----------
    face_names : tuple of str, length F
    face_normals : (F, 3) float array, unit outward normals, target frame
    face_offsets_m : (F,) float array, metres; a face is ``{x : n . x = offset}``
    vertex_ids : (V,) int array, the vertex numbers in touch order (1-based)
    vertex_faces : (V, 3) int array, indices into the faces of each vertex's three planes
    vertices_target : (V, 3) float array, metres, target frame
    approach_target : (V, 3) float array, unit vectors, target frame; the
        direction from a vertex along which a touching tool stands clear
    cubes : tuple of Cube
    """

    name: str
    face_names: tuple[str, ...]
    face_normals: np.ndarray
    face_offsets_m: np.ndarray
    vertex_ids: np.ndarray
    vertex_faces: np.ndarray
    vertices_target: np.ndarray
    approach_target: np.ndarray
    cubes: tuple[Cube, ...]
    source: str = ""

    @property
    def n_vertices(self) -> int:
        return len(self.vertex_ids)

    @property
    def n_faces(self) -> int:
        return len(self.face_names)

    def face_index(self, name: str) -> int:
        try:
            return self.face_names.index(name)
        except ValueError:
            raise KeyError(f"target {self.name!r} has no face {name!r}; faces: {', '.join(self.face_names)}") from None

    def parallel_faces(self, face: int) -> list[tuple[int, float]]:
        """Faces parallel to ``face``, with the sign (+1 same normal, -1 opposite)."""
        cos = self.face_normals @ self.face_normals[face]
        return [(int(g), float(np.sign(cos[g]))) for g in np.nonzero(np.abs(cos) > _PARALLEL_COS)[0] if g != face]

    def size_m(self) -> float:
        """Diagonal of the piece's bounding box, metres."""
        lo = np.min([np.asarray(c.min_corner_m) for c in self.cubes], axis=0)
        hi = np.max([np.asarray(c.min_corner_m) + c.edge_m for c in self.cubes], axis=0)
        return float(np.linalg.norm(hi - lo))

    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.min([np.asarray(c.min_corner_m) for c in self.cubes], axis=0)
        hi = np.max([np.asarray(c.min_corner_m) + c.edge_m for c in self.cubes], axis=0)
        return lo, hi

    def contains(self, points_target: np.ndarray, *, tol_m: float = 1e-9) -> np.ndarray:
        """Whether points lie in the closed solid (union of cubes). (N,3) -> (N,) bool."""
        p = np.atleast_2d(points_target)
        inside = np.zeros(len(p), bool)
        for c in self.cubes:
            lo = np.asarray(c.min_corner_m) - tol_m
            hi = np.asarray(c.min_corner_m) + c.edge_m + tol_m
            inside |= np.all((p >= lo) & (p <= hi), axis=1)
        return inside


def load_target(path: str | Path | None = None) -> Target:
    """Read a target description (JSON) and check that it is consistent.

    Every vertex must be the intersection of its three faces, lie on the
    piece's surface, and the faces must meet at well-separated angles.

    Parameters
    ----------
    path : str or Path, optional
        The target JSON (cubes, faces, vertices; lengths in its ``"units"``, ``"mm"`` by default, or ``"m"``).
        Default: :func:`default_target_path`, the three-cube target.

    Returns
    -------
    Target
        Lengths in metres, target frame; unit face normals; each vertex computed as its three faces' intersection.

    Raises
    ------
    InputError
        A missing, unreadable or malformed file, duplicate face names, vertex ids not ``1..V``, faces that meet at
        too small angles, or vertices off the piece's surface (or approach directions into it).
    """
    path = Path(path) if path is not None else default_target_path()
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"target file {path}: not found") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"target file {path}: cannot be read as JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"target file {path}: expected a JSON object with cubes, faces and vertices, got a {type(doc).__name__}")
    try:
        scale = _UNIT_TO_M[doc.get("units", "mm")]
        cubes = tuple(
            Cube(str(c["name"]), float(c["edge"]) * scale, tuple(float(v) * scale for v in c["min_corner"]))
            for c in doc["cubes"]
        )
        names = tuple(str(f["name"]) for f in doc["faces"])
        normals = np.array([f["normal"] for f in doc["faces"]], float)
        offsets = np.array([f["offset"] for f in doc["faces"]], float) * scale
        lengths = np.linalg.norm(normals, axis=1)
        if normals.shape[1:] != (3,) or np.any(lengths == 0):
            raise ValueError("every face needs a non-zero 3-vector normal")
        normals /= lengths[:, None]
        offsets /= lengths  # n . x = d is the same plane as (n/|n|) . x = d/|n|
        ids = np.array([int(v["id"]) for v in doc["vertices"]])
        vfaces = np.array([[names.index(n) for n in v["faces"]] for v in doc["vertices"]], int)
        approach = np.array([v["approach"] for v in doc["vertices"]], float)
        approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise InputError(f"target file {path}: malformed ({exc!r}); expected cubes, faces and vertices as in calib/targets/three_cubes.json") from None
    if len(set(names)) != len(names):
        raise InputError(f"target file {path}: duplicate face names")
    if sorted(ids.tolist()) != list(range(1, len(ids) + 1)):
        raise InputError(f"target file {path}: vertex ids must be 1..{len(ids)}, got {ids.tolist()}")
    vertices = np.empty((len(ids), 3))
    for k, fidx in enumerate(vfaces):
        n = normals[fidx]
        sv = np.linalg.svd(n, compute_uv=False)
        if sv[-1] / sv[0] < 0.3:
            raise InputError(f"target file {path}: the faces of vertex {ids[k]} meet at too small angles (singular values {sv.round(3)})")
        vertices[k] = np.linalg.solve(n, offsets[fidx])
    target = Target(
        name=str(doc.get("name", path.stem)), face_names=names, face_normals=normals, face_offsets_m=offsets,
        vertex_ids=ids, vertex_faces=vfaces, vertices_target=vertices, approach_target=approach, cubes=cubes,
        source=str(path),
    )
    on_surface = target.contains(vertices, tol_m=1e-9) & ~target.contains(vertices + 1e-6 * approach, tol_m=0.0)
    if not np.all(on_surface):
        bad = ids[~on_surface].tolist()
        raise InputError(f"target file {path}: vertices {bad} are not on the piece's surface, or their approach direction points into it")
    return target


def check_vertex_ids(ids: np.ndarray, target: Target, *, what: str) -> np.ndarray:
    ids = np.asarray(ids, int)
    bad = [int(i) for i in ids if i < 1 or i > target.n_vertices]
    if bad:
        raise InputError(f"{what}: vertex {bad[0]} is out of range; the target {target.name!r} has vertices 1 to {target.n_vertices}")
    seen, dup = set(), None
    for i in ids.tolist():
        if i in seen:
            dup = i
            break
        seen.add(i)
    if dup is not None:
        raise InputError(f"{what}: vertex {dup} is named twice; each vertex is touched once")
    return ids
