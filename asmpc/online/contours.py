"""Obstacle contours built from a forward range sensor's returns (thesis §6.5, SPEC §8), on line.

:class:`ContourMap` accumulates the returns of successive sweeps (world frame, thinned on a
grid of ``resolution_m``; each kept point remembers the sweep that saw it last), clusters them
by single linkage (points closer than ``link_m`` belong to one obstacle), and gives per cluster
a polyline ordered by bearing as seen from a viewpoint, and its extreme points — rightmost and
leftmost seen from there — the crossover candidates (SPEC §8: "crossover points = extreme
points of each contour"). :class:`RangeReturn` is one beam's hit, as a sensor driver (or the
simulated sensor, :mod:`asmpc.sim.range_sensor`) hands it over.

Angles in radians, counter-clockwise positive (left of the vehicle is a positive bearing);
lengths in metres; numpy only (the runtime's dependency rule).
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple, Optional

import numpy as np


class RangeReturn(NamedTuple):
    """One beam's hit: bearing in the body frame [rad], measured range [m], the world point
    (x, y) [m] at that range along the beam, and the sweep's time [s]."""

    bearing_rad: float
    range_m: float
    point: tuple
    t_s: float


#: up to this many points the clusters come from the full adjacency matrix, beyond it from a grid
FULL_LINK_POINTS = 1024


class Contour(NamedTuple):
    """One cluster of returns: ``points`` (m, 2) world [m] ordered by increasing bearing seen
    from the viewpoint (right to left), its ``right`` and ``left`` extreme points (the first
    and last of them), ``centroid`` and the bearings [rad, world frame] of right and left."""

    points: np.ndarray
    right: tuple
    left: tuple
    centroid: tuple
    bearing_right: float
    bearing_left: float


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class ContourMap:
    """Obstacle contours accumulated from range returns (see the module docstring).

    ``link_m``: returns closer than this belong to the same obstacle [m] (choose it above
    the spacing of neighbouring beams at the ranges of interest, below the gap between
    obstacles); ``resolution_m``: returns are thinned to one per grid cell of this size,
    the latest kept [m]; ``fixed_tol_m``: extreme points that moved less than this, plus
    ``angular_tol_rad`` times their range from the viewpoint, count as fixed (:meth:`fixed_s`)."""

    def __init__(self, link_m: float = 1.0, resolution_m: float = 0.1, fixed_tol_m: float = 0.5,
                 angular_tol_rad: float = 0.0):
        for name, v in (("link_m", link_m), ("resolution_m", resolution_m), ("fixed_tol_m", fixed_tol_m)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"contour map: {name} = {v!r}: expected a finite number > 0 [m]")
        self.link_m, self.resolution_m, self.fixed_tol_m = float(link_m), float(resolution_m), float(fixed_tol_m)
        if not (math.isfinite(angular_tol_rad) and angular_tol_rad >= 0):
            raise ValueError(f"contour map: angular_tol_rad = {angular_tol_rad!r}: expected a finite number >= 0 [rad]")
        self.angular_tol_rad = float(angular_tol_rad)
        self._view = (0.0, 0.0)
        self._cells: dict = {}                 # grid cell -> (x, y), insertion-ordered
        self._extremes: Optional[list] = None  # extremes at the last update
        self._fixed_since: Optional[float] = None
        self.updates = 0

    def __len__(self) -> int:
        return len(self._cells)

    @property
    def points(self) -> np.ndarray:
        """All kept points (n, 2) [m], in insertion order."""
        if not self._cells:
            return np.zeros((0, 2))
        return np.array(list(self._cells.values()), dtype=float)

    def add(self, returns: Iterable[RangeReturn]) -> int:
        """Add returns (their world points); returns how many were given."""
        n = 0
        res = self.resolution_m
        for r in returns:
            px, py = float(r.point[0]), float(r.point[1])
            if not (math.isfinite(px) and math.isfinite(py)):
                continue
            key = (math.floor(px / res), math.floor(py / res))
            self._cells.pop(key, None)         # latest wins, and moves to the end
            self._cells[key] = (px, py)
            n += 1
        return n

    def update(self, returns: Iterable[RangeReturn], viewpoint, t: float) -> list:
        """Add one sweep's returns, recompute the contours seen from ``viewpoint`` (x, y[, ψ])
        and the time their extreme points have stayed fixed; returns the contours."""
        self.add(returns)
        self.updates += 1
        cs = self.contours(viewpoint)
        self._view = (float(viewpoint[0]), float(viewpoint[1]))
        ext = [(c.right, c.left) for c in cs]
        if self._extremes is None or not self._same(self._extremes, ext):
            self._fixed_since = float(t)
        self._extremes = ext
        return cs

    def fixed_s(self, t: float) -> float:
        """How long [s] the number of contours and their extreme points have stayed fixed
        (within ``fixed_tol_m``) over the updates, at time ``t``; 0 before any update or
        while there is no contour."""
        if self._fixed_since is None or not self._extremes:
            return 0.0
        return max(0.0, float(t) - self._fixed_since)

    def _same(self, a: list, b: list) -> bool:
        if len(a) != len(b):
            return False
        vx, vy = self._view
        for (ra, la), (rb, lb) in zip(a, b):
            for p, q in ((ra, rb), (la, lb)):
                tol = self.fixed_tol_m + self.angular_tol_rad * math.hypot(q[0] - vx, q[1] - vy)
                if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 > tol * tol:
                    return False
        return True

    def clusters(self) -> list:
        """The point clusters (list of (m, 2) arrays), single linkage at ``link_m``, each in
        insertion order; clusters ordered by their first point's insertion."""
        pts = self.points
        n = len(pts)
        if n == 0:
            return []
        link2 = self.link_m ** 2
        X, Y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        if n <= FULL_LINK_POINTS:
            # the whole adjacency at once (small maps: fewer numpy calls than the grid)
            dx, dy = X[:, None] - X[None, :], Y[:, None] - Y[None, :]
            adj = dx * dx + dy * dy < link2
            lab = np.arange(n)
            while True:          # smallest label among the links, then pointer jumping
                new = np.where(adj, lab[None, :], n).min(axis=1)
                new = new[new]
                if np.array_equal(new, lab):
                    break
                lab = new
        else:
            lab = self._grid_labels(X, Y, link2)
        groups: dict = {}
        for i, g in enumerate(lab.tolist()):
            groups.setdefault(g, []).append(i)
        return [pts[idx] for _, idx in sorted(groups.items())]

    def _grid_labels(self, X, Y, link2) -> np.ndarray:
        """Component labels (the smallest point index of each) of the points linked closer
        than the link, for large maps: candidate pairs from the 3 x 3 cells of size link."""
        n = len(X)
        cell = np.floor(np.column_stack([X, Y]) / self.link_m).astype(np.int64)
        grid: dict = {}
        for i, key in enumerate(map(tuple, cell.tolist())):
            grid.setdefault(key, []).append(i)
        members = {k: np.array(v) for k, v in grid.items()}
        ii, jj = [], []
        for (cx, cy), mem in members.items():
            near = [members[k] for k in ((cx + dx, cy + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)) if k in members]
            near = np.concatenate(near) if len(near) > 1 else near[0]
            dx = X[mem][:, None] - X[near][None, :]
            dy = Y[mem][:, None] - Y[near][None, :]
            flat = np.flatnonzero(dx * dx + dy * dy < link2)
            ii.append(mem[flat // len(near)])
            jj.append(near[flat % len(near)])
        i_, j_ = np.concatenate(ii), np.concatenate(jj)
        lab = np.arange(n)
        while True:              # smallest label among the links, then pointer jumping
            new = lab.copy()
            np.minimum.at(new, i_, lab[j_])
            new = new[new]
            if np.array_equal(new, lab):
                return lab
            lab = new

    def contours(self, viewpoint) -> list:
        """The clusters as :class:`Contour` s seen from ``viewpoint`` (x, y[, ψ]) [m]: points
        by increasing bearing, the extremes first/last; contours ordered right to left by the
        bearing of their centroid. Bearings are measured about the direction of each
        centroid, so a cluster behind the viewpoint does not wrap around ±π."""
        vx, vy = float(viewpoint[0]), float(viewpoint[1])
        out = []
        for pts in self.clusters():
            cen = pts.mean(axis=0)
            base = math.atan2(cen[1] - vy, cen[0] - vx)
            rel = _wrap(np.arctan2(pts[:, 1] - vy, pts[:, 0] - vx) - base)
            order = np.lexsort((np.hypot(pts[:, 0] - vx, pts[:, 1] - vy), rel))
            p = pts[order]
            rel = rel[order]
            out.append((base, Contour(p, (float(p[0, 0]), float(p[0, 1])), (float(p[-1, 0]), float(p[-1, 1])),
                                      (float(cen[0]), float(cen[1])), float(_wrap(base + rel[0])),
                                      float(_wrap(base + rel[-1])))))
        if not out:
            return []
        head = float(viewpoint[2]) if len(viewpoint) > 2 else None
        ref = head if head is not None else float(np.angle(np.exp(1j * np.array([b for b, _ in out])).mean()))
        out.sort(key=lambda bc: float(_wrap(bc[0] - ref)))
        return [c for _, c in out]

    def crossover_candidates(self, viewpoint) -> list:
        """The extreme points of every contour seen from ``viewpoint``: [(x, y), ...], right
        then left for each contour, contours right to left."""
        return [p for c in self.contours(viewpoint) for p in (c.right, c.left)]

    def clear(self) -> None:
        self._cells.clear()
        self._extremes = None
        self._fixed_since = None
