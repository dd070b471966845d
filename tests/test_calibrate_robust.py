"""The calibrator's repairs and refusals on synthetic captures: touch order, subsets, bad touches, units, missing faces, uncertainty.

The capture is the noise-free synthetic one of ``test_cli_errors`` (the camera sees every +x, +y and +z face);
its vertices are located once per module and each test varies the touched points, so the tests are fast.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _synthetic import SEED, synthetic_capture

import calib
from calib import CalibrationError, DegenerateGeometryError, InputError, SolveOptions

ATOL_EXACT_M = 1e-6  # noise-free capture: RANSAC refits leave micrometre-level differences at most
ATOL_ROTATION = 1e-6
BAD_TOUCH_OFFSET_M = 3e-3  # a slipped tip: beyond the 0.5 mm outlier floor, inside the 4 mm assignment radius
SLIPPED_FAR_M = 8e-3  # beyond the assignment radius: no vertex explains the touch


@pytest.fixture(scope="module")
def target() -> calib.Target:
    return calib.load_target()


@pytest.fixture(scope="module")
def capture(target):
    touched_base, cloud_camera, base_from_camera = synthetic_capture(target, np.random.default_rng(SEED))
    located = calib.locate_vertices(cloud_camera, target=target, rng=np.random.default_rng(0))
    return touched_base, cloud_camera, base_from_camera, located


def _assert_truth(cal: calib.Calibration, base_from_camera: np.ndarray, *, atol_m: float = ATOL_EXACT_M) -> None:
    np.testing.assert_allclose(cal.base_from_camera[:3, :3], base_from_camera[:3, :3], atol=ATOL_ROTATION if atol_m == ATOL_EXACT_M else atol_m)
    np.testing.assert_allclose(cal.base_from_camera[:3, 3], base_from_camera[:3, 3], atol=atol_m)


def _random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_in_order_touches_calibrate_with_nothing_excluded(target, capture) -> None:
    touched, _, truth, located = capture
    cal = calib.calibrate_located(touched, located, target=target)
    _assert_truth(cal, truth)
    assert cal.assignment.in_declared_order and not cal.excluded and not cal.lost
    assert cal.vertex_ids.tolist() == list(range(1, 16)) and cal.rows.tolist() == list(range(1, 16))


@pytest.mark.parametrize("trial", range(4))
def test_shuffled_touch_order_is_recovered_and_reported(target, capture, trial: int) -> None:
    touched, _, truth, located = capture
    rng = np.random.default_rng(100 + trial)
    order = rng.permutation(15)
    cal = calib.calibrate_located(touched[order], located, target=target)
    _assert_truth(cal, truth)
    found = cal.assignment.vertex_of_row
    np.testing.assert_array_equal(found, order + 1)  # row k holds the touch of vertex order[k] + 1
    moved = {(r, d, f) for r, d, f in cal.assignment.relabelled}
    assert moved == {(k + 1, k + 1, int(order[k]) + 1) for k in range(15) if order[k] != k}


def test_strict_order_refuses_a_shuffled_file(target, capture) -> None:
    touched, _, _, located = capture
    order = np.arange(15)
    order[[3, 7]] = order[[7, 3]]
    with pytest.raises(InputError, match=r"out of order, and --strict-order refuses to reorder(.|\n)*row 4 is vertex 8, not 4; row 8 is vertex 4, not 8"):
        calib.calibrate_located(touched[order], located, target=target, options=SolveOptions(strict_order=True))


def test_touches_labelled_as_the_mirror_image_are_relabelled(target, capture) -> None:
    # The piece is mirror-symmetric (x <-> y): labels swapped across that mirror (2 <-> 3, 5 <-> 6, ...) fit every
    # distance, but only the true labels fit a rigid motion, and those are found.
    touched, _, truth, located = capture
    mirror = np.array([1, 3, 2, 4, 6, 5, 7, 9, 8, 10, 12, 11, 13, 15, 14]) - 1
    cal = calib.calibrate_located(touched[mirror], located, target=target)
    np.testing.assert_array_equal(cal.assignment.vertex_of_row, mirror + 1)
    _assert_truth(cal, truth)


@pytest.mark.parametrize("ids", [(1, 2, 3, 4, 7, 10, 13, 14, 15), (1, 4, 5, 6, 7, 9, 10, 12, 13, 15), tuple(range(2, 16))])
def test_a_subset_named_by_vertex_ids_calibrates(target, capture, ids) -> None:
    touched, _, truth, located = capture
    idx = np.array(ids) - 1
    cal = calib.calibrate_located(touched[idx], located, target=target, options=SolveOptions(vertex_ids=ids))
    _assert_truth(cal, truth)
    assert cal.vertex_ids.tolist() == list(ids)


def test_a_shuffled_subset_is_recovered(target, capture) -> None:
    touched, _, truth, located = capture
    ids = np.array([1, 3, 4, 6, 8, 10, 11, 13, 15])
    rows = np.random.default_rng(5).permutation(len(ids))
    declared = tuple(int(i) for i in ids)  # the user says row k is ids[k], but touched them in another order
    cal = calib.calibrate_located(touched[ids[rows] - 1], located, target=target, options=SolveOptions(vertex_ids=declared))
    _assert_truth(cal, truth)
    np.testing.assert_array_equal(cal.assignment.vertex_of_row, ids[rows])


def test_fewer_than_nine_vertices_are_refused(target, capture) -> None:
    touched, _, _, located = capture
    ids = (1, 2, 3, 4, 7, 10, 13, 14)
    with pytest.raises(InputError, match="8 touched vertices; at least 9 are needed"):
        calib.calibrate_located(touched[np.array(ids) - 1], located, target=target, options=SolveOptions(vertex_ids=ids))


@pytest.mark.parametrize("bad", [(5,), (2, 11), (13,)])
def test_bad_touches_are_found_by_vertex_number_and_excluded(target, capture, bad) -> None:
    touched, _, truth, located = capture
    wrong = touched.copy()
    wrong[np.array(bad) - 1] += BAD_TOUCH_OFFSET_M * _random_directions(np.random.default_rng(sum(bad)), len(bad))
    cal = calib.calibrate_located(wrong, located, target=target)
    assert sorted(e.vertex for e in cal.excluded) == sorted(bad)
    assert all(e.loo_residual_m > cal.outlier_threshold_m for e in cal.excluded)
    assert set(cal.vertex_ids.tolist()) == set(range(1, 16)) - set(bad)
    _assert_truth(cal, truth)


def test_a_touch_far_from_any_vertex_is_excluded(target, capture) -> None:
    touched, _, truth, located = capture
    wrong = touched.copy()
    wrong[8] += SLIPPED_FAR_M * np.array([0.0, 0.6, 0.8])
    cal = calib.calibrate_located(wrong, located, target=target)
    assert [e.vertex for e in cal.excluded] == [9]
    _assert_truth(cal, truth)


def test_a_wrong_corner_is_reassigned_or_excluded_never_used_as_declared(target, capture) -> None:
    # Row 5 touched vertex 8's corner (a wrong corner) while vertex 8 was touched too in row 8.
    touched, _, truth, located = capture
    wrong = touched.copy()
    wrong[4] = touched[7] + [0.2e-3, 0.0, 0.0]
    cal = calib.calibrate_located(wrong, located, target=target)
    assert 5 not in cal.rows.tolist() or cal.assignment.vertex_of_row[4] == 8
    assert [e.row for e in cal.excluded] == [5]
    _assert_truth(cal, truth, atol_m=1e-5)


def test_three_bad_touches_are_refused(target, capture) -> None:
    touched, _, _, located = capture
    wrong = touched.copy()
    wrong[[0, 6, 12]] += BAD_TOUCH_OFFSET_M * _random_directions(np.random.default_rng(1), 3)
    with pytest.raises(CalibrationError, match="too many touches disagree"):
        calib.calibrate_located(wrong, located, target=target)


def test_bad_touches_that_leave_too_few_vertices_are_refused(target, capture) -> None:
    touched, _, _, located = capture
    ids = tuple(range(1, 11))
    wrong = touched[:10].copy()
    wrong[[2, 5]] += BAD_TOUCH_OFFSET_M * _random_directions(np.random.default_rng(2), 2)
    with pytest.raises(CalibrationError, match="only 8 vertices remain for the fit, fewer than the minimum of 9.*excluded touches"):
        calib.calibrate_located(wrong, located, target=target, options=SolveOptions(vertex_ids=ids))


@pytest.mark.parametrize(("scale", "header", "match"), [
    (1e-3, "", "look like metres read as mm: add a line '# units: m'"),
    (1e3, "", "look like mm read as metres"),
    (25.4, "", "inches"),
    (0.8, "", r"0\.800 times the target's"),
])
def test_touched_points_in_the_wrong_unit_are_named(target, capture, scale, header, match) -> None:
    touched, _, _, located = capture
    with pytest.raises(InputError, match=match):
        calib.calibrate_located(touched * scale, located, target=target)


def test_collinear_and_coplanar_touches_are_refused(target, capture) -> None:
    touched, _, _, located = capture
    line = touched[0] + np.linspace(0, 0.1, 15)[:, None] * [1.0, 0.5, 0.2]
    with pytest.raises(DegenerateGeometryError, match="lie on one line"):
        calib.calibrate_located(line, located, target=target)
    flat = touched.copy()
    flat[:, 2] = touched[:, 2].mean()
    with pytest.raises(DegenerateGeometryError, match="lie in one plane"):
        calib.calibrate_located(flat, located, target=target)


def test_vertex_ids_are_checked(target) -> None:
    with pytest.raises(InputError, match="vertex 16 is out of range; the target '.*' has vertices 1 to 15"):
        calib.parse_vertex_ids("1,2,16", target)
    with pytest.raises(InputError, match="vertex 3 is named twice"):
        calib.parse_vertex_ids("1-5,3", target)
    with pytest.raises(InputError, match="'x' is not a vertex number"):
        calib.parse_vertex_ids("1,x", target)
    assert calib.parse_vertex_ids("1-3, 7,9-10", target).tolist() == [1, 2, 3, 7, 9, 10]


def _without_face(cloud_camera: np.ndarray, base_from_camera: np.ndarray, touched: np.ndarray, target, faces: list[str]) -> np.ndarray:
    """Drop the cloud's points on the named faces (an occlusion), using the synthetic truth to find them."""
    base_from_target = calib.rigid_transform_kabsch(target.vertices_target, touched)
    target_from_camera = calib.invert_transform(base_from_target) @ base_from_camera
    pts = calib.apply_transform(target_from_camera, cloud_camera)
    keep = np.ones(len(pts), bool)
    for name in faces:
        f = target.face_index(name)
        keep &= np.abs(pts @ target.face_normals[f] - target.face_offsets_m[f]) > 1e-6
    return cloud_camera[keep]


def test_an_occluded_face_is_derived_from_its_parallel_faces_and_reported(target, capture) -> None:
    touched, cloud, truth, _ = capture
    located = calib.locate_vertices(_without_face(cloud, truth, touched, target, ["C_top"]), target=target, rng=np.random.default_rng(0))
    cal = calib.calibrate_located(touched, located, target=target)
    _assert_truth(cal, truth)
    for vid in (1, 2, 3):
        assert "C_top" in cal.vertex_derived[list(cal.vertex_ids).index(vid)]
    report = calib.report_dict(cal)
    assert any(f["name"] == "C_top" and f["derived_from"] for f in report["faces"])


def test_a_missing_face_direction_loses_vertices_and_says_which(target, capture) -> None:
    # Without any +x face, no x-facing plane is left to derive from: the labelling itself cannot fix the piece.
    touched, cloud, truth, _ = capture
    occluded = _without_face(cloud, truth, touched, target, ["A_x", "B_x", "C_x"])
    with pytest.raises(calib.PlaneDetectionError, match="needed 3"):
        calib.locate_vertices(occluded, target=target, rng=np.random.default_rng(0))


def test_lost_vertices_are_left_out_with_their_reason(target, capture) -> None:
    touched, _, truth, located = capture
    # A capture in which vertices 1-3 were not determined (their faces gone): mark them as the locator does.
    vertices = located.vertices_camera.copy()
    vertices[:3] = np.nan
    info = dict(located.detection_info, vertex_missing_faces={1: ["C_top"], 2: ["C_top"], 3: ["C_top"]})
    partial = dataclasses.replace(located, vertices_camera=vertices, detection_info=info)
    cal = calib.calibrate_located(touched, partial, target=target)
    assert [v for v, _ in cal.lost] == [1, 2, 3] and all("C_top" in why for _, why in cal.lost)
    assert cal.vertex_ids.tolist() == list(range(4, 16))
    _assert_truth(cal, truth)
    vertices[:7] = np.nan
    with pytest.raises(CalibrationError, match=r"only 8 vertices remain.*lost in the cloud: 1 \(face C_top"):
        calib.calibrate_located(touched, dataclasses.replace(partial, vertices_camera=vertices), target=target)


def test_predicted_uncertainty_matches_monte_carlo_scatter(target, capture) -> None:
    # The model's own assumptions (independent isotropic errors per correspondence): predicted and observed agree.
    touched, _, truth, located = capture
    sigma = 0.1e-3
    rng = np.random.default_rng(7)
    errors, predicted, bounds = [], [], []
    for _ in range(300):
        cal = calib.calibrate_located(touched + rng.standard_normal(touched.shape) * sigma, located, target=target)
        u = cal.uncertainty
        errors.append(calib.apply_transform(cal.base_from_camera, [[0.0, 0.0, u.working_distance_m]])[0] - calib.apply_transform(truth, [[0.0, 0.0, u.working_distance_m]])[0])
        predicted.append(u.working_point_sigma_m)
        bounds.append(u.working_point_bound95_m)
    errors = np.array(errors)
    observed = np.sqrt(np.mean(np.sum(errors**2, axis=1)))
    ratio = np.mean(predicted) / observed
    assert 0.85 < ratio < 1.15, f"predicted {np.mean(predicted) * 1e3:.4f} mm, observed {observed * 1e3:.4f} mm"
    inside = np.mean(np.linalg.norm(errors, axis=1) <= np.array(bounds))
    assert inside == pytest.approx(0.95, abs=0.04)
