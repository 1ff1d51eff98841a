"""Is there a passage? The campaign's ground truth for a field of circular obstacles.

A vehicle that keeps ``clearance_m`` (its keep distance: the larger of the sensor's safety
distance d_s and the controller's obstacle margin) from every obstacle can fly from the start
to the target when the two lie in one connected piece of the free space

    F = {p in the operating area : |p - c_i| >= r_i + clearance_m for every obstacle i}.

:func:`check` decides it on a grid of square cells over the operating area (``[mission]
area_m``; without one, the bounding box of start, target and the obstacles grown by the
clearance, widened by ``pad_m`` — so without an area only an enclosed start or target is cut
off): a cell is blocked when its centre lies closer than r_i + clearance_m to some centre c_i,
and the start's cell is flood-filled (4-neighbour) to see whether the target's cell (or, with
``target_tolerance_m``, any free cell whose centre is within that distance of the target) is
reached. The flood fill works on the runs of free cells of each grid row (a run touches the
runs of the rows above and below whose columns overlap it), so it costs O(cells) in numpy plus
O(runs) in Python: about a millisecond for 10^5 cells and a few obstacles.

The answer is exact up to the grid: a passage narrower than about one cell (``resolution_m``,
by default clearance / 4) beyond the keep distance can go either way. A start (target) closer
than the clearance to an obstacle's surface counts as blocked — not passable.

:func:`passage_clearance` is the field's widest passage: the largest clearance [m] (within
``tol_m``) at which :func:`check` still finds the start and target connected, found by
bisection; a field is passable at clearance c when its passage clearance exceeds c. Campaign
records carry both (``passable``, ``passage_clearance_m``), so that a failure on a passable
field can be read against how much room the field left.

Numpy and the standard library only.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

#: cells at most (the resolution is coarsened to stay within it)
MAX_CELLS = 400_000


@dataclass(frozen=True)
class Passability:
    """The answer of :func:`check`: ``passable``, why (``reason``: "connected", "no passage",
    "start blocked", "target blocked", "start outside the area", "target outside the area"),
    the grid used (``bounds`` (x_min, x_max, y_min, y_max) [m], ``resolution_m``, ``shape``
    (rows, columns)) and the number of free cells the flood fill visited (``reached_cells``:
    the start's whole component when not passable; it stops at the target otherwise)."""
    passable: bool
    reason: str
    bounds: tuple
    resolution_m: float
    shape: tuple
    reached_cells: int = 0

    def __bool__(self) -> bool:
        return self.passable


def _as_circles(obstacles) -> np.ndarray:
    if isinstance(obstacles, np.ndarray):
        return np.asarray(obstacles, float).reshape(-1, 3)
    out = []
    for o in obstacles or ():
        if hasattr(o, "radius"):
            out.append((float(o.x), float(o.y), float(o.radius)))
        else:
            out.append(tuple(map(float, o[:3])))
    return np.asarray(out, float).reshape(-1, 3)


def field_bounds(start, target, obstacles, clearance_m: float = 0.0, area=None, pad_m: float = 3.0) -> tuple:
    """(x_min, x_max, y_min, y_max) of the grid :func:`check` uses: ``area`` when given, else
    the bounding box of start, target and every obstacle grown by the clearance, widened by
    ``pad_m``."""
    if area is not None:
        return tuple(map(float, area))
    obs = _as_circles(obstacles)
    xs = [float(start[0]), float(target[0])]
    ys = [float(start[1]), float(target[1])]
    if len(obs):
        g = obs[:, 2] + float(clearance_m)
        xs += [float((obs[:, 0] - g).min()), float((obs[:, 0] + g).max())]
        ys += [float((obs[:, 1] - g).min()), float((obs[:, 1] + g).max())]
    return (min(xs) - pad_m, max(xs) + pad_m, min(ys) - pad_m, max(ys) + pad_m)


def _resolution(bounds, clearance_m, resolution_m, max_cells) -> float:
    w, h = bounds[1] - bounds[0], bounds[3] - bounds[2]
    res = float(resolution_m) if resolution_m is not None else (
        clearance_m / 4.0 if clearance_m > 0 else max(w, h) / 400.0)
    floor = math.sqrt(max(w * h, 1e-12) / max_cells)       # coarsen to stay within max_cells
    return max(res, floor, 1e-6)


def free_cells(bounds, res: float, obstacles, clearance_m: float) -> np.ndarray:
    """Boolean (rows, columns) grid, True where the cell centre keeps ``clearance_m`` from
    every obstacle (row j: y = y_min + (j + 1/2) res; column i: x = x_min + (i + 1/2) res)."""
    x0, x1, y0, y1 = bounds
    nx, ny = max(1, int(math.ceil((x1 - x0) / res - 1e-9))), max(1, int(math.ceil((y1 - y0) / res - 1e-9)))
    free = np.ones((ny, nx), bool)
    for cx, cy, r in _as_circles(obstacles):
        R = r + clearance_m
        i0, i1 = max(0, int(math.floor((cx - R - x0) / res))), min(nx, int(math.ceil((cx + R - x0) / res)) + 1)
        j0, j1 = max(0, int(math.floor((cy - R - y0) / res))), min(ny, int(math.ceil((cy + R - y0) / res)) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        xc = x0 + (np.arange(i0, i1) + 0.5) * res - cx
        yc = y0 + (np.arange(j0, j1) + 0.5) * res - cy
        free[j0:j1, i0:i1] &= (yc[:, None] ** 2 + xc[None, :] ** 2) >= R * R
    return free


class _Runs:
    """The runs of free cells of each row of a grid and their 4-neighbour links."""

    def __init__(self, free: np.ndarray):
        ny, nx = free.shape
        self.W = W = nx + 2
        f = np.zeros((ny, W), np.int8)
        f[:, 1:-1] = free
        d = np.diff(f, axis=1)                   # +1 where a run starts, -1 one past its end
        rs, cs = np.nonzero(d == 1)
        re, ce = np.nonzero(d == -1)
        self.row, self.start, self.end = rs, cs, ce          # columns [start, end) in the grid
        self.skey = rs * W + cs
        self.ekey = re * W + ce
        self.n = len(rs)

    def neighbours(self, k: int, dr: int) -> range:
        """Runs of row ``row[k] + dr`` whose columns overlap run ``k``."""
        r = int(self.row[k]) + dr
        base = r * self.W
        lo = int(np.searchsorted(self.ekey, base + int(self.start[k]), side="right"))
        hi = int(np.searchsorted(self.skey, base + int(self.end[k]), side="left"))
        return range(lo, max(lo, hi))

    def at(self, j: int, i: int) -> int:
        """The run holding cell (row j, column i), or -1 when the cell is blocked."""
        k = int(np.searchsorted(self.skey, j * self.W + i, side="right")) - 1
        if k >= 0 and self.row[k] == j and self.start[k] <= i < self.end[k]:
            return k
        return -1


def check(start, target, obstacles, clearance_m: float, area=None, *, resolution_m: float | None = None,
          pad_m: float = 3.0, target_tolerance_m: float = 0.0, max_cells: int = MAX_CELLS) -> Passability:
    """Whether a vehicle keeping ``clearance_m`` [m] from every obstacle can fly from ``start``
    to ``target`` (x, y, ...) inside the operating ``area`` (x_min, x_max, y_min, y_max) or,
    without one, the obstacles' bounding box widened by ``pad_m`` (module docstring).
    ``obstacles``: (x, y, r) triples or objects with ``x``, ``y``, ``radius``."""
    clearance_m = max(0.0, float(clearance_m))
    bounds = field_bounds(start, target, obstacles, clearance_m, area, pad_m)
    res = _resolution(bounds, clearance_m, resolution_m, max_cells)
    free = free_cells(bounds, res, obstacles, clearance_m)
    ny, nx = free.shape
    x0, _, y0, _ = bounds

    def cell(p):
        i, j = int(math.floor((float(p[0]) - x0) / res)), int(math.floor((float(p[1]) - y0) / res))
        inside = (bounds[0] <= float(p[0]) <= bounds[1]) and (bounds[2] <= float(p[1]) <= bounds[3])
        return min(max(j, 0), ny - 1), min(max(i, 0), nx - 1), inside

    def answer(ok, why, n=0):
        return Passability(bool(ok), why, tuple(map(float, bounds)), float(res), (ny, nx), int(n))
    sj, si, s_in = cell(start)
    tj, ti, t_in = cell(target)
    if not s_in:
        return answer(False, "start outside the area")
    if not t_in:
        return answer(False, "target outside the area")
    runs = _Runs(free)
    k0 = runs.at(sj, si)
    if k0 < 0:
        return answer(False, "start blocked")
    # the target's cells: its own, or every free cell centre within the tolerance
    goal = set()
    kt = runs.at(tj, ti)
    if kt >= 0:
        goal.add(kt)
    tol = float(target_tolerance_m)
    if tol > 0:
        tx, ty = float(target[0]), float(target[1])
        j0, j1 = max(0, int((ty - tol - y0) / res)), min(ny, int((ty + tol - y0) / res) + 1)
        i0, i1 = max(0, int((tx - tol - x0) / res)), min(nx, int((tx + tol - x0) / res) + 1)
        if j0 < j1 and i0 < i1:
            xc = x0 + (np.arange(i0, i1) + 0.5) * res - tx
            yc = y0 + (np.arange(j0, j1) + 0.5) * res - ty
            near = free[j0:j1, i0:i1] & ((yc[:, None] ** 2 + xc[None, :] ** 2) <= tol * tol)
            for jj, ii in zip(*np.nonzero(near)):
                goal.add(runs.at(j0 + int(jj), i0 + int(ii)))
    goal.discard(-1)
    if not goal:
        return answer(False, "target blocked")
    seen = np.zeros(runs.n, bool)
    seen[k0] = True
    q = deque([k0])
    cells = 0
    while q:
        k = q.popleft()
        cells += int(runs.end[k] - runs.start[k])
        if k in goal:
            return answer(True, "connected", cells)
        r = int(runs.row[k])
        for dr in (-1, 1):
            if 0 <= r + dr < ny:
                for m in runs.neighbours(k, dr):
                    if not seen[m]:
                        seen[m] = True
                        q.append(m)
    return answer(False, "no passage", cells)


def passable(start, target, obstacles, clearance_m: float, area=None, **kw) -> bool:
    """``check(...).passable``."""
    return check(start, target, obstacles, clearance_m, area, **kw).passable


def passage_clearance(start, target, obstacles, area=None, *, tol_m: float = 0.02, upper_m: float | None = None,
                      resolution_m: float | None = None, pad_m: float = 3.0, target_tolerance_m: float = 0.0,
                      max_cells: int = MAX_CELLS) -> float:
    """The largest clearance [m] at which :func:`check` finds start and target connected
    (bisection to ``tol_m``; ``inf`` without obstacles; 0 when not even clearance 0 connects
    them). Bounded by ``upper_m`` (default: the start's distance to the nearest surface; the
    answer is then "at least ``upper_m``"). The grid is fixed over the bisection: ``area``, or
    the bounding box at the upper bound; ``resolution_m`` (default 2 ``tol_m``, coarsened to
    ``max_cells``)."""
    obs = _as_circles(obstacles)
    if not len(obs):
        return math.inf
    d_start = float(np.min(np.hypot(obs[:, 0] - float(start[0]), obs[:, 1] - float(start[1])) - obs[:, 2]))
    hi = max(0.0, d_start if upper_m is None else min(float(upper_m), d_start))
    bounds = field_bounds(start, target, obs, hi, area, pad_m)
    res = _resolution(bounds, 0.0, resolution_m if resolution_m is not None else 2.0 * tol_m, max_cells)
    kw = dict(resolution_m=res, pad_m=pad_m, target_tolerance_m=target_tolerance_m, max_cells=max_cells)

    def ok(c):
        return check(start, target, obs, c, area if area is not None else bounds, **kw).passable
    if not ok(0.0):
        return 0.0
    if ok(hi):
        return hi
    lo = 0.0
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo
