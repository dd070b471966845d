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

__all__ = ["StructuredLightModel", "CaptureDraw", "SensedFrame", "sense_frame", "draw_capture"]


@dataclass(frozen=True)
class StructuredLightModel:
    """Parameters of a structured-light sensor (SI units unless the name says otherwise)."""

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
        th = np.clip(np.asarray(incidence_rad, float), 0.0, np.radians(89.0))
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
            raise ValueError(f"noise scale must be a finite number >= 0, got {factor}")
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


def _small_rotation(rotvec: np.ndarray) -> np.ndarray:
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


def _legendre_field(coeffs: np.ndarray, intrinsics) -> np.ndarray:
    u = (np.arange(intrinsics.width_px) - intrinsics.cx_px) / (intrinsics.width_px / 2)
    v = (np.arange(intrinsics.height_px) - intrinsics.cy_px) / (intrinsics.height_px / 2)
    x, y = np.meshgrid(u, v)
    basis = [np.ones_like(x), x, y, 1.5 * x**2 - 0.5, x * y, 1.5 * y**2 - 0.5]
    return sum(c * b for c, b in zip(coeffs, basis))


def sense_frame(world, intrinsics, model: StructuredLightModel, *, rng: np.random.Generator, draw: CaptureDraw | None = None) -> SensedFrame:
    """Measure one frame of ``world`` (a ``RaycastWorld`` in the nominal camera frame).

    Parameters
    ----------
    world : object with ``cast(origins, directions) -> (t, normals, body)`` in the nominal camera optical frame
    intrinsics : ``CameraIntrinsics``
    rng : per-frame random draws (pixel noise, lateral jitter, edge effects)
    draw : the capture's correlated errors (``draw_capture``); None for none
    """
    from scipy import ndimage

    h, w = intrinsics.height_px, intrinsics.width_px
    f = intrinsics.fx_px
    b = model.baseline_m
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    pose = draw.pose_error if draw is not None else np.eye(4)
    # The apparent camera (pose error applied) looks into the nominal-frame world.
    nominal_from_apparent = np.linalg.inv(pose)
    origin = nominal_from_apparent[:3, 3]

    def cast_pixels(uu: np.ndarray, vv: np.ndarray):
        rays = np.stack([(uu - intrinsics.cx_px) / f, (vv - intrinsics.cy_px) / intrinsics.fy_px, np.ones_like(uu)], axis=-1).reshape(-1, 3)
        dirs = rays @ nominal_from_apparent[:3, :3].T
        return (dirs, *world.cast(np.broadcast_to(origin, dirs.shape), dirs))

    dirs, t, normals, body = cast_pixels(u, v)
    if model.lateral_sigma_px > 0:
        # Lateral noise is where a depth edge is seen (Nguyen et al. measure it as the scatter of edge
        # pixels): near a jump each pixel takes the depth along a ray jittered by lateral_sigma_px, so
        # silhouettes are ragged. Smooth surfaces are averaged by the matching window instead.
        z0 = np.where(np.isfinite(t), t, 0.0).reshape(h, w)
        zmax = ndimage.maximum_filter(z0, size=3)
        zmin = ndimage.minimum_filter(np.where(z0 > 0, z0, np.inf), size=3)
        jump = (z0 > 0) & ((zmax - np.where(np.isfinite(zmin), zmin, 0.0)) > model.edge_jump_m)
        band = ndimage.binary_dilation(jump, iterations=int(np.ceil(3 * model.lateral_sigma_px))) if jump.any() else jump
        idx = np.nonzero(band.reshape(-1))[0]
        if len(idx):
            du = rng.standard_normal(len(idx)) * model.lateral_sigma_px
            dv = rng.standard_normal(len(idx)) * model.lateral_sigma_px
            d2, t2, n2, b2 = cast_pixels(u.reshape(-1)[idx] + du, v.reshape(-1)[idx] + dv)
            dirs[idx], t[idx], normals[idx], body[idx] = d2, t2, n2, b2
    hit = np.isfinite(t)
    z = np.where(hit, t, 0.0)  # rays have unit z in the apparent frame: t is its depth
    points = origin + dirs * np.where(hit, t, 0.0)[:, None]

    # 1. Projector shadows: the projector, b to the left, must see the point unobstructed and from the front.
    projector = origin + nominal_from_apparent[:3, :3] @ np.array([-b, 0.0, 0.0])
    to_point = points - projector
    shadow = np.zeros(len(t), bool)
    idx = np.nonzero(hit)[0]
    if len(idx):
        ts, _, _ = world.cast(np.broadcast_to(projector, (len(idx), 3)), to_point[idx])
        dist = np.linalg.norm(to_point[idx], axis=1)
        blocked = np.isfinite(ts) & ((1.0 - ts) * dist > 2e-4)
        back_lit = np.einsum("ij,ij->i", normals[idx], -to_point[idx]) <= 0
        shadow[idx] = blocked | back_lit
    # Incidence angle at the camera.
    cos_inc = np.abs(np.einsum("ij,ij->i", normals, dirs)) / np.linalg.norm(dirs, axis=1)
    incidence = np.arccos(np.clip(cos_inc, 0.0, 1.0))

    z_img = z.reshape(h, w)
    valid = hit.reshape(h, w) & (z_img > 0)
    ideal = np.where(valid, z_img, 0.0)

    # 4b. Grazing dropouts, soft ramp.
    inc_deg = np.degrees(incidence).reshape(h, w)
    ramp = np.clip((inc_deg - model.grazing_soft_deg) / max(model.grazing_dropout_deg - model.grazing_soft_deg, 1e-9), 0.0, 1.0)
    grazing = valid & ((inc_deg >= model.grazing_dropout_deg) | (rng.random((h, w)) < ramp))

    # 2-3, 5. Disparity with noise and the distortion field, then quantisation.
    sigma_z = model.sigma_z_m(ideal, incidence.reshape(h, w))
    disparity = np.where(valid, f * b / np.where(valid, ideal, 1.0), 0.0)
    noise_px = rng.standard_normal((h, w)) * sigma_z * f * b / np.where(valid, ideal, 1.0) ** 2
    field_px = 0.0
    if draw is not None and np.any(draw.distortion_px):
        coeffs = draw.distortion_px
        if model.frame_distortion_sigma_px > 0:
            coeffs = coeffs + rng.standard_normal(len(coeffs)) * model.frame_distortion_sigma_px
        field_px = _legendre_field(coeffs, intrinsics)
    d = disparity + noise_px + field_px
    if model.disparity_step_px > 0:
        d = np.round(d / model.disparity_step_px) * model.disparity_step_px
    measured = np.where(valid & (d > 0), f * b / np.where(d > 0, d, 1.0), 0.0)

    # 4a. Depth edges: lost or flying pixels within the matching window.
    edge_lost = np.zeros((h, w), bool)
    flying = np.zeros((h, w), bool)
    if model.edge_window_px > 0 and (model.edge_drop_prob > 0 or model.edge_flying_prob > 0):
        # Jumps: depth discontinuities, and the borders of lit surface (shadows, no return). Grazing
        # dropouts are a failure of the pattern, not an edge, so they do not spread.
        lit = valid & ~shadow.reshape(h, w)
        filled = np.where(lit, ideal, np.max(ideal) + 1.0)
        zmax = ndimage.maximum_filter(np.where(lit, ideal, 0.0), size=3)
        zmin = ndimage.minimum_filter(filled, size=3)
        jump = lit & (((zmax - zmin) > model.edge_jump_m) | ~ndimage.binary_erosion(lit, iterations=1, border_value=1))
        if jump.any():
            dist = ndimage.distance_transform_edt(~jump)
            near = valid & (dist <= model.edge_window_px)
            weight = np.exp(-dist / max(model.edge_window_px / 2.0, 0.5))
            r = rng.random((h, w))
            edge_lost = near & (r < model.edge_drop_prob * weight)
            flying = near & ~edge_lost & (r < (model.edge_drop_prob + model.edge_flying_prob) * weight)
            if flying.any():
                k = 2 * model.edge_window_px + 1
                wmax = ndimage.maximum_filter(np.where(valid, ideal, 0.0), size=k)
                wmin = ndimage.minimum_filter(filled, size=k)
                mix = rng.random((h, w))
                measured = np.where(flying, wmin + mix * (wmax - wmin), measured)

    # 5. Zivid trueness: scale and planarity.
    if draw is not None and (draw.scale != 1.0 or draw.planarity_m != 0.0):
        xn = (np.arange(w) - intrinsics.cx_px) / (w / 2)
        yn = (np.arange(h) - intrinsics.cy_px) / (h / 2)
        r2 = (xn[None, :] ** 2 + yn[:, None] ** 2) / 2.0
        measured = np.where(measured > 0, measured * draw.scale + draw.planarity_m * r2, 0.0)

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
