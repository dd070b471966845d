"""The camera-repeatability study: its files, its statistics, and (slow) the paper's figure 7."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.stats import chi

from sim._studies import camera_repeatability, max_chi_share


def test_max_chi_share_is_the_best_over_scales():
    scales = np.geomspace(0.01, 1.0, 4000)
    brute = np.max(chi(3, scale=scales).cdf(0.2) - chi(3, scale=scales).cdf(0.1))
    assert max_chi_share(0.1, 0.2) == pytest.approx(brute, abs=1e-4)
    assert max_chi_share(1.8, 2.0) < 0.1  # a +-5 % band cannot hold 60 % of chi-3 distances


def test_study_writes_pairwise_distances_and_histogram(tmp_path):
    res = camera_repeatability("zivid-one-plus-m", captures=3, seed=1, out_dir=tmp_path, show_progress=False)
    rows = list(csv.DictReader(open(tmp_path / "camera_repeatability.csv")))
    assert len(rows) == 3 * 15 and set(rows[0]) == {"vertex", "capture_a", "capture_b", "distance_mm"}
    d = np.array([float(r["distance_mm"]) for r in rows])
    np.testing.assert_allclose(d, res["distances_mm"])
    # distances are recomputed from the vertices found in each capture
    v = res["vertices_camera"]
    assert float(rows[0]["distance_mm"]) == pytest.approx(np.linalg.norm(v[0, 0] - v[1, 0]) * 1e3)
    assert (tmp_path / "camera_repeatability.png").stat().st_size > 10_000
    assert res["summary"]["median_mm"] == pytest.approx(np.median(d))


@pytest.mark.slow
def test_paper_figure_7_centres():
    """7 captures per camera, as in the paper: the Kinect centres near 1.8-2.0 mm, the Zivid in 0.1-0.2 mm, ratio about ten."""
    z = camera_repeatability("zivid-one-plus-m", captures=7, seed=0, show_progress=False)["summary"]
    k = camera_repeatability("kinect360", captures=7, seed=0, show_progress=False)["summary"]
    assert 0.1 <= z["median_mm"] <= 0.2
    assert 1.5 <= k["median_mm"] <= 2.3
    assert 7 <= k["median_mm"] / z["median_mm"] <= 20
    # centred, not skewed to zero: few Kinect distances below half the median
    assert k["p10_mm"] > 0.4 * k["median_mm"]
    # at least 90 % of the best share Gaussian per-capture errors allow
    assert z["share_in_paper_band"] > 0.9 * z["gaussian_max_share_in_band"]
