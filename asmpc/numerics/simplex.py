"""Kuhn (Freudenthal) simplex interpolation on a regular grid (SPEC §5, thesis Prop. 5.5.2).

For a point inside a grid cell, sort its fractional coordinates in descending order
f_(1) >= ... >= f_(n); the simplex vertices are v_0 = base and v_k = v_{k-1} + e_(k); the
barycentric weights are 1 - f_(1), f_(1) - f_(2), ..., f_(n-1) - f_(n), f_(n). This needs
n+1 lookups (instead of 2^n for multilinear), is exact on affine functions and continuous
across cells.

Implementation choices (the same code runs under numpy in the runtime and under JAX in
the DP):
- the sorted fractions come from a min/max sorting network, and the vertex offsets from
  a table indexed by the n(n-1)/2 pairwise comparisons of the fractions (2^(n(n-1)/2)
  entries, n <= 6): no argsort, no per-point Python;
- periodic axes are padded with one extra node (a copy of node 0), so every vertex offset
  is a constant flat stride and no per-vertex wrap is needed. ``pad`` builds the padded
  value array; ``padded_to_flat`` maps padded indices back to the unpadded C order;
- outside the grid, non-periodic coordinates are clamped to the bounds: the table is
  extended by its boundary values ("edge extension"). The runtime flags states outside
  the bounds itself; the clamp only keeps cloud points that spill over well defined.
"""

from __future__ import annotations

import itertools

import numpy as np

from asmpc.numerics.grid import GridSpec


def _order_tables(n: int, strides: np.ndarray):
    """Vertex-offset table (n+1, codes) indexed by the pairwise-comparison code."""
    pairs = list(itertools.combinations(range(n), 2))
    n_codes = 2 ** len(pairs)
    offs = np.zeros((n + 1, n_codes), dtype=np.int64)
    for code in range(n_codes):
        wins = np.zeros(n)
        for b, (i, j) in enumerate(pairs):
            if (code >> b) & 1:      # f_i >= f_j
                wins[i] += 1
            else:
                wins[j] += 1
        order = np.argsort(-wins, kind="stable")  # consistent codes give a total order
        offs[1:, code] = np.cumsum(strides[order])
    return pairs, offs


def _sorting_network(n: int):
    """Odd-even transposition network: n rounds of compare-exchanges sort n values."""
    return [(i, i + 1) for r in range(n) for i in range(r % 2, n - 1, 2)]


class SimplexInterpolator:
    """Simplex interpolation on one :class:`GridSpec`, constants precomputed once.

    Points are passed axis-first, shape ``(n, ...)`` (rows contiguous: this is several
    times faster in numpy than ``(..., n)``). ``xp`` is numpy (runtime) or jax.numpy
    (compiler); ``dtype`` the float type of points.
    """

    def __init__(self, grid: GridSpec, xp=np, dtype=np.float64):
        if grid.ndim > 6:
            raise ValueError("simplex interpolation supports at most 6 dimensions")
        self.grid, self.xp = grid, xp
        per = np.asarray(grid.periodic)
        self.periodic = per
        self.padded_shape = tuple(int(s) + int(p) for s, p in zip(grid.shape, per))
        pstrides = np.ones(grid.ndim, dtype=np.int64)
        for i in range(grid.ndim - 2, -1, -1):
            pstrides[i] = pstrides[i + 1] * self.padded_shape[i + 1]
        self.padded_strides = pstrides
        self.padded_size = int(np.prod(self.padded_shape))
        self._pairs, offs = _order_tables(grid.ndim, pstrides)
        self._network = _sorting_network(grid.ndim)
        self._idt = np.int64 if xp is np else np.int32
        self._offs = xp.asarray(offs.astype(self._idt))
        self._lower = [float(v) for v in grid.lower]
        self._inv = [float(v) for v in 1.0 / grid.spacing]
        self._n = [float(v) for v in grid.shape]
        self._inv_n = [1.0 / float(v) for v in grid.shape]
        self._bmax = [float(s - 1 if p else s - 2) for s, p in zip(grid.shape, per)]
        self._stride = [float(v) for v in pstrides]

    def stencil(self, points):
        """Padded flat vertex indices and weights, both (n+1, ...), for ``points`` (n, ...)."""
        xp = self.xp
        n = self.grid.ndim
        base_flat = 0.0
        fr = []
        for i in range(n):
            g = (points[i] - self._lower[i]) * self._inv[i]
            if self.periodic[i]:
                g = g - self._n[i] * xp.floor(g * self._inv_n[i])
            else:
                g = xp.minimum(xp.maximum(g, 0.0), self._n[i] - 1.0)
            b = xp.minimum(xp.floor(g), self._bmax[i])
            fr.append(g - b)
            base_flat = base_flat + b * self._stride[i]
        if n > 1:
            code = 0
            for bit, (i, j) in enumerate(self._pairs):
                code = code + (fr[i] >= fr[j]) * (1 << bit)
        else:
            code = xp.zeros(xp.shape(fr[0]), dtype=self._idt)
        s = list(fr)
        for i, j in self._network:           # sort descending
            s[i], s[j] = xp.maximum(s[i], s[j]), xp.minimum(s[i], s[j])
        weights = xp.stack([1.0 - s[0]] + [s[k] - s[k + 1] for k in range(n - 1)] + [s[-1]])
        flat = base_flat.astype(self._idt) + xp.take(self._offs, code, axis=1)
        return flat, weights

    def pad(self, values):
        """Values of shape ``grid.shape`` (or flat) -> flat padded array (periodic node copied)."""
        xp = self.xp
        v = xp.reshape(values, self.grid.shape)
        for ax in np.flatnonzero(self.periodic):
            first = xp.take(v, xp.asarray([0]), axis=int(ax))
            v = xp.concatenate([v, first], axis=int(ax))
        return xp.reshape(v, (-1,))

    def padded_to_flat(self) -> np.ndarray:
        """Map from padded flat index to unpadded flat index (numpy int64 array)."""
        idx = np.arange(self.grid.size, dtype=np.int64).reshape(self.grid.shape)
        for ax in np.flatnonzero(self.periodic):
            idx = np.concatenate([idx, np.take(idx, [0], axis=int(ax))], axis=int(ax))
        return idx.ravel()

    def __call__(self, padded_values, points):
        """Interpolate flat padded values (see :meth:`pad`) at ``points`` (n, ...)."""
        flat, w = self.stencil(points)
        return (w * self.xp.take(padded_values, flat)).sum(axis=0)


def simplex_interpolate(values, grid: GridSpec, points, xp=np):
    """One-shot interpolation of ``values`` (``grid.shape``) at ``points`` (..., n)."""
    it = SimplexInterpolator(grid, xp, dtype=points.dtype)
    return it(it.pad(values), xp.moveaxis(points, -1, 0))
