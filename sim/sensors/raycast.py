"""Depth rendering of the pybullet world with Open3D's ray caster (Embree).

pybullet owns the world: which bodies exist and where every link is. This
module reads that state (link frames from ``getLinkState``, shapes from the
URDF and the scene) and casts one ray per pixel with Open3D's
``RaycastingScene``. Why not pybullet's own ray test: measured here, its
``rayTestBatch`` runs at about 60 k rays/s in this scene (5 s for one Kinect
frame), and its rasteriser quantises depth at the 0.1 mm level. Planar
surfaces are exact as triangles, so a noise-free render is exact to float32
rounding (< 0.1 um at 1 m). ``sim.sensors.camera.render_depth`` (pybullet rays) stays
as a cross-check, and a test compares the two.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import lru_cache

import numpy as np

from calib import transform_from_rt
from calib._o3d import o3d

from .camera import CameraIntrinsics, pixel_rays
from .structured_light import row_norms

__all__ = ["RaycastWorld", "render_depth_o3d", "urdf_collision_shapes"]


def _matrix_from_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], [-sp, cp * sr, cp * cr]])


@lru_cache(maxsize=8)
def urdf_collision_shapes(urdf_path: str) -> tuple[tuple[str, np.ndarray, str, tuple[float, ...]], ...]:
    """Collision primitives of a URDF: ``(link, link_from_shape (4,4), kind, dims)`` with kind box/cylinder/sphere."""
    out = []
    for link in ET.parse(urdf_path).getroot().iter("link"):
        for col in link.iter("collision"):
            origin = col.find("origin")
            xyz = tuple(float(v) for v in origin.get("xyz", "0 0 0").split()) if origin is not None else (0.0, 0.0, 0.0)
            rpy = tuple(float(v) for v in origin.get("rpy", "0 0 0").split()) if origin is not None else (0.0, 0.0, 0.0)
            geom = col.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            g = geom[0]
            if g.tag == "box":
                dims = tuple(float(v) for v in g.get("size").split())
            elif g.tag == "cylinder":
                dims = (float(g.get("radius")), float(g.get("length")))
            elif g.tag == "sphere":
                dims = (float(g.get("radius")),)
            else:  # meshes of other robots are not needed for occlusion here
                continue
            out.append((link.get("name"), transform_from_rt(_matrix_from_rpy(rpy), np.array(xyz)), g.tag, dims))
    return tuple(out)


def _primitive(kind: str, dims: tuple[float, ...]) -> "o3d.geometry.TriangleMesh":
    if kind == "box":
        m = o3d.geometry.TriangleMesh.create_box(*dims)
        m.translate(-np.asarray(dims) / 2)
    elif kind == "cylinder":
        m = o3d.geometry.TriangleMesh.create_cylinder(radius=dims[0], height=dims[1], resolution=48, split=1)
    else:
        m = o3d.geometry.TriangleMesh.create_sphere(radius=dims[0], resolution=24)
    return m


class RaycastWorld:
    """The scene's geometry in an Open3D ``RaycastingScene``, expressed in a given (camera) frame.

    Built once per capture: the target (its exact mesh), the table and background boxes, and the robot's
    links at their current pybullet poses. Coordinates are float32 inside Embree;
    building in the camera frame keeps them small, so rounding stays below 0.1 um at 1 m.
    """

    def __init__(self, scene, frame_from_world: np.ndarray):
        self.rc = o3d.t.geometry.RaycastingScene()
        self._bodies: list[int] = []
        self._frame_from_world = frame_from_world
        wt = scene.world_from_target
        self._add(scene.mesh_vertices @ wt[:3, :3].T + wt[:3, 3], scene.mesh_triangles, scene.target_id)
        for _, centre, half, body in scene.static_boxes:
            box = _primitive("box", tuple(2 * np.asarray(half)))
            self._add(np.asarray(box.vertices) + np.asarray(centre), np.asarray(box.triangles), body)
        for link, link_from_shape, kind, dims in urdf_collision_shapes(str(scene.robot.urdf_path)):
            world_from_link = scene.world_from_link(link) if link in scene.link_index else np.eye(4)  # the root link is the world
            prim = _primitive(kind, dims)
            w = world_from_link @ link_from_shape
            self._add(np.asarray(prim.vertices) @ w[:3, :3].T + w[:3, 3], np.asarray(prim.triangles), scene.robot_id)
        self._lookup = np.array(self._bodies + [-1])

    def _add(self, vertices_world: np.ndarray, triangles: np.ndarray, body: int) -> None:
        f = self._frame_from_world
        v = vertices_world @ f[:3, :3].T + f[:3, 3]
        self.rc.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))
        self._bodies.append(body)

    #: Rays cast at once: blocks keep the ray and result buffers small (the same few megabytes are reused,
    #: where a frame at once would touch hundreds of fresh ones); Embree answers each ray alone either way.
    BLOCK_RAYS = 1 << 18

    @staticmethod
    def _rays(origins: np.ndarray, directions: np.ndarray):
        rays = np.empty((len(directions), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        return rays, o3d.core.Tensor.from_numpy(rays)  # no copy: ``rays`` must outlive the call

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays (frame coordinates). Returns ``t`` (N,) in units of ``|direction|`` (inf on a miss),
        the unit surface ``normal`` (N,3) and the pybullet ``body`` id (N,) (-1 on a miss)."""
        n = len(directions)
        t = np.empty(n)
        normals = np.empty((n, 3))
        body = np.empty(n, self._lookup.dtype)
        for s in range(0, n, self.BLOCK_RAYS):
            e = min(s + self.BLOCK_RAYS, n)
            rays, tensor = self._rays(origins[s:e], directions[s:e])
            ans = self.rc.cast_rays(tensor, nthreads=0)
            t[s:e] = ans["t_hit"].numpy()
            normals[s:e] = ans["primitive_normals"].numpy()
            # A miss has the invalid geometry id (2^32 - 1): the lookup's last entry, -1, stands for it.
            body[s:e] = self._lookup[np.minimum(ans["geometry_ids"].numpy(), len(self._bodies))]
        return t, normals, body

    def blocked_before(self, origin: np.ndarray, directions: np.ndarray, margin_m: float) -> np.ndarray:
        """(N,) bool: the ray from ``origin`` along ``directions[i]`` hits something more than ``margin_m`` before
        its end ``origin + directions[i]``; exactly ``cast``'s ``isfinite(t) & ((1 - t) |d| > margin_m)``.

        Most rays reach their end: an occlusion test (any hit, cheaper than the nearest hit) up to a little
        beyond the margin of the longest ray clears them, and only the rays it does not clear are cast.
        For the same ray, a hit the nearest-hit cast finds before that limit is one the occlusion test finds.
        """
        n = len(directions)
        blocked = np.zeros(n, bool)
        if n == 0:
            return blocked
        length = row_norms(directions)
        slack = 0.1 * margin_m  # far above float32 rounding of t
        t_far = max(1.0 - (margin_m - slack) / float(length.max()), 0.0)
        for s in range(0, n, self.BLOCK_RAYS):
            e = min(s + self.BLOCK_RAYS, n)
            rays, tensor = self._rays(origin, directions[s:e])
            maybe = np.flatnonzero(self.rc.test_occlusions(tensor, tnear=0.0, tfar=t_far, nthreads=0).numpy())
            if len(maybe):
                sub = np.ascontiguousarray(rays[maybe])
                t = self.rc.cast_rays(o3d.core.Tensor.from_numpy(sub), nthreads=0)["t_hit"].numpy().astype(float)
                blocked[s + maybe] = np.isfinite(t) & ((1.0 - t) * length[s + maybe] > margin_m)
        return blocked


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
    world = RaycastWorld(scene, camera_from_world)
    rays = pixel_rays(intrinsics).reshape(-1, 3)
    t, _, body = world.cast(np.zeros((len(rays), 3)), rays)
    hit = np.isfinite(t) & (t <= max_range_m)
    body = np.where(hit, body, -1)
    depth = np.where(hit, t, 0.0)  # rays have unit z, so t is the depth
    shape = (intrinsics.height_px, intrinsics.width_px)
    return depth.reshape(shape), body.reshape(shape)
