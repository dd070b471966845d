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

from ..errors import PlaneDetectionError
from ..geometry import transform_from_rt
from ..target import Target
from ._planes import DetectedPlane

__all__ = ["FaceLabelling", "label_planes", "pose_from_faces"]

#: Largest angle between a detected normal and a face normal under the pose (radians).
ANGLE_TOL_RAD = np.radians(6.0)
#: Smallest |det| of three unit normals for them to fix a pose.
MIN_TRIPLE_DET = 0.3


@dataclass(frozen=True, eq=False)
class FaceLabelling:
    """Result of the labelling.

    Attributes
    ----------
    camera_from_target : (4, 4) float array, metres
        Pose of the target in the camera optical frame (target frame -> camera optical frame, x right,
        y down, z forward), from the planes alone.
    face_of_plane : (P,) int array
        The face (index into ``Target.face_names``) matched to each detected plane, -1 where none.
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


def _procrustes_batch(model: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """(H,3,3) proper rotations R_h minimising sum_i |R_h model_hi - measured_hi|^2 (unit weights), as ``_procrustes`` per h."""
    h = np.matmul(model.transpose(0, 2, 1), measured)
    u, _, vt = np.linalg.svd(h)
    v, ut = vt.transpose(0, 2, 1), u.transpose(0, 2, 1)
    d = np.sign(np.linalg.det(np.matmul(v, ut)))
    v = v.copy()
    v[:, :, 2] *= d[:, None]  # V diag(1, 1, d)
    return np.matmul(v, ut)


def _score_batch(rotations, translations, m, e, weights, target, cos_tol, off_tol):
    """``_score`` for H hypotheses at once: face (H,P), n_faces (H,), weight (H,), cost (H,)."""
    nf = target.face_normals
    pred_n = np.matmul(nf[None], rotations.transpose(0, 2, 1))  # (H,F,3) face normals in the camera frame
    cos = np.matmul(m[None], pred_n.transpose(0, 2, 1))  # (H,P,F)
    mt = np.stack([m @ t for t in translations])  # (H,P), as ``_score``'s m @ t
    off = np.abs(e[None, :, None] - target.face_offsets_m[None, None, :] - mt[:, :, None])
    ok = (cos > cos_tol) & (off < off_tol)
    cost = np.where(ok, off / off_tol + (1 - cos), np.inf)
    face = np.where(ok.any(axis=2), cost.argmin(axis=2), -1)
    matched = face >= 0
    present = np.zeros((len(face), target.n_faces + 1), bool)
    present[np.arange(len(face))[:, None], face + 1] = True
    n_faces = present[:, 1:].sum(axis=1)
    # The weight of the matched planes, summed as ``_score`` sums it, once per distinct set of matched planes.
    if matched.shape[1] < 63:
        code = matched.astype(np.int64) @ (np.int64(1) << np.arange(matched.shape[1], dtype=np.int64))
        _, first, which = np.unique(code, return_index=True, return_inverse=True)
        patterns = matched[first]
    else:
        patterns, which = np.unique(matched, axis=0, return_inverse=True)
    weight = np.array([float(weights[p].sum()) for p in patterns])[which.reshape(-1)]
    total = np.sum(np.where(matched, cost.min(axis=2), 0.0), axis=1)
    return face, n_faces, weight, total


_FACE_TRIPLES: dict = {}


def _face_triples(target: Target) -> tuple[np.ndarray, np.ndarray]:
    """Ordered triples of faces that fix a pose (T,3), and their normals' pairwise dot products (T,3); kept per target."""
    nf = target.face_normals
    key = (nf.tobytes(), nf.shape)
    if key not in _FACE_TRIPLES:
        triples = np.array(list(itertools.permutations(range(target.n_faces), 3)), int).reshape(-1, 3)
        triples = triples[np.abs(np.linalg.det(nf[triples])) > MIN_TRIPLE_DET]
        gram = np.stack([np.einsum("ij,ij->i", nf[triples[:, a]], nf[triples[:, b]]) for a, b in ((0, 1), (0, 2), (1, 2))], axis=1)
        if len(_FACE_TRIPLES) > 8:
            _FACE_TRIPLES.clear()
        _FACE_TRIPLES[key] = (triples, gram)
    return _FACE_TRIPLES[key]


def label_planes(planes: list[DetectedPlane], target: Target, *, max_seed_triples: int = 30) -> FaceLabelling:
    """Assign detected planes to target faces (see module docstring).

    The hypotheses of a few seed triples are scored at once; the winner is the one the sequential
    search would keep (the first with the most faces, then weight, then least cost, among the seeds
    up to the first that explains every face it can).

    Parameters
    ----------
    planes : list of DetectedPlane
        The planes found in the cloud (normals toward the camera, offsets in metres, camera optical frame:
        x right, y down, z forward).
    target : Target
        The target's geometry (faces in the target frame, metres).
    max_seed_triples : int
        Most seed triples of planes tried, heaviest (most inliers) first.

    Returns
    -------
    FaceLabelling
        ``camera_from_target`` (4, 4), metres, refined on all matched planes, and ``face_of_plane`` (P,).

    Raises
    ------
    PlaneDetectionError
        Fewer than three planes, or no three non-parallel planes match the target's geometry.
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

    face_triples, gram_faces = _face_triples(target)

    # Seeds: triples of planes that fix a pose, heaviest first (a stable sort: ties keep their order).
    triples = np.array(list(itertools.combinations(range(len(planes)), 3)), int).reshape(-1, 3)
    triples = triples[np.abs(np.linalg.det(m[triples])) > MIN_TRIPLE_DET]
    seeds = [tuple(t) for t in triples[np.argsort(-w[triples].sum(axis=1), kind="stable")[:max_seed_triples]].tolist()]
    enough = min(len(planes), target.n_faces)
    best = None  # ((n_faces, weight, -cost), face)
    block = 6
    for first in range(0, len(seeds), block):
        hyp_seed, hyp_triple = [], []
        for s, seed in enumerate(seeds[first:first + block]):
            ms = m[list(seed)]
            gram = np.array([ms[0] @ ms[1], ms[0] @ ms[2], ms[1] @ ms[2]])
            compatible = np.nonzero(np.all(np.abs(gram_faces - gram) < 2 * np.sin(ANGLE_TOL_RAD), axis=1))[0]
            hyp_seed.extend([s] * len(compatible))
            hyp_triple.extend(compatible.tolist())
        if not hyp_seed:
            continue
        sd = np.array(seeds[first:first + block])[np.array(hyp_seed)]  # (H,3) plane indices
        ft = face_triples[np.array(hyp_triple)]  # (H,3) face indices
        ms = m[sd]
        r = _procrustes_batch(nf[ft], ms)
        good = np.min(np.einsum("hij,hij->hi", np.matmul(nf[ft], r.transpose(0, 2, 1)), ms), axis=1) >= cos_tol
        if not good.any():
            continue
        sd, ft, ms, r, seed_of = sd[good], ft[good], ms[good], r[good], np.array(hyp_seed)[good]
        t = np.linalg.solve(ms, (e[sd] - target.face_offsets_m[ft])[..., None])[..., 0]
        face, n_faces, weight, cost = _score_batch(r, t, m, e, w, target, cos_tol, off_tol)
        done = n_faces >= enough
        upto = len(face) if not done.any() else int(np.searchsorted(seed_of, seed_of[np.argmax(done)], side="right"))
        n_faces, weight, cost = n_faces[:upto], weight[:upto], -cost[:upto]
        win = n_faces == n_faces.max()
        win &= weight == weight[win].max()
        win &= cost == cost[win].max()
        j = int(np.argmax(win))
        key = (int(n_faces[j]), float(weight[j]), float(cost[j]))
        if best is None or key > best[0]:
            best = (key, face[j])
        if best[0][0] >= enough:
            break
    if best is None or best[0][0] < 3:
        raise PlaneDetectionError("the planes found do not match the target's geometry", found=0 if best is None else best[0][0], needed=3)
    if len(set(int(x) for x in best[1] if x >= 0)) == 3 and any(target.parallel_faces(f) for f in range(target.n_faces)):
        # Three planes, one per direction, fit every corner of the piece where three such faces meet equally well: on a
        # Kinect scan at three times its noise, planar patches matched three and the labelling took a corner 173 mm
        # from the true one, which the touches cannot see (the piece then looks whole and exact).
        raise PlaneDetectionError("only three of the planes found match the target's faces, one per direction, and those fit several of its corners "
                                  "equally well, so which faces they are would be a guess", found=3, needed=4)
    face = best[1]
    for _ in range(3):  # refine on all matches, then re-match with the refined pose
        r, t = _fit_pose(m, e, face, w, target)
        face, *_ = _score(r, t, m, e, w, target, cos_tol, off_tol)
    r, t = _fit_pose(m, e, face, w, target)
    return FaceLabelling(camera_from_target=transform_from_rt(r, t), face_of_plane=face)
