"""Ray casting of a world of triangle meshes with Open3D's ray caster (Embree).

The world is given as meshes with their poses (``sim.cell.geometry.world_meshes`` reads
them from the pybullet world: link frames from ``getLinkState``, shapes from the URDF
and the scene), and each ray is cast with Open3D's ``RaycastingScene``. Why not
pybullet's own ray test: measured here, its ``rayTestBatch`` runs at about 60 k
rays/s in this scene (5 s for one Kinect frame), and its rasteriser quantises depth at
the 0.1 mm level. Planar surfaces are exact as triangles, so a noise-free render is
exact to float32 rounding (< 0.1 um at 1 m). ``sim.twin.render.render_depth``
(pybullet rays) stays as a cross-check, and a test compares the two.
"""

from __future__ import annotations

import os

import numpy as np

from calib import o3d

from .structured_light import row_norms

__all__ = ["RaycastWorld", "ray_threads"]


def ray_threads() -> int:
    """Threads for Embree's ray queries: the process's ``OMP_NUM_THREADS`` when it is set to a positive count, else 0
    (Open3D's automatic: a thread per core the process may use).

    A sweep's pool worker sets it to 1 and is pinned to a core (``sim.sweeps.trial.init_worker``); a Dask worker is not
    pinned, but its nanny sets ``OMP_NUM_THREADS`` to 1 (Dask's ``distributed.nanny.pre-spawn-environ``), so without this
    its queries ran a thread per core of the machine, two workers four busy threads on two cores. Each ray is answered
    alone, on the same BVH, so the thread count changes no result.
    """
    try:
        n = int(os.environ.get("OMP_NUM_THREADS", "0"))
    except ValueError:
        return 0
    return max(n, 0)


class RaycastWorld:
    """A world of triangle meshes in an Open3D ``RaycastingScene``, expressed in a given (camera) frame.

    Built once per capture from ``meshes``: (vertices_world (n, 3) metres, triangles (m, 3) int, body id) each,
    for the twin the target (its exact mesh), the table and background boxes, and the robot's links at their
    current poses. Coordinates are float32 inside Embree; building in the camera frame
    (``frame_from_world`` (4, 4), metres; a camera's optical frame is x right, y down, z forward) keeps
    them small, so rounding stays below 0.1 um at 1 m.
    """

    def __init__(self, meshes, frame_from_world: np.ndarray):
        self.rc = o3d.t.geometry.RaycastingScene()
        self._bodies: list[int] = []
        self._frame_from_world = frame_from_world
        for vertices_world, triangles, body in meshes:
            self._add(vertices_world, triangles, body)
        self._lookup = np.array(self._bodies + [-1])
        self._threads = ray_threads()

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
        from ._sensor_kernels import ray_block  # one compiled pass (numba, a twin dependency)

        directions = np.asarray(directions, float)
        rays = ray_block(np.broadcast_to(np.asarray(origins, float), directions.shape), directions)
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
            ans = self.rc.cast_rays(tensor, nthreads=self._threads)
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
            maybe = np.flatnonzero(self.rc.test_occlusions(tensor, tnear=0.0, tfar=t_far, nthreads=self._threads).numpy())
            if len(maybe):
                sub = np.ascontiguousarray(rays[maybe])
                t = self.rc.cast_rays(o3d.core.Tensor.from_numpy(sub), nthreads=self._threads)["t_hit"].numpy().astype(float)
                blocked[s + maybe] = np.isfinite(t) & ((1.0 - t) * length[s + maybe] > margin_m)
        return blocked
