"""Camera datasheets: what a user types for a camera model, and what the calibrator checks the cloud against.

A :class:`CameraModel` holds the values a camera's datasheet (or its integrator's acceptance test) states, and
nothing a particular capture drew. ``cubecal calibrate --camera-model NAME`` presets the uncertainty's
per-capture prior from it, and the calibrator compares each measured face's fit residual with the point noise
the datasheet predicts there: a camera noisier than its datasheet (a warm shop floor, a dirty lens, a
reflective part) is then noticed in the data, and the bound widened.

Noise model (the structured-light shape both datasheets are given in, at normal incidence plus a grazing term,
``theta`` the angle between the viewing ray and the surface normal):

    sigma_z(z, theta) = a + b (z - z0)^2 + c z^1.5 theta^2 / (pi/2 - theta)^2      (metres, along the ray)

A point on a face moves along its ray, so its distance to the face's plane has
``sigma_n = sigma_z |p . n| / z``; the depth is quantised in steps of ``z^2 / (f b) * step_px``, which adds
``step^2 / 12``. A KinectFusion cloud is the fused surface of many frames: its point noise is
``fused_noise_factor`` times a single frame's.

The per-capture prior: rotation, shift and scale sigmas of the camera frame (its trueness), the scale
including the depth offset that the disparity field's constant term makes: ``dz = z^2 / (f b) * d_px`` moves each
point along its own ray, ``p -> p (1 + dz / z)``, a scale of ``z / (f b) * d_px`` about the camera's origin at the
working depth ``z`` (not a shift spread over three axes: it moves a point at the working depth by ``dz`` along the
ray and by nothing across it). A fused cloud turns more than its camera frame does: the
tracking's drift bends the fused model, which turns the target in it about the target itself. Its total rotation
``fused_rotation_sigma_rad`` is the camera frame's and that scene's turn together (``CapturePrior.local_rotation_sigma_rad``);
the drift shifts the model too, by ``fused_shift_sigma_m`` beyond the camera frame's shift.

The table is the one source of these facts: the twin (``sim.sensors``) builds its camera profiles, structured-light
sensor models and 2D cameras from it, and adds only its own hidden settings (lateral noise, edges, grazing limits,
the distortion field's higher terms), which no datasheet states.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from ..errors import InputError
from ._intrinsics import CameraIntrinsics
from ._prior import CapturePrior

__all__ = ["CameraModel", "CAMERA_MODELS", "NoiseCheck", "camera_entry", "camera_model", "cloud_noise_check"]

_Entry = TypeVar("_Entry")


@dataclass(frozen=True)
class CameraModel:
    """A camera's datasheet values (SI units). See the module docstring for the model.

    Attributes
    ----------
    name : str
        The key in :data:`CAMERA_MODELS` (``--camera-model``).
    description : str
        One line: the camera and how the cloud is made.
    intrinsics : CameraIntrinsics
        The depth camera's pinhole intrinsics (resolution, focal lengths, principal point), pixels.
    min_range_m, max_range_m : float, metres
        The working range: depth (z) outside it is not measured.
    depth_scale_m : float, metres per count
        The unit of the camera's 16-bit depth image.
    noise_a_m, noise_b_per_m, noise_z0_m, noise_grazing_m : float
        sigma_z's constant (m), curvature (1/m), vertex depth (m) and grazing term (m^-0.5).
    focal_px : float, pixels (property)
        The depth camera's focal length along the baseline (x): ``intrinsics.fx_px``.
    baseline_m : float, metres
        Projector-camera baseline.
    disparity_step_px : float, pixels
        Disparity quantisation step.
    disparity_offset_sigma_px : float, pixels
        Per-capture sigma of the disparity field's constant term (a depth offset growing with z^2).
    rotation_sigma_rad : float, radians
        Per-capture rotation of the camera frame, per axis.
    translation_sigma_m : float, metres
        Per-capture shift of the camera frame, per axis.
    scale_sigma : float, dimensionless
        Per-capture relative scale error.
    fusion : bool
        The cloud is a KinectFusion scan (several frames fused), else a single shot.
    fused_noise_factor : float
        The cloud's point noise over a single frame's (1 for a single shot).
    fused_frames : int or None
        The frames of the KinectFusion scan that ``fused_noise_factor``, ``fused_rotation_sigma_rad`` and ``fused_shift_sigma_m``
        are measured for (the twin's default scan); None for a single shot. Another scan length is allowed; these terms hold for this one.
    fused_rotation_sigma_rad : float or None, radians
        A fused cloud's per-capture rotation of the target, per axis, the camera frame's (``rotation_sigma_rad``, about
        its origin) and the fusion's (about the target) together; None: the camera frame's alone. The prior puts the
        difference, ``sqrt(fused^2 - rotation^2)``, as the scene's own turn (:meth:`capture_prior`). A twin's camera
        draws only ``rotation_sigma_rad``; its fusion adds the rest.
    fused_shift_sigma_m : float or None, metres
        A fused cloud's own shift of the target, per axis, beyond the camera frame's (``translation_sigma_m``): the
        tracking's drift moves the fused model as it bends it. The prior adds it to the shift in quadrature
        (:meth:`capture_prior`); None: none. A twin's camera draws only ``translation_sigma_m``; its fusion adds this.
    color_intrinsics : CameraIntrinsics or None
        The 2D (colour) camera's pinhole intrinsics, pixels; None: the 2D image comes from the depth camera itself
        (``intrinsics``).
    color_offset_m : (3,) tuple of float, metres
        The 2D camera's optical centre in the depth camera's optical frame (x right, y down, z forward), axes parallel.
    source : str
        Where the values come from.
    scale_trueness : float or None
        The largest relative scale error the datasheet allows (its trueness, "< 0.2 % of distance" is 0.002); None if it
        states none. A cloud whose scale, measured against the target, lies beyond it is not ``ok``.
    noise_ratio_limit : float or None
        The noisiest cloud, over the datasheet's point noise, for which the per-capture prior (widened by the ratio)
        is known to hold; None: no limit. Beyond it the verdict is at best ``poor``. A fused scan's tracking drifts
        faster than its noise grows: in the trust study of the twin's KinectFusion (seed 11), 2 of the 11 Kinect
        clouds more than 2.5 times noisier than the datasheet erred by 15-18 mm, 2-3 times their 95 % bound, and
        none of the clouds below it erred beyond 3 predicted sigma.
    """

    name: str
    description: str
    intrinsics: CameraIntrinsics
    min_range_m: float
    max_range_m: float
    depth_scale_m: float
    noise_a_m: float
    noise_b_per_m: float
    noise_z0_m: float
    noise_grazing_m: float
    baseline_m: float
    disparity_step_px: float
    disparity_offset_sigma_px: float
    rotation_sigma_rad: float
    translation_sigma_m: float
    scale_sigma: float = 0.0
    fusion: bool = False
    fused_noise_factor: float = 1.0
    fused_frames: int | None = None
    fused_rotation_sigma_rad: float | None = None
    fused_shift_sigma_m: float | None = None
    color_intrinsics: CameraIntrinsics | None = None
    color_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = ""
    scale_trueness: float | None = None
    noise_ratio_limit: float | None = None

    @property
    def focal_px(self) -> float:
        return self.intrinsics.fx_px

    def sigma_z_m(self, z_m: np.ndarray, incidence_rad: np.ndarray | float = 0.0) -> np.ndarray:
        """Axial noise (metres, along the ray) of a single frame at depth ``z_m`` and incidence ``incidence_rad``."""
        z = np.asarray(z_m, float)
        th = np.minimum(np.asarray(incidence_rad, float), np.radians(89.0))
        return self.noise_a_m + self.noise_b_per_m * (z - self.noise_z0_m) ** 2 + self.noise_grazing_m * z**1.5 * th**2 / (np.pi / 2 - th) ** 2

    def plane_noise_m(self, points_camera: np.ndarray, normal_camera: np.ndarray) -> np.ndarray:
        """(n,) expected sigma (metres) of each point's distance to its face's plane, in this camera's cloud.

        Parameters
        ----------
        points_camera : (n, 3) float array, metres, camera optical frame (x right, y down, z forward)
        normal_camera : (3,) unit normal of the face, camera optical frame
        """
        p = np.asarray(points_camera, float)
        n = np.asarray(normal_camera, float)
        z = np.maximum(p[:, 2], 1e-6)
        along = np.abs(p @ n) / np.linalg.norm(p, axis=1)  # cos of the angle between the ray and the normal
        incidence = np.arccos(np.clip(along, 0.0, 1.0))
        step_z = z**2 / (self.focal_px * self.baseline_m) * self.disparity_step_px
        sigma_depth = np.sqrt(self.sigma_z_m(z, incidence) ** 2 + step_z**2 / 12.0)
        return self.fused_noise_factor * sigma_depth * np.abs(p @ n) / z

    def capture_prior(self, depth_m: float) -> CapturePrior:
        """The per-capture prior at working depth ``depth_m`` (metres): the datasheet's trueness, nothing drawn."""
        if not (np.isfinite(depth_m) and depth_m > 0):
            raise InputError(f"camera model {self.name}: the working depth must be a positive number of metres, got {depth_m}")
        local = 0.0 if self.fused_rotation_sigma_rad is None else float(np.sqrt(max(self.fused_rotation_sigma_rad**2 - self.rotation_sigma_rad**2, 0.0)))
        shift = float(np.hypot(self.translation_sigma_m, self.fused_shift_sigma_m or 0.0))
        return CapturePrior(rotation_sigma_rad=self.rotation_sigma_rad, translation_sigma_m=shift,
                            scale_sigma=float(np.hypot(self.scale_sigma, self.depth_offset_scale(depth_m))), local_rotation_sigma_rad=local)

    def depth_offset_scale(self, depth_m: float) -> float:
        """The disparity offset's depth error at ``depth_m`` (metres) as the relative scale about the camera's origin it makes
        there (dimensionless): ``dz / z = z / (f b) * disparity_offset_sigma_px``."""
        return float(depth_m / (self.focal_px * self.baseline_m) * self.disparity_offset_sigma_px)

    def as_dict(self) -> dict:
        """JSON-ready, lengths in mm and angles in degrees."""
        return {"name": self.name, "description": self.description, "noise_a_mm": self.noise_a_m * 1e3, "noise_b_per_m_mm": self.noise_b_per_m * 1e3,
                "noise_z0_mm": self.noise_z0_m * 1e3, "noise_grazing_mm": self.noise_grazing_m * 1e3, "focal_px": self.focal_px,
                "baseline_mm": self.baseline_m * 1e3, "disparity_step_px": self.disparity_step_px, "disparity_offset_sigma_px": self.disparity_offset_sigma_px,
                "rotation_sigma_deg": float(np.degrees(self.rotation_sigma_rad)), "translation_sigma_mm": self.translation_sigma_m * 1e3,
                "scale_sigma_ppm": self.scale_sigma * 1e6, "scale_trueness_ppm": None if self.scale_trueness is None else self.scale_trueness * 1e6, "fused_noise_factor": self.fused_noise_factor, "fused_frames": self.fused_frames,
                "fused_rotation_sigma_deg": None if self.fused_rotation_sigma_rad is None else float(np.degrees(self.fused_rotation_sigma_rad)),
                "fused_shift_sigma_mm": None if self.fused_shift_sigma_m is None else self.fused_shift_sigma_m * 1e3, "source": self.source}


#: The presets of ``--camera-model``, and the twin's cameras. Their values and sources are in README.md ("Camera models",
#: "Sensor models"). The Zivid's 2D image is a 2D capture of the same sensor. The Kinect's RGB camera: the Kinect v1 RGB
#: defaults of the ROS openni driver (openni_launch; the TUM RGB-D benchmark's "ROS default"), close to the calibrations
#: N. Burrus published (fx about 525-530 px); ``kinect_frames.launch`` puts ``camera_rgb_frame`` at y = -0.045 m and
#: ``camera_depth_frame`` at y = -0.02 m of ``camera_link`` (x forward, y left), axes parallel: the RGB camera is 0.025 m
#: to the IR (depth) camera's right, +0.025 m along the optical x.
CAMERA_MODELS: dict[str, CameraModel] = {
    "zivid-one-plus-m": CameraModel(
        name="zivid-one-plus-m", description="Zivid ONE+ M structured-light camera, single shot",
        intrinsics=CameraIntrinsics(1920, 1200, 2760.0, 2760.0, 959.5, 599.5), min_range_m=0.6, max_range_m=1.6, depth_scale_m=1e-4,
        noise_a_m=0.06e-3, noise_b_per_m=0.12e-3, noise_z0_m=0.6, noise_grazing_m=0.01e-3, baseline_m=0.135,
        disparity_step_px=1.0 / 256.0, disparity_offset_sigma_px=0.02, rotation_sigma_rad=0.05e-3, translation_sigma_m=0.03e-3, scale_sigma=60e-6,
        source="Zivid ONE+ M datasheet: point precision 60 um at 0.6 m, trueness < 0.2 % of distance, 1920x1200, baseline 135 mm; see README",
        scale_trueness=0.002),
    "kinect360": CameraModel(
        name="kinect360", description="Microsoft Kinect 360 (v1), KinectFusion scan of 12 frames",
        intrinsics=CameraIntrinsics(640, 480, 575.8, 575.8, 314.5, 235.5), min_range_m=0.8, max_range_m=4.0, depth_scale_m=1e-3,
        noise_a_m=1.2e-3, noise_b_per_m=1.9e-3, noise_z0_m=0.4, noise_grazing_m=0.1e-3, baseline_m=0.075,
        disparity_step_px=1.0 / 8.0, disparity_offset_sigma_px=0.045, rotation_sigma_rad=0.6e-3, translation_sigma_m=0.4e-3,
        fusion=True, fused_noise_factor=0.24, fused_frames=12, fused_rotation_sigma_rad=1.2e-3, fused_shift_sigma_m=0.45e-3, noise_ratio_limit=2.5,
        color_intrinsics=CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5), color_offset_m=(0.025, 0.0, 0.0),
        source="Khoshelham & Elberink 2012 and Nguyen et al. 2012 (noise, 1/8 px disparity step, 75 mm baseline); fused factor: cubecal's KinectFusion at 12 frames (0.18, its value at 24 frames, times the median ratio of the fused faces' fit RMS to it, 1.33 over seeds 0-10); fused rotation and shift: the model fit's target pose error over 24 scans of the default cell at 12 frames, 1.23 mrad per axis RMS, and the centroid's shift 0.47 mm per axis beyond the prior's other terms (tests/test_fused_rotation_prior.py checks both on 7 others); see README"),
}


def camera_entry(table: Mapping[str, _Entry], name: str, what: str = "camera model") -> _Entry:
    """The entry called ``name`` of a table keyed by camera name (:data:`CAMERA_MODELS`, or a table built from it).

    Parameters
    ----------
    table : mapping of str to any
        Keyed by camera name (``"zivid-one-plus-m"``, ``"kinect360"``).
    name : str
        The camera.
    what : str
        What the table holds, for the message (``"camera model"``, ``"camera"``, ``"colour camera"``).

    Raises
    ------
    InputError
        An unknown name; the message lists the known ones.
    """
    try:
        return table[name]
    except KeyError:
        raise InputError(f"unknown {what} {name!r}; expected one of {', '.join(table)}") from None


def camera_model(name: str) -> CameraModel:
    """The preset called ``name`` (a key of :data:`CAMERA_MODELS`).

    Parameters
    ----------
    name : str
        ``"zivid-one-plus-m"`` or ``"kinect360"``.

    Returns
    -------
    CameraModel

    Raises
    ------
    InputError
        An unknown name; the message lists the known ones.
    """
    return camera_entry(CAMERA_MODELS, name)


#: A cloud whose faces fit this many times better than the datasheet's point noise is not that camera's cloud, or
#: the datasheet is another camera's: its per-capture errors, scaled to that camera, make the bound too wide.
QUIETER_THAN_DATASHEET = 1.0 / 3.0


@dataclass(frozen=True)
class NoiseCheck:
    """The cloud's noise against the datasheet's: each measured face's fit residual over the point noise predicted there.

    Attributes
    ----------
    camera : str
        The camera model compared with.
    ratio : float
        Median over the measured faces of ``rms_m / expected_m`` (1: as the datasheet says).
    faces : tuple of (str, int, float, float)
        Per measured face: name, inliers, fit RMS (metres), the datasheet's expected RMS there (metres).
    """

    camera: str
    ratio: float
    faces: tuple[tuple[str, int, float, float], ...]

    def as_dict(self) -> dict:
        return {"camera_model": self.camera, "ratio": self.ratio,
                "faces": [{"face": f, "inliers": n, "rms_mm": r * 1e3, "datasheet_mm": e * 1e3} for f, n, r, e in self.faces]}


def camera_model_doubt(noise_ratio: float | None, camera: str) -> str | None:
    """Why ``camera``'s datasheet may not be the camera that took the cloud (its faces far quieter than it says), or None.

    A noisier cloud widens the bound by itself; a much quieter one leaves it scaled to a worse camera than this one.

    Parameters
    ----------
    noise_ratio : float or None
        The faces' fit RMS over the datasheet's point noise (:attr:`NoiseCheck.ratio`); None or NaN: not compared.
    camera : str
        The camera model's name, for the message.

    Returns
    -------
    str or None
        The warning, when ``noise_ratio`` is below ``QUIETER_THAN_DATASHEET``; else None.
    """
    if noise_ratio is None or not noise_ratio < QUIETER_THAN_DATASHEET:
        return None
    return (f"the cloud's faces fit {noise_ratio:.2f} x the {camera} datasheet's point noise: is --camera-model the camera that took "
            "this cloud? the bound, scaled to that camera, may be too wide")


def cloud_noise_check(faces, face_points: dict, model: CameraModel) -> NoiseCheck | None:
    """Compare each measured face's fit RMS with ``model``'s point noise over its inliers.

    Parameters
    ----------
    faces : sequence of FacePlane or None, one per target face (``locate_vertices``'s ``faces``)
    face_points : dict of face index -> (n, 3) float array, metres, camera optical frame (x right, y down, z forward)
        Each measured face's inliers.
    model : CameraModel

    Returns
    -------
    NoiseCheck, or None when no face was measured.
    """
    rows = []
    for f, face in enumerate(faces):
        if face is None or face.derived_from or f not in face_points or face.n_inliers < 10:
            continue
        expected = float(np.sqrt(np.mean(model.plane_noise_m(face_points[f], face.normal) ** 2)))
        if expected > 0:
            rows.append((face.name, int(face.n_inliers), float(face.rms_m), expected))
    if not rows:
        return None
    return NoiseCheck(model.name, float(np.median([r / e for _, _, r, e in rows])), tuple(rows))
