"""A bumped camera: after the calibration, the camera moves on its mount (a bracket knocked, a screw loosened).

The bump is a rigid move of the camera relative to its mount link, given in the mount link's frame: the camera's true
``mount_from_camera`` becomes ``bump @ mount_from_camera``, where ``bump`` turns by ``rotation_deg`` (a rotation vector,
degrees) about the camera's optical centre and shifts it by ``translation_mm``. The twin then takes one more capture
(the check capture, :func:`sim.twin.run.run_twin`) with the bumped camera, which ``calib.check_drift`` and
``cubecal check`` judge; the twin keeps the true move to compare with what the check reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import calib
from calib import InputError

__all__ = ["Bump"]


@dataclass(frozen=True)
class Bump:
    """A move of the camera on its mount, in the mount link's frame (module docstring).

    Attributes
    ----------
    translation_mm : (3,) tuple of float, millimetres, mount link frame
        The camera's optical centre's shift.
    rotation_deg : (3,) tuple of float, degrees, mount link frame
        A rotation vector: the camera turns by its length about its direction, about the optical centre.
    """

    translation_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("translation_mm", "rotation_deg"):
            value = np.asarray(getattr(self, name), float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise InputError(f"bump {name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))

    @classmethod
    def drawn(cls, size_mm: float, size_deg: float, rng: np.random.Generator) -> "Bump":
        """A bump of ``size_mm`` and ``size_deg`` in directions drawn uniformly on the sphere from ``rng``."""
        if not (np.isfinite(size_mm) and size_mm >= 0 and np.isfinite(size_deg) and size_deg >= 0):
            raise InputError(f"a bump's sizes must be numbers >= 0, got {size_mm!r} mm and {size_deg!r} deg")
        directions = rng.standard_normal((2, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return cls(tuple(size_mm * directions[0]), tuple(size_deg * directions[1]))

    @property
    def size_mm(self) -> float:
        return float(np.linalg.norm(self.translation_mm))

    @property
    def size_deg(self) -> float:
        return float(np.linalg.norm(self.rotation_deg))

    def mount_from_bumped_mount(self, mount_from_camera: np.ndarray) -> np.ndarray:
        """(4, 4), metres: the move that takes ``mount_from_camera`` to the bumped one (``result @ mount_from_camera``),
        turning about the camera's optical centre (``mount_from_camera``'s origin) and shifting by ``translation_mm``."""
        rotation = calib.matrix_from_rotvec(np.radians(np.asarray(self.rotation_deg, float)))
        centre = np.asarray(mount_from_camera, float)[:3, 3]
        move = np.eye(4)
        move[:3, :3] = rotation
        move[:3, 3] = centre - rotation @ centre + np.asarray(self.translation_mm, float) * 1e-3
        return move

    def camera_move(self, mount_from_camera: np.ndarray) -> np.ndarray:
        """(4, 4), metres: the bump as ``cubecal check`` reports a move, in the calibration-time camera frame
        (``bumped mount_from_camera = mount_from_camera @ result``)."""
        m = np.asarray(mount_from_camera, float)
        return calib.invert_transform(m) @ self.mount_from_bumped_mount(m) @ m

    def as_dict(self) -> dict:
        return {"translation_mm": list(self.translation_mm), "rotation_deg": list(self.rotation_deg), "size_mm": self.size_mm, "size_deg": self.size_deg}
