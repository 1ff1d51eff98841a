"""Poses and frames for the runtime: validation, the pose relative to a target, bounds."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Wrap an angle [rad] to [-π, π)."""
    return (a + math.pi) % TWO_PI - math.pi


def as_pose(v):
    """``v`` as a finite (x, y, θ) tuple of Python floats, or None (never raises).

    Python floats, not a numpy array: the step's scalar arithmetic on them is several times
    cheaper than on numpy scalars."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.shape != (3,):
        return None
    x, y, t = a.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t)):
        return None
    return x, y, t


def relative_pose(state, target):
    """``state`` in the frame of ``target`` (both world poses): (ex, ey, eθ) [m, m, rad]."""
    ct, st = math.cos(target[2]), math.sin(target[2])
    ddx, ddy = state[0] - target[0], state[1] - target[1]
    return ct * ddx + st * ddy, -st * ddx + ct * ddy, wrap(state[2] - target[2])


class GridBounds:
    """Membership of a relative pose in the bounds of a grid's non-periodic axes."""

    def __init__(self, grid):
        self._axes = [(i, grid.lower[i], grid.upper[i]) for i in range(grid.ndim) if not grid.periodic[i]]

    def contains(self, e) -> bool:
        return all(lo <= e[i] <= hi for i, lo, hi in self._axes)
