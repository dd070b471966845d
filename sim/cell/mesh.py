"""Triangle mesh of the target, generated from its data (union of axis-aligned cubes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import Target

__all__ = ["target_mesh", "write_obj"]


def target_mesh(target: Target) -> tuple[np.ndarray, np.ndarray]:
    """Boundary of the union of the target's cubes, as a watertight triangle mesh.

    The cubes are axis-aligned in the target frame, so their union is exactly
    a set of grid cells on the cubes' distinct coordinates; the boundary is
    every cell face between an occupied and an empty cell.

    Returns
    -------
    vertices : (M, 3) float array, metres, target frame
    triangles : (K, 3) int array, counter-clockwise seen from outside
    """
    coords = []
    for axis in range(3):
        c = sorted({cu.min_corner_m[axis] for cu in target.cubes} | {cu.min_corner_m[axis] + cu.edge_m for cu in target.cubes})
        coords.append(np.array(c))
    shape = tuple(len(c) - 1 for c in coords)
    occ = np.zeros(shape, bool)
    centres = np.stack(np.meshgrid(*[(c[:-1] + c[1:]) / 2 for c in coords], indexing="ij"), axis=-1)
    occ[...] = target.contains(centres.reshape(-1, 3), tol_m=0.0).reshape(shape)
    padded = np.pad(occ, 1)
    verts: list[np.ndarray] = []
    tris: list[list[int]] = []
    for axis in range(3):
        a1, a2 = (axis + 1) % 3, (axis + 2) % 3
        for sign in (+1, -1):
            # A face on the +axis (or -axis) side of an occupied cell whose neighbour is empty.
            nb = np.roll(padded, -sign, axis=axis)[1:-1, 1:-1, 1:-1]
            for idx in np.argwhere(occ & ~nb):
                i = list(idx)
                plane = coords[axis][i[axis] + (1 if sign > 0 else 0)]
                lo1, hi1 = coords[a1][i[a1]], coords[a1][i[a1] + 1]
                lo2, hi2 = coords[a2][i[a2]], coords[a2][i[a2] + 1]
                quad = []
                for u, v in ((lo1, lo2), (hi1, lo2), (hi1, hi2), (lo1, hi2)):
                    p = np.zeros(3)
                    p[axis], p[a1], p[a2] = plane, u, v
                    quad.append(p)
                base = len(verts)
                verts.extend(quad)
                # (a1, a2) x-product is +axis; reverse the winding for -axis faces.
                tris.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]] if sign > 0 else [[base, base + 2, base + 1], [base, base + 3, base + 2]])
    return np.array(verts), np.array(tris, int)


def write_obj(path: str | Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """Write a Wavefront OBJ (metres)."""
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    Path(path).write_text("\n".join(lines) + "\n")
