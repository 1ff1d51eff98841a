"""Finishing inside the horizon: cloud paths that enter the target set part-way through Δ.

The DP credits a path with V = 0 from the first substep at which it enters the target set
(first exit, checked after every substep: docs/design.md). The step must score the cloud the
same way, or it gives no credit to a path that passes through the target at 0.8 s and
drives on: J_i = cost_i + V(end_i) would rank it after a path that only ends near the
target, and the vehicle flies another loop. Here a path entering at sample k is scored as
its running cost up to k (V = 0 there), and the decision carries the controls up to entry
only (``Decision.duration_s``).

Everything is in the vehicle's body frame at the step (cloud samples as stored): the target
position is b = R(-θ)(p_t - p). A broad phase keeps the paths whose bounding box (fixed in
the body frame, computed once) meets the square around the target disk; on those only,
a sample p_k is inside when |p_k - b|² <= tol² and |wrap(θ - θ_t + θ_k)| <= tol_h. The
check is skipped altogether when the target is out of every path's reach.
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
    between samples [s]. Buffers are shared with the obstacle mask (same shape).
    """

    def __init__(self, px1, py1, th1, q1, cum, sample_s: float, tol_p: float, tol_h: float, buf):
        self.px1, self.py1, self.th1, self.q1 = px1, py1, th1, q1
        self.cum1 = np.ascontiguousarray(cum[:, 1:].T)      # (S-1, N), sample-major
        self.sample_s = float(sample_s)
        self.tol_p, self.tol_h = float(tol_p), float(tol_h)
        self.reach = float(np.sqrt(q1.max())) if q1.size else 0.0
        self._d2, self._tmp = buf
        # per-path bounding boxes (body frame): the broad phase of :meth:`entries`
        self.xmin, self.xmax = px1.min(axis=0), px1.max(axis=0)
        self.ymin, self.ymax = py1.min(axis=0), py1.max(axis=0)

    def enabled(self) -> bool:
        return self.tol_p > 0.0 and self.tol_h > 0.0

    def in_reach(self, bx: float, by: float) -> bool:
        return math.hypot(bx, by) <= self.reach + self.tol_p

    def entries(self, bx: float, by: float, phi: float):
        """Paths that enter the target, for the target at (bx, by) in the body frame and the
        heading offset ``phi`` = θ - θ_target. Returns (paths, samples k >= 1, cost up to k)
        as arrays (possibly empty). Broad phase: paths whose bounding box meets the square
        around the target disk; exact test sample by sample on those only."""
        tol = self.tol_p
        cand = np.flatnonzero((self.xmin <= bx + tol) & (self.xmax >= bx - tol) &
                              (self.ymin <= by + tol) & (self.ymax >= by - tol))
        empty = np.empty(0, dtype=np.intp)
        if cand.size == 0:
            return empty, empty, np.empty(0)
        dx = self.px1[:, cand] - bx
        dy = self.py1[:, cand] - by
        inside = dx * dx + dy * dy <= tol * tol                            # (S-1, k)
        head = np.abs(np.remainder(self.th1[:, cand] + (phi + math.pi), TWO_PI) - math.pi)
        ok = inside & (head <= self.tol_h)
        hit = ok.any(axis=0)
        if not hit.any():
            return empty, empty, np.empty(0)
        paths = cand[hit]
        first = ok[:, hit].argmax(axis=0)                  # first sample index in px1 (k - 1)
        return paths, first + 1, self.cum1[first, paths]
