"""Which stored cloud slice(s) fit the vehicle's body velocities (SPEC §4: clouds stored "as a
function of a set of parameters associated with typified on-line situations").

A cloud table holds P = Π points_i slices on a regular grid over the velocity axes (e.g.
(u0, r0)). :class:`SliceSelector` turns the sampled velocities into either the nearest slice
or the 2^k slices around them with multilinear weights, without allocating: the weights
and corner indices live in preallocated buffers. Velocities outside the grid are clamped
to it (the step reports it in the decision's message).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


class SliceSelector:
    """Nearest or multilinear slice selection on the slice grid ``lower``/``upper``/``points``
    (one entry per velocity axis, in state units) [m/s, rad/s]."""

    def __init__(self, lower, upper, points, selection: str = "interpolate"):
        self.lower = [float(v) for v in lower]
        self.upper = [float(v) for v in upper]
        self.points = [int(v) for v in points]
        self.k = len(self.points)
        if selection not in ("nearest", "interpolate"):
            raise ValueError(f"selection {selection!r}: expected 'nearest' or 'interpolate'")
        self.selection = selection
        self.step = [(hi - lo) / (n - 1) if n > 1 else 1.0
                     for lo, hi, n in zip(self.lower, self.upper, self.points)]
        strides = [1] * self.k
        for i in range(self.k - 2, -1, -1):
            strides[i] = strides[i + 1] * self.points[i + 1]
        self.strides = strides
        self.size = math.prod(self.points) if self.k else 1
        # corner offsets of a cell: 2^k combinations of {0, 1} per axis (axes with one point: 0)
        self._corners = list(itertools.product(*[(0, 1) if n > 1 else (0,) for n in self.points]))
        self.n_corners = len(self._corners)
        self.weights = np.zeros(self.n_corners)
        self.index = [0] * self.n_corners
        self._offsets = [sum(o * st for o, st in zip(offs, strides)) for offs in self._corners]
        self.cell = 0

    def select(self, v):
        """Slices for velocities ``v`` (k floats). Returns (nearest slice, clamped?) and fills
        :attr:`index` / :attr:`weights` (interpolation corners in ``slice_stack`` order,
        weights summing to 1) and :attr:`cell` (the interpolation cell, for ``slice_stack``)."""
        clamped = False
        near = base = cell = 0
        w = [1.0]
        for i in range(self.k):
            n = self.points[i]
            if n == 1:
                cell = cell * 1
                continue
            q = (v[i] - self.lower[i]) / self.step[i]
            if q < 0.0:
                clamped = clamped or q < -1e-9
                q = 0.0
            elif q > n - 1:
                clamped = clamped or q > n - 1 + 1e-9
                q = float(n - 1)
            b = int(q)
            if b > n - 2:
                b = n - 2
            f = q - b
            near += int(q + 0.5) * self.strides[i]
            base += b * self.strides[i]
            cell = cell * (n - 1) + b
            w = [x for a in w for x in (a * (1.0 - f), a * f)]      # slice_stack's corner order
        self.cell = cell
        if self.selection == "interpolate":
            self.weights[:] = w
            for c, off in enumerate(self._offsets):
                self.index[c] = base + off
        return near, clamped

def slice_grid_values(lower, upper, points) -> list:
    """The slice grid's values per velocity axis (1-D arrays); slice p is row-major over them."""
    return [np.linspace(lo, hi, k) for lo, hi, k in zip(lower, upper, points)]


def slice_grid_states(lower, upper, points) -> np.ndarray:
    """(P, k) initial velocities of the slices, row-major (``np.ravel_multi_index`` order)."""
    vals = slice_grid_values(lower, upper, points)
    if not vals:
        return np.zeros((1, 0))
    mesh = np.meshgrid(*vals, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=-1)


# ---------------------------------------------------------------- views of the tables
@dataclass(frozen=True)
class CloudView:
    """The controller's view of a cloud table: (P, N, n) points, (N, K, m) controls shared by
    every slice, (P, N) cost, (P, N, S, n) paths, the slice grid and its selection rule."""
    points: np.ndarray
    controls: np.ndarray
    cost: np.ndarray
    paths: np.ndarray
    slice_axes: tuple
    slice_lower: tuple
    slice_upper: tuple
    slice_points: tuple
    selection: str
    delta_s: float
    segments: int

    @property
    def n_slices(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True)
class ValueView:
    """The controller's view of a value table: its grid over the state axes ``state_axes``."""
    grid: object
    V: np.ndarray
    state_axes: tuple
    v_max: float
    target: dict
    running_cost_json: str
    V_T: object = None
    times_s: object = None


def cloud_view(tables) -> CloudView:
    """The default cloud of ``tables`` (schema 2: ``tables.clouds[tables.cloud_name]``)."""
    clouds = getattr(tables, "clouds", None)
    if clouds:
        c = clouds[tables.cloud_name]
        return CloudView(np.asarray(c.points), np.asarray(c.controls), np.asarray(c.cost), np.asarray(c.paths),
                         tuple(c.slice_axes), tuple(c.slice_lower), tuple(c.slice_upper), tuple(c.slice_points),
                         getattr(c, "selection", "interpolate"), float(c.delta_s), int(c.segments))
    return CloudView(tables.cloud_points[None], tables.cloud_controls, tables.cloud_cost[None], tables.cloud_paths[None],
                     (), (), (), (), "nearest", float(tables.delta_s), int(tables.segments))


def cloud_view_margin(tables):
    """The default cloud's per-point margins (P, N) [m], or an empty array when the tables have none."""
    clouds = getattr(tables, "clouds", None)
    m = getattr(clouds[tables.cloud_name], "margin", None) if clouds else None
    return np.zeros((0, 0)) if m is None else np.asarray(m)


def value_view(tables) -> ValueView:
    """The default value table of ``tables`` (schema 2: ``tables.values[tables.value_name]``)."""
    values = getattr(tables, "values", None)
    if values:
        v = values[tables.value_name]
        return ValueView(v.grid, v.V, tuple(v.state_axes), float(v.v_max), dict(v.target or {}),
                         v.running_cost_json, getattr(v, "V_T", None), getattr(v, "times_s", None))
    rc = tables.attrs.get("/value", {}).get("running_cost_json", "{}")
    return ValueView(tables.grid, tables.V, tuple(range(tables.grid.ndim)), float(tables.v_max),
                     dict(tables.target or {}), rc, tables.V_T, tables.times_s)


def symmetry_of(tables) -> tuple[tuple, tuple]:
    """(pose axes (x, y, ψ), velocity axes) of the tables' model (schema 1: (0, 1, 2), ())."""
    sym = getattr(tables, "symmetry", None)
    if sym:
        return tuple(int(a) for a in sym["pose_axes"]), tuple(int(a) for a in sym.get("velocity_axes", ()))
    return (0, 1, 2), ()


def slice_stack(values: np.ndarray, selector: SliceSelector) -> np.ndarray:
    """For every interpolation cell of the slice grid, the (2^k, ...) stack of its corner
    slices of ``values`` (P, ...): one matmul with the weights blends them."""
    k = selector.k
    cells = [range(max(n - 1, 1)) for n in selector.points]
    out = []
    for base in itertools.product(*cells):
        idx = []
        for offs in selector._corners:
            idx.append(sum((b + o) * s for b, o, s in zip(base, offs, selector.strides)))
        out.append(values[idx])
    if k == 0:
        return values[None, :1]
    return np.ascontiguousarray(np.stack(out))


__all__ = ["SliceSelector", "CloudView", "ValueView", "cloud_view", "cloud_view_margin", "value_view", "symmetry_of",
           "slice_stack"]
