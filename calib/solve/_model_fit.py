"""Model-based pose of the target from its measured faces, and the Cramér-Rao bounds of the calibration chain.

Twists
------
A pose error is a *left* twist ``xi = [omega; v]`` (radians, metres) in the frame the transform maps into:
``target_from_source_estimate = exp(xi) @ target_from_source_true``, so that to first order a point ``x`` of
that frame moves by ``omega x x + v``. For ``camera_from_target`` the twist is in the camera optical frame
(x right, y down, z forward), for ``base_from_target`` and ``base_from_camera`` in the robot ``base`` frame.
:func:`transform_from_twist` and :func:`twist_from_transform` are the SE(3) exponential and logarithm.

The pose fit
------------
:func:`fit_target_pose` fits the rigid target model to the inliers of every measured face at once. A point
``p`` (camera frame) of face ``f`` (target-frame plane ``m_f . x = e_f``) has the point-to-plane residual

    r = m_f . (R^T (p - t)) - e_f = n_f . p - d_f,   n_f = R m_f,  d_f = n_f . t + e_f,

with ``(R, t)`` of ``camera_from_target``. Under ``camera_from_target <- exp(xi) camera_from_target`` it changes by
``dr = -((p x n_f) . omega + n_f . v)``, so its Jacobian row is ``J = -[(p x n_f)^T, n_f^T]``. Gauss-Newton
minimises the Huber cost of ``r / sigma_f``, by iteratively reweighted least squares: each face's noise
``sigma_f`` is ``1.4826 * MAD`` of its residuals (re-estimated every iteration) and a point's weight is
``w_H(r / sigma_f) / sigma_f^2``, ``w_H(u) = min(1, k / |u|)``. Because ``n_f`` is constant over a face, every sum
over its points reduces to its weighted moments ``sum w``, ``sum w p``, ``sum w p p^T`` (numpy reductions; no
loop over points).

The bounds
----------
Points with Gaussian noise of sigma along the normal carry the Fisher information ``sum J^T J / sigma^2``; for
one face of N points, centroid c, in-plane scatter ``S = sum (p - c)(p - c)^T`` and one sigma it is

    I_f = (1/sigma^2) [[ [n]x (N c c^T + S) [n]x^T,  N (c x n) n^T ],
                       [ N n (c x n)^T,              N n n^T     ]]

and ``Cov(camera_from_target) >= (sum_f I_f)^-1`` (:func:`face_fisher`, :func:`crlb_camera_from_target`).
K touched points ``b_k`` (base frame) with isotropic per-axis sigma_t, fitted by Kabsch, give
``Cov(base_from_target) = (sum_k G_k^T G_k / sigma_t^2)^-1``, ``G_k = [-[b_k]x, I]`` (:func:`crlb_touch`).
``base_from_camera = base_from_target @ inv(camera_from_target)``: with errors ``exp(a)`` and ``exp(c)``,
``exp(a) B exp(-c) = exp(a) exp(-Ad_B c) B``, so (the two being independent)
``Cov(base_from_camera) = Cov_touch + Ad_B Cov_camera Ad_B^T``, ``Ad_B = [[R, 0], [[t]x R, R]]`` with ``(R, t)`` of
``base_from_camera`` (:func:`compose_base_from_camera_covariance`). A point ``x`` (base frame) mapped by the
result then errs by ``H xi``, ``H = [-[x]x, I]`` (:func:`point_covariance`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import DegenerateGeometryError, InputError
from ..geometry import check_rigid, matrix_from_rotvec, rotvec_from_matrix, skew, skew_rows, transform_from_rt
from ..target import Target

__all__ = [
    "TargetPoseFit",
    "fit_target_pose",
    "face_fisher",
    "crlb_camera_from_target",
    "crlb_touch",
    "compose_base_from_camera_covariance",
    "point_covariance",
    "transform_from_twist",
    "twist_from_transform",
]

#: Consistency factor of the MAD: ``1.4826 * MAD`` estimates sigma of a Gaussian (1 / Phi^-1(3/4)).
MAD_TO_SIGMA = 1.482602218505602
#: Floor of a face's noise estimate, metres: far below any sensor's noise, far above float64 rounding of
#: metre-scale residuals (~1e-16 m), so that exact (noise-free) data give finite weights.
SIGMA_FLOOR_M = 1e-12
#: An information matrix is rank-deficient when, centred on its points and scaled to a unit diagonal, an
#: eigenvalue falls below this fraction of the largest (a condition number above 1e10). Exact degeneracy
#: (two faces, parallel faces) gives ~1e-16; a well-posed view of the target gives 1e-3 or more.
RANK_RTOL = 1e-10
#: Fewest inliers of a face: its noise is estimated from its own residuals.
MIN_FACE_POINTS = 3
#: Below this rotation angle (radians) the SE(3) exp / log use their series (truncation error < 1e-13
#: relative), where the closed forms lose digits to cancellation (1e-9 relative at 1e-3 rad).
_SERIES_ANGLE_RAD = 0.2
#: Step halvings tried when a Gauss-Newton step raises the robust cost.
_MAX_HALVINGS = 30



def _adjoint_of_shift(centre: np.ndarray) -> np.ndarray:
    """Maps a twist about ``centre`` ([omega; v at centre]) to the same motion about the origin: v = v_c + centre x omega."""
    ad = np.eye(6)
    ad[3:, :3] = skew(centre)
    return ad


def _float_array(value: object, name: str, expected: str) -> np.ndarray:
    """``value`` as a float array, or an ``InputError`` naming ``name``, what was ``expected`` and what came."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {expected}, got {type(value).__name__}") from None


def _check_points(value: object, name: str, *, min_rows: int = 1) -> np.ndarray:
    p = _float_array(value, name, "an (N, 3) array of numbers")
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{name}: expected shape (N, 3), got {p.shape}")
    if len(p) < min_rows:
        raise InputError(f"{name}: expected at least {min_rows} points, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: expected finite coordinates, got NaN or infinity")
    return p


def _check_covariance(value: object, name: str) -> np.ndarray:
    c = _float_array(value, name, "a (6, 6) covariance")
    if c.shape != (6, 6) or not np.all(np.isfinite(c)):
        raise InputError(f"{name}: expected a finite (6, 6) covariance [omega; v], got shape {c.shape}")
    asymmetry = float(np.max(np.abs(c - c.T)))
    if asymmetry > 1e-9 * float(np.max(np.abs(c))):
        raise InputError(f"{name}: expected a symmetric covariance, got |C - C^T| = {asymmetry:.3g}")
    return c


# --- SE(3) exponential and logarithm ------------------------------------------------------------------------


def _left_jacobian_coefficients(angle: float) -> tuple[float, float]:
    """(1 - cos a) / a^2 and (a - sin a) / a^3, without cancellation for small a."""
    half_sinc = 1.0 if angle == 0.0 else np.sin(0.5 * angle) / (0.5 * angle)
    a2 = angle * angle
    if angle < _SERIES_ANGLE_RAD:
        b = 1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0 - a2**3 / 362880.0
    else:
        b = (angle - np.sin(angle)) / angle**3
    return 0.5 * half_sinc**2, b


def _inverse_left_jacobian_coefficient(angle: float) -> float:
    """(1 - (a/2) cot(a/2)) / a^2, the [omega]x^2 coefficient of V^-1, without cancellation for small a."""
    if angle < _SERIES_ANGLE_RAD:
        x2 = 0.25 * angle * angle
        return 1.0 / 12.0 + x2 / 180.0 + x2 * x2 / 1890.0 + x2**3 / 18900.0
    half = 0.5 * angle
    return (1.0 - half / np.tan(half)) / angle**2


def transform_from_twist(twist: np.ndarray) -> np.ndarray:
    """SE(3) exponential of a twist ``[omega; v]``.

    Parameters
    ----------
    twist : (6,) float array
        ``[omega (radians); v (metres)]``, in the frame the transform maps into (for a left twist: camera optical
        frame for ``camera_from_target``, robot ``base`` frame for ``base_from_camera``).

    Returns
    -------
    (4, 4) float array
        ``exp([omega; v])``: rotation ``exp([omega]x)``, translation ``V v`` with
        ``V = I + (1 - cos a)/a^2 [omega]x + (a - sin a)/a^3 [omega]x^2``, ``a = |omega|``; metres.

    Raises
    ------
    InputError
        The twist is not 6 finite numbers.
    """
    xi = np.asarray(twist, dtype=float)
    if xi.shape != (6,) or not np.all(np.isfinite(xi)):
        raise InputError(f"twist: expected 6 finite numbers [omega; v], got shape {xi.shape}")
    omega, v = xi[:3], xi[3:]
    a, b = _left_jacobian_coefficients(float(np.linalg.norm(omega)))
    k = skew(omega)
    return transform_from_rt(matrix_from_rotvec(omega), (np.eye(3) + a * k + b * (k @ k)) @ v)


def twist_from_transform(target_from_source: np.ndarray) -> np.ndarray:
    """SE(3) logarithm: the twist ``[omega; v]`` whose exponential is the transform.

    Parameters
    ----------
    target_from_source : (4, 4) float array
        A rigid transform, metres; e.g. ``camera_from_target_estimate @ inv(camera_from_target_true)``, whose
        logarithm is the estimate's left twist error in the camera optical frame.

    Returns
    -------
    (6,) float array
        ``[omega (radians, |omega| <= pi); v (metres)]`` in the target frame, with
        ``transform_from_twist(result) == target_from_source``.

    Raises
    ------
    InputError
        Not a finite 4x4 rigid transform.
    """
    m = check_rigid(target_from_source, "target_from_source")
    omega = rotvec_from_matrix(m[:3, :3])
    angle = float(np.linalg.norm(omega))
    k = skew(omega)
    c = _inverse_left_jacobian_coefficient(angle)
    v_inverse = np.eye(3) - 0.5 * k + c * (k @ k)
    return np.concatenate([omega, v_inverse @ m[:3, 3]])


# --- Fisher information --------------------------------------------------------------------------------------



def _plane_information(sum_w: np.ndarray, sum_wp: np.ndarray, sum_wpp: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``sum_f sum_i w_i J_i^T J_i`` of plane rows ``J_i = -[(p_i x n_f)^T, n_f^T]`` from each face's weighted moments.

    ``sum_w`` (F,), ``sum_wp`` (F, 3), ``sum_wpp`` (F, 3, 3) and ``normals`` (F, 3): with ``p x n = -[n]x p``,
    ``sum w (p x n)(p x n)^T = [n]x (sum w p p^T) [n]x^T`` and ``sum w (p x n) n^T = (sum w p) x n n^T``.
    """
    nx = skew_rows(normals)
    out = np.empty((6, 6))
    out[:3, :3] = np.einsum("fij,fjk,flk->il", nx, sum_wpp, nx)
    out[:3, 3:] = np.einsum("fi,fj->ij", np.cross(sum_wp, normals), normals)
    out[3:, :3] = out[:3, 3:].T
    out[3:, 3:] = np.einsum("f,fi,fj->ij", sum_w, normals, normals)
    return out


def _check_normal(value: object, name: str) -> np.ndarray:
    n = _float_array(value, name, "a unit 3-vector")
    if n.shape != (3,) or not np.all(np.isfinite(n)) or abs(np.linalg.norm(n) - 1.0) > 1e-6:
        raise InputError(f"{name}: expected a finite unit 3-vector, got {n.tolist() if n.size <= 6 else n.shape}")
    return n


def face_fisher(points_camera: np.ndarray, normal: np.ndarray, sigma_m: float | np.ndarray) -> np.ndarray:
    """Fisher information of one face's points about ``camera_from_target``, as a left twist in the camera frame.

    Parameters
    ----------
    points_camera : (n, 3) float array, metres, camera optical frame (x right, y down, z forward)
        The face's points (for a bound: the noise-free points on the face).
    normal : (3,) float array, unit, camera optical frame
        The face's normal (either sign).
    sigma_m : float or (n,) float array, metres
        Noise along the normal, one for the face or one per point; positive.

    Returns
    -------
    (6, 6) float array
        Information about ``[omega (rad); v (m)]``, units rad^-2, rad^-1 m^-1, m^-2. For one sigma, from the
        count N, centroid c and scatter ``S = sum (p - c)(p - c)^T``:
        ``(1/sigma^2) [[[n]x (N c c^T + S) [n]x^T, N (c x n) n^T], [N n (c x n)^T, N n n^T]]``;
        for per-point sigmas the sum ``sum_i J_i^T J_i / sigma_i^2``, ``J_i = -[(p_i x n)^T, n^T]``.

    Raises
    ------
    InputError
        Points not (n, 3) with n >= 1, a normal that is not a unit 3-vector, or a sigma that is not positive
        and finite or does not match the points.
    """
    p = _check_points(points_camera, "points_camera")
    n = _check_normal(normal, "normal")
    sigma = np.asarray(sigma_m, dtype=float)
    if sigma.ndim == 0:
        s = float(sigma)
        if not (np.isfinite(s) and s > 0):
            raise InputError(f"sigma_m: expected a positive finite noise in metres, got {s}")
        count = len(p)
        centroid = p.mean(axis=0)
        q = p - centroid
        scatter = q.T @ q
        return _plane_information(np.array([count]), count * centroid[None], (count * np.outer(centroid, centroid) + scatter)[None], n[None]) / s**2
    if sigma.shape != (len(p),) or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise InputError(f"sigma_m: expected a positive finite number or {len(p)} of them (one per point), got shape {sigma.shape}")
    jac = -np.hstack([np.cross(p, n), np.broadcast_to(n, p.shape)])
    return (jac / sigma[:, None] ** 2).T @ jac


def _inverse_information(information: np.ndarray, centre: np.ndarray, what: str, expected: str) -> np.ndarray:
    """Covariance of a twist about the origin from its information, with a rank check made about ``centre``."""
    ad = _adjoint_of_shift(centre)
    return _covariance_from_centred(ad.T @ information @ ad, centre, what, expected)


def _covariance_from_centred(info_c: np.ndarray, centre: np.ndarray, what: str, expected: str) -> np.ndarray:
    """Covariance of the twist about the origin from the information about [omega; v at centre].

    The rank check is made about the centre, scaled to a unit diagonal, where the lever arm from the origin
    does not inflate the condition number.
    """
    ad = _adjoint_of_shift(centre)
    diag = np.diag(info_c)
    if np.any(~np.isfinite(diag)) or np.any(diag <= 0):
        raise DegenerateGeometryError(f"{what} leaves some of the pose free (a zero diagonal in its information); expected {expected}")
    scale = 1.0 / np.sqrt(diag)
    evals, evecs = np.linalg.eigh(info_c * np.outer(scale, scale))
    rank = int(np.sum(evals > RANK_RTOL * evals[-1]))
    if rank < 6:
        raise DegenerateGeometryError(f"{what} fixes only {rank} of the pose's 6 degrees of freedom; expected {expected}")
    cov_c = (evecs / evals) @ evecs.T * np.outer(scale, scale)
    cov = ad @ cov_c @ ad.T
    return 0.5 * (cov + cov.T)


def _check_sigma(value: object, name: str) -> float:
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a positive noise in metres, got {type(value).__name__}") from None
    if not (np.isfinite(s) and s > 0):
        raise InputError(f"{name}: expected a positive finite noise in metres, got {s}")
    return s


def crlb_camera_from_target(faces: Sequence[tuple[np.ndarray, np.ndarray, float | np.ndarray]]) -> np.ndarray:
    """Cramér-Rao bound of ``camera_from_target`` fitted to planar faces with noise along their normals.

    Parameters
    ----------
    faces : sequence of (points_camera, normal_camera, sigma_m)
        Per face: ``(n, 3)`` float array, metres, camera optical frame (x right, y down, z forward), the
        noise-free points; ``(3,)`` unit normal, camera frame; noise along the normal in metres, a float or
        ``(n,)`` array (see :func:`face_fisher`).

    Returns
    -------
    (6, 6) float array
        ``(sum_f I_f)^-1``, the smallest covariance of any unbiased estimate of ``camera_from_target`` as a
        left twist ``[omega (rad); v (m)]`` in the camera optical frame.

    Raises
    ------
    DegenerateGeometryError
        The faces do not fix all six degrees of freedom (fewer than three mutually non-parallel faces).
    InputError
        No faces, or a face's arrays of the wrong shape (see :func:`face_fisher`).
    """
    faces = list(faces)
    if not faces:
        raise InputError("faces: expected at least one (points_camera, normal_camera, sigma_m) triple, got none")
    information = np.zeros((6, 6))
    total, count = np.zeros(3), 0
    for points, normal, sigma in faces:
        information += face_fisher(points, normal, sigma)
        p = np.asarray(points, float)
        total += p.sum(axis=0)
        count += len(p)
    return _inverse_information(information, total / count, f"{len(faces)} face(s)", "at least 3 mutually non-parallel faces")


def crlb_touch(touched_base: np.ndarray, sigma_t_m: float) -> np.ndarray:
    """Cramér-Rao bound of ``base_from_target`` fitted (Kabsch) to touched vertices with isotropic noise.

    Parameters
    ----------
    touched_base : (K, 3) float array, metres, robot ``base`` frame
        The touched points (for a bound: the true vertex positions), K >= 3, not collinear.
    sigma_t_m : float, metres
        Per-axis noise of one touch.

    Returns
    -------
    (6, 6) float array
        ``(sum_k G_k^T G_k / sigma_t^2)^-1``, ``G_k = [-[b_k]x, I]``: covariance of ``base_from_target`` as a left
        twist ``[omega (rad); v (m)]`` in the ``base`` frame.

    Raises
    ------
    DegenerateGeometryError
        Fewer than 3 touches, or collinear ones.
    InputError
        Touches not (K, 3) finite, or a sigma that is not positive.
    """
    b = _check_points(touched_base, "touched_base")
    sigma = _check_sigma(sigma_t_m, "sigma_t_m")
    if len(b) < 3:
        raise DegenerateGeometryError(f"{len(b)} touched point(s) do not fix a rigid pose; expected at least 3 non-collinear touches")
    g = np.zeros((len(b), 3, 6))
    g[:, 0, 1], g[:, 0, 2] = b[:, 2], -b[:, 1]  # -[b]x
    g[:, 1, 0], g[:, 1, 2] = -b[:, 2], b[:, 0]
    g[:, 2, 0], g[:, 2, 1] = b[:, 1], -b[:, 0]
    g[:, :, 3:] = np.eye(3)
    information = np.einsum("kij,kil->jl", g, g) / sigma**2
    return _inverse_information(information, b.mean(axis=0), f"{len(b)} touched points", "at least 3 non-collinear touches")


def compose_base_from_camera_covariance(
    cov_touch: np.ndarray, cov_camera_from_target: np.ndarray, base_from_camera: np.ndarray
) -> np.ndarray:
    """Covariance of ``base_from_camera = base_from_target @ inv(camera_from_target)`` from its two independent parts.

    Parameters
    ----------
    cov_touch : (6, 6) float array
        Covariance of ``base_from_target``, left twist ``[omega (rad); v (m)]`` in the robot ``base`` frame
        (e.g. :func:`crlb_touch`).
    cov_camera_from_target : (6, 6) float array
        Covariance of ``camera_from_target``, left twist in the camera optical frame (x right, y down,
        z forward) (e.g. :func:`crlb_camera_from_target` or ``TargetPoseFit.covariance_twist``).
    base_from_camera : (4, 4) float array, metres
        The calibration (camera optical frame -> ``base``) at which to map the camera's part.

    Returns
    -------
    (6, 6) float array
        ``cov_touch + Ad cov_camera_from_target Ad^T``, ``Ad = [[R, 0], [[t]x R, R]]`` with ``(R, t)`` of
        ``base_from_camera``: covariance of ``base_from_camera`` as a left twist in the ``base`` frame.

    Raises
    ------
    InputError
        Covariances not finite symmetric (6, 6), or ``base_from_camera`` not a rigid 4x4 transform.
    """
    c_touch = _check_covariance(cov_touch, "cov_touch")
    c_camera = _check_covariance(cov_camera_from_target, "cov_camera_from_target")
    m = check_rigid(base_from_camera, "base_from_camera")
    r, t = m[:3, :3], m[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = r
    ad[3:, 3:] = r
    ad[3:, :3] = skew(t) @ r
    out = c_touch + ad @ c_camera @ ad.T
    return 0.5 * (out + out.T)


def point_covariance(cov_twist: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Covariance of a point moved by a small random left twist: ``H cov H^T``, ``H = [-[x]x, I]``.

    Parameters
    ----------
    cov_twist : (6, 6) float array
        Covariance of a transform as a left twist ``[omega (rad); v (m)]`` in its target frame (for
        ``base_from_camera``: the robot ``base`` frame).
    point : (3,) float array, metres, the same frame
        Where the error is wanted, e.g. a work point in the ``base`` frame.

    Returns
    -------
    (3, 3) float array, m^2, the same frame
        Covariance of the error of a point mapped there.

    Raises
    ------
    InputError
        A covariance that is not finite symmetric (6, 6), or a point that is not 3 finite numbers.
    """
    cov = _check_covariance(cov_twist, "cov_twist")
    x = np.asarray(point, dtype=float)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise InputError(f"point: expected 3 finite coordinates in metres, got shape {x.shape}")
    h = np.hstack([-skew(x), np.eye(3)])
    out = h @ cov @ h.T
    return 0.5 * (out + out.T)


# --- The pose fit --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TargetPoseFit:
    """The target's pose fitted to its measured faces (metres, radians).

    Attributes
    ----------
    camera_from_target : (4, 4) float array, metres
        Target frame -> camera optical frame (x right, y down, z forward).
    covariance_twist : (6, 6) float array
        Covariance of ``camera_from_target`` as a left twist ``[omega (rad); v (m)]`` in the camera optical
        frame: ``(sum_f J_f^T J_f / sigma_f^2)^-1`` at the fit, with the estimated ``face_sigma_m`` (Gaussian
        information of every inlier; points the Huber weights discount still count).
    face_sigma_m : dict of int to float, metres
        Per target face index: robust noise along the normal, ``1.4826 * MAD`` of its final residuals.
    face_points : dict of int to int
        Per target face index: the inliers it was fitted to.
    rms_m : float, metres
        RMS point-to-plane residual of all inliers (outliers included).
    iterations : int
        Gauss-Newton steps taken.
    converged : bool
        Whether the last step moved every point by at most the tolerance (False: ``max_iterations`` ran out).
    """

    camera_from_target: np.ndarray
    covariance_twist: np.ndarray
    face_sigma_m: dict[int, float]
    face_points: dict[int, int]
    rms_m: float
    iterations: int
    converged: bool


def _face_slices(counts: list[int]) -> list[slice]:
    ends = np.cumsum(counts)
    return [slice(int(e - c), int(e)) for c, e in zip(counts, ends)]


def _robust_sigmas(residuals: np.ndarray, slices: list[slice]) -> np.ndarray:
    out = np.empty(len(slices))
    for f, s in enumerate(slices):  # one median per face, not a loop over points
        r = residuals[s]
        out[f] = MAD_TO_SIGMA * _median(np.abs(r - _median(r)))
    return np.maximum(out, SIGMA_FLOOR_M)


def _median(x: np.ndarray) -> float:
    """Median of a non-empty 1-D array (``np.median`` without its overhead)."""
    n = len(x)
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, (k - 1, k))
    return 0.5 * float(part[k - 1] + part[k])


def _huber_cost(u: np.ndarray, k: float) -> float:
    a = np.abs(u)
    if math.isinf(k):
        return float(0.5 * (a @ a))
    return float(np.sum(np.where(a <= k, 0.5 * a * a, k * a - 0.5 * k * k)))


def fit_target_pose(
    cloud_camera: np.ndarray,
    faces: Sequence[tuple[int, np.ndarray]],
    target: Target,
    camera_from_target_initial: np.ndarray,
    *,
    huber_k: float = 3.0,
    max_iterations: int = 50,
    tolerance: float = 1e-12,
) -> TargetPoseFit:
    """Fit the rigid target model to every measured face's inliers at once (robust point-to-plane Gauss-Newton).

    Parameters
    ----------
    cloud_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
        The capture; only the inliers' rows are used (others may be NaN).
    faces : sequence of (face_index, inlier_indices)
        ``face_index``: int, index into ``target.face_names`` (each at most once); ``inlier_indices``: ``(n,)`` int
        array, rows of ``cloud_camera`` on that face, n >= 3 (e.g. ``FacePlane.inliers`` of the measured, not
        derived, faces of :func:`locate_vertices`).
    target : Target
        The target's faces (``face_normals``, ``face_offsets_m``, target frame).
    camera_from_target_initial : (4, 4) float array, metres
        Starting pose (e.g. Kabsch of the target's vertices to the located ones); within a few degrees and
        millimetres of the answer for the fit to reach it.
    huber_k : float
        Huber threshold in units of each face's sigma; ``math.inf`` gives plain weighted least squares.
    max_iterations : int
        Most Gauss-Newton steps.
    tolerance : float, metres
        Converged when a step moves every inlier by at most this much (bounded by ``|v_c| + |omega| r_max``
        about the inliers' centroid).

    Returns
    -------
    TargetPoseFit
        The pose, its covariance (left twist in the camera frame), the per-face noise and point counts, the
        RMS residual, the steps taken and whether they converged.

    Raises
    ------
    InputError
        A cloud that is not (N, 3), a face index outside the target or repeated, inlier indices outside the
        cloud or fewer than 3 on a face, non-finite inlier coordinates, a non-rigid initial pose, or
        options out of range.
    DegenerateGeometryError
        The faces do not fix all six degrees of freedom of the pose (fewer than three mutually non-parallel faces).
    """
    cloud = _float_array(cloud_camera, "cloud_camera", "an (N, 3) array of numbers")
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise InputError(f"cloud_camera: expected shape (N, 3), got {cloud.shape}")
    pose = check_rigid(camera_from_target_initial, "camera_from_target_initial")
    if not (isinstance(huber_k, (int, float)) and huber_k > 0):
        raise InputError(f"huber_k: expected a positive number of sigmas (math.inf for least squares), got {huber_k!r}")
    if isinstance(max_iterations, bool) or not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 1):
        raise InputError(f"max_iterations: expected an int >= 1, got {max_iterations!r}")
    if not (isinstance(tolerance, (int, float)) and np.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance: expected a positive length in metres, got {tolerance!r}")
    faces = list(faces)
    if not faces:
        raise InputError("faces: expected (face_index, inlier_indices) pairs of at least 3 mutually non-parallel faces, got none")
    face_ids: list[int] = []
    chunks: list[np.ndarray] = []
    for item in faces:
        try:
            face, inliers = item
        except (TypeError, ValueError):
            raise InputError(f"faces: expected (face_index, inlier_indices) pairs, got {item!r:.60}") from None
        if isinstance(face, bool) or not isinstance(face, (int, np.integer)) or not 0 <= face < target.n_faces:
            raise InputError(f"faces: face index {face!r}; expected an int in 0..{target.n_faces - 1} (target {target.name!r})")
        face = int(face)
        if face in face_ids:
            raise InputError(f"faces: face {face} ({target.face_names[face]}) appears twice; expected each face once")
        idx = np.asarray(inliers)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise InputError(f"faces: inliers of face {target.face_names[face]} must be a 1-D int array of cloud rows, got dtype {idx.dtype}, shape {idx.shape}")
        if len(idx) < MIN_FACE_POINTS:
            raise InputError(f"faces: face {target.face_names[face]} has {len(idx)} inliers; expected at least {MIN_FACE_POINTS}")
        if idx.min() < 0 or idx.max() >= len(cloud):
            raise InputError(f"faces: inliers of face {target.face_names[face]} run {idx.min()}..{idx.max()}; expected rows of the {len(cloud)}-point cloud")
        pts = cloud[idx]
        if not np.all(np.isfinite(pts)):
            raise InputError(f"faces: inliers of face {target.face_names[face]} include NaN or infinite points")
        face_ids.append(face)
        chunks.append(pts)
    counts = [len(c) for c in chunks]
    slices = _face_slices(counts)
    starts = np.array([sl.start for sl in slices])
    points = np.concatenate(chunks)
    centre = points.mean(axis=0)
    local = points - centre  # moments about the centroid: the rotation and translation columns decouple
    reach_m = float(np.sqrt(np.max(np.einsum("ij,ij->i", local, local))))
    normals_target = target.face_normals[face_ids]
    offsets_target = target.face_offsets_m[face_ids]
    owner = np.repeat(np.arange(len(face_ids)), counts)
    what = "faces " + ", ".join(target.face_names[f] for f in face_ids)
    expected = "at least 3 mutually non-parallel faces"
    ad = _adjoint_of_shift(centre)

    def residuals_of(camera_from_target: np.ndarray) -> np.ndarray:
        normals_camera = normals_target @ camera_from_target[:3, :3].T
        offsets_local = offsets_target + normals_camera @ (camera_from_target[:3, 3] - centre)
        return np.einsum("ij,ij->i", local, normals_camera[owner]) - offsets_local[owner]

    def information_of(camera_from_target: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Information about [omega; v at centre]: per-face weighted moments, one reduction each."""
        wp = local * weights[:, None]
        return _plane_information(
            np.add.reduceat(weights, starts), np.add.reduceat(wp, starts, axis=0),
            np.add.reduceat(wp[:, :, None] * local[:, None, :], starts, axis=0), normals_target @ camera_from_target[:3, :3].T,
        )

    def covariance_of(info_local: np.ndarray) -> np.ndarray:
        return _covariance_from_centred(info_local, centre, what, expected)

    # The geometry alone (unit weights) must fix the pose.
    covariance_of(information_of(pose, np.ones(len(points))))

    converged = False
    iterations = 0
    for _ in range(max_iterations):
        r = residuals_of(pose)
        sigma = _robust_sigmas(r, slices)
        u = r / sigma[owner]
        if math.isinf(huber_k):
            huber = np.ones(len(r))
        else:
            huber = np.minimum(1.0, huber_k / np.maximum(np.abs(u), 1e-300))
        weights = huber / sigma[owner] ** 2
        info = information_of(pose, weights)
        normals_camera = normals_target @ pose[:3, :3].T
        wr = weights * r
        # -J^T W r about the centre: [sum_f (sum w r p) x n_f; sum_f (sum w r) n_f]
        gradient = np.concatenate([
            np.cross(np.add.reduceat(local * wr[:, None], starts, axis=0), normals_camera).sum(axis=0),
            np.add.reduceat(wr, starts) @ normals_camera,
        ])
        step_local = np.linalg.solve(info, gradient)
        cost = _huber_cost(u, huber_k)
        for _ in range(_MAX_HALVINGS):
            candidate = transform_from_twist(ad @ step_local) @ pose
            if _huber_cost(residuals_of(candidate) / sigma[owner], huber_k) <= cost * (1.0 + 1e-12) + 1e-300:
                break
            step_local = 0.5 * step_local
        else:
            candidate = pose  # no step lowers the cost: a minimum to rounding
            step_local = np.zeros(6)
        pose = candidate
        iterations += 1
        if float(np.linalg.norm(step_local[3:]) + np.linalg.norm(step_local[:3]) * reach_m) <= tolerance:
            converged = True
            break

    r = residuals_of(pose)
    sigma = _robust_sigmas(r, slices)
    info_local = information_of(pose, 1.0 / sigma[owner] ** 2)
    covariance = covariance_of(info_local)
    return TargetPoseFit(
        camera_from_target=pose,
        covariance_twist=covariance,
        face_sigma_m={f: float(s) for f, s in zip(face_ids, sigma)},
        face_points={f: n for f, n in zip(face_ids, counts)},
        rms_m=float(np.sqrt(np.mean(r * r))),
        iterations=iterations,
        converged=converged,
    )
