"""The calibration's own uncertainty, from its residuals.

Model: each correspondence ``touched_i = R p_i + t + e_i`` has an independent,
isotropic error ``e_i`` of per-axis variance sigma^2 (touch error plus the camera's
per-vertex error). Linearising ``base_from_camera`` about the estimate, with a
small rotation ``w`` about the centroid ``c`` of the mapped vertices and a shift
``s`` of that centroid, ``x -> x + w x (x - c) + s``, gives the Jacobian
``J_i = [-[a_i]_x, I]`` with ``a_i = x_i - c``. Because ``sum a_i = 0`` the
normal matrix is block diagonal:

    Cov(w) = sigma^2 (sum_i |a_i|^2 I - a_i a_i^T)^-1,   Cov(s) = sigma^2 / n I,

and sigma^2 is estimated without bias as ``sum |r_i|^2 / (3n - 6)``. A point
``y`` mapped by the calibration then has ``Cov(y) = [y-c]_x Cov(w) [y-c]_x^T + Cov(s)``.

What the residuals cannot see: an error common to every vertex of one capture,
such as a rigid error of the camera's own frame (its internal extrinsics drifting
with temperature) or of its scale. Kabsch absorbs it into the result without a
trace in the residuals. A ``CapturePrior`` states it, as a camera's datasheet
does (trueness, repeatability): with a rotation ``u`` (sigma_rot per axis), a
shift ``v`` (sigma_t per axis) and a scale error ``k`` (sigma_scale) of the
capture, the result maps a camera point ``p`` wrong by ``R (u x p + v + k c)``,
``c`` the vertices' centroid in the camera frame (a scale error moves the
fitted frame by ``k c``). Its covariance adds to the residuals' one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..cameras import CapturePrior
from ..geometry import skew
from ._model_fit import compose_base_from_camera_covariance, point_covariance

__all__ = [ "Uncertainty", "estimate_uncertainty", "norm_quantile_m"]

#: z of the one-sided 95 % normal quantile (Wilson-Hilferty approximation of chi-square quantiles).
_Z95 = 1.6448536269514722


def norm_quantile_m(cov: np.ndarray, z: float = _Z95, mean: np.ndarray | None = None) -> float:
    """Quantile of |d| for d ~ N(mean, cov) (3x3), at the standard normal's quantile ``z`` (the level Phi(z)).

    |d|^2 = c0 + sum lambda_k (z_k + delta_k)^2 (lambda_k the eigenvalues of C, delta_k = (Q'b)_k / sqrt(lambda_k), b =
    ``mean``, default 0; c0 the part of |b|^2 along directions without spread). Without b and with at most two distinct
    eigenvalues this is a scaled (sum of) chi-square; in general its quantile has no closed form. It is taken by Liu, Tang
    and Zhang's approximation (Computational Statistics & Data Analysis 53 (2009) 853-856): a noncentral chi-square
    matched to the quadratic form's first four cumulants, whose quantile scipy gives (``scipy.stats.ncx2``). No
    maintained Python package computes it (``momentchi2`` has central forms only), so it is written here.
    ``tests/test_uncertainty_quantile.py`` checks it against sampled quantiles, with and without b.
    """
    from scipy import stats

    c = np.asarray(cov, float)
    b = np.zeros(3) if mean is None else np.asarray(mean, float)
    lam, vec = np.linalg.eigh(0.5 * (c + c.T))
    proj = vec.T @ b
    spread = lam > max(float(lam.max()), 0.0) * 1e-12
    c0 = float(np.sum(proj[~spread] ** 2))
    lam, proj = lam[spread], proj[spread]
    if lam.size == 0:
        return float(np.sqrt(c0))
    nc = proj**2 / lam  # delta_k^2
    cum = [float(np.sum(lam**k * (1.0 + k * nc))) for k in (1, 2, 3, 4)]
    s1, s2 = cum[2] / cum[1] ** 1.5, cum[3] / cum[1] ** 2
    if s1 * s1 > s2:
        a = 1.0 / (s1 - np.sqrt(s1 * s1 - s2))
        delta = s1 * a**3 - a * a
        dof = a * a - 2.0 * delta
    else:
        a, delta = 1.0 / s1, 0.0
        dof = a * a
    level = float(stats.norm.cdf(z))
    chi = float(stats.ncx2.ppf(level, dof, delta)) if delta > 0 else float(stats.chi2.ppf(level, dof))
    q = c0 + cum[0] + (chi - (dof + delta)) / (np.sqrt(2.0) * a) * np.sqrt(2.0 * cum[1])
    return float(np.sqrt(max(q, 0.0)))


@dataclass(frozen=True)
class Uncertainty:
    """The calibration's predicted error (metres, radians, robot base frame).

    Attributes
    ----------
    sigma_m : float, metres
        Per-axis sigma of one correspondence, from the residuals (NaN when ``dof <= 0``).
    dof : int
        Degrees of freedom of that estimate, 3n - 6.
    centroid_base : (3,) float array, metres, robot ``base`` frame
        The point about which the rotation is expressed (the mapped vertices' centroid).
    cov_rotation_rad2 : (3, 3) float array, rad^2, ``base`` axes
        Covariance of the small rotation w, from the residuals alone.
    cov_centroid_m2 : (3, 3) float array, m^2, ``base`` frame
        Covariance of the shift of the centroid, from the residuals alone.
    cov_camera_origin_m2 : (3, 3) float array, m^2, ``base`` frame
        Covariance of the camera origin (the matrix's translation), the prior included.
    working_point_base : (3,) float array, metres, robot ``base`` frame
        The point on the camera's optical axis (camera optical frame z, forward) at the working distance.
    working_distance_m : float, metres
        Its distance from the camera along the optical axis.
    cov_working_point_m2 : (3, 3) float array, m^2, ``base`` frame
        Covariance of a point mapped there, the prior included.
    prior : CapturePrior
        The camera's per-capture errors added to the residuals' covariance.
    cov_working_point_residuals_m2 : (3, 3) float array or None, m^2, ``base`` frame
        Covariance at the working point from the residuals alone (without the prior).
    base_from_camera : (4, 4) float array or None, metres
        The calibration (camera optical frame -> ``base``), used to map the prior.
    centroid_camera : (3,) float array or None, metres, camera optical frame (x right, y down, z forward)
        The vertices' centroid, where the prior's scale error acts.
    robot_accuracy_sigma_m : float, metres per axis
        The arm's absolute accuracy at the touches in the bound (stated, or as several captures' spread showed it).
    scale_checks : tuple of calib.ScaleCheck
        Each capture's scale measured against the target.
    robot_accuracy_estimated_m : float, metres per axis
        The arm's error that several captures' spread shows (NaN with one capture).
    scale_bias_base_m : (3,) float array or None, metres, ``base`` frame
        The shift an uncorrected measured scale makes (estimate minus truth, -R k c), the same at every point, added to every bound as known.
    noise_ratio_limit : float
        The noisiest cloud (over the datasheet) for which the camera's error model holds; beyond it the verdict is at best ``poor``.
    rotation_sigma_rad : float, radians (property)
        RMS of the rotation error's angle, ``sqrt(trace cov_rotation_rad2)``.
    camera_origin_sigma_m : float, metres (property)
        RMS (3-D) error of the camera origin.
    working_point_sigma_m : float, metres (property)
        Predicted RMS (3-D) error of a point at the working distance.
    working_point_bound95_m : float, metres (property)
        Radius holding that error with 95 % probability.
    """

    sigma_m: float
    dof: int
    centroid_base: np.ndarray
    cov_rotation_rad2: np.ndarray
    cov_centroid_m2: np.ndarray
    cov_camera_origin_m2: np.ndarray
    working_point_base: np.ndarray
    working_distance_m: float
    cov_working_point_m2: np.ndarray
    prior: CapturePrior = CapturePrior()
    cov_working_point_residuals_m2: np.ndarray | None = None
    base_from_camera: np.ndarray | None = None
    centroid_camera: np.ndarray | None = None
    prior_stated: CapturePrior | None = None
    inflation: float = 1.0
    inflation_reasons: tuple[str, ...] = ()
    assumptions: tuple[str, ...] = ()
    noise_ratio: float = float("nan")
    cov_fit_twist_camera: np.ndarray | None = None
    robot_accuracy_sigma_m: float = 0.0
    scale_checks: tuple = ()
    robot_accuracy_estimated_m: float = float("nan")
    scale_bias_base_m: np.ndarray | None = None
    noise_ratio_limit: float = float("inf")

    def point_covariance_parts_m2(self, point_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (3,3) covariances (metres^2) at a base-frame point: (from the residuals' estimated sigma, from the stated sigmas)."""
        terms = self.terms_m2(point_base)
        return terms["residuals"], ((np.zeros((3, 3)) + terms["camera"]) + terms["arm"]) + terms["model_fit"]

    def terms_m2(self, point_base: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The (3,3) covariances (metres^2) at a base-frame point (default the working point), term by term.

        Keys: ``"residuals"`` (the touches' and the vertices' independent errors, as the residuals show them),
        ``"camera"`` (the per-capture prior: the camera frame's rotation, shift and scale), ``"model_fit"`` (the
        model-based estimator's pose of the target, when used) and ``"arm"`` (the arm's stated absolute accuracy).
        Their sum is :meth:`point_covariance_m2`.
        """
        y = self.working_point_base if point_base is None else np.asarray(point_base, float)
        a = skew(y - self.centroid_base)
        terms = {"residuals": a @ self.cov_rotation_rad2 @ a.T + self.cov_centroid_m2, "camera": np.zeros((3, 3)), "model_fit": np.zeros((3, 3)),
                 "arm": self.robot_accuracy_sigma_m**2 * np.eye(3)}
        if not self.prior.is_zero and self.base_from_camera is not None:
            r, t = self.base_from_camera[:3, :3], self.base_from_camera[:3, 3]
            terms["camera"] = r @ self.prior.covariance_camera_m2(r.T @ (y - t), self.centroid_camera) @ r.T
        if self.cov_fit_twist_camera is not None and self.base_from_camera is not None:
            terms["model_fit"] = point_covariance(compose_base_from_camera_covariance(np.zeros((6, 6)), self.cov_fit_twist_camera, self.base_from_camera), y)
        return terms

    @property
    def dominant_term(self) -> str:
        """The term of :meth:`terms_m2` with the largest variance at the working point, or ``"scale_bias"`` when the
        measured scale's shift is larger still."""
        sizes = {k: float(np.trace(v)) for k, v in self.terms_m2().items()} | {"scale_bias": self.scale_bias_m**2}
        return max(sizes, key=sizes.get)

    def point_covariance_m2(self, point_base: np.ndarray) -> np.ndarray:
        """(3,3) covariance of the calibration's error at a base-frame point (metres^2)."""
        residual, known = self.point_covariance_parts_m2(point_base)
        return residual + known

    def bound_m(self, level: float = 0.95, point_base: np.ndarray | None = None, *, extra_cov_m2: np.ndarray | None = None) -> float:
        """Radius (metres) that holds the error at ``point_base`` (default the working point) with probability ``level``.

        The residuals' part of the covariance rests on a sigma estimated with ``dof`` degrees of freedom: it is widened
        by ``3 F(3, dof; level) / chi2(3; level)``, the Student-like factor that makes a bound from an estimated sigma hold
        at its nominal level; the stated part (prior, model fit, the arm's accuracy) is taken as known. ``extra_cov_m2``
        (3, 3), metres^2, base frame: a further known covariance (a what-if: an arm accuracy not stated).
        """
        from scipy import stats

        if not 0.0 < level < 1.0:
            raise ValueError(f"level must lie in (0, 1), got {level}")
        residual, known = self.point_covariance_parts_m2(self.working_point_base if point_base is None else point_base)
        widen = 1.0
        if self.dof > 0 and np.isfinite(self.sigma_m):
            widen = float(3.0 * stats.f.ppf(level, 3, self.dof) / stats.chi2.ppf(level, 3))
        if extra_cov_m2 is not None:
            known = known + np.asarray(extra_cov_m2, float)
        # A measured, uncorrected scale shifts every point by the same known vector b: the bound is the quantile of |b + e|,
        # e ~ N(0, C) (a noncentral quantile; |b| + the quantile of |e| would hold too, but wider than its level says).
        return norm_quantile_m(widen * residual + known, z=float(stats.norm.ppf(level)), mean=self.scale_bias_base_m)

    @property
    def scale_bias_m(self) -> float:
        """Length (metres) of the known shift an uncorrected measured scale makes (0 without one)."""
        return 0.0 if self.scale_bias_base_m is None else float(np.linalg.norm(self.scale_bias_base_m))

    @property
    def cov_rotation_total_rad2(self) -> np.ndarray:
        """(3, 3), rad^2, ``base`` axes: the rotation's covariance with what the residuals cannot show added, the camera's
        per-capture rotation (the prior's, camera frame and scene, the same about every axis) and the model fit's (its
        twist's rotation block)."""
        total = self.cov_rotation_rad2 + self.prior.total_rotation_sigma_rad**2 * np.eye(3)
        if self.cov_fit_twist_camera is not None and self.base_from_camera is not None:
            r = self.base_from_camera[:3, :3]
            total = total + r @ np.asarray(self.cov_fit_twist_camera, float)[:3, :3] @ r.T
        return total

    @property
    def rotation_sigma_rad(self) -> float:
        """RMS of the rotation error's angle, sqrt(trace Cov(w))."""
        return float(np.sqrt(np.trace(self.cov_rotation_rad2)))

    @property
    def camera_origin_sigma_m(self) -> float:
        return float(np.sqrt(np.trace(self.cov_camera_origin_m2)))

    @property
    def working_point_sigma_m(self) -> float:
        """Predicted RMS (3-D) error of a point at the working distance."""
        return float(np.sqrt(np.trace(self.cov_working_point_m2) + self.scale_bias_m**2))

    @property
    def working_point_bound95_m(self) -> float:
        """Radius that holds the error of a point at the working distance with 95 % probability (:meth:`bound_m`)."""
        return self.bound_m(0.95)

    def as_dict(self) -> dict:
        """JSON-ready, lengths in mm and angles in degrees."""
        mm2 = 1e6
        return {
            "model": "independent isotropic error per correspondence, sigma from the residuals; blind to errors common to all vertices of a capture",
            "sigma_per_axis_mm": self.sigma_m * 1e3,
            "dof": self.dof,
            "rotation_sigma_deg": float(np.degrees(self.rotation_sigma_rad)),
            "rotation_covariance_rad2": self.cov_rotation_rad2.tolist(),
            "rotation_covariance_total_rad2": self.cov_rotation_total_rad2.tolist(),
            "rotation_about_base_mm": (self.centroid_base * 1e3).tolist(),
            "translation_sigma_mm": self.camera_origin_sigma_m * 1e3,
            "translation_covariance_mm2": (self.cov_camera_origin_m2 * mm2).tolist(),
            "working_distance_mm": self.working_distance_m * 1e3,
            "working_point_base_mm": (self.working_point_base * 1e3).tolist(),
            "working_point_covariance_mm2": (self.point_covariance_m2(self.working_point_base) * mm2).tolist(),
            "predicted_error_at_working_distance_mm": self.working_point_sigma_m * 1e3,
            "predicted_error_bound95_at_working_distance_mm": self.working_point_bound95_m * 1e3,
            "predicted_error_from_residuals_alone_mm": None if self.cov_working_point_residuals_m2 is None else float(np.sqrt(np.trace(self.cov_working_point_residuals_m2)) * 1e3),
            "capture_prior": self.prior.as_dict(),
            "capture_prior_stated": None if self.prior_stated is None else self.prior_stated.as_dict(),
            "prior_inflation": self.inflation,
            "prior_inflation_reasons": list(self.inflation_reasons),
            "cloud_noise_over_datasheet": None if not np.isfinite(self.noise_ratio) else self.noise_ratio,
            "model_fit_included": self.cov_fit_twist_camera is not None,
            "robot_accuracy_sigma_mm": self.robot_accuracy_sigma_m * 1e3,
            "predicted_error_bound95_without_arm_mm": replace(self, robot_accuracy_sigma_m=0.0).bound_m(0.95) * 1e3,
            "terms_at_working_distance_rms_mm": {k: float(np.sqrt(max(np.trace(v), 0.0)) * 1e3) for k, v in self.terms_m2().items()}
            | {"scale_bias": self.scale_bias_m * 1e3},
            "dominant_term": self.dominant_term,
            "scale_checks": [c.as_dict() for c in self.scale_checks],
            "robot_accuracy_estimated_mm": None if not np.isfinite(self.robot_accuracy_estimated_m) else self.robot_accuracy_estimated_m * 1e3,
            "assumptions": list(self.assumptions),
        }


def estimate_uncertainty(base_from_camera: np.ndarray, vertices_camera: np.ndarray, residuals_m: np.ndarray | None, *, working_distance_m: float | None = None,
                         prior: CapturePrior = CapturePrior(), sigma_m: float | None = None, dof: int | None = None,
                         cov_fit_twist_camera: np.ndarray | None = None, **described) -> Uncertainty:
    """Covariance of the calibration from its residuals (see the module docstring).

    Parameters
    ----------
    base_from_camera : (4, 4) float array, metres, camera optical frame -> robot ``base``; the estimate
    vertices_camera : (n,3) metres, camera optical frame (x right, y down, z forward), the vertices used
    residuals_m : (n,3) metres, base frame, touched - base_from_camera(vertices)
    working_distance_m : where on the camera's optical axis to predict the error; default the vertices' mean depth
    prior : the camera's per-capture errors the residuals cannot show; its covariance is added at the camera
        origin and the working point (the rotation covariance stays the residuals' own)
    sigma_m, dof : per-axis sigma (metres) of one correspondence and its degrees of freedom, when estimated elsewhere
        (several captures' stacked residuals); ``residuals_m`` is then not used and may be None
    cov_fit_twist_camera : (6, 6) covariance of the model-based estimator's ``camera_from_target`` as a left twist
        [omega (rad); v (m)] in the camera optical frame; its error is invisible in the residuals (which then hold the
        touches' error alone) and is added as known
    described : ``prior_stated``, ``inflation``, ``inflation_reasons``, ``assumptions``, ``noise_ratio``: how the prior
        was arrived at, for the report; ``robot_accuracy_sigma_m``: the arm's stated absolute accuracy at the touches (metres
        per axis, an error common to every touch), added at every point; ``scale_checks``: the captures' scales measured
        against the target (``calib.ScaleCheck``), for the report; ``robot_accuracy_estimated_m``: the arm's error
        (metres per axis) that several captures' spread shows (NaN with one capture); ``scale_bias``: a measured scale
        error left in the result (dimensionless), whose shift ``-R (k c)`` (``c`` the vertices' centroid, camera frame)
        every bound adds as known (``scale_bias_base_m``)

    Returns
    -------
    Uncertainty
        Covariances in the robot ``base`` frame: rotation (rad^2) about the centroid of the mapped vertices,
        the centroid's shift, the camera origin and the working point (m^2); ``sigma_m`` (metres, per axis)
        is NaN when ``3n - 6 <= 0``.
    """
    scale_bias = float(described.pop("scale_bias", 0.0))
    if scale_bias:
        # The shift a scale error k makes: the cloud's vertices at (1 + k) v, the fit's rotation is the true one (a scale
        # about the centroid c does not turn the vertices) and its translation takes the centroid's excess k c away, so
        # every point the result maps lies -R k c from where the true calibration maps it (c the true centroid: the
        # measured one over 1 + k).
        described["scale_bias_base_m"] = -(base_from_camera[:3, :3] @ (scale_bias / (1.0 + scale_bias) * vertices_camera.mean(axis=0)))
    x = vertices_camera @ base_from_camera[:3, :3].T + base_from_camera[:3, 3]
    n = len(x)
    if sigma_m is None:
        dof = 3 * n - 6
        sigma2 = float(np.sum(residuals_m**2) / dof) if dof > 0 else float("nan")
    else:
        sigma2 = float(sigma_m) ** 2
        dof = 3 * n - 6 if dof is None else int(dof)
    c = x.mean(axis=0)
    a = x - c
    normal = np.sum(np.einsum("ij,ij->i", a, a)) * np.eye(3) - a.T @ a
    cov_w = sigma2 * np.linalg.inv(normal)
    cov_s = sigma2 / n * np.eye(3)
    d = float(np.mean(vertices_camera[:, 2])) if working_distance_m is None else float(working_distance_m)
    work = base_from_camera[:3, :3] @ np.array([0.0, 0.0, d]) + base_from_camera[:3, 3]

    residual_only = skew(work - c) @ cov_w @ skew(work - c).T + cov_s
    u = Uncertainty(sigma_m=float(np.sqrt(sigma2)), dof=dof, centroid_base=c, cov_rotation_rad2=cov_w, cov_centroid_m2=cov_s,
                    cov_camera_origin_m2=np.zeros((3, 3)), working_point_base=work, working_distance_m=d, cov_working_point_m2=np.zeros((3, 3)),
                    prior=prior, cov_working_point_residuals_m2=residual_only, base_from_camera=np.array(base_from_camera, float),
                    centroid_camera=vertices_camera.mean(axis=0), cov_fit_twist_camera=cov_fit_twist_camera, **described)
    # One formula for every point (``point_covariance_m2``): the camera origin and the working point are two of them.
    return replace(u, cov_camera_origin_m2=u.point_covariance_m2(base_from_camera[:3, 3]), cov_working_point_m2=u.point_covariance_m2(work))
