"""Plane detection in a cloud: background removal, sequential RANSAC, least-squares refits.

Pipeline (all in the camera optical frame, x right, y down, z forward, metres):

1. Voxel-downsample for detection (the full-resolution points are kept for the refits).
2. Estimate the cloud's noise from local plane fits; the RANSAC distance threshold follows from it.
   The neighbours (of the noise's sample points, and of every point for the point spacing) are
   looked up in the voxel grid, which decides them exactly for all but isolated points (those go
   to Open3D's KD-tree); distances and covariances are computed as Open3D computes them, so the
   numbers are the ones its ``estimate_covariances`` and ``compute_nearest_neighbor_distance`` give.
3. Remove the table: the dominant plane, if it is wider in its own plane than any face of the target, with
   everything behind it and everything farther above it than the target is tall. If nothing of the target's size
   stands on it (a camera tilted up sees more of a wall than of the table), the dominant plane of the rest is
   tried, up to ``PlaneDetectionOptions.table_candidates`` planes (default 1: the dominant plane only); a plane tried
   and passed over is removed with the table.
4. Keep the cluster (DBSCAN) whose size matches the target's.
5. Sequential RANSAC with the paper's adaptive iteration count N = log(1 - p) / log(1 - u^3),
   within groups of points whose normals agree, with a connectivity check on each plane.
   The hypotheses are scored in batches of 64 drawn from the caller's Generator, by one of two
   backends (``PlaneDetectionOptions.ransac``):

   - ``"numpy"`` (the default): a batch's distances are one BLAS product per block of points.
   - ``"open3d"``: each batch is one call of Open3D's ``segment_plane`` (C++, OpenMP), seeded
     from the Generator, with ``probability=1`` so that it scores the whole batch.

   Open3D's own adaptive stop cannot be used: its OpenMP threads race to lower the iteration
   count, so which hypotheses get scored depends on thread timing; with a fixed seed, repeated
   runs on a Zivid capture with two threads gave different planes. The batched form is
   reproducible whatever the thread count, and the backends' vertices differ only as two seeds
   of one backend do (``tests/test_planes_backends.py``, which prints both differences).
   ``cubecal bench --only calibrate`` times the calibration with each backend; the numpy one
   is the default because BLAS scores a batch faster than Open3D's loop over the points.
6. After labelling, refit each face by total least squares on the full-resolution points
   of its planes (``refit_planes``), with a robust (MAD) band, leaving out the points near
   another face's plane (edges, judged on the point's projection so that the cut does
   not select on the noise).
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..errors import InputError, PlaneDetectionError
from ..geometry import fit_plane, matmul_rows
from ._neighbours import _Neighbours, _noise_sigma, _voxelize

__all__ = ["DetectedPlane", "PlaneDetectionOptions", "detect_planes", "ransac_plane", "refit_planes"]


#: The RANSAC backends (module docstring, step 5).
RANSAC_BACKENDS = ("numpy", "open3d")
#: How far from a planar patch's box centre, along its normal, its plane may lie (``_patch_planes``).
PATCH_OFFSET_WINDOW_M = 3e-3
#: The plane detectors of step 5 (``PlaneDetectionOptions.detector``, ``cubecal calibrate --planes``), and their names in messages.
DETECTORS = ("ransac", "hough", "patches")
DETECTOR_NAMES = {"ransac": "RANSAC", "hough": "the Hough transform", "patches": "planar patch detection"}
#: Open3D's random generator is global to the process: a seed and the call that draws from it go together.
_OPEN3D_RANDOM_LOCK = threading.Lock()


@dataclass(frozen=True)
class PlaneDetectionOptions:
    """Options of the plane detection (SI units).

    Attributes
    ----------
    threshold_m : float or None, metres
        RANSAC inlier distance; ``None`` derives it from the estimated noise.
    voxel_m : float or None, metres
        Detection voxel; ``None`` picks one from the target size (``max(diagonal / 160, 0.5 mm)``).
    probability : float
        RANSAC success probability p in N = log(1-p)/log(1-u^3).
    max_iterations : int
        Cap on RANSAC iterations per plane.
    min_inliers : int
        Smallest plane kept, in detection points.
    max_planes : int
        Most planes extracted.
    remove_table : bool
        Remove the table (the dominant plane wider than any face of the target) and what lies behind it
        (module docstring, step 3).
    normal_knn : int
        Neighbours of each detection point in its normal estimate.
    normal_group_deg : float, degrees
        Points whose normals agree within this angle are searched for planes together.
    table_clearance_m : float, metres
        Points less than this above the table are the table (warped or fused tables).
    cluster_rank : int
        Which of the target-sized clusters to use, largest first (0: the largest).
    table_candidates : int
        How many planes, largest first, may be the table (module docstring, step 3). The default, 1, takes the
        dominant plane; more try the next plane of the rest of the cloud when nothing of the target's size stands on
        the one before, as when a camera tilted up sees more of a wall behind the table than of the table.
        (1 stays the default: over 10 Kinect sweep trials, 3 let a poor second view in and made the fits no better;
        README "Past the wall, over 10 trials".)
    ransac : {"numpy", "open3d"}
        The RANSAC backend (module docstring, step 5).
    detector : {"ransac", "hough", "patches"}
        How step 5 finds the planes (module docstring): sequential RANSAC, the randomized 3-D Hough transform
        (``calib.detect``, ``_hough``), or Open3D's robust planar patches. All feed the same labelling and refits.
    patch_normal_variance_deg, patch_coplanarity_deg, patch_outlier_ratio, patch_knn
        ``detect_planar_patches``' parameters (``detector="patches"``): how far a patch's normals may spread, how
        coplanar its points must be, the share of outliers it may hold, and the neighbours of its normal estimates.
        Tighter than Open3D's defaults (60 deg, 75 deg, 0.75, 30), which let a patch take the edge points of the next
        face on the twin's Zivid example (patch boxes 1.1-1.6 mm thick against 0.1-0.3 mm).

    Raises
    ------
    InputError
        An unknown ``ransac`` backend or ``detector``, or ``table_candidates`` not a whole number of at least 1 (a
        ``ValueError`` too, so callers that caught that still do).
    """

    threshold_m: float | None = None
    voxel_m: float | None = None
    probability: float = 0.99999
    max_iterations: int = 20000
    min_inliers: int = 25
    max_planes: int = 24
    remove_table: bool = True
    normal_knn: int = 24
    normal_group_deg: float = 20.0
    table_clearance_m: float = 3e-3  # points less than this above the table are the table (warped or fused tables)
    cluster_rank: int = 0  # which of the target-sized clusters, largest first
    table_candidates: int = 1  # planes that may be the table, largest first (step 3)
    ransac: str = "numpy"  # the RANSAC backend, "numpy" or "open3d" (module docstring, step 5)
    detector: str = "ransac"  # step 5's detector: "ransac", "hough" or "patches"
    patch_normal_variance_deg: float = 30.0
    patch_coplanarity_deg: float = 80.0
    patch_outlier_ratio: float = 0.5
    patch_knn: int = 30

    def __post_init__(self) -> None:
        if self.ransac not in RANSAC_BACKENDS:
            raise InputError(f"PlaneDetectionOptions.ransac must be one of {', '.join(RANSAC_BACKENDS)}; got {self.ransac!r}")
        if self.detector not in DETECTORS:
            raise InputError(f"PlaneDetectionOptions.detector must be one of {', '.join(DETECTORS)}; got {self.detector!r}")
        if isinstance(self.table_candidates, bool) or not isinstance(self.table_candidates, (int, np.integer)) or self.table_candidates < 1:
            raise InputError(f"PlaneDetectionOptions.table_candidates must be a whole number of at least 1; got {self.table_candidates!r}")


@dataclass(frozen=True, eq=False)
class DetectedPlane:
    """A plane found in the cloud.

    Attributes
    ----------
    normal : (3,) float array, unit normal, camera optical frame (x right, y down, z forward)
        Oriented toward the camera (so ``offset_m < 0``).
    offset_m : float, metres, camera optical frame
        The plane is ``normal . x = offset_m``.
    inliers : (K,) int array
        Indices into the full-resolution cloud of the points used in the final fit.
    rms_m : float, metres
        RMS orthogonal residual of the inliers.
    centroid : (3,) float array, metres, camera optical frame
        Mean of the inliers.
    n_inliers : int (property)
        ``len(inliers)``.
    """

    normal: np.ndarray
    offset_m: float
    inliers: np.ndarray
    rms_m: float
    centroid: np.ndarray

    @property
    def n_inliers(self) -> int:
        return int(len(self.inliers))


#: The dominant plane is the table if its narrow in-plane extent exceeds this share of the target's diagonal.
TABLE_MIN_EXTENT_OF_TARGET = 0.75


def _minor_extent(points: np.ndarray) -> float:
    """Narrow in-plane extent of a planar patch (2nd principal axis, 1st-99th percentile span), metres."""
    c = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(c[:: max(1, len(c) // 20000)], full_matrices=False)
    along = matmul_rows(c, vt[1])
    lo, hi = np.percentile(along, [1.0, 99.0])
    return float(hi - lo)


def _connected_largest(points: np.ndarray, eps: float) -> np.ndarray:
    """Indices of the largest DBSCAN cluster of ``points``."""
    from ..o3d_loader import o3d
    if len(points) == 0:
        return np.zeros(0, int)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=3, print_progress=False))
    if labels.max(initial=-1) < 0:
        return np.zeros(0, int)
    best = np.bincount(labels[labels >= 0]).argmax()
    return np.nonzero(labels == best)[0]


#: Rows of a product with a few columns computed at once: small blocks stay in cache, and in one
#: BLAS thread (a threaded product this small spends more time waking threads than multiplying).
_BLOCK_ROWS = 128


def _cone_votes(normals: np.ndarray, axes: np.ndarray, cos_tol: float) -> np.ndarray:
    """(R,A) bool: which of the (R,3) unit ``normals`` lie within the cone of each of the (A,3) ``axes``."""
    votes = np.empty((len(normals), len(axes)), bool)
    at = axes.T
    for s in range(0, len(normals), _BLOCK_ROWS):
        np.greater(normals[s:s + _BLOCK_ROWS] @ at, cos_tol, out=votes[s:s + _BLOCK_ROWS])
    return votes


def _normal_groups(normals: np.ndarray, *, cos_tol: float, min_size: int, rng: np.random.Generator, candidates: int = 400) -> list[np.ndarray]:
    """Greedy dominant directions: repeatedly take the normal with the most others within the cone, and its members."""
    remaining = np.arange(len(normals))
    groups = []
    while len(remaining) >= min_size:
        cand = remaining[rng.choice(len(remaining), size=min(candidates, len(remaining)), replace=False)]
        votes = _cone_votes(normals[remaining], normals[cand], cos_tol)
        best = np.count_nonzero(votes, axis=0).argmax()
        members = remaining[votes[:, best]]
        if len(members) < min_size:
            break
        # Re-centre the cone on the members' mean direction, then take its members.
        mean = normals[members].mean(axis=0)
        mean /= np.linalg.norm(mean)
        members = remaining[matmul_rows(normals[remaining], mean) > cos_tol]
        groups.append(members)
        remaining = np.setdiff1d(remaining, members, assume_unique=True)
    return groups


def _orient_to_camera(normal: np.ndarray, offset: float) -> tuple[np.ndarray, float]:
    # The camera sits at the origin; a visible face's outward normal points toward it, so n.x < 0 on the face.
    return (-normal, -offset) if offset > 0 else (normal, offset)


#: Points scored at once against a batch of RANSAC hypotheses: the block of distances stays in cache.
_SCORE_POINTS = 1024


def _count_blocks(pc: np.ndarray, normals: np.ndarray, offsets: np.ndarray, threshold_m: float, start: int, stop: int) -> np.ndarray:
    """``_count_within`` over the rows ``start:stop`` of ``pc`` (``start`` a multiple of ``_SCORE_POINTS``)."""
    counts = np.zeros(len(normals), np.intp)
    pt, column = pc.T, offsets[:, None]
    block = np.empty((len(normals), _SCORE_POINTS))
    for s in range(start, stop, _SCORE_POINTS):
        dist = np.matmul(normals, pt[:, s:s + _SCORE_POINTS], out=block[:, :min(_SCORE_POINTS, stop - s)])
        dist -= column
        np.abs(dist, out=dist)
        counts += np.count_nonzero(dist < threshold_m, axis=1)
    return counts


#: Rows from which ``_count_within`` scores in two threads (``scoring_threads``): below it, waking a thread costs more
#: than it saves.
_THREADED_SCORE_POINTS = 1 << 16
_SCORE_POOL: list = []
_SCORE_POOL_LOCK = threading.Lock()


def scoring_threads() -> int:
    """Threads ``_count_within`` scores a large point set in: 2 if the process may run on two cores or more, else 1
    (a sweep's worker pinned to one core scores in its own thread)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity on this platform (macOS, Windows)
        cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 1


def _score_pool():
    from concurrent.futures import ThreadPoolExecutor
    with _SCORE_POOL_LOCK:
        if not _SCORE_POOL:
            _SCORE_POOL.append(ThreadPoolExecutor(max_workers=1, thread_name_prefix="cubecal-ransac"))
        return _SCORE_POOL[0]


def _forget_score_pool() -> None:
    """In a forked child: the parent's helper thread did not come along, so its pool would never run a task."""
    global _SCORE_POOL_LOCK
    _SCORE_POOL.clear()
    _SCORE_POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_score_pool)


def _count_within(pc: np.ndarray, normals: np.ndarray, offsets: np.ndarray, threshold_m: float) -> np.ndarray:
    """(k,) number of rows of ``pc`` within ``threshold_m`` of each plane ``normals[j] . x = offsets[j]``.

    A large ``pc`` is scored in two halves at once, the second in a helper thread (numpy's products and comparisons
    release the GIL). Each block of ``_SCORE_POINTS`` rows is the same block either way, and integer counts add exactly:
    the counts are those of one thread, to the bit.
    """
    if len(pc) <= _SCORE_POINTS:
        return (np.abs(pc @ normals.T - offsets) < threshold_m).sum(axis=0)
    if len(pc) < _THREADED_SCORE_POINTS or scoring_threads() < 2:
        return _count_blocks(pc, normals, offsets, threshold_m, 0, len(pc))
    middle = (len(pc) // _SCORE_POINTS // 2) * _SCORE_POINTS
    second = _score_pool().submit(_count_blocks, pc, normals, offsets, threshold_m, middle, len(pc))
    first = _count_blocks(pc, normals, offsets, threshold_m, 0, middle)
    return first + second.result()


def _score_batch_numpy(pc: np.ndarray, threshold_m: float, rng: np.random.Generator, k: int) -> tuple[int, np.ndarray, float, None]:
    """The best of ``k`` hypotheses from 3 points drawn from ``rng``: (inlier count, normal, offset, None)."""
    idx = rng.integers(0, len(pc), size=(k, 3))
    a, b, c = pc[idx[:, 0]], pc[idx[:, 1]], pc[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n[ok] /= norm[ok, None]
    d = np.einsum("ij,ij->i", n, a)
    counts = np.where(ok, _count_within(pc, n, d, threshold_m), -1)
    j = int(np.argmax(counts))
    return int(counts[j]), n[j], float(d[j]), None


def _score_batch_open3d(cloud, threshold_m: float, rng: np.random.Generator, k: int) -> tuple[int, np.ndarray, float, np.ndarray]:
    """The same with Open3D's ``segment_plane``: ``k`` hypotheses, seeded from ``rng``, all scored (``probability=1``).

    Open3D returns the best hypothesis' inliers and the least-squares plane through them: (count, normal, offset, inliers).
    """
    from ..o3d_loader import o3d
    seed = int(rng.integers(0, 2**31 - 1))
    with _OPEN3D_RANDOM_LOCK:
        o3d.utility.random.seed(seed)
        model, inliers = cloud.segment_plane(threshold_m, 3, k, probability=1.0)
    model = np.asarray(model, float)
    return len(inliers), model[:3], float(-model[3]), np.asarray(inliers, np.intp)


def ransac_plane(
    points: np.ndarray, threshold_m: float, *, rng: np.random.Generator, probability: float = 0.99999, max_iterations: int = 20000, batch: int = 64,
    backend: str = "numpy",
) -> tuple[np.ndarray, float, np.ndarray, int]:
    """RANSAC plane with the adaptive iteration count N = log(1 - p) / log(1 - u^3).

    Parameters
    ----------
    points : (M, 3) float array, metres
    threshold_m : inlier distance
    probability : p, the chance that at least one sample of 3 is all inliers
    backend : "numpy" or "open3d" (module docstring, step 5)

    Returns
    -------
    normal (3,), offset, inlier indices (K,), iterations run
    """
    from ..o3d_loader import o3d
    m = len(points)
    if m < 3:
        return np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(0, int), 0
    best_count, best = -1, None
    needed, done = max_iterations, 0
    centre = points.mean(axis=0)
    pc = points - centre  # better conditioned distances
    if backend == "open3d":
        score = partial(_score_batch_open3d, o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pc)), threshold_m, rng)
    elif backend == "numpy":
        score = partial(_score_batch_numpy, pc, threshold_m, rng)
    else:
        raise ValueError(f"RANSAC backend must be one of {', '.join(RANSAC_BACKENDS)}; got {backend!r}")
    while done < min(needed, max_iterations):
        k = min(batch, max_iterations - done)
        count, n, d, inl = score(k)
        if count > best_count:
            best_count, best = count, (n, d, inl)
            u = best_count / m
            needed = max_iterations if u <= 0 else (1 if u >= 1 else int(np.ceil(np.log(1 - probability) / np.log(1 - u**3))))
        done += k
    n, d, inliers = best
    if inliers is None:
        inliers = np.nonzero(np.abs(matmul_rows(pc, n) - d) < threshold_m)[0]
    return n, float(d + n @ centre), inliers, done


@dataclass(frozen=True, eq=False)
class _Background:
    """What detection finds before it picks a cluster: the voxels, the noise, the table and the clusters on it.

    It does not depend on ``cluster_rank``; ``rng_state`` is the generator's state after it was found, so
    that a detection in another cluster can start from there without finding it again.
    """

    points: np.ndarray  # (N,3) full-resolution cloud
    ds: np.ndarray  # (M,3) voxel means
    voxel_of: np.ndarray  # (N,) voxel of each point
    keep: np.ndarray  # indices into ds of the points above the table
    labels: np.ndarray  # DBSCAN label of each kept point
    sized: list  # (size, label) of the target-sized clusters, largest first
    eps: float
    info: dict
    rng_state: dict


def find_background(pts: np.ndarray, *, target_size_m: float, rng: np.random.Generator, options: PlaneDetectionOptions) -> _Background:
    """Steps 1-4 of the pipeline (module docstring), for every cluster rank at once."""
    voxel = options.voxel_m or max(target_size_m / 160.0, 0.5e-3)
    ds, voxel_of, keys, dims = _voxelize(pts, voxel)
    neighbours = _Neighbours(ds, keys=keys, dims=dims, voxel_m=voxel)
    spacing = neighbours.median_nearest_distance()
    sigma = _noise_sigma(neighbours, knn=16, rng=rng, sample=4000)
    del neighbours
    thr = options.threshold_m or float(np.clip(4.0 * sigma, 0.25e-3, 10e-3))
    info: dict = {"voxel_m": voxel, "noise_sigma_m": sigma, "threshold_m": thr, "point_spacing_m": spacing, "table": None}

    if not (options.remove_table and len(ds) > 100):
        keep = np.arange(len(ds))
        labels, sized, eps = _sized_clusters(ds, keep, spacing=spacing, voxel=voxel, target_size_m=target_size_m, options=options)
        return _Background(pts, ds, voxel_of, keep, labels, sized, eps, info, rng.bit_generator.state)
    # The table is the dominant plane when the camera looks down at it. A camera tilted up can see more of a wall
    # behind the table than of the table: then nothing of the target's size stands in front of the dominant plane,
    # and the next plane of the rest of the cloud is tried, up to options.table_candidates planes.
    rest = np.arange(len(ds))
    tried: list[dict] = []
    first = None
    for _ in range(options.table_candidates):
        if len(rest) <= 100:
            break
        n, d, inl, _ = ransac_plane(ds[rest], max(thr, 0.75 * spacing), rng=rng, probability=options.probability, max_iterations=options.max_iterations, backend=options.ransac)
        inl = rest[inl]
        n, d = _orient_to_camera(n, d)
        # A table is wider, in its own plane, than any face of the piece can be: the piece's faces are at
        # most as wide (in their narrow direction) as half its diagonal. Measured in the plane, this holds
        # for a cloud cropped close around the piece too, where the table shows only a little beyond it.
        minor = _minor_extent(ds[inl]) if len(inl) >= 3 else 0.0
        if not tried:
            info["dominant_plane_minor_extent_m"] = minor
        if minor <= TABLE_MIN_EXTENT_OF_TARGET * target_size_m:
            if not tried:  # no table at all: a cloud cropped to the piece
                keep = np.arange(len(ds))
                labels, sized, eps = _sized_clusters(ds, keep, spacing=spacing, voxel=voxel, target_size_m=target_size_m, options=options)
                return _Background(pts, ds, voxel_of, keep, labels, sized, eps, info, rng.bit_generator.state)
            break
        height = matmul_rows(ds[rest], n) - d  # > 0 on the camera side of the plane
        keep = rest[(height > max(2.0 * thr, options.table_clearance_m)) & (height < 1.2 * target_size_m)]
        table = {"normal": n.tolist(), "offset_m": d, "inliers": int(len(inl))}
        tried.append(table)
        if len(keep) >= 3 * options.min_inliers:
            labels, sized, eps = _sized_clusters(ds, keep, spacing=spacing, voxel=voxel, target_size_m=target_size_m, options=options)
            if first is None:
                first = (keep, labels, sized, eps, table)
            if sized:
                info["table"] = table
                if len(tried) > 1:
                    info["planes_not_the_table"] = tried[:-1]
                return _Background(pts, ds, voxel_of, keep, labels, sized, eps, info, rng.bit_generator.state)
        rest = np.setdiff1d(rest, inl, assume_unique=True)
    if first is None:
        raise PlaneDetectionError("nothing of the target's size stands on the table in the cloud", found=0, needed=3, hint=_wall_hint(options))
    keep, labels, sized, eps, info["table"] = first  # no plane tried has the target on it: as the dominant plane leaves it
    return _Background(pts, ds, voxel_of, keep, labels, sized, eps, info, rng.bit_generator.state)


def _wall_hint(options: PlaneDetectionOptions) -> str:
    """What a refusal on the table's side of step 3 suggests when only the dominant plane was tried."""
    if options.table_candidates > 1:
        return ""
    return ("if a wall or another plane fills more of the view than the table, let the next planes be the table "
            "(--table-candidates 3, PlaneDetectionOptions.table_candidates)")


def _sized_clusters(ds: np.ndarray, keep: np.ndarray, *, spacing: float, voxel: float, target_size_m: float, options: PlaneDetectionOptions):
    """DBSCAN labels of ``ds[keep]``, the (size, label) of its clusters of the target's size (largest first) and eps."""
    from ..o3d_loader import o3d
    eps = max(3.0 * spacing, 2.0 * voxel)
    kept = ds[keep]
    labels = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept)).cluster_dbscan(eps=eps, min_points=5, print_progress=False))
    sized = []
    n_labels = labels.max(initial=-1) + 1
    if n_labels:
        clustered = np.flatnonzero(labels >= 0)
        order = clustered[np.argsort(labels[clustered], kind="stable")]
        sizes = np.bincount(labels[clustered], minlength=n_labels)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        lo = np.minimum.reduceat(kept[order], starts, axis=0)
        hi = np.maximum.reduceat(kept[order], starts, axis=0)
        for lab in range(n_labels):
            diag = float(np.linalg.norm(hi[lab] - lo[lab]))
            if 0.25 * target_size_m <= diag <= 1.5 * target_size_m:
                sized.append((int(sizes[lab]), lab))
    sized.sort(reverse=True)
    return labels, sized, eps


def planes_of_cluster(bg: _Background, *, target_size_m: float, rng: np.random.Generator, options: PlaneDetectionOptions) -> tuple[list[DetectedPlane], dict]:
    """Steps 5-6 in the cluster of rank ``options.cluster_rank``; ``rng`` continues from ``bg.rng_state``."""
    from ..o3d_loader import o3d
    pts, ds, eps, thr = bg.points, bg.ds, bg.eps, bg.info["threshold_m"]
    info = dict(bg.info)
    sized = bg.sized
    if len(sized) <= options.cluster_rank:
        hint = _wall_hint(options) if bg.info["table"] is not None else ""
        raise PlaneDetectionError(f"no {'' if not options.cluster_rank else 'other '}cluster in the cloud has the target's size ({target_size_m * 1e3:.0f} mm)",
                                  found=0, needed=3, hint=hint)
    best = sized[options.cluster_rank][1]
    info["clusters_of_target_size"] = len(sized)
    cluster = bg.keep[bg.labels == best]
    info["cluster_points"] = int(len(cluster))

    # Sequential RANSAC within groups of points whose normals agree. Small faces in noisy
    # clouds (a 15 mm step seen by a Kinect) otherwise lose to a plane cutting diagonally
    # across several steps; a normal group holds only parallel faces, which RANSAC separates.
    cpts = ds[cluster]
    cpcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cpts))
    cpcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(options.normal_knn))
    normals = np.asarray(cpcd.normals)
    normals = np.where((np.einsum("ij,ij->i", normals, cpts) > 0)[:, None], -normals, normals)
    info["detector"] = options.detector
    if options.detector == "ransac":
        found = _ransac_planes(ds, cluster, normals, thr, eps, rng, options)
    elif options.detector == "patches":
        found = _patch_planes(ds, cluster, cpcd, thr, eps, options)
    else:
        found = _hough_planes(ds, cluster, thr, eps, rng, options)

    if not found:
        raise PlaneDetectionError(f"{DETECTOR_NAMES[options.detector]} found no plane on the target", found=0, needed=3)

    # Each plane keeps the full-resolution points of its voxels; the refit on them follows labelling
    # (see ``refit_planes``), so that only the target's faces compete for edge points.
    planes: list[DetectedPlane] = []
    for (n, d, _), cand in zip(found, _points_of_voxel_sets(bg.voxel_of, len(ds), [vox for _, _, vox in found])):
        r = matmul_rows(pts[cand], n) - d
        planes.append(DetectedPlane(n, float(d), cand, float(np.sqrt(np.mean(r**2))), pts[cand].mean(axis=0)))
    planes.sort(key=lambda pl: -pl.n_inliers)
    return planes, info


def _ransac_planes(ds: np.ndarray, cluster: np.ndarray, normals: np.ndarray, thr: float, eps: float, rng: np.random.Generator,
                   options: PlaneDetectionOptions) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Step 5 with ``detector="ransac"``: sequential RANSAC within normal groups, each plane's largest connected part."""
    found: list[tuple[np.ndarray, float, np.ndarray]] = []
    for group in _normal_groups(normals, cos_tol=np.cos(np.radians(options.normal_group_deg)), min_size=options.min_inliers, rng=rng):
        pool = cluster[group]
        while len(pool) >= options.min_inliers and len(found) < options.max_planes:
            _, _, inl, _ = ransac_plane(ds[pool], thr, rng=rng, probability=options.probability, max_iterations=options.max_iterations, backend=options.ransac)
            if len(inl) < options.min_inliers:
                break
            part = inl[_connected_largest(ds[pool[inl]], eps)]
            if len(part) < options.min_inliers:
                pool = np.delete(pool, inl)
                continue
            n, d, _ = fit_plane(ds[pool[part]])
            n, d = _orient_to_camera(n, d)
            found.append((n, d, pool[part]))
            pool = np.delete(pool, part)
    return found


def _connected_planes(ds: np.ndarray, members: np.ndarray, eps: float, min_inliers: int) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """A detected plane's points split into their connected parts (DBSCAN), each of ``min_inliers`` or more refitted alone.

    Two coplanar faces that do not touch (the podium's flush back faces, seen from behind) are one plane to a detector that
    sees only the plane's parameters; the labelling needs them as two.
    """
    from ..o3d_loader import o3d
    if len(members) < min_inliers:
        return []
    labels = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(ds[members])).cluster_dbscan(eps=eps, min_points=3, print_progress=False))
    out = []
    for lab in range(labels.max(initial=-1) + 1):
        part = members[labels == lab]
        if len(part) >= min_inliers:
            n, d, _ = fit_plane(ds[part])
            n, d = _orient_to_camera(n, d)
            out.append((n, d, part))
    return out


def _patch_planes(ds: np.ndarray, cluster: np.ndarray, cpcd, thr: float, eps: float,
                  options: PlaneDetectionOptions) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Step 5 with ``detector="patches"``: Open3D's robust planar patches (Araujo & Oliveira 2020) on the cluster's normals.

    ``detect_planar_patches`` returns each patch as an oriented box whose third axis is the plane's normal; it has no
    randomness. The box's centre is not always on the plane: on the noise-free synthetic capture it lay up to 0.9 mm
    off it along the normal, the box 0 mm thick. So each patch's plane keeps the box's normal and takes its offset
    from the points in the box's extent whose normals agree (within 18 deg) and which lie within a window of the
    centre (``PATCH_OFFSET_WINDOW_M``, or 4 thresholds; parallel faces of a target are farther apart): their median.
    A cluster point then belongs to the patch whose plane is nearest among those whose box (grown in its plane by the
    threshold) holds it, if that plane is within the threshold.
    """
    from ..o3d_loader import o3d
    boxes = cpcd.detect_planar_patches(normal_variance_threshold_deg=options.patch_normal_variance_deg, coplanarity_deg=options.patch_coplanarity_deg,
                                       outlier_ratio=options.patch_outlier_ratio, min_plane_edge_length=0.0, min_num_points=options.min_inliers,
                                       search_param=o3d.geometry.KDTreeSearchParamKNN(options.patch_knn))
    cpts = ds[cluster]
    normals = np.asarray(cpcd.normals)
    best = np.full(len(cpts), np.inf)
    owner = np.full(len(cpts), -1)
    window = max(PATCH_OFFSET_WINDOW_M, 4.0 * thr)
    for j, box in enumerate(boxes):
        rotation, centre, half = np.asarray(box.R), np.asarray(box.center), 0.5 * np.asarray(box.extent)
        local = (cpts - centre) @ rotation  # the box's axes: two in the plane, the third its normal
        inside = (np.abs(local[:, 0]) <= half[0] + thr) & (np.abs(local[:, 1]) <= half[1] + thr)
        agree = inside & (np.abs(normals @ rotation[:, 2]) > np.cos(np.radians(18.0))) & (np.abs(local[:, 2]) < window)
        if not agree.any():
            continue
        dist = np.abs(local[:, 2] - np.median(local[agree, 2]))
        take = inside & (dist < thr) & (dist < best)
        best[take], owner[take] = dist[take], j
    found = []
    for j in range(len(boxes)):
        found.extend(_connected_planes(ds, cluster[owner == j], eps, options.min_inliers))
    return sorted(found, key=lambda p: -len(p[2]))[:options.max_planes]


def _hough_planes(ds: np.ndarray, cluster: np.ndarray, thr: float, eps: float, rng: np.random.Generator,
                  options: PlaneDetectionOptions) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Step 5 with ``detector="hough"``: the randomized 3-D Hough transform with a ball accumulator (``_hough``)."""
    from ._hough import hough_planes
    found = []
    for n, d, idx in hough_planes(ds[cluster], threshold_m=thr, rng=rng, min_inliers=options.min_inliers, max_planes=options.max_planes):
        found.extend(_connected_planes(ds, cluster[idx], eps, options.min_inliers))
    return found[:options.max_planes]


def _points_of_voxel_sets(voxel_of: np.ndarray, n_voxels: int, voxel_sets: list[np.ndarray]) -> list[np.ndarray]:
    """For each set of voxels, the indices (increasing) of the points in them.

    The planes' voxel sets are disjoint (each plane's are taken out of the pool): one pass over the
    cloud then sorts its points by plane, in increasing index within each.
    """
    plane_of_voxel = np.full(n_voxels, -1, np.int32)
    for j, vox in enumerate(voxel_sets):
        plane_of_voxel[vox] = j
    if np.count_nonzero(plane_of_voxel >= 0) != sum(len(np.unique(v)) for v in voxel_sets):  # not disjoint
        out = []
        for vox in voxel_sets:
            mask = np.zeros(n_voxels, bool)
            mask[vox] = True
            out.append(np.nonzero(mask[voxel_of])[0])
        return out
    on_plane = np.flatnonzero(plane_of_voxel[voxel_of] >= 0)
    plane_of_point = plane_of_voxel[voxel_of[on_plane]]
    on_plane = on_plane[np.argsort(plane_of_point, kind="stable")]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(plane_of_point, minlength=len(voxel_sets)))])
    return [on_plane[bounds[j]:bounds[j + 1]] for j in range(len(voxel_sets))]


def detect_planes(
    cloud_camera: np.ndarray,
    *,
    target_size_m: float,
    rng: np.random.Generator,
    options: PlaneDetectionOptions = PlaneDetectionOptions(),
) -> tuple[list[DetectedPlane], dict]:
    """Find the planar faces of an object of the target's size in a cloud.

    Parameters
    ----------
    cloud_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
    target_size_m : diagonal of the target's bounding box, metres (sets voxel, cluster and table scales)
    rng : numpy Generator; every random draw of the detection comes from it, so that a seed gives the same planes

    Returns
    -------
    planes : list of DetectedPlane, largest first
    info : dict with ``threshold_m``, ``noise_sigma_m``, ``voxel_m``, ``table`` (normal, offset or None), ``cluster_points``
    """
    pts = np.asarray(cloud_camera, float)
    bg = find_background(pts, target_size_m=target_size_m, rng=rng, options=options)
    return planes_of_cluster(bg, target_size_m=target_size_m, rng=rng, options=options)


def refit_planes(
    cloud_camera: np.ndarray,
    candidates: list[np.ndarray],
    normals: np.ndarray,
    offsets: np.ndarray,
    *,
    edge_guard_m: float,
    iterations: int = 4,
) -> list[tuple[np.ndarray, float, np.ndarray, float]]:
    """Robust total-least-squares refits of several planes that share edges.

    Parameters
    ----------
    cloud_camera : (N,3) metres
    candidates : per plane, indices of the points that may belong to it
    normals, offsets : (P,3), (P,) starting planes, normals toward the camera
    edge_guard_m : a point whose projection on its plane lies this close to another plane is left out

    Returns
    -------
    list of ``(normal, offset, inlier_indices, rms)`` per plane.
    """
    normals = np.array(normals, float)
    offsets = np.array(offsets, float)
    inliers = [np.asarray(c) for c in candidates]
    points = [cloud_camera[c] for c in inliers]
    rms = np.full(len(candidates), np.nan)
    for _ in range(iterations):
        for k, cand in enumerate(candidates):
            p = points[k]
            n, d = normals[k], offsets[k]
            r = matmul_rows(p, n) - d
            mad = 1.4826 * np.median(np.abs(r - np.median(r)))
            sel = np.abs(r) < max(3.0 * mad, 1e-7)
            if len(normals) > 1:
                proj = p - r[:, None] * n
                others = np.delete(np.arange(len(normals)), k)
                near = np.abs(matmul_rows(proj, normals[others].T) - offsets[others]) < edge_guard_m
                sel &= ~near.any(axis=1)
            if sel.sum() < 3:
                continue
            n_new, d_new, rms[k] = fit_plane(p[sel])
            normals[k], offsets[k] = _orient_to_camera(n_new, d_new)
            inliers[k] = np.asarray(cand)[sel]
    return [(normals[k], float(offsets[k]), inliers[k], float(rms[k])) for k in range(len(candidates))]
