"""Backward attainable sets as a query: can the set C placed at pose c be reached from z
within t? (SPEC §7: RAS-MPC keeps its intermediate points inside A_b.)

The artifact's ``/backward/time_to_reach`` tabulates, over z relative to c (c's frame),
the minimum time to enter C = {|position| <= tol_p, |heading| <= tol_θ}, converged over
the whole grid (+inf where C cannot be reached from inside it). A_b(t; c) = {z : T(z - c)
<= t}; queries are meant for t up to ``[backward] horizon_s``.
"""

from __future__ import annotations

import math

import numpy as np

from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.online.frames import GridBounds, as_pose, relative_pose
from asmpc.online.tables import Tables


class BackwardReach:
    """Set up once per artifact; queries are pure numpy and never raise."""

    def __init__(self, tables: Tables):
        if tables.time_to_reach is None:
            raise ValueError(f"{tables.path} has no backward table (add [backward] to the config)")
        self.tables = tables
        self.horizon_s = tables.backward["horizon_s"]
        self._interp = SimplexInterpolator(tables.grid, np)
        T = tables.time_to_reach
        self._never = float(np.nanmax(np.where(np.isfinite(T), T, 0.0))) * 2.0 + 1.0
        self._T = self._interp.pad(np.where(np.isfinite(T), T, self._never))
        self._grid_bounds = GridBounds(tables.grid)

    def time_to_reach(self, state, set_pose) -> float:
        """Minimum time [s] to enter C at ``set_pose`` from ``state``; inf if C cannot be
        reached from inside the grid; NaN for invalid input or a state outside the table."""
        s, c = as_pose(state), as_pose(set_pose)
        if s is None or c is None:
            return math.nan
        e = relative_pose(s, c)
        if not self._grid_bounds.contains(e):
            return math.nan
        t = float(self._interp(self._T, np.array(e).reshape(3, 1))[0])
        return math.inf if t >= self._never - 1e-9 else t

    def can_reach(self, state, set_pose, within_s: float) -> bool:
        """True if C at ``set_pose`` can be reached from ``state`` within ``within_s`` seconds
        (False for invalid input or a state outside the table)."""
        if isinstance(within_s, bool) or not isinstance(within_s, (int, float, np.integer, np.floating)) \
                or not within_s >= 0.0:
            return False
        t = self.time_to_reach(state, set_pose)
        return bool(t <= within_s)
