"""Depth images of a cell: the Open3D ray caster on the cell's meshes, and pybullet's own rays as a cross-check.

pybullet owns the world (which bodies exist and where every link is); ``sim.cell.geometry`` reads it as
triangle meshes and ``sim.sensors.raycast`` casts rays at them. pybullet's ``rayTestBatch`` casts against the
world's collision shapes in double precision (exact for boxes and cylinders), but slowly; its rasteriser
quantises depth at the 0.1 mm level, which would hide the calibrator's micrometre behaviour.
Camera optical frame: x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np

from ..cell.bullet import p
from ..cell.geometry import world_meshes
from ..sensors.camera import CameraIntrinsics, pixel_rays
from ..sensors.raycast import RaycastWorld

__all__ = ["raycast_world", "render_depth_o3d", "render_depth"]


def raycast_world(scene, frame_from_world: np.ndarray) -> RaycastWorld:
    """The scene's world (``sim.cell.geometry.world_meshes``, at its current joints) in a ray caster, in a given frame.

    Parameters
    ----------
    scene : sim.cell.scene.Scene
    frame_from_world : (4, 4) float array, metres
        The frame the caster works in (for a camera, ``camera_from_world``, optical frame x right, y down, z forward).
    """
    return RaycastWorld(world_meshes(scene), frame_from_world)


def render_depth_o3d(scene, camera_from_world: np.ndarray, intrinsics: CameraIntrinsics, *, max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Perfect depth image of ``scene`` (a ``sim.Scene``) seen from a camera.

    Parameters
    ----------
    camera_from_world : (4,4) inverse pose of the camera optical frame (x right, y down, z forward)

    Returns
    -------
    depth_m : (H, W) float array, z in metres, 0 where nothing is hit within ``max_range_m``
    body : (H, W) int array, pybullet body id hit (-1 none)
    """
    world = raycast_world(scene, camera_from_world)
    rays = pixel_rays(intrinsics).reshape(-1, 3)
    t, _, body = world.cast(np.zeros((len(rays), 3)), rays)
    hit = np.isfinite(t) & (t <= max_range_m)
    body = np.where(hit, body, -1)
    depth = np.where(hit, t, 0.0)  # rays have unit z, so t is the depth
    shape = (intrinsics.height_px, intrinsics.width_px)
    return depth.reshape(shape), body.reshape(shape)


_BATCH = 16383  # pybullet's MAX_RAY_INTERSECTION_BATCH_SIZE is 16384


def render_depth(client: int, world_from_camera: np.ndarray, intrinsics: CameraIntrinsics, *, max_range_m: float, exclude_bodies: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Perfect depth image by casting one ray per pixel against the pybullet world.

    Parameters
    ----------
    client : pybullet physics client id
    world_from_camera : (4,4) pose of the camera optical frame (x right, y down, z forward) in the world
    max_range_m : rays end at this depth (z) in metres

    Returns
    -------
    depth_m : (H, W) float array, z in metres along the optical axis, 0 where the ray hits nothing
    body : (H, W) int array, the pybullet body id hit (-1 for none)
    """
    rays = pixel_rays(intrinsics).reshape(-1, 3)
    origin = world_from_camera[:3, 3]
    ends = origin + (rays * max_range_m) @ world_from_camera[:3, :3].T
    frac = np.ones(len(rays))
    body = np.full(len(rays), -1, int)
    starts = [origin.tolist()] * _BATCH
    for i in range(0, len(rays), _BATCH):
        chunk = ends[i : i + _BATCH]
        res = p.rayTestBatch(starts[: len(chunk)], chunk.tolist(), numThreads=0, physicsClientId=client)
        body[i : i + len(chunk)] = [r[0] for r in res]
        frac[i : i + len(chunk)] = [r[2] for r in res]
    hit = body >= 0
    if exclude_bodies:
        hit &= ~np.isin(body, exclude_bodies)
    depth = np.where(hit, frac * max_range_m, 0.0)
    return depth.reshape(intrinsics.height_px, intrinsics.width_px), np.where(hit, body, -1).reshape(intrinsics.height_px, intrinsics.width_px)
