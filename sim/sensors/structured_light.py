"""Structured-light sensor models: what a Kinect 360 or a Zivid ONE+ M makes of the scene.

A capture runs these stages, each a named, configurable part of
:class:`StructuredLightModel` (SI units; the camera optical frame is x right,
y down, z forward):

1. **Triangulation geometry.** The projector sits ``baseline_m`` to the camera's
   left (-x; on the forearm bracket that keeps it on the side away from the arm,
   whose casing would otherwise block its light). A pixel has depth only if the
   projector lights its surface point:
   a ray from the projector to the point must arrive unobstructed and from the
   front. Pixels it cannot light are projector shadows; they appear beside the
   edges of objects, on the side away from the projector.
2. **Disparity.** Depth is measured as disparity d = f b / z. Random noise and
   the correlated distortion field (stage 5) are added to d, which is then
   quantised to ``disparity_step_px`` (the Kinect's 1/8 px gives steps of
   z^2 / (8 f b), about 2.9 mm at 1 m).
3. **Random noise.** Axial noise sigma_z(z, theta) = a + b (z - z0)^2 +
   c z^1.5 theta^2 / (pi/2 - theta)^2 (Nguyen, Izadi & Lovell 2012 for the
   Kinect; theta is the incidence angle), converted to disparity. Lateral noise:
   each pixel measures the surface along a ray jittered by ``lateral_sigma_px``.
4. **Edges and grazing angles.** Near depth discontinuities the matching window
   straddles two surfaces: within ``edge_window_px`` of a jump a pixel is lost
   or becomes a flying pixel between the two depths, more often the nearer it
   is to the jump. Beyond ``grazing_dropout_deg`` of incidence the pattern is
   too stretched to match: no depth, with a soft ramp before it.
5. **Errors correlated across one capture.** Independent pixel noise averages
   out over the thousands of points of a plane. What does not average out:
   - a smooth disparity distortion field (low-order polynomial over the image,
     new coefficients each capture): the projector and IR camera warm up and
     their relative geometry drifts, which shifts the pattern's disparity
     smoothly across the image;
   - an apparent camera pose error: the same drift of the internal extrinsics
     moves the whole reconstruction rigidly by a fraction of a mm relative to
     the housing;
   - for the Zivid, trueness errors: a depth scale error (the internal
     calibration's baseline drifts with temperature) and a planarity error
     (a bowl-shaped depth error growing towards the image corners).
6. **Range limits**: depth outside ``[min_range_m, max_range_m]`` is dropped.

The depth image keeps 0 for no data.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib import InputError, matmul_rows

__all__ = ["StructuredLightModel", "CaptureDraw", "SensedFrame", "PixelWindow", "sense_frame", "draw_capture"]


#: The axial noise's incidence term is evaluated at most at this incidence (radians): it grows without bound towards 90 deg.
MAX_INCIDENCE_RAD = float(np.radians(89.0))


@dataclass(frozen=True)
class StructuredLightModel:
    """Parameters of a structured-light sensor (SI units unless the name says otherwise).

    The stages are those of the module docstring; frames are the camera optical frame (x right, y down, z forward).

    Attributes
    ----------
    baseline_m : float, metres
        Projector-camera baseline; the projector sits this far to the camera's left (-x).
    disparity_step_px : float, pixels
        Disparity quantum (0: no quantisation).
    min_range_m, max_range_m : float, metres
        Depth outside this range is dropped.
    sigma_a_m : float, metres
        Constant term a of the axial noise ``sigma_z = a + b (z - z0)^2 + c z^1.5 theta^2 / (pi/2 - theta)^2``.
    sigma_b_per_m : float, 1/metre
        Its quadratic term b (``b (z - z0)^2`` in metres).
    z0_m : float, metres
        Depth of the axial noise's minimum.
    sigma_grazing_m : float, m^-0.5
        Its incidence term c (``c z^1.5 ...`` in metres).
    lateral_sigma_px : float, pixels
        Jitter of each pixel's ray.
    edge_window_px : int, pixels
        Within this distance of a depth jump a pixel may be lost or flying.
    edge_jump_m : float, metres
        Smallest depth difference between neighbours that counts as a jump.
    edge_drop_prob, edge_flying_prob : float, probabilities
        Chance (next to the jump, falling off with distance from it) that a pixel is lost, or a flying pixel.
    grazing_soft_deg, grazing_dropout_deg : float, degrees
        Incidence angles where the dropout ramp starts, and beyond which no depth is measured.
    distortion_sigma_px : tuple of 6 float, pixels
        Sigma of each Legendre coefficient (terms 1, x, y, x^2, xy, y^2 over the image) of the per-capture
        disparity distortion field.
    pose_sigma_rad : float, radians
        Per-axis sigma of the apparent camera rotation error, per capture.
    pose_sigma_m : float, metres
        Per-axis sigma of the apparent camera translation error, per capture.
    scale_sigma : float, dimensionless
        Sigma of the relative depth scale error, per capture (Zivid trueness).
    planarity_sigma_m : float, metres
        Sigma of the bowl-shaped depth error's amplitude, per capture (Zivid trueness).
    frame_distortion_sigma_px : float, pixels
        Frame-to-frame jitter of the distortion field's coefficients within a scan.
    """

    baseline_m: float
    disparity_step_px: float
    min_range_m: float
    max_range_m: float
    sigma_a_m: float
    sigma_b_per_m: float
    z0_m: float
    sigma_grazing_m: float
    lateral_sigma_px: float
    edge_window_px: int
    edge_jump_m: float
    edge_drop_prob: float
    edge_flying_prob: float
    grazing_soft_deg: float
    grazing_dropout_deg: float
    distortion_sigma_px: tuple[float, ...]  # per Legendre term: 1, x, y, x^2, xy, y^2
    pose_sigma_rad: float
    pose_sigma_m: float
    scale_sigma: float = 0.0
    planarity_sigma_m: float = 0.0
    frame_distortion_sigma_px: float = 0.0  # frame-to-frame jitter of the field within a scan

    def sigma_z_m(self, z_m: np.ndarray, incidence_rad: np.ndarray | float = 0.0) -> np.ndarray:
        """Axial noise (metres) at depth z and incidence angle theta."""
        z = np.asarray(z_m, float)
        th = np.clip(np.asarray(incidence_rad, float), 0.0, MAX_INCIDENCE_RAD)
        return self.sigma_a_m + self.sigma_b_per_m * (z - self.z0_m) ** 2 + self.sigma_grazing_m * z**1.5 * th**2 / (np.pi / 2 - th) ** 2

    def quantisation_step_m(self, z_m: float, fx_px: float) -> float:
        """Depth step of one disparity quantum at depth z: z^2 step / (f b)."""
        return z_m**2 * self.disparity_step_px / (fx_px * self.baseline_m)

    def without_noise(self) -> "StructuredLightModel":
        """The same geometry (shadows, ranges, grazing limit) without any random or correlated error."""
        return replace(
            self, disparity_step_px=0.0, sigma_a_m=0.0, sigma_b_per_m=0.0, sigma_grazing_m=0.0, lateral_sigma_px=0.0,
            edge_drop_prob=0.0, edge_flying_prob=0.0, grazing_soft_deg=self.grazing_dropout_deg,
            distortion_sigma_px=tuple(0.0 for _ in self.distortion_sigma_px), pose_sigma_rad=0.0, pose_sigma_m=0.0,
            scale_sigma=0.0, planarity_sigma_m=0.0, frame_distortion_sigma_px=0.0,
        )

    def random_only(self) -> "StructuredLightModel":
        """The same sensor without the errors correlated across a capture (stage 5)."""
        return replace(self, distortion_sigma_px=tuple(0.0 for _ in self.distortion_sigma_px), pose_sigma_rad=0.0, pose_sigma_m=0.0,
                       scale_sigma=0.0, planarity_sigma_m=0.0, frame_distortion_sigma_px=0.0)

    def correlated_only(self) -> "StructuredLightModel":
        """Only the errors correlated across a capture (stage 5), on the noise-free geometry."""
        quiet = self.without_noise()
        return replace(quiet, distortion_sigma_px=self.distortion_sigma_px, pose_sigma_rad=self.pose_sigma_rad, pose_sigma_m=self.pose_sigma_m,
                       scale_sigma=self.scale_sigma, planarity_sigma_m=self.planarity_sigma_m, frame_distortion_sigma_px=self.frame_distortion_sigma_px)

    def scaled(self, factor: float) -> "StructuredLightModel":
        """Every random and correlated error sigma multiplied by ``factor`` (geometry, quantisation and edges unchanged)."""
        if not (np.isfinite(factor) and factor >= 0):
            raise InputError(f"noise scale must be a finite number >= 0, got {factor}")
        return replace(
            self, sigma_a_m=self.sigma_a_m * factor, sigma_b_per_m=self.sigma_b_per_m * factor, sigma_grazing_m=self.sigma_grazing_m * factor,
            lateral_sigma_px=self.lateral_sigma_px * factor, distortion_sigma_px=tuple(v * factor for v in self.distortion_sigma_px),
            pose_sigma_rad=self.pose_sigma_rad * factor, pose_sigma_m=self.pose_sigma_m * factor, scale_sigma=self.scale_sigma * factor,
            planarity_sigma_m=self.planarity_sigma_m * factor, frame_distortion_sigma_px=self.frame_distortion_sigma_px * factor,
        )

    def describe(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class CaptureDraw:
    """The correlated errors of one capture (or one scan): drawn once, shared by its frames."""

    distortion_px: np.ndarray  # (6,) Legendre coefficients of the disparity field
    pose_error: np.ndarray  # (4,4) apparent_from_nominal camera frame
    scale: float
    planarity_m: float


def row_norms(v: np.ndarray) -> np.ndarray:
    """(N,) Euclidean norms of the rows of an (N,3) array: ``np.linalg.norm(v, axis=1)`` to the bit
    (it sums the squares x, y, z in order), without its (N,3) temporary."""
    out = np.multiply(v[:, 0], v[:, 0])
    sq = np.multiply(v[:, 1], v[:, 1])
    out += sq
    np.multiply(v[:, 2], v[:, 2], out=sq)
    out += sq
    return np.sqrt(out, out=out)


def _small_rotation(rotvec: np.ndarray) -> np.ndarray:
    # Rodrigues' formula, kept rather than calib.matrix_from_rotvec (through a quaternion): the two differ in
    # the last bits, and this rotation is the capture's apparent pose error, so every noisy cloud would change.
    angle = np.linalg.norm(rotvec)
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def draw_capture(model: StructuredLightModel, rng: np.random.Generator) -> CaptureDraw:
    """Draw the correlated errors of one capture."""
    coeffs = rng.standard_normal(len(model.distortion_sigma_px)) * np.asarray(model.distortion_sigma_px)
    pose = np.eye(4)
    pose[:3, :3] = _small_rotation(rng.standard_normal(3) * model.pose_sigma_rad)
    pose[:3, 3] = rng.standard_normal(3) * model.pose_sigma_m
    return CaptureDraw(coeffs, pose, float(1.0 + rng.standard_normal() * model.scale_sigma), float(rng.standard_normal() * model.planarity_sigma_m))


@dataclass(frozen=True, eq=False)
class SensedFrame:
    """One measured frame. depth_m (H,W): metres, 0 = no data; the masks say why a pixel has none."""

    depth_m: np.ndarray
    ideal_depth_m: np.ndarray
    body: np.ndarray
    shadow: np.ndarray
    grazing: np.ndarray
    edge_lost: np.ndarray
    flying: np.ndarray
    stats: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PixelWindow:
    """A rectangle of a camera's image: columns ``u0 .. u0 + width_px - 1`` and rows ``v0 .. v0 + height_px - 1``.

    A scan that fuses only the volume around the target renders, senses and fuses only the pixels that see it
    (``sim.twin.capture``). The window's own pinhole is the camera's with the principal point moved by
    (-u0, -v0) (:meth:`intrinsics_of`); the sensor's image-wide errors (the distortion field, the Zivid's
    planarity) keep their full-image coordinates.
    """

    u0: int
    v0: int
    width_px: int
    height_px: int

    def __post_init__(self) -> None:
        if min(self.u0, self.v0) < 0 or min(self.width_px, self.height_px) < 1:
            raise InputError(f"a pixel window needs u0, v0 >= 0 and a size of at least 1 x 1 pixel, got {self}")

    @classmethod
    def full(cls, intrinsics) -> "PixelWindow":
        """The whole image."""
        return cls(0, 0, intrinsics.width_px, intrinsics.height_px)

    def fits(self, intrinsics) -> bool:
        return self.u0 + self.width_px <= intrinsics.width_px and self.v0 + self.height_px <= intrinsics.height_px

    def intrinsics_of(self, intrinsics):
        """The window's own intrinsics (pixels): the same focal lengths, the principal point moved by (-u0, -v0)."""
        return replace(intrinsics, width_px=self.width_px, height_px=self.height_px, cx_px=intrinsics.cx_px - self.u0, cy_px=intrinsics.cy_px - self.v0)

    def embed(self, image: np.ndarray, shape: tuple[int, int], fill) -> np.ndarray:
        """``image`` (the window's pixels) placed in a full image of ``shape``, ``fill`` elsewhere."""
        out = np.full(shape, fill, dtype=image.dtype)
        out[self.v0:self.v0 + self.height_px, self.u0:self.u0 + self.width_px] = image
        return out


def _legendre_field(coeffs: np.ndarray, intrinsics, window: PixelWindow | None = None) -> np.ndarray:
    """(h,w) sum of ``coeffs`` times the Legendre terms 1, x, y, x^2, xy, y^2 over the image (x, y in [-1, 1]),
    at the pixels of ``window`` (default: the whole image, (H, W)).

    Each pixel gets exactly the sum ``((((c0 + c1 x) + c2 y) + c3 P2(x)) + c4 xy) + c5 P2(y)``, the
    terms of one variable computed once per column or row and broadcast.
    """
    window = window or PixelWindow.full(intrinsics)
    u = (np.arange(window.u0, window.u0 + window.width_px) - intrinsics.cx_px) / (intrinsics.width_px / 2)
    v = (np.arange(window.v0, window.v0 + window.height_px) - intrinsics.cy_px) / (intrinsics.height_px / 2)
    shape = (window.height_px, window.width_px)
    terms = [
        lambda: np.ones(window.width_px)[None, :],
        lambda: u[None, :],
        lambda: v[:, None],
        lambda: (1.5 * u**2 - 0.5)[None, :],
        lambda: np.multiply(u[None, :], v[:, None]),
        lambda: (1.5 * v**2 - 0.5)[:, None],
    ]
    out = np.zeros(shape)
    for c, term in zip(coeffs, terms):
        t = term()
        out += (t * c) if t.shape == shape else np.broadcast_to(c * t, shape)
    return out


# Exact numpy versions of the few image filters the model needs (scipy.ndimage's semantics, in place
# and without its per-call overheads). For a maximum or minimum, scipy's default 'reflect' border only
# repeats pixels already in the window, so the window is simply cut at the border.

def _sliding(a: np.ndarray, half: int, op, axis: int) -> np.ndarray:
    out = a.copy()
    n = a.shape[axis]
    for k in range(1, min(half, n - 1) + 1):
        lo = [slice(None)] * a.ndim
        hi = [slice(None)] * a.ndim
        lo[axis], hi[axis] = slice(0, n - k), slice(k, n)
        op(out[tuple(lo)], a[tuple(hi)], out=out[tuple(lo)])
        op(out[tuple(hi)], a[tuple(lo)], out=out[tuple(hi)])
    return out


def _max_filter(a: np.ndarray, size: int) -> np.ndarray:
    """``scipy.ndimage.maximum_filter(a, size)`` for an odd size."""
    return _sliding(_sliding(a, size // 2, np.maximum, 0), size // 2, np.maximum, 1)


def _min_filter(a: np.ndarray, size: int) -> np.ndarray:
    """``scipy.ndimage.minimum_filter(a, size)`` for an odd size."""
    return _sliding(_sliding(a, size // 2, np.minimum, 0), size // 2, np.minimum, 1)


def _cross_neighbours(mask: np.ndarray, op) -> np.ndarray:
    """``op`` (np.logical_and or np.logical_or) of each pixel with its four neighbours in the image (the
    border counts as True for an erosion and as False for a dilation: it changes nothing)."""
    out = mask.copy()
    for axis in (0, 1):
        n = mask.shape[axis]
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(0, n - 1), slice(1, n)
        op(out[tuple(lo)], mask[tuple(hi)], out=out[tuple(lo)])
        op(out[tuple(hi)], mask[tuple(lo)], out=out[tuple(hi)])
    return out


def _erode_cross(mask: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.binary_erosion(mask, iterations=1, border_value=1)`` (the default cross structure)."""
    return _cross_neighbours(mask, np.logical_and)


def _dilate_cross(mask: np.ndarray, iterations: int) -> np.ndarray:
    """``scipy.ndimage.binary_dilation(mask, iterations=iterations)`` (cross structure, iterations >= 1)."""
    for _ in range(iterations):
        mask = _cross_neighbours(mask, np.logical_or)
    return mask


def _squared_distance_to(features: np.ndarray, radius: int) -> np.ndarray:
    """(H,W) int: squared Euclidean distance (pixels) to the nearest True pixel of ``features`` where it is
    at most ``radius`` (what ``scipy.ndimage.distance_transform_edt(~features) ** 2`` gives there), a larger
    value elsewhere.

    Separable, as exact squared distance transforms are: the minimum of dx^2 + dy^2 over the features in
    the (2r+1)^2 box is the minimum over dy of dy^2 plus the row minimum of dx^2, and the box holds the
    disk of radius r.
    """
    far = radius * radius + 1
    feature = np.where(features, 0, far).astype(np.int32)
    rows = feature.copy()
    for k in range(1, min(radius, features.shape[1] - 1) + 1):
        np.minimum(rows[:, :-k], feature[:, k:] + k * k, out=rows[:, :-k])
        np.minimum(rows[:, k:], feature[:, :-k] + k * k, out=rows[:, k:])
    out = rows.copy()
    for k in range(1, min(radius, features.shape[0] - 1) + 1):
        np.minimum(out[:-k], rows[k:] + k * k, out=out[:-k])
        np.minimum(out[k:], rows[:-k] + k * k, out=out[k:])
    return np.minimum(out, far, out=out)


def sense_frame(world, intrinsics, model: StructuredLightModel, *, rng: np.random.Generator, draw: CaptureDraw | None = None,
                window: PixelWindow | None = None) -> SensedFrame:
    """Measure one frame of ``world`` (a ``RaycastWorld`` in the nominal camera frame).

    Parameters
    ----------
    world : object with ``cast(origins, directions) -> (t, normals, body)`` in the nominal camera optical frame
        (and, optionally, ``blocked_before(origin, directions, margin_m) -> (N,) bool``, which answers the
        projector-shadow test ``isfinite(t) & ((1 - t) |d| > margin_m)`` without casting every ray)
    intrinsics : ``CameraIntrinsics``
    rng : per-frame random draws (pixel noise, lateral jitter, edge effects)
    draw : the capture's correlated errors (``draw_capture``); None for none
    window : PixelWindow, optional
        Only these pixels are measured, and the frame's images are the window's (``window.intrinsics_of(intrinsics)``
        is their pinhole); default the whole image. Its pixels see what the whole image's would, but the random draws
        are the window's and its filters stop at its border.
    """
    # numba, a twin dependency, imported here: the calibrator's commands build their parser without it (cubecal[twin])
    from ._sensor_kernels import back_lit, depth_from_disparity, flying_depth, surface_points, trueness

    full = intrinsics
    if window is not None:
        if not window.fits(full):
            raise InputError(f"the pixel window {window} does not fit the {full.width_px} x {full.height_px} image")
        intrinsics = window.intrinsics_of(full)
    h, w = intrinsics.height_px, intrinsics.width_px
    f = intrinsics.fx_px
    b = model.baseline_m
    pose = draw.pose_error if draw is not None else np.eye(4)
    # The apparent camera (pose error applied) looks into the nominal-frame world.
    nominal_from_apparent = np.linalg.inv(pose)
    origin = nominal_from_apparent[:3, 3]
    nominal_from_apparent_t = nominal_from_apparent[:3, :3].T

    def pixel_uv(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Column and row (float) of flat pixel indices."""
        row, column = np.divmod(pixels, w)
        return column.astype(float), row.astype(float)

    def cast_pixels(uu: np.ndarray | None, vv: np.ndarray | None):
        """Cast the rays through (uu, vv), or through every pixel (row by row) if None."""
        n = h * w if uu is None else len(uu)
        dirs = np.empty((n, 3))
        block = 1 << 15
        for s in range(0, n, block):
            e = min(s + block, n)
            bu, bv = pixel_uv(np.arange(s, e)) if uu is None else (uu[s:e], vv[s:e])
            rays = np.empty((e - s, 3))
            np.divide(bu - intrinsics.cx_px, f, out=rays[:, 0])
            np.divide(bv - intrinsics.cy_px, intrinsics.fy_px, out=rays[:, 1])
            rays[:, 2] = 1.0
            dirs[s:e] = matmul_rows(rays, nominal_from_apparent_t)
        return (dirs, *world.cast(np.broadcast_to(origin, dirs.shape), dirs))

    dirs, t, normals, body = cast_pixels(None, None)
    if model.lateral_sigma_px > 0:
        # Lateral noise is where a depth edge is seen (Nguyen et al. measure it as the scatter of edge
        # pixels): near a jump each pixel takes the depth along a ray jittered by lateral_sigma_px, so
        # silhouettes are ragged. Smooth surfaces are averaged by the matching window instead.
        z0 = np.where(np.isfinite(t), t, 0.0).reshape(h, w)
        zmax = _max_filter(z0, 3)
        zmin = _min_filter(np.where(z0 > 0, z0, np.inf), 3)
        jump = (z0 > 0) & ((zmax - np.where(np.isfinite(zmin), zmin, 0.0)) > model.edge_jump_m)
        band = _dilate_cross(jump, int(np.ceil(3 * model.lateral_sigma_px))) if jump.any() else jump
        idx = np.nonzero(band.reshape(-1))[0]
        if len(idx):
            du = rng.standard_normal(len(idx)) * model.lateral_sigma_px
            dv = rng.standard_normal(len(idx)) * model.lateral_sigma_px
            bu, bv = pixel_uv(idx)
            d2, t2, n2, b2 = cast_pixels(bu + du, bv + dv)
            dirs[idx], t[idx], normals[idx], body[idx] = d2, t2, n2, b2
    hit = np.isfinite(t)
    # Per ray, in one compiled pass (_sensor_kernels: bit for bit what the numpy form computed): the depth
    # (rays have unit z in the apparent frame: t is its depth), the incidence angle at the camera, and, written over the
    # rays (not needed any more), the vector from the projector, b to the left, to the surface point.
    projector = origin + nominal_from_apparent[:3, :3] @ np.array([-b, 0.0, 0.0])
    z, cos_inc = surface_points(t, normals, dirs, origin, projector)
    incidence = np.arccos(cos_inc)
    del cos_inc
    to_point = dirs
    del dirs

    # 1. Projector shadows: the projector must see the point unobstructed and from the front.
    shadow = np.zeros(len(t), bool)
    every = bool(hit.all())  # then the rows need no gathering
    idx = slice(None) if every else np.nonzero(hit)[0]
    if every or len(idx):
        to_hit = to_point if every else to_point[idx]
        if hasattr(world, "blocked_before"):
            blocked = world.blocked_before(projector, to_hit, 2e-4)
        else:
            ts, _, _ = world.cast(np.broadcast_to(projector, to_hit.shape), to_hit)
            blocked = np.isfinite(ts) & ((1.0 - ts) * row_norms(to_hit) > 2e-4)
            del ts
        shadow[idx] = blocked | back_lit(normals, to_point, np.zeros(0, np.intp) if every else idx)
    del to_point, normals

    # 4b. Grazing dropouts (soft ramp), then 2-3, 5. disparity with noise and the distortion field, then quantisation:
    # one compiled pass over the pixels, with the frame's draws made here, in the order the model has always drawn them.
    grazing_draw = rng.random((h, w))
    noise_draw = rng.standard_normal((h, w))
    field_px = None
    if draw is not None and np.any(draw.distortion_px):
        coeffs = draw.distortion_px
        if model.frame_distortion_sigma_px > 0:
            coeffs = coeffs + rng.standard_normal(len(coeffs)) * model.frame_distortion_sigma_px
        field_px = _legendre_field(coeffs, full, window)
    ideal, valid, grazing, measured = depth_from_disparity(
        z, hit, incidence, z**1.5, grazing_draw.reshape(-1), noise_draw.reshape(-1),  # z >= 0 (ray casts): z**1.5 is ideal**1.5 where valid
        np.zeros(1) if field_px is None else field_px.reshape(-1), field_px is not None,
        model.sigma_a_m, model.sigma_b_per_m, model.z0_m, model.sigma_grazing_m, f * b, f, b,
        model.grazing_soft_deg, max(model.grazing_dropout_deg - model.grazing_soft_deg, 1e-9), model.grazing_dropout_deg,
        MAX_INCIDENCE_RAD, model.disparity_step_px)
    del grazing_draw, noise_draw, field_px, incidence, z
    ideal, valid, grazing, measured = (a.reshape(h, w) for a in (ideal, valid, grazing, measured))

    # 4a. Depth edges: lost or flying pixels within the matching window.
    edge_lost = np.zeros((h, w), bool)
    flying = np.zeros((h, w), bool)
    if model.edge_window_px > 0 and (model.edge_drop_prob > 0 or model.edge_flying_prob > 0):
        # Jumps: depth discontinuities, and the borders of lit surface (shadows, no return). Grazing
        # dropouts are a failure of the pattern, not an edge, so they do not spread.
        lit = valid & ~shadow.reshape(h, w)
        filled = np.where(lit, ideal, np.max(ideal) + 1.0)
        zmax = _max_filter(np.where(lit, ideal, 0.0), 3)
        zmin = _min_filter(filled, 3)
        jump = lit & (((zmax - zmin) > model.edge_jump_m) | ~_erode_cross(lit))
        del zmax, zmin
        if jump.any():
            # Only distances within the window matter: exact squared distances up to it, as integers.
            d2 = _squared_distance_to(jump, model.edge_window_px)
            near = valid & (d2 <= model.edge_window_px**2)
            # weight = exp(-dist / scale), per possible distance (dist^2 is an integer)
            weight_of = np.exp(-np.sqrt(np.arange(model.edge_window_px**2 + 2, dtype=float)) / max(model.edge_window_px / 2.0, 0.5))
            weight = weight_of[d2]
            r = rng.random((h, w))
            edge_lost = near & (r < model.edge_drop_prob * weight)
            flying = near & ~edge_lost & (r < (model.edge_drop_prob + model.edge_flying_prob) * weight)
            if flying.any():
                k = 2 * model.edge_window_px + 1
                wmax = _max_filter(np.where(valid, ideal, 0.0), k)
                wmin = _min_filter(filled, k)
                mix = rng.random((h, w))
                measured = flying_depth(flying, wmin, wmax, mix, measured)

    # 5. Zivid trueness: scale and planarity.
    if draw is not None and (draw.scale != 1.0 or draw.planarity_m != 0.0):
        xn = (np.arange(w) - intrinsics.cx_px) / (full.width_px / 2)
        yn = (np.arange(h) - intrinsics.cy_px) / (full.height_px / 2)
        measured = trueness(measured, draw.scale, draw.planarity_m, xn, yn)

    lost = ~valid | shadow.reshape(h, w) | grazing | edge_lost
    measured = np.where(lost, 0.0, measured)
    measured[(measured < model.min_range_m) | (measured > model.max_range_m)] = 0.0
    stats = {
        "valid_px": int(np.count_nonzero(measured)),
        "shadow_px": int(np.count_nonzero(shadow.reshape(h, w) & valid)),
        "grazing_px": int(np.count_nonzero(grazing)),
        "edge_lost_px": int(np.count_nonzero(edge_lost)),
        "flying_px": int(np.count_nonzero(flying & ~lost)),
    }
    return SensedFrame(measured, ideal, np.where(valid, body.reshape(h, w), -1), shadow.reshape(h, w) & valid, grazing, edge_lost, flying & ~lost, stats)
