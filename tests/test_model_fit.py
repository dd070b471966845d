"""The model-based pose fit and the Cramér-Rao bounds of the calibration chain, checked against Monte Carlo.

Scenario: the three-cube target 0.8 m in front of the camera (camera optical frame: x right, y down,
z forward), seen on five faces (A_x, A_y, A_top, B_top, B_x) sampled uniformly on the solid's exposed surface,
with Gaussian noise along each face's normal of a different sigma per face. The bounds are checked by
simulation before anything trusts them: the empirical covariance of the fit's twist error against
``crlb_camera_from_target``, of Kabsch on noisy touches against ``crlb_touch``, and of a work point mapped by
the composed ``base_from_camera`` against ``point_covariance(compose_base_from_camera_covariance(...))``.

How the tolerances are derived (M independent trials, twist errors xi_m ~ N(0, Sigma) if the bound is right):

- mean Mahalanobis ``mean xi^T Sigma^-1 xi`` is ``chi2(d M) / M`` (d = 6, or 3 at a point): its two-sided 99.9 %
  interval is the band; a wrong Sigma by 10 % in every direction already leaves it at M = 400.
- the trace ratio ``tr(S_block) / tr(Sigma_block)`` of a block (rotation rad^2, translation m^2, or the 3x3 point
  covariance) has standard deviation ``sqrt(2 tr(Sigma_b^2) / M) / tr(Sigma_b)`` (S the second moment about the
  known zero mean); the tolerance is 4 of those.
- the fit is not exactly the ideal estimator: its face weights come from estimated sigmas and Huber discounts
  the 0.3 % of points beyond 3 sigma. Measured at M = 3000 this costs about 1 % of variance (mean Mahalanobis
  6.05), well inside the bands above, which are 9 % wide at M = 400.
Every random draw comes from a seeded ``numpy.random.default_rng``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import calib
from calib import DegenerateGeometryError, InputError, apply_transform, invert_transform, rigid_transform_kabsch, transform_from_rt
from calib.solve import (
    compose_base_from_camera_covariance,
    crlb_camera_from_target,
    crlb_touch,
    face_fisher,
    fit_target_pose,
    point_covariance,
    transform_from_twist,
    twist_from_transform,
)

TARGET = calib.load_target()
#: Noise-free data: the fit must land on the truth to float64 rounding (metre-scale coordinates, ~1e-15 m).
ATOL_EXACT_M = 1e-9
ATOL_EXACT_RAD = 1e-9
#: face_fisher's N, c, S formula against the per-point sum: two float64 evaluations of the same sum.
RTOL_FISHER = 1e-9
#: Probability outside the Monte Carlo bands (two-sided).
ALPHA = 1e-3
#: Standard deviations allowed for a trace ratio.
TRACE_SDS = 4.0
#: Monte Carlo trials of the camera fit (each ~8 ms; 1000 give the chain test, where the camera is half the error, a 7 % band) and of the touches (Kabsch, ~0.1 ms).
M_CAMERA = 1000
M_TOUCH = 4000

FACE_NAMES = ("A_x", "A_y", "A_top", "B_top", "B_x")
FACE_CUBES = ("A", "A", "A", "B", "B")
FACE_SIGMA_M = np.array([0.2, 0.35, 0.5, 0.8, 1.2]) * 1e-3
POINTS_PER_FACE = 400
TOUCH_SIGMA_M = 0.1e-3
#: base_from_target: the target on the table, turned 30 degrees about base z.
BASE_FROM_TARGET = transform_from_rt(
    np.array([[math.cos(0.5236), -math.sin(0.5236), 0.0], [math.sin(0.5236), math.cos(0.5236), 0.0], [0.0, 0.0, 1.0]]),
    np.array([0.9, -0.1, 0.02]),
)
#: A work point 0.8 m in front of the camera, camera optical frame.
WORK_POINT_CAMERA = np.array([0.02, -0.02, 0.8])


def camera_looking_at(eye_target: np.ndarray, centre_target: np.ndarray) -> np.ndarray:
    """``camera_from_target`` of a camera at ``eye_target`` looking at ``centre_target`` (optical frame RDF, target z up)."""
    z = centre_target - eye_target
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)  # points down in the image: target z is up
    return invert_transform(transform_from_rt(np.column_stack([x, y, z]), eye_target))


CENTRE_TARGET = np.array([0.03, 0.03, 0.06])
_VIEW = np.array([0.6, 0.5, 0.62]) / np.linalg.norm([0.6, 0.5, 0.62])
CAMERA_FROM_TARGET = camera_looking_at(CENTRE_TARGET + 0.8 * _VIEW, CENTRE_TARGET)


def sample_face_target(face: int, cube_name: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform on the exposed part of a cube's face (target frame, metres): on the solid, not covered."""
    normal = TARGET.face_normals[face]
    cube = next(c for c in TARGET.cubes if c.name == cube_name)
    axis = int(np.argmax(np.abs(normal)))
    out = np.zeros((0, 3))
    while len(out) < n:
        p = np.asarray(cube.min_corner_m) + rng.uniform(0.0, cube.edge_m, (4 * n, 3))
        p[:, axis] = TARGET.face_offsets_m[face] / normal[axis]
        exposed = TARGET.contains(p, tol_m=1e-9) & ~TARGET.contains(p + 1e-6 * normal, tol_m=0.0)
        out = np.concatenate([out, p[exposed]])
    return out[:n]


def make_design(n_per_face: int = POINTS_PER_FACE, seed: int = 11) -> dict:
    """The noise-free points of the five faces (camera frame), their camera normals and inlier index lists."""
    rng = np.random.default_rng(seed)
    ids = [TARGET.face_index(name) for name in FACE_NAMES]
    points_camera = [apply_transform(CAMERA_FROM_TARGET, sample_face_target(f, c, n_per_face, rng)) for f, c in zip(ids, FACE_CUBES)]
    normals_camera = [CAMERA_FROM_TARGET[:3, :3] @ TARGET.face_normals[f] for f in ids]
    for p, n in zip(points_camera, normals_camera):
        assert n @ p.mean(axis=0) < 0, "a sampled face turns away from the camera"
    ends = np.cumsum([len(p) for p in points_camera])
    faces = [(f, np.arange(e - len(p), e)) for f, p, e in zip(ids, points_camera, ends)]
    return {"ids": ids, "points": points_camera, "normals": normals_camera, "faces": faces}


def noisy_cloud(design: dict, sigmas_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The design's points, each moved along its face's normal by N(0, sigma_f^2), stacked in face order."""
    return np.concatenate([p + rng.normal(0.0, s, (len(p), 1)) * n for p, n, s in zip(design["points"], design["normals"], sigmas_m)])


def perturbed(camera_from_target: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A starting pose off by ~0.6 degrees and ~3 mm per axis (a left twist in the camera frame)."""
    return transform_from_twist(np.concatenate([rng.normal(0.0, 0.01, 3), rng.normal(0.0, 0.003, 3)])) @ camera_from_target


def mahalanobis(errors: np.ndarray, cov: np.ndarray) -> np.ndarray:
    z = np.linalg.solve(np.linalg.cholesky(cov), errors.T).T
    return np.einsum("ij,ij->i", z, z)


def chi2_band(dim: int, m: int) -> tuple[float, float]:
    """Two-sided 1 - ALPHA interval of the mean of m chi-square(dim) draws."""
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], dim * m) / m
    return float(lo), float(hi)


def trace_ratio_and_tolerance(errors: np.ndarray, cov: np.ndarray) -> tuple[float, float]:
    """tr(S)/tr(cov) with S the second moment of the errors, and TRACE_SDS of its standard deviations."""
    m = len(errors)
    ratio = float(np.einsum("ij,ij->", errors, errors) / m / np.trace(cov))
    sd = math.sqrt(2.0 * np.trace(cov @ cov) / m) / np.trace(cov)
    return ratio, TRACE_SDS * sd


@pytest.fixture(scope="module")
def design() -> dict:
    return make_design()


@pytest.fixture(scope="module")
def camera_mc(design: dict) -> dict:
    """M_CAMERA noisy captures fitted from perturbed starts: twist errors, estimates and fitted covariances."""
    rng = np.random.default_rng(20240601)
    errors, estimates, covariances, converged = [], [], [], []
    for _ in range(M_CAMERA):
        cloud = noisy_cloud(design, FACE_SIGMA_M, rng)
        fit = fit_target_pose(cloud, design["faces"], TARGET, perturbed(CAMERA_FROM_TARGET, rng))
        converged.append(fit.converged)
        estimates.append(fit.camera_from_target)
        covariances.append(fit.covariance_twist)
        errors.append(twist_from_transform(fit.camera_from_target @ invert_transform(CAMERA_FROM_TARGET)))
    bound = crlb_camera_from_target(list(zip(design["points"], design["normals"], FACE_SIGMA_M)))
    return {"errors": np.array(errors), "estimates": estimates, "covariances": np.array(covariances),
            "converged": np.array(converged), "bound": bound}


# --- Kernels ---------------------------------------------------------------------------------------------------


def test_twist_exp_and_log_round_trip() -> None:
    rng = np.random.default_rng(1)
    for scale in (1e-9, 1e-3, 0.5, 2.5):
        xi = np.concatenate([rng.normal(0.0, scale, 3), rng.normal(0.0, 0.3, 3)])
        xi[:3] *= min(1.0, 3.0 / np.linalg.norm(xi[:3]))  # keep |omega| < pi, where the log is unique
        assert np.allclose(twist_from_transform(transform_from_twist(xi)), xi, rtol=0, atol=1e-12)


def test_residual_jacobian_matches_finite_differences(design: dict) -> None:
    """dr/dxi = -[(p x n)^T, n^T] under camera_from_target <- exp(xi) camera_from_target, checked numerically.

    This is the derivation face_fisher and the fit rest on. Central differences of a function that is linear
    to O(h^2): step 1e-6 gives errors ~1e-12 relative to the O(1) entries; tolerance 1e-8.
    """
    face, normal_target, offset = design["ids"][0], TARGET.face_normals[design["ids"][0]], TARGET.face_offsets_m[design["ids"][0]]
    p = design["points"][0][:20]
    n = design["normals"][0]
    assert np.allclose(n, CAMERA_FROM_TARGET[:3, :3] @ TARGET.face_normals[face])

    def residual(xi: np.ndarray) -> np.ndarray:
        pose = transform_from_twist(xi) @ CAMERA_FROM_TARGET
        return (p - pose[:3, 3]) @ pose[:3, :3] @ normal_target - offset

    h = 1e-6
    numeric = np.column_stack([(residual(h * e) - residual(-h * e)) / (2 * h) for e in np.eye(6)])
    analytic = -np.hstack([np.cross(p, n), np.broadcast_to(n, p.shape)])
    assert np.allclose(numeric, analytic, rtol=0, atol=1e-8)


def test_face_fisher_formula_equals_the_per_point_sum(design: dict) -> None:
    for p, n, s in zip(design["points"], design["normals"], FACE_SIGMA_M):
        formula = face_fisher(p, n, float(s))
        per_point = face_fisher(p, n, np.full(len(p), s))
        assert np.linalg.norm(formula - per_point) <= RTOL_FISHER * np.linalg.norm(per_point)
    # Per-point sigmas weight each point: doubling one half's sigma gives the two halves' sum.
    p, n = design["points"][0], design["normals"][0]
    half = len(p) // 2
    mixed = face_fisher(p, n, np.r_[np.full(half, 1e-3), np.full(len(p) - half, 2e-3)])
    assert np.allclose(mixed, face_fisher(p[:half], n, 1e-3) + face_fisher(p[half:], n, 2e-3), rtol=1e-9, atol=0)


# --- The fit ---------------------------------------------------------------------------------------------------


def test_noise_free_fit_recovers_the_pose_exactly() -> None:
    """20 000 points per face (10^5 in all): the vectorised fit lands on the truth to rounding."""
    big = make_design(n_per_face=20_000, seed=5)
    cloud = np.concatenate(big["points"])
    start = transform_from_twist(np.array([0.03, -0.02, 0.025, 0.006, -0.004, 0.008])) @ CAMERA_FROM_TARGET
    fit = fit_target_pose(cloud, big["faces"], TARGET, start)
    xi = twist_from_transform(fit.camera_from_target @ invert_transform(CAMERA_FROM_TARGET))
    assert fit.converged and fit.iterations < 20
    assert np.max(np.abs(xi[:3])) < ATOL_EXACT_RAD and np.max(np.abs(xi[3:])) < ATOL_EXACT_M
    assert fit.rms_m < ATOL_EXACT_M
    assert fit.face_points == {f: 20_000 for f in big["ids"]}
    assert set(fit.face_sigma_m) == set(big["ids"])


def test_camera_fit_attains_the_cramer_rao_bound(camera_mc: dict) -> None:
    errors, bound = camera_mc["errors"], camera_mc["bound"]
    assert camera_mc["converged"].all()
    mean_maha = float(mahalanobis(errors, bound).mean())
    lo, hi = chi2_band(6, M_CAMERA)
    rot_ratio, rot_tol = trace_ratio_and_tolerance(errors[:, :3], bound[:3, :3])
    trans_ratio, trans_tol = trace_ratio_and_tolerance(errors[:, 3:], bound[3:, 3:])
    print(f"\ncamera fit, M={M_CAMERA}: mean Mahalanobis {mean_maha:.3f} (band {lo:.3f}..{hi:.3f}); "
          f"trace ratio rotation {rot_ratio:.3f} +- {rot_tol:.3f}, translation {trans_ratio:.3f} +- {trans_tol:.3f}")
    assert lo <= mean_maha <= hi
    assert abs(rot_ratio - 1.0) <= rot_tol
    assert abs(trans_ratio - 1.0) <= trans_tol
    # Power: the bound with one sigma for every face (their RMS) must be rejected by the same test.
    pooled = float(np.sqrt(np.mean(FACE_SIGMA_M**2)))
    design = make_design()
    wrong = crlb_camera_from_target([(p, n, pooled) for p, n in zip(design["points"], design["normals"])])
    wrong_maha = float(mahalanobis(errors, wrong).mean())
    print(f"  the same errors against the bound with one pooled sigma: mean Mahalanobis {wrong_maha:.3f}")
    assert not lo <= wrong_maha <= hi


def test_fitted_covariance_agrees_with_the_bound(camera_mc: dict) -> None:
    """The fit's own covariance (estimated sigmas) matches the bound (true sigmas).

    Per trial, tr(bound^-1 cov)/6 scatters by ~6.4 % (each face's MAD sigma has a relative sd ~1.17/sqrt(n),
    doubled for a variance, averaged over 5 faces); over 400 trials its mean scatters by 0.3 %. MAD's
    finite-sample bias and the 6 fitted parameters lower it by ~1 % (measured 0.992 at M = 3000).
    Tolerance 3 %, and 5 % for each eigenvalue of the mean whitened covariance.
    """
    bound = camera_mc["bound"]
    chol = np.linalg.cholesky(bound)
    whitened = np.array([np.linalg.solve(chol, np.linalg.solve(chol, c).T) for c in camera_mc["covariances"]])
    ratio = float(np.mean(np.trace(whitened, axis1=1, axis2=2)) / 6.0)
    eigs = np.linalg.eigvalsh(whitened.mean(axis=0))
    print(f"\nfit covariance / bound: mean trace ratio {ratio:.4f}, eigenvalues {np.round(eigs, 4)}")
    assert abs(ratio - 1.0) <= 0.03
    assert np.all(np.abs(eigs - 1.0) <= 0.05)


def test_huber_fit_resists_gross_outliers_where_least_squares_does_not(design: dict) -> None:
    """5 % of face A_x's points 5-20 mm off the face (something in front of it).

    Huber's influence is bounded: with a fraction eps of outliers at k sigma or more, a face's offset moves by at
    most b = eps k sigma / ((1 - eps)(2 Phi(k) - 1)), and a residual shift b on face f moves the pose by at
    most ||b||_Sigma^-1 = b sqrt(n_f) / sigma_f in Mahalanobis norm. So the error stays within
    (sqrt(chi2_6(0.999)) + b sqrt(n_f) / sigma_f)^2. Least squares moves the offset by eps * mean(outlier),
    ~0.6 mm = 60 sigma of the offset, and must break the same bound.
    """
    rng = np.random.default_rng(77)
    cloud = noisy_cloud(design, FACE_SIGMA_M, rng)
    rows = design["faces"][0][1]
    n_f = len(rows)
    bad = rng.choice(rows, size=n_f // 20, replace=False)
    cloud[bad] += rng.uniform(5e-3, 20e-3, (len(bad), 1)) * design["normals"][0]
    bound = crlb_camera_from_target(list(zip(design["points"], design["normals"], FACE_SIGMA_M)))
    start = perturbed(CAMERA_FROM_TARGET, rng)
    huber = fit_target_pose(cloud, design["faces"], TARGET, start, huber_k=3.0)
    plain = fit_target_pose(cloud, design["faces"], TARGET, start, huber_k=math.inf)
    eps, k = len(bad) / n_f, 3.0
    sigma_hat = huber.face_sigma_m[design["ids"][0]]
    b = eps * k * sigma_hat / ((1 - eps) * (2 * stats.norm.cdf(k) - 1))
    limit = (math.sqrt(stats.chi2.ppf(1 - ALPHA, 6)) + b * math.sqrt(n_f) / FACE_SIGMA_M[0]) ** 2
    maha = {}
    for name, fit in (("huber", huber), ("least squares", plain)):
        xi = twist_from_transform(fit.camera_from_target @ invert_transform(CAMERA_FROM_TARGET))
        maha[name] = float(mahalanobis(xi[None], bound)[0])
    print(f"\noutliers: Mahalanobis error Huber {maha['huber']:.1f}, least squares {maha['least squares']:.1f}, "
          f"bound {limit:.1f} (b = {b * 1e3:.3f} mm)")
    assert huber.converged and plain.converged
    assert maha["huber"] <= limit
    assert maha["least squares"] > limit


@pytest.mark.parametrize("names", [("A_x", "A_y"), ("A_x", "B_x", "C_x", "A_top")], ids=["two faces", "parallel faces"])
def test_degenerate_faces_are_refused(design: dict, names: tuple[str, ...]) -> None:
    rng = np.random.default_rng(3)
    chunks = [apply_transform(CAMERA_FROM_TARGET, sample_face_target(TARGET.face_index(n), n[0], 50, rng)) for n in names]
    ends = np.cumsum([len(c) for c in chunks])
    faces = [(TARGET.face_index(n), np.arange(e - len(c), e)) for n, c, e in zip(names, chunks, ends)]
    with pytest.raises(DegenerateGeometryError, match=r"fixes only 5 of the pose's 6 degrees of freedom; expected at least 3 mutually non-parallel faces"):
        fit_target_pose(np.concatenate(chunks), faces, TARGET, CAMERA_FROM_TARGET)
    normals = [CAMERA_FROM_TARGET[:3, :3] @ TARGET.face_normals[TARGET.face_index(n)] for n in names]
    with pytest.raises(DegenerateGeometryError, match="fixes only 5"):
        crlb_camera_from_target([(c, n, 1e-3) for c, n in zip(chunks, normals)])


def test_bad_inputs_are_refused(design: dict) -> None:
    cloud = np.concatenate(design["points"])
    faces = design["faces"]
    with pytest.raises(InputError, match=r"cloud_camera: expected shape \(N, 3\)"):
        fit_target_pose(cloud[:, :2], faces, TARGET, CAMERA_FROM_TARGET)
    with pytest.raises(InputError, match="face index 12; expected an int in 0..11"):
        fit_target_pose(cloud, [(12, faces[0][1])] + faces[1:], TARGET, CAMERA_FROM_TARGET)
    with pytest.raises(InputError, match="appears twice"):
        fit_target_pose(cloud, faces + [faces[0]], TARGET, CAMERA_FROM_TARGET)
    with pytest.raises(InputError, match="expected rows of the 2000-point cloud"):
        fit_target_pose(cloud, [(faces[0][0], faces[0][1] + 5000)] + faces[1:], TARGET, CAMERA_FROM_TARGET)
    with pytest.raises(InputError, match=r"camera_from_target_initial: expected a 4x4 rigid transform \(metres\), got shape \(3, 3\)"):
        fit_target_pose(cloud, faces, TARGET, np.eye(3))
    with pytest.raises(DegenerateGeometryError, match="at least 3 non-collinear"):
        crlb_touch(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), 1e-3)
    with pytest.raises(InputError, match="sigma_m"):
        face_fisher(design["points"][0], design["normals"][0], 0.0)


# --- Touches and the chain ------------------------------------------------------------------------------------


def touch_mc(rng: np.random.Generator, m: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """m noisy touch sets of the 15 vertices, fitted by Kabsch: left twist errors (base frame) and estimates."""
    touched_true = apply_transform(BASE_FROM_TARGET, TARGET.vertices_target)
    errors, estimates = [], []
    for _ in range(m):
        base_from_target = rigid_transform_kabsch(TARGET.vertices_target, touched_true + rng.normal(0.0, TOUCH_SIGMA_M, touched_true.shape))
        estimates.append(base_from_target)
        errors.append(twist_from_transform(base_from_target @ invert_transform(BASE_FROM_TARGET)))
    return np.array(errors), estimates


def test_touch_bound_matches_kabsch() -> None:
    errors, _ = touch_mc(np.random.default_rng(42), M_TOUCH)
    bound = crlb_touch(apply_transform(BASE_FROM_TARGET, TARGET.vertices_target), TOUCH_SIGMA_M)
    mean_maha = float(mahalanobis(errors, bound).mean())
    lo, hi = chi2_band(6, M_TOUCH)
    rot_ratio, rot_tol = trace_ratio_and_tolerance(errors[:, :3], bound[:3, :3])
    trans_ratio, trans_tol = trace_ratio_and_tolerance(errors[:, 3:], bound[3:, 3:])
    print(f"\ntouches, M={M_TOUCH}: mean Mahalanobis {mean_maha:.3f} (band {lo:.3f}..{hi:.3f}); "
          f"trace ratio rotation {rot_ratio:.3f} +- {rot_tol:.3f}, translation {trans_ratio:.3f} +- {trans_tol:.3f}")
    assert lo <= mean_maha <= hi
    assert abs(rot_ratio - 1.0) <= rot_tol
    assert abs(trans_ratio - 1.0) <= trans_tol


def test_chain_bound_at_a_work_point(camera_mc: dict) -> None:
    """base_from_camera = base_from_target @ inv(camera_from_target), each from its own simulated measurement."""
    _, touch_estimates = touch_mc(np.random.default_rng(4242), M_CAMERA)
    base_from_camera = BASE_FROM_TARGET @ invert_transform(CAMERA_FROM_TARGET)
    work_base = apply_transform(base_from_camera, WORK_POINT_CAMERA[None])[0]
    errors = np.array([
        apply_transform(b @ invert_transform(c), WORK_POINT_CAMERA[None])[0] - work_base
        for b, c in zip(touch_estimates, camera_mc["estimates"])
    ])
    cov_touch = crlb_touch(apply_transform(BASE_FROM_TARGET, TARGET.vertices_target), TOUCH_SIGMA_M)
    predicted = point_covariance(compose_base_from_camera_covariance(cov_touch, camera_mc["bound"], base_from_camera), work_base)
    mean_maha = float(mahalanobis(errors, predicted).mean())
    lo, hi = chi2_band(3, M_CAMERA)
    ratio, tol = trace_ratio_and_tolerance(errors, predicted)
    camera_share = np.trace(predicted - point_covariance(cov_touch, work_base)) / np.trace(predicted)
    print(f"\nchain at the work point, M={M_CAMERA}: mean Mahalanobis {mean_maha:.3f} (band {lo:.3f}..{hi:.3f}); "
          f"trace ratio {ratio:.3f} +- {tol:.3f}; RMS {1e3 * math.sqrt(np.trace(predicted)):.3f} mm, camera share {camera_share:.2f}")
    assert lo <= mean_maha <= hi
    assert abs(ratio - 1.0) <= tol
    # Power: the adjoint without its [t]x R block (the camera's rotation error not levered by the camera's
    # position) must be rejected.
    r = base_from_camera[:3, :3]
    no_lever = np.zeros((6, 6))
    no_lever[:3, :3] = no_lever[3:, 3:] = r
    wrong = point_covariance(cov_touch + no_lever @ camera_mc["bound"] @ no_lever.T, work_base)
    wrong_maha = float(mahalanobis(errors, wrong).mean())
    print(f"  against the adjoint without [t]x R: mean Mahalanobis {wrong_maha:.3f}")
    assert not lo <= wrong_maha <= hi
