"""A camera that rides on the arm: ``mount_from_camera`` from one or several captures at known joints.

The camera hangs on a link of the arm (the *mount*: ``link_3`` of the LR Mate, the forearm of a UR), so
``base_from_camera`` changes with the joints that move that link, while

    base_from_camera(q) = base_from_mount(q) @ mount_from_camera

holds at every joint vector ``q`` with one constant ``mount_from_camera``. The arm's kinematics give
``base_from_mount(q)`` (:class:`calib.UrdfArm`); this module takes those matrices, so it needs no robot model.

One capture: ``mount_from_camera = inv(base_from_mount(q)) @ base_from_camera``, exactly.

Several captures of the same, unmoved target from K joint vectors: capture k's vertices ``v_ki`` (camera
frame) and the touched vertices ``p_i`` (base frame) give the pairs

    mount_from_base_k p_i  =  mount_from_camera v_ki,

so the fit stays one rigid registration (Kabsch) of the stacked pairs. Kabsch takes each capture as exact up to point
noise; a camera's per-capture error (a disparity offset, a drifted internal calibration) then tilts the fit, the
captures' disagreement read as a rotation. ``SolveOptions(stacked_fit="gls")`` estimates each capture's error with the
fit under the per-capture prior (:func:`fit_with_capture_errors`). Touches, shared by every capture, are
judged by the stacked pairs' leave-one-touch-out residuals (the single capture's rule); captures by their
leave-one-capture-out residuals. Each capture's own estimate, ``inv(base_from_mount_k) @ base_from_camera_k``,
is kept: their spread is an empirical measure of the camera's per-capture error, which one capture's residuals
cannot show.

Uncertainty (at the first capture's pose, in the ``base`` frame): the residual model of
:func:`calib.estimate_uncertainty` with sigma from all stacked residuals but the geometry of the n distinct
touches (a touch's error is shared by every capture, so K captures do not make its n touches K n independent
points), plus the camera's per-capture prior with its variance divided by the number of captures used (the
prior's errors are per capture, drawn anew each time). An error common to every capture (a camera drifting
slowly over the session) is not averaged by more captures; state it as a one-capture prior if you expect it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..cameras import CapturePrior
from ..errors import CalibrationError, InputError
from ..geometry import (
    apply_transform, check_rigid, invert_transform, matrix_from_rotvec, rigid_transform_kabsch, rotation_angle_rad, skew_rows,
)
from ..solve import (
    ASSIGN_TOL_M, Calibration, LocatedVertices, SolveOptions, Uncertainty, VertexAssignment, assign_vertices, calibrate_located,
    capture_prior_for, check_touched, checked_scale, estimate_uncertainty, next_bad_touch, noise_ratio_limit, stated_trueness,
)
from ..target import Target

__all__ = ["STACKED_FITS", "DEFAULT_STACKED_FIT", "resolved_stacked_fit", "CaptureResult", "MountCalibration", "calibrate_mounted", "fit_with_capture_errors", "mount_from_single"]

#: The GLS fit weights each capture by its own fit's residual sigma, shrunk towards the pooled one by this many degrees of freedom.
CAPTURE_SIGMA_SHRINK_DOF = 12.0
#: How several captures' pairs give one ``mount_from_camera`` (``SolveOptions.stacked_fit``, ``--stacked-fit``).
STACKED_FITS = ("auto", "kabsch", "gls")
#: The default: ``"auto"`` is GLS for a fused cloud and Kabsch for a single shot (:func:`resolved_stacked_fit`).
DEFAULT_STACKED_FIT = "auto"


def resolved_stacked_fit(options: SolveOptions) -> str:
    """The fit ``options.stacked_fit`` stands for: ``"kabsch"`` or ``"gls"``.

    ``"auto"`` is ``"gls"`` when the camera model's clouds are fused (``CameraModel.fusion``: a KinectFusion scan,
    whose tracking drift gives each capture a rigid error of its own, which GLS estimates) and ``"kabsch"`` otherwise
    (a single shot, or no camera model). Measured by ``cubecal sweep --camera zivid-one-plus-m,kinect360 --captures
    1,2,4,8 --stacked-fit auto,kabsch,gls --trials 6 --seed 1`` (``assets/sweeps/captures_kinect_zivid_summary.md``): with
    8 captures, the Kinect's median error at unseen poses was 0.942 mm under Kabsch and 0.424 mm under GLS; the Zivid's
    0.074 mm under Kabsch and 0.148 mm under GLS, whose per-capture freedom gives away the captures' different views of
    the common touches.

    Parameters
    ----------
    options : SolveOptions
        Its ``stacked_fit`` (``"auto"``, ``"kabsch"`` or ``"gls"``) and ``camera_model``.

    Returns
    -------
    str
        ``"kabsch"`` or ``"gls"``.

    Raises
    ------
    InputError
        ``options.stacked_fit`` is none of :data:`STACKED_FITS`.
    """
    if options.stacked_fit not in STACKED_FITS:
        raise InputError(f"stacked fit {options.stacked_fit!r}: expected one of {', '.join(STACKED_FITS)}")
    if options.stacked_fit != "auto":
        return options.stacked_fit
    model = options.camera_model
    return "gls" if model is not None and bool(getattr(model, "fusion", False)) else "kabsch"
#: The least point noise the GLS fit assumes (metres): noise-free pairs fit exactly under any noise.
_SIGMA_FLOOR_M = 1e-9
#: How a capture's ``reason`` starts when it was left out because its own estimate disagrees with the others'.
POSE_DISAGREES = "its pose disagrees with the other captures"
_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)
#: The relative tolerances (``xtol``, ``ftol``, ``gtol``) of :func:`fit_with_capture_errors`' Levenberg-Marquardt finish.
_LM_TOLERANCE = 1e-15

def mount_from_single(base_from_camera: np.ndarray, base_from_mount: np.ndarray) -> np.ndarray:
    """``mount_from_camera`` of one capture: ``inv(base_from_mount) @ base_from_camera`` (4, 4), metres.

    Parameters
    ----------
    base_from_camera : (4, 4) float array, metres
        The calibration at the capture pose: camera optical frame (x right, y down, z forward) -> ``base``.
    base_from_mount : (4, 4) float array, metres
        The mount link's pose in ``base`` at the capture joints (the arm's forward kinematics).

    Returns
    -------
    (4, 4) float array, metres
        ``mount_from_camera``: camera optical frame -> the mount link's frame, the same at every joint vector.

    Raises
    ------
    InputError
        Either matrix is not a rigid 4x4.
    """
    b = check_rigid(base_from_camera, "base_from_camera")
    m = check_rigid(base_from_mount, "base_from_mount")
    return invert_transform(m) @ b


@dataclass(frozen=True, eq=False)
class CaptureResult:
    """One capture of a forearm-mounted calibration.

    Attributes
    ----------
    name : str
        How the capture is named in messages (its cloud file).
    base_from_mount : (4, 4) float array, metres
        The mount link in ``base`` at the capture's joints.
    used : bool
        The capture is part of the fit.
    reason : str
        Why not (empty when used).
    calibration : Calibration or None
        The capture's own single-capture calibration (None if it could not be made).
    mount_from_camera_own : (4, 4) float array or None, metres
        That calibration's ``mount_from_camera``.
    vertex_ids : (m,) int array
        The vertices (1-based) this capture gave to the stacked fit.
    residuals_m : (m, 3) float array, metres, robot ``base`` frame at this capture's pose
        ``touched - base_from_mount @ mount_from_camera @ vertex`` under the stacked fit.
    loco_rms_m : float, metres
        RMS residual norm of this capture's pairs under the fit of the other used captures (NaN when fewer than two
        captures are used, or for a capture left out).
    deviation_rotation_rad : float, radians
        Angle between the capture's own ``mount_from_camera`` and the stacked one.
    deviation_working_point_m : float, metres
        How far the two map the working point (on the optical axis at the working distance).
    residual_rms_m : float, metres (property)
        RMS of the norms of ``residuals_m`` (NaN when empty).
    """

    name: str
    base_from_mount: np.ndarray
    used: bool
    reason: str = ""
    calibration: Calibration | None = None
    mount_from_camera_own: np.ndarray | None = None
    vertex_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    residuals_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    loco_rms_m: float = float("nan")
    deviation_rotation_rad: float = float("nan")
    deviation_working_point_m: float = float("nan")

    @property
    def residual_rms_m(self) -> float:
        if len(self.residuals_m) == 0:
            return float("nan")
        return float(np.sqrt(np.mean(np.sum(self.residuals_m**2, axis=1))))


@dataclass(frozen=True, eq=False)
class MountCalibration:
    """A calibration of a camera on the arm's mount link, from K >= 1 captures.

    Attributes
    ----------
    mount_from_camera : (4, 4) float array, metres
        Camera optical frame (x right, y down, z forward) -> the mount link's frame; constant over the joints.
    base_from_camera : (4, 4) float array, metres
        At the reference capture's joints (the first capture used): ``base_from_mount_ref @ mount_from_camera``.
    reference : int
        Index of that capture.
    captures : tuple of CaptureResult
        Every capture given, used or not, in the given order.
    touch_rows : (n,) int array
        Rows (1-based) of the points file the fit used.
    touch_vertex_ids : (n,) int array
        Their vertices (1-based).
    touch_rms_m : (n,) float array, metres
        RMS over the captures of each touch's residual norm.
    touch_loo_m : (n,) float array, metres
        Each touch's leave-one-touch-out residual (RMS over the captures).
    excluded : tuple of Exclusion-like (row, vertex, reason, loo_residual_m)
        Touches left out as bad.
    outlier_threshold_m : float, metres
        The bad-touch limit applied.
    capture_threshold_m : float, metres
        The bad-capture limit applied (NaN with fewer than 3 captures).
    spread : dict
        Between the used captures' own estimates (see :func:`mount_report_dict`): ``rotation_rms_rad``,
        ``working_point_rms_m`` (RMS deviation from the stacked estimate), ``working_point_sd_m`` (sample standard
        deviation, 3-D) and ``working_point_se_m`` (its standard error of the mean, ``sd / sqrt(K)``); NaN for K < 2.
    uncertainty : Uncertainty
        The predicted error at the reference pose (module docstring).
    working_distance_m : float, metres
        Where the working point lies on the optical axis.
    assignment : VertexAssignment
        Which vertex each touched row is.
    timings_s : dict of str to float, seconds
    warnings : tuple of str
        What the fit noticed and the user should know.
    stacked_fit : str
        The fit that was made, ``"kabsch"`` or ``"gls"`` (``"auto"`` resolved by :func:`resolved_stacked_fit`).
        What the fit doubts without refusing (two captures that disagree more than their errors explain).
    n_used : int (property)
        Captures used.
    residuals_m : (P, 3) float array, metres (property)
        All used captures' residuals, stacked.
    rms_m : float, metres (property)
        RMS of their norms.
    """

    mount_from_camera: np.ndarray
    base_from_camera: np.ndarray
    reference: int
    captures: tuple[CaptureResult, ...]
    touch_rows: np.ndarray
    touch_vertex_ids: np.ndarray
    touch_rms_m: np.ndarray
    touch_loo_m: np.ndarray
    excluded: tuple
    outlier_threshold_m: float
    capture_threshold_m: float
    spread: dict
    uncertainty: Uncertainty
    working_distance_m: float
    assignment: VertexAssignment
    timings_s: dict
    warnings: tuple[str, ...] = ()
    stacked_fit: str = "kabsch"

    @property
    def n_used(self) -> int:
        return sum(c.used for c in self.captures)

    @property
    def residuals_m(self) -> np.ndarray:
        parts = [c.residuals_m for c in self.captures if c.used]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    @property
    def rms_m(self) -> float:
        r = self.residuals_m
        return float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if len(r) else float("nan")


@dataclass(frozen=True)
class _Pairs:
    """The stacked pairs: capture index, touch row (1-based), camera vertex, touched point in the mount frame."""

    capture: np.ndarray
    row: np.ndarray
    vertex_camera: np.ndarray
    touched_mount: np.ndarray

    def take(self, keep: np.ndarray) -> "_Pairs":
        return _Pairs(self.capture[keep], self.row[keep], self.vertex_camera[keep], self.touched_mount[keep])

    def fit(self) -> np.ndarray:
        return rigid_transform_kabsch(self.vertex_camera, self.touched_mount)

    def residual_norms(self, mount_from_camera: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self.touched_mount - apply_transform(mount_from_camera, self.vertex_camera), axis=1)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else float("nan")


def _prior_deviation_m(prior: CapturePrior, points_camera: np.ndarray) -> float:
    """RMS over the points of the expected distance between two independent captures' mappings under the prior (metres)."""
    if prior.is_zero:
        return 0.0
    centroid = points_camera.mean(axis=0)
    variance = [np.trace(prior.covariance_camera_m2(p, centroid)) for p in points_camera]
    return float(np.sqrt(2.0 * np.mean(variance)))


def _widened_prior(decision, spread_sd_m: float, k_used: int, work_camera: np.ndarray, centroid_camera: np.ndarray,
                   arm_sigma_m: float = 0.0, own_residual_m2: float = 0.0) -> tuple[CapturePrior, float, list[str]]:
    """The per-capture prior widened by the clouds' noise (``decision``) and, with two or more captures, by their spread.

    The captures' own estimates scatter at the working point by the per-capture error itself, by the arm's error at
    each capture pose (``arm_sigma_m`` per axis, as stated) and by their own fits' noise (``own_residual_m2``, the
    mean variance their residuals give at the working point: the common touches' errors seen from each capture's
    pose), so a spread (sd, metres) larger than these predict there widens the camera's prior to what the others
    leave. Returns the prior, its total inflation and the reasons.
    """
    per_capture, inflation, why = decision.prior, decision.inflation, list(decision.reasons)
    if k_used >= 2 and np.isfinite(spread_sd_m):
        predicted = float(np.sqrt(np.trace(per_capture.covariance_camera_m2(work_camera, centroid_camera))))
        camera_share = float(np.sqrt(max(spread_sd_m**2 - 3.0 * arm_sigma_m**2 - own_residual_m2, 0.0)))
        if camera_share > predicted:
            if predicted > 0:
                per_capture, inflation = per_capture.scaled(camera_share / predicted), inflation * camera_share / predicted
            else:
                per_capture = CapturePrior(translation_sigma_m=camera_share / np.sqrt(3.0))
            why.append(f"the {k_used} captures' own estimates spread {spread_sd_m * 1e3:.4f} mm (sd) at the working point; beyond what the arm and "
                       f"their own fits' noise explain, {camera_share * 1e3:.4f} mm is the camera's, more than the {predicted * 1e3:.4f} mm the "
                       "per-capture prior predicts: the prior is widened to it")
    return per_capture, inflation, why


def _arm_error_from_spread(decision, spread_sd_m: float, k_used: int, work_camera: np.ndarray, centroid_camera: np.ndarray,
                           own_residual_m2: float = 0.0) -> float:
    """The arm's absolute error (metres per axis) that the captures' spread shows beyond the datasheet prior; NaN with one capture.

    Each capture's own estimate errs by the camera's per-capture error (the stated prior, widened by the cloud's noise),
    by its own fit's noise (``own_residual_m2``, metres^2 at the working point) and by the arm's error at its pose,
    independent between poses J1-J3 apart: ``sd^2 = predicted^2 + own + 3 sigma_arm^2``.
    The excess over the prior is the arm's if the camera is as stated; 0 when there is none. Only a spread beyond the
    chi-square 95 % quantile of the prior's prediction counts (``k_used - 1`` degrees of freedom): the captures' own
    scatter alone exceeds the prior by chance half the time.
    """
    from scipy import stats

    if k_used < 2 or not np.isfinite(spread_sd_m):
        return float("nan")
    predicted2 = float(np.trace(decision.prior.covariance_camera_m2(work_camera, centroid_camera))) + own_residual_m2
    dof = k_used - 1
    if spread_sd_m**2 <= predicted2 * stats.chi2.ppf(0.95, 3 * dof) / (3 * dof):
        return 0.0
    return float(np.sqrt(max(spread_sd_m**2 - predicted2, 0.0) / 3.0))


def _own_residual_m2(calibrations: list) -> float:
    """The mean variance (metres^2, trace at each one's working point) that the captures' own calibrations' residuals give."""
    values = [float(np.trace(c.uncertainty.terms_m2()["residuals"])) for c in calibrations if c is not None and c.uncertainty is not None]
    return float(np.mean(values)) if values else 0.0


def _spread_sd_m(mounts: list[np.ndarray], work_camera: np.ndarray) -> float:
    """Sample standard deviation (3-D, metres) of where the captures' own ``mount_from_camera`` put the working point."""
    points = np.array([apply_transform(m, work_camera[None])[0] for m in mounts])
    return float(np.sqrt(np.sum((points - points.mean(axis=0)) ** 2) / (len(points) - 1)))


def _leave_one_out(pairs: _Pairs, groups: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """For each label, the RMS residual norm of its pairs under the fit of the pairs of every other label."""
    out = np.empty(len(labels))
    for k, label in enumerate(labels):
        mine = groups == label
        out[k] = _rms(pairs.take(mine).residual_norms(pairs.take(~mine).fit()))
    return out


def _left_jacobian(rotvec: np.ndarray) -> np.ndarray:
    """The left Jacobian of SO(3), ``d exp(rotvec + d) = exp(J d) exp(rotvec)`` (3, 3)."""
    theta = float(np.linalg.norm(rotvec))
    k = skew_rows(np.asarray(rotvec, float)[None])[0]
    t2 = theta * theta
    if theta < 1e-2:  # the series (the closed forms cancel); truncation below 3e-17
        c1, c2 = 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0
    else:
        c1, c2 = (1.0 - np.cos(theta)) / t2, (theta - np.sin(theta)) / (t2 * theta)
    return np.eye(3) + c1 * k + c2 * (k @ k)


def fit_with_capture_errors(vertex_camera: np.ndarray, touched_mount: np.ndarray, capture: np.ndarray, prior: CapturePrior, sigma_m: float,
                            *, start: np.ndarray | None = None, max_iterations: int = 50, tolerance: float = 1e-13) -> tuple[np.ndarray, np.ndarray]:
    """``mount_from_camera`` from stacked captures, each with its own unknown per-capture camera error (generalised least squares).

    A capture's cloud is wrong as a whole by the camera's per-capture error (a drifted internal calibration, a
    disparity offset, a scale): every vertex of capture k moves by ``omega_k x v + tau_k + s_k c_k`` (camera frame;
    ``c_k`` the capture's vertex centroid), the error model of :class:`calib.CapturePrior`. Kabsch on the stacked
    pairs takes every capture as exact up to independent point noise, and then reads the captures' disagreements,
    which are per-capture errors, as the camera's pose: with captures from poses far apart in the mount frame
    they tilt the fit (measured on the Kinect: 0.78 deg where each capture alone gave 0.1-0.2 deg; README).

    This fit estimates each capture's error ``eta_k = (omega_k, tau_k, s_k)`` with ``mount_from_camera``, minimising::

        sum_ki |m_ki - X (v_ki + [v_ki]x omega_k - tau_k - s_k c_k)|^2 / sigma^2
          + sum_k (|omega_k|^2 / sigma_r^2 + |tau_k|^2 / sigma_t^2 + s_k^2 / sigma_s^2),

    the maximum a posteriori estimate under the prior's Gaussian errors (zero-mean, independent between captures)
    and isotropic point noise ``sigma``. Minimised by Gauss-Newton from ``start`` (default Kabsch), each step an
    exact linear least-squares solve (``numpy.linalg.lstsq``); a prior component of zero sigma is held at zero. When
    Gauss-Newton does not meet ``tolerance`` within ``max_iterations`` steps, Levenberg-Marquardt (scipy's MINPACK,
    relative tolerances ``xtol = ftol = gtol = 1e-15``) finishes the fit from ``start``. That happens on noise-free
    data, whose captures agree to 1e-11 m but not to the last bit, under a wide prior (the Kinect's): with the point
    sigma at its floor, along the moves of ``X`` that every capture's error undoes only the prior and the second-order
    terms Gauss-Newton drops hold the fit, so Gauss-Newton creeps (steps shrinking by 0.85 each) or bounces, and the
    objective there is flat to its rounding (the fit may sit anywhere within about 1e-5 rad of its neighbours).
    Limits: with a zero prior it is Kabsch; with an infinite one, each capture's error is free and ``X`` is set by
    the prior alone, the captures' own estimates averaged. One capture's rigid error is the same as a move of ``X``,
    so one capture gives its own Kabsch estimate.

    Parameters
    ----------
    vertex_camera : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
        Each pair's vertex, located in its capture's cloud.
    touched_mount : (N, 3) float array, metres, mount frame
        Each pair's touched vertex, ``mount_from_base_k @ touched_base``.
    capture : (N,) int array
        Each pair's capture (any labels).
    prior : CapturePrior
        The camera's per-capture error sigmas (per axis; camera frame).
    sigma_m : float or (K,) float array, metres
        The pairs' point noise per axis, not counting the per-capture error (each capture's own fit's residuals): one
        for every capture, or one per capture in the order of ``numpy.unique(capture)`` (each capture's pairs then
        weighted by its own).
        Raised to ``sqrt(eps)`` times the prior's largest point shift (the rotation sigma times the farthest vertex,
        the translation sigma, the scale sigma times the farthest centroid) and to ``64 eps`` times the largest
        coordinate, ``eps`` float64's 2.2e-16: below it the whitened system's rounding swamps its steps (and a
        zero-ish sigma overflows). For a 1 mrad, 1 mm prior at 1 m the floor is 1.5e-11 m, far below any noise.
    start : (4, 4) float array, optional
        Where Gauss-Newton starts (default: Kabsch on the pairs).
    max_iterations, tolerance : int, float
        Gauss-Newton stops when a step moves the rotation (rad) plus the translation (m) by less than ``tolerance``;
        after ``max_iterations`` steps without one, Levenberg-Marquardt finishes (above).

    Returns
    -------
    mount_from_camera : (4, 4) float array, metres
    capture_errors : (K, 7) float array
        Each capture's estimated error, in the order of ``numpy.unique(capture)``: rotation vector (rad),
        translation (m), scale (dimensionless); components with zero prior sigma are 0.

    Raises
    ------
    InputError
        Mismatched or non-finite inputs, or a ``sigma_m`` that is not a positive number.
    RuntimeError
        Neither Gauss-Newton nor Levenberg-Marquardt converged (not seen; a numerical fault, not a property of the data).
    """
    v = np.asarray(vertex_camera, float)
    m = np.asarray(touched_mount, float)
    labels, group = np.unique(np.asarray(capture), return_inverse=True)
    if v.ndim != 2 or v.shape[1] != 3 or m.shape != v.shape or len(group) != len(v):
        raise InputError(f"vertex_camera {v.shape}, touched_mount {m.shape} and capture ({len(group)},): expected (N, 3), (N, 3) and (N,)")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(m))):
        raise InputError("vertex_camera and touched_mount must be finite")
    sigma_given = np.asarray(sigma_m, float)
    if sigma_given.ndim not in (0, 1) or (sigma_given.ndim == 1 and len(sigma_given) != len(labels)) or not (
            np.all(np.isfinite(sigma_given)) and np.all(sigma_given > 0)):
        raise InputError(f"sigma_m must be a positive number of metres, or one per capture ({len(labels)}), got {sigma_m}")
    n, n_cap = len(v), len(labels)
    sigmas = np.array([prior.rotation_sigma_rad] * 3 + [prior.translation_sigma_m] * 3 + [prior.scale_sigma], float)
    free = np.flatnonzero(sigmas > 0)  # the error components estimated; the others are held at zero
    d = len(free)
    centroids = np.array([v[group == g].mean(axis=0) for g in range(n_cap)])
    scale_m = max(float(np.max(np.abs(v))), float(np.max(np.abs(m))), _TINY)
    prior_shift_m = max(prior.rotation_sigma_rad * float(np.max(np.linalg.norm(v, axis=1))), prior.translation_sigma_m,
                        prior.scale_sigma * float(np.max(np.linalg.norm(centroids, axis=1))))
    floor = max(np.sqrt(_EPS) * prior_shift_m, 64.0 * _EPS * scale_m)  # the floor (docstring's sigma_m)
    sigma_pair = np.maximum(np.broadcast_to(sigma_given, (n_cap,)), floor)[group][:, None]  # (n, 1): each pair's capture's point noise
    x = rigid_transform_kabsch(v, m) if start is None else np.array(start, float)
    rotation, translation = x[:3, :3].copy(), x[:3, 3].copy()
    eta = np.zeros((n_cap, 7))
    rows = np.arange(n)

    def whitened(rotation: np.ndarray, translation: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted mount-frame points (n, 3) and ``b``, minus the whitened residuals (data, then prior)."""
        e = eta[group]
        corrected = v - np.cross(e[:, :3], v) - e[:, 3:6] - e[:, 6:7] * centroids[group]  # v + [v]x omega - tau - s c
        predicted = corrected @ rotation.T + translation
        r = m - predicted
        return predicted, -np.concatenate([(r / sigma_pair).reshape(-1), (eta[:, free] / sigmas[free]).reshape(-1)])

    def linearised(rotation: np.ndarray, translation: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(a, b)``: the linearised objective |(r + J step) / sigma|^2 + |(eta + step_eta) / sigma_eta|^2 is |a step - b|^2."""
        predicted, b = whitened(rotation, translation, eta)
        jac = np.zeros((n, 3, 6 + d * n_cap))
        jac[:, :, :3] = skew_rows(predicted - translation)  # d r / d(rotation step): [R p]x
        jac[:, :, 3:6] = -np.eye(3)
        # d r / d eta = -R d(corrected)/d eta, with d(corrected)/d(omega, tau, s) = ([v]x, -I, -c)
        d_corrected = np.concatenate([skew_rows(v), np.broadcast_to(-np.eye(3), (n, 3, 3)), -centroids[group][:, :, None]], axis=2)
        d_eta = -np.einsum("ab,nbc->nac", rotation, d_corrected)[:, :, free]
        for j in range(d):
            jac[rows, :, 6 + group * d + j] = d_eta[:, :, j]
        a = np.zeros((3 * n + d * n_cap, 6 + d * n_cap))
        a[:3 * n] = (jac / sigma_pair[:, :, None]).reshape(3 * n, -1)
        a[3 * n + np.arange(d * n_cap), 6 + np.arange(d * n_cap)] = 1.0 / np.tile(sigmas[free], n_cap)
        return a, b

    def moved(rotation: np.ndarray, translation: np.ndarray, eta: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        eta = eta.copy()
        eta[:, free] += step[6:].reshape(n_cap, d)
        return matrix_from_rotvec(step[:3]) @ rotation, translation + step[3:6], eta

    for _ in range(max_iterations):
        a, b = linearised(rotation, translation, eta)
        step = np.linalg.lstsq(a, b, rcond=None)[0]
        rotation, translation, eta = moved(rotation, translation, eta, step)
        if float(np.linalg.norm(step[:3]) + np.linalg.norm(step[3:6])) < tolerance:
            break
    else:
        # No step below the absolute tolerance: noise-free data under a wide prior, where along the moves of X that every
        # capture's error undoes only the prior and the second-order terms Gauss-Newton drops hold the fit, so it creeps or
        # bounces. Levenberg-Marquardt (MINPACK) from the start finishes it, with its relative stopping tests.
        rotation0, translation0 = x[:3, :3].copy(), x[:3, 3].copy()

        def state(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            eta = np.zeros((n_cap, 7))
            eta[:, free] = p[6:].reshape(n_cap, d)
            return matrix_from_rotvec(p[:3]) @ rotation0, translation0 + p[3:6], eta

        def jacobian(p: np.ndarray) -> np.ndarray:  # of the whitened residuals -b: the linearised system's a
            a = linearised(*state(p))[0]
            a[:, :3] = a[:, :3] @ _left_jacobian(p[:3])  # d/dp of exp(p) R0 from the left-step columns
            return a

        from scipy.optimize import least_squares  # only this fallback needs scipy.optimize; ``import calib`` stays light

        solution = least_squares(lambda p: -whitened(*state(p))[1], np.zeros(6 + d * n_cap), jac=jacobian, method="lm", x_scale="jac",
                                 xtol=_LM_TOLERANCE, ftol=_LM_TOLERANCE, gtol=_LM_TOLERANCE)
        if solution.status <= 0:
            raise RuntimeError(f"fit_with_capture_errors: neither Gauss-Newton ({max_iterations} steps) nor Levenberg-Marquardt converged: {solution.message}")
        rotation, translation, eta = state(solution.x)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, translation
    return out, eta


def calibrate_mounted(
    touched_base: np.ndarray,
    located: list[LocatedVertices | Exception],
    base_from_mount: list[np.ndarray] | np.ndarray,
    *,
    target: Target,
    options: SolveOptions = SolveOptions(),
    names: list[str] | None = None,
    max_excluded_captures: int | None = None,
) -> MountCalibration:
    """Fit one ``mount_from_camera`` to K captures of the unmoved target taken at known joints.

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot ``base`` frame
        The touched vertices; row k is vertex ``options.vertex_ids[k]`` (default: vertices 1..V in touch order).
    located : list of K LocatedVertices or exceptions
        Each capture's :func:`calib.locate_vertices` result (``vertices_camera`` in metres, camera optical frame,
        x right, y down, z forward), or the ``CalibrationError`` locating it raised (the capture is then excluded
        with that reason).
    base_from_mount : (K, 4, 4) float array, metres
        The mount link's pose in ``base`` at each capture's joints (the arm's forward kinematics).
    target : Target
        The target's geometry.
    options : SolveOptions
        As for :func:`calib.calibrate_located`; ``capture_prior`` is the camera's per-capture error (its variance is
        divided by the number of captures used), ``outlier_k`` and ``outlier_floor_m`` also set the bad-capture limit.
    names : list of K str, optional
        How messages name the captures (default ``capture 1`` ...).
    max_excluded_captures : int, optional
        Most captures excluded as bad (default: K - 2, keeping two that agree).

    Returns
    -------
    MountCalibration
        ``mount_from_camera`` (4, 4), metres, and ``base_from_camera`` at the first used capture, with the per-capture
        results, the touches' residuals, exclusions, the captures' spread and the uncertainty.

    Raises
    ------
    InputError
        Bad touched points or mismatched inputs.
    CalibrationError
        No capture usable, too many bad touches or captures, two captures that disagree (no third to decide), or
        fewer than ``min_vertices`` touches left.
    """
    t0 = time.perf_counter()
    touched, declared = check_touched(touched_base, target, options)
    poses = [check_rigid(m, f"base_from_mount of capture {k + 1}") for k, m in enumerate(np.asarray(base_from_mount, float))]
    n_cap = len(located)
    if n_cap == 0:
        raise InputError("no captures given; a calibration needs at least one")
    if len(poses) != n_cap:
        raise InputError(f"{n_cap} captures but {len(poses)} mount poses; expected one base_from_mount per capture")
    names = [f"capture {k + 1}" for k in range(n_cap)] if names is None else list(names)
    if len(names) != n_cap:
        raise InputError(f"{n_cap} captures but {len(names)} names")
    max_excluded_captures = max(n_cap - 2, 0) if max_excluded_captures is None else max_excluded_captures
    stacked_fit = resolved_stacked_fit(options)
    solve = replace(options, vertex_ids=tuple(int(i) for i in declared))
    # Each cloud's scale against the target, corrected first with fit_scale (the captures' own fits and the stacked pairs then agree).
    located = [loc if isinstance(loc, Exception) else checked_scale(loc, target, trueness=stated_trueness(options), fit_scale=options.fit_scale) for loc in located]

    # Each capture's own calibration: its own estimate, and the judge of whether its cloud holds the target at all.
    own: list[Calibration | None] = []
    reasons = [""] * n_cap
    for k, loc in enumerate(located):
        if isinstance(loc, Exception):
            if not isinstance(loc, CalibrationError):
                raise TypeError(f"located[{k}] is a {type(loc).__name__}; only a CalibrationError may stand for a capture that failed") from loc
            own.append(None)
            reasons[k] = f"its cloud gave no calibration: {loc}"
            continue
        try:
            own.append(calibrate_located(touched, loc, target=target, options=solve))
        except CalibrationError as exc:
            own.append(None)
            reasons[k] = f"its cloud gave no calibration: {exc}"
    if all(c is None for c in own):
        raise CalibrationError("no capture gave a calibration: " + "; ".join(f"{names[k]}: {reasons[k]}" for k in range(n_cap)))

    assignment = assign_vertices(touched, declared, target)
    excluded: list[tuple[int, int, str, float]] = [
        (r, int(declared[r - 1]), f"no vertex of the target within {ASSIGN_TOL_M * 1e3:.0f} mm of it under the pose that fits the other touches", float("nan"))
        for r in assignment.unexplained]
    if len(excluded) > options.max_excluded:
        raise CalibrationError(f"too many touches disagree with the target's geometry: rows {', '.join(str(e[0]) for e in excluded)}, more than --max-excluded {options.max_excluded}")

    # The stacked pairs of every capture that gave a calibration.
    cap_idx, rows, v_cam, t_mount = [], [], [], []
    for k, cal in enumerate(own):
        if cal is None:
            continue
        vertices = located[k].vertices_camera
        mount_from_base = invert_transform(poses[k])
        for r, vid in enumerate(assignment.vertex_of_row, start=1):
            if vid == 0 or not np.isfinite(vertices[vid - 1, 0]):
                continue
            cap_idx.append(k)
            rows.append(r)
            v_cam.append(vertices[vid - 1])
            t_mount.append(apply_transform(mount_from_base, touched[r - 1:r])[0])
    pairs = _Pairs(np.array(cap_idx, int), np.array(rows, int), np.array(v_cam, float).reshape(-1, 3), np.array(t_mount, float).reshape(-1, 3))

    floor = min(options.min_vertices, target.n_vertices)  # a target with fewer vertices than the minimum: all of them

    def refuse_if_too_few() -> None:
        n = len(np.unique(pairs.row))
        if n < floor:
            raise CalibrationError(f"only {n} touched vertices remain for the fit, fewer than the minimum of {floor}"
                                   + (": excluded touches " + ", ".join(f"vertex {e[1]} (row {e[0]})" for e in excluded) if excluded else ""))

    refuse_if_too_few()
    # Bad touches: leave each touch out of every capture at once.
    while True:
        labels = np.unique(pairs.row)
        loo = _leave_one_out(pairs, pairs.row, labels)
        worst, threshold = next_bad_touch(loo, assignment.vertex_of_row[labels - 1], labels, n_excluded=len(excluded), options=options, against="the clouds")
        if worst is None:
            break
        row = int(labels[worst])
        excluded.append((row, int(assignment.vertex_of_row[row - 1]), f"leave-one-out residual over the captures {loo[worst] * 1e3:.3f} mm > {threshold * 1e3:.3f} mm (a slipped tip or a wrong corner?)", float(loo[worst])))
        pairs = pairs.take(pairs.row != row)
        refuse_if_too_few()

    # Bad captures. Each capture's own estimate (its pairs alone) maps the target's region; a capture is bad when even its
    # nearest other capture maps it far off: with K >= 3 the good ones agree with one another, a bad one with none. The yardstick
    # is the captures' own typical nearest distance (the camera's per-capture error, which their residuals cannot show), the
    # datasheet prior's expectation of it, and the bad-touch floor, whichever is largest.
    used = sorted(set(pairs.capture.tolist()))
    region_camera = pairs.take(pairs.capture == used[0]).vertex_camera  # the target's vertices, in a camera frame at a capture pose
    decision = capture_prior_for([located[k] for k in used], options, depth_m=float(np.mean(region_camera[:, 2])))
    prior_term = options.outlier_k * _prior_deviation_m(decision.prior, region_camera)
    capture_threshold = float("nan")
    warnings: list[str] = []
    own_fit: dict[int, np.ndarray] = {}
    while len(used) >= 2:
        own_fit = {k: pairs.take(pairs.capture == k).fit() for k in used}
        distance = np.zeros((len(used), len(used)))
        for i, ki in enumerate(used):
            for j, kj in enumerate(used[:i]):
                distance[i, j] = distance[j, i] = _rms(np.linalg.norm(apply_transform(own_fit[ki], region_camera) - apply_transform(own_fit[kj], region_camera), axis=1))
        nearest = np.where(np.eye(len(used), dtype=bool), np.inf, distance).min(axis=1)
        if len(used) == 2:
            own_rms = max(_rms(pairs.take(pairs.capture == k).residual_norms(own_fit[k])) for k in used)
            capture_threshold = max(options.outlier_floor_m, prior_term, options.outlier_k * own_rms)
            if nearest[0] > capture_threshold:
                warnings.append(f"the two captures' own estimates map the target {nearest[0] * 1e3:.3f} mm apart, more than {capture_threshold * 1e3:.3f} mm "
                                "(their residuals and the camera's stated per-capture error explain): the camera's per-capture error is larger than stated, "
                                "or one capture's joints are wrong; a third capture would tell which")
            break
        capture_threshold = max(options.outlier_floor_m, prior_term, options.outlier_k * float(np.median(nearest)))
        worst = int(np.argmax(nearest))
        if nearest[worst] <= capture_threshold:
            break
        n_bad = sum(1 for r in reasons if r.startswith(POSE_DISAGREES))
        if n_bad >= max_excluded_captures:
            raise CalibrationError(f"too many captures disagree with the others: {names[used[worst]]}'s own estimate maps the target {nearest[worst] * 1e3:.2f} mm from "
                                   f"the nearest other capture's (limit {capture_threshold * 1e3:.2f} mm) after {n_bad} exclusion(s); check the joints recorded with each cloud and the mount link")
        k_bad = used[worst]
        reasons[k_bad] = (f"{POSE_DISAGREES}: its own estimate maps the target {nearest[worst] * 1e3:.3f} mm from the nearest other "
                          f"capture's, > {capture_threshold * 1e3:.3f} mm (wrong joints recorded, or the target moved?)")
        pairs = pairs.take(pairs.capture != k_bad)
        used.remove(k_bad)
        refuse_if_too_few()
    labels = np.array(used)
    loco_of = dict(zip(used, _leave_one_out(pairs, pairs.capture, labels).tolist())) if len(used) >= 2 else {}

    mount_from_camera = pairs.fit()
    reference = used[0]
    working_distance = (float(np.mean(pairs.take(pairs.capture == reference).vertex_camera[:, 2])) if options.working_distance_m is None
                        else float(options.working_distance_m))
    work_camera = np.array([0.0, 0.0, working_distance])
    final_rows = np.unique(pairs.row)
    own_residual_m2 = _own_residual_m2([own[k] for k in used])  # the used captures' own fits' noise at the working point
    if stacked_fit == "gls" and len(used) >= 2:
        # Each capture's own camera error, estimated under the per-capture prior (widened as the uncertainty's is), with the point
        # noise of the captures' own fits, whose residuals hold no per-capture error (a capture's rigid error is a move of its fit).
        touches_camera = apply_transform(invert_transform(poses[reference] @ mount_from_camera), touched[final_rows - 1])
        prior_fit, _, _ = _widened_prior(decision, _spread_sd_m([own_fit[k] for k in used], work_camera), len(used), work_camera, touches_camera.mean(axis=0),
                                         own_residual_m2=own_residual_m2)
        if not prior_fit.is_zero:
            rss_k = np.array([float(np.sum(pairs.take(pairs.capture == k).residual_norms(own_fit[k]) ** 2)) for k in used])
            dof_k = np.array([3 * int(np.sum(pairs.capture == k)) - 6 for k in used], float)
            rss, dof = float(rss_k.sum()), float(dof_k.sum())
            sigma_within = max(float(np.sqrt(rss / dof)) if dof > 0 else 0.0, _SIGMA_FLOOR_M)
            # Each capture weighted by its own measured noise: its own fit's residuals, shrunk towards the pooled sigma by
            # CAPTURE_SIGMA_SHRINK_DOF degrees of freedom (one capture's 20-40 are few). A poor view (a wall-filled scan whose
            # table is small) then counts for less than a good one.
            sigma_k = np.maximum(np.sqrt((rss_k + CAPTURE_SIGMA_SHRINK_DOF * sigma_within**2) / (np.maximum(dof_k, 0.0) + CAPTURE_SIGMA_SHRINK_DOF)),
                                 _SIGMA_FLOOR_M)
            mount_from_camera, _ = fit_with_capture_errors(pairs.vertex_camera, pairs.touched_mount, pairs.capture, prior_fit, sigma_k, start=mount_from_camera)
    base_from_camera = poses[reference] @ mount_from_camera

    results = []
    for k in range(n_cap):
        mine = pairs.take(pairs.capture == k)
        own_mount = own_fit.get(k, None if own[k] is None else invert_transform(poses[k]) @ own[k].base_from_camera)
        if len(used) == 1 and k in used:
            own_mount = mine.fit()
        if k not in used:
            results.append(CaptureResult(names[k], poses[k], False, reasons[k], own[k], own_mount, loco_rms_m=loco_of.get(k, float("nan"))))
            continue
        residuals = apply_transform(poses[k], mine.touched_mount) - apply_transform(poses[k] @ mount_from_camera, mine.vertex_camera)
        dev_rot = rotation_angle_rad((invert_transform(mount_from_camera) @ own_mount)[:3, :3])
        dev_work = float(np.linalg.norm(apply_transform(own_mount, work_camera[None])[0] - apply_transform(mount_from_camera, work_camera[None])[0]))
        ids = assignment.vertex_of_row[mine.row - 1]
        results.append(CaptureResult(names[k], poses[k], True, "", own[k], own_mount, ids, residuals, loco_of.get(k, float("nan")), dev_rot, dev_work))

    # The captures' spread: the empirical per-capture error.
    used_results = [results[k] for k in used]
    spread = {"captures": len(used), "rotation_rms_rad": float("nan"), "working_point_rms_m": float("nan"), "working_point_sd_m": float("nan"),
              "working_point_se_m": float("nan")}
    if len(used) >= 2:
        sd = _spread_sd_m([r.mount_from_camera_own for r in used_results], work_camera)
        spread.update(rotation_rms_rad=_rms(np.array([r.deviation_rotation_rad for r in used_results])),
                      working_point_rms_m=_rms(np.array([r.deviation_working_point_m for r in used_results])),
                      working_point_sd_m=sd, working_point_se_m=sd / np.sqrt(len(used)))

    # Touch-level summaries and the uncertainty at the reference pose.
    touch_rms = np.array([_rms(pairs.take(pairs.row == r).residual_norms(mount_from_camera)) for r in final_rows])
    touch_loo = _leave_one_out(pairs, pairs.row, final_rows) if len(final_rows) > 3 else np.full(len(final_rows), np.nan)
    residual_all = pairs.touched_mount - apply_transform(mount_from_camera, pairs.vertex_camera)
    dof = 3 * len(pairs.row) - 6
    sigma2 = float(np.sum(residual_all**2) / dof) if dof > 0 else float("nan")
    ref_camera_from_mount = invert_transform(mount_from_camera)
    # The distinct touches, as the reference camera would see them: the touched point in the reference camera frame.
    distinct_camera = np.array([apply_transform(ref_camera_from_mount @ invert_transform(poses[reference]), touched[r - 1:r])[0] for r in final_rows])
    k_used = len(used)
    # The per-capture prior, widened by the clouds' noise (capture_prior_for) and, with two or more captures, by their spread:
    # the captures' own estimates scatter at the working point by the per-capture error itself (the touches are common to all).
    arm_sigma_m, arm_estimate_m = options.robot_accuracy_sigma_m, _arm_error_from_spread(decision, spread["working_point_sd_m"], k_used, work_camera,
                                                                                           distinct_camera.mean(axis=0), own_residual_m2)
    # An arm stated exact (0) leaves the spread to the camera, as a user who knows the arm's error says; else a spread beyond
    # the camera's prior and the stated arm is the arm's (the larger share of the bound: the touches are common to every capture).
    arm_worse = bool(options.robot_accuracy_sigma_m > 0 and np.isfinite(arm_estimate_m) and arm_estimate_m > options.robot_accuracy_sigma_m)
    # The spread is the arm's when it is beyond what the stated arm and the camera's prior explain together, else the camera's.
    per_capture, inflation, why = _widened_prior(decision, spread["working_point_sd_m"], k_used, work_camera, distinct_camera.mean(axis=0),
                                                 arm_sigma_m=arm_estimate_m if arm_worse else options.robot_accuracy_sigma_m)
    if arm_worse:
        # The arm errs differently at each capture pose, so its error shows in the captures' spread as the camera's per-capture
        # error does: what the datasheet prior does not explain, if the camera is as stated, is the arm's.
        warnings.append(f"the {k_used} captures spread {spread['working_point_sd_m'] * 1e3:.3f} mm (sd) at the working point, more than the camera's "
                        f"datasheet prior explains: if the camera is as stated, the arm errs by about {arm_estimate_m * 1e3:.3f} mm per axis, more than the "
                        f"{options.robot_accuracy_sigma_m * 1e3:.3g} mm stated ({options.robot_accuracy_source}); the bound takes {arm_estimate_m * 1e3:.3f} mm. "
                        "Check the arm's kinematic calibration, or state its accuracy with --robot-accuracy-mm")
        why.append(f"the arm's absolute accuracy is taken as {arm_estimate_m * 1e3:.3f} mm per axis, as the captures' spread shows it, above the "
                   f"{options.robot_accuracy_sigma_m * 1e3:.3g} mm stated")
        arm_sigma_m = arm_estimate_m
    prior = per_capture.scaled(1.0 / np.sqrt(k_used)).with_scale_floor(decision.measured_scale_sigma)  # a measured scale drift is common to every capture
    assumptions = decision.assumptions + (f"the camera's per-capture errors are independent between captures: averaged over the {k_used} used, "
                                          "their variance divided by it (an error common to every capture, a slow drift, is not averaged)",)
    # The model estimator's per-capture fit errors, independent between captures: their mean's covariance (camera frame).
    fits = [located[k].camera_from_target_covariance for k in used]
    cov_fit = None if any(c is None for c in fits) else np.sum(fits, axis=0) / k_used**2
    uncertainty = estimate_uncertainty(base_from_camera, distinct_camera, None, working_distance_m=working_distance, prior=prior, cov_fit_twist_camera=cov_fit,
                                       sigma_m=float(np.sqrt(sigma2)), dof=3 * len(final_rows) - 6, prior_stated=decision.stated, inflation=inflation,
                                       inflation_reasons=tuple(why), assumptions=assumptions, noise_ratio=decision.noise_ratio,
                                       robot_accuracy_sigma_m=arm_sigma_m, scale_checks=decision.scale_checks, robot_accuracy_estimated_m=arm_estimate_m,
                                       scale_bias=decision.scale_bias, noise_ratio_limit=noise_ratio_limit(options))
    return MountCalibration(
        mount_from_camera=mount_from_camera, base_from_camera=base_from_camera, reference=reference, captures=tuple(results),
        touch_rows=final_rows, touch_vertex_ids=assignment.vertex_of_row[final_rows - 1], touch_rms_m=touch_rms, touch_loo_m=touch_loo,
        excluded=tuple(excluded), outlier_threshold_m=threshold, capture_threshold_m=capture_threshold, spread=spread, uncertainty=uncertainty,
        working_distance_m=working_distance, assignment=assignment, timings_s={"fit_s": time.perf_counter() - t0}, warnings=tuple(warnings),
        stacked_fit=stacked_fit,
    )


