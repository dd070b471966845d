"""Geometry kernels: rigid transforms, Kabsch/SVD, plane fits and plane intersections.

All arrays are float64 in metres unless a name says otherwise. A 4x4 transform
is named ``target_from_source`` and maps source coordinates to target ones.
"""

from __future__ import annotations

import numpy as np

from ..errors import DegenerateGeometryError, InputError

__all__ = [
    "rigid_transform_kabsch",
    "intersect_planes",
    "fit_plane",
    "invert_transform",
    "apply_transform",
    "transform_from_rt",
    "rotation_angle_rad",
    "matmul_rows",
    "check_rigid",
    "RIGID_ROTATION_ATOL",
    "RIGID_LAST_ROW_ATOL",
    "skew",
    "skew_rows",
]

#: How far the rotation block of a rigid transform may be from orthonormal (max abs entry of R^T R - I).
RIGID_ROTATION_ATOL = 1e-6
#: How far the last row of a rigid transform may be from ``0 0 0 1``.
RIGID_LAST_ROW_ATOL = 1e-9
#: Smallest allowed ratio of the second to the first singular value of a centred point set.
MIN_SPREAD_RATIO = 1e-6
#: Largest allowed condition number of a 3x3 plane-normal matrix.
MAX_PLANE_CONDITION = 1e6


def _check_points(name: str, points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return points


#: Rows of a tall product computed at once (``matmul_rows``). A block this small runs in one OpenBLAS
#: thread; unblocked, OpenBLAS splits a tall (N,3) product over its threads, which on a loaded 2-core
#: machine cost far more than they bring (measured: a (2.3M,3) x (3,3) product took 0.3-1 s, 25 ms in blocks).
_ROW_BLOCK = 2048


def matmul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a tall ``a`` (N,k) and ``b`` (k,) or (k,m), computed in blocks of rows.

    Each entry is the dot product of one row of ``a`` with ``b`` (or a column of it), computed by the same
    BLAS kernel either way: the numbers are those of ``a @ b``, to the bit.

    Parameters
    ----------
    a : (N, k) array, any unit and frame
    b : (k,) or (k, m) array

    Returns
    -------
    (N,) or (N, m) array
        ``a @ b``; the blocks keep the working set in cache.
    """
    a = np.asarray(a)
    b = np.asarray(b)
    if a.ndim != 2 or len(a) <= _ROW_BLOCK:
        return a @ b
    out = np.empty((len(a),) + b.shape[1:], np.result_type(a, b))
    for s in range(0, len(a), _ROW_BLOCK):
        np.matmul(a[s:s + _ROW_BLOCK], b, out=out[s:s + _ROW_BLOCK])
    return out


def transform_from_rt(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a (3,3) rotation and a (3,) translation.

    Parameters
    ----------
    rotation : (3, 3) float array
        Rotation ``target_from_source`` (not checked for orthonormality).
    translation : (3,) float array
        The source origin in the target frame, in the caller's length unit (metres in cubecal).

    Returns
    -------
    (4, 4) float array
        ``target_from_source``, last row ``0 0 0 1``, same length unit as ``translation``.
    """
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def invert_transform(target_from_source: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform, or of a stack of them: returns ``source_from_target``.

    Parameters
    ----------
    target_from_source : (4, 4) or (..., 4, 4) float array
        A rigid transform (its 3x3 block a rotation), or a stack of them; translation in any length unit
        (metres in cubecal).

    Returns
    -------
    (4, 4) or (..., 4, 4) float array
        ``source_from_target``, translation in the same unit (``R^T`` and ``-R^T t``; the rotation is not checked).
    """
    if np.ndim(target_from_source) == 2:
        r = target_from_source[:3, :3]
        return transform_from_rt(r.T, -r.T @ target_from_source[:3, 3])
    out = np.zeros_like(target_from_source)
    r_t = np.swapaxes(target_from_source[..., :3, :3], -1, -2)
    out[..., :3, :3] = r_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", r_t, target_from_source[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def apply_transform(target_from_source: np.ndarray, points_source: np.ndarray) -> np.ndarray:
    """Map (N,3) points from the source frame to the target frame.

    Parameters
    ----------
    target_from_source : (4, 4) float array
        Transform from the source frame to the target frame; translation in the points' unit (metres in cubecal).
    points_source : (N, 3) float array, source frame
        E.g. ``vertices_camera`` (metres, camera optical frame) with ``base_from_camera``.

    Returns
    -------
    (N, 3) float array, target frame, same unit as the points
        ``R p + t`` for each row.
    """
    points_source = np.asarray(points_source, dtype=float)
    out = matmul_rows(points_source, target_from_source[:3, :3].T)
    out += target_from_source[:3, 3]
    return out


def rotation_angle_rad(rotation: np.ndarray) -> float:
    """Angle of a rotation matrix, radians, accurate for small angles too.

    Parameters
    ----------
    rotation : (3, 3) float array
        A rotation matrix (e.g. ``R_estimate^T R_truth`` for an angular error).

    Returns
    -------
    float, radians
        The rotation's angle in ``[0, pi]``, from ``atan2(|skew|/2, (trace - 1)/2)``.
    """
    # atan2 of |skew| and trace is accurate near 0 and pi, unlike arccos((tr-1)/2).
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    return float(np.arctan2(np.linalg.norm(skew) / 2.0, (np.trace(rotation) - 1.0) / 2.0))


def rigid_transform_kabsch(points_source: np.ndarray, points_target: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares rigid transform with ``points_target ~ R points_source + t`` (Kabsch, with the reflection guard).

    Parameters
    ----------
    points_source : (N, 3) float array, source frame (for the calibration: vertices in the camera frame)
    points_target : (N, 3) float array, target frame (for the calibration: touched points in the robot base frame)
    weights : (N,) float array, optional, non-negative

    Returns
    -------
    (4, 4) float array ``target_from_source``. With S = sum (p - p_mean)(q - q_mean)^T = U diag V^T,
    R = V diag(1, 1, det(V U^T)) U^T and t = q_mean - R p_mean.

    Raises
    ------
    DegenerateGeometryError
        Fewer than 3 points, or the source points are (nearly) collinear.
    """
    p = _check_points("points_source", points_source)
    q = _check_points("points_target", points_target)
    if p.shape != q.shape:
        raise ValueError(f"point sets differ in shape: {p.shape} vs {q.shape}")
    if len(p) < 3:
        raise DegenerateGeometryError(f"a rigid transform needs at least 3 point pairs, got {len(p)}")
    if weights is None:
        w = np.ones(len(p))
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != (len(p),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"weights must be {len(p)} finite non-negative numbers with a positive sum")
    w = w / w.sum()
    p_mean = w @ p
    q_mean = w @ q
    pc = p - p_mean
    qc = q - q_mean
    support = w > 0
    if support.sum() < 3:
        raise DegenerateGeometryError(f"a rigid transform needs at least 3 point pairs with positive weight, got {int(support.sum())}")
    for name, c in (("source", pc), ("target", qc)):
        sv = np.linalg.svd(c[support] * np.sqrt(w[support])[:, None], compute_uv=False)
        if sv[0] == 0 or sv[1] / sv[0] < MIN_SPREAD_RATIO:
            raise DegenerateGeometryError(f"the {name} points are collinear or coincident (singular values {sv}); a rigid transform is not determined")
    s = (pc * w[:, None]).T @ qc
    u, _, vt = np.linalg.svd(s)
    v = vt.T
    d = np.sign(np.linalg.det(v @ u.T))
    r = v @ np.diag([1.0, 1.0, d]) @ u.T
    return transform_from_rt(r, q_mean - r @ p_mean)


def intersect_planes(normals: np.ndarray, offsets: np.ndarray, *, max_condition: float = MAX_PLANE_CONDITION) -> tuple[np.ndarray, float]:
    """Point common to three planes ``normals[i] . x = offsets[i]``.

    Parameters
    ----------
    normals : (3, 3) float array, one plane normal per row, any frame
        Need not be unit length (each plane is normalised first).
    offsets : (3,) float array, in the frame's length unit (metres in cubecal)
    max_condition : float
        Largest condition number accepted (default ``MAX_PLANE_CONDITION``).

    Returns
    -------
    point : (3,) float array, same frame and unit as the offsets
    condition : float, the 2-norm condition number of the normal matrix (1 for mutually orthogonal planes)

    Raises
    ------
    DegenerateGeometryError
        The planes are (nearly) parallel: condition above ``max_condition``, or a normal is zero.
    ValueError
        Normals not (3, 3) or offsets not (3,), or NaN or infinite values.
    """
    n = np.asarray(normals, dtype=float)
    d = np.asarray(offsets, dtype=float)
    if n.shape != (3, 3) or d.shape != (3,):
        raise ValueError(f"need 3 planes: normals (3,3) and offsets (3,), got {n.shape} and {d.shape}")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(d))):
        raise ValueError("plane parameters contain NaN or infinite values")
    norms = np.linalg.norm(n, axis=1)
    if np.any(norms == 0):
        raise DegenerateGeometryError("a plane normal has zero length")
    n = n / norms[:, None]
    d = d / norms  # n . x = d and (n/|n|) . x = d/|n| are the same plane
    cond = float(np.linalg.cond(n))
    if not np.isfinite(cond) or cond > max_condition:
        raise DegenerateGeometryError(f"planes are nearly parallel (condition number {cond:.3g} > {max_condition:.3g}); their intersection is not determined")
    return np.linalg.solve(n, d), cond


def fit_plane(points: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """Total-least-squares plane through (N,3) points.

    Returns ``(normal, offset, rms)``: unit normal (sign arbitrary), offset with
    ``normal . x = offset`` and the RMS orthogonal residual, in the points' unit.

    Parameters
    ----------
    points : (N, 3) float array, any frame and length unit (metres in cubecal), N >= 3
    weights : (N,) float array, optional
        Non-negative weights of the points (normalised to sum 1); default equal weights.

    Returns
    -------
    normal : (3,) float array, unit, the points' frame
        Eigenvector of the smallest eigenvalue of the (weighted) covariance; sign arbitrary.
    offset : float, the points' unit
        ``normal . centroid``.
    rms : float, the points' unit
        (Weighted) RMS orthogonal residual.

    Raises
    ------
    DegenerateGeometryError
        Fewer than 3 points, or the points are collinear.
    ValueError
        Points not (N, 3), or NaN or infinite values.
    """
    p = _check_points("points", points)
    if len(p) < 3:
        raise DegenerateGeometryError(f"a plane needs at least 3 points, got {len(p)}")
    if weights is None:
        c = p.mean(axis=0)
        q = p - c
        cov = q.T @ q / len(p)
    else:
        w = np.asarray(weights, float) / np.sum(weights)
        c = w @ p
        q = p - c
        cov = (q * w[:, None]).T @ q
    evals, evecs = np.linalg.eigh(cov)
    if evals[1] <= 0 or evals[1] < 1e-12 * evals[2]:
        raise DegenerateGeometryError("points are collinear; a plane is not determined")
    n = evecs[:, 0]
    r = matmul_rows(q, n)
    rms = np.sqrt(np.mean(r**2)) if weights is None else np.sqrt(w @ r**2)
    return n, float(n @ c), float(rms)


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix of a 3-vector: ``skew(v) @ w == numpy.cross(v, w)``.

    Parameters
    ----------
    v : (3,) float array

    Returns
    -------
    (3, 3) float array
        ``[[0, -v2, v1], [v2, 0, -v0], [-v1, v0, 0]]``.
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def skew_rows(v: np.ndarray) -> np.ndarray:
    """The cross-product matrices of a stack of 3-vectors: ``skew_rows(v)[i] @ w == numpy.cross(v[i], w)``.

    Parameters
    ----------
    v : (N, 3) float array

    Returns
    -------
    (N, 3, 3) float array
    """
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def check_rigid(target_from_source: object, what: str) -> np.ndarray:
    """Refuse anything but a finite 4x4 rigid transform: its 3x3 block a rotation, its last row ``0 0 0 1``.

    Parameters
    ----------
    target_from_source : array-like
        The transform to check; translation in any length unit (metres in cubecal).
    what : str
        Its name in the message (``"mount_from_camera"``).

    Returns
    -------
    (4, 4) float array
        The transform, as a new float array.

    Raises
    ------
    InputError
        Not 4x4, not finite, a last row other than ``0 0 0 1`` (within ``RIGID_LAST_ROW_ATOL``), or a 3x3 block
        that is not a rotation (``|R^T R - I|`` above ``RIGID_ROTATION_ATOL``, or det <= 0).
    """
    try:
        m = np.array(target_from_source, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a 4x4 rigid transform (metres), got {type(target_from_source).__name__}") from None
    if m.shape != (4, 4):
        raise InputError(f"{what}: expected a 4x4 rigid transform (metres), got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError(f"{what}: expected finite numbers, got NaN or infinity")
    if np.max(np.abs(m[3] - [0.0, 0.0, 0.0, 1.0])) > RIGID_LAST_ROW_ATOL:
        raise InputError(f"{what}: last row is {m[3].tolist()}, expected [0, 0, 0, 1]")
    rotation = m[:3, :3]
    deviation = float(np.max(np.abs(rotation.T @ rotation - np.eye(3))))
    det = float(np.linalg.det(rotation))
    if deviation > RIGID_ROTATION_ATOL or det <= 0.0:
        raise InputError(
            f"{what}: the upper-left 3x3 is not a rotation (|R^T R - I| = {deviation:.3g}, det = {det:.6g}; "
            f"expected |R^T R - I| <= {RIGID_ROTATION_ATOL:g} and det +1)"
        )
    return m
