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
import math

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

    Points are passed axis-first, shape ``(n, N)`` (rows contiguous: several times faster
    in numpy than ``(N, n)``). ``xp`` is numpy (runtime) or jax.numpy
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
        n = grid.ndim
        shape = np.asarray(grid.shape, dtype=float)
        big = 2.0 ** 40       # the "period" of a non-periodic row: a no-op once it is clamped
        col = lambda v: xp.asarray(np.asarray(v, dtype=dtype).reshape(n, 1))  # noqa: E731
        #: grid units = (state - lower) * inv_spacing (exposed so callers can fold the scaling
        #: into their own transforms, as the runtime does)
        self.lower = np.asarray(grid.lower, dtype=float)
        self.inv_spacing = 1.0 / grid.spacing
        self._lo, self._inv = col(self.lower), col(self.inv_spacing)
        self._clip_lo = col(np.where(per, -np.inf, 0.0))
        self._clip_hi = col(np.where(per, np.inf, shape - 1.0))
        self._period = col(np.where(per, shape, big))
        self._inv_period = col(1.0 / np.where(per, shape, big))
        self._bmax = col(np.where(per, shape - 1.0, shape - 2.0))
        self._pstr = xp.asarray(pstrides.astype(dtype))
        self._pi = np.array([i for i, _ in self._pairs], dtype=np.int64)
        self._pj = np.array([j for _, j in self._pairs], dtype=np.int64)
        self._bits = xp.asarray((1 << np.arange(len(self._pairs))).astype(dtype))
        self._scalar = None          # interpolate_point's constants (Python lists), on first use

    def interpolate_point(self, padded_values, q) -> float:
        """:meth:`__call__` for one point ``q`` (n,) [state units], in Python floats: the same
        operations in the same order, so the same result to the bit (tests/test_simplex.py), in
        6-10 µs instead of the 35-45 µs of numpy's per-call set-up on one column (a crossover
        choice weighs a handful of points). numpy tables only; ``q`` must be finite."""
        c = self._scalar
        if c is None:
            lo, inv = self.lower.tolist(), self.inv_spacing.tolist()
            per = [bool(v) for v in self.periodic]
            shape = [float(v) for v in self.grid.shape]
            big = 2.0 ** 40
            c = self._scalar = (lo, inv, per, [v - 1.0 for v in shape],
                                [v if pv else big for v, pv in zip(shape, per)],
                                [1.0 / (v if pv else big) for v, pv in zip(shape, per)],
                                [v - 1.0 if pv else v - 2.0 for v, pv in zip(shape, per)],
                                [int(v) for v in self.padded_strides], range(self.grid.ndim))
        lo, inv, per, hi, period, inv_period, bmax, pstr, axes = c
        f, flat = [], 0
        for i in axes:
            g = (float(q[i]) - lo[i]) * inv[i]
            if not per[i]:
                g = min(max(g, 0.0), hi[i])
            g = g - period[i] * math.floor(g * inv_period[i])
            b = min(float(math.floor(g)), bmax[i])
            f.append(g - b)
            flat += int(b) * pstr[i]
        order = sorted(axes, key=lambda i: (-f[i], i))       # descending; ties: the lower axis first
        item = padded_values.item
        v = item(flat)
        out = v
        for i in order:
            flat += pstr[i]
            w = item(flat)
            out = out + f[i] * (w - v)
            v = w
        return out

    def stencil(self, points):
        """Padded flat vertex indices and weights, both (n+1, N), for ``points`` (n, N)."""
        return self.stencil_grid_units((points - self._lo) * self._inv)

    def _locate(self, g):
        """Padded flat vertex indices (n+1, N) and the sorted fractions (list of n rows)."""
        xp = self.xp
        g = xp.minimum(xp.maximum(g, self._clip_lo), self._clip_hi)      # non-periodic rows: clamp
        g = g - self._period * xp.floor(g * self._inv_period)            # periodic rows: wrap
        base = xp.minimum(xp.floor(g), self._bmax)
        f = g - base
        n = self.grid.ndim
        if n > 1:
            code = (self._bits @ (f[self._pi] >= f[self._pj])).astype(self._idt)
        else:
            code = xp.zeros(f.shape[1:], dtype=self._idt)
        s = [f[i] for i in range(n)]
        for i, j in self._network:           # sort descending
            s[i], s[j] = xp.maximum(s[i], s[j]), xp.minimum(s[i], s[j])
        flat = (self._pstr @ base).astype(self._idt) + xp.take(self._offs, code, axis=1)
        return flat, s

    def stencil_grid_units(self, g):
        """As :meth:`stencil` for coordinates already in grid units, (n, N)."""
        xp = self.xp
        flat, s = self._locate(g)
        ladder = xp.stack([xp.ones_like(s[0])] + s + [xp.zeros_like(s[0])])
        return flat, ladder[:-1] - ladder[1:]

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
        """Interpolate flat padded values (see :meth:`pad`) at ``points`` (n, N)."""
        return self.interpolate_grid_units(padded_values, (points - self._lo) * self._inv)

    def interpolate_grid_units(self, padded_values, g):
        """Σ_k w_k V(v_k) summed by parts: V(v_0) + Σ_k f_(k) (V(v_k) - V(v_{k-1}))."""
        flat, s = self._locate(g)
        v = self.xp.take(padded_values, flat)
        d = v[1:] - v[:-1]
        out = v[0]
        for k in range(len(s)):
            out = out + s[k] * d[k]
        return out


def simplex_interpolate(values, grid: GridSpec, points, xp=np):
    """One-shot interpolation of ``values`` (``grid.shape``) at ``points`` (..., n)."""
    it = SimplexInterpolator(grid, xp, dtype=points.dtype)
    flat_pts = xp.reshape(points, (-1, grid.ndim)).T
    return xp.reshape(it(it.pad(values), flat_pts), points.shape[:-1])
