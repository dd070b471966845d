"""A target design checked in the twin's cell: does the camera see it whole, does a capture measure its faces, can the tool touch it?

``calib.design_target`` generates designs and checks what needs no simulator (each vertex's conditioning, its approach
ray's clearance, its distance to the nearest vertex). What needs the cell is here, for one robot and camera:

- **the view**: the piece is placed for the robot's default view (as every ``--target`` is), and every corner of
  its mesh must lie inside the image and the camera's working range, with nothing of the arm in between
  (``target_visibility``);
- **the faces seen**: a noise-free capture from there, located by the calibrator as on a real cell
  (``calib.locate_vertices``): which faces it measures, and which vertices it determines (a hidden face may be
  derived from a measured parallel one);
- **the touches**: the scripted tool touches every vertex along its approach, without collision
  (``sim.cell.touch``; a collision or an unreachable vertex is a ``TouchError`` naming the vertex).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib import InputError

__all__ = ["CellCheck", "check_design_in_cell"]


@dataclass(frozen=True)
class CellCheck:
    """The cell checks of one design, robot and camera.

    Attributes
    ----------
    robot, camera : str
    in_view : bool
        Every mesh corner in the image and in range, not hidden by the arm, at the capture pose.
    view_problem : str or None
        Why not (an unreachable view, a corner outside the image or range, the arm in the way).
    faces_measured : tuple of str
        The faces a noise-free capture measures.
    vertices_located : int
        Of the design's vertices, those the capture determines.
    vertices_lost : tuple of int
        The ids of those it does not.
    touchable : bool
        Every vertex touched without collision.
    touch_problem : str or None
        The first vertex the tool cannot touch, and why.
    """

    robot: str
    camera: str
    in_view: bool
    view_problem: str | None
    faces_measured: tuple[str, ...] = ()
    vertices_located: int = 0
    vertices_lost: tuple[int, ...] = ()
    touchable: bool = False
    touch_problem: str | None = None
    vertices: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.in_view and self.touchable and not self.vertices_lost

    def as_dict(self) -> dict:
        return {"robot": self.robot, "camera": self.camera, "ok": self.ok, "in_view": self.in_view, "view_problem": self.view_problem,
                "faces_measured": list(self.faces_measured), "vertices": self.vertices, "vertices_located": self.vertices_located,
                "vertices_lost": list(self.vertices_lost), "touchable": self.touchable, "touch_problem": self.touch_problem}


def check_design_in_cell(target_path: str | Path, *, robot: str = "lrmate200id", camera: str = "zivid-one-plus-m") -> CellCheck:
    """Place the design for ``robot``'s default view and check the view, a noise-free capture's faces and the touches.

    Parameters
    ----------
    target_path : str or Path
        The design's JSON (``calib.load_target``'s schema).
    robot : str
        The arm (``cubecal robots``), at its default view.
    camera : str
        The camera profile.

    Returns
    -------
    CellCheck
        What held and what did not; a design the cell cannot use is a result, not an error.

    Raises
    ------
    calib.InputError
        A target file that does not load, or an unknown robot or camera.
    """
    import calib

    from ..cell.scene import Scene
    from ..cell.touch import TouchError
    from .run import TwinConfig, simulate_cell
    from .views import resolve_cell, target_visibility

    target = calib.load_target(target_path)
    config = TwinConfig(camera=camera, robot=robot, target_path=str(target_path), noise=False, unseen_poses=0)
    base = {"robot": robot, "camera": camera, "vertices": target.n_vertices}
    try:
        cell = resolve_cell(config)
    except InputError as exc:  # no joint angles hold the view for this piece, or they collide
        return CellCheck(**base, in_view=False, view_problem=str(exc).splitlines()[0])
    with Scene(cell.robot, cell.target, cell.placement) as scene:
        seen = target_visibility(scene, cell.capture_joints_rad, camera=camera)
    problems = [why for bad, why in ((not seen["in_image"], "part of the piece lies outside the image"),
                                     (not seen["in_range"], f"its depths {seen['depth_min_m']:.3f}-{seen['depth_max_m']:.3f} m leave the camera's range"),
                                     (seen["blocked_by_robot"] > 0, f"the arm hides {seen['blocked_by_robot']} of {seen['rays']} rays to it")) if bad]
    view = {"in_view": not problems, "view_problem": "; ".join(problems) or None}
    try:
        _, simulated = simulate_cell(config)
    except TouchError as exc:
        return CellCheck(**base, **view, touchable=False, touch_problem=str(exc).splitlines()[0])
    except InputError as exc:  # the capture pose outside the camera's range (``check_default_view``)
        return CellCheck(**base, in_view=False, view_problem=str(exc).splitlines()[0])
    try:
        located = calib.locate_vertices(simulated.capture.cloud_camera, target=target, rng=np.random.default_rng(0))
    except calib.CalibrationError as exc:  # the capture shows too little of the piece
        return CellCheck(**base, **view, touchable=True, vertices_lost=tuple(int(v) for v in target.vertex_ids), extra={"locate_error": str(exc).splitlines()[0]})
    measured = tuple(target.face_names[f] for f, face in enumerate(located.faces) if face is not None and not face.derived_from)
    lost = tuple(int(v) for v, p in zip(target.vertex_ids, located.vertices_camera) if not np.all(np.isfinite(p)))
    return CellCheck(**base, **view, faces_measured=measured, vertices_located=target.n_vertices - len(lost), vertices_lost=lost, touchable=True)
