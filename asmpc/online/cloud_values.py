"""J_i = cost_i + V(A p_i) at every cloud point, for an affine map A given each step.

This is the runtime's hot path (SPEC §5–§6): the same Kuhn simplex interpolation as
:class:`asmpc.numerics.SimplexInterpolator`, to rounding (a test holds the two together),
rearranged so that one step is ten numpy calls on preallocated buffers:

1. ``Y = E @ [p; 1]`` — one product gives the points in grid units, g = A [p; 1], and
   the pairwise differences g_i - g_j (E = [I; D] A, D the pair-difference rows);
2. ``Z = floor(Y)`` — the cell of each point *and* the simplex: with f = g - floor(g),
   [f_i >= f_j] = floor(g_i - g_j) - (floor g_i - floor g_j) + 1, integers all;
3. ``f = g - floor(g)``;
4. ``idx = K @ Z`` — every vertex index is linear in Z (the table of vertex offsets per
   simplex becomes a matrix), then cast to integers;
5. one gather of V at 2n + 1 vertices per point: the base vertex and, for every axis i,
   the two vertices of the simplex's edge along i (a_i -> a_i + e_i);
6. V(p) = V(base) + Σ_i f_i (V(a_i + e_i) - V(a_i)) — by parts, no sorted fractions —
   and J = that + cost as one (n + 2)-term weighted row sum; then argmin by the caller.

Clamping (non-periodic axes, "edge extension") and wrapping (periodic axes) are replaced by
a *halo*: V is padded once, at setup, with its edge values resp. its periodic copies, wide
enough for every coordinate the caller promised (``g_low``/``g_high``). That is exactly the
clamped/wrapped interpolant: inside a halo cell V does not vary along the padded axis,
and the Kuhn interpolant of such values is the lower-dimensional one at the clamped point.

Ties: f_i = f_j exactly gives a consistent order (lower axis first). Rounding can order
two fractions that differ by ~1e-14 the other way, which moves the value by a rounding
amount; three fractions equal to ~1e-14 at once (probability ~1e-28 per point) could give
a non-simplex path whose value is still a finite combination of the cell's corners.

No allocation happens in :meth:`CloudValues.values`: every array is set up once (embedded
style) and the result is a view that the next call overwrites.
"""

from __future__ import annotations

import itertools

import numpy as np

from asmpc.numerics.grid import GridSpec


def halo_table(grid: GridSpec, V: np.ndarray, pad_lo, pad_hi) -> np.ndarray:
    """V padded by ``pad_lo``/``pad_hi`` nodes per axis: periodic copies on periodic axes,
    edge values on the others (the clamp of the bounded interpolant)."""
    out = np.asarray(V, dtype=np.float64).reshape(grid.shape)
    for ax in range(grid.ndim):
        lo, hi, n = int(pad_lo[ax]), int(pad_hi[ax]), grid.shape[ax]
        idx = np.arange(-lo, n + hi)
        idx = idx % n if grid.periodic[ax] else np.clip(idx, 0, n - 1)
        out = np.take(out, idx, axis=ax)
    return np.ascontiguousarray(out)


def _vertex_matrix(n: int, strides: np.ndarray):
    """Pair-difference rows D (m, n) and the vertex-index matrix K (2n+1, n+m+1).

    Z = [floor g (n rows); floor(D g) (m rows); 1]. Index rows of K @ Z: a_0..a_{n-1} (the
    simplex vertex where the path steps along axis i), then b_i = a_i + stride_i, then the
    base vertex. Derivation in the module docstring: H_p = floor(D g)_p - (D floor g)_p + 1
    is 1 when axis i of pair p = (i, j) comes first, and a_q = Σ_{r before q} stride_r.
    """
    pairs = list(itertools.combinations(range(n), 2))
    m = len(pairs)
    D = np.zeros((m, n))
    for p, (i, j) in enumerate(pairs):
        D[p, i], D[p, j] = 1.0, -1.0
    s = strides.astype(np.float64)
    W = np.zeros((n, m))        # a = W @ H + c
    c = np.zeros(n)
    for p, (i, j) in enumerate(pairs):
        W[j, p] += s[i]         # i before j (H_p = 1) adds stride_i to a_j
        W[i, p] -= s[j]         # j before i (H_p = 0) adds stride_j to a_i ...
        c[i] += s[j]            # ... as stride_j * (1 - H_p)
    K = np.zeros((2 * n + 1, n + m + 1))
    for q in range(n):
        row = np.concatenate([s - (W @ D)[q], W[q], [W[q].sum() + c[q]]])
        K[q] = row
        K[n + q] = row
        K[n + q, -1] += s[q]
    K[2 * n, :n] = s
    return D, K


class _Chunk:
    """Preallocated buffers for one slice of the cloud (the budget is checked between)."""

    def __init__(self, n, m, points_h, cost):
        N = points_h.shape[1]
        self.points_h = points_h                    # (n+1, N): [p; 1], body frame
        self.Y = np.empty((n + m, N))
        self.Z = np.ones((n + m + 1, N))            # last row stays 1
        self.f = np.empty((n, N))
        self.idx_f = np.empty((2 * n + 1, N))
        self.idx = np.empty((2 * n + 1, N), dtype=np.intp)
        self.vals = np.empty((2 * n + 2, N))        # gathered V rows, then cost (fixed)
        self.vals[2 * n + 1] = cost
        self.J = np.empty(N)


class HaloTable:
    """V padded once (see :func:`halo_table`) for clouds whose grid-unit coordinates stay in
    [``g_low``, ``g_high``] (n,) [nodes], with the vertex-index matrices of its layout.

    Several clouds over one value function (e.g. one cloud per initial body velocity) can
    share one HaloTable sized for the widest of them.
    """

    def __init__(self, grid: GridSpec, V: np.ndarray, g_low, g_high):
        n = grid.ndim
        g_low, g_high = _bounds(n, g_low, g_high)
        shape = np.asarray(grid.shape)
        # base = floor(g) in [floor(low), floor(high)]; its far vertex one node further
        self.pad_lo = np.maximum(0, -np.floor(g_low).astype(int) + 1)
        self.pad_hi = np.maximum(0, np.floor(g_high).astype(int) + 3 - shape)
        self.grid, self.n = grid, n
        self.table = halo_table(grid, V, self.pad_lo, self.pad_hi)
        self.table.setflags(write=False)
        self.flat = self.table.reshape(-1)
        pstrides = np.ones(n, dtype=np.int64)
        for i in range(n - 2, -1, -1):
            pstrides[i] = pstrides[i + 1] * self.table.shape[i + 1]
        self.D, self.K = _vertex_matrix(n, pstrides)
        self.L = np.vstack([np.eye(n), self.D])      # E = L @ A: grid units and their differences
        self.offset = self.pad_lo.astype(float)       # grid units -> padded grid units

    def covers(self, g_low, g_high) -> bool:
        """True if every coordinate in [g_low, g_high] lands inside the halo."""
        g_low, g_high = _bounds(self.n, g_low, g_high)
        shape = np.asarray(self.grid.shape)
        return bool(np.all(np.floor(g_low) + self.pad_lo >= 0)
                    and np.all(np.floor(g_high) + 1 <= shape - 1 + self.pad_hi))


def _bounds(n, g_low, g_high):
    g_low, g_high = np.asarray(g_low, float).reshape(-1), np.asarray(g_high, float).reshape(-1)
    if g_low.shape != (n,) or g_high.shape != (n,):
        raise ValueError(f"grid-unit bounds must have {n} entries each")
    if not (np.all(np.isfinite(g_low)) and np.all(np.isfinite(g_high))):
        raise ValueError("grid-unit bounds of the cloud must be finite")
    return g_low, g_high


class CloudValues:
    """cost_i + V(A [p_i; 1]) for every cloud point p_i, A an (n, n+1) affine map to grid units.

    ``points`` (N, n) and ``cost`` (N,) are the stored cloud; ``g_low``/``g_high`` (n,) bound
    the grid-unit coordinates [nodes] any map passed to :meth:`set_map` can produce (the
    caller's promise: it checks the sampled state against the table first), and ``halo``
    must cover them (checked here, once). ``chunk_size`` splits the cloud for budget checks
    between chunks.
    """

    def __init__(self, halo: HaloTable, points: np.ndarray, cost: np.ndarray, g_low, g_high,
                 chunk_size: int = 4096):
        n = halo.n
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != n:
            raise ValueError(f"cloud points must be (N, {n}), got {pts.shape}")
        cost = np.asarray(cost, dtype=np.float64)
        if cost.shape != (len(pts),):
            raise ValueError(f"cloud cost must be ({len(pts)},), got {cost.shape}")
        if not halo.covers(g_low, g_high):
            raise ValueError("the halo table does not cover this cloud's grid-unit bounds")
        self.halo, self.n, self.size = halo, n, len(pts)
        m = halo.D.shape[0]
        self.E = np.empty((n + m, n + 1))
        self._A = np.empty((n, n + 1))
        self._w = np.ones(n + 2)
        ph = np.vstack([pts.T, np.ones((1, len(pts)))])
        step = max(1, int(chunk_size))
        self.bounds = [(lo, min(lo + step, len(pts))) for lo in range(0, len(pts), step)]
        self._chunks = [_Chunk(n, m, np.ascontiguousarray(ph[:, lo:hi]), cost[lo:hi]) for lo, hi in self.bounds]

    @property
    def nbytes(self) -> int:
        """Memory held by the buffers [bytes] (the halo table is counted by itself)."""
        return int(sum(a.nbytes for c in self._chunks for a in (c.points_h, c.Y, c.Z, c.f, c.idx_f, c.idx, c.vals, c.J)))

    def point_rows(self, k: int):
        """Writable views of chunk ``k``'s point rows (n, N_k) and cost row (N_k,): a caller
        that changes the cloud per step (slice selection) writes into them in place."""
        c = self._chunks[k]
        return c.points_h[:self.n], c.vals[2 * self.n + 1]

    def load(self, points_rows: np.ndarray, cost: np.ndarray) -> None:
        """Copy a whole cloud's point rows (n, N) and cost (N,) into the chunks' buffers."""
        for (lo, hi), c in zip(self.bounds, self._chunks):
            np.copyto(c.points_h[:self.n], points_rows[:, lo:hi])
            np.copyto(c.vals[2 * self.n + 1], cost[lo:hi])

    def set_map(self, A) -> None:
        """Take the step's affine map A (n, n+1): body-frame [p; 1] -> grid units [nodes]."""
        np.copyto(self._A, A)
        self._A[:, -1] += self.halo.offset
        np.matmul(self.halo.L, self._A, out=self.E)

    def values(self, k: int) -> np.ndarray:
        """J of chunk ``k`` (a view, overwritten by the next call for that chunk)."""
        c, n = self._chunks[k], self.n
        np.matmul(self.E, c.points_h, out=c.Y)
        np.floor(c.Y, out=c.Z[:-1])
        np.subtract(c.Y[:n], c.Z[:n], out=c.f)
        np.matmul(self.halo.K, c.Z, out=c.idx_f)
        np.copyto(c.idx, c.idx_f, casting="unsafe")
        self.halo.flat.take(c.idx, out=c.vals[:2 * n + 1], mode="clip")
        d = c.vals[n:2 * n]
        np.subtract(d, c.vals[:n], out=d)
        np.multiply(d, c.f, out=d)
        np.matmul(self._w, c.vals[n:], out=c.J)
        return c.J


def se2_grid_bounds(grid: GridSpec, points: np.ndarray):
    """Grid-unit bounds of an SE(2) cloud moved anywhere in ``grid`` (axes x, y, θ, ...).

    x, y: any rotation of the cloud (radius = its largest planar reach) about any point of
    the bounds; θ and further axes: the table's range plus the cloud's own offsets.
    """
    pts = np.asarray(points, dtype=np.float64)
    inv = 1.0 / grid.spacing
    shape = np.asarray(grid.shape, float)
    top = np.where(grid.periodic, shape, shape - 1.0)
    reach = float(np.sqrt(pts[:, 0] ** 2 + pts[:, 1] ** 2).max()) if len(pts) else 0.0
    lo = pts.min(axis=0) * inv
    hi = pts.max(axis=0) * inv
    lo[:2], hi[:2] = -reach * inv[:2], reach * inv[:2]
    return lo - 1e-9, top + hi + 1e-9


__all__ = ["CloudValues", "HaloTable", "halo_table", "se2_grid_bounds"]
