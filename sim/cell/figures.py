"""Figures that people would rather see than read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import Target, atomic_write

from .mesh import target_mesh

__all__ = ["plot_target", "draw_target"]


def plot_target(target: Target, path: str | Path, *, view_azim_deg: float = 27.0, view_elev_deg: float = 24.0) -> None:
    """The target with its numbered vertices (the paper's figure 2), as a PNG.

    Vertices whose three faces the default capture sees are drawn filled; the
    others, which need a face derived from a parallel one, are drawn hollow.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7.5, 7.0), dpi=130)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    edges = ", ".join(f"{cu.edge_m * 1e3:.0f}" for cu in target.cubes)
    draw_target(fig, ax, target, view_azim_deg=view_azim_deg, view_elev_deg=view_elev_deg,
                title=f"{target.name}: vertices in touch order\nfilled: three faces seen by the camera; hollow: one face derived from a parallel face\n"
                      f"cube edges {edges} mm; target frame at the back-bottom corner")
    atomic_write(Path(path), fig.savefig)
    plt.close(fig)


def draw_target(fig, ax, target: Target, *, title: str, view_azim_deg: float = 27.0, view_elev_deg: float = 24.0, fontsize: float = 12.0) -> None:
    """Draw the target, shaded, with its numbered vertices, into the 3-D axes ``ax`` of ``fig`` (target frame, mm).

    The figure's layout is fixed here (``tight_layout``) before the labels are placed, so add every axes first.
    """
    import matplotlib.pyplot as plt  # noqa: F401  (the caller chose the backend)
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    v, t = target_mesh(target)
    mm = 1e3
    tris = v[t] * mm
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    light = np.array([0.4, 0.6, 0.8]) / np.linalg.norm([0.4, 0.6, 0.8])
    shade = 0.45 + 0.5 * np.clip(normals @ light, 0, 1)
    colors = np.column_stack([shade * 0.80, shade * 0.84, shade * 0.95, np.full(len(shade), 0.92)])
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colors, edgecolors="none", zorder=1))
    # The piece's edges: mesh edges between triangles that are not coplanar.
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
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _place_vertex_labels(fig, ax, target, fontsize=fontsize)


#: Label placement, in points: the first distance from the vertex tried, the step outward, the gap kept
#: between a label and any other label or vertex marker.
_LABEL_OFFSET_PT, _LABEL_STEP_PT, _LABEL_GAP_PT, _MARKER_RADIUS_PT = 9.0, 3.0, 1.0, 4.5


def _place_vertex_labels(fig, ax, target: Target, *, fontsize: float = 12.0) -> None:
    """Number the vertices so that no two labels overlap and each label sits nearest its own vertex.

    Each label starts on its vertex's outward approach direction as seen on screen; if it would overlap a label
    already placed or another vertex's marker, or lie nearer another vertex than its own, directions turned
    away from the approach (by up to 180 degrees) and greater distances are tried in turn.
    """
    from mpl_toolkits.mplot3d import proj3d

    fig.canvas.draw()  # fixes the projection (after tight_layout)
    renderer = fig.canvas.get_renderer()
    pt = fig.dpi / 72.0  # display pixels per point
    mm = 1e3
    proj = ax.get_proj()

    def screen(points_mm: np.ndarray) -> np.ndarray:
        x, y, _ = proj3d.proj_transform(points_mm[:, 0], points_mm[:, 1], points_mm[:, 2], proj)
        return ax.transData.transform(np.column_stack([x, y]))

    vertices = target.vertices_target * mm
    at = screen(vertices)
    ahead = screen(vertices + target.approach_target * 10.0) - at
    placed: list = []  # Bbox of the labels placed so far, display pixels
    for k in range(len(vertices)):
        d = ahead[k] / (np.linalg.norm(ahead[k]) or 1.0)
        ann = ax.annotate(str(target.vertex_ids[k]), xy=tuple(ax.transData.inverted().transform(at[k])), xycoords="data", xytext=(0, 0),
                          textcoords="offset points", ha="center", va="center", fontsize=fontsize, fontweight="bold", color="black", zorder=6)
        choice = None
        for radius in _LABEL_OFFSET_PT + _LABEL_STEP_PT * np.arange(8):
            for turn in (0, 25, -25, 50, -50, 75, -75, 100, -100, 130, -130, 160, -160, 180):
                c, s = np.cos(np.radians(turn)), np.sin(np.radians(turn))
                direction = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
                ann.xyann = tuple(direction * radius)
                box = ann.get_window_extent(renderer)
                centre = np.array([(box.x0 + box.x1) / 2, (box.y0 + box.y1) / 2])
                half = np.array([box.width, box.height]) / 2 + _LABEL_GAP_PT * pt
                near = np.abs(at - centre) <= half + _MARKER_RADIUS_PT * pt
                if near.all(axis=1).any():  # covers a vertex marker, its own or another's
                    continue
                if np.argmin(np.linalg.norm(at - centre, axis=1)) != k:
                    continue
                if any(box.padded(_LABEL_GAP_PT * pt).overlaps(other) for other in placed):
                    continue
                choice = box
                break
            if choice is not None:
                break
        if choice is None:  # nothing free nearby: keep the first try, on the approach direction
            ann.xyann = tuple(d * _LABEL_OFFSET_PT)
            choice = ann.get_window_extent(renderer)
        placed.append(choice)
