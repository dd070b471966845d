"""The paper's error studies, run on the twin.

camera repeatability (paper, figure 7): 7 captures in a row without moving the
robot or the piece; for each vertex, the distance between its positions in
every pair of captures (21 pairs x 15 vertices = 315 distances). This is
camera (and fusion) error alone.
"""

from __future__ import annotations

import csv
import itertools
import os
import tempfile
from pathlib import Path

import numpy as np

import calib
from robots import load_robot

from ._camera import get_profile
from ._capture import ScanOptions, capture
from ._scene import Scene, TargetPlacement

__all__ = ["PAPER_REPEATABILITY_BANDS_MM", "camera_repeatability", "max_chi_share", "plot_repeatability"]

#: The paper's figure 7: where most of the pairwise distances lie (mm).
PAPER_REPEATABILITY_BANDS_MM = {"zivid-one-plus-m": (0.1, 0.2), "kinect360": (1.8, 2.0)}
PAPER_REPEATABILITY_SHARES = {"zivid-one-plus-m": 0.80, "kinect360": 0.60}


def _progress_bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="capture", leave=True, dynamic_ncols=True)


def camera_repeatability(
    camera: str,
    *,
    captures: int = 7,
    seed: int = 0,
    out_dir: str | Path | None = None,
    scan: ScanOptions = ScanOptions(),
    capture_joints_deg=None,
    show_progress: bool = True,
) -> dict:
    """Run the camera-repeatability study; returns the distances and their summary.

    Writes ``camera_repeatability.csv`` (vertex, capture_a, capture_b, distance_mm)
    and ``camera_repeatability.png`` into ``out_dir`` when given.
    """
    from ._twin import DEFAULT_CAPTURE_JOINTS_DEG

    if captures < 2:
        raise ValueError(f"--captures must be at least 2, got {captures}")
    profile = get_profile(camera)
    target = calib.load_target()
    robot = load_robot("lrmate200id")
    q = np.radians(capture_joints_deg or DEFAULT_CAPTURE_JOINTS_DEG)
    streams = np.random.SeedSequence(seed).spawn(captures)
    vertices = []
    bar = _progress_bar(captures, f"{camera} captures") if show_progress else None
    with Scene(robot, target, TargetPlacement()) as scene:
        for k in range(captures):
            cap = capture(scene, profile, q, rng=np.random.default_rng(streams[k]), scan=scan)
            loc = calib.locate_vertices(cap.cloud_camera, target=target, rng=np.random.default_rng([seed, k]))
            vertices.append(loc["vertices_camera"])
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    vertices = np.array(vertices)  # (captures, V, 3) metres
    rows = []
    for a, b in itertools.combinations(range(captures), 2):
        d = np.linalg.norm(vertices[a] - vertices[b], axis=1)
        rows += [(int(v), a + 1, b + 1, float(x * 1e3)) for v, x in zip(target.vertex_ids, d)]
    dist = np.array([r[3] for r in rows])
    lo, hi = PAPER_REPEATABILITY_BANDS_MM.get(camera, (np.nan, np.nan))
    summary = {
        "camera": camera,
        "captures": captures,
        "distances": len(rows),
        "median_mm": float(np.nanmedian(dist)),
        "mean_mm": float(np.nanmean(dist)),
        "p10_mm": float(np.nanpercentile(dist, 10)),
        "p90_mm": float(np.nanpercentile(dist, 90)),
        "paper_band_mm": [lo, hi],
        "share_in_paper_band": float(np.mean((dist >= lo) & (dist <= hi))),
        "gaussian_max_share_in_band": max_chi_share(lo, hi) if np.isfinite(lo) else None,
        "paper_share": PAPER_REPEATABILITY_SHARES.get(camera),
        "undetermined_vertices": int(np.isnan(vertices[..., 0]).sum()),
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "camera_repeatability.csv", ["vertex", "capture_a", "capture_b", "distance_mm"], rows)
        plot_repeatability({camera: dist}, out / "camera_repeatability.png")
    return {"summary": summary, "distances_mm": dist, "vertices_camera": vertices, "rows": rows}


def max_chi_share(lo_mm: float, hi_mm: float, dof: int = 3) -> float:
    """Largest share of distances in [lo, hi] that Gaussian per-capture errors can give.

    The distance between two independent isotropic 3D Gaussian errors follows a chi distribution with
    3 degrees of freedom (fewer if the errors are confined to a plane or a line). Its shape is fixed,
    so only its scale can be tuned: this is the best share over all scales.
    """
    from scipy.optimize import minimize_scalar
    from scipy.stats import chi

    def neg(log_scale: float) -> float:
        d = chi(dof, scale=np.exp(log_scale))
        return -(d.cdf(hi_mm) - d.cdf(lo_mm))

    res = minimize_scalar(neg, bounds=(np.log(lo_mm / 10), np.log(hi_mm * 10)), method="bounded")
    return float(-res.fun)


def _write_csv(path: Path, header: list[str], rows: list[tuple]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".csv", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plot_repeatability(distances_mm: dict[str, np.ndarray], path: str | Path) -> None:
    """Probability histogram of the pairwise distances per camera, with the paper's band shaded (figure 7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(distances_mm)
    fig, axes = plt.subplots(1, n, figsize=(6.0 * n, 4.2), dpi=120, squeeze=False)
    for ax, (camera, d) in zip(axes[0], distances_mm.items()):
        d = d[np.isfinite(d)]
        top = max(np.percentile(d, 99.5) * 1.15, PAPER_REPEATABILITY_BANDS_MM.get(camera, (0, 0))[1] * 1.3)
        bins = np.linspace(0, top, 31)
        weights = np.full(len(d), 1.0 / len(d))
        ax.hist(d, bins=bins, weights=weights, color="#3a78b5", edgecolor="white")
        lo, hi = PAPER_REPEATABILITY_BANDS_MM.get(camera, (None, None))
        if lo is not None:
            share = np.mean((d >= lo) & (d <= hi))
            ax.axvspan(lo, hi, color="orange", alpha=0.25, label=f"paper's band {lo}-{hi} mm (twin: {share:.0%} of distances)")
        med = np.median(d)
        ax.axvline(med, color="k", linestyle="--", label=f"median {med:.3f} mm")
        ax.set_xlabel("distance between captures of the same vertex (mm)")
        ax.set_ylabel("probability per bin")
        ax.set_title(f"{camera}: camera repeatability, {len(d)} distances")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
