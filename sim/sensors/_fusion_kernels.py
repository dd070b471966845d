"""Compiled per-pixel loops of the KinectFusion module (``sim.sensors.fusion``), with numba.

Why numba: the frame-to-model ICP visits every pixel of every pyramid level at every Gauss-Newton iteration
(about 20 passes over up to 300 000 pixels per frame), and each pass in numpy made some 30 temporary arrays.
One compiled loop per pass reads each pixel once and sums the normal equations on the fly. The loops are
serial and sum in float64 in pixel order, so the same input gives the same bits (Open3D's own odometry sums
float32 in an OpenMP reduction and is not reproducible; see the fusion module's docstring).

``cache=True`` keeps the compiled code in ``__pycache__`` beside this file, so only the first process after an
install compiles (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, njit, prange

# numba's own thread pool for the two parallel loops (integration, despeckle): it needs no TBB, whose probing otherwise
# warns on every first run (the wheel's TBB is older than numba wants), and each voxel or pixel is written once, so the
# results do not depend on the threads.
config.THREADING_LAYER = "workqueue"

__all__ = ["despeckle", "icp_pass", "normal_map", "refine_from_seeds", "sigma_eff", "target_noise", "upsample_depth", "vertex_map"]

_MAX_INCIDENCE = math.radians(89.0)


@njit(cache=True, nogil=True, inline="always")
def _sigma(z, cos_incidence, a, b, z0, c, q, scale, floor):
    """The sensor's expected depth noise at depth z (metres) and incidence arccos(cos_incidence), times ``scale``,
    with ``floor`` (metres) in quadrature."""
    theta = math.acos(min(max(cos_incidence, 0.0), 1.0))
    theta = min(theta, _MAX_INCIDENCE)
    axial = a + b * (z - z0) ** 2 + c * z**1.5 * theta * theta / (0.5 * math.pi - theta) ** 2
    step = q * z * z
    return math.sqrt(scale * scale * (axial * axial + step * step / 12.0) + floor * floor)


@njit(cache=True, nogil=True)
def sigma_eff(z, a, b, z0, c, q, scale, floor):
    """(N,) expected noise at depths z (head-on incidence), metres; NaN where z <= 0."""
    out = np.empty(z.shape[0], dtype=np.float64)
    for i in range(z.shape[0]):
        out[i] = _sigma(float(z[i]), 1.0, a, b, z0, c, q, scale, floor) if z[i] > 0 else np.nan
    return out


@njit(cache=True, nogil=True)
def target_noise(vertices, normals, a, b, z0, c, q, scale, floor, min_normal_cos, normal_sigma_factor):
    """Per target pixel of a model map: its expected noise sigma (``_sigma`` at its depth and incidence) and the least
    cosine between paired normals (the larger of arccos(min_normal_cos) and 3 normal_sigma_factor sigma / z radians).

    vertices, normals : (P, 3) float32, NaN where there is none. Returns two (P,) float32 arrays, NaN where none.
    """
    n = vertices.shape[0]
    sigma = np.full(n, np.nan, dtype=np.float32)
    least_cos = np.full(n, np.nan, dtype=np.float32)
    for i in range(n):
        nx = float(normals[i, 0])
        if not (nx == nx):
            continue
        ny, nz = float(normals[i, 1]), float(normals[i, 2])
        x, y, z = float(vertices[i, 0]), float(vertices[i, 1]), float(vertices[i, 2])
        s = _sigma(z, abs(nx * x + ny * y + nz * z) / math.sqrt(x * x + y * y + z * z), a, b, z0, c, q, scale, floor)
        spread = 3.0 * normal_sigma_factor * s / z
        sigma[i] = s
        least_cos[i] = min(min_normal_cos, math.cos(spread)) if spread < 0.5 * math.pi else 0.0
    return sigma, least_cos


@njit(cache=True, nogil=True, inline="always")
def _icp_chunk(start, stop, rotation, translation, source, source_normals, target, width, height, fx, fy, cx, cy, pair_min_m, pair_sigmas, huber_k):
    """One Gauss-Newton pass of noise-aware point-to-plane ICP with projective association.

    Each source point p (moved by ``rotation``, ``translation`` into the target camera) pairs with the target pixel it
    projects to (nearest pixel). ``target`` (h w, 8) holds per pixel (one cache line each) the model's vertex q, normal n, expected noise
    sigma and least normal cosine (``target_noise``), NaN where there is none. The pair is kept if
    |p - q| <= max(pair_min_m, pair_sigmas sigma) and, where the source normal is known, if the normals' cosine is at
    least the pixel's least cosine. The residual r = (p - q) . n has the Jacobian J = [p x n; n] (left perturbation
    [omega, v] in the target frame) and the weight 1 / sigma^2, reduced beyond huber_k sigma by the Huber loss.

    Returns
    -------
    (A (6, 6), g (6,), pairs, sum r^2, sum min((r / sigma)^2, 25)): the normal equations A xi = -g, summed in float64
    in pixel order.
    """
    hessian = np.zeros((6, 6))
    gradient = np.zeros(6)
    jac = np.zeros(6)
    pairs = 0
    sum_r2 = 0.0
    sum_u2 = 0.0
    r00, r01, r02 = rotation[0, 0], rotation[0, 1], rotation[0, 2]
    r10, r11, r12 = rotation[1, 0], rotation[1, 1], rotation[1, 2]
    r20, r21, r22 = rotation[2, 0], rotation[2, 1], rotation[2, 2]
    t0, t1, t2 = translation[0], translation[1], translation[2]
    for i in range(start, stop):
        x, y, z = float(source[0, i]), float(source[1, i]), float(source[2, i])
        pz = r20 * x + r21 * y + r22 * z + t2
        if not pz > 0:
            continue
        px = r00 * x + r01 * y + r02 * z + t0
        py = r10 * x + r11 * y + r12 * z + t1
        u = np.rint(fx * px / pz + cx)
        v = np.rint(fy * py / pz + cy)
        if not (u >= 0 and u <= width - 1 and v >= 0 and v <= height - 1):
            continue
        k = int(v) * width + int(u)
        sigma = float(target[k, 6])
        if not (sigma == sigma):  # no model vertex with a normal there
            continue
        nx, ny, nz = float(target[k, 3]), float(target[k, 4]), float(target[k, 5])
        dx, dy, dz = px - float(target[k, 0]), py - float(target[k, 1]), pz - float(target[k, 2])
        limit = max(pair_min_m, pair_sigmas * sigma)
        if dx * dx + dy * dy + dz * dz > limit * limit:
            continue
        sx = float(source_normals[0, i])
        if sx == sx:
            sy, sz = float(source_normals[1, i]), float(source_normals[2, i])
            mx = r00 * sx + r01 * sy + r02 * sz
            my = r10 * sx + r11 * sy + r12 * sz
            mz = r20 * sx + r21 * sy + r22 * sz
            if abs(mx * nx + my * ny + mz * nz) < float(target[k, 7]):
                continue
        r = dx * nx + dy * ny + dz * nz
        jac[0] = py * nz - pz * ny
        jac[1] = pz * nx - px * nz
        jac[2] = px * ny - py * nx
        jac[3] = nx
        jac[4] = ny
        jac[5] = nz
        ratio = abs(r) / sigma
        weight = 1.0 / (sigma * sigma)
        if ratio > huber_k:
            weight *= huber_k / ratio
        for m in range(6):
            wm = weight * jac[m]
            gradient[m] += wm * r
            for n in range(m, 6):
                hessian[m, n] += wm * jac[n]
        pairs += 1
        sum_r2 += r * r
        sum_u2 += min(ratio * ratio, 25.0)
    return hessian, gradient, pairs, sum_r2, sum_u2


#: The ICP's sums are kept per fixed chunk of the points and added in chunk order (partial sums keep float64 rounding
#: small; a parallel loop over the chunks gained nothing on this machine's two hyperthreads, and cost at the coarse levels).
ICP_CHUNKS = 32


@njit(cache=True, nogil=True)
def icp_pass(rotation, translation, source, source_normals, target, width, height, fx, fy, cx, cy, pair_min_m, pair_sigmas, huber_k):
    """One Gauss-Newton pass of the ICP over all source points (``_icp_chunk`` per fixed chunk, summed in order).

    Returns (A (6, 6), g (6,), pairs, sum r^2, sum min((r / sigma)^2, 25)).
    """
    m = source.shape[1]
    hessians = np.zeros((ICP_CHUNKS, 6, 6))
    gradients = np.zeros((ICP_CHUNKS, 6))
    counts = np.zeros(ICP_CHUNKS, dtype=np.int64)
    sums = np.zeros((ICP_CHUNKS, 2))
    for c in range(ICP_CHUNKS):
        start, stop = (m * c) // ICP_CHUNKS, (m * (c + 1)) // ICP_CHUNKS
        hc, gc, pc, r2, u2 = _icp_chunk(start, stop, rotation, translation, source, source_normals, target, width, height, fx, fy, cx, cy,
                                        pair_min_m, pair_sigmas, huber_k)
        hessians[c] = hc
        gradients[c] = gc
        counts[c] = pc
        sums[c, 0] = r2
        sums[c, 1] = u2
    hessian = np.zeros((6, 6))
    gradient = np.zeros(6)
    pairs = 0
    sum_r2 = 0.0
    sum_u2 = 0.0
    for c in range(ICP_CHUNKS):
        hessian += hessians[c]
        gradient += gradients[c]
        pairs += counts[c]
        sum_r2 += sums[c, 0]
        sum_u2 += sums[c, 1]
    for i in range(6):
        for j in range(i):
            hessian[i, j] = hessian[j, i]
    return hessian, gradient, pairs, sum_r2, sum_u2


@njit(cache=True, nogil=True, inline="always")
def _buffer_of(vx, vy, vz, table, low, shape, shift):
    """Buffer index of the block holding voxel (vx, vy, vz), -1 where none is allocated."""
    kx, ky, kz = (vx >> shift) - low[0], (vy >> shift) - low[1], (vz >> shift) - low[2]
    if kx < 0 or ky < 0 or kz < 0 or kx >= shape[0] or ky >= shape[1] or kz >= shape[2]:
        return -1
    return table[(kx * shape[1] + ky) * shape[2] + kz]


@njit(cache=True, nogil=True, inline="always")
def _sample(px, py, pz, table, low, shape, res, shift, tsdf, weight):
    """Trilinear TSDF and weight at a point in voxel units; (value, weight, observed: all 8 voxels have weight > 0).

    A cell inside one block (every local index below res - 1) finds its block once and its corners at fixed offsets
    from the base voxel; a cell across blocks looks each corner's block up.
    """
    bx, by, bz = math.floor(px), math.floor(py), math.floor(pz)
    fx, fy, fz = px - bx, py - by, pz - bz
    ix, iy, iz = int(bx), int(by), int(bz)
    mask = res - 1
    lx, ly, lz = ix & mask, iy & mask, iz & mask
    inside = lx < mask and ly < mask and lz < mask
    buffer = _buffer_of(ix, iy, iz, table, low, shape, shift) if inside else 0
    if buffer < 0:
        return 0.0, 0.0, False
    value = 0.0
    wsum = 0.0
    for corner in range(8):
        ox, oy, oz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
        if inside:
            lin = ((buffer * res + lz + oz) * res + ly + oy) * res + lx + ox
        else:
            vx, vy, vz = ix + ox, iy + oy, iz + oz
            corner_buffer = _buffer_of(vx, vy, vz, table, low, shape, shift)
            if corner_buffer < 0:
                return 0.0, 0.0, False
            lin = ((corner_buffer * res + (vz & mask)) * res + (vy & mask)) * res + (vx & mask)
        w = float(weight[lin])
        if not w > 0:
            return 0.0, 0.0, False
        c = (fx if ox else 1.0 - fx) * (fy if oy else 1.0 - fy) * (fz if oz else 1.0 - fz)
        value += c * float(tsdf[lin])
        wsum += c * w
    return value, wsum, True


@njit(cache=True, nogil=True)
def refine_from_seeds(origin, directions, seeds, table, low, shape, res, tsdf, weight, sdf_trunc_m, weight_threshold, tolerance_m):
    """Depth along each ray where the trilinear TSDF crosses zero, found from a seed depth near it.

    ``origin`` (3,) and ``directions`` (N, 3) in voxel units (a ray's point is origin + t direction, t the depth in
    metres); ``seeds`` (N,) depths, 0 for none. From t0 = seed: Newton steps t <- t + F(t) sdf_trunc (F normalised by
    sdf_trunc; the sdf falls by 1 per metre of depth along the rays of a camera near the integrating ones), up to
    two more while F is saturated, then a secant step through the last two (slope kept within [-4, -1/4]). A ray keeps
    its depth if every sample's eight voxels are observed, the interpolated weight at the last sample reaches
    ``weight_threshold``, and |F| sdf_trunc at the last Newton step is within ``tolerance_m``; else 0.
    """
    n = seeds.shape[0]
    out = np.zeros(n, dtype=np.float32)
    shift = 0
    while (1 << shift) < res:
        shift += 1
    for i in range(n):
        t = float(seeds[i])
        if not t > 0:
            continue
        dx, dy, dz = directions[i, 0], directions[i, 1], directions[i, 2]
        value, w, ok = _sample(origin[0] + dx * t, origin[1] + dy * t, origin[2] + dz * t, table, low, shape, res, shift, tsdf, weight)
        if not ok:
            continue
        g0 = value * sdf_trunc_m
        t1 = t + g0
        extra = 0
        while abs(value) > 0.999 and extra < 2:
            value, w, ok = _sample(origin[0] + dx * t1, origin[1] + dy * t1, origin[2] + dz * t1, table, low, shape, res, shift, tsdf, weight)
            if not ok:
                break
            t, g0 = t1, value * sdf_trunc_m
            t1 = t + g0
            extra += 1
        if not ok:
            continue
        value, w, ok = _sample(origin[0] + dx * t1, origin[1] + dy * t1, origin[2] + dz * t1, table, low, shape, res, shift, tsdf, weight)
        if not ok or w < weight_threshold - 1e-6:  # the trilinear weights sum to 1 only to rounding
            continue
        g1 = value * sdf_trunc_m
        if abs(g1) > tolerance_m:
            continue
        slope = (g1 - g0) / g0 if g0 != 0 else -1.0
        slope = min(max(slope, -4.0), -0.25)
        out[i] = t1 - g1 / slope
    return out


@njit(cache=True, nogil=True)
def _row_window_sums(a, half):
    """Sum of each pixel's (2 half + 1) window along its row, zeros outside the image (a running sum)."""
    h, w = a.shape
    out = np.zeros((h, w), dtype=np.float64)
    for v in range(h):
        acc = 0.0
        for u in range(min(half, w)):
            acc += a[v, u]
        for u in range(w):
            if u + half < w:
                acc += a[v, u + half]
            if u - half - 1 >= 0:
                acc -= a[v, u - half - 1]
            out[v, u] = acc
    return out


@njit(cache=True, nogil=True)
def _box_sum(a, half):
    """Sum of each pixel's (2 half + 1)^2 window, zeros outside the image (``uniform_filter(mode="constant")`` times its size).

    The row sums, then one running sum per column down the rows, in the same order as a running sum along each row of
    the transpose (the same additions, so the same bits), without the transposed copies and their strided reads.
    """
    h, w = a.shape
    rows = _row_window_sums(a, half)
    out = np.empty((h, w), dtype=np.float64)
    acc = np.zeros(w, dtype=np.float64)
    for v in range(min(half, h)):
        for u in range(w):
            acc[u] += rows[v, u]
    for v in range(h):
        if v + half < h:
            for u in range(w):
                acc[u] += rows[v + half, u]
        if v - half - 1 >= 0:
            for u in range(w):
                acc[u] -= rows[v - half - 1, u]
        for u in range(w):
            out[v, u] = acc[u]
    return out


@njit(cache=True, nogil=True)
def normal_map(vertices, focal_px, step, window, max_slope):
    """(H, W, 3) float32 unit normals of a vertex map, towards the camera, NaN where unknown (``fusion._normal_map``).

    Cross products of the central differences over +-``step`` pixels, where neither difference's depth change is
    steeper than ``max_slope`` against the pixel footprint, summed over a ``window`` square and normalised; a pixel
    needs at least half its window's differences.
    """
    h, w = vertices.shape[0], vertices.shape[1]
    k = step
    cx = np.zeros((h, w))
    cy = np.zeros((h, w))
    cz = np.zeros((h, w))
    ok = np.zeros((h, w))
    factor = 2.0 * k * max_slope / focal_px
    for v in range(k, h - k):
        for u in range(k, w - k):
            z = vertices[v, u, 2]
            limit = factor * z
            ux = vertices[v, u + k, 0] - vertices[v, u - k, 0]
            uy = vertices[v, u + k, 1] - vertices[v, u - k, 1]
            uz = vertices[v, u + k, 2] - vertices[v, u - k, 2]
            vx = vertices[v + k, u, 0] - vertices[v - k, u, 0]
            vy = vertices[v + k, u, 1] - vertices[v - k, u, 1]
            vz = vertices[v + k, u, 2] - vertices[v - k, u, 2]
            if abs(uz) < limit and abs(vz) < limit:  # False where anything is NaN
                cx[v, u] = uy * vz - uz * vy
                cy[v, u] = uz * vx - ux * vz
                cz[v, u] = ux * vy - uy * vx
                ok[v, u] = 1.0
    half = window // 2
    sx, sy, sz, support = _box_sum(cx, half), _box_sum(cy, half), _box_sum(cz, half), _box_sum(ok, half)
    need = 0.5 * window * window
    out = np.full((h, w, 3), np.nan, dtype=np.float32)
    for v in range(h):
        for u in range(w):
            z = vertices[v, u, 2]
            if not (support[v, u] >= need and z == z):
                continue
            nx, ny, nz = sx[v, u], sy[v, u], sz[v, u]
            norm = math.sqrt(nx * nx + ny * ny + nz * nz)
            if not norm > 0:
                continue
            scale = 1.0 / norm
            if nx * vertices[v, u, 0] + ny * vertices[v, u, 1] + nz * z > 0:
                scale = -scale
            out[v, u, 0] = nx * scale
            out[v, u, 1] = ny * scale
            out[v, u, 2] = nz * scale
    return out


@njit(cache=True, nogil=True)
def vertex_map(depth, rays):
    """(H, W, 3) float32 vertices rays * depth in the optical frame, NaN where depth <= 0 (``rays`` (H, W, 3) float32)."""
    h, w = depth.shape
    out = np.empty((h, w, 3), dtype=np.float32)
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            if d > 0:
                out[v, u, 0] = rays[v, u, 0] * d
                out[v, u, 1] = rays[v, u, 1] * d
                out[v, u, 2] = rays[v, u, 2] * d
            else:
                out[v, u, 0] = np.nan
                out[v, u, 1] = np.nan
                out[v, u, 2] = np.nan
    return out


@njit(cache=True, nogil=True)
def _cells(n, factor):
    """Per sub-pixel j of an axis of n pixels: its cell c = clip(floor((j + 0.5) / f - 0.5), 0, n - 2), its offset in
    the cell clipped to [0, 1], and its parent pixel j // f."""
    cell = np.empty(n * factor, dtype=np.int64)
    offset = np.empty(n * factor, dtype=np.float64)
    parent = np.empty(n * factor, dtype=np.int64)
    for j in range(n * factor):
        x = (j + 0.5) / factor - 0.5
        c = min(max(int(math.floor(x)), 0), max(n - 2, 0))
        cell[j] = c
        offset[j] = min(max(x - c, 0.0), 1.0)
        parent[j] = j // factor
    return cell, offset, parent


@njit(cache=True, nogil=True)
def upsample_depth(depth, factor, jump_m):
    """(H f, W f) float32: ``depth`` upsampled ``factor`` times, bilinear within surfaces, nearest across gaps and jumps.

    Sub-pixel j sits at original coordinate x = (j + 0.5) / f - 0.5 (the f^2 sub-pixels tile their parent pixel). It
    lies in cell c = clip(floor(x), 0, n - 2) (pixels c and c + 1 on each axis); it is interpolated (its offset in
    the cell clipped to [0, 1], so the outer half-pixels repeat the border) when the cell's four pixels are valid
    and span less than ``jump_m``, and keeps its parent pixel j // f otherwise (0 stays 0).
    """
    h, w = depth.shape
    out = np.empty((h * factor, w * factor), dtype=np.float32)
    if h < 2 or w < 2:
        for jy in range(h * factor):
            for jx in range(w * factor):
                out[jy, jx] = depth[jy // factor, jx // factor]
        return out
    smooth = smooth_cells(depth, jump_m)
    cell_x, offset_x, parent_x = _cells(w, factor)
    cell_y, offset_y, parent_y = _cells(h, factor)
    for jy in range(h * factor):
        cy, fy, py = cell_y[jy], offset_y[jy], parent_y[jy]
        gy = 1.0 - fy
        for jx in range(w * factor):
            cx = cell_x[jx]
            if smooth[cy, cx]:
                fx = offset_x[jx]
                gx = 1.0 - fx
                out[jy, jx] = gy * (gx * depth[cy, cx] + fx * depth[cy, cx + 1]) + fy * (gx * depth[cy + 1, cx] + fx * depth[cy + 1, cx + 1])
            else:
                out[jy, jx] = depth[py, parent_x[jx]]
    return out


@njit(cache=True, nogil=True, parallel=True)
def despeckle(depth, threshold):
    """Depth with 0 where a pixel lies farther than ``threshold[v, u]`` from its 5x5 median (``fusion._despeckle``).

    The window replicates the border (``scipy.ndimage.median_filter(size=5, mode="nearest")``); no-data pixels count
    as 0. No median is formed: the median (the 13th smallest of the 25 values) exceeds d + t exactly when at least 13
    values do, and falls below d - t exactly when at least 13 values do.
    """
    h, w = depth.shape
    out = depth.copy()
    for v in prange(h):
        for u in range(w):
            d = float(depth[v, u])
            if d == 0.0:  # no data stays no data
                continue
            limit = float(threshold[v, u])
            high = d + limit
            low = d - limit
            above = 0
            below = 0
            for dv in range(-2, 3):
                vv = min(max(v + dv, 0), h - 1)
                for du in range(-2, 3):
                    x = float(depth[vv, min(max(u + du, 0), w - 1)])
                    if x > high:
                        above += 1
                    elif x < low:
                        below += 1
            if above >= 13 or below >= 13:
                out[v, u] = 0.0
    return out


@njit(cache=True, nogil=True)
def smooth_cells(depth, jump_m):
    """(H - 1, W - 1) bool: the 2x2 cell of pixels (y..y+1, x..x+1) is valid and spans less than ``jump_m``."""
    h, w = depth.shape
    smooth = np.zeros((max(h - 1, 0), max(w - 1, 0)), dtype=np.bool_)
    for y in range(h - 1):
        for x in range(w - 1):
            d00, d01, d10, d11 = depth[y, x], depth[y, x + 1], depth[y + 1, x], depth[y + 1, x + 1]
            lo = min(min(d00, d01), min(d10, d11))
            hi = max(max(d00, d01), max(d10, d11))
            smooth[y, x] = lo > 0 and hi - lo < jump_m
    return smooth


@njit(cache=True, nogil=True, parallel=True)
def integrate(depth, smooth, factor, blocks, buffers, res, voxel_m, frame_from_first, fx, fy, cx, cy, sdf_trunc_m, depth_max_m, tsdf, weight):
    """Fuse one depth frame into the TSDF voxels of ``blocks`` (KinectFusion's weighted running average, weight 1 each).

    As Open3D's ``VoxelBlockGrid.integrate`` on the depth upsampled ``factor`` times (``upsample_depth``) with the
    principal point moved by +0.5 so that its ``int(u')`` is the nearest sub-pixel (``fusion._integration_matrix``),
    but reading each voxel's sub-pixel value from the original depth (``smooth`` from ``smooth_cells``) instead of a
    materialised upsampled image. Voxel (x, y, z) of block b (local index (z res + y) res + x) sits at
    (b res + (x, y, z)) voxel_m in the first frame; it is moved into the frame by ``frame_from_first`` and projected;
    if its depth d there is valid (0 < d <= depth_max_m) and its signed distance sdf = d - z is above -sdf_trunc_m, its
    tsdf becomes (w tsdf + min(sdf, sdf_trunc) / sdf_trunc) / (w + 1) and its weight w + 1. Blocks are distinct, so the
    parallel loop over them writes each voxel once: the same input gives the same bits on any number of threads.

    blocks : (B, 3) int32 block coordinates; buffers : (B,) their buffer indices; tsdf, weight : the grid's flat buffers.
    """
    h, w = depth.shape
    r00, r01, r02, t0 = frame_from_first[0, 0], frame_from_first[0, 1], frame_from_first[0, 2], frame_from_first[0, 3]
    r10, r11, r12, t1 = frame_from_first[1, 0], frame_from_first[1, 1], frame_from_first[1, 2], frame_from_first[1, 3]
    r20, r21, r22, t2 = frame_from_first[2, 0], frame_from_first[2, 1], frame_from_first[2, 2], frame_from_first[2, 3]
    wf, hf = w * factor, h * factor
    cell_x, offset_x, parent_x = _cells(w, factor)
    cell_y, offset_y, parent_y = _cells(h, factor)
    interpolate = h >= 2 and w >= 2
    res3 = res * res * res
    # Sub-pixel coordinates u' = factor (fx x / z + cx + 0.5) = ax x / z + bx (Open3D's projection with the moved principal point).
    ax, bx, ay, by = factor * fx, factor * (cx + 0.5), factor * fy, factor * (cy + 0.5)
    for b in prange(blocks.shape[0]):
        base = buffers[b] * res3
        ox, oy, oz = blocks[b, 0] * res, blocks[b, 1] * res, blocks[b, 2] * res
        for zv in range(res):
            z = (oz + zv) * voxel_m
            for yv in range(res):
                y = (oy + yv) * voxel_m
                row = base + (zv * res + yv) * res
                for xv in range(res):
                    x = (ox + xv) * voxel_m
                    zc = r20 * x + r21 * y + r22 * z + t2
                    if not zc > 0:
                        continue
                    inv_z = 1.0 / zc
                    us = ax * (r00 * x + r01 * y + r02 * z + t0) * inv_z + bx
                    vs = ay * (r10 * x + r11 * y + r12 * z + t1) * inv_z + by
                    if not (us >= 0 and vs >= 0 and us <= wf - 1 and vs <= hf - 1):
                        continue
                    jx, jy = int(us), int(vs)
                    # The sub-pixel's value, as upsample_depth gives it.
                    d = depth[parent_y[jy], parent_x[jx]]
                    if interpolate:
                        cxl, cyl = cell_x[jx], cell_y[jy]
                        if smooth[cyl, cxl]:
                            fxo, fyo = offset_x[jx], offset_y[jy]
                            d = np.float32((1.0 - fyo) * ((1.0 - fxo) * depth[cyl, cxl] + fxo * depth[cyl, cxl + 1])
                                           + fyo * ((1.0 - fxo) * depth[cyl + 1, cxl] + fxo * depth[cyl + 1, cxl + 1]))
                    if not (d > 0 and d <= depth_max_m):
                        continue
                    sdf = d - zc
                    if sdf < -sdf_trunc_m:
                        continue
                    value = min(sdf, sdf_trunc_m) / sdf_trunc_m
                    lin = row + xv
                    old = weight[lin]
                    tsdf[lin] = (old * tsdf[lin] + value) / (old + 1.0)
                    weight[lin] = old + 1.0
    return 0


@njit(cache=True, nogil=True)
def clear_blocks(buffers, res, tsdf, weight):
    """Zero the tsdf and weight of the blocks at ``buffers`` (just activated: nothing observed yet)."""
    res3 = res * res * res
    for b in range(buffers.shape[0]):
        base = buffers[b] * res3
        for i in range(res3):
            tsdf[base + i] = 0.0
            weight[base + i] = 0.0
