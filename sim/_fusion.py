"""KinectFusion on Open3D's tensor pipelines: depth frames -> tracked poses and a fused surface.

What KinectFusion does (Newcombe et al., ISMAR 2011)
----------------------------------------------------
The scene is a truncated signed distance function (TSDF) on a sparse voxel
grid. Frame 0 initialises it at the identity pose. Every later frame is
tracked against the *model*, not against the previous frame:

1. ray cast the TSDF from the previous estimated pose, giving a vertex map and
   a normal map of the model surface as that camera would see it;
2. register the new frame's vertex map to those maps by point-to-plane ICP
   with projective data association (multi-scale, coarse to fine), starting
   from the previous pose;
3. integrate the frame into the TSDF at the estimated pose (weighted running
   average, weight 1 per observation).

At the end the zero crossings of the TSDF are extracted as points with
normals (the TSDF gradient). Ground-truth poses are never an input.

What is Open3D's, and what is added here
----------------------------------------
Open3D provides the voxel block grid (``o3d.t.geometry.VoxelBlockGrid``:
``integrate``, ``ray_cast``, ``extract_point_cloud``) and one Gauss-Newton
step of point-to-plane odometry
(``o3d.t.pipelines.odometry.compute_odometry_result_point_to_plane``). This
module adds the loop, the image pyramid, and two corrections that make
Open3D 0.20's kernels agree with the pixel convention used everywhere in
cubecal (pixel centres at integer coordinates, ray ((u - cx)/fx, (v - cy)/fy, 1)):

- ``integrate`` associates a voxel with pixel ``int(u)`` (truncation), not the
  nearest pixel ``round(u)``. Without a fix a single noise-free frame is
  fused 0.7 mm (median) off the true surface at 0.9 m with 2 mm voxels. The
  intrinsics given to ``integrate`` therefore carry cx + 0.5 and cy + 0.5, so
  that ``int(u + 0.5)`` is the nearest pixel.
- ``ray_cast`` samples the TSDF at the voxel *below* each ray sample
  (floor, no interpolation) while marching, so its vertex maps lie about a
  millimetre in front of the model surface, which would bias tracking by as
  much. Each ray-cast vertex is refined by one Newton step along its ray on
  the trilinearly interpolated TSDF, from the eight neighbours and weights that
  ``ray_cast`` returns (``index``, ``interp_ratio``, ``mask``).

``ray_cast`` itself unprojects pixel (x, y) at integer coordinates, and the
odometry kernel associates by ``round``, so both follow our convention.

Frames, units, conventions
--------------------------
- All camera frames are optical frames: x right, y down, z forward (RDF).
- Open3D's world frame is the optical frame of the first frame ("first").
  Open3D's ``extrinsic`` is ``camera_from_world``, i.e. ``frame_from_first``
  here; poses are kept as ``first_from_frame`` and inverted at the call.
- Odometry returns ``target_from_source`` with the new frame as source and the
  ray-cast model view (previous pose) as target: ``prev_from_frame``.
- Everything is SI: metres, radians, seconds. Depth images are z in metres,
  0 (or non-finite) where there is no data.
- Open3D's kernels work in float32; results are returned as float64.

Determinism: the voxel grid's hash-map layout, and hence the order of the
extracted points, depends on thread scheduling; the points are therefore
sorted before they are returned. The odometry kernel sums its normal equations
with an OpenMP reduction in float32, which is order-independent with up to two
threads but may differ in the last bit with more (see ``fuse_depth_frames``).

Memory: Open3D allocates ``block_count`` blocks up front: with the defaults
(40 000 blocks of 16^3 voxels, float32 tsdf and weight) that is 1.3 GB.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from calib._o3d import o3d

from ._camera import CameraIntrinsics

__all__ = ["FusionOptions", "FusionResult", "FusionError", "TrackingLostError", "fuse_depth_frames"]

_O3C = o3d.core

# Weight (number of observations) a voxel needs to be ray cast or extracted,
# capped by the number of frames integrated so far (as Open3D's SLAM model does).
_WEIGHT_THRESHOLD = 3.0
# Tracking is declared lost below this fraction of pixels with an ICP inlier.
_MIN_TRACKING_FITNESS = 0.01
# Convergence criteria of one pyramid level (Open3D's defaults).
_RELATIVE_RMSE = 1e-6
_RELATIVE_FITNESS = 1e-6
# Ray-cast vertices whose Newton correction exceeds this many voxels are dropped.
_MAX_REFINE_VOXELS = 2.0
_DEPTH_MIN_M = 0.1
# Depth upsampling factor for integration (bilinear within surfaces), see _upsample_depth.
_UPSAMPLE = 4


class FusionError(RuntimeError):
    """The frames cannot be fused (no data, voxel grid full)."""


class TrackingLostError(FusionError):
    """Frame-to-model ICP found too few correspondences for a frame."""

    def __init__(self, message: str, *, frame: int, fitness: float):
        super().__init__(f"{message} (frame {frame}, ICP fitness {fitness:.4f}, needed {_MIN_TRACKING_FITNESS})")
        self.frame = frame
        self.fitness = fitness


@dataclass(frozen=True)
class FusionOptions:
    """Parameters of the TSDF volume and of the frame-to-model tracking.

    Attributes
    ----------
    voxel_m : TSDF voxel edge, metres.
    trunc_voxels : truncation distance of the TSDF, in voxels (sdf_trunc = trunc_voxels * voxel_m).
    block_resolution : voxels per block edge of the sparse grid.
    block_count : blocks allocated up front (memory: block_count * block_resolution^3 * 8 bytes).
    depth_max_m : depths beyond this (z, metres) are ignored, for tracking and integration.
    icp_iterations : Gauss-Newton iterations per pyramid level, coarsest level first.
        ``len(icp_iterations)`` levels; level k (from the finest, k = 0) takes every
        2^k-th pixel of the full-resolution maps, so the last entry is the full
        resolution. A single entry gives single-level ICP at full resolution.
    depth_outlier_trunc_m : ICP correspondences with a point-to-plane residual above this are rejected, metres.
    huber_delta_m : Huber parameter of the ICP loss, metres (kept for the interface: the
        point-to-plane kernel of Open3D 0.20 does not use it; outliers are handled
        by ``depth_outlier_trunc_m``).
    """

    voxel_m: float = 0.002
    trunc_voxels: float = 4.0
    block_resolution: int = 16
    block_count: int = 40000
    depth_max_m: float = 1.6
    icp_iterations: tuple[int, ...] = (10, 6, 3)
    depth_outlier_trunc_m: float = 0.05
    huber_delta_m: float = 0.01

    def __post_init__(self) -> None:
        if not self.voxel_m > 0:
            raise ValueError(f"voxel_m must be > 0, got {self.voxel_m}")
        if not self.trunc_voxels >= 1:
            raise ValueError(f"trunc_voxels must be >= 1, got {self.trunc_voxels}")
        if self.block_resolution < 1 or self.block_count < 1:
            raise ValueError(f"block_resolution and block_count must be >= 1, got {self.block_resolution}, {self.block_count}")
        if not self.depth_max_m > _DEPTH_MIN_M:
            raise ValueError(f"depth_max_m must be > {_DEPTH_MIN_M} m, got {self.depth_max_m}")
        if len(self.icp_iterations) < 1 or any(int(n) < 1 for n in self.icp_iterations):
            raise ValueError(f"icp_iterations must be one or more positive counts, got {self.icp_iterations}")
        if not (self.depth_outlier_trunc_m > 0 and self.huber_delta_m > 0):
            raise ValueError(f"depth_outlier_trunc_m and huber_delta_m must be > 0, got {self.depth_outlier_trunc_m}, {self.huber_delta_m}")


@dataclass(frozen=True, eq=False)
class FusionResult:
    """Output of :func:`fuse_depth_frames`.

    Attributes
    ----------
    points_camera : (N, 3) float array, metres, optical frame of the first frame (x right, y down, z forward).
        TSDF zero crossings, sorted lexicographically (x, then y, then z) for determinism.
    normals_camera : (N, 3) float array, unit outward normals (TSDF gradient), same frame.
    first_from_frame_estimated : (F, 4, 4) float array, estimated pose of each frame's optical frame in the
        first frame's, by frame-to-model ICP; ``[0]`` is the identity.
    tracking_rmse_m : (F,) float array, metres, point-to-plane RMSE of the ICP inliers at the last
        iteration of each frame (0 for frame 0).
    tracking_fitness : (F,) float array, fraction of the frame's pixels that were ICP inliers at the
        last iteration (1 for frame 0).
    timings_s : dict of seconds: ``per_frame_s`` (mean over frames), ``total_s``, and the totals
        ``raycast_s``, ``tracking_s``, ``integration_s``, ``extraction_s``.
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
        first_from_frame_true : (F, 4, 4) float array, true pose of each frame in the first frame
            (translation in metres).

        Returns
        -------
        dict with ``translation_m`` (F,) (distance between estimated and true frame origins, metres),
        ``rotation_rad`` (F,) (angle of ``R_estimated^T R_true``, radians), and their maxima
        ``max_translation_m`` and ``max_rotation_rad`` (floats).
        """
        true = np.asarray(first_from_frame_true, dtype=float)
        est = self.first_from_frame_estimated
        if true.shape != est.shape:
            raise ValueError(f"first_from_frame_true has shape {true.shape}; expected {est.shape} (one 4x4 pose per frame)")
        translation = np.linalg.norm(est[:, :3, 3] - true[:, :3, 3], axis=1)
        rel = np.einsum("fji,fjk->fik", est[:, :3, :3], true[:, :3, :3])
        skew = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], axis=1)
        rotation = np.arctan2(np.linalg.norm(skew, axis=1) / 2.0, (np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0)
        return {
            "translation_m": translation,
            "rotation_rad": rotation,
            "max_translation_m": float(translation.max()),
            "max_rotation_rad": float(rotation.max()),
        }


def _intrinsic_matrix(intrinsics: CameraIntrinsics, *, stride: int = 1, shift_px: float = 0.0) -> np.ndarray:
    """(3, 3) pinhole matrix for every ``stride``-th pixel, principal point shifted by ``shift_px``.

    Pixel u_s of the subsampled image is pixel stride * u_s of the full image, so
    (stride * u_s - cx) / fx = (u_s - cx / stride) / (fx / stride) exactly.
    """
    return np.array(
        [
            [intrinsics.fx_px / stride, 0.0, intrinsics.cx_px / stride + shift_px],
            [0.0, intrinsics.fy_px / stride, intrinsics.cy_px / stride + shift_px],
            [0.0, 0.0, 1.0],
        ]
    )


def _check_depth(index: int, depth_m: np.ndarray, intrinsics: CameraIntrinsics, depth_max_m: float) -> np.ndarray:
    """Validated float32 copy of a depth image: non-finite, negative and beyond-range values -> 0."""
    depth = np.asarray(depth_m)
    expected = (intrinsics.height_px, intrinsics.width_px)
    if depth.shape != expected:
        raise ValueError(f"depth frame {index} has shape {depth.shape}; the intrinsics give (H, W) = {expected}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"depth frame {index} has dtype {depth.dtype}; expected float metres (0 = no data)")
    depth = depth.astype(np.float32, copy=True)
    depth[~np.isfinite(depth) | (depth < _DEPTH_MIN_M) | (depth > depth_max_m)] = 0.0
    return depth


def _upsample_depth(depth: np.ndarray, factor: int, jump_m: float) -> np.ndarray:
    """Bilinear ``factor`` x upsampling of a depth image, nearest-pixel across gaps and jumps.

    Sub-pixel j of the result has its centre at original coordinate (j + 0.5) / factor - 0.5,
    so the factor^2 sub-pixels tile their parent pixel. Where the four original pixels around a
    sub-pixel are all valid and span less than ``jump_m``, the depth is interpolated bilinearly;
    elsewhere the sub-pixel keeps its parent's value (0 stays 0).

    Returns
    -------
    (H * factor, W * factor) float32 array, metres, 0 = no data.
    """
    if factor == 1:
        return depth
    h, w = depth.shape

    def axis(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x = (np.arange(n * factor) + 0.5) / factor - 0.5
        x0 = np.clip(np.floor(x).astype(np.int64), 0, n - 2)
        frac = np.clip(x - x0, 0.0, 1.0).astype(np.float32)
        return x0, x0 + 1, frac, np.arange(n * factor) // factor

    y0, y1, fy, yn = axis(h)
    x0, x1, fx, xn = axis(w)
    d00 = depth[y0][:, x0]
    d01 = depth[y0][:, x1]
    d10 = depth[y1][:, x0]
    d11 = depth[y1][:, x1]
    fx, fy = fx[None, :], fy[:, None]
    interpolated = (1 - fy) * ((1 - fx) * d00 + fx * d01) + fy * ((1 - fx) * d10 + fx * d11)
    lo = np.minimum(np.minimum(d00, d01), np.minimum(d10, d11))
    hi = np.maximum(np.maximum(d00, d01), np.maximum(d10, d11))
    smooth = (lo > 0) & (hi - lo < jump_m)
    return np.where(smooth, interpolated, depth[yn][:, xn]).astype(np.float32)


def _vertex_map(depth: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 vertices in the frame's optical frame, NaN where depth is 0."""
    vertices = rays * depth[..., None]
    vertices[depth <= 0] = np.nan
    return vertices


def _pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) float32 rays ((u - cx)/fx, (v - cy)/fy, 1), pixel centres at integer coordinates."""
    u = (np.arange(intrinsics.width_px) - intrinsics.cx_px) / intrinsics.fx_px
    v = (np.arange(intrinsics.height_px) - intrinsics.cy_px) / intrinsics.fy_px
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3), dtype=np.float32)
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


# Corner k of a voxel cell: offsets (k & 1, k >> 1 & 1, k >> 2 & 1), as in Open3D's ray cast.
_CORNER_OFFSETS = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=np.float32)


def _ray_cast_model(
    grid,
    tsdf_flat: np.ndarray,
    first_from_camera: np.ndarray,
    intrinsics: CameraIntrinsics,
    rays: np.ndarray,
    *,
    options: FusionOptions,
    weight_threshold: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex and normal maps of the model seen from ``first_from_camera``, in that camera's optical frame.

    Returns
    -------
    vertices, normals : (H, W, 3) float32 arrays, metres / unit, NaN where no surface was found.
    """
    hashmap = grid.hashmap()
    block_coords = hashmap.key_tensor()[hashmap.active_buf_indices().to(_O3C.int64)]
    camera_from_first = np.linalg.inv(first_from_camera)
    out = grid.ray_cast(
        block_coords,
        _O3C.Tensor(_intrinsic_matrix(intrinsics)),
        _O3C.Tensor(camera_from_first),
        intrinsics.width_px,
        intrinsics.height_px,
        ["depth", "normal", "index", "interp_ratio", "mask"],
        1.0,
        _DEPTH_MIN_M,
        options.depth_max_m,
        weight_threshold,
        options.trunc_voxels,
    )
    depth = out["depth"].numpy()[..., 0]
    normals = out["normal"].numpy().copy()
    found = depth > 0
    mask = out["mask"].numpy()[found]
    complete = mask.all(axis=1)
    index = out["index"].numpy()[found][complete]
    ratio = out["interp_ratio"].numpy()[found][complete]
    # Fractional position in the cell from the trilinear weights: sum of the weights of the +1 corners.
    frac = ratio @ _CORNER_OFFSETS  # (M, 3)
    values = tsdf_flat[index]  # (M, 8), tsdf / sdf_trunc
    value = np.sum(ratio * values, axis=1)
    # d(value)/d(voxel coordinate a) = sum_k value_k * (2 o_ka - 1) * prod_{b != a} w_b(o_kb)
    gradient = np.empty_like(frac)
    for a in range(3):
        other = [b for b in range(3) if b != a]
        w = np.ones_like(values)
        for b in other:
            o = _CORNER_OFFSETS[:, b]
            w = w * (o * frac[:, b : b + 1] + (1 - o) * (1 - frac[:, b : b + 1]))
        gradient[:, a] = np.sum(values * w * (2 * _CORNER_OFFSETS[:, a] - 1), axis=1)
    # Ray direction (unit z in the camera) in the first frame, in voxels per metre of depth.
    directions = rays[found][complete] @ first_from_camera[:3, :3].T.astype(np.float32) / options.voxel_m
    slope = np.sum(gradient * directions, axis=1)  # d(value)/d(depth), per metre
    step = np.where(slope < 0, -value / np.where(slope < 0, slope, -1.0), np.inf)
    ok = np.abs(step) <= _MAX_REFINE_VOXELS * options.voxel_m
    refined = np.zeros_like(depth)
    rows, cols = np.nonzero(found)
    rows, cols = rows[complete], cols[complete]
    refined[rows[ok], cols[ok]] = depth[rows[ok], cols[ok]] + step[ok]
    vertices = _vertex_map(refined, rays)
    normals[refined <= 0] = np.nan
    return vertices, normals


def _track(
    source_vertices: np.ndarray,
    target_vertices: np.ndarray,
    target_normals: np.ndarray,
    intrinsics: CameraIntrinsics,
    options: FusionOptions,
) -> tuple[np.ndarray, float, float]:
    """Point-to-plane ICP of a frame against the model's ray-cast maps, coarse to fine.

    Returns
    -------
    target_from_source : (4, 4) float64, the new frame in the ray-cast (previous) camera frame.
    rmse_m, fitness : of the last iteration at full resolution.
    """
    levels = len(options.icp_iterations)
    target_from_source = _O3C.Tensor(np.eye(4))
    rmse, fitness = 0.0, 0.0
    for level, iterations in zip(range(levels - 1, -1, -1), options.icp_iterations):
        stride = 2**level
        src = _O3C.Tensor(np.ascontiguousarray(source_vertices[::stride, ::stride]))
        tgt_v = _O3C.Tensor(np.ascontiguousarray(target_vertices[::stride, ::stride]))
        tgt_n = _O3C.Tensor(np.ascontiguousarray(target_normals[::stride, ::stride]))
        k = _O3C.Tensor(_intrinsic_matrix(intrinsics, stride=stride))
        prev_rmse, prev_fitness = None, None
        for _ in range(int(iterations)):
            result = o3d.t.pipelines.odometry.compute_odometry_result_point_to_plane(
                src, tgt_v, tgt_n, k, target_from_source, options.depth_outlier_trunc_m, options.huber_delta_m
            )
            target_from_source = result.transformation @ target_from_source
            rmse, fitness = float(result.inlier_rmse), float(result.fitness)
            if prev_rmse is not None and prev_fitness > 0 and prev_rmse > 0:
                if abs(prev_fitness - fitness) / prev_fitness < _RELATIVE_FITNESS and abs(prev_rmse - rmse) / prev_rmse < _RELATIVE_RMSE:
                    break
            prev_rmse, prev_fitness = rmse, fitness
    return target_from_source.numpy().astype(np.float64), rmse, fitness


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
    intrinsics : ``sim._camera.CameraIntrinsics`` of the depth camera (pixel centres at integer
        coordinates; (H, W) = (height_px, width_px)).
    options : volume and tracking parameters.
    progress : called as ``progress(i, F)`` after frame i has been integrated.

    Returns
    -------
    FusionResult
        Surface points and normals in the first frame's optical frame (x right, y down, z forward),
        the estimated ``first_from_frame`` poses, per-frame ICP statistics and timings.

    Raises
    ------
    ValueError
        If there are no frames, or a frame has the wrong shape or dtype.
    TrackingLostError
        If a frame finds fewer ICP inliers than 1 % of its pixels.
    FusionError
        If the surface extraction finds no point.

    Notes
    -----
    On CPU the result is bit-for-bit repeatable with up to two OpenMP threads (the odometry
    kernel's float32 reduction of the normal equations is ordered then); with more threads the
    poses may differ in the float32 rounding of that sum (about 1e-7 relative).
    """
    frames = list(depth_frames_m)
    if not frames:
        raise ValueError("depth_frames_m is empty; need at least one (H, W) depth frame")
    n_frames = len(frames)
    t_start = time.perf_counter()
    timings = {"raycast_s": 0.0, "tracking_s": 0.0, "integration_s": 0.0, "extraction_s": 0.0}

    grid = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(_O3C.float32, _O3C.float32),
        attr_channels=((1), (1)),
        voxel_size=float(options.voxel_m),
        block_resolution=int(options.block_resolution),
        block_count=int(options.block_count),
        device=_O3C.Device("CPU:0"),
    )
    # A view on the grid's tsdf buffer (shared memory; the buffer stays in place while the map
    # has capacity), indexed like the ray cast's "index" output: block * res^3 + (z * res + y) * res + x.
    tsdf_flat = grid.attribute("tsdf").numpy().reshape(-1)
    # Integration sees the depth upsampled _UPSAMPLE times (sub-pixel j at original coordinate
    # (j + 0.5)/s - 0.5, so fx' = s fx, cx' = s (cx + 0.5) - 0.5); the extra +0.5 turns the
    # kernel's int(u') into the nearest sub-pixel.
    s = _UPSAMPLE
    k_integrate = _O3C.Tensor(
        np.array([[s * intrinsics.fx_px, 0.0, s * (intrinsics.cx_px + 0.5)], [0.0, s * intrinsics.fy_px, s * (intrinsics.cy_px + 0.5)], [0.0, 0.0, 1.0]])
    )
    jump_m = options.trunc_voxels * options.voxel_m
    rays = _pixel_rays(intrinsics)

    first_from_frame = np.zeros((n_frames, 4, 4))
    rmse = np.zeros(n_frames)
    fitness = np.zeros(n_frames)
    first_from_frame[0] = np.eye(4)
    fitness[0] = 1.0

    for i, raw in enumerate(frames):
        depth = _check_depth(i, raw, intrinsics, options.depth_max_m)
        if i > 0:
            t0 = time.perf_counter()
            model_vertices, model_normals = _ray_cast_model(
                grid, tsdf_flat, first_from_frame[i - 1], intrinsics, rays, options=options,
                weight_threshold=min(float(i), _WEIGHT_THRESHOLD),
            )
            t1 = time.perf_counter()
            prev_from_frame, rmse[i], fitness[i] = _track(_vertex_map(depth, rays), model_vertices, model_normals, intrinsics, options)
            timings["raycast_s"] += t1 - t0
            timings["tracking_s"] += time.perf_counter() - t1
            if not fitness[i] >= _MIN_TRACKING_FITNESS:
                raise TrackingLostError("frame-to-model ICP lost track", frame=i, fitness=float(fitness[i]))
            first_from_frame[i] = first_from_frame[i - 1] @ prev_from_frame
        t0 = time.perf_counter()
        image = o3d.t.geometry.Image(_O3C.Tensor(_upsample_depth(depth, _UPSAMPLE, jump_m)))
        frame_from_first = _O3C.Tensor(np.linalg.inv(first_from_frame[i]))
        block_coords = grid.compute_unique_block_coordinates(image, k_integrate, frame_from_first, 1.0, options.depth_max_m, options.trunc_voxels)
        grid.integrate(block_coords, image, k_integrate, frame_from_first, 1.0, options.depth_max_m, options.trunc_voxels)
        timings["integration_s"] += time.perf_counter() - t0
        if grid.hashmap().capacity() * options.block_resolution**3 != tsdf_flat.size:
            tsdf_flat = grid.attribute("tsdf").numpy().reshape(-1)  # the map grew and moved its buffers
        if progress is not None:
            progress(i, n_frames)

    t0 = time.perf_counter()
    # extract_point_cloud keeps voxels with weight > threshold (strict), ray_cast those with >=.
    cloud = grid.extract_point_cloud(weight_threshold=min(float(n_frames), _WEIGHT_THRESHOLD) - 0.5)
    points = cloud.point.positions.numpy().astype(np.float64) if "positions" in cloud.point else np.zeros((0, 3))
    if len(points) == 0:
        raise FusionError("the fused volume has no surface point; are the depth frames empty or beyond depth_max_m?")
    normals = cloud.point.normals.numpy().astype(np.float64)
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    points, normals = points[order], normals[order]
    timings["extraction_s"] = time.perf_counter() - t0
    total = time.perf_counter() - t_start
    timings["total_s"] = total
    timings["per_frame_s"] = total / n_frames
    return FusionResult(
        points_camera=points,
        normals_camera=normals,
        first_from_frame_estimated=first_from_frame,
        tracking_rmse_m=rmse,
        tracking_fitness=fitness,
        timings_s=timings,
    )
