"""The randomized Hough transform plane detector (``calib.detect``): its ball accumulator and the planes it finds.

The accumulator's cells are checked against their analytic areas and against a brute-force search over every
cell; the detector against planes built here with numpy, in a camera optical frame (x right, y down, z forward)
0.6 m in front of the camera: noise-free faces of the three-cube target recovered to numerical precision, and a
step (two parallel planes 15 mm apart and a perpendicular one) with noise recovered within the bound of a
total-least-squares fit. Lengths are metres throughout. Timings are printed by a benchmark, not asserted here.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calib.detect import MAX_CELLS, BallAccumulator, HoughOptions, ball_from_camera_rotation, hough_planes

#: Noise-free recovery: float64 rounding on 0.6 m coordinates is ~1e-16 m; the brief's bound.
ATOL_NOISE_FREE = 1e-9
#: Cell bounds against a lookup: rounding of arctan2 near a cell's edge.
ATOL_ANGLE_RAD = 1e-12
#: A Gaussian fit error stays within this many standard deviations (the draws are seeded: a fixed margin).
N_SIGMA = 5.0
SETTINGS = settings(deadline=None, max_examples=200, derandomize=True, database=None)

TOWER_EDGES_M = (0.060, 0.045, 0.030)
DISTANCE_M = 0.6


# ----------------------------------------------------------------- scenes


def camera_from_target(view_target: np.ndarray, centre_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of a camera ``DISTANCE_M`` from ``centre_target`` along ``view_target``, looking at it.

    Returns ``(camera_from_target rotation (3,3), camera position in the target frame (3,))``.
    """
    view = np.asarray(view_target, float) / np.linalg.norm(view_target)
    z_axis = -view  # the optical axis, toward the target
    x_axis = np.cross(z_axis, [0.0, 0.0, 1.0])
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    return np.vstack([x_axis, y_axis, z_axis]), centre_target + DISTANCE_M * view


def planes_in_camera(rotation: np.ndarray, camera_target: np.ndarray, normals_target: np.ndarray,
                     points_on_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planes through ``points_on_target`` with ``normals_target`` as ``(normals (K,3), offsets (K,))`` in the camera frame,
    oriented toward the camera (``offset < 0``)."""
    normals = normals_target @ rotation.T
    offsets = np.einsum("ij,ij->i", normals, (points_on_target - camera_target) @ rotation.T)
    flip = offsets > 0
    return np.where(flip[:, None], -normals, normals), np.where(flip, -offsets, offsets)


def tower(rng: np.random.Generator, n_per_face: int, *, margin_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The visible +x, +y and +z faces of three stacked cubes (60, 45, 30 mm, flush at x = y = 0), seen along (1, 1, 1).

    Each face is sampled uniformly where it is at ``margin_m`` or more from the cube above and from every other
    face's plane (the top of the lowest cube reaches past the planes of the +x and +y faces above it), so that a
    threshold below the margin separates the faces exactly. The +x faces (and the +y faces) are 15 mm apart.
    Returns ``(points_camera (N,3), face label (N,), normals (9,3), offsets (9,))``.
    """
    lows = np.concatenate([[0.0], np.cumsum(TOWER_EDGES_M)[:-1]])
    cubes = [(np.array([0.0, 0.0, z]), edge) for z, edge in zip(lows, TOWER_EDGES_M)]
    face_planes = [(axis, low[axis] + edge) for low, edge in cubes for axis in range(3)]  # axis-aligned, target frame
    rotation, camera = camera_from_target(np.ones(3), np.array([0.03, 0.03, sum(TOWER_EDGES_M) / 2]))
    points, labels, normals, anchors = [], [], [], []
    for low, edge in cubes:
        for axis in range(3):
            others = [a for a in range(3) if a != axis]
            p = np.empty((8 * n_per_face, 3))
            p[:, others] = low[others] + rng.uniform(0.0, edge, size=(len(p), 2))
            p[:, axis] = low[axis] + edge
            covered = np.zeros(len(p), bool)
            for other_low, other_edge in cubes:
                if other_low is not low:
                    covered |= np.all((p >= other_low - margin_m) & (p <= other_low + other_edge + margin_m), axis=1)
            for other_axis, value in face_planes:
                if (other_axis, value) != (axis, low[axis] + edge):
                    covered |= np.abs(p[:, other_axis] - value) < margin_m
            p = p[~covered][:n_per_face]
            assert len(p) == n_per_face
            labels.append(np.full(n_per_face, len(normals)))
            normals.append(np.eye(3)[axis])
            anchors.append(p[0])
            points.append((p - camera) @ rotation.T)
    normals_camera, offsets = planes_in_camera(rotation, camera, np.array(normals), np.array(anchors))
    return np.concatenate(points), np.concatenate(labels), normals_camera, offsets


#: The step: (normal in the target frame, centre, in-plane axes, half sizes) of two treads 15 mm apart and a riser.
#: The riser stands 10 mm clear of both treads and of their planes, so that no point is within a threshold of two planes.
STEP_PATCHES = (
    (np.array([0.0, 0.0, 1.0]), np.array([0.0175, 0.020, 0.000]), (0, 1), (0.0175, 0.020)),
    (np.array([0.0, 0.0, 1.0]), np.array([0.0725, 0.020, 0.015]), (0, 1), (0.0175, 0.020)),
    (np.array([1.0, 0.0, 0.0]), np.array([0.0450, 0.020, 0.045]), (1, 2), (0.020, 0.020)),
)


def step(rng: np.random.Generator, n_per_plane: int, sigma_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The step with isotropic Gaussian noise ``sigma_m``.

    Returns ``(points_camera (N,3), labels (N,), normals (3,3), offsets (3,), noise-free centroids (3,3))``.
    """
    rotation, camera = camera_from_target(np.array([1.0, 1.0, 2.0]), np.array([0.045, 0.020, 0.030]))
    points, labels, centroids = [], [], []
    for k, (_, centre, axes, half) in enumerate(STEP_PATCHES):
        p = np.tile(centre, (n_per_plane, 1))
        for axis, h in zip(axes, half):
            p[:, axis] += rng.uniform(-h, h, n_per_plane)
        p_camera = (p - camera) @ rotation.T
        centroids.append(p_camera.mean(axis=0))
        points.append(p_camera + rng.normal(scale=sigma_m, size=p_camera.shape))
        labels.append(np.full(n_per_plane, k))
    normals, offsets = planes_in_camera(rotation, camera, np.array([n for n, *_ in STEP_PATCHES]), np.array([c for _, c, *_ in STEP_PATCHES]))
    return np.concatenate(points), np.concatenate(labels), normals, offsets, np.array(centroids)


def tls_normal_bound_rad(sigma_m: float, n_points: int, side_m: float) -> float:
    """``N_SIGMA`` standard deviations of a TLS normal: sigma / (sqrt(N) * side / sqrt(12)) about each in-plane axis.

    A patch's points are uniform over a side of ``side_m`` (variance side**2 / 12), so the tilt about one axis has
    variance sigma**2 / (N side**2 / 12); the angle combines both axes (the patch's shorter side for both).
    """
    return N_SIGMA * np.sqrt(2.0) * sigma_m * np.sqrt(12.0) / (np.sqrt(n_points) * side_m)


def angle_rad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), a @ b))


# ----------------------------------------------------------------- the ball accumulator


@pytest.mark.parametrize("phi_steps", [3, 10, 45, 90, 180])
def test_the_cells_have_nearly_equal_areas(phi_steps: int) -> None:
    """Each cell's solid angle (its ring's band area over its cells) is the cap's to within 1/(2 n) for a ring of n cells.

    A ring's cell count is its band area over the cap's area, rounded: the rounding moves a cell's area by at most
    half a cell over n cells. The ring next to the cap holds pi (1 + 2 x 0.564) ~ 6.7 -> 7 cells (the cap's angle is
    0.564 of the ring step), and rings farther out hold more, so the largest cell is at most (1 + 1/14) / (1 - 1/14)
    ~ 1.15 times the smallest, the cap included. The sphere's naive grid of equal steps in phi and theta would make
    that ratio ~ 1 / sin(dphi / 2), 57 for 2-degree cells.
    """
    layout = BallAccumulator(phi_steps, 2e-3, 0.1)
    areas = layout.normal_cell_solid_angles_sr()
    assert len(areas) == layout.n_normal_cells
    assert areas.sum() == pytest.approx(2.0 * np.pi, rel=1e-12)  # the hemisphere
    assert areas[0] == pytest.approx(layout.cell_area_sr, rel=1e-12)  # the cap is the nominal cell
    per_ring = np.repeat(layout.ring_cells, layout.ring_cells)
    assert np.all(np.abs(areas / layout.cell_area_sr - 1.0) <= 0.5 / per_ring + 1e-12)
    n_min = int(layout.ring_cells[1:].min())
    assert n_min >= 6
    assert areas.max() / areas.min() <= (1 + 0.5 / n_min) / (1 - 0.5 / n_min) + 1e-12
    assert areas.max() / areas.min() < 1.2


def test_the_ring_edges_split_the_hemisphere_in_equal_steps() -> None:
    layout = BallAccumulator(45, 2e-3, 0.1)
    edges = layout.ring_edges_rad()
    assert edges[0] == 0.0 and edges[-1] == np.pi / 2
    assert np.allclose(np.diff(edges[1:]), layout.dphi_rad, rtol=0, atol=1e-12)
    assert 2.0 * np.pi * (1.0 - np.cos(layout.phi_cap_rad)) == pytest.approx(layout.dphi_rad**2, rel=1e-12)  # square cells
    assert np.degrees(layout.cell_size_rad) == pytest.approx(2.0, abs=0.05)  # 45 rings: ~2-degree cells


def _polar(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    phi = np.arctan2(np.hypot(normals[:, 0], normals[:, 1]), normals[:, 2])
    return phi, np.mod(np.arctan2(normals[:, 1], normals[:, 0]), 2.0 * np.pi)


def _random_normals(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("phi_steps", [3, 12, 45])
def test_the_lookup_finds_the_one_cell_that_contains_the_normal(phi_steps: int) -> None:
    """Brute force: of all the cells' (phi, theta) bounds, exactly one holds each normal, the one the lookup returns;
    and the cell's centre is within half a cell of the normal (a path of dphi/2 along the meridian and
    sin(phi_hi) dtheta/2 along the parallel; the cap's centre is the pole, within phi_cap)."""
    rng = np.random.default_rng(7)
    layout = BallAccumulator(phi_steps, 2e-3, 0.1)
    normals = _random_normals(rng, 400)
    cells = layout.normal_cell_of(normals)
    folded = np.where((normals[:, 2] < 0)[:, None], -normals, normals)
    phi, theta = _polar(folded)
    lo_phi, hi_phi, lo_theta, hi_theta = layout.normal_cell_bounds(np.arange(layout.n_normal_cells))
    cap = np.arange(layout.n_normal_cells) == 0
    inside = ((phi[:, None] >= lo_phi - ATOL_ANGLE_RAD) & (phi[:, None] < hi_phi + ATOL_ANGLE_RAD)
              & (cap | ((theta[:, None] >= lo_theta - ATOL_ANGLE_RAD) & (theta[:, None] < hi_theta + ATOL_ANGLE_RAD))))
    assert np.all(inside[np.arange(len(normals)), cells])
    strict = ((phi[:, None] >= lo_phi) & (phi[:, None] < hi_phi) & (cap | ((theta[:, None] >= lo_theta) & (theta[:, None] < hi_theta))))
    assert np.all(strict.sum(axis=1) == 1)
    assert np.array_equal(np.argmax(strict, axis=1), cells)

    centres, _ = layout.cell_centre(cells * layout.n_rho)
    distance = np.arccos(np.clip(np.einsum("ij,ij->i", centres, folded), -1.0, 1.0))
    lo_phi, hi_phi, lo_theta, hi_theta = layout.normal_cell_bounds(cells)
    half_cell = np.where(cells == 0, layout.phi_cap_rad, 0.5 * (hi_phi - lo_phi) + 0.5 * np.sin(hi_phi) * (hi_theta - lo_theta))
    assert np.all(distance <= half_cell + ATOL_ANGLE_RAD)
    assert np.all(half_cell <= layout.cell_size_rad * 1.5)  # cells are compact: no ring is split into slivers


@SETTINGS
@given(phi_steps=st.integers(3, 200), x=st.floats(-1, 1), y=st.floats(-1, 1), z=st.floats(-1, 1),
       rho=st.floats(-0.099, 0.099))
def test_a_plane_and_its_flip_share_a_cell_whose_bounds_hold_it(phi_steps: int, x: float, y: float, z: float, rho: float) -> None:
    v = np.array([[x, y, z]])
    if np.linalg.norm(v) < 1e-3:
        return
    n = v / np.linalg.norm(v)
    layout = BallAccumulator(phi_steps, 2e-3, 0.1)
    cell = layout.cell_of(n, np.array([rho]))
    if n[0, 2] != 0.0:  # on the equator a normal and its flip are distinct (theta and theta + pi)
        assert np.array_equal(cell, layout.cell_of(-n, np.array([-rho])))
    folded, folded_rho = (n, rho) if n[0, 2] >= 0 else (-n, -rho)
    normal_cell, rho_cell = np.divmod(cell, layout.n_rho)
    phi, theta = _polar(folded)
    lo_phi, hi_phi, lo_theta, hi_theta = layout.normal_cell_bounds(normal_cell)
    assert lo_phi[0] - ATOL_ANGLE_RAD <= phi[0] <= hi_phi[0] + ATOL_ANGLE_RAD
    if normal_cell[0] != 0:
        assert lo_theta[0] - ATOL_ANGLE_RAD <= theta[0] <= hi_theta[0] + ATOL_ANGLE_RAD
    _, rho_centre = layout.cell_centre(cell)
    assert abs(rho_centre[0] - folded_rho) <= 0.5 * layout.rho_step_m + 1e-15


def test_the_ball_frame_points_its_pole_at_the_camera() -> None:
    centre = np.array([0.05, -0.1, 0.7])
    ball_from_camera = ball_from_camera_rotation(centre)
    assert np.allclose(ball_from_camera @ ball_from_camera.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(ball_from_camera) == pytest.approx(1.0, abs=1e-15)
    assert np.allclose(ball_from_camera[2], -centre / np.linalg.norm(centre), atol=1e-15)
    assert np.array_equal(ball_from_camera_rotation(np.zeros(3))[2], [0.0, 0.0, -1.0])


# ----------------------------------------------------------------- the detector


@pytest.mark.parametrize("smoothing_neighbours", [16, 1])
def test_noise_free_tower_faces_are_recovered_exactly(smoothing_neighbours: int) -> None:
    """Nine faces, three pairs of them parallel and 15 mm apart: each found once, to 1e-9, with exactly its points,
    whether the triples vote at local means (the default) or at the points themselves (3DTK's way)."""
    points, labels, normals, offsets = tower(np.random.default_rng(3), 400, margin_m=1e-3)
    planes = hough_planes(points, threshold_m=0.25e-3, rng=np.random.default_rng(0), options=HoughOptions(smoothing_neighbours=smoothing_neighbours))
    assert len(planes) == 9
    seen = set()
    for n, d, inliers in planes:
        face = int(np.bincount(labels[inliers]).argmax())
        seen.add(face)
        assert np.array_equal(inliers, np.flatnonzero(labels == face))
        assert np.abs(n - normals[face]).max() < ATOL_NOISE_FREE
        assert abs(d - offsets[face]) < ATOL_NOISE_FREE
        assert d < 0 and abs(np.linalg.norm(n) - 1.0) < 1e-15
    assert seen == set(range(9))


@pytest.mark.parametrize("sigma_m", [0.1e-3, 1e-3])
def test_noisy_step_planes_are_found_within_the_fit_bound(sigma_m: float) -> None:
    """Two treads 15 mm apart and a riser, with Gaussian noise: three planes, each on its own points, normals within
    the TLS bound of N points over the patch's shorter side and offsets within N_SIGMA sigma / sqrt(N)."""
    n_per_plane = 1500
    points, labels, normals, offsets, centroids = step(np.random.default_rng(11), n_per_plane, sigma_m)
    threshold = 4.0 * sigma_m
    planes = hough_planes(points, threshold_m=threshold, rng=np.random.default_rng(0))
    assert len(planes) == 3
    by_label = [int(np.bincount(labels[i], minlength=3).argmax()) for _, _, i in planes]
    assert sorted(by_label) == [0, 1, 2]  # the parallel treads are told apart
    for (n, d, inliers), k in zip(planes, by_label):
        assert np.all(labels[inliers] == k)
        assert len(inliers) >= 0.995 * n_per_plane  # a 4-sigma band holds all but ~1e-4 of the points
        assert angle_rad(n, normals[k]) <= tls_normal_bound_rad(sigma_m, len(inliers), 0.035)
        assert abs(n @ centroids[k] - d) <= N_SIGMA * sigma_m / np.sqrt(len(inliers)) + 1e-12
        assert d < 0


def test_the_same_seed_gives_the_same_planes_and_another_seed_the_same_within_the_noise() -> None:
    sigma_m = 1e-3
    points, labels, normals, _, _ = step(np.random.default_rng(5), 1000, sigma_m)
    first = hough_planes(points, threshold_m=4 * sigma_m, rng=np.random.default_rng(42))
    again = hough_planes(points, threshold_m=4 * sigma_m, rng=np.random.default_rng(42))
    other = hough_planes(points, threshold_m=4 * sigma_m, rng=np.random.default_rng(43))
    assert len(first) == len(again) == len(other) == 3
    for (n1, d1, i1), (n2, d2, i2) in zip(first, again):
        assert np.array_equal(n1, n2) and d1 == d2 and np.array_equal(i1, i2)
    key = {int(np.bincount(labels[i]).argmax()): (n, d, i) for n, d, i in first}
    for n, d, inliers in other:
        n1, d1, i1 = key[int(np.bincount(labels[inliers]).argmax())]
        # Both fits are the TLS fit of nearly the same points: they differ by the few points at the band's edge.
        assert angle_rad(n, n1) <= tls_normal_bound_rad(sigma_m, len(inliers), 0.035)
        centroid = points[inliers].mean(axis=0)  # both planes pass within the noise of it
        assert abs((n @ centroid - d) - (n1 @ centroid - d1)) <= 2 * N_SIGMA * sigma_m / np.sqrt(len(inliers))
        assert len(np.setxor1d(inliers, i1)) <= 0.01 * len(inliers)


def test_the_planes_take_disjoint_increasing_inlier_sets_and_stop_at_max_planes() -> None:
    points, _, _, _ = tower(np.random.default_rng(3), 200, margin_m=1e-3)
    planes = hough_planes(points, threshold_m=0.25e-3, rng=np.random.default_rng(1), max_planes=4)
    assert len(planes) == 4
    taken = np.concatenate([i for _, _, i in planes])
    assert len(np.unique(taken)) == len(taken)
    for _, _, inliers in planes:
        assert inliers.dtype.kind == "i" and np.all(np.diff(inliers) > 0)


def test_too_few_points_find_no_plane() -> None:
    points = np.random.default_rng(0).normal(size=(10, 3))
    assert hough_planes(points, threshold_m=1e-3, rng=np.random.default_rng(0), min_inliers=25) == []


def test_scattered_points_spend_the_budget_and_find_no_plane() -> None:
    """Uniform points in a 10 cm cube, a 0.25 mm band: no cell peaks on a plane with 25 points, and the search stops."""
    points = np.random.default_rng(0).uniform(0.0, 0.1, size=(2000, 3)) + [0.0, 0.0, 0.6]
    planes = hough_planes(points, threshold_m=0.25e-3, rng=np.random.default_rng(0), options=HoughOptions(max_trials=5000))
    assert planes == []


# ----------------------------------------------------------------- errors


@pytest.mark.parametrize(("field", "value"), [
    ("rho_step_m", 0.0), ("rho_step_m", float("nan")), ("rho_step_m", -1e-3),
    ("phi_steps", 2), ("phi_steps", 4.5), ("phi_steps", True),
    ("max_point_distance_m", -0.01), ("min_triangle_area_m2", float("inf")),
    ("smoothing_neighbours", 0), ("peak_votes", 1), ("batch", 0), ("max_trials", 0),
])
def test_bad_options_are_refused_naming_the_field(field: str, value) -> None:
    with pytest.raises(ValueError, match=f"HoughOptions.{field} must be"):
        HoughOptions(**{field: value})


def test_a_budget_below_one_batch_is_refused() -> None:
    with pytest.raises(ValueError, match=r"HoughOptions.max_trials must be at least HoughOptions.batch \(256\); got 100"):
        HoughOptions(max_trials=100)


def test_bad_arguments_are_refused() -> None:
    points = np.zeros((30, 3))
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\), got \(30, 2\)"):
        hough_planes(points[:, :2], threshold_m=1e-3, rng=rng)
    with pytest.raises(ValueError, match="points contain NaN"):
        hough_planes(np.full((30, 3), np.nan), threshold_m=1e-3, rng=rng)
    with pytest.raises(ValueError, match="threshold_m must be a finite number > 0; got 0"):
        hough_planes(points, threshold_m=0, rng=rng)
    with pytest.raises(ValueError, match="min_inliers must be an integer >= 3; got 2"):
        hough_planes(points, threshold_m=1e-3, rng=rng, min_inliers=2)
    with pytest.raises(ValueError, match="max_planes must be an integer >= 1; got 0"):
        hough_planes(points, threshold_m=1e-3, rng=rng, max_planes=0)
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator; got RandomState"):
        hough_planes(points, threshold_m=1e-3, rng=np.random.RandomState(0))


def test_an_accumulator_too_large_is_refused_naming_the_options() -> None:
    points = np.random.default_rng(0).uniform(-5.0, 5.0, size=(100, 3)) + [0.0, 0.0, 10.0]
    with pytest.raises(ValueError, match=rf"at most {MAX_CELLS}.*HoughOptions.rho_step_m.*HoughOptions.phi_steps"):
        hough_planes(points, threshold_m=1e-3, rng=np.random.default_rng(0), options=HoughOptions(rho_step_m=1e-4))
