"""State constraints compiled into the value function (numpy-only, importable without JAX)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Constraints:
    """State constraints compiled into the DP (target-relative coordinates).

    ``obstacles``: circles (cx, cy, r) on state axes 0 and 1 [m]; ``lower``/``upper``: an
    optional box on the states (None = unbounded). A state violating them is infeasible.
    """
    obstacles: tuple = ()
    lower: tuple | None = None
    upper: tuple | None = None

    @property
    def active(self) -> bool:
        return bool(self.obstacles) or self.lower is not None

    def violated(self, x, xp=np):
        bad = xp.zeros(x.shape[:-1], dtype=bool)
        for cx, cy, r in self.obstacles:
            bad = bad | ((x[..., 0] - cx) ** 2 + (x[..., 1] - cy) ** 2 <= r * r)
        if self.lower is not None:
            lo = xp.asarray(self.lower)
            hi = xp.asarray(self.upper)
            bad = bad | xp.any((x < lo) | (x > hi), axis=-1)
        return bad
