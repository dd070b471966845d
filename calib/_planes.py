"""Plane detection in a cloud: background removal, sequential RANSAC, least-squares refits.

Pipeline (all in the camera optical frame, x right, y down, z forward, metres):

1. Voxel-downsample for detection (the full-resolution points are kept for the refits).
2. Estimate the cloud's noise from local plane fits; the RANSAC distance threshold follows from it.
3. Remove the table: the dominant plane, if it is wider in its own plane than any face of the target, with
   everything behind it and everything farther above it than the target is tall.
4. Keep the cluster (DBSCAN) whose size matches the target's.
5. Sequential RANSAC with the paper's adaptive iteration count N = log(1 - p) / log(1 - u^3),
   within groups of points whose normals agree, with a connectivity check on each plane.
   The RANSAC is vectorised numpy (batches of hypotheses scored at once) drawing from the
   caller's Generator: Open3D's ``segment_plane`` has the same adaptive count, but it is
   multi-threaded and gave different planes for the same seed here, which breaks the
   project's same-seed-same-numbers rule.
6. After labelling, refit each face by total least squares on the full-resolution points
   of its planes (``refit_planes``), with a robust (MAD) band, leaving out the points near
   another face's plane (edges, judged on the point's projection so that the cut does
   not select on the noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._errors import PlaneDetectionError
from ._geometry import fit_plane
from ._o3d import o3d

__all__ = ["DetectedPlane", "PlaneDetectionOptions", "detect_planes", "ransac_plane", "refit_planes", "estimate_noise_sigma", "voxel_downsample"]


@dataclass(frozen=True)
class PlaneDetectionOptions:
    """Options of the plane detection (SI units).

    threshold_m : RANSAC inlier distance; ``None`` derives it from the estimated noise.
    voxel_m : detection voxel; ``None`` picks one from the target size.
    probability : RANSAC success probability p in N = log(1-p)/log(1-u^3).
    max_iterations : cap on RANSAC iterations per plane.
    min_inliers : smallest plane kept, in detection points.
    max_planes : most planes extracted.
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


@dataclass(frozen=True, eq=False)
class DetectedPlane:
    """A plane found in the cloud.

    normal : (3,) unit normal, camera frame, oriented toward the camera (so ``offset_m < 0``)
    offset_m : plane ``normal . x = offset_m``
    inliers : (K,) int indices into the full-resolution cloud used in the final fit
    rms_m : RMS orthogonal residual of the inliers
    centroid : (3,) mean of the inliers, metres
    """

    normal: np.ndarray
    offset_m: float
    inliers: np.ndarray
    rms_m: float
    centroid: np.ndarray

    @property
    def n_inliers(self) -> int:
        return int(len(self.inliers))


def voxel_downsample(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Average points per voxel. Returns ``(voxel_points (M,3), voxel_of_point (N,))``."""
    keys = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    sums = np.column_stack([np.bincount(inverse, points[:, k], len(counts)) for k in range(3)])
    return sums / counts[:, None], inverse


def estimate_noise_sigma(points: np.ndarray, *, knn: int = 16, rng: np.random.Generator, sample: int = 4000) -> float:
    """Median orthogonal scatter of local neighbourhoods (metres): the cloud's depth noise on smooth surfaces."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(knn))
    cov = np.asarray(pcd.covariances)
    idx = rng.choice(len(cov), size=min(sample, len(cov)), replace=False)
    lam = np.linalg.eigvalsh(cov[idx])[:, 0]
    # A k-point fit absorbs 3 degrees of freedom: rescale the variance.
    return float(np.sqrt(max(np.median(lam), 0.0) * knn / max(knn - 3, 1)))


#: The dominant plane is the table if its narrow in-plane extent exceeds this share of the target's diagonal.
TABLE_MIN_EXTENT_OF_TARGET = 0.75


def _minor_extent(points: np.ndarray) -> float:
    """Narrow in-plane extent of a planar patch (2nd principal axis, 1st-99th percentile span), metres."""
    c = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(c[:: max(1, len(c) // 20000)], full_matrices=False)
    along = c @ vt[1]
    lo, hi = np.percentile(along, [1.0, 99.0])
    return float(hi - lo)


def _connected_largest(points: np.ndarray, eps: float) -> np.ndarray:
    """Indices of the largest DBSCAN cluster of ``points``."""
    if len(points) == 0:
        return np.zeros(0, int)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=3, print_progress=False))
    if labels.max(initial=-1) < 0:
        return np.zeros(0, int)
    best = np.bincount(labels[labels >= 0]).argmax()
    return np.nonzero(labels == best)[0]


def _normal_groups(normals: np.ndarray, *, cos_tol: float, min_size: int, rng: np.random.Generator, candidates: int = 400) -> list[np.ndarray]:
    """Greedy dominant directions: repeatedly take the normal with the most others within the cone, and its members."""
    remaining = np.arange(len(normals))
    groups = []
    while len(remaining) >= min_size:
        cand = remaining[rng.choice(len(remaining), size=min(candidates, len(remaining)), replace=False)]
        votes = (normals[cand] @ normals[remaining].T) > cos_tol
        best = votes.sum(axis=1).argmax()
        members = remaining[votes[best]]
        if len(members) < min_size:
            break
        # Re-centre the cone on the members' mean direction, then take its members.
        mean = normals[members].mean(axis=0)
        mean /= np.linalg.norm(mean)
        members = remaining[normals[remaining] @ mean > cos_tol]
        groups.append(members)
        remaining = np.setdiff1d(remaining, members, assume_unique=True)
    return groups


def _orient_to_camera(normal: np.ndarray, offset: float) -> tuple[np.ndarray, float]:
    # The camera sits at the origin; a visible face's outward normal points toward it, so n.x < 0 on the face.
    return (-normal, -offset) if offset > 0 else (normal, offset)


def ransac_plane(
    points: np.ndarray, threshold_m: float, *, rng: np.random.Generator, probability: float = 0.99999, max_iterations: int = 20000, batch: int = 64
) -> tuple[np.ndarray, float, np.ndarray, int]:
    """RANSAC plane with the adaptive iteration count N = log(1 - p) / log(1 - u^3).

    Parameters
    ----------
    points : (M, 3) float array, metres
    threshold_m : inlier distance
    probability : p, the chance that at least one sample of 3 is all inliers

    Returns
    -------
    normal (3,), offset, inlier indices (K,), iterations run
    """
    m = len(points)
    if m < 3:
        return np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(0, int), 0
    best_count, best = -1, None
    needed, done = max_iterations, 0
    centre = points.mean(axis=0)
    pc = points - centre  # better conditioned distances
    while done < min(needed, max_iterations):
        k = min(batch, max_iterations - done)
        idx = rng.integers(0, m, size=(k, 3))
        a, b, c = pc[idx[:, 0]], pc[idx[:, 1]], pc[idx[:, 2]]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-12
        n[ok] /= norm[ok, None]
        d = np.einsum("ij,ij->i", n, a)
        counts = np.where(ok, (np.abs(pc @ n.T - d) < threshold_m).sum(axis=0), -1)
        j = int(np.argmax(counts))
        if counts[j] > best_count:
            best_count, best = int(counts[j]), (n[j], d[j])
            u = best_count / m
            needed = max_iterations if u <= 0 else (1 if u >= 1 else int(np.ceil(np.log(1 - probability) / np.log(1 - u**3))))
        done += k
    n, d = best
    inliers = np.nonzero(np.abs(pc @ n - d) < threshold_m)[0]
    return n, float(d + n @ centre), inliers, done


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
    rng : numpy Generator; seeds Open3D's RANSAC so that a seed gives the same planes

    Returns
    -------
    planes : list of DetectedPlane, largest first
    info : dict with ``threshold_m``, ``noise_sigma_m``, ``voxel_m``, ``table`` (normal, offset or None), ``cluster_points``
    """
    pts = np.asarray(cloud_camera, float)
    voxel = options.voxel_m or max(target_size_m / 160.0, 0.5e-3)
    ds, voxel_of = voxel_downsample(pts, voxel)
    sigma = estimate_noise_sigma(ds, rng=rng)
    spacing = float(np.median(np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(ds)).compute_nearest_neighbor_distance())))
    thr = options.threshold_m or float(np.clip(4.0 * sigma, 0.25e-3, 10e-3))
    info: dict = {"voxel_m": voxel, "noise_sigma_m": sigma, "threshold_m": thr, "point_spacing_m": spacing, "table": None}

    keep = np.arange(len(ds))
    if options.remove_table and len(ds) > 100:
        n, d, inl, _ = ransac_plane(ds, max(thr, 0.75 * spacing), rng=rng, probability=options.probability, max_iterations=options.max_iterations)
        n, d = _orient_to_camera(n, d)
        # A table is wider, in its own plane, than any face of the piece can be: the piece's faces are at
        # most as wide (in their narrow direction) as half its diagonal. Measured in the plane, this holds
        # for a cloud cropped close around the piece too, where the table shows only a little beyond it.
        minor = _minor_extent(ds[inl]) if len(inl) >= 3 else 0.0
        info["dominant_plane_minor_extent_m"] = minor
        if minor > TABLE_MIN_EXTENT_OF_TARGET * target_size_m:
            height = ds @ n - d  # > 0 on the camera side of the table
            keep = np.nonzero((height > max(2.0 * thr, options.table_clearance_m)) & (height < 1.2 * target_size_m))[0]
            info["table"] = {"normal": n.tolist(), "offset_m": d, "inliers": int(len(inl))}
    if len(keep) < 3 * options.min_inliers:
        raise PlaneDetectionError("nothing of the target's size stands on the table in the cloud", found=0, needed=3)

    # The cluster whose size matches the target.
    eps = max(3.0 * spacing, 2.0 * voxel)
    sub = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(ds[keep]))
    labels = np.asarray(sub.cluster_dbscan(eps=eps, min_points=5, print_progress=False))
    sized = []
    for lab in range(labels.max(initial=-1) + 1):
        members = labels == lab
        diag = float(np.linalg.norm(np.ptp(ds[keep][members], axis=0)))
        if 0.25 * target_size_m <= diag <= 1.5 * target_size_m:
            sized.append((int(members.sum()), lab))
    sized.sort(reverse=True)
    if len(sized) <= options.cluster_rank:
        raise PlaneDetectionError(f"no {'' if not options.cluster_rank else 'other '}cluster in the cloud has the target's size ({target_size_m * 1e3:.0f} mm)", found=0, needed=3)
    best = sized[options.cluster_rank][1]
    info["clusters_of_target_size"] = len(sized)
    cluster = keep[labels == best]
    info["cluster_points"] = int(len(cluster))

    # Sequential RANSAC within groups of points whose normals agree. Small faces in noisy
    # clouds (a 15 mm step seen by a Kinect) otherwise lose to a plane cutting diagonally
    # across several steps; a normal group holds only parallel faces, which RANSAC separates.
    cpts = ds[cluster]
    cpcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cpts))
    cpcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(options.normal_knn))
    normals = np.asarray(cpcd.normals)
    normals = np.where((np.einsum("ij,ij->i", normals, cpts) > 0)[:, None], -normals, normals)
    found: list[tuple[np.ndarray, float, np.ndarray]] = []
    for group in _normal_groups(normals, cos_tol=np.cos(np.radians(options.normal_group_deg)), min_size=options.min_inliers, rng=rng):
        pool = cluster[group]
        while len(pool) >= options.min_inliers and len(found) < options.max_planes:
            _, _, inl, _ = ransac_plane(ds[pool], thr, rng=rng, probability=options.probability, max_iterations=options.max_iterations)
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

    if not found:
        raise PlaneDetectionError("RANSAC found no plane on the target", found=0, needed=3)

    # Each plane keeps the full-resolution points of its voxels; the refit on them follows labelling
    # (see ``refit_planes``), so that only the target's faces compete for edge points.
    planes: list[DetectedPlane] = []
    for n, d, vox in found:
        mask = np.zeros(len(ds), bool)
        mask[vox] = True
        cand = np.nonzero(mask[voxel_of])[0]
        r = pts[cand] @ n - d
        planes.append(DetectedPlane(n, float(d), cand, float(np.sqrt(np.mean(r**2))), pts[cand].mean(axis=0)))
    planes.sort(key=lambda pl: -pl.n_inliers)
    return planes, info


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
    rms = np.full(len(candidates), np.nan)
    for _ in range(iterations):
        for k, cand in enumerate(candidates):
            p = cloud_camera[cand]
            n, d = normals[k], offsets[k]
            r = p @ n - d
            mad = 1.4826 * np.median(np.abs(r - np.median(r)))
            sel = np.abs(r) < max(3.0 * mad, 1e-7)
            if len(normals) > 1:
                proj = p - r[:, None] * n
                others = np.delete(np.arange(len(normals)), k)
                near = np.abs(proj @ normals[others].T - offsets[others]) < edge_guard_m
                sel &= ~near.any(axis=1)
            if sel.sum() < 3:
                continue
            n_new, d_new, rms[k] = fit_plane(p[sel])
            normals[k], offsets[k] = _orient_to_camera(n_new, d_new)
            inliers[k] = np.asarray(cand)[sel]
    return [(normals[k], float(offsets[k]), inliers[k], float(rms[k])) for k in range(len(candidates))]
