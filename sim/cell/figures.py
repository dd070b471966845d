"""Figures that people would rather see than read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import Target

from .mesh import target_mesh

__all__ = ["plot_target"]


def plot_target(target: Target, path: str | Path, *, view_azim_deg: float = 27.0, view_elev_deg: float = 24.0) -> None:
    """The target with its numbered vertices (the paper's figure 2), as a PNG.

    Vertices whose three faces the default capture sees are drawn filled; the
    others, which need a face derived from a parallel one, are drawn hollow.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v, t = target_mesh(target)
    mm = 1e3
    fig = plt.figure(figsize=(7.5, 7.0), dpi=130)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    tris = v[t] * mm
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    light = np.array([0.4, 0.6, 0.8]) / np.linalg.norm([0.4, 0.6, 0.8])
    shade = 0.45 + 0.5 * np.clip(normals @ light, 0, 1)
    colors = np.column_stack([shade * 0.80, shade * 0.84, shade * 0.95, np.full(len(shade), 0.92)])
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colors, edgecolors="none", zorder=1))
    # The piece's edges: mesh edges between triangles that are not coplanar.
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    edge_normals: dict[tuple, list] = {}
    for tri, n in zip(tris, normals):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = tuple(sorted((tuple(np.round(tri[a], 6)), tuple(np.round(tri[b], 6)))))
            edge_normals.setdefault(key, []).append(n)
    creases = [k for k, ns in edge_normals.items() if len(ns) != 2 or abs(ns[0] @ ns[1]) < 0.99]
    ax.add_collection3d(Line3DCollection([list(k) for k in creases], colors=(0.15, 0.15, 0.2, 1), linewidths=1.0, zorder=2))
    hidden = {i for i, n in enumerate(target.face_names) if n.startswith("back") or n == "bottom"}
    for k, (p, faces) in enumerate(zip(target.vertices_target * mm, target.vertex_faces)):
        derived = any(f in hidden for f in faces)
        ax.scatter(*p, s=46, c="white" if derived else "crimson", edgecolors="crimson", linewidths=1.5, depthshade=False, zorder=5)
        offset = target.approach_target[k] * 7.0
        ax.text(*(p + offset), str(target.vertex_ids[k]), fontsize=12, fontweight="bold", color="black", zorder=6)
    lo, hi = target.bounds_m()
    span = (hi - lo).max() * mm
    c = (lo + hi) / 2 * mm
    for setter, i in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setter(c[i] - span / 2, c[i] + span / 2)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=view_elev_deg, azim=view_azim_deg)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    edges = ", ".join(f"{cu.edge_m * mm:.0f}" for cu in target.cubes)
    ax.set_title(f"{target.name}: vertices in touch order\nfilled: three faces seen by the camera; hollow: one face derived from a parallel face\ncube edges {edges} mm; target frame at the back-bottom corner", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
