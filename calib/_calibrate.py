"""The paper's method end to end: planes -> labelled faces -> vertices -> Kabsch -> base_from_camera."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ._errors import CalibrationError, InputError, PlaneDetectionError
from ._geometry import apply_transform, intersect_planes, invert_transform, rigid_transform_kabsch
from ._labelling import FaceLabelling, label_planes, pose_from_faces
from ._planes import DetectedPlane, PlaneDetectionOptions, detect_planes, refit_planes
from ._target import Target

__all__ = ["FacePlane", "Calibration", "calibrate", "calibrate_located", "locate_vertices", "report_dict"]

#: At most this many target-sized clusters are tried, largest first.
MAX_CLUSTERS_TRIED = 4
#: A measured face must have this share of its inliers on the target's face patch (under the fitted pose).
MIN_ON_PATCH_FRACTION = 0.7


@dataclass(frozen=True)
class FacePlane:
    """A target face as measured in the camera frame.

    normal : (3,) unit outward normal, camera optical frame
    offset_m : plane ``normal . x = offset_m``
    n_inliers : points that support it (0 for a derived face)
    rms_m : RMS residual of its inliers (NaN for a derived face)
    derived_from : names of the parallel faces it was shifted from, empty if measured
    inliers : (n_inliers,) indices into the cloud of the points of the final fit
    """

    name: str
    normal: np.ndarray
    offset_m: float
    n_inliers: int
    rms_m: float
    derived_from: tuple[str, ...] = ()
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of a calibration.

    base_from_camera : (4,4), maps camera optical-frame points (x right, y down, z forward) to the robot base frame, metres
    vertices_camera : (V,3) vertices found in the cloud, metres, camera frame
    touched_base : (V,3) touched vertices, metres, base frame
    residuals_m : (V,3) touched_base - base_from_camera(vertices_camera), metres, base frame
    vertex_conditions : (V,) condition number of each vertex's 3x3 plane intersection
    """

    base_from_camera: np.ndarray
    vertex_ids: np.ndarray
    vertices_camera: np.ndarray
    touched_base: np.ndarray
    residuals_m: np.ndarray
    vertex_conditions: np.ndarray
    vertex_derived: tuple[tuple[str, ...], ...]
    faces: tuple[FacePlane, ...]
    planes: tuple[DetectedPlane, ...]
    labelling: FaceLabelling
    detection_info: dict
    timings_s: dict = field(default_factory=dict)

    @property
    def residual_norms_m(self) -> np.ndarray:
        return np.linalg.norm(self.residuals_m, axis=1)

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residuals_m**2, axis=1))))


def _face_planes(cloud: np.ndarray, planes: list[DetectedPlane], labelling: FaceLabelling, target: Target, *, edge_guard_m: float) -> list[FacePlane | None]:
    """Measured plane of every face the cloud shows; parallel-shifted planes for the faces it hides."""
    seen = [f for f in range(target.n_faces) if labelling.planes_of_face(f)]
    measured: list[FacePlane | None] = [None] * target.n_faces
    if seen:
        candidates, normals, offsets = [], [], []
        for f in seen:
            js = labelling.planes_of_face(f)
            candidates.append(np.unique(np.concatenate([planes[j].inliers for j in js])))
            main = max(js, key=lambda j: planes[j].n_inliers)
            normals.append(planes[main].normal)
            offsets.append(planes[main].offset_m)
        fits = refit_planes(cloud, candidates, np.array(normals), np.array(offsets), edge_guard_m=edge_guard_m)
        for f, (n, d, idx, rms) in zip(seen, fits):
            measured[f] = FacePlane(target.face_names[f], n, d, len(idx), rms, (), idx)
        _reject_off_patch(cloud, measured, target, margin_m=max(3e-3, 1.5 * edge_guard_m))
    out = list(measured)
    for f in range(target.n_faces):
        if measured[f] is not None:
            continue
        # e_f = d_f + s (e_g - d_g) for each measured parallel face g with n_f = s n_g (target dimensions known).
        sources = [(g, s) for g, s in target.parallel_faces(f) if measured[g] is not None]
        if not sources:
            continue
        w = np.array([measured[g].n_inliers for g, _ in sources], float)
        normal = np.sum([wi * s * measured[g].normal for wi, (g, s) in zip(w, sources)], axis=0)
        normal /= np.linalg.norm(normal)
        offset = np.sum([wi * (target.face_offsets_m[f] + s * (measured[g].offset_m - target.face_offsets_m[g])) for wi, (g, s) in zip(w, sources)]) / w.sum()
        out[f] = FacePlane(target.face_names[f], normal, float(offset), 0, float("nan"), tuple(target.face_names[g] for g, _ in sources))
    return out


def _on_patch_fraction(points_target: np.ndarray, face: int, target: Target, margin_m: float) -> float:
    """Share of points whose projection on face ``face`` lies on that face of the solid (within ``margin_m``)."""
    n, d = target.face_normals[face], target.face_offsets_m[face]
    proj = points_target - (points_target @ n - d)[:, None] * n
    step = 0.5e-3
    inner = target.contains(proj - step * n, tol_m=margin_m)
    outer = target.contains(proj + step * n, tol_m=-margin_m)
    return float(np.mean(inner & ~outer)) if len(points_target) else 0.0


def _reject_off_patch(cloud: np.ndarray, measured: list, target: Target, *, margin_m: float) -> None:
    """Drop measured faces whose points do not lie on the target's face under the pose from all faces.

    Guards against planes that match the faces' normals and offsets by chance
    (clutter, noise): their points are not where the piece's face is.
    """
    for _ in range(target.n_faces):
        idx = [f for f, m in enumerate(measured) if m is not None]
        if len(idx) < 3:
            return
        normals = np.array([measured[f].normal for f in idx])
        if np.linalg.matrix_rank(normals, tol=0.3) < 3:
            return
        pose = pose_from_faces(normals, np.array([measured[f].offset_m for f in idx]), np.array(idx), np.array([measured[f].n_inliers for f in idx], float), target)
        target_from_camera = invert_transform(pose)
        fractions = {f: _on_patch_fraction(apply_transform(target_from_camera, cloud[measured[f].inliers]), f, target, margin_m) for f in idx}
        worst = min(fractions, key=fractions.get)
        if fractions[worst] >= MIN_ON_PATCH_FRACTION:
            return
        measured[worst] = None


def locate_vertices(
    cloud_camera: np.ndarray,
    *,
    target: Target,
    rng: np.random.Generator,
    detection: PlaneDetectionOptions = PlaneDetectionOptions(),
) -> dict:
    """Steps 1-3 of the method: the target's vertices in the camera frame.

    Returns a dict with ``vertices_camera`` ((V,3) metres, NaN where undetermined),
    ``conditions`` (V,), ``derived`` (per vertex, the derived faces used), ``faces``,
    ``planes``, ``labelling``, ``detection_info``.
    """
    cloud = np.asarray(cloud_camera, float)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise InputError(f"cloud must have shape (N, 3), got {cloud.shape}")
    if len(cloud) < 1000:
        raise InputError(f"cloud has {len(cloud)} points; a capture of the target needs at least 1000")
    # Clutter of the target's size may stand in the cloud: try the target-sized clusters, largest first,
    # until one's planes match the target's geometry.
    # Every attempt starts from the same generator state, so that the clusters (and their ranking by size,
    # which can be close between the piece and a box of its size) are the same in each attempt.
    state = rng.bit_generator.state
    rank = 0
    while True:
        rng.bit_generator.state = state
        planes, info = detect_planes(cloud, target_size_m=target.size_m(), rng=rng, options=replace(detection, cluster_rank=rank))
        try:
            labelling = label_planes(planes, target)
            break
        except PlaneDetectionError:
            rank += 1
            if rank >= min(info.get("clusters_of_target_size", 0), MAX_CLUSTERS_TRIED):
                raise
    faces = _face_planes(cloud, planes, labelling, target, edge_guard_m=2.0 * info["threshold_m"])
    vertices = np.full((target.n_vertices, 3), np.nan)
    conditions = np.full(target.n_vertices, np.nan)
    derived: list[tuple[str, ...]] = []
    missing: list[str] = []
    for k, fidx in enumerate(target.vertex_faces):
        fp = [faces[f] for f in fidx]
        if any(p is None for p in fp):
            lost = [target.face_names[f] for f, p in zip(fidx, fp) if p is None]
            missing.append(f"{target.vertex_ids[k]} (no {', '.join(lost)})")
            derived.append(())
            continue
        vertices[k], conditions[k] = intersect_planes(np.array([p.normal for p in fp]), np.array([p.offset_m for p in fp]))
        derived.append(tuple(p.name for p in fp if p.derived_from))
    n_measured = sum(p is not None and not p.derived_from for p in faces)
    info = dict(info, faces_measured=n_measured, vertices_missing=missing)
    # The vertices must form the target's shape: compare with the target posed by its faces.
    ok = np.isfinite(vertices[:, 0])
    if ok.sum() >= 3:
        fit = rigid_transform_kabsch(target.vertices_target[ok], vertices[ok])
        deviation = np.linalg.norm(apply_transform(fit, target.vertices_target[ok]) - vertices[ok], axis=1)
        limit = max(2e-3, 2.0 * info["threshold_m"])
        info["shape_deviation_max_m"] = float(deviation.max())
        if deviation.max() > limit:
            worst = target.vertex_ids[ok][int(deviation.argmax())]
            raise CalibrationError(
                f"the vertices found in the cloud do not form the target's shape (vertex {worst} is {deviation.max() * 1e3:.2f} mm off, limit {limit * 1e3:.1f} mm)"
            )
    return {"vertices_camera": vertices, "conditions": conditions, "derived": tuple(derived), "faces": tuple(faces),
            "planes": tuple(planes), "labelling": labelling, "detection_info": info}


def calibrate(
    touched_base: np.ndarray,
    cloud_camera: np.ndarray,
    *,
    target: Target,
    rng: np.random.Generator,
    detection: PlaneDetectionOptions = PlaneDetectionOptions(),
) -> Calibration:
    """Calibrate the camera to the robot base from touched vertices and one cloud.

    Parameters
    ----------
    touched_base : (V, 3) float array, metres, robot base frame, in the target's vertex order
    cloud_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
    target : the target's geometry
    rng : numpy Generator (seeds RANSAC)

    Raises
    ------
    InputError, PlaneDetectionError, DegenerateGeometryError
    """
    t0 = time.perf_counter()
    _check_touched(touched_base, target)
    located = locate_vertices(cloud_camera, target=target, rng=rng, detection=detection)
    cal = calibrate_located(touched_base, located, target=target)
    t1 = time.perf_counter()
    cal.timings_s.update({"planes_and_vertices": t1 - t0 - cal.timings_s["kabsch"], "total": t1 - t0})
    return cal


def _check_touched(touched_base: np.ndarray, target: Target) -> np.ndarray:
    touched = np.asarray(touched_base, float)
    if touched.ndim != 2 or touched.shape[1] != 3:
        raise InputError(f"touched points must have shape (N, 3), got {touched.shape}")
    if len(touched) != target.n_vertices:
        raise InputError(f"points file has {len(touched)} rows; the target {target.name!r} needs {target.n_vertices}, one per vertex in touch order")
    return touched


def calibrate_located(touched_base: np.ndarray, located: dict, *, target: Target) -> Calibration:
    """Step 4 of the method on vertices already located (``locate_vertices``'s result): Kabsch.

    The same cloud can then be calibrated against several sets of touches without locating its vertices again.
    """
    touched = _check_touched(touched_base, target)
    t1 = time.perf_counter()
    vertices = located["vertices_camera"]
    if located["detection_info"]["vertices_missing"]:
        raise PlaneDetectionError(
            "vertices not determined by the cloud: " + "; ".join(located["detection_info"]["vertices_missing"]),
            found=located["detection_info"]["faces_measured"], needed=9,
        )
    base_from_camera = rigid_transform_kabsch(vertices, touched)
    residuals = touched - apply_transform(base_from_camera, vertices)
    t2 = time.perf_counter()
    return Calibration(
        base_from_camera=base_from_camera, vertex_ids=target.vertex_ids.copy(), vertices_camera=vertices, touched_base=touched,
        residuals_m=residuals, vertex_conditions=located["conditions"], vertex_derived=located["derived"],
        faces=tuple(f for f in located["faces"] if f is not None), planes=located["planes"], labelling=located["labelling"],
        detection_info=located["detection_info"], timings_s={"kabsch": t2 - t1},
    )


def report_dict(cal: Calibration) -> dict:
    """A JSON-ready report of a calibration (lengths in mm)."""
    m = cal.base_from_camera.copy()
    m[:3, 3] *= 1e3
    return {
        "base_from_camera": m.tolist(),
        "units": {"translation": "mm", "residuals": "mm"},
        "frames": "base_from_camera maps camera optical frame (x right, y down, z forward) to robot base",
        "vertex_rms_mm": cal.rms_m * 1e3,
        "vertex_max_mm": float(cal.residual_norms_m.max() * 1e3),
        "vertices": [
            {"id": int(i), "residual_mm": float(r * 1e3), "residual_xyz_mm": (v * 1e3).tolist(), "condition": float(c),
             "derived_faces": list(d), "camera_xyz_mm": (x * 1e3).tolist()}
            for i, r, v, c, d, x in zip(cal.vertex_ids, cal.residual_norms_m, cal.residuals_m, cal.vertex_conditions, cal.vertex_derived, cal.vertices_camera)
        ],
        "faces": [
            {"name": f.name, "inliers": f.n_inliers, "rms_mm": None if np.isnan(f.rms_m) else f.rms_m * 1e3, "derived_from": list(f.derived_from)}
            for f in cal.faces
        ],
        "detection": {(k[:-2] + "_mm" if k.endswith("_m") else k): (v * 1e3 if k.endswith("_m") else v) for k, v in cal.detection_info.items() if k != "table"}
        | {"table_found": cal.detection_info.get("table") is not None},
        "timings_s": cal.timings_s,
    }
