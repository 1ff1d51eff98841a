"""The forward range sensor of thesis §6.5 (SPEC §8) and the contours built from its returns.

:class:`RangeSensor`: ``rays`` beams evenly spread over the aperture ±``aperture_deg``
(default ±45°) about the vehicle's x axis; one full sweep every ``sweep_period_s`` = T_rd
(default 5 s), taken at one instant from the pose given (the vehicle's motion during a
sweep is neglected). Each beam returns the exact distance along the ray to the nearest
circle it meets (ray-circle intersection, 0 if the sensor is inside a circle) when that
distance is at most ``max_range_m``; the returned range carries Gaussian noise of std
``noise_std_m`` (clipped at 0), and each hit is lost with probability ``dropout_p``. Noise
and dropouts come from the sensor's own seeded ``numpy.random.Generator``, which draws the
same numbers per sweep whatever is hit, so a seed fixes the whole sequence.

:class:`ContourMap`: accumulates the returns of successive sweeps (world frame, thinned on
a grid of ``resolution_m``), clusters them by single linkage (points closer than
``link_m`` belong to one obstacle), and gives per cluster a polyline ordered by bearing as
seen from a viewpoint, and its extreme points — rightmost and leftmost seen from there —
the crossover candidates (SPEC §8: "crossover points = extreme points of each contour").

Angles in radians, counter-clockwise positive (left of the vehicle is a positive bearing);
lengths in metres; numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, NamedTuple, Optional

import numpy as np


class RangeReturn(NamedTuple):
    """One beam's hit: bearing in the body frame [rad], measured range [m], the world point
    (x, y) [m] at that range along the beam, and the sweep's time [s]."""

    bearing_rad: float
    range_m: float
    point: tuple
    t_s: float


@dataclass(frozen=True)
class RangeSensorConfig:
    """The sensor's settings (see the module docstring); ``from_table`` reads a TOML table."""

    aperture_deg: float = 45.0      # half-aperture: beams from -aperture to +aperture [deg]
    sweep_period_s: float = 5.0     # T_rd [s]
    max_range_m: float = 20.0
    rays: int = 91                  # beams per sweep (91 over ±45°: one per degree)
    noise_std_m: float = 0.0
    dropout_p: float = 0.0
    seed: int = 0

    def __post_init__(self):
        def bad(key, value, want):
            raise ValueError(f"range sensor: {key} = {value!r}: expected {want}")
        for key, low_open in (("aperture_deg", True), ("sweep_period_s", True), ("max_range_m", True),
                              ("noise_std_m", False)):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) \
                    or v < 0 or (low_open and v == 0):
                bad(key, v, "a finite number " + ("> 0" if low_open else ">= 0"))
        if self.aperture_deg > 180.0:
            bad("aperture_deg", self.aperture_deg, "at most 180 (a half-aperture)")
        if not isinstance(self.rays, int) or isinstance(self.rays, bool) or self.rays < 1:
            bad("rays", self.rays, "an integer >= 1")
        p = self.dropout_p
        if not isinstance(p, (int, float)) or isinstance(p, bool) or not (0.0 <= p <= 1.0):
            bad("dropout_p", p, "a probability in [0, 1]")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad("seed", self.seed, "an integer >= 0")

    @classmethod
    def from_table(cls, table: Optional[dict]) -> "RangeSensorConfig":
        """From a mapping with any of the field names as keys (unknown keys: ValueError)."""
        table = dict(table or {})
        known = set(cls.__dataclass_fields__)
        extra = sorted(set(table) - known)
        if extra:
            raise ValueError(f"range sensor: unknown key(s) {extra}; known: {sorted(known)}")
        return cls(**table)


class RangeSensor:
    """A forward range sensor (see the module docstring)."""

    def __init__(self, config: Optional[RangeSensorConfig] = None):
        self.config = config if config is not None else RangeSensorConfig()
        c = self.config
        half = math.radians(c.aperture_deg)
        self.bearings = np.linspace(-half, half, c.rays) if c.rays > 1 else np.zeros(1)
        self._rng = np.random.default_rng(c.seed)
        self.last_sweep_s: Optional[float] = None

    @property
    def period_s(self) -> float:
        """T_rd [s]."""
        return self.config.sweep_period_s

    def due(self, t: float) -> bool:
        """Whether a sweep is due at time ``t`` [s] (none yet, or T_rd since the last)."""
        return self.last_sweep_s is None or t >= self.last_sweep_s + self.config.sweep_period_s - 1e-9

    def true_ranges(self, pose, circles) -> np.ndarray:
        """Exact distance along every beam to the nearest circle (inf: no circle on the beam;
        0: the sensor is inside one), ignoring the maximum range. ``pose`` (x, y, ψ) [m, m,
        rad], ``circles`` (k, 3) of (x, y, r) [m]."""
        x, y, psi = (float(v) for v in pose[:3])
        circ = np.asarray(circles, dtype=float).reshape(-1, 3)
        out = np.full(self.bearings.shape, np.inf)
        if circ.size == 0:
            return out
        ang = psi + self.bearings
        ux, uy = np.cos(ang)[:, None], np.sin(ang)[:, None]          # (R, 1)
        fx, fy = x - circ[:, 0], y - circ[:, 1]                        # centre -> sensor, (K,)
        r = circ[:, 2]
        fn = np.hypot(fx, fy)
        b = fx * ux + fy * uy                                          # f·u, (R, K)
        # |f|² − r² and r² − (distance from the centre to the beam's line)², as products of
        # sums and differences (no cancellation for far, small circles)
        c = (fn - r) * (fn + r)                                        # (K,)
        perp = np.abs(fx * uy - fy * ux)                               # (R, K)
        disc = (r - perp) * (r + perp)
        inside = np.broadcast_to(c <= 0.0, disc.shape)
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
            # near root −b − sqrt(disc), written c / (−b + sqrt(disc)) (exact algebra, stable
            # when the circle is ahead: b < 0)
            q = -b + root
            near = np.where(b < 0.0, c / np.where(q > 0.0, q, np.nan), -b - root)
        hit = (disc >= 0.0) & (near >= 0.0) & ~inside
        dist = np.where(hit, near, np.inf)
        dist = np.where(inside, 0.0, dist)
        return dist.min(axis=1)

    def sweep(self, pose, circles, t: float) -> list:
        """One full sweep at time ``t`` [s] from ``pose`` (x, y, ψ): the :class:`RangeReturn` s
        of the beams that hit a circle within the maximum range, after dropouts, in bearing
        order (right to left)."""
        c = self.config
        true = self.true_ranges(pose, circles)
        noise = self._rng.standard_normal(true.shape) * c.noise_std_m
        keep = self._rng.random(true.shape) >= c.dropout_p
        self.last_sweep_s = float(t)
        x, y, psi = (float(v) for v in pose[:3])
        out = []
        for i in np.flatnonzero((true <= c.max_range_m) & keep):
            rng = max(0.0, float(true[i] + noise[i]))
            a = psi + float(self.bearings[i])
            out.append(RangeReturn(float(self.bearings[i]), rng, (x + rng * math.cos(a), y + rng * math.sin(a)),
                                   float(t)))
        return out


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
    the latest kept [m]; ``fixed_tol_m``: extreme points that moved less than this count as
    fixed (:meth:`fixed_s`)."""

    def __init__(self, link_m: float = 1.0, resolution_m: float = 0.1, fixed_tol_m: float = 0.5):
        for name, v in (("link_m", link_m), ("resolution_m", resolution_m), ("fixed_tol_m", fixed_tol_m)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"contour map: {name} = {v!r}: expected a finite number > 0 [m]")
        self.link_m, self.resolution_m, self.fixed_tol_m = float(link_m), float(resolution_m), float(fixed_tol_m)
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
        tol2 = self.fixed_tol_m ** 2
        for (ra, la), (rb, lb) in zip(a, b):
            for p, q in ((ra, rb), (la, lb)):
                if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 > tol2:
                    return False
        return True

    def clusters(self) -> list:
        """The point clusters (list of (m, 2) arrays), single linkage at ``link_m``, each in
        insertion order; clusters ordered by their first point's insertion."""
        pts = self.points
        n = len(pts)
        if n == 0:
            return []
        parent = list(range(n))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        link = self.link_m
        cell = np.floor(pts / link).astype(np.int64)
        grid: dict = {}
        for i, (cx, cy) in enumerate(cell.tolist()):
            grid.setdefault((cx, cy), []).append(i)
        link2 = link * link
        for (cx, cy), members in grid.items():
            near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in grid.get((cx + dx, cy + dy), ())]
            near_arr = np.array(near)
            for i in members:
                d2 = ((pts[near_arr] - pts[i]) ** 2).sum(axis=1)
                for j in near_arr[d2 < link2].tolist():
                    ri, rj = find(i), find(j)
                    if ri != rj:
                        parent[max(ri, rj)] = min(ri, rj)
        groups: dict = {}
        for i in range(n):
            groups.setdefault(find(i), []).append(i)
        return [pts[idx] for _, idx in sorted(groups.items())]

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
