"""A camera's per-capture errors, which a calibration's residuals cannot show (:class:`CapturePrior`).

An error common to every vertex of one capture, such as a rigid error of the camera's own frame (its internal
extrinsics drifting with temperature) or of its scale, is absorbed by Kabsch without a trace in the residuals. A
camera's datasheet states it (trueness, repeatability); :mod:`calib.solve` adds its covariance to the residuals' one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..geometry import skew

__all__ = ["CapturePrior"]

#: The prior's fields, every one a sigma (``scaled`` multiplies them all, ``__post_init__`` checks them all).
_SIGMAS = ("rotation_sigma_rad", "translation_sigma_m", "scale_sigma", "local_rotation_sigma_rad")



@dataclass(frozen=True)
class CapturePrior:
    """The camera's per-capture errors that residuals cannot show (per-axis sigmas; SI units).

    Attributes
    ----------
    rotation_sigma_rad : float, radians
        Rotation of the camera frame, per axis (camera optical frame: x right, y down, z forward).
    translation_sigma_m : float, metres
        Shift of the camera frame, per axis.
    scale_sigma : float, dimensionless
        Relative scale error of the capture.
    local_rotation_sigma_rad : float, radians
        Rotation of the captured scene about its own centroid, per axis: a fused cloud's model bent by the
        fusion's tracking drift turns the target in it without moving its centre as a turn of the camera would.
    is_zero : bool (property)
        True when all four sigmas are 0.

    Raises
    ------
    ValueError
        A sigma that is negative, NaN or infinite.
    """

    rotation_sigma_rad: float = 0.0
    translation_sigma_m: float = 0.0
    scale_sigma: float = 0.0
    local_rotation_sigma_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in _SIGMAS:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"CapturePrior.{name} must be a finite number >= 0, got {v}")

    @property
    def is_zero(self) -> bool:
        return all(getattr(self, name) == 0 for name in _SIGMAS)

    @property
    def total_rotation_sigma_rad(self) -> float:
        """The capture's rotation, per axis, about any point: the camera frame's and the scene's own (radians)."""
        return float(np.hypot(self.rotation_sigma_rad, self.local_rotation_sigma_rad))

    def with_scale_floor(self, scale_sigma: float) -> "CapturePrior":
        """This prior with its scale sigma at least ``scale_sigma`` (dimensionless); itself when already so."""
        return self if scale_sigma <= self.scale_sigma else replace(self, scale_sigma=float(scale_sigma))

    def scaled(self, factor: float) -> "CapturePrior":
        """Every sigma times ``factor`` (>= 0)."""
        return replace(self, **{name: getattr(self, name) * factor for name in _SIGMAS})

    def as_dict(self) -> dict:
        """JSON-ready: degrees, mm and ppm."""
        return {"rotation_sigma_deg": float(np.degrees(self.rotation_sigma_rad)), "translation_sigma_mm": self.translation_sigma_m * 1e3,
                "scale_sigma_ppm": self.scale_sigma * 1e6, "local_rotation_sigma_deg": float(np.degrees(self.local_rotation_sigma_rad))}

    def covariance_camera_m2(self, point_camera: np.ndarray, centroid_camera: np.ndarray) -> np.ndarray:
        """(3,3) covariance, camera frame, of the error this prior puts on a camera point: the camera frame's turn about its
        origin, its shift, the scale about the origin (at the centroid) and the scene's own turn about the centroid."""
        p = np.asarray(point_camera, float)
        s = skew(p)
        c = np.asarray(centroid_camera, float)
        cov = self.rotation_sigma_rad**2 * s @ s.T + self.translation_sigma_m**2 * np.eye(3) + self.scale_sigma**2 * np.outer(c, c)
        if self.local_rotation_sigma_rad > 0:
            lever = skew(p - c)
            cov = cov + self.local_rotation_sigma_rad**2 * lever @ lever.T
        return cov
