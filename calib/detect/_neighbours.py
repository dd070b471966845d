"""A cloud's voxels and neighbourhoods: voxel downsampling, k nearest neighbours on a voxel grid, local covariances
(normals) and the cloud's point noise estimated from them. Metres, camera optical frame.
"""

from __future__ import annotations

import numpy as np

__all__ = ["voxel_downsample", "estimate_noise_sigma"]


#: Points keyed at once by ``_voxelize``.
_VOXEL_BLOCK = 65536


def _unique_inverse(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(values, return_inverse=True)`` for non-negative int64 values.

    With each value's position packed into its low bits, a plain sort (much faster than an argsort)
    orders them and carries the permutation along.
    """
    n = len(values)
    bits = max(int(n - 1).bit_length(), 1)
    if n == 0 or int(values.max()).bit_length() + bits > 62:
        return np.unique(values, return_inverse=True)
    packed = values << bits
    packed |= np.arange(n)
    packed.sort()
    order = packed & ((1 << bits) - 1)
    packed >>= bits
    new = np.empty(n, bool)
    new[0] = True
    np.not_equal(packed[1:], packed[:-1], out=new[1:])
    inverse = np.empty(n, np.intp)
    inverse[order] = np.cumsum(new) - 1
    return packed[new], inverse


def _voxelize(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``voxel_downsample`` with the grid: ``(voxel_points (M,3), voxel_of_point (N,), keys (M,), dims (3,))``.

    ``keys`` are the voxels' flat keys ``(i * dims[1] + j) * dims[2] + k``, increasing.
    """
    points = np.asarray(points, float)
    n = len(points)
    # Per column and in blocks: numpy's axis-0 reductions of an (N,3) array are slow, and blocks keep the
    # temporaries in cache. floor((p - lo) / voxel) is monotone in p, so its maximum is that of the maximum.
    lo = np.array([points[:, k].min() for k in range(3)])
    hi = np.array([points[:, k].max() for k in range(3)])
    dims = np.floor((hi - lo) / voxel_m).astype(np.int64) + 1
    flat = np.empty(n, np.int64)
    exact = float(np.prod(dims.astype(float))) < 2.0**53  # integer arithmetic in float64 is exact below 2^53
    for s in range(0, n, _VOXEL_BLOCK):
        q = points[s:s + _VOXEL_BLOCK] - lo
        q /= voxel_m
        np.floor(q, out=q)
        if exact:
            f = q[:, 0] * float(dims[1])
            f += q[:, 1]
            f *= float(dims[2])
            f += q[:, 2]
        else:
            f = q[:, 0].astype(np.int64)
            f *= dims[1]
            f += q[:, 1].astype(np.int64)
            f *= dims[2]
            f += q[:, 2].astype(np.int64)
        flat[s:s + _VOXEL_BLOCK] = f
    # Consecutive points of an organised cloud often share a voxel: sort the runs of equal keys, not the points.
    first = np.empty(n, bool)
    first[:1] = True
    np.not_equal(flat[1:], flat[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    keys, voxel_of_run = _unique_inverse(flat[starts])
    inverse = np.repeat(voxel_of_run, np.diff(starts, append=n))
    counts = np.bincount(inverse, minlength=len(keys))
    sums = np.column_stack([np.bincount(inverse, points[:, k], len(keys)) for k in range(3)])
    return sums / counts[:, None], inverse, keys, dims


def voxel_downsample(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Average points per voxel. Returns ``(voxel_points (M,3), voxel_of_point (N,))``.

    The voxels come in the order of their flat key (x slowest, z fastest), each the mean of its
    points summed in the order of the input.
    """
    ds, inverse, _, _ = _voxelize(points, voxel_m)
    return ds, inverse


def _covariances(points: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """(Q,3,3) covariances of neighbourhoods ((Q,k) indices), by Open3D's ``ComputeCovariance`` formula.

    Open3D sums the nine cumulants over the neighbours in their order and takes E[xy] - E[x]E[y];
    doing the same here gives its numbers to the bit, for the points that are needed only.
    """
    q, k = neighbours.shape
    if k < 3:
        return np.broadcast_to(np.eye(3), (q, 3, 3)).copy()
    acc = np.zeros((9, q))
    for j in range(k):
        x, y, z = points[neighbours[:, j]].T
        acc[0] += x
        acc[1] += y
        acc[2] += z
        acc[3] += x * x
        acc[4] += x * y
        acc[5] += x * z
        acc[6] += y * y
        acc[7] += y * z
        acc[8] += z * z
    acc /= float(k)
    mx, my, mz = acc[0], acc[1], acc[2]
    cov = np.empty((q, 3, 3))
    cov[:, 0, 0] = acc[3] - mx * mx
    cov[:, 1, 1] = acc[6] - my * my
    cov[:, 2, 2] = acc[8] - mz * mz
    cov[:, 0, 1] = cov[:, 1, 0] = acc[4] - mx * my
    cov[:, 0, 2] = cov[:, 2, 0] = acc[5] - mx * mz
    cov[:, 1, 2] = cov[:, 2, 1] = acc[7] - my * mz
    return cov


def _squared_distances(xyz: tuple[np.ndarray, np.ndarray, np.ndarray], i: np.ndarray | None, j) -> np.ndarray:
    """|p_i - p_j|^2 from the coordinate columns ``xyz``, summed x, y, z in that order as nanoflann
    (Open3D's KD-tree) sums it. ``i``: an index array, or None for every point; ``j``: an index array
    or one point as a tuple (x, y, z)."""
    out = None
    for axis, c in enumerate(xyz):
        d = (c if i is None else c[i]) - (c[j] if isinstance(j, np.ndarray) else j[axis])
        d *= d
        out = d if out is None else np.add(out, d, out=out)
    return out


class _Neighbours:
    """Exact nearest neighbours among (M,3) points.

    For the means of a voxel grid (``keys``, ``dims`` and ``voxel_m`` of ``_voxelize``), neighbours
    are looked up in the voxels around a point: a point outside the r voxels around a point's own
    voxel is at least r voxel edges away, so the nearest ones found closer than that are the
    nearest in the whole cloud. Where the grid does not decide (sparse neighbourhoods, isolated
    points), a brute-force search or Open3D's KD-tree (nanoflann) answers, and always for other
    point sets. Distances are summed as nanoflann sums them: every route gives the same neighbours,
    in the same order, and the same distances, to the bit.
    """

    #: Voxels searched on each side of a point's voxel for its k nearest neighbours.
    BLOCK_VOXELS = 3
    #: Voxels searched first, on each side (``knn``).
    FIRST_BLOCK_VOXELS = 2
    #: At most this many point-to-point distances per brute-force search.
    BRUTE_FORCE_PAIRS = 4_000_000

    def __init__(self, points: np.ndarray, *, keys: np.ndarray | None = None, dims: np.ndarray | None = None, voxel_m: float | None = None):
        self.points = np.ascontiguousarray(points, float)
        self.xyz = tuple(np.ascontiguousarray(self.points[:, k]) for k in range(3))
        self.keys, self.dims, self.voxel_m = keys, dims, voxel_m
        self._index = None
        self._nearest_squared = None

    # -- KD-tree and brute force --------------------------------------------------------------
    def _kd_knn(self, rows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        from ..o3d_loader import o3d
        if self._index is None:
            self._index = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(self.points))
            self._index.knn_index()
        idx, d2 = self._index.knn_search(o3d.core.Tensor(self.points[rows]), k)
        return idx.numpy().astype(np.intp), d2.numpy()

    def _exhaustive_knn(self, rows: np.ndarray, k: int) -> np.ndarray:
        if len(rows) * len(self.points) > self.BRUTE_FORCE_PAIRS or self._index is not None:
            return self._kd_knn(rows, k)[0]
        out = np.empty((len(rows), k), np.intp)
        for q, row in enumerate(rows):
            d2 = _squared_distances(self.xyz, None, tuple(self.points[row]))
            part = np.argpartition(d2, k - 1)[:k]
            out[q] = part[np.argsort(d2[part], kind="stable")]
        return out

    # -- k nearest ------------------------------------------------------------------------------
    def knn(self, rows: np.ndarray, k: int) -> np.ndarray:
        """(Q,k) indices of the k nearest points of each row (the row itself first), nearest first."""
        rows = np.asarray(rows, np.intp)
        k = min(k, len(self.points))
        if self.keys is None or len(rows) == 0:
            return self._kd_knn(rows, k)[0]
        radius = self.BLOCK_VOXELS
        out = np.empty((len(rows), k), np.intp)
        todo = np.argsort(self.keys[rows], kind="stable")  # in key order, the searches stay local
        # Skip the grid where the points are too sparse for k of them to lie within its block.
        if self.median_nearest_distance() < 0.8 * self.voxel_m:
            # The smaller block first (125 voxels, not 343): it decides most rows of a dense cloud; the rows it
            # does not decide go to the full block. The k nearest a block decides are the cloud's k nearest, whichever
            # block decided them.
            for r in (self.FIRST_BLOCK_VOXELS, radius):
                if not len(todo):
                    break
                nearest, decided = self._grid_knn(rows[todo], k, r)
                out[todo[decided]] = nearest[decided]
                todo = todo[~decided]
        if len(todo):
            out[todo] = self._exhaustive_knn(rows[todo], k)
        return out

    def _columns(self):
        """``(column (M,), first (C+1,) or None)``: each point's column of voxels (x and y index), and where each
        column's points start in key order (None if the grid has too many columns for a table)."""
        if not hasattr(self, "_column_table"):
            d0, d1, d2 = (int(v) for v in self.dims)
            column = self.keys // d2
            first = None
            if d0 * d1 <= max(8 * len(self.keys), 1 << 22):
                first = np.zeros(d0 * d1 + 1, np.intp)
                np.cumsum(np.bincount(column, minlength=d0 * d1), out=first[1:])
            self._column_table = (column, first)
        return self._column_table

    def _column_span(self, rows: np.ndarray, shift: int, layers: int, slots: int) -> tuple[np.ndarray, np.ndarray]:
        """``(start, count)``: for each row, a run of consecutive points (in key order) holding every point of the
        column ``shift`` columns away that lies within ``layers`` voxels of the row's layer, ``count <= slots``.

        A column of at most ``slots`` points is taken whole (points beyond the layers are harmless extra
        candidates); in a longer one the layers are searched for.
        """
        keys = self.keys
        d2 = int(self.dims[2])
        column, first = self._columns()
        if first is None:
            long = np.arange(len(rows))
            start = np.zeros(len(rows), np.intp)
            count = np.zeros(len(rows), np.intp)
        else:
            other = column[rows] + shift
            inside = (other >= 0) & (other < len(first) - 1)
            other = np.where(inside, other, 0)
            start = first[other]
            count = np.where(inside, first[other + 1] - start, 0)
            long = np.flatnonzero(count > slots)
        if len(long):
            lo = keys[rows[long]] + (shift * d2 - layers)
            start[long] = np.searchsorted(keys, lo)
            count[long] = np.searchsorted(keys, lo + 2 * layers, side="right") - start[long]
        return start, count

    def _block(self, rows: np.ndarray, radius: int) -> np.ndarray:
        """(Q, (2r+1)^3) indices of points including all those in the voxels within ``radius`` of each row's voxel, -1 for none."""
        d1 = int(self.dims[1])
        span = 2 * radius + 1
        out = np.full((len(rows), span**3), -1, np.intp)
        slot = 0
        for di in range(-radius, radius + 1):
            for dj in range(-radius, radius + 1):
                start, count = self._column_span(rows, di * d1 + dj, radius, span)
                for t in range(span):
                    out[:, slot] = np.where(t < count, start + t, -1)
                    slot += 1
        return out

    def _grid_knn(self, rows: np.ndarray, k: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest in the block of ``radius`` voxels around each row's voxel, and whether that decides them."""
        cand = self._block(rows, radius)
        qi, ci = np.nonzero(cand >= 0)
        d2 = np.full(cand.shape, np.inf)
        d2[qi, ci] = _squared_distances(self.xyz, rows[qi], cand[qi, ci])
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        pd2 = np.take_along_axis(d2, part, axis=1)
        order = np.argsort(pd2, axis=1, kind="stable")
        nearest = np.take_along_axis(np.take_along_axis(cand, part, axis=1), order, axis=1)
        decided = np.take_along_axis(pd2, order, axis=1)[:, -1] < (0.999 * radius * self.voxel_m) ** 2
        return nearest, decided

    # -- nearest other point ----------------------------------------------------------------------
    def median_nearest_distance(self) -> float:
        """Median over the points of the distance to the nearest other point (Open3D's ``compute_nearest_neighbor_distance``)."""
        m = len(self.points)
        if m < 2:
            return 0.0
        if self.keys is not None:
            if self._nearest_squared is None:
                self._nearest_squared = self._grid_nearest_squared()
            best = self._nearest_squared
            decided = best < (0.999 * self.voxel_m) ** 2
            # An undecided point is at least a voxel edge from every other point, farther than any decided
            # one: it only counts for the rank, as long as the middle of the sorted distances is decided.
            if np.count_nonzero(decided) >= m // 2 + 1:
                return float(np.median(np.where(decided, np.sqrt(best), np.inf)))
        return float(np.median(np.sqrt(self._kd_knn(np.arange(m), 2)[1][:, 1])))

    def _grid_nearest_squared(self) -> np.ndarray:
        """(M,) squared distance to the nearest other point in the 26 voxels around each point's (inf if none).

        Half of the 26 offsets are visited; each pair found serves both its ends. A neighbouring column of
        voxels (same x and y index but one) with at most three voxels is taken whole (extra candidates
        are harmless); in a longer one the three voxels next to the point's are searched for.
        """
        keys, m = self.keys, len(self.keys)
        d1 = int(self.dims[1])
        best = np.full(m, np.inf)

        def visit(i: np.ndarray, j: np.ndarray) -> None:
            dist = _squared_distances(self.xyz, i, j)
            best[i] = np.minimum(best[i], dist)  # i is unique in a visit; j may repeat
            np.minimum.at(best, j, dist)

        i = np.flatnonzero(keys[1:] == keys[:-1] + 1)  # the next voxel of the same column
        visit(i, i + 1)
        everyone = np.arange(m)
        for di, dj in ((0, 1), (1, -1), (1, 0), (1, 1)):
            start, count = self._column_span(everyone, di * d1 + dj, 1, 3)
            for t in range(3):
                i = np.flatnonzero(count > t)
                visit(i, start[i] + t)
        return best


def _noise_sigma(neighbours: _Neighbours, *, knn: int, rng: np.random.Generator, sample: int) -> float:
    points = neighbours.points
    idx = rng.choice(len(points), size=min(sample, len(points)), replace=False)
    lam = np.linalg.eigvalsh(_covariances(points, neighbours.knn(idx, knn)))[:, 0]
    # A k-point fit absorbs 3 degrees of freedom: rescale the variance.
    return float(np.sqrt(max(np.median(lam), 0.0) * knn / max(knn - 3, 1)))


def estimate_noise_sigma(points: np.ndarray, *, knn: int = 16, rng: np.random.Generator, sample: int = 4000) -> float:
    """Median orthogonal scatter of local neighbourhoods (metres): the cloud's depth noise on smooth surfaces.

    The scatter is measured at ``sample`` points drawn from ``rng``, each over its ``knn`` nearest
    neighbours in the whole cloud (Open3D's covariance of the neighbourhood, computed for those
    points only).
    """
    return _noise_sigma(_Neighbours(points), knn=knn, rng=rng, sample=sample)
