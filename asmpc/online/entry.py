"""Finishing inside the horizon: cloud paths that enter the target set part-way through Δ.

The DP credits a path with V = 0 from the first substep at which it enters the target set
(first exit, checked after every substep: docs/design.md). The step must score the cloud the
same way, or it gives no credit to a path that passes through the target at 0.8 s and
drives on: J_i = cost_i + V(end_i) would rank it after a path that only ends near the
target, and the vehicle flies another loop. Here a path entering at sample k is scored as
its running cost up to k (V = 0 there), and the decision carries the controls up to entry
only (``Decision.duration_s``).

Everything is in the vehicle's body frame at the step (cloud samples as stored): the target
position is b = R(-θ)(p_t - p). Every path sample is listed once, at setup, in a uniform grid
of cells tol_p wide (the samples are fixed in the body frame); a step reads the few cells
that meet the target disk (a few hundred of the 15,000 samples) and tests those exactly:
|p_k - b|² <= tol² and |wrap(θ - θ_t + θ_k)| <= tol_h. The check is skipped altogether when
the target is out of every path's reach.
"""

from __future__ import annotations

import json
import math

import numpy as np

TWO_PI = 2.0 * math.pi


def path_running_cost(controls: np.ndarray, running_cost_json: str, segment_s: float, samples: int,
                      total: np.ndarray) -> np.ndarray:
    """Cumulative running cost [cost units] at each of ``samples`` path samples (start = 0), (N, S).

    The SE(2) running cost depends on the controls only (the config refuses state weights for
    se2 models), so it accrues linearly inside each constant-control segment. ``total`` (the
    stored /cloud/cost) checks the reconstruction; where it disagrees (a cost we cannot
    rebuild), the cost is prorated in time instead, which is exact for a time-only cost.
    """
    N, K, m = controls.shape
    sub = (samples - 1) // K
    if sub * K != samples - 1:
        raise ValueError(f"path samples {samples} do not split into {K} segments")
    try:
        rc = json.loads(running_cost_json)
        w = np.asarray(rc.get("control", [0.0] * m), float)
        rate = float(rc.get("time", 0.0)) + (w * controls ** 2).sum(axis=-1)      # (N, K) cost per s
        if any(float(x) != 0.0 for x in rc.get("state", [])):
            rate = None
    except (ValueError, TypeError, AttributeError):
        rate = None
    h = segment_s / sub
    if rate is not None:
        per_sample = np.repeat(rate * h, sub, axis=1)                             # (N, S-1)
        cum = np.concatenate([np.zeros((N, 1)), np.cumsum(per_sample, axis=1)], axis=1)
        if np.allclose(cum[:, -1], total, rtol=1e-9, atol=1e-9):
            return cum
    frac = np.linspace(0.0, 1.0, samples)
    return np.asarray(total, float)[:, None] * frac[None, :]


class TargetEntry:
    """First entry of every cloud path into the target set (|position| <= ``tol_p`` [m] and
    |heading| <= ``tol_h`` [rad] relative to the target pose).

    ``px1, py1, th1`` (S-1, N): path samples after the start, sample-major, body frame;
    ``q1`` = px1² + py1²; ``cum`` (N, S) cumulative running cost; ``sample_s`` the time
    between samples [s].
    """

    def __init__(self, px1, py1, th1, q1, cum, sample_s: float, tol_p: float, tol_h: float):
        self.cum1 = np.ascontiguousarray(cum[:, 1:].T)      # (S-1, N), sample-major
        self.sample_s = float(sample_s)
        self.tol_p, self.tol_h = float(tol_p), float(tol_h)
        self.reach = float(np.sqrt(q1.max())) if q1.size else 0.0
        # broad phase: a uniform grid of cell size tol_p over the body frame, every path sample
        # (flat index k * N + i of the sample-major arrays) listed by cell (CSR layout)
        self.N = px1.shape[1]
        self._pxf, self._pyf = px1.ravel(), py1.ravel()
        self._thf = np.remainder(th1.ravel(), TWO_PI)             # headings in [0, 2π)
        self._first = np.empty(px1.shape[1], dtype=np.int64)
        self._S1 = px1.shape[0]
        h = max(self.tol_p, 1e-3)
        self._h, self._lo = h, -self.reach - h
        self._nx = int(math.ceil((2.0 * self.reach + 2.0 * h) / h)) + 1
        ix = np.clip(np.floor((self._pxf - self._lo) / h).astype(np.int64), 0, self._nx - 1)
        iy = np.clip(np.floor((self._pyf - self._lo) / h).astype(np.int64), 0, self._nx - 1)
        key = ix * self._nx + iy
        self._flat = np.argsort(key, kind="stable")
        self._starts = np.searchsorted(key[self._flat], np.arange(self._nx * self._nx + 1))

    def enabled(self) -> bool:
        return self.tol_p > 0.0 and self.tol_h > 0.0

    def entries(self, bx: float, by: float, phi: float, drift=None):
        """Paths that enter the target, for the target at (bx, by) in the body frame and the
        heading offset ``phi`` = θ - θ_target. Returns (paths, samples k >= 1, cost up to k)
        as arrays (possibly empty). Broad phase: the samples listed in the grid cells that
        meet the target disk; exact test on those only.

        ``drift``: None or the current (w_x, w_y) in the body frame [m/s]; sample k (time
        t_k = k · sample_s) then lies at p_k + w t_k (a kinematic current: exact), so the
        broad phase widens the disk by |w| Δ and the exact test moves every sample."""
        empty = np.empty(0, dtype=np.intp)
        tol, h, lo, nx = self.tol_p, self._h, self._lo, self._nx
        wide = tol
        if drift is not None:
            wx, wy = float(drift[0]), float(drift[1])
            wide = tol + math.hypot(wx, wy) * self.sample_s * self._S1
        ix0, ix1 = int(math.floor((bx - wide - lo) / h)), int(math.floor((bx + wide - lo) / h))
        iy0, iy1 = int(math.floor((by - wide - lo) / h)), int(math.floor((by + wide - lo) / h))
        ix0, iy0, ix1, iy1 = max(ix0, 0), max(iy0, 0), min(ix1, nx - 1), min(iy1, nx - 1)
        if ix0 > ix1 or iy0 > iy1:
            return empty, empty, np.empty(0)
        st = self._starts
        parts = [self._flat[st[ix * nx + iy0]:st[ix * nx + iy1 + 1]] for ix in range(ix0, ix1 + 1)]
        f = parts[0] if len(parts) == 1 else np.concatenate(parts)
        if f.size == 0:
            return empty, empty, np.empty(0)
        dx = self._pxf[f] - bx
        dy = self._pyf[f] - by
        if drift is not None:
            t = (f // self.N + 1) * self.sample_s             # sample k + 1 of px1 row k
            dx = dx + wx * t
            dy = dy + wy * t
        f = f[dx * dx + dy * dy <= tol * tol]
        if f.size:
            # |wrap(θ_k + phi)| <= tol_h with θ_k in [0, 2π): d = θ_k - a, a = (-phi) mod 2π
            d = np.abs(self._thf[f] - (-phi) % TWO_PI)
            f = f[(d <= self.tol_h) | (d >= TWO_PI - self.tol_h)]
        if f.size == 0:
            return empty, empty, np.empty(0)
        k, i = np.divmod(f, self.N)                       # sample index in px1 (entry at k + 1), path
        first = self._first
        first.fill(self._S1)
        np.minimum.at(first, i, k)                        # the first entry of every path
        paths = np.flatnonzero(first < self._S1)
        k = first[paths]
        return paths, k + 1, self.cum1[k, paths]
