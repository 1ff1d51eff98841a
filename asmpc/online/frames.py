"""Poses and frames for the runtime: validation, the pose relative to a target, bounds."""

from __future__ import annotations

import math

import numpy as np

from asmpc.online.inputs import parse_pose

TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Wrap an angle [rad] to [-π, π)."""
    return (a + math.pi) % TWO_PI - math.pi


def as_pose(v):
    """``v`` as a finite (x, y, θ) tuple of Python floats, or None (never raises).

    The rules (what is a pose, what is refused and why) are those of
    :func:`asmpc.online.inputs.parse_pose`, which also says why a value was refused."""
    return parse_pose(v)[0]


def relative_pose(state, target):
    """``state`` in the frame of ``target`` (both world poses): (ex, ey, eθ) [m, m, rad]."""
    ct, st = math.cos(target[2]), math.sin(target[2])
    ddx, ddy = state[0] - target[0], state[1] - target[1]
    return ct * ddx + st * ddy, -st * ddx + ct * ddy, wrap(state[2] - target[2])


class GridBounds:
    """Membership of a relative pose in the bounds of a grid's non-periodic axes."""

    def __init__(self, grid, axes=None):
        """``axes``: the grid axes checked (default: every non-periodic one)."""
        self._axes = [(i, grid.lower[i], grid.upper[i]) for i in range(grid.ndim)
                      if not grid.periodic[i] and (axes is None or i in axes)]

    def contains(self, e) -> bool:
        return all(lo <= e[i] <= hi for i, lo, hi in self._axes)

    def contains_columns(self, Q) -> "np.ndarray":
        """:meth:`contains` for every column of ``Q`` (grid axes, k) at once: (k,) bool."""
        ok = np.ones(Q.shape[1], dtype=bool)
        for i, lo, hi in self._axes:
            ok &= (Q[i] >= lo) & (Q[i] <= hi)
        return ok
