"""Camera profiles (intrinsics + structured-light sensor model), pixel rays and back-projection.

Camera optical frame: x right, y down, z forward (OpenCV/ROS "RDF"). Pixel
(u, v) has its centre at integer coordinates (OpenCV convention); the ray
through it is ((u - cx)/fx, (v - cy)/fy, 1) in the optical frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib import InputError

from .structured_light import StructuredLightModel

__all__ = [
    "CameraIntrinsics",
    "CameraProfile",
    "PROFILES",
    "get_profile",
    "pixel_rays",
    "cloud_from_depth",
]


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


@dataclass(frozen=True)
class CameraProfile:
    """A named camera: intrinsics and its structured-light sensor model (``sim.sensors.structured_light``).

    Attributes
    ----------
    name : str
        The profile's key in :data:`PROFILES` (``"zivid-one-plus-m"``, ``"kinect360"``).
    intrinsics : CameraIntrinsics
        Pinhole intrinsics, pixels.
    sensor : StructuredLightModel
        The sensor model, SI units.
    description : str
        One line for reports.
    fusion : bool
        The capture is a KinectFusion scan (else a single shot).
    depth_scale_m : float, metres per count
        Unit of the 16-bit depth PNG.
    min_range_m, max_range_m, baseline_m : float, metres (properties)
        The sensor model's working range and projector-camera baseline.
    """

    name: str
    intrinsics: CameraIntrinsics
    sensor: StructuredLightModel
    description: str = ""
    fusion: bool = False  # the capture is a KinectFusion scan
    depth_scale_m: float = 1e-3  # unit of the 16-bit depth PNG

    @property
    def datasheet(self):
        """The camera's datasheet as the calibrator is given it (``calib.camera_model(name)``): fixed per camera model,
        never the twin's noise settings. At ``noise_scale`` 1 the twin's sensor model has the datasheet's values (a test checks it)."""
        import calib

        return calib.camera_model(self.name)

    @property
    def min_range_m(self) -> float:
        return self.sensor.min_range_m

    @property
    def max_range_m(self) -> float:
        return self.sensor.max_range_m

    @property
    def baseline_m(self) -> float:
        return self.sensor.baseline_m


# Parameter values and their reasons are in README.md ("Sensor models").
KINECT360_SENSOR = StructuredLightModel(
    baseline_m=0.075,
    disparity_step_px=1.0 / 8.0,
    min_range_m=0.8,
    max_range_m=4.0,
    sigma_a_m=1.2e-3,
    sigma_b_per_m=1.9e-3,
    z0_m=0.4,
    sigma_grazing_m=0.1e-3,
    lateral_sigma_px=0.8,
    edge_window_px=4,
    edge_jump_m=0.01,
    edge_drop_prob=0.6,
    edge_flying_prob=0.25,
    grazing_soft_deg=70.0,
    grazing_dropout_deg=80.0,
    distortion_sigma_px=(0.045, 0.03, 0.03, 0.015, 0.015, 0.015),
    pose_sigma_rad=0.6e-3,
    pose_sigma_m=0.4e-3,
    frame_distortion_sigma_px=0.01,
)

ZIVID_ONE_PLUS_M_SENSOR = StructuredLightModel(
    baseline_m=0.135,
    disparity_step_px=1.0 / 256.0,
    min_range_m=0.6,
    max_range_m=1.6,
    sigma_a_m=0.06e-3,
    sigma_b_per_m=0.12e-3,
    z0_m=0.6,
    sigma_grazing_m=0.01e-3,
    lateral_sigma_px=0.15,
    edge_window_px=1,
    edge_jump_m=0.005,
    edge_drop_prob=0.4,
    edge_flying_prob=0.1,
    grazing_soft_deg=75.0,
    grazing_dropout_deg=85.0,
    distortion_sigma_px=(0.02, 0.01, 0.01, 0.005, 0.005, 0.005),
    pose_sigma_rad=0.05e-3,
    pose_sigma_m=0.03e-3,
    scale_sigma=60e-6,
    planarity_sigma_m=0.03e-3,
)

PROFILES: dict[str, CameraProfile] = {
    "zivid-one-plus-m": CameraProfile(
        name="zivid-one-plus-m",
        intrinsics=CameraIntrinsics(1920, 1200, 2760.0, 2760.0, 959.5, 599.5),
        sensor=ZIVID_ONE_PLUS_M_SENSOR,
        description="Zivid ONE+ M industrial structured-light camera, single shot, 1920x1200",
        depth_scale_m=1e-4,
    ),
    "kinect360": CameraProfile(
        name="kinect360",
        intrinsics=CameraIntrinsics(640, 480, 575.8, 575.8, 314.5, 235.5),
        sensor=KINECT360_SENSOR,
        description="Microsoft Kinect 360 (v1) consumer structured-light camera, 640x480, KinectFusion scan",
        fusion=True,
        depth_scale_m=1e-3,
    ),
}


def get_profile(name: str) -> CameraProfile:
    """The camera profile called ``name`` (a key of :data:`PROFILES`).

    Parameters
    ----------
    name : str
        ``"zivid-one-plus-m"`` or ``"kinect360"``.

    Returns
    -------
    CameraProfile
        The shared profile object (frozen); intrinsics in pixels, sensor model in SI units.

    Raises
    ------
    ValueError
        An unknown name; the message lists the known ones.
    """
    try:
        return PROFILES[name]
    except KeyError:
        raise InputError(f"unknown camera {name!r}; available: {', '.join(PROFILES)}") from None


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) ray directions in the optical frame with unit z: ((u - cx)/fx, (v - cy)/fy, 1)."""
    u = (np.arange(intrinsics.width_px) - intrinsics.cx_px) / intrinsics.fx_px
    v = (np.arange(intrinsics.height_px) - intrinsics.cy_px) / intrinsics.fy_px
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


def cloud_from_depth(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image. Returns ``(points_camera (N,3) metres, pixel_index (N,))`` for pixels with depth > 0."""
    flat = depth_m.reshape(-1)
    idx = np.nonzero(flat > 0)[0]
    rays = pixel_rays(intrinsics).reshape(-1, 3)[idx]
    return rays * flat[idx, None], idx
