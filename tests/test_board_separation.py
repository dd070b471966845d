"""The board search's separating-axis test (``sim.twin.board_view._separated``), against two independent answers on
random rectangles: numpy's projections one axis at a time (the form it replaced), and the polygons' true distance (the
least distance between a corner of one and an edge of the other, when neither holds a corner of the other): a gap found
along an edge normal is never more than the true distance."""

from __future__ import annotations

import numpy as np

from sim.twin.board_view import _rectangle, _separated


def _by_numpy(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    for poly in (a, b):
        for e in np.roll(poly, -1, axis=0) - poly:
            n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
            pa, pb = a @ n, b @ n
            if pa.min() - pb.max() >= gap or pb.min() - pa.max() >= gap:
                return True
    return False


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    def point_segment(p, s0, s1):
        d = s1 - s0
        t = np.clip((p - s0) @ d / (d @ d), 0.0, 1.0)
        return float(np.linalg.norm(p - (s0 + t * d)))

    # Two disjoint convex polygons: the least distance from a corner of either to an edge of the other.
    return min(point_segment(p, other[i], other[(i + 1) % len(other)]) for poly, other in ((a, b), (b, a)) for p in poly for i in range(len(other)))


def test_the_separating_axis_test_agrees_with_numpy_and_never_exceeds_the_true_distance() -> None:
    rng = np.random.default_rng(7)
    separated = 0
    for _ in range(3000):
        a = _rectangle(rng.uniform(-0.3, 0.3, 2), tuple(rng.uniform(0.02, 0.2, 2)), rng.uniform(0.0, 2 * np.pi))
        b = _rectangle(rng.uniform(-0.3, 0.3, 2), tuple(rng.uniform(0.02, 0.2, 2)), rng.uniform(0.0, 2 * np.pi))
        gap = float(rng.uniform(0.0, 0.05))
        answer = _separated(a, b, gap)
        assert answer == _by_numpy(a, b, gap)
        if answer:
            separated += 1
            assert _distance(a, b) >= gap - 1e-12
    assert 300 < separated < 2700  # both answers are exercised
