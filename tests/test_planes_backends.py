"""The two RANSAC backends (``PlaneDetectionOptions.ransac``): the same vertices, and each reproducible.

Open3D's ``segment_plane`` is multi-threaded; run as the calibrator runs it (batches scored in full,
seeded from the caller's Generator) it must give the same planes whatever the thread count, which
a subprocess with ``OMP_NUM_THREADS=1`` checks against this process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.twin.run import TwinConfig

from _twin_cache import twin_run

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", params=["zivid-one-plus-m", "kinect360"])
def twin_cloud(request) -> tuple[str, np.ndarray, np.ndarray]:
    """A capture as the twin makes it by default (the Kinect's fused from a scan) and its touches."""
    result = twin_run(TwinConfig(camera=request.param, seed=4))  # the Kinect's is tests/test_twin.py's scan too (tests/_twin_cache.py)
    return request.param, result.capture.cloud_camera, result.touch.touched_base


def _calibrate(cloud: np.ndarray, touched: np.ndarray, backend: str, seed: int = 0) -> calib.Calibration:
    return calib.calibrate(touched, cloud, target=calib.load_target(), rng=np.random.default_rng(seed),
                           detection=calib.PlaneDetectionOptions(ransac=backend))


def test_the_backends_find_the_same_vertices(twin_cloud) -> None:
    """The backends draw different hypotheses, so they may differ as two seeds of one backend do, and no more.

    Measured (seed 4): 0.6 um on the Zivid capture; a few um on the fused Kinect capture, as between seeds.
    """
    camera, cloud, touched = twin_cloud
    a, b, other_seed = _calibrate(cloud, touched, "numpy"), _calibrate(cloud, touched, "open3d"), _calibrate(cloud, touched, "numpy", seed=1)
    assert list(a.vertex_ids) == list(b.vertex_ids) == list(other_seed.vertex_ids)
    gap = float(np.abs(a.vertices_camera - b.vertices_camera).max())
    spread = float(np.abs(a.vertices_camera - other_seed.vertices_camera).max())
    print(f"\n[{camera}] largest vertex coordinate difference: numpy vs open3d {gap * 1e6:.3f} um, numpy seed 0 vs 1 {spread * 1e6:.3f} um")
    assert gap <= max(3.0 * spread, 2e-6)


def test_the_open3d_backend_is_reproducible_whatever_the_thread_count(tmp_path: Path) -> None:
    """On a raw Kinect frame, the noisiest cloud the calibrator meets, where the planes depend most on which hypotheses are scored."""
    result = twin_run(TwinConfig(camera="kinect360", seed=4, fusion=False))
    cloud, touched = result.capture.cloud_camera, result.touch.touched_base
    here = _calibrate(cloud, touched, "open3d").base_from_camera
    again = _calibrate(cloud, touched, "open3d").base_from_camera
    assert np.array_equal(here, again)
    np.save(tmp_path / "cloud.npy", cloud)
    np.save(tmp_path / "touched.npy", touched)
    script = (
        "import json, numpy as np, calib\n"
        f"cloud, touched = np.load({str(tmp_path / 'cloud.npy')!r}), np.load({str(tmp_path / 'touched.npy')!r})\n"
        "r = calib.calibrate(touched, cloud, target=calib.load_target(), rng=np.random.default_rng(0),"
        " detection=calib.PlaneDetectionOptions(ransac='open3d'))\n"
        "print(json.dumps(r.base_from_camera.tolist()))\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True, cwd=ROOT)
    one_thread = np.array(json.loads(out.stdout.strip().splitlines()[-1]))
    assert np.array_equal(here, one_thread)


def test_an_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="ransac must be one of numpy, open3d"):
        calib.PlaneDetectionOptions(ransac="pcl")
