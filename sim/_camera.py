"""Camera profiles, depth rendering by ray casting through pybullet, and the sensor-model seam.

Camera optical frame: x right, y down, z forward (OpenCV/ROS "RDF"). Pixel
(u, v) has its centre at integer coordinates (OpenCV convention); the ray
through it is ((u - cx)/fx, (v - cy)/fy, 1) in the optical frame.

Depth is rendered by casting one ray per pixel with ``pybullet.rayTestBatch``
against the world's collision shapes (double precision, exact for boxes and
cylinders); pybullet's rasteriser quantises depth at the 0.1 mm level, which
would hide the calibrator's micrometre behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = [
    "CameraIntrinsics",
    "CameraProfile",
    "PROFILES",
    "get_profile",
    "SensorModel",
    "GaussianDepthNoise",
    "NoNoise",
    "pixel_rays",
    "render_depth",
    "cloud_from_depth",
]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics (pixels)."""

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


class SensorModel(Protocol):
    """Turns a perfect depth image into a measured one (metres, 0 = no data)."""

    def apply(self, depth_m: np.ndarray, *, rng: np.random.Generator) -> np.ndarray: ...

    def describe(self) -> dict: ...


@dataclass(frozen=True)
class NoNoise:
    """A perfect sensor."""

    def apply(self, depth_m: np.ndarray, *, rng: np.random.Generator) -> np.ndarray:
        return depth_m.copy()

    def describe(self) -> dict:
        return {"model": "none"}


@dataclass(frozen=True)
class GaussianDepthNoise:
    """Independent Gaussian axial noise, sigma_z(z) = a + b (z - z0)^2 (metres).

    The realistic structured-light models (shadows, quantisation, correlated
    errors) replace this stage; see the sensor-model seam in ``SensorModel``.
    """

    sigma_a_m: float
    sigma_b_per_m: float = 0.0
    z0_m: float = 0.0

    def sigma_m(self, z_m: np.ndarray) -> np.ndarray:
        return self.sigma_a_m + self.sigma_b_per_m * (np.asarray(z_m) - self.z0_m) ** 2

    def apply(self, depth_m: np.ndarray, *, rng: np.random.Generator) -> np.ndarray:
        valid = depth_m > 0
        out = depth_m.copy()
        z = depth_m[valid]
        out[valid] = z + rng.standard_normal(z.shape) * self.sigma_m(z)
        return out

    def describe(self) -> dict:
        return {"model": "gaussian", "sigma_a_mm": self.sigma_a_m * 1e3, "sigma_b_mm_per_m2": self.sigma_b_per_m * 1e3, "z0_m": self.z0_m}


@dataclass(frozen=True)
class CameraProfile:
    """A named camera: intrinsics, working range and its default sensor model."""

    name: str
    intrinsics: CameraIntrinsics
    min_range_m: float
    max_range_m: float
    baseline_m: float
    noise: SensorModel = field(default_factory=NoNoise)
    description: str = ""


PROFILES: dict[str, CameraProfile] = {
    "zivid-one-plus-m": CameraProfile(
        name="zivid-one-plus-m",
        intrinsics=CameraIntrinsics(1920, 1200, 2760.0, 2760.0, 959.5, 599.5),
        min_range_m=0.6,
        max_range_m=1.6,
        baseline_m=0.135,
        # Point precision in the 0.1 mm class near 1 m, growing with distance.
        noise=GaussianDepthNoise(sigma_a_m=0.08e-3, sigma_b_per_m=0.12e-3, z0_m=0.6),
        description="Zivid ONE+ M industrial structured-light camera, single shot, 1920x1200",
    ),
    "kinect360": CameraProfile(
        name="kinect360",
        intrinsics=CameraIntrinsics(640, 480, 575.8, 575.8, 314.5, 235.5),
        min_range_m=0.8,
        max_range_m=4.0,
        baseline_m=0.075,
        # Nguyen, Izadi & Lovell 2012: sigma_z = 1.2 mm + 1.9 mm (z/m - 0.4)^2.
        noise=GaussianDepthNoise(sigma_a_m=1.2e-3, sigma_b_per_m=1.9e-3, z0_m=0.4),
        description="Microsoft Kinect 360 (v1) consumer structured-light camera, 640x480",
    ),
}


def get_profile(name: str) -> CameraProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown camera {name!r}; available: {', '.join(PROFILES)}") from None


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) ray directions in the optical frame with unit z: ((u - cx)/fx, (v - cy)/fy, 1)."""
    u = (np.arange(intrinsics.width_px) - intrinsics.cx_px) / intrinsics.fx_px
    v = (np.arange(intrinsics.height_px) - intrinsics.cy_px) / intrinsics.fy_px
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


_BATCH = 16383  # pybullet's MAX_RAY_INTERSECTION_BATCH_SIZE is 16384


def render_depth(client: int, world_from_camera: np.ndarray, intrinsics: CameraIntrinsics, *, max_range_m: float, exclude_bodies: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Perfect depth image by casting one ray per pixel against the pybullet world.

    Parameters
    ----------
    client : pybullet physics client id
    world_from_camera : (4,4) pose of the camera optical frame (x right, y down, z forward) in the world
    max_range_m : rays end at this depth (z) in metres

    Returns
    -------
    depth_m : (H, W) float array, z in metres along the optical axis, 0 where the ray hits nothing
    body : (H, W) int array, the pybullet body id hit (-1 for none)
    """
    from ._pybullet import p

    rays = pixel_rays(intrinsics).reshape(-1, 3)
    origin = world_from_camera[:3, 3]
    ends = origin + (rays * max_range_m) @ world_from_camera[:3, :3].T
    frac = np.ones(len(rays))
    body = np.full(len(rays), -1, int)
    starts = [origin.tolist()] * _BATCH
    for i in range(0, len(rays), _BATCH):
        chunk = ends[i : i + _BATCH]
        res = p.rayTestBatch(starts[: len(chunk)], chunk.tolist(), numThreads=0, physicsClientId=client)
        body[i : i + len(chunk)] = [r[0] for r in res]
        frac[i : i + len(chunk)] = [r[2] for r in res]
    hit = body >= 0
    if exclude_bodies:
        hit &= ~np.isin(body, exclude_bodies)
    depth = np.where(hit, frac * max_range_m, 0.0)
    return depth.reshape(intrinsics.height_px, intrinsics.width_px), np.where(hit, body, -1).reshape(intrinsics.height_px, intrinsics.width_px)


def cloud_from_depth(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image. Returns ``(points_camera (N,3) metres, pixel_index (N,))`` for pixels with depth > 0."""
    flat = depth_m.reshape(-1)
    idx = np.nonzero(flat > 0)[0]
    rays = pixel_rays(intrinsics).reshape(-1, 3)[idx]
    return rays * flat[idx, None], idx
