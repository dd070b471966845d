"""Embree's ray queries take the process's thread count (``sim.sensors.raycast.ray_threads``): a pool or Dask worker's one
thread instead of a thread per core. Each ray is answered alone, so the count changes no result: casts and occlusion
tests with one thread and with Open3D's automatic count give the same bits."""

from __future__ import annotations

import numpy as np
import pytest

from sim.sensors.raycast import RaycastWorld, ray_threads


@pytest.mark.parametrize(("value", "expected"), [("1", 1), ("3", 3), ("0", 0), ("-2", 0), ("two", 0), (None, 0)])
def test_the_thread_count_is_omp_num_threads_when_set(monkeypatch, value, expected) -> None:
    if value is None:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    else:
        monkeypatch.setenv("OMP_NUM_THREADS", value)
    assert ray_threads() == expected


def _box(lo, hi):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0], [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return v, f


def test_one_thread_and_every_core_give_the_same_bits(monkeypatch) -> None:
    meshes = [(*_box((-0.5, -0.4, 1.0), (0.5, 0.4, 1.05)), 3), (*_box((-0.05, -0.05, 0.85), (0.05, 0.05, 1.0)), 7)]
    rng = np.random.default_rng(2)
    directions = np.column_stack([rng.uniform(-0.6, 0.6, 200_000), rng.uniform(-0.5, 0.5, 200_000), np.ones(200_000)])
    results = []
    for threads in ("1", "0"):
        monkeypatch.setenv("OMP_NUM_THREADS", threads)
        world = RaycastWorld(meshes, np.eye(4))
        t, normals, body = world.cast(np.zeros(3), directions)
        blocked = world.blocked_before(np.array([-0.075, 0.0, 0.0]), directions * 0.99, 2e-4)
        results.append((t, normals, body, blocked))
    hit = np.isfinite(results[0][0])
    assert 0.2 < hit.mean() < 1.0 and {3, 7} <= set(results[0][2][hit].tolist()) and results[0][3].any()
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)
