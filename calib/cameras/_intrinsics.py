"""Pinhole intrinsics of a camera, as its datasheet states them (:class:`CameraIntrinsics`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CameraIntrinsics"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics (pixels).

    Pixel (u, v) has its centre at integer coordinates (OpenCV convention); the ray through it is
    ``((u - cx_px)/fx_px, (v - cy_px)/fy_px, 1)`` in the camera optical frame (x right, y down, z forward).

    Attributes
    ----------
    width_px, height_px : int, pixels
        Image size.
    fx_px, fy_px : float, pixels
        Focal lengths along x (right) and y (down).
    cx_px, cy_px : float, pixels
        Principal point.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    def as_dict(self) -> dict:
        return {"width_px": self.width_px, "height_px": self.height_px, "fx_px": self.fx_px, "fy_px": self.fy_px, "cx_px": self.cx_px, "cy_px": self.cy_px}

    def fov_deg(self) -> tuple[float, float]:
        return (float(np.degrees(2 * np.arctan(self.width_px / 2 / self.fx_px))), float(np.degrees(2 * np.arctan(self.height_px / 2 / self.fy_px))))
