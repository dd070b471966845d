"""Plane detection by the randomized 3-D Hough transform (RHT) with a ball accumulator.

After D. Borrmann, J. Elseberg, K. Lingemann and A. Nüchter, "The 3D Hough Transform for plane detection
in point clouds: a review and a new accumulator design", 3D Research 2(2), 2011. The authors' C++ is in
3DTK (https://github.com/3DTK/3DTK): ``src/shapes/hough.cc`` (``Hough::RHT``, ``calculatePlane``,
``deletePoints``, ``calcPlane``), ``src/shapes/accumulator.cc`` and ``include/shapes/accumulator.h``
(``AccumulatorBall``, ``AccumulatorBallI``), with its defaults in ``bin/hough.cfg``. No maintained Python
package does plane Hough, hence this module.

Parametrisation (the *ball frame*)
----------------------------------
The points are first moved to a local frame: its origin is the centre of the points' bounding box, and
its z axis (the ball's pole) points from that centre towards the origin of the points' frame, the camera
(camera optical frame: x right, y down, z forward; -z if the centre is at the origin). A plane is
``n . q = rho`` in the ball frame with ``n`` on the upper hemisphere, ``n = (cos(theta) sin(phi),
sin(theta) sin(phi), cos(phi))``, ``phi`` in [0, pi/2] from the pole, ``theta`` in [0, 2 pi), and a *signed*
``rho`` in [-rho_max, rho_max]; ``(n, rho)`` and ``(-n, -rho)`` are one plane, folded onto ``n_z >= 0``.

3DTK keeps the scanner's origin, the whole sphere of normals and ``rho >= 0``. Two reasons for the change,
both from the size of the target (about 0.1 m) against its distance (0.3-2 m):

- A triple's normal error ``dn`` moves its ``rho`` by ``dn`` times the lever arm from the origin to the
  triple; from the camera that arm is the viewing distance, about ten times the target's size, so each
  plane's votes would smear over ten times more ``rho`` cells than normal cells. From the target's centre
  the smear in ``rho`` cells and in normal cells is about the same.
- Any parametrisation has a seam where one plane has two cells. With ``rho >= 0`` it is at ``rho = 0``:
  planes through the origin, which from the target's centre would be any face passing near the middle of
  the target. On the hemisphere it is the equator: faces seen edge-on from the camera, which the camera
  barely sees. A plane on the seam still gets its votes, split between two cells.

Ball accumulator
----------------
As 3DTK's ``AccumulatorBallI``: the pole is covered by one cap cell, the rest of the hemisphere by
``phi_steps - 1`` rings of equal polar step ``dphi``, and ring ``k`` is split in ``theta`` into
``round(area_k / a)`` cells, ``a`` being the cap's area, so that every cell covers about ``a`` of the sphere.
``a = dphi**2`` makes the cells square at the equator; the cap's angle and ``dphi`` are solved together
(``BallAccumulator``). ``rho`` is split into steps of ``rho_step_m``. The accumulator is one flat ``int32``
array, cell ``normal_cell * n_rho + rho_cell``; ``BallAccumulator`` is its layout (the model), the counts
are the data of one run.

Randomized Hough transform (``hough_planes``)
---------------------------------------------
As ``Hough::RHT``, in batches of ``HoughOptions.batch`` triples drawn from the caller's Generator:

1. A triple is a random point and two neighbours: the points of the cloud nearest to the first point
   moved by a random offset, uniform in a ball of radius ``max_point_distance_m`` (one KD-tree query for
   the batch, not a neighbour list per point). It is kept if its three sides are within
   ``max_point_distance_m`` (3DTK's ``MaxDist``) and its area is at least ``min_triangle_area_m2`` (in
   place of 3DTK's ``MinDist``, which lets slivers through).
2. Its plane (cross product, folded onto the hemisphere) votes +1 in its cell (``np.add.at``). Unlike
   3DTK, the plane is that of the three points' local means, each over the point and its nearest
   neighbours (``smoothing_neighbours``, 16: the noise divided by 4); the fits of step 3 use the points.
   With the raw points, a triple of 12 mm sides at 1 mm of noise has a normal about 14 deg off, and two
   parallel treads 15 mm apart (and 20 mm apart sideways) pooled the tails of their votes in the cell of
   a plane tilted between them, which peaked first in 6 of 24 draws of such a step (``tests/test_hough.py``);
   with the means, in none. On a face the mean stays on the face; it leaves it only within a few point
   spacings of an edge.
3. A cell that reaches ``peak_votes`` (3DTK's ``AccumulatorMax``) is a plane candidate. If several reach
   it in one batch, the one with most votes goes first (ties: the lower cell index), so a seed decides
   the result. 3DTK's ``deletePoints`` takes the points within ``MaxPointPlaneDist`` of the cell's centre
   plane, fits them (``calcPlane``, total least squares) and takes the points near that fit. Here the
   first plane is the total-least-squares fit to the points of the triples that voted for the cell, which
   is far closer than the cell's centre (a 2-degree cell's centre is up to 1.4 deg off, 1.7 mm at the
   target's edge against a 0.25 mm threshold): to their consensus, the voters' points within
   ``threshold_m`` of the voting triple's plane that holds the most of them, so that a triple which crossed
   an edge and fell in the cell by chance does not pull the fit. The candidate's inliers are the points
   within ``threshold_m`` of that plane, and the plane returned is their total-least-squares fit, in the
   camera frame. There is no further iteration: on a staircase each
   refit takes in more of the next step's edge and tilts further (on the three-cube target at 1 mm of
   noise, the faces tilted by up to 5 deg after ten refits, by up to 3 deg after one).
4. With ``min_inliers`` or more inliers the plane is kept, its inliers leave the cloud, the accumulator is
   reset and the rest of the batch is dropped. Otherwise the cell is closed until the next plane.
5. The search stops after ``max_planes`` planes, when fewer than ``min_inliers`` points remain, or when
   ``max_trials`` triples have been drawn since the last plane (3DTK's ``TrashMax`` counts rejected
   peaks instead).

Nothing depends on thread timing or on the iteration order of a set: the same seed and points give the
same planes, to the bit.

Limitations
-----------
- Unlike 3DTK's ``deletePoints`` this module does not split a plane into its connected parts (two coplanar
  faces are one plane); the caller does that where it matters.
- A plane's inliers are the points within ``threshold_m`` of it, so it takes a strip of that width from
  each face it meets at an edge, and the strip tilts its fit (on the three-cube target at 1 mm of noise,
  5 000-20 000 points: about 1 deg in the median, up to 2.5 deg; 0.02-0.05 deg at 0.1 mm). Refits that
  leave out the edges belong to the caller.
- Only the points' distances to a plane decide which points are its own. With a threshold of 6 mm or more
  (noise of 1.5 mm or more) against the podium's 15 mm steps, each band takes a fifth to a half of its
  neighbours' points, and the narrow faces are lost or tilted: on the tower at 2 mm, 7 of the 9 faces were
  found, tilted by up to 8 deg, and the two 15 mm strips were lost (without the local means, a plane
  cutting diagonally across the steps peaked first). Such clouds need their points grouped by normal
  first, each group searched alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Integral, Real

import numpy as np

from ..errors import DegenerateGeometryError
from ..geometry import fit_plane, matmul_rows

__all__ = ["BallAccumulator", "HoughOptions", "hough_planes", "ball_from_camera_rotation"]

#: Largest accumulator (cells) ``hough_planes`` allocates: 2**23 int32 counters are 32 MiB.
MAX_CELLS = 2**23
#: Count given to a rejected cell until the next plane, so that it cannot reach the peak again.
_CLOSED = np.iinfo(np.int32).min // 2
#: ``max_point_distance_m = None``: this fraction of the bounding-box diagonal.
POINT_DISTANCE_FRACTION = 1.0 / 8.0
#: ``min_triangle_area_m2 = None``: this fraction of ``max_point_distance_m**2``.
TRIANGLE_AREA_FRACTION = 1.0 / 50.0
#: ``rho_step_m = None``: twice the threshold, clipped to these bounds.
MIN_RHO_STEP_M, MAX_RHO_STEP_M = 2e-3, 5e-3
#: ``phi_steps = None``: normal cells of this size times ``threshold_m / max_point_distance_m`` (radians), clipped to
#: [MIN_CELL_DEG, MAX_CELL_DEG]: a triple of sides ~0.7 r with noise sigma = threshold / 4 has a normal error of ~3 sigma / r.
TRIPLE_NORMAL_ERROR = 0.75
MIN_CELL_DEG, MAX_CELL_DEG = 2.0, 10.0


@dataclass(frozen=True)
class HoughOptions:
    """Options of the randomized Hough transform (SI units; ``None`` fields are derived per call).

    Attributes
    ----------
    rho_step_m : float or None, metres
        Width of a ``rho`` cell. ``None``: ``2 * threshold_m`` clipped to [2, 5] mm. Faces 15 mm apart
        (two steps of the podium) are then at least three cells apart, and a plane's votes, whose ``rho``
        spreads by about the noise plus the normal's error times the target's radius, stay in a few cells.
    phi_steps : int or None
        Rings of the hemisphere, the polar cap included (>= 3); 45 rings make cells of 2.0 deg
        (``BallAccumulator.cell_size_rad``), 5 000 normal cells. ``None``: cells as large as a triple's
        normal error, ``0.75 * threshold_m / max_point_distance_m`` radians (the noise is about
        ``threshold_m / 4`` and a triple's sides about 0.7 of the largest), clipped to [2, 10] deg; with
        ``max_point_distance_m`` = 25 mm: 2 deg up to 0.25 mm of noise, 3.5 deg at 0.5 mm, 7 deg at 1 mm.
        Cells finer than the normals' scatter only spread a plane's votes more thinly (the local means
        scatter less, but 2.5-degree cells at 1 mm of noise took four times as long for the same planes);
        perpendicular faces are still 9 or more cells apart, parallel ones are told apart by ``rho``, and
        the plane comes from a fit, not from the cell's centre.
    max_point_distance_m : float or None, metres
        Largest side of a triple. ``None``: 1/8 of the diagonal of the points' bounding box (along the
        camera's axes; 20-25 mm for the three-cube target): large triangles give good normals, and a
        30 mm face still holds many whole triples.
    min_triangle_area_m2 : float or None, square metres
        Smallest triple area. ``None``: ``max_point_distance_m**2 / 50`` (4 % of the largest triangle with
        two sides ``max_point_distance_m``), which rejects slivers and repeated points whose normal is noise.
    smoothing_neighbours : int
        Points in the local mean at which each point votes (>= 1; 1: the raw points, as in 3DTK). Default
        16: the votes' noise is a quarter of the points', and the mean reaches 2-3 point spacings, about
        2 mm on the target's clusters, so that only the triples near an edge vote for a tilted plane.
    peak_votes : int
        Votes that make a cell a plane candidate (>= 2). Default 30 (3DTK: 100 on room-sized scans): the
        triples that cross an edge spread over thousands of cells, so a chance peak of 30 is rare, and the
        plane comes from a fit to the voters' 30 triples, not from the cell's precision. At 20 a noisy
        face's cell peaked on the next face's edge (10 deg off) on the tower at 1 mm.
    batch : int
        Triples drawn and voted at once (>= 1). Default 256: numpy's per-call cost is amortised and a batch
        is a small part of what a plane needs.
    max_trials : int
        Triples drawn without finding a new plane before the search stops (>= batch). Default 50 000,
        200 batches, 0.1-0.3 s. A plane holding a share ``f`` of the remaining points gets about ``f / 4``
        of the triples (on the tower; the others cross an edge or fail the side and area checks), and a
        share ``s`` of those falls in its peak cell (measured on the tower: 0.3-0.9 without noise, 0.2-0.35
        at 0.5 mm, 0.1-0.25 at 1 mm), so it peaks after about ``4 peak_votes / (f s)`` triples: the default
        finds planes down to 0.3-1 % of the remaining points without noise, 1-2.5 % at 1 mm, and a small
        face's share grows as the large ones leave.

    Raises
    ------
    ValueError
        A field out of range, naming the field and what was expected.
    """

    rho_step_m: float | None = None
    phi_steps: int | None = None
    max_point_distance_m: float | None = None
    min_triangle_area_m2: float | None = None
    smoothing_neighbours: int = 16
    peak_votes: int = 30
    batch: int = 256
    max_trials: int = 50_000

    def __post_init__(self) -> None:
        for name in ("rho_step_m", "max_point_distance_m", "min_triangle_area_m2"):
            value = getattr(self, name)
            if value is not None:
                _check_positive_float(f"HoughOptions.{name}", value, "or None")
        if self.phi_steps is not None:
            _check_int("HoughOptions.phi_steps", self.phi_steps, 3)
        _check_int("HoughOptions.smoothing_neighbours", self.smoothing_neighbours, 1)
        _check_int("HoughOptions.peak_votes", self.peak_votes, 2)
        _check_int("HoughOptions.batch", self.batch, 1)
        _check_int("HoughOptions.max_trials", self.max_trials, 1)
        if self.max_trials < self.batch:
            raise ValueError(f"HoughOptions.max_trials must be at least HoughOptions.batch ({self.batch}); got {self.max_trials}")


def _check_positive_float(name: str, value, alternative: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) or value <= 0:
        extra = f" {alternative}" if alternative else ""
        raise ValueError(f"{name} must be a finite number > 0{extra}; got {value!r}")


def _check_int(name: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")


@dataclass(frozen=True)
class BallAccumulator:
    """Layout of a ball accumulator over the hemisphere ``n_z >= 0`` of the ball frame and signed ``rho``.

    Cell 0 of the normals is the polar cap ``phi < phi_cap_rad``; ring ``k >= 1`` spans
    ``phi_cap_rad + (k - 1) dphi_rad <= phi < phi_cap_rad + k dphi_rad`` and is split into
    ``ring_cells[k]`` cells of equal ``theta`` width, starting at ``theta = 0``. The flat cell of a plane is
    ``normal_cell * n_rho + rho_cell``, with ``rho_cell = floor((rho + rho_max_m) / rho_step_m)``.

    Attributes
    ----------
    phi_steps : int
        Rings, the cap included (>= 3).
    rho_step_m : float, metres
        Width of a ``rho`` cell.
    rho_max_m : float, metres
        The cells cover ``rho`` in [-rho_max_m, rho_max_m]; a larger ``|rho|`` goes to the end cell.
    phi_cap_rad : float, radians
        Polar angle of the cap's rim (derived).
    dphi_rad : float, radians
        Polar step of the rings (derived).
    cell_area_sr : float, steradians
        Nominal area of a normal cell, the cap's (derived).
    ring_cells : (phi_steps,) int array
        Normal cells of each ring; ``ring_cells[0] == 1``, the cap (derived).
    ring_start : (phi_steps + 1,) int array
        First normal cell of each ring, and the number of normal cells last (derived).
    n_rho : int
        ``rho`` cells (derived).
    n_normal_cells, n_cells : int (properties)
        Normal cells, and all cells (``n_normal_cells * n_rho``).
    cell_size_rad : float, radians (property)
        ``sqrt(cell_area_sr)``, the side of a square cell.

    Raises
    ------
    ValueError
        ``phi_steps`` below 3, or a step or ``rho_max_m`` not finite and positive.
    """

    phi_steps: int
    rho_step_m: float
    rho_max_m: float
    phi_cap_rad: float = field(init=False)
    dphi_rad: float = field(init=False)
    cell_area_sr: float = field(init=False)
    ring_cells: np.ndarray = field(init=False, repr=False)
    ring_start: np.ndarray = field(init=False, repr=False)
    n_rho: int = field(init=False)

    def __post_init__(self) -> None:
        _check_int("BallAccumulator.phi_steps", self.phi_steps, 3)
        _check_positive_float("BallAccumulator.rho_step_m", self.rho_step_m)
        _check_positive_float("BallAccumulator.rho_max_m", self.rho_max_m)
        k = int(self.phi_steps)
        # Cap of area a = dphi**2 and k - 1 rings of step dphi filling the hemisphere: a fixed point
        # of dphi = (pi/2 - phi_cap(dphi)) / (k - 1), a contraction (phi_cap ~ 0.56 dphi).
        dphi = 0.5 * np.pi / k
        for _ in range(100):
            cap = float(np.arccos(1.0 - dphi * dphi / (2.0 * np.pi)))
            new = (0.5 * np.pi - cap) / (k - 1)
            if new == dphi:
                break
            dphi = new
        cap = float(np.arccos(1.0 - dphi * dphi / (2.0 * np.pi)))
        area = 2.0 * np.pi * (1.0 - np.cos(cap))
        edges = cap + dphi * np.arange(k)
        edges[-1] = 0.5 * np.pi
        ring_area = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        cells = np.concatenate([[1], np.maximum(1, np.rint(ring_area / area))]).astype(np.int64)
        cells.setflags(write=False)
        start = np.concatenate([[0], np.cumsum(cells)]).astype(np.int64)
        start.setflags(write=False)
        for name, value in (("phi_cap_rad", cap), ("dphi_rad", float(dphi)), ("cell_area_sr", float(area)), ("ring_cells", cells),
                            ("ring_start", start), ("n_rho", max(1, int(np.ceil(2.0 * self.rho_max_m / self.rho_step_m))))):
            object.__setattr__(self, name, value)

    @property
    def n_normal_cells(self) -> int:
        return int(self.ring_start[-1])

    @property
    def n_cells(self) -> int:
        return self.n_normal_cells * self.n_rho

    @property
    def cell_size_rad(self) -> float:
        return float(np.sqrt(self.cell_area_sr))

    def ring_edges_rad(self) -> np.ndarray:
        """Polar angles of the rings' edges.

        Returns
        -------
        (phi_steps + 1,) float array, radians
            ``[0, phi_cap_rad, phi_cap_rad + dphi_rad, ..., pi/2]``; ring ``k`` spans entries ``k`` and ``k + 1``.
        """
        edges = self.phi_cap_rad + self.dphi_rad * np.arange(-1, self.phi_steps, dtype=float)
        edges[0], edges[-1] = 0.0, 0.5 * np.pi
        return edges

    def normal_cell_of(self, normals_ball: np.ndarray) -> np.ndarray:
        """Normal cell of each unit normal, folded onto the upper hemisphere (``n`` and ``-n`` share a cell).

        Parameters
        ----------
        normals_ball : (M, 3) float array, unit, ball frame

        Returns
        -------
        (M,) int64 array
            Index in [0, n_normal_cells).
        """
        n = np.asarray(normals_ball, dtype=float)
        n = np.where((n[:, 2] < 0)[:, None], -n, n)
        phi = np.arctan2(np.hypot(n[:, 0], n[:, 1]), n[:, 2])
        ring = np.where(phi < self.phi_cap_rad, 0, 1 + np.floor((phi - self.phi_cap_rad) / self.dphi_rad).astype(np.int64))
        ring = np.minimum(ring, self.phi_steps - 1)
        theta = np.mod(np.arctan2(n[:, 1], n[:, 0]), 2.0 * np.pi)
        per_ring = self.ring_cells[ring]
        j = np.minimum(np.floor(theta * (per_ring / (2.0 * np.pi))).astype(np.int64), per_ring - 1)
        return self.ring_start[ring] + j

    def rho_cell_of(self, rho_m: np.ndarray) -> np.ndarray:
        """``rho`` cell of each signed distance (already folded with its normal).

        Parameters
        ----------
        rho_m : (M,) float array, metres, ball frame

        Returns
        -------
        (M,) int64 array
            Index in [0, n_rho); ``|rho| > rho_max_m`` goes to the end cell.
        """
        i = np.floor((np.asarray(rho_m, dtype=float) + self.rho_max_m) / self.rho_step_m)
        return np.clip(i, 0, self.n_rho - 1).astype(np.int64)

    def cell_of(self, normals_ball: np.ndarray, rho_m: np.ndarray) -> np.ndarray:
        """Flat cell of each plane ``n . q = rho``; a normal with ``n_z < 0`` is folded with its ``rho``.

        Parameters
        ----------
        normals_ball : (M, 3) float array, unit, ball frame
        rho_m : (M,) float array, metres, ball frame

        Returns
        -------
        (M,) int64 array
            ``normal_cell * n_rho + rho_cell``, in [0, n_cells).
        """
        n = np.asarray(normals_ball, dtype=float)
        rho = np.where(n[:, 2] < 0, -np.asarray(rho_m, dtype=float), rho_m)
        return self.normal_cell_of(n) * self.n_rho + self.rho_cell_of(rho)

    def _ring_of(self, normal_cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(normal_cells, dtype=np.int64)
        if np.any((cells < 0) | (cells >= self.n_normal_cells)):
            raise ValueError(f"normal cells must be in [0, {self.n_normal_cells}); got {cells.min()}..{cells.max()}")
        return np.searchsorted(self.ring_start, cells, side="right") - 1

    def normal_cell_bounds(self, normal_cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Polar and azimuth bounds of normal cells (the cap spans every ``theta``).

        Parameters
        ----------
        normal_cells : (M,) int array, in [0, n_normal_cells)

        Returns
        -------
        phi_lo_rad, phi_hi_rad, theta_lo_rad, theta_hi_rad : (M,) float arrays, radians

        Raises
        ------
        ValueError
            A cell out of range.
        """
        ring = self._ring_of(normal_cells)
        edges = self.ring_edges_rad()
        width = 2.0 * np.pi / self.ring_cells[ring]
        j = np.asarray(normal_cells, dtype=np.int64) - self.ring_start[ring]
        return edges[ring], edges[ring + 1], j * width, (j + 1) * width

    def normal_cell_solid_angles_sr(self) -> np.ndarray:
        """Exact solid angle of every normal cell: its ring's band area over its cells.

        Returns
        -------
        (n_normal_cells,) float array, steradians
            Sums to ``2 pi``, the hemisphere.
        """
        edges = self.ring_edges_rad()
        band = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        return np.repeat(band / self.ring_cells, self.ring_cells)

    def cell_centre(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plane at the centre of flat cells: the normal at the cell's mid ``phi`` and ``theta`` (the cap's: the pole).

        Parameters
        ----------
        cells : (M,) int array, flat cells in [0, n_cells)

        Returns
        -------
        normals_ball : (M, 3) float array, unit, ball frame, ``n_z >= 0``
        rho_m : (M,) float array, metres, ball frame
            The plane is ``normals_ball . q = rho_m``.

        Raises
        ------
        ValueError
            A cell out of range.
        """
        cells = np.asarray(cells, dtype=np.int64)
        if np.any((cells < 0) | (cells >= self.n_cells)):
            raise ValueError(f"cells must be in [0, {self.n_cells}); got {cells.min()}..{cells.max()}")
        normal_cell, rho_cell = np.divmod(cells, self.n_rho)
        phi_lo, phi_hi, theta_lo, theta_hi = self.normal_cell_bounds(normal_cell)
        phi = np.where(normal_cell == 0, 0.0, 0.5 * (phi_lo + phi_hi))
        theta = 0.5 * (theta_lo + theta_hi)
        normals = np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])
        return normals, -self.rho_max_m + (rho_cell + 0.5) * self.rho_step_m


def ball_from_camera_rotation(centre_camera: np.ndarray) -> np.ndarray:
    """Rotation from the camera frame to the ball frame, whose z axis points from ``centre_camera`` to the camera.

    Parameters
    ----------
    centre_camera : (3,) float array, metres, camera optical frame (x right, y down, z forward)
        The ball frame's origin (``hough_planes``: the centre of the points' bounding box).

    Returns
    -------
    ball_from_camera : (3, 3) float array
        Rows: the ball frame's x, y, z axes in camera coordinates (right-handed); z is ``-centre / |centre|``,
        or the camera's -z when the centre is the origin. x is the camera axis least aligned with z, made
        orthogonal to it.
    """
    c = np.asarray(centre_camera, dtype=float)
    norm = float(np.linalg.norm(c))
    z = -c / norm if norm > 0 else np.array([0.0, 0.0, -1.0])
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(z)))] = 1.0
    x = axis - (axis @ z) * z
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class _Resolved:
    """The options of one call with the derived values filled in (SI units)."""

    rho_step_m: float
    phi_steps: int
    max_point_distance_m: float
    min_triangle_area_m2: float


def _resolve(options: HoughOptions, threshold_m: float, diagonal_m: float) -> _Resolved:
    rho_step = options.rho_step_m if options.rho_step_m is not None else float(np.clip(2.0 * threshold_m, MIN_RHO_STEP_M, MAX_RHO_STEP_M))
    distance = options.max_point_distance_m if options.max_point_distance_m is not None else POINT_DISTANCE_FRACTION * diagonal_m
    area = options.min_triangle_area_m2 if options.min_triangle_area_m2 is not None else TRIANGLE_AREA_FRACTION * distance**2
    if options.phi_steps is not None:
        phi_steps = options.phi_steps
    else:
        cell = float(np.clip(TRIPLE_NORMAL_ERROR * threshold_m / distance, np.radians(MIN_CELL_DEG), np.radians(MAX_CELL_DEG)))
        phi_steps = max(3, int(round(0.5 * np.pi / cell)))
    return _Resolved(float(rho_step), int(phi_steps), float(distance), float(area))


def _check_points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or infinite values")
    return p


def _draw_triples(q: np.ndarray, tree, rng: np.random.Generator, batch: int, r: float) -> np.ndarray:
    """``(batch, 3)`` indices into ``q``: a random point and the points nearest to it moved by two offsets in the r-ball."""
    first = rng.integers(0, len(q), size=batch)
    direction = rng.standard_normal((batch, 2, 3))
    radius = r * np.cbrt(rng.random((batch, 2, 1)))
    norm = np.linalg.norm(direction, axis=2, keepdims=True)
    offset = np.divide(direction * radius, norm, out=np.zeros_like(direction), where=norm > 0)
    _, near = tree.query((q[first][:, None, :] + offset).reshape(-1, 3))
    return np.column_stack([first, near.reshape(batch, 2)])


def _triple_planes(q: np.ndarray, triples: np.ndarray, r: float, min_area: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals (K, 3), signed offsets (K,) and the rows of ``triples`` (K,) that make an acceptable triangle."""
    a, b, c = q[triples[:, 0]], q[triples[:, 1]], q[triples[:, 2]]
    ab, ac, bc = b - a, c - a, c - b
    r2 = r * r
    short = (np.einsum("ij,ij->i", ab, ab) <= r2) & (np.einsum("ij,ij->i", ac, ac) <= r2) & (np.einsum("ij,ij->i", bc, bc) <= r2)
    cross = np.cross(ab, ac)
    twice_area = np.linalg.norm(cross, axis=1)
    keep = np.flatnonzero(short & (twice_area >= 2.0 * min_area))
    n = cross[keep] / twice_area[keep, None]
    rho = np.einsum("ij,ij->i", n, (a[keep] + b[keep] + c[keep]) / 3.0)
    return n, rho, keep


def _inliers_of_voters(q: np.ndarray, voter_triples: np.ndarray, threshold_m: float) -> np.ndarray | None:
    """Increasing indices into ``q`` of the points within ``threshold_m`` of the voters' plane, or None if it is not determined.

    The voters' plane is the total-least-squares fit to the consensus of the voters' points: those within
    ``threshold_m`` of the voting triple's plane that holds the most of them (module docstring, step 3).
    """
    voters = np.unique(voter_triples)
    a, b, c = q[voter_triples[:, 0]], q[voter_triples[:, 1]], q[voter_triples[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    normals = normals[length > 0] / length[length > 0, None]  # the means made the triangle; its points may be collinear
    if not len(normals):
        return None
    offsets = np.einsum("ij,ij->i", normals, a[length > 0])
    near = np.abs(q[voters] @ normals.T - offsets) <= threshold_m  # (voter points, triples)
    consensus = voters[near[:, int(np.argmax(near.sum(axis=0)))]]
    try:
        n, d, _ = fit_plane(q[consensus])
    except DegenerateGeometryError:
        return None
    return np.flatnonzero(np.abs(matmul_rows(q, n) - d) <= threshold_m)


def hough_planes(points: np.ndarray, *, threshold_m: float, rng: np.random.Generator, min_inliers: int = 25, max_planes: int = 24,
                 options: HoughOptions = HoughOptions()) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Planes of a point cloud by the randomized Hough transform with a ball accumulator (module docstring).

    Parameters
    ----------
    points : (N, 3) float array, metres, camera optical frame (x right, y down, z forward)
        Typically the target's cluster of voxel-mean points. Nothing is assumed about the camera but that it
        sits at the origin, which decides the ball's pole and the normals' orientation.
    threshold_m : float, metres
        A point within this distance of a plane is an inlier (about 4 sigma of the noise).
    rng : numpy.random.Generator
        The only source of randomness.
    min_inliers : int
        Fewest inliers of a plane (>= 3); the search stops when fewer points remain.
    max_planes : int
        Most planes returned (>= 1).
    options : HoughOptions
        The transform's parameters.

    Returns
    -------
    list of (normal, offset_m, inliers), in the order found
        normal : (3,) float array, unit, camera optical frame, oriented towards the camera (``offset_m <= 0``).
        offset_m : float, metres; the plane is ``normal . x = offset_m``.
        inliers : (K,) int64 array, K >= min_inliers, increasing indices into ``points``; the points (among
        those no earlier plane took) within ``threshold_m`` of the fit to the cell's voters, on which the
        plane returned was fitted by total least squares (module docstring, step 3). No point is in two planes.

    Raises
    ------
    ValueError
        Points not (N, 3) or not finite; ``threshold_m``, ``min_inliers`` or ``max_planes`` out of range;
        the accumulator would exceed ``MAX_CELLS`` (a coarser ``rho_step_m`` or fewer ``phi_steps``).
    TypeError
        ``rng`` is not a ``numpy.random.Generator`` or ``options`` not ``HoughOptions``.
    """
    from scipy.spatial import cKDTree  # only this detector needs scipy.spatial; ``import calib`` stays light

    p = _check_points(points)
    _check_positive_float("threshold_m", threshold_m)
    _check_int("min_inliers", min_inliers, 3)
    _check_int("max_planes", max_planes, 1)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
    if not isinstance(options, HoughOptions):
        raise TypeError(f"options must be HoughOptions; got {type(options).__name__}")
    if len(p) < min_inliers:
        return []

    lo, hi = p.min(axis=0), p.max(axis=0)
    centre_camera = 0.5 * (lo + hi)
    ball_from_camera = ball_from_camera_rotation(centre_camera)
    q = matmul_rows(p - centre_camera, ball_from_camera.T)  # ball frame
    resolved = _resolve(options, float(threshold_m), float(np.linalg.norm(hi - lo)))
    rho_max = float(np.sqrt(np.max(np.einsum("ij,ij->i", q, q)))) + 0.5 * resolved.rho_step_m
    layout = BallAccumulator(resolved.phi_steps, resolved.rho_step_m, rho_max)
    if layout.n_cells > MAX_CELLS:
        raise ValueError(f"the accumulator would have {layout.n_cells} cells (at most {MAX_CELLS}): the points span {2 * rho_max:.3g} m "
                         f"in rho steps of {resolved.rho_step_m:.3g} m with {layout.n_normal_cells} normal cells; "
                         f"raise HoughOptions.rho_step_m or lower HoughOptions.phi_steps")
    counts = np.zeros(layout.n_cells, dtype=np.int32)
    r, min_area = resolved.max_point_distance_m, resolved.min_triangle_area_m2

    k = min(options.smoothing_neighbours, len(q))
    if k > 1:  # the triples' planes come from local means (module docstring, step 2), the fits from the points
        _, neighbours = cKDTree(q, balanced_tree=False, compact_nodes=False).query(q, k=k)
        q_vote = q[neighbours].mean(axis=1)
    else:
        q_vote = q
    planes: list[tuple[np.ndarray, float, np.ndarray]] = []
    alive = np.arange(len(p))  # indices into points of those no plane took
    while len(planes) < max_planes and len(alive) >= min_inliers:
        q_alive, q_vote_alive = q[alive], q_vote[alive]
        tree = cKDTree(q_alive, balanced_tree=False, compact_nodes=False)  # sliding midpoint: faster queries off the surface
        counts.fill(0)
        vote_cells: list[np.ndarray] = []
        vote_triples: list[np.ndarray] = []
        found = None
        trials = 0
        while found is None and trials < options.max_trials:
            triples = _draw_triples(q_alive, tree, rng, options.batch, r)
            trials += options.batch
            n, rho, keep = _triple_planes(q_vote_alive, triples, r, min_area)
            if not len(keep):
                continue
            cells = layout.cell_of(n, rho)
            np.add.at(counts, cells, 1)
            vote_cells.append(cells)
            vote_triples.append(triples[keep])
            touched = np.unique(cells)
            hot = touched[counts[touched] >= options.peak_votes]
            if not len(hot):
                continue
            all_cells, all_triples = np.concatenate(vote_cells), np.concatenate(vote_triples)
            for cell in hot[np.lexsort((hot, -counts[hot]))]:
                inliers = _inliers_of_voters(q_alive, all_triples[all_cells == cell], float(threshold_m))
                if inliers is not None and len(inliers) >= min_inliers:
                    try:
                        normal, offset, _ = fit_plane(p[alive[inliers]])
                    except DegenerateGeometryError:
                        pass
                    else:
                        found = inliers
                        break
                counts[cell] = _CLOSED
        if found is None:
            break
        if offset > 0 or (offset == 0 and normal @ ball_from_camera[2] < 0):
            normal, offset = -normal, -offset
        planes.append((normal, float(offset), alive[found]))
        keep_mask = np.ones(len(alive), dtype=bool)
        keep_mask[found] = False
        alive = alive[keep_mask]
    return planes
