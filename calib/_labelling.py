"""Match detected planes to the target's faces from geometry alone.

A hypothesis pairs three non-parallel detected planes with three target faces
whose normals make the same angles. Their normals give the rotation
``camera_from_target`` (orthogonal Procrustes, proper rotations only, so a
mirror image of the piece never matches), their offsets the translation. The
hypothesis that explains the most faces (then the most inliers) wins, and is
refined on all its matches. No ground truth is used: only the cloud's planes
and the target's geometry.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ._errors import PlaneDetectionError
from ._geometry import transform_from_rt
from ._planes import DetectedPlane
from ._target import Target

__all__ = ["FaceLabelling", "label_planes", "pose_from_faces"]

#: Largest angle between a detected normal and a face normal under the pose (radians).
ANGLE_TOL_RAD = np.radians(6.0)
#: Smallest |det| of three unit normals for them to fix a pose.
MIN_TRIPLE_DET = 0.3


@dataclass(frozen=True, eq=False)
class FaceLabelling:
    """Result of the labelling.

    camera_from_target : (4,4) pose of the target in the camera optical frame (metres), from the planes alone
    face_of_plane : (P,) int, the face matched to each detected plane, -1 where none
    """

    camera_from_target: np.ndarray
    face_of_plane: np.ndarray

    def planes_of_face(self, face: int) -> list[int]:
        return [int(j) for j in np.nonzero(self.face_of_plane == face)[0]]


def _procrustes(model: np.ndarray, measured: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rotation R (proper) minimising sum w |R model_i - measured_i|^2."""
    h = (model * weights[:, None]).T @ measured
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def _offset_tolerance(target: Target) -> float:
    """A third of the smallest gap between parallel, same-facing faces (metres), at most 5 mm."""
    gaps = []
    for f in range(target.n_faces):
        for g, sign in target.parallel_faces(f):
            if sign > 0:
                gaps.append(abs(target.face_offsets_m[f] - target.face_offsets_m[g]))
    return float(min(min(gaps) / 3.0, 5e-3)) if gaps else 5e-3


def _score(rotation, translation, m, e, weights, target, cos_tol, off_tol):
    pred_n = target.face_normals @ rotation.T  # (F,3) face normals in the camera frame
    cos = m @ pred_n.T  # (P,F)
    off = np.abs(e[:, None] - target.face_offsets_m[None, :] - (m @ translation)[:, None])  # (P,F)
    ok = (cos > cos_tol) & (off < off_tol)
    cost = np.where(ok, off / off_tol + (1 - cos), np.inf)
    face = np.where(ok.any(axis=1), cost.argmin(axis=1), -1)
    matched = face >= 0
    n_faces = len(set(face[matched].tolist()))
    return face, n_faces, float(weights[matched].sum()), float(np.sum(np.where(matched, cost.min(axis=1), 0.0)))


def _fit_pose(m, e, face, weights, target):
    sel = face >= 0
    r = _procrustes(target.face_normals[face[sel]], m[sel], weights[sel])
    # Offsets: m_j . t = e_j - d_f, least squares over all matched planes.
    a = m[sel] * np.sqrt(weights[sel])[:, None]
    b = (e[sel] - target.face_offsets_m[face[sel]]) * np.sqrt(weights[sel])
    t, *_ = np.linalg.lstsq(a, b, rcond=None)
    return r, t


def pose_from_faces(normals: np.ndarray, offsets: np.ndarray, faces: np.ndarray, weights: np.ndarray, target: Target) -> np.ndarray:
    """``camera_from_target`` (4,4) that best maps the target's faces onto measured planes (normals toward the camera)."""
    r, t = _fit_pose(np.asarray(normals), np.asarray(offsets), np.asarray(faces), np.asarray(weights, float), target)
    return transform_from_rt(r, t)


def label_planes(planes: list[DetectedPlane], target: Target, *, max_seed_triples: int = 30) -> FaceLabelling:
    """Assign detected planes to target faces (see module docstring).

    Raises
    ------
    PlaneDetectionError
        No three non-parallel planes match the target's geometry.
    """
    if len(planes) < 3:
        raise PlaneDetectionError("too few planes to locate the target", found=len(planes), needed=3)
    m = np.array([p.normal for p in planes])
    e = np.array([p.offset_m for p in planes])
    w = np.array([p.n_inliers for p in planes], float)
    w = w / w.max()
    cos_tol = np.cos(ANGLE_TOL_RAD)
    off_tol = _offset_tolerance(target)
    nf = target.face_normals

    face_triples = [t for t in itertools.permutations(range(target.n_faces), 3) if abs(np.linalg.det(nf[list(t)])) > MIN_TRIPLE_DET]
    face_triples = np.array(face_triples, int)
    gram_faces = np.stack([np.einsum("ij,ij->i", nf[face_triples[:, a]], nf[face_triples[:, b]]) for a, b in ((0, 1), (0, 2), (1, 2))], axis=1)

    seeds = [t for t in itertools.combinations(range(len(planes)), 3) if abs(np.linalg.det(m[list(t)])) > MIN_TRIPLE_DET]
    seeds.sort(key=lambda t: -w[list(t)].sum())
    best = None
    for seed in seeds[:max_seed_triples]:
        ms = m[list(seed)]
        gram = np.array([ms[0] @ ms[1], ms[0] @ ms[2], ms[1] @ ms[2]])
        compatible = np.nonzero(np.all(np.abs(gram_faces - gram) < 2 * np.sin(ANGLE_TOL_RAD), axis=1))[0]
        for k in compatible:
            ft = face_triples[k]
            r = _procrustes(nf[ft], ms, np.ones(3))
            if np.min(np.einsum("ij,ij->i", nf[ft] @ r.T, ms)) < cos_tol:
                continue
            t = np.linalg.solve(ms, e[list(seed)] - target.face_offsets_m[ft])
            face, n_faces, weight, cost = _score(r, t, m, e, w, target, cos_tol, off_tol)
            key = (n_faces, weight, -cost)
            if best is None or key > best[0]:
                best = (key, face)
        if best is not None and best[0][0] >= min(len(planes), target.n_faces):
            break
    if best is None or best[0][0] < 3:
        raise PlaneDetectionError("the planes found do not match the target's geometry", found=0 if best is None else best[0][0], needed=3)
    face = best[1]
    for _ in range(3):  # refine on all matches, then re-match with the refined pose
        r, t = _fit_pose(m, e, face, w, target)
        face, *_ = _score(r, t, m, e, w, target, cos_tol, off_tol)
    r, t = _fit_pose(m, e, face, w, target)
    return FaceLabelling(camera_from_target=transform_from_rt(r, t), face_of_plane=face)
