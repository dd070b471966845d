"""Compiled per-pixel loops of the structured-light sensor model (``sim.sensors.structured_light``), with numba.

Why: a Zivid frame has 2.3 M pixels, and the model's numpy form made some forty passes over them, one temporary
array each, for a few additions and products per pixel. Each loop here makes one pass.

**The same bits as the numpy form.** Every loop computes what the numpy expression it replaces computes, operation
for operation and in the same order (additions are not reassociated, no product is fused into an FMA: numba compiles
without fast-math), so a frame is bit-identical to the numpy model's, and the twin's golden numbers do not move.
The transcendental functions (``arccos``, the power ``z**1.5``) stay with numpy, whose SIMD loops are faster than a
call per pixel and are kept where they were. Where numpy sums three products, the order is numpy's: ``np.einsum
("ij,ij->i")`` adds the third product to the first, then the second (``(a + c) + b``), and ``row_norms`` adds them in
order. The random draws stay with the caller's generator, drawn where the numpy model drew them, and are handed in.

The image filters (a maximum or minimum over a square window, the cross-shaped erosion) stay numpy's: they are a few
whole-array passes of numpy's vector loops, bound by memory, and a compiled loop was no faster on a Zivid-sized image.

``cache=True`` keeps the compiled code in ``__pycache__`` beside this file, so only the first process after an install
compiles (a few seconds).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["ray_block", "surface_points", "back_lit", "depth_from_disparity", "flying_depth", "trueness"]


@njit(cache=True, nogil=True)
def ray_block(origins, directions):
    """(N, 6) float32 rays (origin, direction) for Open3D's ray caster, each coordinate rounded to float32 as numpy's
    assignment rounds it; ``origins`` may be a broadcast view (N, 3) of one origin."""
    n = directions.shape[0]
    rays = np.empty((n, 6), np.float32)
    for i in range(n):
        for j in range(3):
            rays[i, j] = np.float32(origins[i, j])
            rays[i, 3 + j] = np.float32(directions[i, j])
    return rays


@njit(cache=True, nogil=True)
def surface_points(t, normals, dirs, origin, projector):
    """Per ray: its depth ``z`` (``t`` where finite, else 0), the clipped cosine of its incidence (``clip(|n . d| / |d|,
    0, 1)``) and, written over ``dirs``, the vector from the projector to its surface point (``d z + origin - projector``).

    Returns (z (N,), cos_incidence (N,)); ``dirs`` (N, 3) holds the projector-to-point vectors afterwards.
    """
    n = t.shape[0]
    z = np.empty(n)
    cosine = np.empty(n)
    ox, oy, oz = origin[0], origin[1], origin[2]
    px, py, pz = projector[0], projector[1], projector[2]
    for i in range(n):
        ti = t[i]
        zi = ti if np.isfinite(ti) else 0.0
        z[i] = zi
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        dot = (normals[i, 0] * dx + normals[i, 2] * dz) + normals[i, 1] * dy  # np.einsum's order
        norm = np.sqrt((dx * dx + dy * dy) + dz * dz)  # row_norms' order
        c = abs(dot) / norm
        if c != c:
            cosine[i] = c
        else:
            cosine[i] = min(max(c, 0.0), 1.0)
        dirs[i, 0] = (dx * zi + ox) - px
        dirs[i, 1] = (dy * zi + oy) - py
        dirs[i, 2] = (dz * zi + oz) - pz
    return z, cosine


@njit(cache=True, nogil=True)
def back_lit(normals, to_point, rows):
    """(len(rows),) bool: the projector lights surface point ``rows[k]`` from behind (``n . (-p) <= 0``, summed as
    ``np.einsum`` sums it); ``rows`` empty means every row."""
    every = rows.shape[0] == 0
    m = to_point.shape[0] if every else rows.shape[0]
    out = np.empty(m, np.bool_)
    for k in range(m):
        i = k if every else rows[k]
        qx, qy, qz = -to_point[i, 0], -to_point[i, 1], -to_point[i, 2]
        out[k] = (normals[i, 0] * qx + normals[i, 2] * qz) + normals[i, 1] * qy <= 0.0
    return out


@njit(cache=True, nogil=True)
def depth_from_disparity(z, hit, incidence, z15, uniform, normal, field, has_field, a, b, z0, c, fb, f, baseline, soft_deg, ramp_span_deg,
                         dropout_deg, max_theta, step):
    """Stages 2-3, 4b and 5 (the distortion field) of the model per pixel, as ``sense_frame``'s numpy form computes them.

    z, incidence (N,): the ray's depth (0 for none) and incidence (radians); z15 (N,): ``ideal ** 1.5``; uniform,
    normal (N,): the frame's draws for the grazing ramp and the disparity noise; field (N,): the distortion field
    (pixels; read only if ``has_field``). Returns (ideal (N,), valid (N,) bool, grazing (N,) bool, measured (N,)).
    """
    n = z.shape[0]
    ideal = np.empty(n)
    valid = np.empty(n, np.bool_)
    grazing = np.empty(n, np.bool_)
    measured = np.empty(n)
    half_pi = np.pi / 2
    to_deg = 180.0 / np.pi
    for i in range(n):
        zi = z[i]
        ok = hit[i] and zi > 0
        valid[i] = ok
        zi = zi if ok else 0.0
        ideal[i] = zi
        th = incidence[i]
        deg = th * to_deg  # np.degrees
        r = (deg - soft_deg) / ramp_span_deg
        if r == r:
            r = min(max(r, 0.0), 1.0)
        grazing[i] = ok and ((deg >= dropout_deg) or (uniform[i] < r))
        if th == th:
            th = min(max(th, 0.0), max_theta)
        e = zi - z0
        g = half_pi - th
        sigma = (a + b * (e * e)) + ((c * z15[i]) * (th * th)) / (g * g)
        w = zi if ok else 1.0
        disparity = fb / w if ok else 0.0
        noise = (((normal[i] * sigma) * f) * baseline) / (w * w)
        d = disparity + noise
        d = d + (field[i] if has_field else 0.0)
        if step > 0:
            d = np.rint(d / step) * step
        measured[i] = fb / (d if d > 0 else 1.0) if (ok and d > 0) else 0.0
    return ideal, valid, grazing, measured


@njit(cache=True, nogil=True)
def flying_depth(flying, wmin, wmax, mix, measured):
    """``where(flying, wmin + mix (wmax - wmin), measured)``, in place on ``measured`` (all (H, W))."""
    h, w = measured.shape
    for y in range(h):
        for x in range(w):
            if flying[y, x]:
                measured[y, x] = wmin[y, x] + mix[y, x] * (wmax[y, x] - wmin[y, x])
    return measured


@njit(cache=True, nogil=True)
def trueness(measured, scale, planarity_m, xn, yn):
    """The Zivid's trueness errors: ``where(measured > 0, measured scale + planarity_m (xn^2 + yn^2) / 2, 0)`` over the
    image (xn (W,), yn (H,) the normalised pixel coordinates), in place on ``measured`` (H, W)."""
    h, w = measured.shape
    for y in range(h):
        y2 = yn[y] * yn[y]
        for x in range(w):
            m = measured[y, x]
            if m > 0:
                measured[y, x] = m * scale + planarity_m * ((xn[x] * xn[x] + y2) / 2.0)
            else:
                measured[y, x] = 0.0
    return measured
