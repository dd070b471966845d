"""The detection's neighbour searches and RANSAC scoring against independent computations.

``calib.detect``'s voxel-grid neighbour search (``_Neighbours``: k nearest from a small block first, then a larger one,
then Open3D's KD-tree) and its RANSAC scoring (``_count_within``, two threads on a large cloud) are speed-ups of plain
computations: brute force over every pair, Open3D's own nearest-neighbour distance, and a count of one whole product.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from calib import o3d
from calib.detect import _neighbours as nb
from calib.detect import _planes as planes


def _surface_cloud(seed: int, n: int = 20000, spacing_m: float = 0.7e-3, noise_m: float = 0.05e-3) -> np.ndarray:
    """Points on two faces of a box (a dense surface at about ``spacing_m``) with noise, and a few isolated points."""
    rng = np.random.default_rng(seed)
    side = int(np.sqrt(n / 2)) * spacing_m
    a = np.column_stack([rng.uniform(0, side, n // 2), rng.uniform(0, side, n // 2), rng.normal(0.9, noise_m, n // 2)])
    b = np.column_stack([rng.normal(0.0, noise_m, n // 2), rng.uniform(0, side, n // 2), 0.9 - rng.uniform(0, side, n // 2)])
    far = rng.uniform(-0.2, 0.2, (40, 3)) + [0.0, 0.0, 1.2]
    return np.concatenate([a, b, far])


def _grid(points: np.ndarray, voxel_m: float) -> nb._Neighbours:
    ds, _, keys, dims = nb._voxelize(points, voxel_m)
    return nb._Neighbours(ds, keys=keys, dims=dims, voxel_m=voxel_m)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("voxel_m", [0.5e-3, 1.0e-3])
def test_grid_knn_is_brute_force_knn(seed: int, voxel_m: float) -> None:
    grid = _grid(_surface_cloud(seed), voxel_m)
    points = grid.points
    rows = np.random.default_rng(seed + 10).choice(len(points), size=300, replace=False)
    k = 16
    found = grid.knn(rows, k)
    for q, row in enumerate(rows):
        d2 = ((points - points[row]) ** 2).sum(axis=1)
        expected = np.argsort(d2, kind="stable")[:k]
        # The same set of neighbours, nearest first (distances equal to the last bit may come in either order).
        assert set(found[q]) == set(expected), f"row {row}"
        assert np.all(np.diff(d2[found[q]]) >= 0)
        assert found[q][0] == row


@pytest.mark.parametrize("seed", [0, 1])
def test_grid_knn_first_block_changes_no_neighbour(seed: int) -> None:
    """The smaller first block decides rows, but never other neighbours (nor their order) than the full block alone."""
    grid = _grid(_surface_cloud(seed), 1.0e-3)
    rows = np.random.default_rng(seed).choice(len(grid.points), size=2000, replace=False)
    two_step = grid.knn(rows, 16)
    _, decided = grid._grid_knn(rows, 16, nb._Neighbours.FIRST_BLOCK_VOXELS)
    assert 0 < decided.mean() < 1, "the test's cloud must leave rows to both blocks"
    one_step = np.empty_like(two_step)
    near, ok = grid._grid_knn(rows, 16, nb._Neighbours.BLOCK_VOXELS)
    one_step[ok] = near[ok]
    if (~ok).any():
        one_step[~ok] = grid._exhaustive_knn(rows[~ok], 16)
    np.testing.assert_array_equal(two_step, one_step)


@pytest.mark.parametrize("seed", [0, 1])
def test_median_nearest_distance_is_open3ds(seed: int) -> None:
    grid = _grid(_surface_cloud(seed), 1.0e-3)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(grid.points))
    assert grid.median_nearest_distance() == pytest.approx(float(np.median(np.asarray(cloud.compute_nearest_neighbor_distance()))), rel=1e-12)


@pytest.mark.parametrize("n_points", [1000, 70_000, 200_003])
def test_ransac_scoring_counts_every_point_once(n_points: int, monkeypatch) -> None:
    """``_count_within`` (two threads from 65536 points) against one product over the whole cloud, and the same with
    the threads turned off."""
    rng = np.random.default_rng(n_points)
    pc = rng.normal(0.0, 0.1, (n_points, 3))
    normals = rng.normal(size=(64, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = rng.normal(0.0, 0.02, 64)
    expected = np.count_nonzero(np.abs(pc @ normals.T - offsets) < 0.01, axis=0)
    counts = planes._count_within(pc, normals, offsets, 0.01)
    np.testing.assert_array_equal(counts, expected)
    monkeypatch.setattr(planes, "scoring_threads", lambda: 1)
    np.testing.assert_array_equal(planes._count_within(pc, normals, offsets, 0.01), counts)


def _score_in_child(queue) -> None:
    rng = np.random.default_rng(3)
    pc = rng.normal(0.0, 0.1, (100_000, 3))
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    queue.put(planes._count_within(pc, normals, np.zeros(4), 0.01).tolist())


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX's")
def test_ransac_scoring_works_in_a_child_forked_after_its_helper_thread_started() -> None:
    """A child forked after the scoring's helper thread started has no such thread: it starts its own, instead of
    waiting forever for the parent's."""
    import multiprocessing as mp

    rng = np.random.default_rng(3)
    pc = rng.normal(0.0, 0.1, (100_000, 3))
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    expected = planes._count_within(pc, normals, np.zeros(4), 0.01).tolist()  # the parent's helper thread runs
    context = mp.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_score_in_child, args=(queue,))
    child.start()
    child.join(timeout=60)
    alive = child.is_alive()
    if alive:
        child.kill()
    assert not alive, "the forked child's scoring never finished"
    assert queue.get(timeout=5) == expected
