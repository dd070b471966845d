"""Steps 1 to 3 of the method on one cloud: the target's faces found and labelled, refitted, and its vertices located.

:func:`locate_vertices` takes a cloud in metres, camera optical frame (x right, y down, z forward), and returns the
vertices there with each face's plane and the detection's diagnostics; the estimator is the paper's plane
intersection or the target's pose fitted to every face's points (``ESTIMATORS``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..detect import (
    DetectedPlane, FaceLabelling, PlaneDetectionOptions, find_background, label_planes, planes_of_cluster, pose_from_faces,
    refit_planes,
)
from ..errors import CalibrationError, InputError, PlaneDetectionError
from ..geometry import apply_transform, intersect_planes, invert_transform, matmul_rows, rigid_transform_kabsch
from ..target import Target
from ._model_fit import fit_target_pose

__all__ = ["ESTIMATORS", "DEFAULT_ESTIMATOR", "MAX_CLUSTERS_TRIED", "MIN_ON_PATCH_FRACTION", "FacePlane", "LocatedVertices", "locate_vertices"]


#: The vertex estimators of :func:`locate_vertices`.
ESTIMATORS = ("intersect", "model")


#: The default: on the twin it is never worse than plane intersection and reaches the Cramer-Rao bound where
#: intersection does not (README, "Two estimators and the physical limit").
DEFAULT_ESTIMATOR = "model"


#: At most this many target-sized clusters are tried, largest first.
MAX_CLUSTERS_TRIED = 4


#: A measured face must have this share of its inliers on the target's face patch (under the fitted pose).
MIN_ON_PATCH_FRACTION = 0.7


@dataclass(frozen=True)
class FacePlane:
    """A target face as measured in the camera frame.

    Attributes
    ----------
    name : str
        The face's name in the target description (``Target.face_names``).
    normal : (3,) float array, unit outward normal, camera optical frame (x right, y down, z forward)
    offset_m : float, metres, camera optical frame
        The plane is ``normal . x = offset_m``.
    n_inliers : int
        Points that support it (0 for a derived face).
    rms_m : float, metres
        RMS orthogonal residual of its inliers (NaN for a derived face).
    derived_from : tuple of str
        Names of the measured parallel faces it was shifted from (by the target's known dimensions);
        empty if measured.
    inliers : (n_inliers,) int array
        Indices into the cloud of the points of the final fit (empty for a derived face).
    """

    name: str
    normal: np.ndarray
    offset_m: float
    n_inliers: int
    rms_m: float
    derived_from: tuple[str, ...] = ()
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)


@dataclass(frozen=True)
class LocatedVertices:
    """Steps 1-3 on one cloud: the target's vertices in the camera frame, with the faces and planes they came from.

    :func:`locate_vertices` returns it; :func:`calibrate_located`, :func:`calib.calibrate_mounted` and
    :func:`capture_prior_for` take it. V and F are the target's vertex and face counts; vertex rows run in
    ``target.vertex_ids`` order. Every frame is the camera optical frame (x right, y down, z forward).

    Attributes
    ----------
    vertices_camera : (V, 3) float array, metres, camera optical frame
        The vertices; NaN rows where a vertex is undetermined (one of its faces neither found nor derivable).
        With ``estimator="model"``: every vertex, posed by the fit.
    estimator : {"intersect", "model"}
        How the vertices were found from the measured faces (:func:`locate_vertices`).
    conditions : (V,) float array
        Condition number of each vertex's plane intersection (NaN where undetermined).
    derived : tuple of V tuples of str
        The derived faces each vertex's intersection used.
    faces : tuple of F FacePlane or None
        Each face's plane (camera optical frame): measured, derived from a parallel face, or None.
    planes : tuple of DetectedPlane
        The planes detected in the target's cluster.
    labelling : FaceLabelling or None
        Which detected planes are which face.
    detection_info : dict
        The detection's diagnostics (lengths in metres): ``threshold_m``, ``faces_measured``,
        ``vertices_missing``, ``vertex_missing_faces`` (vertex id -> names of its missing faces), ...
    face_points : dict of int -> (n, 3) float array, metres, camera optical frame
        Each measured face's inliers, by face index.
    vertices_camera_intersected : (V, 3) float array, metres, camera optical frame, or None
        With ``estimator="model"``: the vertices the faces' planes give (NaN where undetermined), against which
        :func:`calibrate_located` checks the result; else None.
    camera_from_target : (4, 4) float array, metres, target frame -> camera optical frame, or None
        With ``estimator="model"``: the target's fitted pose; else None.
    camera_from_target_covariance : (6, 6) float array, or None
        With ``estimator="model"``: the pose fit's covariance, left twist [omega (rad); v (m)] in the camera optical
        frame; else None.
    scale_check : calib.ScaleCheck or None
        The cloud's scale measured against the target (:func:`calib.checked_scale` sets it; with ``fit_scale`` the
        fields above are then the rescaled cloud's); None until checked.
    """

    vertices_camera: np.ndarray
    estimator: str
    conditions: np.ndarray
    derived: tuple[tuple[str, ...], ...]
    faces: tuple[FacePlane | None, ...]
    planes: tuple[DetectedPlane, ...]
    labelling: FaceLabelling | None
    detection_info: dict
    face_points: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    vertices_camera_intersected: np.ndarray | None = None
    camera_from_target: np.ndarray | None = None
    camera_from_target_covariance: np.ndarray | None = None
    scale_check: "ScaleCheck | None" = None  # noqa: F821 (calib.solve._scale, which imports this module)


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
    proj = points_target - (matmul_rows(points_target, n) - d)[:, None] * n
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
    estimator: str = DEFAULT_ESTIMATOR,
) -> LocatedVertices:
    """Steps 1-3 of the method: the target's vertices in the camera frame.

    Two estimators of the vertices (``estimator``):

    - ``"intersect"``: the paper's. Each face's plane is fitted alone (a hidden face is derived from a measured parallel
      one), and each vertex is the intersection of its three planes.
    - ``"model"``: the target's pose in the camera, ``camera_from_target``, is fitted jointly to every measured face's
      inliers by robust point-to-plane least squares on the rigid model (:func:`calib.fit_target_pose`, started from
      the intersected vertices), and every vertex, hidden ones included, is the posed model's. The fit's covariance
      (``camera_from_target_covariance``) carries the cloud's random error into the uncertainty.

    Parameters
    ----------
    cloud_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
        The capture; N >= 1000.
    target : Target
        The target's geometry.
    rng : numpy.random.Generator
        Seeds RANSAC and the clustering.
    detection : PlaneDetectionOptions
        Plane detection options.
    estimator : {"intersect", "model"}
        How the vertices are found from the measured faces (above).

    Returns
    -------
    LocatedVertices
        The vertices (``vertices_camera``: (V, 3), metres, camera optical frame, NaN rows where undetermined), the
        faces' planes and the detection's diagnostics; with ``"model"`` also the fitted ``camera_from_target``, its
        covariance and the intersected vertices.

    Raises
    ------
    InputError
        The cloud is not (N, 3) or has fewer than 1000 points.
    PlaneDetectionError
        Too few planes, or none of the target-sized clusters tried matches the target's geometry.
    CalibrationError
        The vertices found do not form the target's shape (a vertex off by more than
        ``max(2 mm, 2 * threshold)``).
    """
    if estimator not in ESTIMATORS:
        raise InputError(f"estimator {estimator!r}: expected one of {', '.join(ESTIMATORS)}")
    cloud = np.asarray(cloud_camera, float)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise InputError(f"cloud must have shape (N, 3), got {cloud.shape}")
    if len(cloud) < 1000:
        raise InputError(f"cloud has {len(cloud)} points; a capture of the target needs at least 1000")
    # Clutter of the target's size may stand in the cloud: try the target-sized clusters, largest first,
    # until one's planes match the target's geometry.
    # Every attempt starts from the same generator state, so that the clusters (and their ranking by size,
    # which can be close between the piece and a box of its size) are the same in each attempt.
    # The voxels, the noise, the table and the clusters do not depend on the rank: they are found once,
    # and each attempt continues from the generator state that finding them left (as if found again).
    background = find_background(cloud, target_size_m=target.size_m(), rng=rng, options=detection)
    rank = 0
    while True:
        rng.bit_generator.state = background.rng_state
        try:  # a cluster with no planes, or whose planes are not the target's: the next one
            planes, info = planes_of_cluster(background, target_size_m=target.size_m(), rng=rng, options=replace(detection, cluster_rank=rank))
            labelling = label_planes(planes, target)
            break
        except PlaneDetectionError:
            rank += 1
            if rank >= min(len(background.sized), MAX_CLUSTERS_TRIED):
                raise
    faces = _face_planes(cloud, planes, labelling, target, edge_guard_m=2.0 * info["threshold_m"])
    vertices = np.full((target.n_vertices, 3), np.nan)
    conditions = np.full(target.n_vertices, np.nan)
    derived: list[tuple[str, ...]] = []
    missing: list[str] = []
    missing_faces: dict[int, list[str]] = {}
    for k, fidx in enumerate(target.vertex_faces):
        fp = [faces[f] for f in fidx]
        if any(p is None for p in fp):
            lost = [target.face_names[f] for f, p in zip(fidx, fp) if p is None]
            missing.append(f"{target.vertex_ids[k]} (no {', '.join(lost)})")
            missing_faces[int(target.vertex_ids[k])] = lost
            derived.append(())
            continue
        vertices[k], conditions[k] = intersect_planes(np.array([p.normal for p in fp]), np.array([p.offset_m for p in fp]))
        derived.append(tuple(p.name for p in fp if p.derived_from))
    n_measured = sum(p is not None and not p.derived_from for p in faces)
    if n_measured <= 3 and any(target.parallel_faces(f) for f in range(target.n_faces)):
        # Three measured faces, one per direction, fit every corner of the piece where three such faces meet, and every
        # other vertex follows from them consistently, so the touches cannot tell the corners apart: on a Kinect scan at
        # three times its noise, planar patches kept three faces of a cluster whose labelling put the piece 173 mm off
        # (residual RMS 0.08 mm, verdict ok). Refuse rather than guess.
        raise PlaneDetectionError(f"only {n_measured} of the target's faces were measured in the cloud ({', '.join(p.name for p in faces if p is not None and not p.derived_from)}); "
                                  "three faces, one per direction, fit several corners of the piece equally well", found=n_measured, needed=4)
    info = dict(info, faces_measured=n_measured, vertices_missing=missing, vertex_missing_faces=missing_faces)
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
    face_points = {f: cloud[face.inliers] for f, face in enumerate(faces) if face is not None and not face.derived_from}
    model_fit, intersected = None, None
    if estimator == "model":
        if ok.sum() < 3:  # the fit starts from the target posed on the intersected vertices
            raise CalibrationError(f"the model fit starts from the vertices the faces' planes give, and only {int(ok.sum())} of them were found "
                                   f"({n_measured} faces measured); it needs 3")
        camera_from_target0 = rigid_transform_kabsch(target.vertices_target[ok], vertices[ok])
        model_fit = fit_target_pose(cloud, [(f, face.inliers) for f, face in enumerate(faces) if face is not None and not face.derived_from],
                                    target, camera_from_target0)
        intersected = vertices
        vertices = apply_transform(model_fit.camera_from_target, target.vertices_target)
        info = dict(info, vertices_missing=[], vertex_missing_faces={}, model_fit_rms_m=model_fit.rms_m, model_fit_iterations=model_fit.iterations)
    return LocatedVertices(
        vertices_camera=vertices, estimator=estimator, conditions=conditions, derived=tuple(derived), faces=tuple(faces), planes=tuple(planes),
        labelling=labelling, detection_info=info, face_points=face_points, vertices_camera_intersected=intersected,
        camera_from_target=None if model_fit is None else model_fit.camera_from_target,
        camera_from_target_covariance=None if model_fit is None else model_fit.covariance_twist,
    )
