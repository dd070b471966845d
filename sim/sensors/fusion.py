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
Open3D (``o3d.t.geometry.VoxelBlockGrid``) holds the TSDF and does the
integration (``integrate``), the ray casting (``ray_cast``) and the surface
extraction (``extract_point_cloud``). This module runs the loop and the ICP,
and works around behaviours of Open3D 0.20's kernels that otherwise cost
millimetres at 0.9 m with 2 mm voxels (a voxel about as large as a Kinect
pixel's footprint there):

- ``integrate`` associates a voxel with pixel ``int(u)`` (truncation), not the
  nearest pixel, and does not interpolate the depth. The first shifts the
  surface by half a pixel (a single noise-free frame is fused 0.7 mm off the
  true surface, median). The second makes the TSDF of a slanted surface a
  staircase of flat pixel footprints, whose gradient leans 4 degrees towards
  the camera. Both are fixed by integrating the depth upsampled 4 times
  (bilinear within surfaces, nearest across depth jumps; ``_upsample_depth``)
  with intrinsics whose principal point carries the +0.5 that turns ``int``
  into the nearest sub-pixel (``_integration_matrix``).
- ``ray_cast`` marches with the TSDF of the voxel *below* each sample (floor,
  no interpolation), so its depth lies 1 to 2 mm (median; up to 7 mm) in front
  of the model surface. Each ray-cast depth is refined here on the trilinearly
  interpolated TSDF (a Newton and a secant step along the ray;
  ``_VoxelSampler`` reads the grid's buffers directly).
- The TSDF gradient (``ray_cast``'s ``normal``) is biased while the model holds
  one or a few noisy frames (8 degrees towards the camera with 2 mm noise), so
  the model's normals are computed from its refined vertex map instead
  (``_normal_map``), as are the new frame's.

Why the ICP is not Open3D's odometry
------------------------------------
``o3d.t.pipelines.odometry.compute_odometry_result_point_to_plane`` is one
Gauss-Newton step of exactly this projective point-to-plane ICP, and once the
model is corrected as above it tracks the test scenes as well (drift within
0.05 mm of this module's) and five to seven times faster. But it is not
reproducible: it sums its float32 normal equations in an OpenMP reduction,
and 20 identical calls here returned 14 to 20 different transforms, up to
1e-5 (m, rad) apart, even with OMP_NUM_THREADS=1. It also rejects pairs on the point-to-plane residual only
(no normal test), and its ``inlier_rmse`` is the mean Huber loss, not an RMSE.
The ICP here is the same algorithm in numpy, with the paper's pair tests
(point distance below ``depth_outlier_trunc_m``, normals within 45 degrees),
an iteratively reweighted Huber loss (``huber_delta_m``) and the normal
equations summed in float64.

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

Memory: Open3D allocates ``block_count`` blocks up front and grows the map if
a frame needs more (growing keeps every voxel: the fused points are the same).
A block of 16^3 voxels with float32 tsdf and weight takes 32 kB; the default
4096 blocks (128 MB) hold the twin's 24-frame scan (about 2000 blocks) without
growing. (40 000 blocks, the earlier default, took 1.3 GB and 0.5-1.3 s to allocate.)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from calib import rotation_angle_rad
from calib import o3d

from .camera import CameraIntrinsics

__all__ = ["FusionOptions", "FusionResult", "FusionError", "TrackingLostError", "fuse_depth_frames", "fuse_at_known_poses"]

_O3C = o3d.core

# A voxel is ray cast and extracted once it has this many observations, capped by the
# number of frames integrated so far (as Open3D's SLAM model does).
_WEIGHT_THRESHOLD = 3.0
# Integration upsamples the depth by this factor (bilinear within surfaces).
_UPSAMPLE = 4
# KinectFusion's normal-compatibility test of ICP pairs.
_MAX_NORMAL_ANGLE_DEG = 45.0
# Normals of the vertex maps (the new frame's and the model's): see _normal_map.
_NORMAL_STEP_PX = 2
_NORMAL_WINDOW_PX = 5
_MAX_SURFACE_SLOPE = 3.7  # tan(75 deg)
# A pyramid level stops when the Gauss-Newton step is below both of these.
_CONVERGED_RAD = 1e-7
_CONVERGED_M = 1e-7
# Tracking is lost with fewer ICP pairs than this, or a smaller fitness.
_MIN_ICP_PAIRS = 100
_MIN_TRACKING_FITNESS = 0.05
# A refined ray-cast vertex is kept if the TSDF after the first Newton step is within
# this many voxels of zero (the secant step that follows is then accurate).
_REFINE_TOLERANCE_VOXELS = 1.0
# Depths below this are ignored (and the ray cast starts here).
_DEPTH_MIN_M = 0.1


class FusionError(RuntimeError):
    """The frames cannot be fused (a frame without depth, no surface in the volume)."""


class TrackingLostError(FusionError):
    """Frame-to-model ICP found too few correspondences for a frame."""

    def __init__(self, message: str, *, frame: int, fitness: float, pairs: int):
        super().__init__(
            f"{message} (frame {frame}: ICP fitness {fitness:.3f} with {pairs} pairs; "
            f"needed {_MIN_TRACKING_FITNESS} and {_MIN_ICP_PAIRS})"
        )
        self.frame = frame
        self.fitness = fitness
        self.pairs = pairs


@dataclass(frozen=True)
class FusionOptions:
    """Parameters of the TSDF volume and of the frame-to-model tracking.

    Attributes
    ----------
    voxel_m : TSDF voxel edge, metres.
    trunc_voxels : truncation distance of the TSDF in voxels (sdf_trunc = trunc_voxels * voxel_m).
        Also the depth jump, in the same units, beyond which integration stops interpolating depth.
    block_resolution : voxels per block edge of the sparse grid.
    block_count : blocks allocated up front (block_count * block_resolution^3 * 8 bytes); Open3D
        grows the map if a frame needs more.
    depth_max_m : depths beyond this (z, metres) are ignored, for tracking and integration.
    icp_iterations : Gauss-Newton iterations per pyramid level, coarsest level first. There are
        ``len(icp_iterations)`` levels; level k from the finest (k = 0) takes every 2^k-th pixel
        of the full-resolution maps, so the last entry runs at full resolution. One entry gives
        single-level ICP at full resolution. A level stops early when a step is below 1e-7
        (radians and metres).
    depth_outlier_trunc_m : ICP pairs farther apart than this (3-D distance, metres) are rejected.
    huber_delta_m : Huber parameter of the ICP loss on the point-to-plane residual, metres.
    despeckle_m : a pixel whose depth differs from its 5x5 median by more than this is dropped
        before tracking and integration (0 turns it off). KinectFusion filters the raw depth
        (bilaterally) for the same reason: flying pixels at depth jumps, and the jittered edge
        pixels of lateral noise, otherwise pair with the wrong surfaces and drag the pose. Measured
        on the twin's Kinect scan (16 frames): 29 mm of drift without it, with random noise only.
    """

    voxel_m: float = 0.002
    trunc_voxels: float = 4.0
    block_resolution: int = 16
    block_count: int = 4096
    depth_max_m: float = 1.6
    icp_iterations: tuple[int, ...] = (10, 6, 3)
    depth_outlier_trunc_m: float = 0.05
    huber_delta_m: float = 0.01
    despeckle_m: float = 0.015

    def __post_init__(self) -> None:
        if not self.voxel_m > 0:
            raise ValueError(f"voxel_m must be > 0, got {self.voxel_m}")
        if not self.trunc_voxels >= 1:
            raise ValueError(f"trunc_voxels must be >= 1, got {self.trunc_voxels}")
        if self.block_resolution < 1 or self.block_count < 1:
            raise ValueError(f"block_resolution and block_count must be >= 1, got {self.block_resolution} and {self.block_count}")
        if not self.depth_max_m > _DEPTH_MIN_M:
            raise ValueError(f"depth_max_m must be > {_DEPTH_MIN_M} m, got {self.depth_max_m}")
        if len(self.icp_iterations) < 1 or any(int(n) < 1 for n in self.icp_iterations):
            raise ValueError(f"icp_iterations must be one or more positive counts, got {self.icp_iterations}")
        if not (self.depth_outlier_trunc_m > 0 and self.huber_delta_m > 0):
            raise ValueError(f"depth_outlier_trunc_m and huber_delta_m must be > 0, got {self.depth_outlier_trunc_m} and {self.huber_delta_m}")


@dataclass(frozen=True, eq=False)
class FusionResult:
    """Output of :func:`fuse_depth_frames`.

    Attributes
    ----------
    points_camera : (N, 3) float array, metres, optical frame of the first frame (x right, y down,
        z forward). The TSDF's zero crossings, sorted by x, then y, then z.
    normals_camera : (N, 3) float array, unit normals (TSDF gradient, pointing to free space), same frame.
    first_from_frame_estimated : (F, 4, 4) float array, estimated pose of each frame's optical frame
        in the first frame's, by frame-to-model ICP; ``[0]`` is the identity. Metres.
    tracking_rmse_m : (F,) float array, metres, RMS point-to-plane residual of the ICP pairs at the
        last iteration (full resolution, before its update) of each frame; 0 for frame 0.
    tracking_fitness : (F,) float array, fraction of the frame's valid pixels that paired at that
        iteration; 1 for frame 0.
    timings_s : dict of seconds: ``per_frame_s`` (``total_s`` / F), ``total_s`` (including the grid
        allocation), and the totals ``allocation_s``, ``raycast_s``, ``tracking_s``,
        ``integration_s``, ``extraction_s``.
    """

    points_camera: np.ndarray
    normals_camera: np.ndarray
    first_from_frame_estimated: np.ndarray
    tracking_rmse_m: np.ndarray
    tracking_fitness: np.ndarray
    timings_s: dict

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
            ``rotation_rad`` (F,) angle of ``R_estimated^T R_true``, radians; and their maxima
            ``max_translation_m`` and ``max_rotation_rad`` (floats).
        """
        true = np.asarray(first_from_frame_true, dtype=float)
        estimated = self.first_from_frame_estimated
        if true.shape != estimated.shape:
            raise ValueError(f"first_from_frame_true has shape {true.shape}; expected {estimated.shape} (one 4x4 pose per frame)")
        translation = np.linalg.norm(estimated[:, :3, 3] - true[:, :3, 3], axis=1)
        relative = np.einsum("fji,fjk->fik", estimated[:, :3, :3], true[:, :3, :3])
        rotation = np.array([rotation_angle_rad(r) for r in relative])
        return {
            "translation_m": translation,
            "rotation_rad": rotation,
            "max_translation_m": float(translation.max()),
            "max_rotation_rad": float(rotation.max()),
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
    ``jump_m``; otherwise it keeps its parent's value (0 stays 0).

    Parameters
    ----------
    depth : (H, W) float32, metres, 0 = no data.

    Returns
    -------
    (H * factor, W * factor) float32 array, metres, 0 = no data.
    """
    if factor == 1:
        return depth
    h, w = depth.shape
    image = o3d.t.geometry.Image(_O3C.Tensor(depth))
    linear = image.resize(float(factor), o3d.t.geometry.InterpType.Linear).as_tensor().numpy()[..., 0]
    nearest = image.resize(float(factor), o3d.t.geometry.InterpType.Nearest).as_tensor().numpy()[..., 0]
    # Cell (y, x) = pixels (y..y+1, x..x+1): valid and without a jump.
    d00, d01, d10, d11 = depth[:-1, :-1], depth[:-1, 1:], depth[1:, :-1], depth[1:, 1:]
    lo = np.minimum(np.minimum(d00, d01), np.minimum(d10, d11))
    hi = np.maximum(np.maximum(d00, d01), np.maximum(d10, d11))
    smooth_cell = (lo > 0) & (hi - lo < jump_m)

    def cells_per_sub_pixel(n: int) -> np.ndarray:
        """How many sub-pixels fall in each cell: the cell of sub-pixel j never decreases with j."""
        x = (np.arange(n * factor) + 0.5) / factor - 0.5
        return np.bincount(np.clip(np.floor(x).astype(np.int64), 0, n - 2), minlength=n - 1)

    smooth = np.repeat(np.repeat(smooth_cell, cells_per_sub_pixel(h), axis=0), cells_per_sub_pixel(w), axis=1)
    out = np.array(nearest, copy=True)
    np.copyto(out, linear, where=smooth)
    return out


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
    vertices = rays * depth[..., None]
    vertices[depth <= 0] = np.nan
    return vertices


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
    from scipy.ndimage import uniform_filter

    k = _NORMAL_STEP_PX
    h, w = vertices.shape[:2]
    x, y, z = vertices[..., 0], vertices[..., 1], vertices[..., 2]
    inner = (slice(k, h - k), slice(k, w - k))

    def differences(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c[k : h - k, 2 * k :] - c[k : h - k, : w - 2 * k], c[2 * k :, k : w - k] - c[: h - 2 * k, k : w - k]

    (ux, vx), (uy, vy), (uz, vz) = differences(x), differences(y), differences(z)
    with np.errstate(invalid="ignore"):
        limit = np.float32(2 * k * _MAX_SURFACE_SLOPE / focal_px) * z[inner]
        ok = (np.abs(uz) < limit) & (np.abs(vz) < limit)
    m = _NORMAL_WINDOW_PX
    summed = []
    for component in (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx):
        full = np.zeros((h, w), dtype=np.float32)
        full[inner] = np.where(ok, component, np.float32(0.0))
        summed.append(uniform_filter(full, size=m, mode="constant"))
    support = np.zeros((h, w), dtype=np.float32)
    support[inner] = ok
    support = uniform_filter(support, size=m, mode="constant")
    nx, ny, nz = summed
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.float32(1.0) / np.sqrt(nx * nx + ny * ny + nz * nz)
        scale = np.where(nx * x + ny * y + nz * z > 0, -scale, scale)  # towards the camera
    scale[~((support >= 0.5) & np.isfinite(z))] = np.nan
    return np.stack([nx * scale, ny * scale, nz * scale], axis=-1)


class _VoxelSampler:
    """Trilinear samples of the TSDF at arbitrary points, from the grid's buffers (no copy).

    Voxel (x, y, z) sits at (x, y, z) * voxel_m in the first frame; its block is (x, y, z) //
    block_resolution and its value is at ``buffer * res^3 + (z_local * res + y_local) * res +
    x_local`` of the attribute buffers (Open3D's layout). Blocks are found through a dense
    table over the bounding box of the active blocks, rebuilt per frame.
    """

    def __init__(self, grid, options: FusionOptions):
        hashmap = grid.hashmap()
        buffers = hashmap.active_buf_indices().to(_O3C.int64).numpy()
        keys = hashmap.key_tensor().numpy()[buffers].astype(np.int64)
        # One empty block of margin on each side: coordinates are clipped into it.
        self.low = keys.min(axis=0) - 1
        self.shape = keys.max(axis=0) - self.low + 2
        table = np.full(self.shape, -1, dtype=np.int64)
        table[tuple((keys - self.low).T)] = buffers
        self.table = table.reshape(-1)
        self.res = int(options.block_resolution)
        self.tsdf = grid.attribute("tsdf").numpy().reshape(-1)
        self.weight = grid.attribute("weight").numpy().reshape(-1)

    def _buffer(self, block: np.ndarray) -> np.ndarray:
        """Buffer index of (3, M) block coordinates, -1 where the block is not allocated."""
        x = np.clip(block[0] - self.low[0], 0, self.shape[0] - 1)
        y = np.clip(block[1] - self.low[1], 0, self.shape[1] - 1)
        z = np.clip(block[2] - self.low[2], 0, self.shape[2] - 1)
        return np.take(self.table, (x * self.shape[1] + y) * self.shape[2] + z)

    def _split(self, voxel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(block, local) coordinates of integer voxel coordinates (floor division)."""
        res = self.res
        if res & (res - 1) == 0:  # a power of two: shifts are floor divisions, and much faster
            shift = res.bit_length() - 1
            return voxel >> shift, voxel & (res - 1)
        block = voxel // res
        return block, voxel - block * res

    def sample(self, points_voxel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TSDF (normalised by sdf_trunc) at (3, M) points in voxel units; and whether all 8 voxels are observed."""
        res = self.res
        base = np.floor(points_voxel)
        frac = (points_voxel - base).astype(np.float32)
        base = base.astype(np.int64)
        block, local = self._split(base)
        buffer = self._buffer(block)
        linear = ((buffer * res + local[2]) * res + local[1]) * res + local[0]
        linear[buffer < 0] = -1
        # Cells with a corner in the next block (local index res - 1 on some axis) look their
        # corners up one by one; the others add the corner offset to the base voxel's index.
        last = res - 1
        crossing = np.nonzero((local[0] == last) | (local[1] == last) | (local[2] == last))[0]
        base_crossing = base[:, crossing]
        corners = np.empty((8, points_voxel.shape[1]), dtype=np.int64)
        for k in range(8):
            offset = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
            corners[k] = np.where(linear >= 0, linear + ((offset[2] * res + offset[1]) * res + offset[0]), -1)
            if len(crossing):
                b, lc = self._split(base_crossing + offset[:, None])
                lb = self._buffer(b)
                corners[k, crossing] = np.where(lb >= 0, ((lb * res + lc[2]) * res + lc[1]) * res + lc[0], -1)
        observed = np.all(corners >= 0, axis=0)
        corners[:, ~observed] = 0
        observed &= np.all(np.take(self.weight, corners) > 0, axis=0)
        v = np.take(self.tsdf, corners)
        fx, fy, fz = frac
        gx, gy, gz = 1 - fx, 1 - fy, 1 - fz
        value = (
            gz * (gy * (gx * v[0] + fx * v[1]) + fy * (gx * v[2] + fx * v[3]))
            + fz * (gy * (gx * v[4] + fx * v[5]) + fy * (gx * v[6] + fx * v[7]))
        )
        return value, observed


def _ray_cast_model(
    grid,
    first_from_camera: np.ndarray,
    intrinsics: CameraIntrinsics,
    rays: np.ndarray,
    *,
    options: FusionOptions,
    weight_threshold: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex and normal maps of the model seen from ``first_from_camera``, in that camera's optical frame.

    Open3D's ray cast finds each ray's zero crossing between two samples taken at the voxel
    below each point (no interpolation), which leaves it 1 to 2 mm (median) in front of the
    surface here. Its depth t is refined on the trilinear TSDF F along the ray: a Newton step
    t1 = t + F(t) * sdf_trunc (F normalised by sdf_trunc; Open3D's sdf is depth - z in the
    integrating camera, which falls by 1 per metre of depth along the rays of any camera near
    it), then a secant step through t and t1. Pixels whose eight voxels are not all observed,
    or that are still more than a voxel from the surface after the first step, get no vertex.
    The normals come from the refined vertex map (``_normal_map``), not from the TSDF gradient,
    which is biased while the model is one or a few noisy frames.

    Returns
    -------
    vertices, normals : (H, W, 3) float32 arrays, metres and unit vectors, NaN where no surface was found.
    """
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
        options.trunc_voxels,
    )
    h, w = intrinsics.height_px, intrinsics.width_px
    depth = out["depth"].numpy().reshape(-1)
    pixels = np.nonzero(depth > 0)[0]
    t = depth[pixels].astype(np.float64)
    # Ray points in voxel units of the first frame: origin + t * direction.
    origin = first_from_camera[:3, 3][:, None] / options.voxel_m
    direction = (first_from_camera[:3, :3] / options.voxel_m) @ np.take(rays.reshape(-1, 3), pixels, axis=0).T.astype(np.float64)
    sampler = _VoxelSampler(grid, options)
    sdf_trunc_m = options.trunc_voxels * options.voxel_m
    # g(t) = F * sdf_trunc, metres. Newton with the nominal slope dg/dt = -1, then a secant step
    # with the measured slope (kept within [-4, -1/4]): trilinear interpolation of a noisy
    # frame's depths tilts the slope along off-axis rays.
    value, observed = sampler.sample(origin + direction * t)
    g0 = value * sdf_trunc_m
    t1 = t + g0
    value, observed_1 = sampler.sample(origin + direction * t1)
    g1 = value * sdf_trunc_m
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where(g0 != 0, (g1 - g0) / g0, -1.0)
    slope = np.clip(slope, -4.0, -0.25)
    t2 = t1 - g1 / slope
    converged = observed & observed_1 & (np.abs(g1) <= _REFINE_TOLERANCE_VOXELS * options.voxel_m)
    t = t2
    refined = np.zeros(h * w, dtype=np.float32)
    refined[pixels[converged]] = t[converged]
    vertices = _vertex_map(refined.reshape(h, w), rays)
    return vertices, _normal_map(vertices, intrinsics.fx_px)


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
    """One pyramid level, stored as rows (structure of arrays) for fast numpy gathers.

    float32 like the maps (0.06 um resolution at 1 m); the normal equations are summed in float64.
    """

    source_points: np.ndarray  # (3, M) valid source vertices, source optical frame
    source_normals: np.ndarray  # (3, M) their normals, NaN where unknown
    target: np.ndarray  # (6, h * w) target vertex and normal per pixel, NaN = none
    width: int
    height: int
    k: np.ndarray  # (3, 3) float32


def _make_level(source_vertices, source_normals, target_vertices, target_normals, intrinsics, stride) -> _Level:
    src = source_vertices[::stride, ::stride].reshape(-1, 3)
    valid = np.nonzero(np.isfinite(src[:, 0]))[0]
    tgt_v = target_vertices[::stride, ::stride]
    h, w = tgt_v.shape[:2]
    target = np.empty((6, h * w), dtype=np.float32)
    target[:3] = tgt_v.reshape(-1, 3).T
    target[3:] = target_normals[::stride, ::stride].reshape(-1, 3).T
    return _Level(
        source_points=np.ascontiguousarray(src[valid].T),
        source_normals=np.ascontiguousarray(source_normals[::stride, ::stride].reshape(-1, 3)[valid].T),
        target=target,
        width=w,
        height=h,
        k=_intrinsic_matrix(intrinsics, stride=stride).astype(np.float32),
    )


def _rotate_rows(rotation: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotate (3, M) row-stored vectors; returns the three rows of rotation @ rows."""
    x, y, z = rows
    return tuple(rotation[i, 0] * x + rotation[i, 1] * y + rotation[i, 2] * z for i in range(3))


def _associate(target_from_source: np.ndarray, level: _Level, options: FusionOptions) -> tuple[np.ndarray, np.ndarray]:
    """Projective data association with KinectFusion's tests.

    A source point p, moved into the target camera, is paired with the target pixel it projects
    to (nearest pixel). The pair is kept if the target has a vertex q and a normal n there, if
    |p - q| <= ``depth_outlier_trunc_m`` and if the normals agree within ``_MAX_NORMAL_ANGLE_DEG``
    (pairs whose source normal is unknown are kept on distance alone).

    Returns
    -------
    residual_m : (P,) float64 point-to-plane residuals (p - q) . n of the kept pairs.
    jacobian : (6, P) float64 d residual / d [omega, v] for a left perturbation in the target
        frame: [p x n; n].
    """
    rotation = target_from_source[:3, :3].astype(np.float32)
    translation = target_from_source[:3, 3].astype(np.float32)
    px, py, pz = _rotate_rows(rotation, level.source_points)
    px += translation[0]
    py += translation[1]
    pz += translation[2]
    k = level.k
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_z = np.float32(1.0) / pz
        u = np.rint(k[0, 0] * px * inv_z + k[0, 2])
        v = np.rint(k[1, 1] * py * inv_z + k[1, 2])
    inside = np.nonzero((pz > 0) & (u >= 0) & (u <= level.width - 1) & (v >= 0) & (v <= level.height - 1))[0]
    pixel = np.take(v, inside).astype(np.int64) * level.width + np.take(u, inside).astype(np.int64)
    qx, qy, qz, nx, ny, nz = np.take(level.target, pixel, axis=1)
    px, py, pz = np.take(px, inside), np.take(py, inside), np.take(pz, inside)
    dx, dy, dz = px - qx, py - qy, pz - qz
    sx, sy, sz = _rotate_rows(rotation, np.take(level.source_normals, inside, axis=1))
    cos_angle = np.abs(sx * nx + sy * ny + sz * nz)
    with np.errstate(invalid="ignore"):
        keep = dx * dx + dy * dy + dz * dz <= np.float32(options.depth_outlier_trunc_m**2)
        keep &= ~(cos_angle < np.float32(np.cos(np.radians(_MAX_NORMAL_ANGLE_DEG))))
    keep &= np.isfinite(nx)
    keep = np.nonzero(keep)[0]
    px, py, pz, nx, ny, nz, dx, dy, dz = (np.take(a, keep) for a in (px, py, pz, nx, ny, nz, dx, dy, dz))
    residual = (dx * nx + dy * ny + dz * nz).astype(np.float64)
    jacobian = np.stack([py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx, nx, ny, nz]).astype(np.float64)
    return residual, jacobian


def _track(
    source_vertices: np.ndarray,
    target_vertices: np.ndarray,
    target_normals: np.ndarray,
    intrinsics: CameraIntrinsics,
    options: FusionOptions,
) -> tuple[np.ndarray, float, float, int]:
    """Point-to-plane ICP of a frame against the model's ray-cast maps, coarse to fine.

    Gauss-Newton on sum rho(r), r = (T p - q) . n over the pairs of ``_associate`` and rho the
    Huber loss (iteratively reweighted: w = min(1, delta / |r|)), T <- exp(xi) T from the
    identity (the previous pose). Level k (from the finest) takes every 2^k-th pixel of all maps
    with the intrinsics divided accordingly.

    Parameters
    ----------
    source_vertices : (H, W, 3) float32, the new frame's vertex map in its optical frame, NaN = no data.
    target_vertices, target_normals : (H, W, 3) float32, the model ray cast from the previous pose,
        in the previous optical frame, NaN = no surface.

    Returns
    -------
    target_from_source : (4, 4) float64, the new frame in the previous camera frame (``prev_from_frame``).
    rmse_m : RMS point-to-plane residual of the pairs at the last iteration (before its update).
    fitness : pairs / valid source pixels at that iteration.
    pairs : number of pairs at that iteration.
    """
    source_normals = _normal_map(source_vertices, intrinsics.fx_px)
    target_from_source = np.eye(4)
    rmse, fitness, pairs = float("nan"), 0.0, 0
    n_levels = len(options.icp_iterations)
    for level_index, iterations in zip(range(n_levels - 1, -1, -1), options.icp_iterations):
        level = _make_level(source_vertices, source_normals, target_vertices, target_normals, intrinsics, 2**level_index)
        for _ in range(int(iterations)):
            residual, jacobian = _associate(target_from_source, level, options)
            pairs = len(residual)
            fitness = pairs / max(level.source_points.shape[1], 1)
            if pairs < _MIN_ICP_PAIRS:
                return target_from_source, float("nan"), fitness, pairs
            rmse = float(np.sqrt(np.mean(residual**2)))
            weight = options.huber_delta_m / np.maximum(np.abs(residual), options.huber_delta_m)
            weighted = jacobian * weight
            try:
                xi = np.linalg.solve(weighted @ jacobian.T, -(weighted @ residual))
            except np.linalg.LinAlgError:
                return target_from_source, rmse, 0.0, 0
            target_from_source = _exp_se3(xi) @ target_from_source
            if np.linalg.norm(xi[:3]) < _CONVERGED_RAD and np.linalg.norm(xi[3:]) < _CONVERGED_M:
                break
    return target_from_source, rmse, fitness, pairs


def _despeckle(depth: np.ndarray, threshold_m: float) -> np.ndarray:
    """Drop pixels farther than ``threshold_m`` from their 5x5 median (no-data pixels count as 0).

    The median is ``scipy.ndimage.median_filter(depth, size=5, mode="nearest")``'s, selected from each
    pixel's 25 window values laid out in a row (a partition is exact, and three times faster here).
    """
    from numpy.lib.stride_tricks import sliding_window_view

    windows = sliding_window_view(np.pad(depth, 2, mode="edge"), (5, 5)).reshape(-1, 25)  # a copy
    windows.partition(12, axis=1)
    med = windows[:, 12].reshape(depth.shape)
    return np.where(np.abs(depth - med) > threshold_m, 0.0, depth).astype(depth.dtype)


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
    progress : called as ``progress(i, F)`` after frame i has been integrated.

    Returns
    -------
    FusionResult
        Surface points and normals in the first frame's optical frame (x right, y down, z forward),
        the estimated ``first_from_frame`` poses, per-frame ICP statistics, and timings.

    Raises
    ------
    ValueError
        If there are no frames, or a frame has the wrong shape or dtype.
    TrackingLostError
        If ICP finds fewer than 100 pairs, or pairs for fewer than 5 % of a frame's valid pixels.
    FusionError
        If a frame has no valid depth, or the volume holds no surface at the end.

    Notes
    -----
    Depths below 0.1 m or beyond ``options.depth_max_m`` count as no data. Each frame is tracked
    from the previous frame's pose (no motion model), against the voxels observed at least
    min(i, 3) times; the surface is extracted from the voxels observed at least min(F, 3)
    times. The grid's allocation is included in the timings.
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


def _fuse(depth_frames_m, intrinsics, *, options, progress, known_first_from_frame) -> FusionResult:
    frames = list(depth_frames_m)
    if not frames:
        raise ValueError("depth_frames_m is empty; need at least one (H, W) depth frame")
    n_frames = len(frames)
    t_start = time.perf_counter()
    timings = {"allocation_s": 0.0, "raycast_s": 0.0, "tracking_s": 0.0, "integration_s": 0.0, "extraction_s": 0.0}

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
    k_blocks = _O3C.Tensor(_intrinsic_matrix(intrinsics))
    k_integrate = _O3C.Tensor(_integration_matrix(intrinsics, _UPSAMPLE))
    sdf_trunc_m = options.trunc_voxels * options.voxel_m
    rays = _pixel_rays(intrinsics)

    first_from_frame = np.zeros((n_frames, 4, 4))
    first_from_frame[0] = np.eye(4)
    rmse = np.zeros(n_frames)
    fitness = np.zeros(n_frames)
    fitness[0] = 1.0

    for i, raw in enumerate(frames):
        depth = _check_depth(i, raw, intrinsics, options.depth_max_m)
        if options.despeckle_m > 0:
            depth = _despeckle(depth, options.despeckle_m)
        if not np.any(depth > 0):
            raise FusionError(f"depth frame {i} has no valid depth in [{_DEPTH_MIN_M}, {options.depth_max_m}] m")
        if i > 0 and known_first_from_frame is not None:
            first_from_frame[i] = np.asarray(known_first_from_frame[i], float)
        elif i > 0:
            t0 = time.perf_counter()
            model_vertices, model_normals = _ray_cast_model(
                grid, first_from_frame[i - 1], intrinsics, rays, options=options, weight_threshold=min(float(i), _WEIGHT_THRESHOLD)
            )
            t1 = time.perf_counter()
            prev_from_frame, rmse[i], fitness[i], pairs = _track(_vertex_map(depth, rays), model_vertices, model_normals, intrinsics, options)
            timings["raycast_s"] += t1 - t0
            timings["tracking_s"] += time.perf_counter() - t1
            if pairs < _MIN_ICP_PAIRS or not fitness[i] >= _MIN_TRACKING_FITNESS:
                raise TrackingLostError("frame-to-model ICP lost track", frame=i, fitness=float(fitness[i]), pairs=pairs)
            first_from_frame[i] = first_from_frame[i - 1] @ prev_from_frame
        t0 = time.perf_counter()
        frame_from_first = _O3C.Tensor(np.linalg.inv(first_from_frame[i]))
        # The blocks come from the frame itself; the voxels see its upsampled depth.
        block_coords = grid.compute_unique_block_coordinates(
            o3d.t.geometry.Image(_O3C.Tensor(depth)), k_blocks, frame_from_first, 1.0, options.depth_max_m, options.trunc_voxels
        )
        upsampled = o3d.t.geometry.Image(_O3C.Tensor(_upsample_depth(depth, _UPSAMPLE, sdf_trunc_m)))
        grid.integrate(block_coords, upsampled, k_integrate, frame_from_first, 1.0, options.depth_max_m, options.trunc_voxels)
        timings["integration_s"] += time.perf_counter() - t0
        if progress is not None:
            progress(i, n_frames)

    t0 = time.perf_counter()
    # extract_point_cloud keeps voxels with weight > threshold (strict); ray_cast those with >=.
    no_surface = "the fused volume has no surface point; are the depth frames empty or beyond depth_max_m?"
    try:
        cloud = grid.extract_point_cloud(weight_threshold=min(float(n_frames), _WEIGHT_THRESHOLD) - 0.5)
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
    return FusionResult(
        points_camera=points,
        normals_camera=normals,
        first_from_frame_estimated=first_from_frame,
        tracking_rmse_m=rmse,
        tracking_fitness=fitness,
        timings_s=timings,
    )
