"""The 2D (colour) camera of each profile, and an intensity renderer: ray-cast, supersampled, shaded, blurred, noisy, 8-bit.

A renderer that knows nothing of the cell: it is given triangle meshes with pybullet body ids (or a
``RaycastWorld`` already in the colour camera's frame), planar textures on some of the bodies, and an albedo per
body. Camera optical frames are x right, y down, z forward; pixel (u, v) has its centre at integer coordinates
(OpenCV convention, as ``sim.sensors.camera``). Metres and radians throughout. Lens distortion is not modelled.

The image model, in order:

1. **Pixel area.** Each pixel integrates the light over its square: ``supersample**2`` rays at the sub-pixel
   offsets of :func:`subpixel_offsets` (a rank-1 lattice, every sample in its own sub-column and sub-row),
   averaged (a box filter). Adaptively by default: one ray per pixel centre, then the full set only where the
   centre samples are not locally linear (edges; about 5 % of the Zivid's pixels and 14 % of the Kinect's in the
   LR Mate cell).
2. **Surface.** Where a ray hits a textured body on the texture's plane, the albedo is the value of the texel it
   falls in, mapped linearly from [0, 255] to [``albedo_black``, ``albedo_white``]; elsewhere the body's albedo;
   a miss is black.
3. **Light.** A fixed ambient part plus a Lambertian part from a light at the camera's centre:
   ``signal = exposure * albedo * (ambient + (1 - ambient) |cos incidence|)``, as a fraction of full scale. No
   inverse-square fall-off (an exposure is set for the working distance; over a board the fall-off changes the
   contrast by a few per cent, not the geometry).
4. **Optics.** A Gaussian point spread function of ``blur_sigma_px`` (``scipy.ndimage.gaussian_filter``, edges
   extended).
5. **Sensor.** Shot noise (Poisson on ``signal * full_well_e`` electrons) and read noise (Gaussian,
   ``read_noise_e``), both from the ``rng`` passed in; then 8-bit quantisation (round, clip to 0-255).

Camera values (:data:`COLOR_CAMERAS`)
-------------------------------------
The intrinsics and the pose on the 3D camera (``depth_from_color``) are the camera's datasheet's
(``calib.cameras.CAMERA_MODELS``: ``color_intrinsics``, ``color_offset_m``, with their sources); the optics and sensor
values below are the twin's own.

Zivid ONE+ M: the colour image comes from the same sensor as the point cloud (a Zivid 2D capture), so the
intrinsics are the profile's (``sim.sensors.camera.PROFILES["zivid-one-plus-m"]``) and ``depth_from_color`` is the
identity. Blur 0.6 px: assumed (Bayer demosaicing behind a sharp machine-vision lens). Full well 20 ke- and read
noise 8 e-: assumed, typical of the 5.86 um global-shutter pixels of 1920 x 1200 machine-vision sensors.

Kinect 360 (v1): a separate RGB camera (an Aptina MT9M112, 1280 x 1024, whose 640 x 480 stream is scaled down)
beside the IR (depth) camera. Blur 0.8 px: assumed (a consumer lens and demosaicing, partly undone by
the 2x scaling); the board's detection depends on it (``sim.cell.board.BoardSpec``). Full well 6 ke- and read noise
10 e-: assumed, typical of consumer 2.8 um rolling-shutter pixels.

Both: white level (``exposure``) 0.8 of full scale, as an auto-exposure that keeps white paper from clipping;
30 % ambient light.

Cost (measured on this machine, 2 idle cores, Open3D's Embree caster, the LR Mate cell with the default board,
noise on, best of 3): the Zivid's 1920 x 1200 image in 1.9 s with adaptive 4 x 4 supersampling (11.8 s
supersampling every pixel, 36.9 M rays; 1.0 s with one ray per pixel), the Kinect's 640 x 480 in 0.44 s (2.0 s
for every pixel; 0.19 s with one ray per pixel). Ray casting is most of it (about 3 M rays/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from calib import InputError, invert_transform
from calib.cameras import CAMERA_MODELS, CameraModel, camera_entry

from .camera import CameraIntrinsics
from .raycast import RaycastWorld

__all__ = ["ColorCameraModel", "PlanarTexture", "COLOR_CAMERAS", "TWIN_COLOR_SETTINGS", "get_color_camera", "render_intensity", "subpixel_offsets", "FULL_SCALE_DN"]

#: The 8-bit output's full scale (digital numbers).
FULL_SCALE_DN = 255
#: Rays cast and shaded per block: bounds the buffers at a few tens of megabytes.
BLOCK_RAYS = 1 << 18


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ColorCameraModel:
    """A 2D camera: pinhole intrinsics, its pose on the 3D camera, and an optics + sensor model of its image.

    Attributes
    ----------
    name : str
        The profile's name (a key of :data:`COLOR_CAMERAS`, as ``sim.sensors.camera.PROFILES``).
    intrinsics : CameraIntrinsics
        Pinhole intrinsics of the 2D camera, pixels (no lens distortion).
    depth_from_color : (4, 4) float array, metres
        The 2D camera's optical frame (x right, y down, z forward) in the 3D camera's optical frame (the twin's
        ``camera_optical`` link). Read-only.
    blur_sigma_px : float, pixels
        Standard deviation of the Gaussian point spread function (lens, demosaicing).
    exposure : float
        The white level: a white (albedo 1) Lambertian surface facing the camera reads this fraction of full scale.
    full_well_e : float, electrons
        Electrons at full scale (255): sets the shot noise.
    read_noise_e : float, electrons
        Standard deviation of the read noise.
    ambient : float
        Fraction of the illumination that is ambient (the rest is a light at the camera, Lambertian).
    description : str
        Where the values come from, one line.
    """

    name: str
    intrinsics: CameraIntrinsics
    depth_from_color: np.ndarray = field(default_factory=lambda: np.eye(4))
    blur_sigma_px: float = 0.6
    exposure: float = 0.8
    full_well_e: float = 20000.0
    read_noise_e: float = 8.0
    ambient: float = 0.3
    description: str = ""

    def __post_init__(self) -> None:
        depth_from_color = np.asarray(self.depth_from_color, float)
        if depth_from_color.shape != (4, 4):
            raise InputError(f"depth_from_color must be a (4, 4) transform; got shape {depth_from_color.shape}")
        object.__setattr__(self, "depth_from_color", _readonly(depth_from_color))
        for name in ("blur_sigma_px", "read_noise_e"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise InputError(f"{name} must be a non-negative number; got {getattr(self, name)!r}")
        if not (math.isfinite(self.full_well_e) and self.full_well_e > 0):
            raise InputError(f"full_well_e must be a positive number of electrons; got {self.full_well_e!r}")
        if not (math.isfinite(self.exposure) and self.exposure > 0):
            raise InputError(f"exposure (the white level, a fraction of full scale) must be positive; got {self.exposure!r}")
        if not (0.0 <= self.ambient <= 1.0):
            raise InputError(f"ambient must be a fraction in [0, 1]; got {self.ambient!r}")


@dataclass(frozen=True, eq=False)
class PlanarTexture:
    """An image printed on a plane of one body.

    The texture frame: the image's plane is z = 0, x along its columns, y along its rows; texel (col, row) covers
    ``[col m, (col + 1) m) x [row m, (row + 1) m)`` (m = ``metres_per_texel``), its centre at
    ``((col + 0.5) m, (row + 0.5) m, 0)``. A ray hit on body ``body_id`` takes the texel it falls in (the nearest
    texel centre) when it is within the image and on a face parallel to the plane (normal within 60 deg of the
    plane's); other hits on the body take the body's albedo.

    Attributes
    ----------
    world_from_texture : (4, 4) float array, metres
        The texture frame in the world. Read-only.
    image : (H, W) uint8 array
        The texture; 0 maps to ``albedo_black``, 255 to ``albedo_white``, linearly. Read-only.
    metres_per_texel : float, metres
        Edge of a texel.
    body_id : int
        The pybullet body the texture is printed on.
    albedo_black, albedo_white : float
        Lambertian albedo of a texel of value 0 and of 255 (e.g. matte black toner and white paper).
    """

    world_from_texture: np.ndarray
    image: np.ndarray
    metres_per_texel: float
    body_id: int
    albedo_black: float = 0.04
    albedo_white: float = 0.88

    def __post_init__(self) -> None:
        world_from_texture = np.asarray(self.world_from_texture, float)
        if world_from_texture.shape != (4, 4):
            raise InputError(f"world_from_texture must be a (4, 4) transform; got shape {world_from_texture.shape}")
        image = np.asarray(self.image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise InputError(f"a texture must be a 2-D uint8 image; got shape {image.shape} of {image.dtype}")
        if not (math.isfinite(self.metres_per_texel) and self.metres_per_texel > 0):
            raise InputError(f"metres_per_texel must be a positive number of metres; got {self.metres_per_texel!r}")
        object.__setattr__(self, "world_from_texture", _readonly(world_from_texture))
        image = image.copy()
        image.setflags(write=False)
        object.__setattr__(self, "image", image)


def _translation(x_m: float, y_m: float, z_m: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x_m, y_m, z_m)
    return out


#: The twin's own optics and sensor values of each 2D camera (the module docstring gives their reasons).
TWIN_COLOR_SETTINGS: dict[str, dict] = {
    "zivid-one-plus-m": dict(blur_sigma_px=0.6, exposure=0.8, full_well_e=20000.0, read_noise_e=8.0, ambient=0.3,
                             description="Zivid ONE+ M 2D image: the 3D sensor itself (same intrinsics, identity pose)"),
    "kinect360": dict(blur_sigma_px=0.8, exposure=0.8, full_well_e=6000.0, read_noise_e=10.0, ambient=0.3,
                      description="Kinect 360 RGB camera: its own intrinsics (ROS/Burrus defaults), right of the IR camera"),
}


def _color_camera(datasheet: CameraModel) -> ColorCameraModel:
    intrinsics = datasheet.intrinsics if datasheet.color_intrinsics is None else datasheet.color_intrinsics
    return ColorCameraModel(name=datasheet.name, intrinsics=intrinsics, depth_from_color=_translation(*datasheet.color_offset_m),
                            **TWIN_COLOR_SETTINGS[datasheet.name])


#: The 2D camera of each profile of ``sim.sensors.camera.PROFILES`` (one per camera of ``calib.cameras.CAMERA_MODELS``).
COLOR_CAMERAS: dict[str, ColorCameraModel] = {name: _color_camera(datasheet) for name, datasheet in CAMERA_MODELS.items()}


def get_color_camera(name: str) -> ColorCameraModel:
    """The 2D camera of the profile called ``name`` (a key of :data:`COLOR_CAMERAS`): intrinsics in pixels,
    ``depth_from_color`` in metres (camera optical frames, x right, y down, z forward). An unknown name raises
    ``calib.InputError`` listing the known ones."""
    return camera_entry(COLOR_CAMERAS, name, "colour camera")


def _pixel_rays(intrinsics: CameraIntrinsics, u_px: np.ndarray, v_px: np.ndarray) -> np.ndarray:
    """(N, 3) ray directions with unit z, optical frame, through image points (u, v) in pixels."""
    rays = np.empty((len(u_px), 3))
    rays[:, 0] = (u_px - intrinsics.cx_px) / intrinsics.fx_px
    rays[:, 1] = (v_px - intrinsics.cy_px) / intrinsics.fy_px
    rays[:, 2] = 1.0
    return rays


def _albedo(body: np.ndarray, points_camera: np.ndarray, normals_camera: np.ndarray, textures, texture_from_camera,
            albedo_by_body: dict, default_albedo: float) -> np.ndarray:
    """Albedo of each hit: the texel under it on a textured face, else its body's albedo."""
    albedo = np.full(len(body), float(default_albedo))
    for b in np.unique(body):
        if int(b) in albedo_by_body:
            albedo[body == b] = albedo_by_body[int(b)]
    for tex, tex_from_cam in zip(textures, texture_from_camera):
        on = np.flatnonzero(body == tex.body_id)
        if not len(on):
            continue
        p = points_camera[on] @ tex_from_cam[:3, :3].T + tex_from_cam[:3, 3]
        nz = normals_camera[on] @ tex_from_cam[2, :3]  # the normal's z in the texture frame
        col = np.floor(p[:, 0] / tex.metres_per_texel).astype(np.int64)
        row = np.floor(p[:, 1] / tex.metres_per_texel).astype(np.int64)
        h, w = tex.image.shape
        inside = (np.abs(nz) > 0.5) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        value = tex.image[row[inside], col[inside]].astype(float) / FULL_SCALE_DN
        albedo[on[inside]] = tex.albedo_black + (tex.albedo_white - tex.albedo_black) * value
    return albedo


class _Shader:
    """The signal (fraction of full scale) seen along rays from the camera's centre: surface, albedo and light."""

    def __init__(self, caster, model: ColorCameraModel, textures, texture_from_camera, albedo_by_body: dict, default_albedo: float):
        self.caster, self.model = caster, model
        self.textures, self.texture_from_camera = textures, texture_from_camera
        self.albedo_by_body, self.default_albedo = albedo_by_body, default_albedo

    def __call__(self, dirs: np.ndarray) -> np.ndarray:
        value = np.zeros(len(dirs))
        for s in range(0, len(dirs), BLOCK_RAYS):
            d = dirs[s : s + BLOCK_RAYS]
            t, normals, body = self.caster.cast(np.broadcast_to(np.zeros(3), d.shape), d)
            hit = np.flatnonzero(np.isfinite(t))
            if not len(hit):
                continue
            points = d[hit] * t[hit, None]
            cos_incidence = np.abs(np.einsum("ij,ij->i", normals[hit], points)) / np.sqrt(np.einsum("ij,ij->i", points, points))
            albedo = _albedo(body[hit], points, normals[hit], self.textures, self.texture_from_camera, self.albedo_by_body, self.default_albedo)
            m = self.model
            value[s + hit] = m.exposure * albedo * (m.ambient + (1.0 - m.ambient) * cos_incidence)
        return value


def subpixel_offsets(n: int) -> np.ndarray:
    """The ``n * n`` sub-pixel sample offsets of a supersampled pixel: a rank-1 lattice (an "n-rooks" pattern).

    Sample k of N = n^2 is at ``((k + 0.5)/N - 0.5, ((a k mod N) + 0.5)/N - 0.5)`` from the pixel centre, with the
    multiplier a (coprime with N) that spreads the points most evenly (largest smallest distance on the torus).
    Unlike an n x n grid, whose samples share n columns and n rows, every sample has its own column and row, so an
    edge is located to 1/N of a pixel along both axes; on the regular grid a nearly horizontal or vertical edge
    is quantised to 1/n of a pixel, the same way in every pixel along it, which biases the corners found on it
    (measured: 0.1 px with n = 3). The offsets' mean is exactly the pixel centre.

    Parameters
    ----------
    n : int
        Samples per pixel side (N = n^2 in all), at least 1.

    Returns
    -------
    (N, 2) float array, pixels
        (du, dv) offsets from the pixel centre, each in (-0.5, 0.5).
    """
    big_n = n * n
    k = np.arange(big_n)
    best, best_a = -1.0, 1
    for a in range(1, max(big_n, 2)):
        if math.gcd(a, big_n) != 1:
            continue
        pts = np.stack([k / big_n, (a * k % big_n) / big_n], axis=1)
        d = np.abs(pts[:, None, :] - pts[None, :, :])
        d = np.minimum(d, 1.0 - d)
        dist = np.sqrt((d**2).sum(-1))
        np.fill_diagonal(dist, np.inf)
        if dist.min() > best + 1e-12:
            best, best_a = float(dist.min()), a
    return np.stack([(k + 0.5) / big_n - 0.5, ((best_a * k) % big_n + 0.5) / big_n - 0.5], axis=1)


def _supersampled(shade: _Shader, intrinsics: CameraIntrinsics, pixels: np.ndarray, n: int) -> np.ndarray:
    """Mean signal over n x n sub-pixel rays of each of ``pixels`` (flat indices), in blocks of whole pixels."""
    du, dv = subpixel_offsets(n).T
    out = np.empty(len(pixels))
    per_block = max(1, BLOCK_RAYS // (n * n))
    for s in range(0, len(pixels), per_block):
        row, col = np.divmod(pixels[s : s + per_block], intrinsics.width_px)
        u = (col[:, None] + du[None, :]).ravel()
        v = (row[:, None] + dv[None, :]).ravel()
        out[s : s + len(row)] = shade(_pixel_rays(intrinsics, u, v)).reshape(len(row), n * n).mean(axis=1)
    return out


#: Adaptive supersampling (``render_intensity``): a pixel is supersampled when a second difference of the centre
#: samples at it or a neighbour exceeds this (fraction of full scale: a tenth of one 8-bit step).
ADAPTIVE_TOL = 0.1 / FULL_SCALE_DN


def _not_smooth(signal: np.ndarray, tol: float) -> np.ndarray:
    """(H, W) bool: pixels where the image of centre samples is not locally linear, and their 8 neighbours.

    The second differences along rows, columns and both diagonals (the image extended by point reflection at its
    border, so a linear ramp stays linear) vanish on a linear ramp; a step between two pixel centres makes them
    as large as the step at both pixels. The mask is then dilated by one pixel.
    """
    from scipy.ndimage import maximum_filter

    p = np.pad(signal, 1, mode="reflect", reflect_type="odd")
    c2 = 2.0 * signal
    curvature = np.abs(p[1:-1, :-2] + p[1:-1, 2:] - c2)
    for a, b in ((p[:-2, 1:-1], p[2:, 1:-1]), (p[:-2, :-2], p[2:, 2:]), (p[:-2, 2:], p[2:, :-2])):
        np.maximum(curvature, np.abs(a + b - c2), out=curvature)
    return maximum_filter(curvature > tol, size=3, mode="nearest")


def render_intensity(
    world,
    world_from_color_camera: np.ndarray,
    model: ColorCameraModel,
    *,
    rng: np.random.Generator | None,
    textures: tuple[PlanarTexture, ...] | list[PlanarTexture] = (),
    albedo_by_body: dict[int, float] | None = None,
    default_albedo: float = 0.5,
    noise: bool = True,
    supersample: int = 4,
    adaptive: bool = True,
) -> np.ndarray:
    """Render the 2D camera's 8-bit intensity image (the module docstring gives the model).

    Parameters
    ----------
    world : list of (vertices_world, triangles, body) or RaycastWorld
        Meshes as ``sim.cell.geometry.world_meshes`` gives them (vertices (n, 3) metres, world frame; triangles
        (m, 3) int; pybullet body id), or a ``RaycastWorld`` built in the colour camera's optical frame.
    world_from_color_camera : (4, 4) float array, metres
        The colour camera's optical frame (x right, y down, z forward) in the world.
    model : ColorCameraModel
        Intrinsics and the optics and sensor model.
    rng : numpy.random.Generator or None
        Draws the shot and read noise (may be None with ``noise=False``).
    textures : sequence of PlanarTexture
        Printed planes (the board).
    albedo_by_body : dict of int to float, optional
        Lambertian albedo of each body id (in [0, 1]); bodies not listed take ``default_albedo``.
    default_albedo : float
        Albedo of the bodies not in ``albedo_by_body``.
    noise : bool
        Add shot and read noise (blur and quantisation always apply).
    supersample : int
        Sub-pixel rays per pixel along each axis (``supersample**2`` per pixel), at least 1.
    adaptive : bool
        Supersample only where the image varies: one ray through each pixel centre first, then the
        ``supersample**2`` rays for the pixels where the centre samples are not locally linear (a second
        difference above ``ADAPTIVE_TOL`` at the pixel or a neighbour). Any straight edge crossing a pixel
        separates its centre from a neighbour's, so every pixel an edge crosses is supersampled; elsewhere the
        surface and its shading are smooth, and the centre sample is the pixel's mean (exactly so on a linear
        ramp). False supersamples every pixel.

    Returns
    -------
    (H, W) uint8 array
        The image, ``model.intrinsics`` size; 0-255 (``FULL_SCALE_DN``).

    Raises
    ------
    InputError
        ``supersample`` below 1, a pose that is not (4, 4), or ``noise`` without an ``rng``.
    """
    if int(supersample) != supersample or supersample < 1:
        raise InputError(f"supersample must be a whole number of rays per pixel side, at least 1; got {supersample!r}")
    world_from_color_camera = np.asarray(world_from_color_camera, float)
    if world_from_color_camera.shape != (4, 4):
        raise InputError(f"world_from_color_camera must be a (4, 4) transform; got shape {world_from_color_camera.shape}")
    if noise and rng is None:
        raise InputError("render_intensity with noise=True needs an rng (numpy.random.Generator)")
    from scipy.ndimage import gaussian_filter

    intr = model.intrinsics
    h, w = intr.height_px, intr.width_px
    n = int(supersample)
    caster = world if hasattr(world, "cast") else RaycastWorld(world, invert_transform(world_from_color_camera))
    texture_from_camera = [invert_transform(tex.world_from_texture) @ world_from_color_camera for tex in textures]
    shade = _Shader(caster, model, tuple(textures), texture_from_camera, dict(albedo_by_body or {}), default_albedo)
    if n == 1 or adaptive:
        row, col = np.divmod(np.arange(h * w), w)
        signal = shade(_pixel_rays(intr, col.astype(float), row.astype(float))).reshape(h, w)
        if n > 1:
            pixels = np.flatnonzero(_not_smooth(signal, ADAPTIVE_TOL))
            signal.reshape(-1)[pixels] = _supersampled(shade, intr, pixels, n)
    else:
        signal = _supersampled(shade, intr, np.arange(h * w), n).reshape(h, w)
    if model.blur_sigma_px > 0:
        signal = gaussian_filter(signal, model.blur_sigma_px, mode="nearest", truncate=4.0)
    if noise:
        electrons = rng.poisson(np.clip(signal, 0.0, None) * model.full_well_e).astype(float)
        electrons += rng.normal(0.0, model.read_noise_e, electrons.shape)
        signal = electrons / model.full_well_e
    return np.clip(np.rint(signal * FULL_SCALE_DN), 0, FULL_SCALE_DN).astype(np.uint8)
