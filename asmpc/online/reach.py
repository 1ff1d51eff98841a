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
        g = tables.grid
        self._bounds = [(i, g.lower[i], g.upper[i]) for i in range(g.ndim) if not g.periodic[i]]

    def time_to_reach(self, state, set_pose) -> float:
        """Minimum time [s] to enter C at ``set_pose`` from ``state``; inf if C cannot be
        reached from inside the grid; NaN for invalid input or a state outside the table."""
        try:
            s = np.asarray(state, float)
            c = np.asarray(set_pose, float)
        except (TypeError, ValueError):
            return math.nan
        if s.shape != (3,) or c.shape != (3,) or not (np.all(np.isfinite(s)) and np.all(np.isfinite(c))):
            return math.nan
        ct, st = math.cos(c[2]), math.sin(c[2])
        dx, dy = s[0] - c[0], s[1] - c[1]
        e = (ct * dx + st * dy, -st * dx + ct * dy, (s[2] - c[2] + math.pi) % (2 * math.pi) - math.pi)
        if not all(lo <= e[i] <= hi for i, lo, hi in self._bounds):
            return math.nan
        t = float(self._interp(self._T, np.array(e).reshape(3, 1))[0])
        return math.inf if t >= self._never - 1e-9 else t

    def can_reach(self, state, set_pose, within_s: float) -> bool:
        """True if C at ``set_pose`` can be reached from ``state`` within ``within_s`` seconds
        (False for invalid input or a state outside the table)."""
        if not within_s >= 0.0:
            return False
        t = self.time_to_reach(state, set_pose)
        return bool(t <= within_s)
