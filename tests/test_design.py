"""Generated target designs (``calib.target``): against the three-cube file, hand-counted corners and a brute-force enumeration.

The brute-force corner finder here is independent of the module's grid: it probes the closed union of the
cubes a micrometre off each candidate point, in the 8 diagonal directions, and calls the point a corner when
flipping any one axis changes what some probe sees (the point is on no flat face and no straight edge).
Lengths are mm, as in the documents, unless a name says otherwise.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import calib
from calib import InputError, load_target
from calib.target import (ARRANGEMENTS, arrangement_cubes, design_checks, design_from_cubes, design_summary,
                           design_target, faces_visible)
from calib.target import default_target_path

ATOL_M = 1e-9  # vertex positions, metres
ATOL_MM = 1e-9  # vertex on its faces, mm
ATOL_DIRECTION = 1e-9  # unit approach directions
PROBE_MM = 1e-3  # the brute force's step off a candidate point
EDGE_SETS = [(60, 45, 30), (60, 45, 30, 20), (80, 50), (70, 50, 35, 25, 15)]


def load(doc: dict, tmp_path, stem: str = "design") -> calib.Target:
    path = tmp_path / f"{stem}.json"
    path.write_text(json.dumps(doc, indent=1))
    return load_target(path)


def brute_force_corners(cubes) -> set[tuple[float, float, float]]:
    """Corners of the union above the table, found by probing around every point of the cubes' coordinate grid."""
    lo = np.array([c[2] for c in cubes], float)
    hi = lo + np.array([c[1] for c in cubes], float)[:, None]
    axes = [sorted(set(lo[:, a]) | set(hi[:, a])) for a in range(3)]
    signs = list(itertools.product((-1, 1), repeat=3))
    corners = set()
    for point in itertools.product(*axes):
        if point[2] <= 0:
            continue
        seen = {}
        for s in signs:
            probe = np.asarray(point) + PROBE_MM * np.asarray(s)
            seen[s] = any(all(lo[k, a] <= probe[a] <= hi[k, a] for a in range(3)) for k in range(len(cubes)))
        changes = [any(seen[s] != seen[tuple(-v if b == a else v for b, v in enumerate(s))] for s in signs) for a in range(3)]
        if all(changes):
            corners.add(tuple(float(v) for v in point))
    return corners


def vertex_positions_mm(doc: dict, tmp_path) -> set[tuple[float, float, float]]:
    target = load(doc, tmp_path)
    return {tuple(float(round(v * 1e3, 6)) + 0.0 for v in p) for p in target.vertices_target}


# --- the three-cube target -------------------------------------------------------------------------


def test_the_podium_60_45_30_reproduces_three_cubes_json(tmp_path) -> None:
    reference = json.loads(default_target_path().read_text())
    doc = design_target("podium", [60, 45, 30])
    assert doc["units"] == "mm"
    assert doc["cubes"] == reference["cubes"]

    def face_rows(d):
        return [(f["name"], tuple(f["normal"]), f["offset"], f["cube"]) for f in d["faces"]]

    assert set(face_rows(doc)) == set(face_rows(reference))
    assert face_rows(doc) == face_rows(reference)  # and in the file's order
    assert [v["id"] for v in doc["vertices"]] == [v["id"] for v in reference["vertices"]]
    assert [v["faces"] for v in doc["vertices"]] == [v["faces"] for v in reference["vertices"]]
    designed, reference_target = load(doc, tmp_path), load_target(default_target_path())
    np.testing.assert_allclose(designed.vertices_target, reference_target.vertices_target, atol=ATOL_M)
    np.testing.assert_allclose(designed.approach_target, reference_target.approach_target, atol=ATOL_DIRECTION)


def test_the_podium_with_back_corners_adds_the_corner_on_both_back_faces(tmp_path) -> None:
    doc = design_target("podium", [60, 45, 30], back_corners=True)
    extra = vertex_positions_mm(doc, tmp_path) - vertex_positions_mm(design_target("podium", [60, 45, 30]), tmp_path)
    assert extra == {(0.0, 0.0, 135.0)}
    (vertex,) = [v for v in doc["vertices"] if v["faces"] == ["back_x", "back_y", "C_top"]]
    assert vertex["approach"][2] > 0


def test_the_podium_summary_matches_the_readme(tmp_path) -> None:
    """README "The target": the default capture sees 9 faces; vertices 1, 4, 7, 10, 13 are on seen faces only; 15 mm apart at least."""
    summary = design_summary(design_target("podium", [60, 45, 30]))
    assert (summary["n_vertices"], summary["n_faces"], summary["n_cubes"]) == (15, 12, 3)
    assert summary["bounds_mm"]["size"] == pytest.approx([60, 60, 135], abs=ATOL_MM)
    assert sorted(summary["visible_faces"]) == sorted(f"{c}_{s}" for c in "ABC" for s in ("x", "y", "top"))
    assert summary["vertices_on_visible_faces"] == [1, 4, 7, 10, 13]
    assert summary["min_vertex_distance_mm"] == pytest.approx(15.0, abs=ATOL_MM)
    assert summary["too_close"] == [] and summary["blocked_approach"] == []
    assert summary["max_condition_number"] == pytest.approx(1.0, abs=1e-12)


# --- corners counted by hand and by brute force ---------------------------------------------------


def test_a_single_cube_has_four_top_corners(tmp_path) -> None:
    a = 50.0
    doc = design_from_cubes([("A", a, (0, 0, 0))], name="one cube", back_corners=True)
    assert vertex_positions_mm(doc, tmp_path) == {(0.0, 0.0, a), (a, 0.0, a), (0.0, a, a), (a, a, a)}
    assert sorted(f["name"] for f in doc["faces"]) == sorted(["back_x", "A_x", "back_y", "A_y", "bottom", "A_top"])
    # By default the corner on both back faces is left out, as the three-cube target does.
    assert vertex_positions_mm(design_from_cubes([("A", a, (0, 0, 0))], name="one cube"), tmp_path) == {(a, 0.0, a), (0.0, a, a), (a, a, a)}


def test_two_equal_cubes_side_by_side_are_one_box(tmp_path) -> None:
    # A 120 x 60 x 60 box: its four top corners; the joint x = 60 is on flat faces and straight edges only.
    cubes = [("A", 60, (0, 0, 0)), ("B", 60, (60, 0, 0))]
    doc = design_from_cubes(cubes, name="two cubes", back_corners=True)
    by_hand = {(0.0, 0.0, 60.0), (120.0, 0.0, 60.0), (0.0, 60.0, 60.0), (120.0, 60.0, 60.0)}
    assert vertex_positions_mm(doc, tmp_path) == by_hand == brute_force_corners(cubes)
    faces = {f["name"]: (f["cube"], f["offset"]) for f in doc["faces"]}
    assert faces == {"back_x": ("A", 0), "B_x": ("B", 120), "back_y": ("AB", 0), "AB_y": ("AB", 60),
                     "bottom": ("AB", 0), "AB_top": ("AB", 60)}


def test_an_l_of_three_equal_cubes_has_six_top_corners_one_of_them_reflex(tmp_path) -> None:
    cubes = [("A", 60, (0, 0, 0)), ("B", 60, (60, 0, 0)), ("C", 60, (0, 60, 0))]
    doc = design_from_cubes(cubes, name="L", back_corners=True)
    by_hand = {(0.0, 0.0, 60.0), (120.0, 0.0, 60.0), (120.0, 60.0, 60.0), (60.0, 60.0, 60.0), (60.0, 120.0, 60.0), (0.0, 120.0, 60.0)}
    assert vertex_positions_mm(doc, tmp_path) == by_hand == brute_force_corners(cubes)
    (reflex,) = [v for v in doc["vertices"] if v["faces"] == ["C_x", "B_y", "ABC_top"]]
    assert reflex["approach"][2] > 0


@pytest.mark.parametrize("arrangement", sorted(ARRANGEMENTS))
@pytest.mark.parametrize("edges", EDGE_SETS, ids=lambda e: "/".join(map(str, e)))
def test_every_arrangement_has_the_brute_force_corners(tmp_path, arrangement: str, edges) -> None:
    cubes = arrangement_cubes(arrangement, edges)
    doc = design_target(arrangement, edges, back_corners=True)
    assert vertex_positions_mm(doc, tmp_path) == brute_force_corners(cubes)


# --- every arrangement loads and is touchable -----------------------------------------------------


@pytest.mark.parametrize("arrangement", sorted(ARRANGEMENTS))
@pytest.mark.parametrize("edges", EDGE_SETS, ids=lambda e: "/".join(map(str, e)))
def test_every_arrangement_loads_and_its_vertices_are_touchable(tmp_path, arrangement: str, edges) -> None:
    doc = design_target(arrangement, edges)
    target = load(doc, tmp_path)
    assert 6 <= target.n_vertices <= 30
    assert target.vertex_ids.tolist() == list(range(1, target.n_vertices + 1))
    faces = {f["name"]: f for f in doc["faces"]}
    for vertex, position_m in zip(doc["vertices"], target.vertices_target):
        assert len(vertex["faces"]) == 3
        for name in vertex["faces"]:
            normal = np.asarray(faces[name]["normal"], float)
            assert normal @ (position_m * 1e3) == pytest.approx(faces[name]["offset"], abs=ATOL_MM), f"vertex {vertex['id']} off {name}"
        assert vertex["approach"][2] > 0, f"vertex {vertex['id']}: approach not tilted up"
    heights = target.vertices_target[:, 2]
    assert np.all(heights > 0) and np.all(np.diff(heights) <= 0)  # top down
    rows = design_checks(doc)
    assert all(r["approach_clear"] for r in rows), [r["id"] for r in rows if not r["approach_clear"]]
    assert all(r["condition_number"] == pytest.approx(1.0, abs=1e-12) for r in rows)
    assert len({f["name"] for f in doc["faces"]}) == len(doc["faces"])
    assert json.loads(json.dumps(doc)) == doc


def test_arrangement_edges_are_taken_largest_first() -> None:
    assert arrangement_cubes("podium", [30, 60, 45]) == arrangement_cubes("podium", [60, 45, 30])
    assert [c[1] for c in arrangement_cubes("staircase", [20, 60, 45])] == [60, 45, 20]


# --- the checks -----------------------------------------------------------------------------------


def test_design_checks_flag_vertices_closer_than_10_mm() -> None:
    rows = design_checks(design_target("podium", [60, 55, 50]))  # 5 mm steps
    close = [r for r in rows if r["too_close"]]
    # (50, 0, 115) and (55, 0, 115) are 5 mm apart; (50, 50, 115) and (55, 55, 115) 5 sqrt(2) mm.
    assert close and all(r["nearest_distance_mm"] < 10.0 for r in close)
    assert min(r["nearest_distance_mm"] for r in close) == pytest.approx(5.0, abs=ATOL_MM)
    assert max(r["nearest_distance_mm"] for r in close) == pytest.approx(5.0 * np.sqrt(2), abs=ATOL_MM)
    assert not any(r["too_close"] for r in design_checks(design_target("podium", [60, 45, 30])))


def test_faces_visible_sees_through_nothing() -> None:
    # A low cube A behind a tall one B, joined by a lower cube C: seen from +x and above at 45 degrees,
    # B hides A's front face and C's top entirely; seen from above, C's top is clear.
    cubes = [("A", 30, (0, 0, 0)), ("C", 20, (30, 0, 0)), ("B", 60, (50, 0, 0))]
    doc = design_from_cubes(cubes, name="hidden")
    seen = faces_visible(doc, (1, 0, 1))
    assert "A_x" in {f["name"] for f in doc["faces"]} and "A_x" not in seen and "C_top" not in seen
    assert {"A_top", "B_x", "B_top"} <= set(seen)
    assert "C_top" in faces_visible(doc, (0, 0, 1))
    assert faces_visible(doc, (0, 0, 1)) == ["A_top", "C_top", "B_top"]
    assert faces_visible(doc, (0, 0, -1)) == []  # the table hides everything from below, the bottom too


# --- refusals -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("cubes", "match"), [
    pytest.param([("A", 60, (0, 0, 0)), ("B", 30, (50, 0, 0))], "cubes 'A' and 'B' overlap in volume", id="overlap"),
    pytest.param([("A", 60, (0, 0, 0)), ("B", 30, (0, 0, 80))], "cube 'B' is floating", id="floating"),
    pytest.param([("A", 60, (0, 0, 0)), ("B", 30, (60, 60, 0))], "cube 'B' touches 'A' only along an edge or at a corner", id="edge-contact"),
    pytest.param([("A", 60, (0, 0, 0)), ("B", 30, (60, 60, 60))], "cube 'B' touches 'A' only along an edge or at a corner", id="corner-contact"),
    pytest.param([("A", 60, (0, 0, 10))], "must rest on the table", id="above-the-table"),
    pytest.param([("A", 60, (0, 0, 0)), ("B", 0, (60, 0, 0))], "cube 'B': edge must be a positive number", id="zero-edge"),
    pytest.param([("A", 60, (0, 0, 0)), ("A", 30, (60, 0, 0))], "names must be unique", id="duplicate-name"),
    pytest.param([("A", 60, (0, 0))], "cube 'A': min corner must be", id="short-corner"),
    pytest.param([("A", 60, (0, 0, 0)), ("B", 30, (60.05, 0, 0))], "closer than 0.1 mm", id="sliver"),
    pytest.param([], "non-empty list", id="no-cubes"),
])
def test_design_from_cubes_refuses_bad_pieces(cubes, match: str) -> None:
    with pytest.raises(InputError, match=match):
        design_from_cubes(cubes, name="bad")


@pytest.mark.parametrize(("arrangement", "edges", "match"), [
    pytest.param("spiral", [60, 45, 30], "unknown arrangement 'spiral'; expected one of: podium, staircase, l, pyramid, tower, offset-stack", id="name"),
    pytest.param("podium", [60], "needs 2 to 5 cube edges, got 1", id="one-edge"),
    pytest.param("tower", [60, 50, 40, 30, 20, 10], "needs 2 to 5 cube edges, got 6", id="six-edges"),
    pytest.param("l", [60, -45], "edges must be positive numbers", id="negative"),
])
def test_design_target_refuses_bad_arrangements(arrangement: str, edges, match: str) -> None:
    with pytest.raises(InputError, match=match):
        design_target(arrangement, edges)


def test_the_checks_refuse_a_document_load_target_refuses() -> None:
    doc = design_target("podium", [60, 45, 30])
    doc["vertices"][0]["approach"] = [-1, -1, -1]  # into the piece
    with pytest.raises(InputError, match="design 'podium 60/45/30': vertices \\[1\\] are not on the piece's surface"):
        design_checks(doc)
