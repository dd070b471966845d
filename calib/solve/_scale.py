"""The cloud's scale, checked against the target's known size.

A structured-light camera's scale drifts with temperature and age: a cloud scaled by ``1 + k`` about the camera's
origin moves every vertex by ``k p``, and Kabsch turns that into an error of the result of ``k`` times the target's
distance (0.2 % at 1 m is 2 mm), with no trace in the residuals. The target's size is known to micrometres, so the
located vertices show ``k``: a similarity fit ``x_i = s R m_i + t`` of the target's vertices ``m_i`` (target frame)
to the vertices found in the cloud ``x_i`` (camera optical frame) gives ``s = 1 + k``.

With the vertices centred (``X_i``, ``M_i``) and ``R`` from Kabsch, ``s = sum X_i . R M_i / sum |M_i|^2`` is a
linear least-squares coefficient, so ``var(s) = sigma^2 / sum |M_i|^2`` with ``sigma^2 = sum |e_i|^2 / (3n - 7)``
from the fit's residuals ``e_i`` (a vertex's error taken as isotropic and independent of the others'). The
vertices are the planes' intersections (with the model estimator too: its posed model is rigid by construction),
those on measured faces only (a hidden face derived from its parallel one is shifted by the known size).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..geometry import rigid_transform_kabsch
from ..target import Target
from ._locate import LocatedVertices

__all__ = ["ScaleCheck", "scale_from_target", "rescaled", "checked_scale", "SCALE_SIGNIFICANCE"]

#: A scale error counts as measured (it widens the bound, or is beyond a trueness) when it exceeds this many sigmas.
SCALE_SIGNIFICANCE = 2.0
#: A scale error below this (0.1 ppm, 0.1 um at 1 m) is not one, whatever its sigma: exact data give round-off (1e-16) for both.
SCALE_FLOOR = 1e-7
#: Fewest vertices of a scale estimate (3n - 7 >= 8 degrees of freedom).
MIN_SCALE_VERTICES = 5


@dataclass(frozen=True)
class ScaleCheck:
    """The cloud's scale error measured against the target, dimensionless (``cloud = (1 + scale_error) x true``).

    Attributes
    ----------
    scale_error : float
        ``k``, the cloud's relative scale error (1e-6 is 1 ppm).
    sigma : float
        Its standard error.
    vertices : int
        Vertices the fit used.
    trueness : float or None
        The camera's stated trueness (relative, the largest scale error its datasheet allows), None if it states none.
    corrected : bool
        The cloud was rescaled by ``1 / (1 + scale_error)`` before the calibration (``--fit-scale``).
    expected : float
        The apparent scale error the camera's prior explains (its scale sigma, which holds a depth offset's ``dz / z``:
        each point moves along its ray, a scale about the camera's origin); 0 until compared with a prior.
    """

    scale_error: float
    sigma: float
    vertices: int
    trueness: float | None = None
    corrected: bool = False
    expected: float = 0.0

    @property
    def significant(self) -> bool:
        """The scale error exceeds ``SCALE_SIGNIFICANCE`` times what the measurement's noise and the prior explain together."""
        return abs(self.scale_error) > max(SCALE_SIGNIFICANCE * float(np.hypot(self.sigma, self.expected)), SCALE_FLOOR)

    @property
    def outside_trueness(self) -> bool:
        """The scale error exceeds the stated trueness by more than ``SCALE_SIGNIFICANCE`` sigmas."""
        return self.trueness is not None and abs(self.scale_error) - SCALE_SIGNIFICANCE * self.sigma > self.trueness

    def reason(self, camera: str) -> str:
        """One line for a verdict: the scale, in ppm, against the trueness, and the likely cause."""
        text = f"the cloud's scale is {self.scale_error * 1e6:+.0f} ppm (+-{self.sigma * 1e6:.0f}) against the target's known size"
        if self.outside_trueness:
            text += (f", beyond {camera}'s stated trueness of +-{self.trueness * 1e6:.0f} ppm: the camera's scale has drifted (temperature, age) "
                     "or its factory calibration is off; let it warm up, recalibrate it, or correct the scale with --fit-scale")
        return text

    def as_dict(self) -> dict:
        """JSON-ready: ppm."""
        return {"scale_error_ppm": self.scale_error * 1e6, "sigma_ppm": self.sigma * 1e6, "vertices": self.vertices,
                "stated_trueness_ppm": None if self.trueness is None else self.trueness * 1e6, "significant": self.significant,
                "expected_ppm": self.expected * 1e6, "outside_trueness": self.outside_trueness, "corrected": self.corrected}


def scale_from_target(located: LocatedVertices, target: Target, *, trueness: float | None = None) -> ScaleCheck | None:
    """The cloud's scale error from the vertices found in it (module docstring); None with fewer than 5 vertices.

    Parameters
    ----------
    located : LocatedVertices
        One capture's vertices (camera optical frame, metres; rows in ``target.vertex_ids`` order).
    target : Target
        The target, whose ``vertices_target`` (metres) are the known shape.
    trueness : float, optional
        The camera's stated trueness (relative), for :attr:`ScaleCheck.outside_trueness`.

    Returns
    -------
    ScaleCheck or None
    """
    found = located.vertices_camera_intersected if located.vertices_camera_intersected is not None else located.vertices_camera
    # A vertex on a hidden face derived from its parallel one (shifted by the target's known size) carries the known size, not the cloud's.
    ok = np.all(np.isfinite(found), axis=1) & np.array([not d for d in located.derived], bool)
    n = int(ok.sum())
    if n < MIN_SCALE_VERTICES:
        return None
    x, m = found[ok], target.vertices_target[ok]
    xc, mc = x - x.mean(axis=0), m - m.mean(axis=0)
    rot = rigid_transform_kabsch(mc, xc)[:3, :3]
    rm = mc @ rot.T
    spread = float(np.sum(rm * rm))
    s = float(np.sum(xc * rm)) / spread
    e = xc - s * rm
    sigma2 = float(np.sum(e * e)) / (3 * n - 7)
    return ScaleCheck(scale_error=s - 1.0, sigma=float(np.sqrt(sigma2 / spread)), vertices=n, trueness=trueness)


def rescaled(located: LocatedVertices, factor: float) -> LocatedVertices:
    """``located`` with the cloud scaled by ``factor`` about the camera's origin: vertices, face points, planes and the model's pose
    (whose vertices keep the target's known size: only its translation scales)."""
    def scale(a):
        return None if a is None else np.asarray(a) * factor

    faces = tuple(None if f is None else replace(f, offset_m=f.offset_m * factor) for f in located.faces)
    pose, vertices = None, scale(located.vertices_camera)
    if located.camera_from_target is not None:
        # The model estimator's vertices are the target's true-size model posed in the cloud: only the pose's translation scales.
        pose = np.array(located.camera_from_target, float)
        vertices = located.vertices_camera + pose[:3, 3] * (factor - 1.0)
        pose[:3, 3] *= factor
    return replace(located, vertices_camera=vertices, vertices_camera_intersected=scale(located.vertices_camera_intersected),
                   faces=faces, face_points={k: v * factor for k, v in located.face_points.items()}, camera_from_target=pose)


def checked_scale(located: LocatedVertices, target: Target, *, trueness: float | None = None, fit_scale: bool = False) -> LocatedVertices:
    """``located`` with its :attr:`~calib.LocatedVertices.scale_check` set; with ``fit_scale``, rescaled by ``1 / (1 + k)`` first.

    A capture already checked is returned as it is (so that a capture's scale is corrected once).

    Parameters
    ----------
    located : LocatedVertices
        One capture's vertices.
    target : Target
        The target, whose known size is the yardstick.
    trueness : float, optional
        The camera's stated trueness (relative).
    fit_scale : bool
        Correct the cloud's scale (``--fit-scale``).

    Returns
    -------
    LocatedVertices
        ``located`` with ``scale_check`` set (unchanged when fewer than 5 vertices lie on measured faces).
    """
    if located.scale_check is not None:
        return located
    check = scale_from_target(located, target, trueness=trueness)
    if check is None:
        return located
    if fit_scale:
        return replace(rescaled(located, 1.0 / (1.0 + check.scale_error)), scale_check=replace(check, corrected=True))
    return replace(located, scale_check=check)
