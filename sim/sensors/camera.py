"""Camera profiles (intrinsics + structured-light sensor model), pixel rays and back-projection.

Every datasheet fact of a profile (intrinsics, range, depth scale, noise, baseline, trueness) is read from the
calibrator's table, ``calib.cameras.CAMERA_MODELS``; this module adds only the twin's own sensor settings
(:data:`TWIN_SENSOR_SETTINGS`), which no datasheet states. ``CameraIntrinsics`` is ``calib.cameras``'s.

Camera optical frame: x right, y down, z forward (OpenCV/ROS "RDF"). Pixel
(u, v) has its centre at integer coordinates (OpenCV convention); the ray
through it is ((u - cx)/fx, (v - cy)/fy, 1) in the optical frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.cameras import CAMERA_MODELS, CameraIntrinsics, CameraModel, camera_entry, camera_model

from .structured_light import StructuredLightModel

__all__ = [
    "CameraIntrinsics",
    "CameraProfile",
    "PROFILES",
    "TWIN_SENSOR_SETTINGS",
    "get_profile",
    "pixel_rays",
    "cloud_from_depth",
]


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
        One line: the camera and how the cloud is made (its datasheet's).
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
    def datasheet(self) -> CameraModel:
        """The camera's datasheet as the calibrator is given it (``calib.camera_model(name)``): fixed per camera model,
        never the twin's noise settings. At ``noise_scale`` 1 the twin's sensor model has the datasheet's values (it is
        built from them)."""
        return camera_model(self.name)

    @property
    def min_range_m(self) -> float:
        return self.sensor.min_range_m

    @property
    def max_range_m(self) -> float:
        return self.sensor.max_range_m

    @property
    def baseline_m(self) -> float:
        return self.sensor.baseline_m


#: The twin's own sensor settings of each camera, which no datasheet states (values and reasons: README.md, "Sensor
#: models"): lateral noise, edges, grazing limits, the distortion field's terms after its constant one (per Legendre term
#: x, y, x^2, xy, y^2; the constant is the datasheet's ``disparity_offset_sigma_px``), planarity and frame-to-frame jitter.
TWIN_SENSOR_SETTINGS: dict[str, dict] = {
    "zivid-one-plus-m": dict(lateral_sigma_px=0.15, edge_window_px=1, edge_jump_m=0.005, edge_drop_prob=0.4, edge_flying_prob=0.1, grazing_soft_deg=75.0,
                             grazing_dropout_deg=85.0, distortion_terms_px=(0.01, 0.01, 0.005, 0.005, 0.005), planarity_sigma_m=0.03e-3),
    "kinect360": dict(lateral_sigma_px=0.8, edge_window_px=4, edge_jump_m=0.01, edge_drop_prob=0.6, edge_flying_prob=0.25, grazing_soft_deg=70.0,
                      grazing_dropout_deg=80.0, distortion_terms_px=(0.03, 0.03, 0.015, 0.015, 0.015), frame_distortion_sigma_px=0.01),
}


def _sensor(datasheet: CameraModel, *, distortion_terms_px: tuple[float, ...], **twin) -> StructuredLightModel:
    """The structured-light model of ``datasheet``'s camera, with the twin's own settings ``twin`` (:data:`TWIN_SENSOR_SETTINGS`)."""
    m = datasheet
    return StructuredLightModel(
        baseline_m=m.baseline_m, disparity_step_px=m.disparity_step_px, min_range_m=m.min_range_m, max_range_m=m.max_range_m,
        sigma_a_m=m.noise_a_m, sigma_b_per_m=m.noise_b_per_m, z0_m=m.noise_z0_m, sigma_grazing_m=m.noise_grazing_m,
        distortion_sigma_px=(m.disparity_offset_sigma_px, *distortion_terms_px), pose_sigma_rad=m.rotation_sigma_rad, pose_sigma_m=m.translation_sigma_m,
        scale_sigma=m.scale_sigma, **twin)


def _profile(datasheet: CameraModel) -> CameraProfile:
    return CameraProfile(name=datasheet.name, intrinsics=datasheet.intrinsics, sensor=_sensor(datasheet, **TWIN_SENSOR_SETTINGS[datasheet.name]),
                         description=datasheet.description, fusion=datasheet.fusion, depth_scale_m=datasheet.depth_scale_m)


#: One profile per camera of ``calib.cameras.CAMERA_MODELS``, in its order.
PROFILES: dict[str, CameraProfile] = {name: _profile(datasheet) for name, datasheet in CAMERA_MODELS.items()}


def get_profile(name: str) -> CameraProfile:
    """The camera profile called ``name``, the shared frozen object.

    Parameters
    ----------
    name : str
        A key of :data:`PROFILES`: ``"zivid-one-plus-m"`` or ``"kinect360"``.

    Returns
    -------
    CameraProfile
        Its datasheet facts (``calib.cameras``) with the twin's own sensor settings: intrinsics in pixels, the sensor
        model in SI units.

    Raises
    ------
    calib.InputError
        For an unknown name, listing the known ones.
    """
    return camera_entry(PROFILES, name, "camera")


def _normalised_pixels(intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``((u - cx) / fx for each column (W,), (v - cy) / fy for each row (H,))``: a pixel's ray with unit z."""
    return ((np.arange(intrinsics.width_px) - intrinsics.cx_px) / intrinsics.fx_px,
            (np.arange(intrinsics.height_px) - intrinsics.cy_px) / intrinsics.fy_px)


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) ray directions in the optical frame with unit z: ((u - cx)/fx, (v - cy)/fy, 1)."""
    u, v = _normalised_pixels(intrinsics)
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


def cloud_from_depth(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image. Returns ``(points_camera (N,3) metres, pixel_index (N,))`` for pixels with depth > 0."""
    flat = depth_m.reshape(-1)
    idx = np.nonzero(flat > 0)[0]
    d = flat[idx]
    row, column = np.divmod(idx, intrinsics.width_px)
    # pixel_rays' (u, v, 1) times the depth, for the valid pixels only (the same products, without the (H, W, 3) rays)
    points = np.empty((len(idx), 3))
    u, v = _normalised_pixels(intrinsics)
    np.multiply(u[column], d, out=points[:, 0])
    np.multiply(v[row], d, out=points[:, 1])
    points[:, 2] = d
    return points, idx
