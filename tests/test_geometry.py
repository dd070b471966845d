"""Property tests of the calibrator's geometry kernels and of the target data.

Kabsch round trips and least-squares optimality, plane intersections, plane
fits, transform inverses and rotation angles, each on seeded random draws
(Hypothesis with ``derandomize=True``, so every run draws the same examples),
and the three-cube target description checked against its own geometry.
Lengths are metres throughout.
"""

from __future__ import annotations

import itertools
import json

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import calib
from calib import (
    DegenerateGeometryError,
    InputError,
    apply_transform,
    fit_plane,
    intersect_planes,
    invert_transform,
    load_target,
    rigid_transform_kabsch,
    rotation_angle_rad,
    transform_from_rt,
)

# Round trips of exact data: float64 rounding on metre-scale coordinates is ~1e-15 m.
ATOL_M = 1e-9
ATOL_ROTATION = 1e-9  # matrix entries, unitless
# Plane fits of exact points: normals and offsets to 1e-12 (the brief's bound).
ATOL_PLANE_NORMAL = 1e-12
ATOL_PLANE_OFFSET_M = 1e-12
# fit_plane reports rms = sqrt(smallest covariance eigenvalue). eigh finds that eigenvalue
# to ~eps * (largest eigenvalue), so an exact plane reports up to ~sqrt(eps) * extent:
# 1.5e-8 * 0.2 m = 3e-9 m. A bound of 1e-8 m is still a thousand times below any real noise.
ATOL_PLANE_RMS_M = 1e-8
# A least-squares optimum may beat another candidate only by rounding.
ATOL_OPTIMALITY_M2 = 1e-15
ATOL_RAD = 1e-12
RTOL_SMALL_ANGLE = 1e-6  # a 1e-9 rad rotation must come back to 1e-15 rad (1e-6 relative)
ATOL_TARGET_M = 1e-12  # the target file's vertices against its own faces
SURFACE_PROBE_M = 1e-6  # step off a vertex to see both the solid and the outside

N_EXAMPLES = 40
SETTINGS = settings(deadline=None, max_examples=N_EXAMPLES, derandomize=True, database=None)

seeds = st.integers(min_value=0, max_value=2**32 - 1)
point_counts = st.integers(min_value=3, max_value=30)
quaternions_xyzw = hnp.arrays(np.float64, 4, elements=st.floats(-1.0, 1.0, allow_nan=False)).filter(lambda q: np.linalg.norm(q) > 0.1)


# ----------------------------------------------------------------- helpers


def random_rigid_transform(rng: np.random.Generator, *, translation_scale_m: float = 1.0) -> np.ndarray:
    """A (4,4) rigid transform: uniform rotation, Gaussian translation."""
    rotation = Rotation.random(random_state=rng).as_matrix()
    return transform_from_rt(rotation, rng.normal(scale=translation_scale_m, size=3))


def random_points(rng: np.random.Generator, n: int, *, spread_m: float = 0.1) -> np.ndarray:
    """(n,3) points around a random centre about 1 m away, not collinear (checked by the caller with assume)."""
    return rng.normal(scale=1.0, size=3) + rng.normal(scale=spread_m, size=(n, 3))


def spread_ratio(points: np.ndarray) -> float:
    """Second over first singular value of the centred points: 0 for collinear points."""
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return float(sv[1] / sv[0])


def sum_squared_residual(target_from_source: np.ndarray, points_source: np.ndarray, points_target: np.ndarray, weights: np.ndarray | None = None) -> float:
    r2 = np.sum((points_target - apply_transform(target_from_source, points_source)) ** 2, axis=1)
    w = np.ones(len(r2)) if weights is None else weights
    return float(w @ r2 / w.sum())


def assert_proper_rotation(rotation: np.ndarray) -> None:
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=ATOL_ROTATION)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=ATOL_ROTATION)


def in_plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2,3) orthonormal vectors perpendicular to a unit normal."""
    _, _, vt = np.linalg.svd(normal[None, :])
    return vt[1:]


# ----------------------------------------------------------------- Kabsch


@SETTINGS
@given(seed=seeds, n_points=point_counts)
def test_kabsch_recovers_random_rigid_transform(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(seed)
    target_from_source = random_rigid_transform(rng)
    points_source = random_points(rng, n_points)
    assume(spread_ratio(points_source) > 1e-3)
    points_target = apply_transform(target_from_source, points_source)

    recovered = rigid_transform_kabsch(points_source, points_target)

    assert recovered.shape == (4, 4)
    np.testing.assert_allclose(recovered[:3, :3], target_from_source[:3, :3], atol=ATOL_ROTATION)
    np.testing.assert_allclose(recovered[:3, 3], target_from_source[:3, 3], atol=ATOL_M)
    np.testing.assert_array_equal(recovered[3], [0.0, 0.0, 0.0, 1.0])
    assert_proper_rotation(recovered[:3, :3])


@SETTINGS
@given(quat_xyzw=quaternions_xyzw, seed=seeds)
def test_kabsch_recovers_rotation_from_quaternion_with_three_points(quat_xyzw: np.ndarray, seed: int) -> None:
    # Three points are always coplanar: S has rank 2 and det(V U^T) may come out -1,
    # so this also exercises the reflection guard on minimal data.
    rng = np.random.default_rng(seed)
    rotation = Rotation.from_quat(quat_xyzw).as_matrix()
    target_from_source = transform_from_rt(rotation, rng.uniform(-1.0, 1.0, size=3))
    points_source = random_points(rng, 3)
    assume(spread_ratio(points_source) > 1e-2)

    recovered = rigid_transform_kabsch(points_source, apply_transform(target_from_source, points_source))

    np.testing.assert_allclose(recovered, target_from_source, atol=ATOL_M)


@SETTINGS
@given(seed=seeds, n_points=point_counts)
def test_kabsch_reflection_guard_maps_mirrored_planar_points_by_a_rotation(seed: int, n_points: int) -> None:
    # Coplanar points mirrored within their plane: the best orthogonal fit is the mirror
    # (det -1), but a half turn about an in-plane axis maps them exactly as well. The guard
    # must return that proper rotation, with zero residual.
    rng = np.random.default_rng(seed)
    points_source = np.column_stack([rng.normal(scale=0.1, size=(n_points, 2)), np.zeros(n_points)])
    assume(spread_ratio(points_source) > 1e-3)
    mirror = np.diag([-1.0, 1.0, 1.0])
    points_target = points_source @ mirror.T

    recovered = rigid_transform_kabsch(points_source, points_target)

    assert_proper_rotation(recovered[:3, :3])
    np.testing.assert_allclose(apply_transform(recovered, points_source), points_target, atol=ATOL_M)


@SETTINGS
@given(seed=seeds, n_points=st.integers(min_value=4, max_value=30))
def test_kabsch_reflection_guard_on_mirrored_solid_points(seed: int, n_points: int) -> None:
    # A mirror image of a non-planar point set: no rotation fits it, the best orthogonal
    # fit is a reflection. The result must still be a proper rotation, and the best one:
    # compared with scipy's independent proper-rotation fit (Rotation.align_vectors).
    rng = np.random.default_rng(seed)
    points_source = random_points(rng, n_points)
    centred = points_source - points_source.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    assume(sv[2] / sv[0] > 1e-2)  # genuinely three-dimensional
    target_from_mirrored = random_rigid_transform(rng)
    points_target = apply_transform(target_from_mirrored, points_source * [1.0, 1.0, -1.0])
    unguarded_u, _, unguarded_vt = np.linalg.svd(centred.T @ (points_target - points_target.mean(axis=0)))
    assert np.linalg.det(unguarded_vt.T @ unguarded_u.T) < 0  # the case really needs the guard

    recovered = rigid_transform_kabsch(points_source, points_target)

    assert_proper_rotation(recovered[:3, :3])
    scipy_rotation, _ = Rotation.align_vectors(points_target - points_target.mean(axis=0), centred)
    scipy_fit = transform_from_rt(scipy_rotation.as_matrix(), points_target.mean(axis=0) - scipy_rotation.apply(points_source.mean(axis=0)))
    assert sum_squared_residual(recovered, points_source, points_target) <= sum_squared_residual(scipy_fit, points_source, points_target) + ATOL_OPTIMALITY_M2


@SETTINGS
@given(seed=seeds, n_points=st.integers(min_value=6, max_value=30), noise_m=st.sampled_from([1e-6, 1e-4, 1e-3, 1e-2]))
def test_kabsch_with_noise_is_least_squares_optimal(seed: int, n_points: int, noise_m: float) -> None:
    rng = np.random.default_rng(seed)
    target_from_source = random_rigid_transform(rng)
    points_source = random_points(rng, n_points)
    assume(spread_ratio(points_source) > 1e-2)
    points_target = apply_transform(target_from_source, points_source) + rng.normal(scale=noise_m, size=(n_points, 3))

    recovered = rigid_transform_kabsch(points_source, points_target)

    assert_proper_rotation(recovered[:3, :3])
    best = sum_squared_residual(recovered, points_source, points_target)
    # Not worse than the truth, nor than small perturbations of the answer itself.
    assert best <= sum_squared_residual(target_from_source, points_source, points_target) + ATOL_OPTIMALITY_M2
    for _ in range(5):
        nudge = transform_from_rt(Rotation.from_rotvec(rng.normal(scale=1e-4, size=3)).as_matrix(), rng.normal(scale=1e-5, size=3))
        assert best <= sum_squared_residual(nudge @ recovered, points_source, points_target) + ATOL_OPTIMALITY_M2


@SETTINGS
@given(seed=seeds, n_points=point_counts, scale=st.floats(1e-3, 1e3))
def test_kabsch_uniform_weights_of_any_scale_equal_no_weights(seed: int, n_points: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    points_source = random_points(rng, n_points)
    assume(spread_ratio(points_source) > 1e-3)
    points_target = apply_transform(random_rigid_transform(rng), points_source) + rng.normal(scale=1e-3, size=(n_points, 3))

    weighted = rigid_transform_kabsch(points_source, points_target, weights=np.full(n_points, scale))

    np.testing.assert_allclose(weighted, rigid_transform_kabsch(points_source, points_target), atol=ATOL_M)


@SETTINGS
@given(seed=seeds, n_inliers=st.integers(min_value=4, max_value=20), n_outliers=st.integers(min_value=1, max_value=10))
def test_kabsch_zero_weights_ignore_outliers(seed: int, n_inliers: int, n_outliers: int) -> None:
    rng = np.random.default_rng(seed)
    target_from_source = random_rigid_transform(rng)
    points_source = random_points(rng, n_inliers + n_outliers)
    assume(spread_ratio(points_source[:n_inliers]) > 1e-2)
    points_target = apply_transform(target_from_source, points_source)
    points_target[n_inliers:] += rng.normal(scale=0.5, size=(n_outliers, 3))  # gross errors
    weights = np.r_[rng.uniform(0.1, 10.0, size=n_inliers), np.zeros(n_outliers)]

    recovered = rigid_transform_kabsch(points_source, points_target, weights=weights)

    np.testing.assert_allclose(recovered, target_from_source, atol=ATOL_M)


@SETTINGS
@given(seed=seeds, n_points=st.integers(min_value=6, max_value=30))
def test_kabsch_weighted_fit_is_weighted_least_squares_optimal(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(seed)
    target_from_source = random_rigid_transform(rng)
    points_source = random_points(rng, n_points)
    assume(spread_ratio(points_source) > 1e-2)
    points_target = apply_transform(target_from_source, points_source) + rng.normal(scale=1e-3, size=(n_points, 3))
    weights = rng.uniform(0.01, 1.0, size=n_points)

    recovered = rigid_transform_kabsch(points_source, points_target, weights=weights)

    best = sum_squared_residual(recovered, points_source, points_target, weights)
    assert best <= sum_squared_residual(target_from_source, points_source, points_target, weights) + ATOL_OPTIMALITY_M2
    unweighted = rigid_transform_kabsch(points_source, points_target)
    assert best <= sum_squared_residual(unweighted, points_source, points_target, weights) + ATOL_OPTIMALITY_M2


@pytest.mark.parametrize(
    ("points_source", "match"),
    [
        pytest.param(np.outer(np.linspace(0.0, 1.0, 10), [0.3, -0.2, 0.9]) + [1.0, 2.0, 3.0], "collinear", id="collinear"),
        pytest.param(np.outer(np.linspace(0.0, 1.0, 10), [1.0, 0.0, 0.0]) + np.outer(np.sin(np.arange(10)), [0.0, 1e-9, 0.0]), "collinear", id="nearly-collinear"),
        pytest.param(np.tile([0.4, 0.5, 0.6], (5, 1)), "coincident", id="coincident"),
        pytest.param(np.zeros((5, 3)), "coincident", id="all-at-origin"),
        pytest.param(np.eye(3)[:2], "at least 3 point pairs, got 2", id="two-points"),
        pytest.param(np.eye(3)[:1], "at least 3 point pairs, got 1", id="one-point"),
        pytest.param(np.zeros((0, 3)), "at least 3 point pairs, got 0", id="no-points"),
    ],
)
def test_kabsch_rejects_degenerate_source(points_source: np.ndarray, match: str) -> None:
    points_target = points_source + [0.1, 0.2, 0.3]
    with pytest.raises(DegenerateGeometryError, match=match):
        rigid_transform_kabsch(points_source, points_target)


def test_kabsch_rejects_collinear_target_points() -> None:
    rng = np.random.default_rng(1)
    points_source = random_points(rng, 6)
    points_target = np.outer(np.arange(6.0), [0.0, 0.0, 0.1])
    with pytest.raises(DegenerateGeometryError, match="target points are collinear"):
        rigid_transform_kabsch(points_source, points_target)


@pytest.mark.parametrize(
    ("points_source", "points_target", "match"),
    [
        pytest.param(np.ones((5, 3)), np.ones((6, 3)), r"differ in shape: \(5, 3\) vs \(6, 3\)", id="count-mismatch"),
        pytest.param(np.ones((5, 2)), np.ones((5, 2)), r"points_source must have shape \(N, 3\), got \(5, 2\)", id="two-columns"),
        pytest.param(np.ones(3), np.ones(3), r"must have shape \(N, 3\), got \(3,\)", id="one-dimensional"),
        pytest.param(np.r_[np.eye(3), [[np.nan, 0.0, 0.0]]], np.ones((4, 3)), "points_source contains NaN", id="nan-source"),
        pytest.param(np.eye(3), np.r_[np.eye(3)[:2], [[0.0, np.inf, 0.0]]], "points_target contains NaN or infinite", id="inf-target"),
    ],
)
def test_kabsch_rejects_malformed_input(points_source: np.ndarray, points_target: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rigid_transform_kabsch(points_source, points_target)


def test_kabsch_rejects_weights_that_leave_collinear_support() -> None:
    # Only two points carry weight: the rotation about the line through them is not
    # determined, yet the unweighted points pass the spread check.
    rng = np.random.default_rng(7)
    points_source = random_points(rng, 8)
    points_target = apply_transform(random_rigid_transform(rng), points_source)
    weights = np.r_[1.0, 1.0, np.zeros(6)]
    with pytest.raises(DegenerateGeometryError, match="positive weight|collinear"):
        rigid_transform_kabsch(points_source, points_target, weights=weights)


def test_kabsch_rejects_negative_weights() -> None:
    rng = np.random.default_rng(8)
    points_source = random_points(rng, 8)
    points_target = apply_transform(random_rigid_transform(rng), points_source)
    weights = np.r_[1.0, -0.5, np.ones(6)]
    with pytest.raises(ValueError, match="non-negative"):
        rigid_transform_kabsch(points_source, points_target, weights=weights)


# ----------------------------------------------------------------- plane intersection


def well_conditioned_normals(rng: np.random.Generator) -> np.ndarray:
    """(3,3) unit normals, rows, condition number at most 10."""
    while True:
        normals = rng.normal(size=(3, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        if np.linalg.cond(normals) < 10.0:
            return normals


@SETTINGS
@given(seed=seeds)
def test_intersect_planes_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    point = rng.normal(scale=1.0, size=3)
    normals = well_conditioned_normals(rng)
    offsets = normals @ point

    recovered, condition = intersect_planes(normals, offsets)

    assert recovered.shape == (3,)
    np.testing.assert_allclose(recovered, point, atol=ATOL_M)
    assert condition == pytest.approx(np.linalg.cond(normals), rel=1e-9)
    assert 1.0 <= condition < 10.0


@SETTINGS
@given(seed=seeds, signs=st.tuples(*[st.sampled_from([-1.0, 1.0])] * 3))
def test_intersect_orthogonal_planes_has_condition_one(seed: int, signs: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(seed)
    normals = Rotation.random(random_state=rng).as_matrix() * np.array(signs)[:, None]
    point = rng.normal(size=3)

    recovered, condition = intersect_planes(normals, normals @ point)

    assert condition == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(recovered, point, atol=ATOL_M)


@SETTINGS
@given(seed=seeds, flips=st.tuples(*[st.sampled_from([-1.0, 1.0])] * 3))
def test_intersect_planes_invariant_to_plane_orientation(seed: int, flips: tuple[float, float, float]) -> None:
    # n.x = d and (-n).x = -d are the same plane.
    rng = np.random.default_rng(seed)
    normals = well_conditioned_normals(rng)
    offsets = normals @ rng.normal(size=3)
    flip = np.array(flips)

    point, condition = intersect_planes(normals, offsets)
    point_flipped, condition_flipped = intersect_planes(normals * flip[:, None], offsets * flip)

    np.testing.assert_allclose(point_flipped, point, atol=ATOL_M)
    assert condition_flipped == pytest.approx(condition, rel=1e-12)


@SETTINGS
@given(seed=seeds, scales=st.tuples(*[st.floats(1e-3, 1e3)] * 3))
def test_intersect_planes_condition_invariant_to_normal_scaling(seed: int, scales: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(seed)
    normals = well_conditioned_normals(rng)
    offsets = normals @ rng.normal(size=3)
    scale = np.array(scales)

    _, condition = intersect_planes(normals, offsets)
    _, condition_scaled = intersect_planes(normals * scale[:, None], offsets * scale)

    assert condition_scaled == pytest.approx(condition, rel=1e-9)


@SETTINGS
@given(seed=seeds, scales=st.tuples(*[st.floats(0.1, 10.0)] * 3))
def test_intersect_planes_point_invariant_to_normal_scaling(seed: int, scales: tuple[float, float, float]) -> None:
    # The docstring's planes are normals[i] . x = offsets[i]: scaling a row and its offset
    # by the same factor is the same plane, so the point must not move.
    rng = np.random.default_rng(seed)
    point = rng.normal(size=3)
    normals = well_conditioned_normals(rng)
    scale = np.array(scales)
    assume(np.max(np.abs(scale - 1.0)) > 1e-3)
    scaled_normals = normals * scale[:, None]

    recovered, _ = intersect_planes(scaled_normals, scaled_normals @ point)

    np.testing.assert_allclose(recovered, point, atol=ATOL_M)


@pytest.mark.parametrize("tilt_rad", [0.0, 1e-9, 1e-7], ids=["parallel", "1e-9rad", "1e-7rad"])
def test_intersect_near_parallel_planes_raises(tilt_rad: float) -> None:
    normals = np.array([[1.0, 0.0, 0.0], [np.cos(tilt_rad), np.sin(tilt_rad), 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        intersect_planes(normals, np.array([0.1, 0.1, 0.2]))


def test_intersect_planes_max_condition_option() -> None:
    tilt_rad = np.radians(1.0)  # condition about 115
    normals = np.array([[1.0, 0.0, 0.0], [np.cos(tilt_rad), np.sin(tilt_rad), 0.0], [0.0, 0.0, 1.0]])
    point, condition = intersect_planes(normals, normals @ [0.1, 0.2, 0.3])
    np.testing.assert_allclose(point, [0.1, 0.2, 0.3], atol=ATOL_M)
    with pytest.raises(DegenerateGeometryError, match=r"parallel \(condition number 1\d\d > 100\)"):
        intersect_planes(normals, normals @ [0.1, 0.2, 0.3], max_condition=100.0)
    assert 100.0 < condition < 130.0


@pytest.mark.parametrize(
    ("normals", "offsets", "match"),
    [
        pytest.param(np.eye(3)[:2], np.zeros(2), r"need 3 planes: normals \(3,3\) and offsets \(3,\), got \(2, 3\) and \(2,\)", id="two-planes"),
        pytest.param(np.eye(3), np.zeros(4), r"got \(3, 3\) and \(4,\)", id="offsets-shape"),
        pytest.param(np.eye(3), np.array([0.0, np.nan, 0.0]), "NaN or infinite", id="nan-offset"),
        pytest.param(np.array([[1.0, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3), "NaN or infinite", id="inf-normal"),
    ],
)
def test_intersect_planes_rejects_malformed_input(normals: np.ndarray, offsets: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        intersect_planes(normals, offsets)


# ----------------------------------------------------------------- plane fit


@SETTINGS
@given(seed=seeds, n_points=point_counts)
def test_fit_plane_recovers_exact_plane(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(seed)
    normal = Rotation.random(random_state=rng).as_matrix()[:, 0]
    offset_m = rng.uniform(-1.0, 1.0)
    in_plane = rng.normal(scale=0.1, size=(n_points, 2))
    points = offset_m * normal + in_plane @ in_plane_basis(normal)
    assume(spread_ratio(points) > 1e-2)

    fitted_normal, fitted_offset_m, rms_m = fit_plane(points)

    sign = np.sign(fitted_normal @ normal)
    np.testing.assert_allclose(sign * fitted_normal, normal, atol=ATOL_PLANE_NORMAL)
    assert sign * fitted_offset_m == pytest.approx(offset_m, abs=ATOL_PLANE_OFFSET_M)
    assert np.linalg.norm(fitted_normal) == pytest.approx(1.0, abs=1e-15)
    assert 0.0 <= rms_m <= ATOL_PLANE_RMS_M


@SETTINGS
@given(seed=seeds, n_points=st.integers(min_value=10, max_value=30))
def test_fit_plane_rms_is_the_rms_distance_to_the_fitted_plane(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(seed)
    normal = Rotation.random(random_state=rng).as_matrix()[:, 2]
    in_plane = rng.normal(scale=0.1, size=(n_points, 2))
    points = 0.5 * normal + in_plane @ in_plane_basis(normal) + rng.normal(scale=1e-3, size=(n_points, 1)) * normal

    fitted_normal, fitted_offset_m, rms_m = fit_plane(points)

    distances_m = points @ fitted_normal - fitted_offset_m
    assert rms_m == pytest.approx(np.sqrt(np.mean(distances_m**2)), rel=1e-9)
    # Total least squares: no worse than the true plane.
    assert np.mean(distances_m**2) <= np.mean((points @ normal - 0.5) ** 2) + ATOL_OPTIMALITY_M2


def test_fit_plane_zero_weights_ignore_outliers() -> None:
    rng = np.random.default_rng(3)
    normal = np.array([0.0, 0.6, 0.8])
    points = 0.25 * normal + rng.normal(scale=0.1, size=(12, 2)) @ in_plane_basis(normal)
    points[-3:] += rng.normal(scale=0.05, size=(3, 3))  # off the plane
    weights = np.r_[np.ones(9), np.zeros(3)]

    fitted_normal, fitted_offset_m, rms_m = fit_plane(points, weights)

    sign = np.sign(fitted_normal @ normal)
    np.testing.assert_allclose(sign * fitted_normal, normal, atol=ATOL_PLANE_NORMAL)
    assert sign * fitted_offset_m == pytest.approx(0.25, abs=ATOL_PLANE_OFFSET_M)
    assert rms_m <= ATOL_PLANE_RMS_M


@pytest.mark.parametrize(
    ("points", "match"),
    [
        pytest.param(np.outer(np.linspace(-1.0, 1.0, 7), [0.2, 0.3, -0.4]) + [0.1, 0.0, 1.0], "collinear", id="collinear"),
        pytest.param(np.tile([0.1, 0.2, 0.3], (6, 1)), "collinear", id="coincident"),
        pytest.param(np.eye(3)[:2], "at least 3 points, got 2", id="two-points"),
    ],
)
def test_fit_plane_rejects_degenerate_points(points: np.ndarray, match: str) -> None:
    with pytest.raises(DegenerateGeometryError, match=match):
        fit_plane(points)


def test_fit_plane_rejects_nan() -> None:
    with pytest.raises(ValueError, match="points contains NaN"):
        fit_plane(np.r_[np.eye(3), [[np.nan, 1.0, 1.0]]])


# ----------------------------------------------------------------- transforms and angles


@SETTINGS
@given(seed=seeds)
def test_invert_transform_round_trips(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b_from_a = random_rigid_transform(rng)
    c_from_b = random_rigid_transform(rng)
    points_a = rng.normal(size=(7, 3))

    a_from_b = invert_transform(b_from_a)

    np.testing.assert_allclose(a_from_b @ b_from_a, np.eye(4), atol=ATOL_M)
    np.testing.assert_allclose(b_from_a @ a_from_b, np.eye(4), atol=ATOL_M)
    np.testing.assert_allclose(invert_transform(a_from_b), b_from_a, atol=ATOL_M)
    np.testing.assert_allclose(a_from_b, np.linalg.inv(b_from_a), atol=ATOL_M)
    np.testing.assert_allclose(invert_transform(c_from_b @ b_from_a), a_from_b @ invert_transform(c_from_b), atol=ATOL_M)
    np.testing.assert_allclose(apply_transform(a_from_b, apply_transform(b_from_a, points_a)), points_a, atol=ATOL_M)


@SETTINGS
@given(seed=seeds, n_points=st.integers(min_value=1, max_value=30))
def test_apply_transform_matches_homogeneous_product(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(seed)
    b_from_a = random_rigid_transform(rng)
    points_a = rng.normal(size=(n_points, 3))
    homogeneous_b = np.column_stack([points_a, np.ones(n_points)]) @ b_from_a.T
    np.testing.assert_allclose(apply_transform(b_from_a, points_a), homogeneous_b[:, :3], atol=ATOL_M)
    np.testing.assert_allclose(apply_transform(b_from_a, points_a[0]), homogeneous_b[0, :3], atol=ATOL_M)  # a single (3,) point


def test_transform_from_rt_layout() -> None:
    rotation = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    b_from_a = transform_from_rt(rotation, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(b_from_a[:3, :3], rotation)
    np.testing.assert_array_equal(b_from_a[:3, 3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(b_from_a[3], [0.0, 0.0, 0.0, 1.0])


@SETTINGS
@given(seed=seeds, angle_rad=st.floats(0.0, np.pi))
def test_rotation_angle_of_axis_angle(seed: int, angle_rad: float) -> None:
    axis = Rotation.random(random_state=np.random.default_rng(seed)).as_matrix()[:, 0]
    rotation = Rotation.from_rotvec(angle_rad * axis).as_matrix()
    assert rotation_angle_rad(rotation) == pytest.approx(angle_rad, abs=ATOL_RAD)
    assert rotation_angle_rad(rotation.T) == pytest.approx(angle_rad, abs=ATOL_RAD)


@pytest.mark.parametrize("angle_rad", [1e-9, 1e-12, 1e-15, 3e-7])
def test_rotation_angle_small_angles_are_accurate(angle_rad: float) -> None:
    # arccos((tr - 1) / 2) would return 0 or ~1e-8 here; the atan2 form keeps the digits.
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    rotation = Rotation.from_rotvec(angle_rad * axis).as_matrix()
    assert rotation_angle_rad(rotation) == pytest.approx(angle_rad, rel=RTOL_SMALL_ANGLE)


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.3, -0.9, 0.2]])
def test_rotation_angle_half_turn_is_pi(axis: list[float]) -> None:
    unit_axis = np.asarray(axis) / np.linalg.norm(axis)
    rotation = 2.0 * np.outer(unit_axis, unit_axis) - np.eye(3)  # exact half turn
    assert rotation_angle_rad(rotation) == pytest.approx(np.pi, abs=ATOL_RAD)


def test_rotation_angle_of_identity_is_zero() -> None:
    assert rotation_angle_rad(np.eye(3)) == 0.0


# ----------------------------------------------------------------- target data


@pytest.fixture(scope="module")
def target() -> calib.Target:
    return load_target()


@pytest.fixture(scope="module")
def target_doc() -> dict:
    return json.loads(calib.default_target_path().read_text())


def test_target_has_15_vertices_numbered_1_to_15(target: calib.Target) -> None:
    assert target.n_vertices == 15
    assert sorted(target.vertex_ids.tolist()) == list(range(1, 16))
    assert target.vertices_target.shape == (15, 3)
    assert target.vertex_faces.shape == (15, 3)
    assert np.all(np.isfinite(target.vertices_target))
    assert len({tuple(v) for v in target.vertices_target.round(9)}) == 15  # distinct corners


def test_target_vertices_lie_on_their_faces_as_written_in_the_file(target: calib.Target, target_doc: dict) -> None:
    # Against the raw JSON (mm, as written), not only against load_target's arrays.
    scale_m = {"mm": 1e-3, "m": 1.0}[target_doc["units"]]
    faces = {f["name"]: f for f in target_doc["faces"]}
    by_id = {int(v["id"]): v for v in target_doc["vertices"]}
    for vertex_id, vertex_m, face_indices in zip(target.vertex_ids, target.vertices_target, target.vertex_faces):
        names = by_id[int(vertex_id)]["faces"]
        assert [target.face_names[f] for f in face_indices] == names
        for name in names:
            normal = np.asarray(faces[name]["normal"], float)
            assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-15), f"face {name} normal is not unit"
            assert normal @ vertex_m == pytest.approx(faces[name]["offset"] * scale_m, abs=ATOL_TARGET_M), f"vertex {vertex_id} is off face {name}"


def test_target_vertices_lie_on_their_faces(target: calib.Target) -> None:
    """The faces and vertices load_target gives, against the piece worked out by hand from README "The target".

    Cubes of edges 60, 45 and 30 mm stacked like a podium from the table (z = 0) up, flush at their two back
    faces x = 0 and y = 0. Each step's vertices are touched outer corner first, then the corner on back_y
    (y = 0), then the one on back_x (x = 0): the top of C, the top of B beside C, the top of B, the top of A.
    """
    a, b, c = 0.060, 0.045, 0.030  # edges of cubes A, B, C (m)
    faces_by_hand = {  # name: (outward unit normal, offset n . x in metres)
        "back_x": ((-1, 0, 0), 0.0), "back_y": ((0, -1, 0), 0.0), "bottom": ((0, 0, -1), 0.0),
        "A_x": ((1, 0, 0), a), "A_y": ((0, 1, 0), a), "A_top": ((0, 0, 1), a),
        "B_x": ((1, 0, 0), b), "B_y": ((0, 1, 0), b), "B_top": ((0, 0, 1), a + b),
        "C_x": ((1, 0, 0), c), "C_y": ((0, 1, 0), c), "C_top": ((0, 0, 1), a + b + c),
    }
    vertices_by_hand = np.array([
        (c, c, a + b + c), (c, 0, a + b + c), (0, c, a + b + c),  # 1-3: the top of C
        (c, c, a + b), (c, 0, a + b), (0, c, a + b),  # 4-6: B's top where it meets C
        (b, b, a + b), (b, 0, a + b), (0, b, a + b),  # 7-9: B's outer top corners
        (b, b, a), (b, 0, a), (0, b, a),  # 10-12: A's top where it meets B
        (a, a, a), (a, 0, a), (0, a, a),  # 13-15: A's outer top corners
    ])
    assert sorted(target.face_names) == sorted(faces_by_hand)
    for name, normal, offset_m in zip(target.face_names, target.face_normals, target.face_offsets_m):
        np.testing.assert_allclose(normal, faces_by_hand[name][0], atol=ATOL_TARGET_M, err_msg=f"face {name}")
        assert offset_m == pytest.approx(faces_by_hand[name][1], abs=ATOL_TARGET_M), f"face {name}"
    np.testing.assert_array_equal(target.vertex_ids, np.arange(1, 16))
    np.testing.assert_allclose(target.vertices_target, vertices_by_hand, atol=ATOL_TARGET_M)
    # Each vertex lies on the hand-made planes of the three faces the target names for it.
    for vertex_id, vertex_m, face_indices in zip(target.vertex_ids, vertices_by_hand, target.vertex_faces):
        for name in (target.face_names[f] for f in face_indices):
            normal, offset_m = faces_by_hand[name]
            assert np.dot(normal, vertex_m) == pytest.approx(offset_m, abs=ATOL_TARGET_M), f"vertex {vertex_id} is off face {name}"


def _inside_union_of_cubes(target: calib.Target, points_m: np.ndarray) -> np.ndarray:
    """Independent of Target.contains: closed union of the cubes, (N,3) -> (N,) bool."""
    inside = np.zeros(len(points_m), bool)
    for cube in target.cubes:
        lo = np.asarray(cube.min_corner_m)
        inside |= np.all((points_m >= lo) & (points_m <= lo + cube.edge_m), axis=1)
    return inside


def test_target_vertices_lie_on_the_surface_of_the_union_of_cubes(target: calib.Target) -> None:
    # On the surface: in the closed solid, with both solid and empty space within a micrometre.
    steps = SURFACE_PROBE_M * np.array([d for d in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(d)])
    for vertex_id, vertex_m, approach in zip(target.vertex_ids, target.vertices_target, target.approach_target):
        assert _inside_union_of_cubes(target, (vertex_m + [0.0, 0.0, 0.0])[None, :])[0], f"vertex {vertex_id} is outside the piece"
        probes = _inside_union_of_cubes(target, vertex_m + steps)
        assert probes.any() and not probes.all(), f"vertex {vertex_id} is not on the surface"
        assert not _inside_union_of_cubes(target, (vertex_m + SURFACE_PROBE_M * approach)[None, :])[0], f"vertex {vertex_id}: approach points into the piece"


def test_target_vertex_faces_are_mutually_orthogonal(target: calib.Target) -> None:
    assert np.allclose(np.linalg.norm(target.face_normals, axis=1), 1.0, atol=1e-15)
    for vertex_id, face_indices in zip(target.vertex_ids, target.vertex_faces):
        normals = target.face_normals[face_indices]
        np.testing.assert_allclose(normals @ normals.T, np.eye(3), atol=1e-12, err_msg=f"vertex {vertex_id}")
        _, condition = intersect_planes(normals, target.face_offsets_m[face_indices])
        assert condition == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param('{"cubes": [', "cannot be read as JSON", id="truncated"),
        pytest.param("", "cannot be read as JSON", id="empty"),
        pytest.param('{"units": "mm", "cubes": []}', "malformed .*expected cubes, faces and vertices", id="missing-keys"),
        pytest.param('{"cubes": [{"name": "A", "edge": "sixty", "min_corner": [0, 0, 0]}], "faces": [], "vertices": []}', "malformed", id="non-numeric-edge"),
        pytest.param('[1, 2, 3]', "expected a JSON object", id="not-an-object"),
    ],
)
def test_load_target_rejects_malformed_json(tmp_path, text: str, match: str) -> None:
    path = tmp_path / "bad_target.json"
    path.write_text(text)
    with pytest.raises(InputError, match=f"target file .*bad_target.json: {match}"):
        load_target(path)


def test_load_target_rejects_inconsistent_target(tmp_path, target_doc: dict) -> None:
    doc = json.loads(json.dumps(target_doc))
    doc["vertices"][3]["id"] = doc["vertices"][4]["id"]
    path = tmp_path / "dup_ids.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"dup_ids.json: vertex ids must be 1\.\.15"):
        load_target(path)

    doc = json.loads(json.dumps(target_doc))
    next(f for f in doc["faces"] if f["name"] == "A_x")["offset"] = 70  # the vertices on A_x leave the piece
    path = tmp_path / "moved_face.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="moved_face.json: vertices .* are not on the piece's surface"):
        load_target(path)


def test_load_target_missing_file(tmp_path) -> None:
    with pytest.raises(InputError, match="no_such_target.json: not found"):
        load_target(tmp_path / "no_such_target.json")
