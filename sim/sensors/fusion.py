"""KinectFusion on Open3D's tensor voxel block grid: depth frames -> tracked poses and a fused surface.

What KinectFusion does (Newcombe et al., ISMAR 2011)
----------------------------------------------------
The scene is a truncated signed distance function (TSDF) on a sparse voxel
grid. Frame 0 initialises it at the identity pose. Every later frame is
tracked against the *model*, not against the previous frame:

1. ray cast the TSDF from the previous estimated pose, giving a vertex map and
   a normal map of the model surface as that camera would see it;
2. register the new frame's vertex map to those maps by point-to-plane ICP
   with projective data association (coarse to fine), starting from the
   previous pose; pairs too far apart, or whose normals disagree, are
   rejected;
3. integrate the frame into the TSDF at the estimated pose (weighted running
   average, weight 1 per observation).

At the end the zero crossings of the TSDF are extracted as points with
normals (the TSDF gradient). Ground-truth poses are never an input.

What is Open3D's, and what is done here
---------------------------------------
Open3D (``o3d.t.geometry.VoxelBlockGrid``) holds the TSDF: its hash map of
voxel blocks, the blocks a frame touches (``compute_unique_block_coordinates``)
and the surface extraction (``extract_point_cloud``). This module runs the
loop, the ICP, the integration and the model's ray cast (compiled with numba,
``_fusion_kernels``), because Open3D 0.20's own kernels cost millimetres at
0.9 m with 2 mm voxels (a voxel about as large as a Kinect pixel's footprint
there), and time:

- Open3D's ``integrate`` associates a voxel with pixel ``int(u)``
  (truncation), not the nearest pixel, and does not interpolate the depth. The
  first shifts the surface by half a pixel (a single noise-free frame is fused
  0.7 mm off the true surface, median). The second makes the TSDF of a slanted
  surface a staircase of flat pixel footprints, whose gradient leans 4 degrees
  towards the camera. Both were fixed by integrating the depth upsampled 4
  times (bilinear within surfaces, nearest across depth jumps;
  ``_upsample_depth``) with intrinsics whose principal point carries the +0.5
  that turns ``int`` into the nearest sub-pixel (``_integration_matrix``).
  ``_fusion_kernels.integrate`` does the same integration, voxel for voxel,
  reading each voxel's sub-pixel value from the original depth instead of a
  20 MB upsampled image.
- ``ray_cast`` marches with the TSDF of the voxel *below* each sample (floor,
  no interpolation), so its depth lies 1 to 2 mm (median; up to 7 mm) in front
  of the model surface, and it costs as much as the rest of a frame's tracking.
  The scan ray casts the model from the last tracked frame's pose, whose own
  despeckled depth lies within the truncation of the model's surface; each
  pixel's depth is found from that seed on the trilinearly interpolated TSDF
  (Newton steps, then a secant step; ``_fusion_kernels.refine_from_seeds``
  reads the grid's buffers directly). Open3D's ray cast remains as the other
  seed (``_ray_cast_model(seed_depth_m=None)``), and a test checks both.
- The TSDF gradient (``ray_cast``'s ``normal``) is biased while the model holds
  one or a few noisy frames (8 degrees towards the camera with 2 mm noise), so
  the model's normals are computed from its refined vertex map instead
  (``_normal_map``), as are the new frame's.

Noise-aware tracking
--------------------
A scan must keep track at any noise the sensor can have, and a real one does
not know how noisy its sensor is today. ``FusionOptions.noise`` gives the
shape of the expected noise, sigma(z, theta) (the camera's datasheet model);
its size is estimated from the first frame's second differences
(``estimate_noise_scale``), so the datasheet is never taken on trust. From it:
the TSDF's truncation is at least 3 sigma at the first frame's median depth
(a truncation inside the noise leaves the voxels behind a noisy surface
unobserved and the model full of holes: at twice the Kinect's noise every scan
lost track at frame 1 with the fixed 8 mm); the despeckle threshold is at
least 4 sigma at each pixel's depth; each ICP pair is weighted by 1/sigma^2 at
its depth and incidence (Huber beyond 3 sigma), kept within 5 sigma, and its
normals compared within the larger of 45 degrees and three times their own
noise. A frame that cannot be tracked (too few pairs, residuals more than 3
times their expected noise, or a jump beyond 10 degrees or 10 cm) is dropped
with its reason and the scan goes on from the last tracked pose; the scan
fails only when more than half its frames were dropped.

Why the ICP is not Open3D's odometry
------------------------------------
``o3d.t.pipelines.odometry.compute_odometry_result_point_to_plane`` is one
Gauss-Newton step of projective point-to-plane ICP, and once the model is
corrected as above it tracks the test scenes as well (drift within 0.05 mm of
this module's) and five to seven times faster than this module's numpy ICP
did. But it is not reproducible: it sums its float32 normal equations in an
OpenMP reduction, and 20 identical calls here returned 14 to 20 different
transforms, up to 1e-5 (m, rad) apart, even with OMP_NUM_THREADS=1. It also
rejects pairs on the point-to-plane residual only (no normal test) and knows
no per-pair noise. The ICP here is the same algorithm with the noise-aware
tests above, compiled with numba (``_fusion_kernels.icp_pass``: one serial
pass over a level's pixels per iteration, the normal equations summed in
float64 in pixel order, so the same input gives the same bits).

Frames, units, conventions
--------------------------
- All camera frames are optical frames: x right, y down, z forward (RDF).
  Pixel centres are at integer coordinates; the ray through pixel (u, v) is
  ((u - cx)/fx, (v - cy)/fy, 1), as in ``sim.sensors.camera``.
- Open3D's world frame is the optical frame of the first frame ("first").
  Open3D's ``extrinsic`` is ``camera_from_world``, i.e. ``frame_from_first``
  here; poses are kept as ``first_from_frame`` and inverted at the call.
- ICP estimates ``prev_from_frame`` (source: the new frame; target: the model
  ray cast from the previous pose), so ``first_from_frame = first_from_prev @
  prev_from_frame``.
- Everything is SI: metres, radians, seconds. Depth images hold z in metres,
  0 (or non-finite) where there is no data. Open3D's kernels work in float32;
  results are returned as float64.

Tracking needs geometry that pins all six degrees of freedom. A box on a plane
leaves the rotation about the box's vertical axis held only by the box's
sides. Largest drift measured over a 15-frame orbit of +-2 degrees about the
objects at 0.9 m (Kinect intrinsics, 2 mm voxels; ``tests/test_fusion.py``),
noise-free and with 2 mm Gaussian depth noise: one 60 mm box on the table,
2.8 mm / 0.23 deg and 27 mm / 2.2 deg; three cubes at different angles,
0.7 mm / 0.05 deg and 5.8 mm / 0.5 deg; the same with a wall behind them,
0.08 mm / 0.002 deg and 0.3 mm / 0.006 deg. More ICP iterations do not help:
the cost's minimum itself moves along that rotation.

Determinism: the voxel grid's hash-map layout, and hence the order of the
extracted points, depends on thread scheduling, so the points are sorted
before they are returned; everything else is computed per voxel or per pixel
(Open3D) or in numpy, so the same input gives the same output arrays.

Memory and blocks: Open3D allocates ``block_count`` blocks up front and grows
the map if a frame needs more (growing keeps every voxel: the fused points are
the same). The blocks are 8^3 voxels (16 mm at 2 mm voxels): a frame's blocks
hold its +-truncation band more tightly than 16^3 blocks did, and Open3D's
integration, whose cost is per voxel of the frame's blocks, took 50 ms per
frame instead of 86 (a scratch measurement of the twin's scan). A block with
float32 tsdf and weight takes 4 kB; the default 16 384 blocks (64 MB) hold the
twin's default scan.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from calib import InputError, rotation_angle_rad
from calib import o3d

from ._fusion_kernels import (clear_blocks, despeckle, icp_pass, integrate, normal_map, refine_from_seeds, sigma_eff, smooth_cells, target_noise,
                              upsample_depth, vertex_map)
from .camera import CameraIntrinsics

__all__ = ["DepthNoise", "FusionOptions", "FusionResult", "FusionError", "TrackingLostError", "estimate_noise_scale", "first_frame_noise_scale", "fuse_depth_frames", "fuse_at_known_poses"]

_O3C = o3d.core

# A voxel is ray cast and extracted once it has this many observations, capped by the
# number of frames integrated so far (as Open3D's SLAM model does).
_WEIGHT_THRESHOLD = 3.0
# Integration upsamples the depth by this factor (bilinear within surfaces).
_UPSAMPLE = 4
# KinectFusion's normal-compatibility test of ICP pairs (widened where the normals' own noise is larger).
_MAX_NORMAL_ANGLE_DEG = 45.0
# Normals of the vertex maps (the new frame's and the model's): see _normal_map.
_NORMAL_STEP_PX = 2
_NORMAL_WINDOW_PX = 5
_MAX_SURFACE_SLOPE = 3.7  # tan(75 deg)
# The normals' noise is about sigma f / (step window z) radians for depth noise sigma (see _track).
_NORMAL_SIGMA_FACTOR = 1.0 / (_NORMAL_STEP_PX * _NORMAL_WINDOW_PX)
# A pyramid level stops when the Gauss-Newton step is below both of these.
_CONVERGED_RAD = 1e-7
_CONVERGED_M = 1e-7
# A frame is dropped with fewer ICP pairs than this, or a smaller fitness.
_MIN_ICP_PAIRS = 100
_MIN_TRACKING_FITNESS = 0.05
# ICP pairs are kept within this many expected noise sigmas (or depth_outlier_trunc_m, the larger).
_PAIR_SIGMAS = 5.0
# A refined ray-cast vertex is kept if the TSDF after the first Newton step is within
# this many voxels of zero (the secant step that follows is then accurate).
_REFINE_TOLERANCE_VOXELS = 1.0
# Depths below this are ignored (and the ray cast starts here).
_DEPTH_MIN_M = 0.1
# The truncation distance is at least this many expected noise sigmas at the first frame's median depth.
_TRUNC_SIGMAS = 3.0
# The model's own error (the TSDF's discretisation), in quadrature with the sensor's noise in the ICP's tests, in voxels.
_MODEL_SIGMA_VOXELS = 0.25
# The despeckle threshold is at least this many expected noise sigmas at the pixel's depth.
_DESPECKLE_SIGMAS = 4.0


class FusionError(RuntimeError):
    """The frames cannot be fused (the first frame without depth, too many frames lost, no surface in the volume)."""


class TrackingLostError(FusionError):
    """Frame-to-model ICP could not track more of the scan's frames than ``FusionOptions.max_dropped_share`` allows.

    ``dropped`` lists (frame, reason) for every frame that was dropped; ``frames`` is the scan's length.
    """

    def __init__(self, dropped: Sequence[tuple[int, str]], frames: int, max_share: float):
        shown = "; ".join(f"frame {i}: {why}" for i, why in dropped[:2]) + ("; ..." if len(dropped) > 2 else "")
        super().__init__(f"KinectFusion lost track of {len(dropped)} of {frames} frames, more than the {max_share:.0%} a scan may drop ({shown})")
        self.dropped = tuple(dropped)
        self.frames = frames


@dataclass(frozen=True)
class DepthNoise:
    """The depth sensor's expected noise, whose shape scales the tracking's tests (KinectFusion's noise-aware variants).

    sigma(z, theta) = s sqrt(sigma_z^2 + q(z)^2 / 12), with the axial noise sigma_z = a + b (z - z0)^2 +
    c z^1.5 theta^2 / (pi/2 - theta)^2 (Nguyen, Izadi & Lovell 2012; theta the incidence angle), the depth step of
    one disparity quantum q(z) = quantum_per_m * z^2, and s a scale the fusion estimates from the first frame
    (``estimate_noise_scale``): the datasheet gives the shape, the data its size, so a sensor noisier than its
    datasheet is tracked as it is. The default, a flat 1 mm, leaves the estimate to set the size alone.

    Attributes
    ----------
    sigma_a_m : metres; sigma_b_per_m : 1/metre; z0_m : metres; sigma_grazing_m : m^-0.5
        The axial noise's terms a, b, z0, c.
    quantum_per_m : 1/metre
        q(z) / z^2 = disparity step / (focal length in pixels x baseline); 0 without quantisation.
    """

    sigma_a_m: float = 1e-3
    sigma_b_per_m: float = 0.0
    z0_m: float = 0.0
    sigma_grazing_m: float = 0.0
    quantum_per_m: float = 0.0

    def __post_init__(self) -> None:
        values = (self.sigma_a_m, self.sigma_b_per_m, self.sigma_grazing_m, self.quantum_per_m)
        if not all(np.isfinite(v) and v >= 0 for v in values) or not (self.sigma_a_m > 0 or self.sigma_b_per_m > 0 or self.quantum_per_m > 0):
            raise InputError(f"DepthNoise needs finite terms >= 0 and a non-zero noise at some depth, got {self}")

    @classmethod
    def from_sensor(cls, sensor, focal_px: float) -> "DepthNoise":
        """The datasheet noise of a ``sim.sensors.structured_light.StructuredLightModel`` (its profile's, not a scaled copy)."""
        quantum = sensor.disparity_step_px / (focal_px * sensor.baseline_m) if sensor.disparity_step_px > 0 else 0.0
        return cls(float(sensor.sigma_a_m), float(sensor.sigma_b_per_m), float(sensor.z0_m), float(sensor.sigma_grazing_m), float(quantum))

    def terms(self) -> tuple[float, float, float, float, float]:
        return (self.sigma_a_m, self.sigma_b_per_m, self.z0_m, self.sigma_grazing_m, self.quantum_per_m)

    def sigma_m(self, z_m: np.ndarray, scale: float = 1.0, floor_m: float = 0.0) -> np.ndarray:
        """Expected noise (metres) at depths ``z_m`` seen head-on, times ``scale``, with ``floor_m`` in quadrature; NaN where z <= 0."""
        z = np.asarray(z_m, dtype=np.float64)
        return sigma_eff(z.reshape(-1), *self.terms(), float(scale), float(floor_m)).reshape(z.shape)


@dataclass(frozen=True)
class FusionOptions:
    """Parameters of the TSDF volume and of the frame-to-model tracking.

    Attributes
    ----------
    voxel_m : TSDF voxel edge, metres.
    trunc_voxels : least truncation distance of the TSDF in voxels; the scan uses the larger of
        trunc_voxels * voxel_m and 3 expected noise sigmas at the first frame's median depth, so that
        the truncation does not clip the noise (which would pull the surface towards the camera) nor
        leave the voxels behind a noisy surface unobserved. Also the depth jump, in the same units,
        beyond which integration stops interpolating depth.
    block_resolution : voxels per block edge of the sparse grid.
    block_count : blocks allocated up front (block_count * block_resolution^3 * 8 bytes); Open3D
        grows the map if a frame needs more.
    depth_max_m : depths beyond this (z, metres) are ignored, for tracking and integration.
    icp_iterations : Gauss-Newton iterations per pyramid level, coarsest level first. There are
        ``len(icp_iterations)`` levels; level k from the finest (k = 0) takes every 2^k-th pixel
        of the full-resolution maps, so the last entry runs at full resolution. One entry gives
        single-level ICP at full resolution. A level stops early when a step is below 1e-7
        (radians and metres).
    depth_outlier_trunc_m : ICP pairs farther apart than the larger of this and 5 expected noise
        sigmas at the pair (3-D distance, metres) are rejected.
    huber_k : the ICP weighs each pair by 1 / sigma^2, sigma its expected noise (``noise``), and the
        Huber loss reduces pairs beyond ``huber_k`` sigmas.
    despeckle_m : a pixel whose depth differs from its 5x5 median by more than the larger of this and
        4 expected noise sigmas at its depth is dropped before tracking and integration (0 turns it
        off). KinectFusion filters the raw depth (bilaterally) for the same reason: flying pixels at
        depth jumps, and the jittered edge pixels of lateral noise, otherwise pair with the wrong
        surfaces and drag the pose. Measured on the twin's Kinect scan (16 frames): 29 mm of drift
        without it, with random noise only.
    noise : the sensor's expected depth noise (``DepthNoise``); its size is estimated from the first frame.
    max_dropped_share : a frame that cannot be tracked is dropped (not integrated) and the scan goes on;
        the scan fails (``TrackingLostError``) when more than this share of its frames was dropped.
    max_step_rad, max_step_m : a frame whose tracked pose moved more than this from the previous
        tracked frame's is dropped (a scan moves the camera smoothly; ICP that jumps has locked onto
        the wrong surfaces).
    max_residual_sigmas : a frame is dropped when the RMS of its ICP residuals over their expected
        noise (each clipped at 5) exceeds this: the pairs do not fit as the sensor's noise would.
    """

    voxel_m: float = 0.002
    trunc_voxels: float = 4.0
    block_resolution: int = 8
    block_count: int = 16384
    depth_max_m: float = 1.6
    icp_iterations: tuple[int, ...] = (10, 6, 3)
    depth_outlier_trunc_m: float = 0.05
    huber_k: float = 3.0
    despeckle_m: float = 0.015
    noise: DepthNoise = DepthNoise()
    max_dropped_share: float = 0.5
    max_step_rad: float = float(np.radians(10.0))
    max_step_m: float = 0.1
    max_residual_sigmas: float = 3.0

    def __post_init__(self) -> None:
        if not self.voxel_m > 0:
            raise InputError(f"voxel_m must be > 0, got {self.voxel_m}")
        if not self.trunc_voxels >= 1:
            raise InputError(f"trunc_voxels must be >= 1, got {self.trunc_voxels}")
        if self.block_resolution < 1 or self.block_resolution & (self.block_resolution - 1) or self.block_count < 1:
            raise InputError(f"block_resolution must be a power of two and block_count >= 1, got {self.block_resolution} and {self.block_count}")
        if not self.depth_max_m > _DEPTH_MIN_M:
            raise InputError(f"depth_max_m must be > {_DEPTH_MIN_M} m, got {self.depth_max_m}")
        if len(self.icp_iterations) < 1 or any(int(n) < 1 for n in self.icp_iterations):
            raise InputError(f"icp_iterations must be one or more positive counts, got {self.icp_iterations}")
        if not (self.depth_outlier_trunc_m > 0 and self.huber_k > 0):
            raise InputError(f"depth_outlier_trunc_m and huber_k must be > 0, got {self.depth_outlier_trunc_m} and {self.huber_k}")
        if not 0 <= self.max_dropped_share < 1:
            raise InputError(f"max_dropped_share must be in [0, 1), got {self.max_dropped_share}")
        if not (self.max_step_rad > 0 and self.max_step_m > 0 and self.max_residual_sigmas > 1):
            raise InputError(f"max_step_rad and max_step_m must be > 0 and max_residual_sigmas > 1, got {self.max_step_rad}, "
                             f"{self.max_step_m} and {self.max_residual_sigmas}")


@dataclass(frozen=True, eq=False)
class FusionResult:
    """Output of :func:`fuse_depth_frames`.

    Attributes
    ----------
    points_camera : (N, 3) float array, metres, optical frame of the first frame (x right, y down,
        z forward). The TSDF's zero crossings, sorted by x, then y, then z.
    normals_camera : (N, 3) float array, unit normals (TSDF gradient, pointing to free space), same frame.
    first_from_frame_estimated : (F, 4, 4) float array, estimated pose of each frame's optical frame
        in the first frame's, by frame-to-model ICP; ``[0]`` is the identity; NaN for a dropped frame. Metres.
    tracking_rmse_m : (F,) float array, metres, RMS point-to-plane residual of the ICP pairs at the
        last iteration (full resolution, before its update) of each frame; 0 for frame 0.
    tracking_fitness : (F,) float array, fraction of the frame's valid pixels that paired at that
        iteration; 1 for frame 0.
    timings_s : dict of seconds: ``per_frame_s`` (``total_s`` / F), ``total_s`` (including the grid
        allocation), and the totals of each stage (``STAGE_NAMES``), ``icp_levels_s`` a list with the
        ICP's time per pyramid level, coarsest first.
    dropped : ((frame, reason), ...) the frames that could not be tracked and were not integrated.
    noise_scale : the size of the expected noise (``FusionOptions.noise``) estimated from the first frame.
    sdf_trunc_m : the truncation distance the scan used, metres.
    """

    points_camera: np.ndarray
    normals_camera: np.ndarray
    first_from_frame_estimated: np.ndarray
    tracking_rmse_m: np.ndarray
    tracking_fitness: np.ndarray
    timings_s: dict
    dropped: tuple = ()
    noise_scale: float = float("nan")
    sdf_trunc_m: float = float("nan")

    @property
    def tracked(self) -> np.ndarray:
        """(F,) bool: the frame was tracked and integrated."""
        return np.isfinite(self.first_from_frame_estimated[:, 0, 0])

    def drift(self, first_from_frame_true: np.ndarray) -> dict:
        """Tracking error against true poses, frame by frame.

        Parameters
        ----------
        first_from_frame_true : (F, 4, 4) float array, true pose of each frame's optical frame in
            the first frame's (translation in metres).

        Returns
        -------
        dict
            ``translation_m`` (F,) distance between the estimated and true frame origins, metres;
            ``rotation_rad`` (F,) angle of ``R_estimated^T R_true``, radians (both NaN for a dropped
            frame); and their maxima over the tracked frames ``max_translation_m`` and
            ``max_rotation_rad`` (floats).
        """
        true = np.asarray(first_from_frame_true, dtype=float)
        estimated = self.first_from_frame_estimated
        if true.shape != estimated.shape:
            raise ValueError(f"first_from_frame_true has shape {true.shape}; expected {estimated.shape} (one 4x4 pose per frame)")
        translation = np.linalg.norm(estimated[:, :3, 3] - true[:, :3, 3], axis=1)
        relative = np.einsum("fji,fjk->fik", estimated[:, :3, :3], true[:, :3, :3])
        rotation = np.array([rotation_angle_rad(r) if np.all(np.isfinite(r)) else np.nan for r in relative])
        return {
            "translation_m": translation,
            "rotation_rad": rotation,
            "max_translation_m": float(np.nanmax(translation)),
            "max_rotation_rad": float(np.nanmax(rotation)),
        }


def _intrinsic_matrix(intrinsics: CameraIntrinsics, *, stride: int = 1) -> np.ndarray:
    """(3, 3) pinhole matrix of every ``stride``-th pixel.

    Pixel u_s of the subsampled image is pixel stride * u_s of the full image, so
    (stride * u_s - cx) / fx = (u_s - cx / stride) / (fx / stride) exactly.
    """
    return np.array(
        [
            [intrinsics.fx_px / stride, 0.0, intrinsics.cx_px / stride],
            [0.0, intrinsics.fy_px / stride, intrinsics.cy_px / stride],
            [0.0, 0.0, 1.0],
        ]
    )


def _integration_matrix(intrinsics: CameraIntrinsics, factor: int) -> np.ndarray:
    """(3, 3) matrix for ``integrate`` on a depth image upsampled ``factor`` times.

    Sub-pixel j has its centre at original coordinate (j + 0.5) / factor - 0.5, so
    fx' = factor fx and cx' = factor (cx + 0.5) - 0.5; a further +0.5 makes Open3D's
    ``int(u')`` the nearest sub-pixel: cx' = factor (cx + 0.5).
    """
    return np.array(
        [
            [factor * intrinsics.fx_px, 0.0, factor * (intrinsics.cx_px + 0.5)],
            [0.0, factor * intrinsics.fy_px, factor * (intrinsics.cy_px + 0.5)],
            [0.0, 0.0, 1.0],
        ]
    )


def _check_depth(index: int, depth_m: np.ndarray, intrinsics: CameraIntrinsics, depth_max_m: float) -> np.ndarray:
    """Validated float32 copy of a depth image: non-finite, too near and too far values -> 0."""
    depth = np.asarray(depth_m)
    expected = (intrinsics.height_px, intrinsics.width_px)
    if depth.shape != expected:
        raise ValueError(f"depth frame {index} has shape {depth.shape}; the intrinsics give (H, W) = {expected}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"depth frame {index} has dtype {depth.dtype}; expected float metres (0 = no data)")
    depth = depth.astype(np.float32, copy=True)
    with np.errstate(invalid="ignore"):
        depth[~np.isfinite(depth) | (depth < _DEPTH_MIN_M) | (depth > depth_max_m)] = 0.0
    return depth


def _upsample_depth(depth: np.ndarray, factor: int, jump_m: float) -> np.ndarray:
    """Upsample a depth image ``factor`` times: bilinear within surfaces, nearest across gaps and jumps.

    Sub-pixel j has its centre at original coordinate (j + 0.5) / factor - 0.5, so the factor^2
    sub-pixels tile their parent pixel (Open3D's ``Image.resize`` follows this convention). A
    sub-pixel is interpolated when the four pixels around it are valid and span less than
    ``jump_m``; otherwise it keeps its parent's value (0 stays 0). Compiled
    (``_fusion_kernels.upsample_depth``): one pass writes each sub-pixel once.

    Parameters
    ----------
    depth : (H, W) float32, metres, 0 = no data.

    Returns
    -------
    (H * factor, W * factor) float32 array, metres, 0 = no data.
    """
    if factor == 1:
        return depth
    return upsample_depth(np.ascontiguousarray(depth, dtype=np.float32), int(factor), float(jump_m))


def _pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) float32 rays ((u - cx)/fx, (v - cy)/fy, 1), pixel centres at integer coordinates."""
    u = (np.arange(intrinsics.width_px) - intrinsics.cx_px) / intrinsics.fx_px
    v = (np.arange(intrinsics.height_px) - intrinsics.cy_px) / intrinsics.fy_px
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3), dtype=np.float32)
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


def _vertex_map(depth: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 vertices in the frame's optical frame, NaN where depth is 0."""
    return vertex_map(np.ascontiguousarray(depth, dtype=np.float32), rays)


def _normal_map(vertices: np.ndarray, focal_px: float) -> np.ndarray:
    """(H, W, 3) float32 unit normals of a vertex map (its optical frame), towards the camera; NaN where unknown.

    Cross products of central differences over +-``_NORMAL_STEP_PX`` pixels, summed over a
    ``_NORMAL_WINDOW_PX`` square window, then normalised. The differences share no vertex, so
    with noise along the rays the summed cross product is unbiased (averaging unit normals, or
    the TSDF gradient of a noisy voxel grid, is not: at 2 mm voxels and 2 mm noise the latter
    leans 8 degrees towards the camera). Differences across a depth jump (slope steeper than
    ``_MAX_SURFACE_SLOPE`` against the pixel footprint z / f) are left out, so normals do not
    mix surfaces across occlusion edges; at creases they are blended over the window.
    """
    return normal_map(np.ascontiguousarray(vertices, dtype=np.float32), float(focal_px), _NORMAL_STEP_PX, _NORMAL_WINDOW_PX, _MAX_SURFACE_SLOPE)


class _VoxelTable:
    """Where each block of the grid lives in its buffers, as a dense table the compiled sampler reads.

    Voxel (x, y, z) sits at (x, y, z) * voxel_m in the first frame; its block is (x, y, z) >>
    log2(block_resolution) and its value is at ``buffer * res^3 + (z_local * res + y_local) * res +
    x_local`` of the attribute buffers (Open3D's layout; the buffers are read without a copy).
    The table covers the bounding box of the active blocks with a block of margin (-1: not
    allocated) and is rebuilt per frame (about a millisecond).
    """

    def __init__(self, grid, options: FusionOptions):
        hashmap = grid.hashmap()
        buffers = hashmap.active_buf_indices().to(_O3C.int64).numpy()
        keys = hashmap.key_tensor().numpy()[buffers].astype(np.int64)
        self.low = keys.min(axis=0) - 1
        self.shape = keys.max(axis=0) - self.low + 2
        table = np.full(self.shape, -1, dtype=np.int64)
        table[tuple((keys - self.low).T)] = buffers
        self.table = table.reshape(-1)
        self.res = int(options.block_resolution)
        self.tsdf = grid.attribute("tsdf").numpy().reshape(-1)
        self.weight = grid.attribute("weight").numpy().reshape(-1)


def _ray_cast_model(
    grid,
    first_from_camera: np.ndarray,
    intrinsics: CameraIntrinsics,
    rays: np.ndarray,
    *,
    options: FusionOptions,
    weight_threshold: float,
    trunc_voxels: float | None = None,
    timings: dict | None = None,
    seed_depth_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex and normal maps of the model seen from ``first_from_camera``, in that camera's optical frame.

    Each ray's depth is found on the trilinearly interpolated TSDF F (``_fusion_kernels.refine_from_seeds``):
    Newton steps t <- t + F(t) sdf_trunc from a seed depth (F normalised by sdf_trunc; Open3D's sdf is depth - z in
    the integrating camera, which falls by 1 per metre of depth along the rays of any camera near it), then a secant
    step. The seeds:

    - ``seed_depth_m`` (H, W), the depth the camera measured from this very pose (the scan ray casts from the last
      tracked frame, whose despeckled depth lies within the truncation of the model's surface): what the scan uses;
    - else Open3D's ray cast, which marches to each ray's first zero crossing between two samples taken at the voxel
      below each point (no interpolation, so 1 to 2 mm, median, in front of the surface here) and costs as much as
      the rest of a frame's tracking together.

    Pixels whose samples' eight voxels are not all observed, whose interpolated weight is below
    ``weight_threshold``, or that are still more than a voxel from the surface after the Newton steps get
    no vertex. The normals come from the refined vertex map (``_normal_map``), not from the TSDF gradient,
    which is biased while the model is one or a few noisy frames.

    ``trunc_voxels``: the scan's truncation in voxels (default ``options.trunc_voxels``). ``timings``: its
    ``raycast_s``, ``refine_s`` and ``normals_s`` grow by the seconds of the seeding ray cast, the refinement
    and the normal map.

    Returns
    -------
    vertices, normals : (H, W, 3) float32 arrays, metres and unit vectors, NaN where no surface was found.
    """
    trunc = float(options.trunc_voxels if trunc_voxels is None else trunc_voxels)
    t_start = time.perf_counter()
    h, w = intrinsics.height_px, intrinsics.width_px
    if seed_depth_m is None:
        hashmap = grid.hashmap()
        block_coords = hashmap.key_tensor()[hashmap.active_buf_indices().to(_O3C.int64)]
        out = grid.ray_cast(
            block_coords,
            _O3C.Tensor(_intrinsic_matrix(intrinsics)),
            _O3C.Tensor(np.linalg.inv(first_from_camera)),
            intrinsics.width_px,
            intrinsics.height_px,
            ["depth"],
            1.0,
            _DEPTH_MIN_M,
            options.depth_max_m,
            weight_threshold,
            trunc,
        )
        seeds = out["depth"].numpy().reshape(-1)
    else:
        seeds = np.asarray(seed_depth_m, dtype=np.float32).reshape(-1)
    t_cast = time.perf_counter()
    pixels = np.flatnonzero(seeds > 0)
    # Ray points in voxel units of the first frame: origin + t * direction.
    origin = first_from_camera[:3, 3] / options.voxel_m
    direction = np.take(rays.reshape(-1, 3), pixels, axis=0).astype(np.float64) @ (first_from_camera[:3, :3] / options.voxel_m).T
    table = _VoxelTable(grid, options)
    depth = refine_from_seeds(origin, direction, seeds[pixels], table.table, table.low, table.shape, table.res, table.tsdf, table.weight,
                              trunc * options.voxel_m, float(weight_threshold), _REFINE_TOLERANCE_VOXELS * options.voxel_m)
    refined = np.zeros(h * w, dtype=np.float32)
    refined[pixels] = depth
    vertices = _vertex_map(refined.reshape(h, w), rays)
    t_refine = time.perf_counter()
    normals = _normal_map(vertices, intrinsics.fx_px)
    if timings is not None:
        timings["raycast_s"] += t_cast - t_start
        timings["refine_s"] += t_refine - t_cast
        timings["normals_s"] += time.perf_counter() - t_refine
    return vertices, normals


def _exp_se3(xi: np.ndarray) -> np.ndarray:
    """4x4 transform of a Gauss-Newton step xi = [omega, v]: rotation exp(omega) (Rodrigues), translation v."""
    omega, v = xi[:3], xi[3:]
    angle = np.linalg.norm(omega)
    skew = np.array([[0.0, -omega[2], omega[1]], [omega[2], 0.0, -omega[0]], [-omega[1], omega[0], 0.0]])
    if angle < 1e-12:
        rotation = np.eye(3) + skew
    else:
        rotation = np.eye(3) + np.sin(angle) / angle * skew + (1 - np.cos(angle)) / angle**2 * (skew @ skew)
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = v
    return out


@dataclass(frozen=True)
class _Level:
    """One pyramid level, stored as rows (structure of arrays) for the compiled ICP pass.

    float32 like the maps (0.06 um resolution at 1 m); the normal equations are summed in float64.
    """

    source_points: np.ndarray  # (3, M) valid source vertices, source optical frame
    source_normals: np.ndarray  # (3, M) their normals, NaN where unknown
    target: np.ndarray  # (h * w, 8) target vertex, normal, expected noise and least normal cosine per pixel, NaN = none
    width: int
    height: int
    k: np.ndarray  # (3, 3) float64


def _make_level(source_vertices, source_normals, target, intrinsics, stride) -> _Level:
    """Level of every ``stride``-th pixel; ``target`` is the full-resolution (H, W, 8) target."""
    src = source_vertices[::stride, ::stride].reshape(-1, 3)
    valid = np.flatnonzero(np.isfinite(src[:, 0]))
    sub = target[::stride, ::stride]
    h, w = sub.shape[:2]
    return _Level(
        source_points=np.ascontiguousarray(src[valid].T),
        source_normals=np.ascontiguousarray(source_normals[::stride, ::stride].reshape(-1, 3)[valid].T),
        target=np.ascontiguousarray(sub).reshape(h * w, 8),
        width=w,
        height=h,
        k=_intrinsic_matrix(intrinsics, stride=stride),
    )


def _target_maps(target_vertices, target_normals, intrinsics, options, noise_scale) -> np.ndarray:
    """(H, W, 8) float32: the model's vertex and normal per pixel, its expected noise and least normal cosine (NaN = none).

    A pixel's eight values are adjacent (32 bytes), so the ICP's gather of a pair reads one cache line.
    """
    h, w = target_vertices.shape[:2]
    target = np.empty((h, w, 8), dtype=np.float32)
    target[..., :3] = target_vertices
    target[..., 3:6] = target_normals
    sigma, least_cos = target_noise(target_vertices.reshape(-1, 3), target_normals.reshape(-1, 3), *options.noise.terms(), float(noise_scale),
                                    _MODEL_SIGMA_VOXELS * options.voxel_m, float(np.cos(np.radians(_MAX_NORMAL_ANGLE_DEG))),
                                    _NORMAL_SIGMA_FACTOR * intrinsics.fx_px)
    target[..., 6] = sigma.reshape(h, w)
    target[..., 7] = least_cos.reshape(h, w)
    return target


def _track(
    source_vertices: np.ndarray,
    target_vertices: np.ndarray,
    target_normals: np.ndarray,
    intrinsics: CameraIntrinsics,
    options: FusionOptions,
    noise_scale: float,
    level_times: list[float],
) -> tuple[np.ndarray, float, float, int, float]:
    """Noise-aware point-to-plane ICP of a frame against the model's ray-cast maps, coarse to fine.

    Gauss-Newton on sum w rho(r / sigma), r = (T p - q) . n over the pairs of projective association
    (``_fusion_kernels.icp_pass``: a source point pairs with the target pixel it projects to,
    if the two are within the larger of ``depth_outlier_trunc_m`` and 5 sigma and their normals agree
    within the larger of 45 degrees and three times the normals' own noise), sigma the sensor's expected
    noise at the point's depth and incidence (``options.noise`` times ``noise_scale``, with a quarter voxel, the
    model's own error, in quadrature), rho the Huber
    loss at ``huber_k`` sigma; T <- exp(xi) T from the identity (the previous pose). Level k (from the
    finest) takes every 2^k-th pixel of all maps with the intrinsics divided accordingly.

    Parameters
    ----------
    source_vertices : (H, W, 3) float32, the new frame's vertex map in its optical frame, NaN = no data.
    target_vertices, target_normals : (H, W, 3) float32, the model ray cast from the previous pose,
        in the previous optical frame, NaN = no surface.
    level_times : the seconds of each level are added to it (coarsest first).

    Returns
    -------
    target_from_source : (4, 4) float64, the new frame in the previous camera frame (``prev_from_frame``).
    rmse_m : RMS point-to-plane residual of the pairs at the last iteration (before its update).
    fitness : pairs / valid source pixels at that iteration.
    pairs : number of pairs at that iteration.
    residual_sigmas : RMS of the residuals over their expected noise (each clipped at 5) at that iteration.
    """
    source_normals = _normal_map(source_vertices, intrinsics.fx_px)
    target = _target_maps(target_vertices, target_normals, intrinsics, options, noise_scale)
    target_from_source = np.eye(4)
    rmse, fitness, pairs, ratio = float("nan"), 0.0, 0, float("nan")
    n_levels = len(options.icp_iterations)
    for slot, (level_index, iterations) in enumerate(zip(range(n_levels - 1, -1, -1), options.icp_iterations)):
        t0 = time.perf_counter()
        level = _make_level(source_vertices, source_normals, target, intrinsics, 2**level_index)
        k = level.k
        try:
            for _ in range(int(iterations)):
                hessian, gradient, pairs, sum_r2, sum_u2 = icp_pass(
                    target_from_source[:3, :3], target_from_source[:3, 3], level.source_points, level.source_normals, level.target,
                    level.width, level.height, k[0, 0], k[1, 1], k[0, 2], k[1, 2], float(options.depth_outlier_trunc_m), _PAIR_SIGMAS,
                    float(options.huber_k))
                fitness = pairs / max(level.source_points.shape[1], 1)
                if pairs < _MIN_ICP_PAIRS:
                    return target_from_source, float("nan"), fitness, pairs, float("nan")
                rmse = float(np.sqrt(sum_r2 / pairs))
                ratio = float(np.sqrt(sum_u2 / pairs))
                try:
                    xi = np.linalg.solve(hessian, -gradient)
                except np.linalg.LinAlgError:
                    return target_from_source, rmse, 0.0, 0, ratio
                target_from_source = _exp_se3(xi) @ target_from_source
                if np.linalg.norm(xi[:3]) < _CONVERGED_RAD and np.linalg.norm(xi[3:]) < _CONVERGED_M:
                    break
        finally:
            level_times[slot] += time.perf_counter() - t0
    return target_from_source, rmse, fitness, pairs, ratio


def _despeckle(depth: np.ndarray, threshold_m: np.ndarray | float) -> np.ndarray:
    """Drop pixels farther than ``threshold_m`` (a scalar or one per pixel) from their 5x5 median (no-data pixels count as 0).

    The median is ``scipy.ndimage.median_filter(depth, size=5, mode="nearest")``'s, compared without being formed:
    it lies above d + t exactly when 13 of the 25 window values do, below d - t exactly when 13 do
    (``_fusion_kernels.despeckle``; a test checks it against scipy's median).
    """
    threshold = np.ascontiguousarray(np.broadcast_to(np.asarray(threshold_m, dtype=np.float32), depth.shape))
    return despeckle(np.ascontiguousarray(depth, dtype=np.float32), threshold)


def _despeckle_threshold(depth: np.ndarray, options: FusionOptions, noise_scale: float) -> np.ndarray:
    """(H, W) float32 despeckle threshold: the larger of ``despeckle_m`` and 4 expected noise sigmas at each depth."""
    sigma = options.noise.sigma_m(depth, noise_scale).astype(np.float32)
    return np.fmax(np.float32(options.despeckle_m), np.float32(_DESPECKLE_SIGMAS) * sigma)


#: Second differences beyond this quantile are left out of the noise estimate (edges, flying pixels), and the
#: mean square of the rest is divided by what that cut leaves of a Gaussian's: E[x^2 | x^2 < q] for chi^2(1) at q = 0.98.
_NOISE_TRIM_QUANTILE = 0.98
_NOISE_TRIM_FACTOR = 0.8735


def estimate_noise_scale(depth_m: np.ndarray, noise: DepthNoise = DepthNoise()) -> float:
    """How many times ``noise`` the depth image's own noise is, from its second differences.

    Along rows and columns, e = z[i-1] - 2 z[i] + z[i+1] over three valid pixels: on a plane it is noise
    alone (the curvature of z along a row of a plane is far below the noise here) and for independent
    pixels Var e = 6 sigma^2. The estimate is sqrt(mean(e^2 / (6 sigma^2))) over the pairs below the
    98th percentile (edges, flying pixels and creases lie above it), corrected for the cut. Quantisation
    is part of ``noise`` (``quantum_per_m``), so a quiet sensor with coarse steps is estimated as such.

    Parameters
    ----------
    depth_m : (H, W) float array, metres, 0 where there is no data.
    noise : the expected noise's shape.

    Returns
    -------
    float
        The scale (1: the image is as noisy as ``noise`` says); 1 if fewer than 1000 pixel triples are valid.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    ratios = []
    for e, centre, ok in (
        (z[:, :-2] - 2 * z[:, 1:-1] + z[:, 2:], z[:, 1:-1], (z[:, :-2] > 0) & (z[:, 1:-1] > 0) & (z[:, 2:] > 0)),
        (z[:-2] - 2 * z[1:-1] + z[2:], z[1:-1], (z[:-2] > 0) & (z[1:-1] > 0) & (z[2:] > 0)),
    ):
        sigma = noise.sigma_m(centre[ok])
        ratios.append(e[ok] ** 2 / (6.0 * sigma**2))
    r = np.concatenate(ratios)
    if len(r) < 1000:
        return 1.0
    cut = np.quantile(r, _NOISE_TRIM_QUANTILE)
    kept = r[r <= cut]
    return float(np.sqrt(np.mean(kept) / _NOISE_TRIM_FACTOR))


def _quiet_first_frame(depth: np.ndarray, options: FusionOptions) -> np.ndarray:
    """The first frame as its noise is estimated from: despeckled at the datasheet's noise (the scan's noise is not known yet)."""
    return _despeckle(depth, _despeckle_threshold(depth, options, 1.0)) if options.despeckle_m > 0 else depth


def first_frame_noise_scale(depth_m: np.ndarray, intrinsics: CameraIntrinsics, options: FusionOptions = FusionOptions()) -> float:
    """The noise scale a scan's fusion will estimate from its first frame (:func:`fuse_depth_frames`), before it is fused.

    The same checks, despeckling and estimate (:func:`estimate_noise_scale` against ``options.noise``) as the fusion's own,
    so that a scan can decide its length from its first frame (``sim.twin.capture.ScanOptions.noisy_frames``) on the value
    its fusion then uses.

    Raises
    ------
    FusionError
        The frame has no valid depth.
    ValueError
        The frame is not a float image of ``intrinsics``' size.
    """
    depth = _check_depth(0, depth_m, intrinsics, options.depth_max_m)
    if not np.any(depth > 0):
        raise FusionError(f"depth frame 0 has no valid depth in [{_DEPTH_MIN_M}, {options.depth_max_m}] m; the first frame defines the scan's frame")
    return estimate_noise_scale(_quiet_first_frame(depth, options), options.noise)


def fuse_depth_frames(
    depth_frames_m: Sequence[np.ndarray],
    intrinsics: CameraIntrinsics,
    *,
    options: FusionOptions = FusionOptions(),
    progress: Callable[[int, int], None] | None = None,
) -> FusionResult:
    """Fuse a sequence of depth frames by KinectFusion: frame-to-model ICP tracking and TSDF integration.

    Parameters
    ----------
    depth_frames_m : F >= 1 depth images, each (H, W) float32 or float64, z in metres along the
        optical axis, 0 (or non-finite) where there is no data. Frame 0 defines the output frame.
    intrinsics : ``sim.sensors.camera.CameraIntrinsics`` of the depth camera, (H, W) = (height_px, width_px),
        pixel centres at integer coordinates.
    options : volume and tracking parameters.
    progress : called as ``progress(i, F)`` after frame i has been integrated (or dropped).

    Returns
    -------
    FusionResult
        Surface points and normals in the first frame's optical frame (x right, y down, z forward),
        the estimated ``first_from_frame`` poses, per-frame ICP statistics, the dropped frames with
        their reasons, the estimated noise scale, and timings.

    Raises
    ------
    ValueError
        If there are no frames, or a frame has the wrong shape or dtype.
    TrackingLostError
        If more than ``options.max_dropped_share`` of the frames were dropped. A frame is dropped when
        it has no valid depth, or when its ICP finds fewer than 100 pairs, pairs for fewer than 5 % of
        its valid pixels, residuals more than ``max_residual_sigmas`` times their expected noise, or a
        step beyond ``max_step_rad`` / ``max_step_m``.
    FusionError
        If the first frame has no valid depth, or the volume holds no surface at the end.

    Notes
    -----
    Depths below 0.1 m or beyond ``options.depth_max_m`` count as no data. Each frame is tracked
    from the last tracked frame's pose (no motion model), against the voxels observed at least
    min(n, 3) times (n the frames integrated so far); the surface is extracted from the voxels
    observed at least min(n, 3) times. The grid's allocation is included in the timings.
    """
    return _fuse(depth_frames_m, intrinsics, options=options, progress=progress, known_first_from_frame=None)


def fuse_at_known_poses(
    depth_frames_m: Sequence[np.ndarray],
    intrinsics: CameraIntrinsics,
    first_from_frame: np.ndarray,
    *,
    options: FusionOptions = FusionOptions(),
) -> FusionResult:
    """Integrate the frames at given poses, without tracking.

    Only for error studies that separate KinectFusion's tracking drift from the sensor's noise:
    the twin knows the true poses, a real scan never does. ``first_from_frame`` is (F, 4, 4).
    """
    poses = np.asarray(first_from_frame, float)
    if poses.shape != (len(depth_frames_m), 4, 4):
        raise ValueError(f"first_from_frame must have shape ({len(depth_frames_m)}, 4, 4); got {poses.shape}")
    return _fuse(depth_frames_m, intrinsics, options=options, progress=None, known_first_from_frame=poses)


def _integrate(grid, depth, smooth, frame_from_first, intrinsics, options, trunc_voxels, sdf_trunc_m) -> None:
    """Integrate one frame: Open3D finds and activates the frame's blocks (within the truncation of its depths), the
    compiled ``_fusion_kernels.integrate`` updates their voxels in the grid's own buffers (Open3D's ``integrate`` on
    the 4x upsampled depth took 50 to 90 ms a frame here; the kernel reads the sub-pixels from the original depth)."""
    block_coords = grid.compute_unique_block_coordinates(
        o3d.t.geometry.Image(_O3C.Tensor.from_numpy(depth)), _O3C.Tensor(_intrinsic_matrix(intrinsics)), _O3C.Tensor(frame_from_first),
        1.0, options.depth_max_m, trunc_voxels)
    hashmap = grid.hashmap()
    fresh, activated = hashmap.activate(block_coords)
    buffers, _ = hashmap.find(block_coords)  # every coordinate was just activated
    tsdf = grid.attribute("tsdf").numpy().reshape(-1)  # after activating: the buffers may have grown
    weight = grid.attribute("weight").numpy().reshape(-1)
    new = fresh.to(_O3C.int64).numpy()[activated.numpy()]
    clear_blocks(new, int(options.block_resolution), tsdf, weight)
    buffers = buffers.to(_O3C.int64).numpy()
    integrate(depth, smooth, _UPSAMPLE, block_coords.numpy(), buffers, int(options.block_resolution), float(options.voxel_m), frame_from_first,
              float(intrinsics.fx_px), float(intrinsics.fy_px), float(intrinsics.cx_px), float(intrinsics.cy_px), float(sdf_trunc_m),
              float(options.depth_max_m), tsdf, weight)


#: The stages of a scan whose seconds ``FusionResult.timings_s`` sums (besides ``icp_levels_s``): the grid's allocation, the
#: depth checks, the noise estimate (first frame), despeckling, the model's seeding ray cast (0 when seeded by the last
#: frame's depth), its refinement, its normals, the new frame's back-projection to a vertex map, the tracking (the new frame's normals, the target maps and the ICP), the
#: sub-pixel cells for the integration, the integration, and the final extraction.
STAGE_NAMES = ("allocation_s", "check_s", "noise_s", "despeckle_s", "raycast_s", "refine_s", "normals_s", "backproject_s", "tracking_s", "cells_s",
               "integration_s", "extraction_s")


def _fuse(depth_frames_m, intrinsics, *, options, progress, known_first_from_frame) -> FusionResult:
    frames = list(depth_frames_m)
    if not frames:
        raise ValueError("depth_frames_m is empty; need at least one (H, W) depth frame")
    n_frames = len(frames)
    t_start = time.perf_counter()
    timings: dict = {name: 0.0 for name in STAGE_NAMES}
    level_times = [0.0] * len(options.icp_iterations)

    grid = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(_O3C.float32, _O3C.float32),
        attr_channels=((1), (1)),
        voxel_size=float(options.voxel_m),
        block_resolution=int(options.block_resolution),
        block_count=int(options.block_count),
        device=_O3C.Device("CPU:0"),
    )
    timings["allocation_s"] = time.perf_counter() - t_start
    rays = _pixel_rays(intrinsics)

    first_from_frame = np.full((n_frames, 4, 4), np.nan)
    first_from_frame[0] = np.eye(4)
    rmse = np.zeros(n_frames)
    fitness = np.zeros(n_frames)
    fitness[0] = 1.0
    dropped: list[tuple[int, str]] = []
    last, last_depth = 0, None  # the last frame tracked and integrated: the next one is tracked from its pose, seeded by its depth
    noise_scale, sdf_trunc_m, trunc_voxels = 1.0, options.trunc_voxels * options.voxel_m, options.trunc_voxels

    def drop(i: int, why: str) -> None:
        dropped.append((i, why))
        if len(dropped) > options.max_dropped_share * n_frames:
            raise TrackingLostError(dropped, n_frames, options.max_dropped_share)
        if progress is not None:
            progress(i, n_frames)

    for i, raw in enumerate(frames):
        t0 = time.perf_counter()
        depth = _check_depth(i, raw, intrinsics, options.depth_max_m)
        timings["check_s"] += time.perf_counter() - t0
        if i == 0:
            if not np.any(depth > 0):
                raise FusionError(f"depth frame 0 has no valid depth in [{_DEPTH_MIN_M}, {options.depth_max_m}] m; the first frame defines the scan's frame")
            # The noise's size, and from it the truncation, from the first frame (despeckled at the datasheet's size first).
            t0 = time.perf_counter()
            quiet = _quiet_first_frame(depth, options)
            noise_scale = estimate_noise_scale(quiet, options.noise)
            median_z = float(np.median(quiet[quiet > 0])) if np.any(quiet > 0) else float(np.median(depth[depth > 0]))
            sdf_trunc_m = max(options.trunc_voxels * options.voxel_m, _TRUNC_SIGMAS * float(options.noise.sigma_m(median_z, noise_scale)))
            trunc_voxels = sdf_trunc_m / options.voxel_m
            timings["noise_s"] += time.perf_counter() - t0
        if options.despeckle_m > 0:
            t0 = time.perf_counter()
            depth = _despeckle(depth, _despeckle_threshold(depth, options, noise_scale))
            timings["despeckle_s"] += time.perf_counter() - t0
        if i > 0 and not np.any(depth > 0):
            drop(i, f"no valid depth in [{_DEPTH_MIN_M}, {options.depth_max_m}] m")
            continue
        if i > 0 and known_first_from_frame is not None:
            first_from_frame[i] = np.asarray(known_first_from_frame[i], float)
        elif i > 0:
            tracked_so_far = i - len(dropped)
            model_vertices, model_normals = _ray_cast_model(
                grid, first_from_frame[last], intrinsics, rays, options=options, weight_threshold=min(float(tracked_so_far), _WEIGHT_THRESHOLD),
                trunc_voxels=trunc_voxels, timings=timings, seed_depth_m=last_depth,
            )
            t1 = time.perf_counter()
            source_vertices = _vertex_map(depth, rays)
            t2 = time.perf_counter()
            prev_from_frame, rmse[i], fitness[i], pairs, ratio = _track(source_vertices, model_vertices, model_normals, intrinsics, options,
                                                                        noise_scale, level_times)
            timings["backproject_s"] += t2 - t1
            timings["tracking_s"] += time.perf_counter() - t2
            step_rad = rotation_angle_rad(prev_from_frame[:3, :3])
            step_m = float(np.linalg.norm(prev_from_frame[:3, 3]))
            if pairs < _MIN_ICP_PAIRS or not fitness[i] >= _MIN_TRACKING_FITNESS:
                drop(i, f"ICP fitness {fitness[i]:.3f} with {pairs} pairs; needed {_MIN_TRACKING_FITNESS} and {_MIN_ICP_PAIRS}")
                continue
            if not ratio <= options.max_residual_sigmas:
                drop(i, f"ICP residuals {ratio:.2f} times their expected noise; at most {options.max_residual_sigmas}")
                continue
            if step_rad > options.max_step_rad or step_m > options.max_step_m:
                drop(i, f"ICP moved the camera {np.degrees(step_rad):.1f} deg and {step_m * 1e3:.0f} mm from frame {last}; "
                        f"at most {np.degrees(options.max_step_rad):.0f} deg and {options.max_step_m * 1e3:.0f} mm")
                continue
            first_from_frame[i] = first_from_frame[last] @ prev_from_frame
        t0 = time.perf_counter()
        frame_from_first = np.linalg.inv(first_from_frame[i])
        smooth = smooth_cells(depth, np.float32(sdf_trunc_m))
        t1 = time.perf_counter()
        _integrate(grid, depth, smooth, frame_from_first, intrinsics, options, trunc_voxels, sdf_trunc_m)
        timings["cells_s"] += t1 - t0
        timings["integration_s"] += time.perf_counter() - t1
        last, last_depth = i, depth
        if progress is not None:
            progress(i, n_frames)

    t0 = time.perf_counter()
    # extract_point_cloud keeps voxels with weight > threshold (strict); ray_cast those with >=.
    no_surface = "the fused volume has no surface point; are the depth frames empty or beyond depth_max_m?"
    integrated = n_frames - len(dropped)
    try:
        cloud = grid.extract_point_cloud(weight_threshold=min(float(integrated), _WEIGHT_THRESHOLD) - 0.5)
    except RuntimeError as error:  # Open3D 0.20 raises (on an empty colour tensor) when nothing is found
        raise FusionError(no_surface) from error
    if "positions" not in cloud.point or len(cloud.point.positions) == 0:
        raise FusionError(no_surface)
    points = cloud.point.positions.numpy().astype(np.float64)
    normals = cloud.point.normals.numpy().astype(np.float64)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)  # Open3D's are unit to 3e-5 only
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    points, normals = points[order], normals[order]
    timings["extraction_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    timings["per_frame_s"] = timings["total_s"] / n_frames
    timings["icp_levels_s"] = level_times
    return FusionResult(
        points_camera=points,
        normals_camera=normals,
        first_from_frame_estimated=first_from_frame,
        tracking_rmse_m=rmse,
        tracking_fitness=fitness,
        timings_s=timings,
        dropped=tuple(dropped),
        noise_scale=float(noise_scale),
        sdf_trunc_m=float(sdf_trunc_m),
    )
