"""Obstacles known on line: which cloud paths they block, and what they add to the cost to go.

Two jobs, both in the vehicle's body frame at the step (the obstacles are moved, not the
15,000 path samples):

* :class:`PathMask` marks the paths that come within radius + margin of an obstacle
  (``blocked``) or enter it (``hit``). Obstacles are processed nearest surface first, one
  in-place pass over the sample-major path samples each (|p|² - 2 p·b against
  r² - |b|²), and the caller's deadline is checked before each pass, so thousands of
  obstacles in reach cost at most the budget: the farther ones are then left out and the
  caller reports BUDGET_EXCEEDED.
* :class:`DetourCost` is the on-line alteration of V around obstacles (SPEC §8): V was
  compiled without them, so from a cloud end point p whose straight line to the target
  crosses an obstacle (inflated by the margin), the shortest planar path around that disk
  is longer than the straight line by

      L(p) = sqrt(|a|² - R²) + sqrt(|b|² - R²) + R (∠(a, b) - acos(R/|a|) - acos(R/|b|)) - |p - t|

  (a = p - c, b = t - c: two tangents and the arc between them). L times the cost per metre
  of V (measured from the table at setup: min over nodes of V / (distance - tolerance)) is
  added to J. The vehicle therefore turns away while paths that keep the margin still exist,
  instead of driving into the margin until none does. Detours around several obstacles are
  added independently (an over-estimate where one detour clears two).
"""

from __future__ import annotations

import math

import numpy as np

from asmpc.online.clock import work_ns

#: radii beyond this are replaced by a circle of this radius tangent at the same nearest point
#: (the sagitta over a cloud's reach of a few metres is below a micrometre), so that no
#: squared distance can overflow
BIG_RADIUS_M = 1.0e6

#: the nearest obstacles in reach that are masked whatever the budget (~35 µs each here): a
#: decision may come late, but not through one of them. Past these, the deadline decides
#: (600–3,000 obstacles over 120 m × 120 m put 3–6 in reach; 10,000 over 90 m × 90 m, ~33).
ALWAYS_MASKED = 16


def running_estimate(est: float, measured: float, weight: float = 0.2) -> float:
    """Update a running time estimate [ns]. A measurement above 2× the estimate (the process
    was preempted, a page fault) counts as 2× only, so one stall does not make the next steps
    believe they have no time left; the estimate still follows a lasting slow-down."""
    return (1.0 - weight) * est + weight * min(measured, 2.0 * est)


#: how fast a recent peak time is forgotten: × this per measurement (30 measurements: × 0.4)
PEAK_DECAY = 0.97


#: × this per step in which the work a peak times was skipped because of that peak: a peak is
#: only measured when its work runs, so one slow spike (a page fault, a preemption) would
#: otherwise switch that work off for good; halved per skip, a 1 ms spike is forgotten in ~5 steps
SKIPPED_DECAY = 0.5


def decaying_peak(peak: float, measured: float, decay: float = PEAK_DECAY) -> float:
    """Update the recent peak of a time [ns]: the larger of ``measured`` and ``decay`` × the old
    peak. The step plans the work it may still cut by these peaks, not by the running means:
    in the control loop the same numpy work takes up to 3× its warm time (caches emptied by
    the sweep's adoption, the automata, the masks; measured on the reference machine), and a
    plan made from a mean runs past the deadline by the difference (docs/hybrid.md, Budget)."""
    return max(float(measured), decay * peak)


class PathMask:
    """Blocked / hit paths for on-line obstacles. ``px1, py1`` (S-1, N): path samples after the
    start, sample-major, body frame; ``q1`` = px1² + py1²; ``buf`` two arrays of that shape."""

    def __init__(self, px1, py1, q1, buf):
        self.px1, self.py1, self.q1 = px1, py1, q1
        self.n = px1.shape[1]
        self.reach = float(np.sqrt(q1.max())) if q1.size else 0.0
        self._d2, self._tmp = buf
        self.pass_peak_ns = 20_000.0     # recent peak of one obstacle pass (decaying_peak) [ns]

    def in_reach(self, s, obs: np.ndarray, margin: float):
        """Obstacles of ``obs`` (k, 3) that some path can reach, nearest surface first, as lists
        of body-frame (bx, by, r, dist) Python floats."""
        cb, sb = math.cos(s[2]), math.sin(s[2])
        if len(obs) <= 8:               # a few: Python floats are cheaper than numpy calls
            out = []
            for ox, oy, r in obs.tolist():
                dx, dy = ox - s[0], oy - s[1]
                dist = math.hypot(dx, dy)
                if dist - r <= margin + self.reach:
                    out.append(self._body(cb, sb, dx, dy, r, dist))
            out.sort(key=lambda o: o[3] - o[2])
            return out
        dx, dy = obs[:, 0] - s[0], obs[:, 1] - s[1]
        dist = np.sqrt(dx * dx + dy * dy)      # local obstacles (inputs.local_obstacles): no overflow
        gap = dist - obs[:, 2]
        idx = np.flatnonzero(gap <= margin + self.reach)      # NaN never passes
        idx = idx[np.argsort(gap[idx], kind="stable")]
        return [self._body(cb, sb, float(dx[i]), float(dy[i]), float(obs[i, 2]), float(dist[i])) for i in idx]

    @staticmethod
    def _body(cb, sb, dx, dy, r, dist):
        if r > BIG_RADIUS_M and dist > 0.0:        # same nearest point, bounded radius
            k = (dist - r + BIG_RADIUS_M) / dist
            dx, dy, r, dist = dx * k, dy * k, BIG_RADIUS_M, dist - r + BIG_RADIUS_M
        return cb * dx + sb * dy, -sb * dx + cb * dy, r, dist

    def mask(self, near, margin: float, deadline_ns: float):
        """Masks for the obstacles ``near`` (from :meth:`in_reach`), processed in order: the
        first ``ALWAYS_MASKED``, then as many as fit before ``deadline_ns``
        (:func:`~asmpc.online.clock.work_ns`) by the running per-pass estimate. Returns (blocked, hit, clearance, done):
        ``blocked`` marks paths within radius + margin (or, for a vehicle already inside the
        margin, closer than it is now), ``hit`` paths that enter an obstacle, ``clearance()``
        every path's smallest and end clearance [m] (computed only when needed), ``done`` the
        number of obstacles processed. The start sample is left out: where the vehicle
        already is is no choice."""
        blocked = hit = None
        found = []
        d2, tmp = self._d2, self._tmp
        start = work_ns()
        # how many passes surely fit, from the recent peak (the always-masked ones run whatever
        # the time): past those the clock is read before each pass (~1 µs a read, ~30 µs a pass)
        peak = max(self.pass_peak_ns, 1.0)
        left = (deadline_ns - start) / peak
        sure = len(near) if left >= len(near) else max(ALWAYS_MASKED, int(left) if left > 0 else 0)
        for n, (bx, by, r, dist) in enumerate(near):
            if n >= sure and work_ns() + peak > deadline_ns:
                break
            np.multiply(self.px1, -2.0 * bx, out=d2)
            np.add(d2, self.q1, out=d2)
            np.multiply(self.py1, -2.0 * by, out=tmp)
            np.add(d2, tmp, out=d2)
            low = d2.min(axis=0)
            b2 = bx * bx + by * by
            keep_r = r + min(margin, dist - r)
            inside = low <= r * r - b2
            near_ = (low < keep_r * keep_r - b2) if keep_r > 0.0 else inside
            if blocked is None:
                blocked, hit = near_ | inside, inside
            else:
                blocked |= near_
                blocked |= inside
                hit |= inside
            found.append((low, bx, by, r, dist))
        self.pass_peak_ns = decaying_peak(self.pass_peak_ns, (work_ns() - start) / len(found))

        self._found = found

        def clearance():
            along = np.full(self.n, math.inf)
            end = np.full(self.n, math.inf)
            for low, bx, by, r, _ in found:
                np.minimum(along, np.sqrt(np.maximum(low + (bx * bx + by * by), 0.0)) - r, out=along)
                ex, ey = self.px1[-1] - bx, self.py1[-1] - by
                np.minimum(end, np.sqrt(ex * ex + ey * ey) - r, out=end)
            return along, end
        return blocked, hit, clearance, len(found)

    def blocked_with(self, margin: float) -> np.ndarray:
        """Paths of the last :meth:`mask` that come within radius + ``margin`` (a smaller
        margin than the mask's: relaxing it step by step costs one comparison per obstacle)."""
        out = np.zeros(self.n, dtype=bool)
        for low, bx, by, r, dist in self._found:
            keep_r = r + min(margin, dist - r)
            b2 = bx * bx + by * by
            out |= (low < keep_r * keep_r - b2) if keep_r > 0.0 else (low <= r * r - b2)
            out |= low <= r * r - b2
        return out


class DetourCost:
    """Cost terms for on-line obstacles at every cloud end point, in the body frame.

    * the detour: c_per_m × (shortest path around the disk of radius R - straight line) to
      the target (module docstring);
    * a barrier inside that disk: c_per_m × (R - |p - c|) × (1 + inward), inward = the
      component of the end heading towards the centre (0..1). An end point inside R (which
      is radius + margin + slack) is allowed, but one that also heads at the obstacle leaves
      the next step no path that keeps the margin.

    ``ex, ey, eth`` (N,) end points [m, m, rad] (heading relative to the vehicle's)."""

    def __init__(self, ex, ey, eth, reach: float, cost_per_m: float):
        self.ex, self.ey = np.ascontiguousarray(ex), np.ascontiguousarray(ey)
        self.hx, self.hy = np.cos(eth), np.sin(eth)
        self.reach, self.cost_per_m = float(reach), float(cost_per_m)
        self.penalty = np.zeros(len(ex))
        # a batch of k disks costs (BATCH_OVERHEAD + k) units: the recent peak of a unit [ns]
        # (warm, 745 points: 91 / 113 / 143 µs for k = 1 / 2 / 3, i.e. ~65 µs of numpy calls
        # paid once and ~28 µs a disk; in the control loop up to 3× that)
        self.unit_peak_ns = 30_000.0

    #: a batch's fixed cost, in units of one disk's (add_many's numpy calls are paid once per batch)
    BATCH_OVERHEAD = 2.0

    def fits(self, left_ns: float) -> int:
        """How many disks one batch surely does in ``left_ns`` [ns] (by the unit's recent peak)."""
        n = left_ns / max(self.unit_peak_ns, 1.0) - self.BATCH_OVERHEAD
        return int(min(n, 1e9)) if n > 0 else 0          # an infinite deadline: any batch

    def _timed(self, now: int, k: int) -> None:
        self.unit_peak_ns = decaying_peak(self.unit_peak_ns, (work_ns() - now) / (self.BATCH_OVERHEAD + k))

    def add(self, bx, by, R, tx, ty) -> None:
        """Add the detour and barrier of one disk (bx, by, R) to :attr:`penalty`."""
        self.add_many(np.array([[bx, by]]), np.array([R]), tx, ty)

    def add_many(self, B: np.ndarray, R: np.ndarray, tx: float, ty: float) -> None:
        """Add the detours and barriers of the disks with body-frame centres ``B`` (k, 2) and
        radii ``R`` (k,) to :attr:`penalty`: the tests as (k, N) arrays (the numpy calls are paid
        once for all k disks; a call costs ~1 µs on 745 points, more than its arithmetic), the
        square roots and the atan2 only on the (disk, point) pairs that need them, summed per
        point with ``bincount``."""
        now = work_ns()
        bx, by = B[:, :1], B[:, 1:2]
        Rc = R.reshape(-1, 1)
        R2 = Rc * Rc
        ax = self.ex - bx                                  # (k, N): end point - centre
        ay = self.ey - by
        da2 = ax * ax + ay * ay
        row, col = np.nonzero(da2 < R2)                   # end points inside a disk: the barrier
        if row.size:
            da = np.sqrt(da2[row, col])
            inward = np.maximum(-(self.hx[col] * ax[row, col] + self.hy[col] * ay[row, col]) / np.maximum(da, 1e-12), 0.0)
            bar = (R[row] - da) * (1.0 + inward)
            self.penalty += self.cost_per_m * np.bincount(col, weights=bar, minlength=len(self.penalty))
        # the segment end point -> target passes within R of the centre (closest point at s in [0, 1])
        cx, cy = tx - bx, ty - by                          # (k, 1): target - centre
        dx, dy = cx - ax, cy - ay                          # target - end point
        L2 = dx * dx + dy * dy
        sp = -(ax * dx + ay * dy)
        np.divide(sp, np.maximum(L2, 1e-300), out=sp)
        np.clip(sp, 0.0, 1.0, out=sp)
        qx, qy = ax + sp * dx, ay + sp * dy
        blocked = qx * qx + qy * qy < R2
        if not blocked.any():
            self._timed(now, len(R))
            return
        # the exact detour on the blocked (obstacle, point) pairs only, summed per point
        row, col = np.nonzero(blocked)
        ax, ay, da2 = ax[row, col], ay[row, col], da2[row, col]
        cx, cy, Rv = cx[row, 0], cy[row, 0], Rc[row, 0]
        R2 = Rv * Rv
        # arc = ∠(a, b) - acos(R/|a|) - acos(R/|b|) with one atan2: the angle of
        # (P + iQ)(R - i t_a)(R - i t_b), P = a·b, Q = |a × b|, t = tangent lengths
        ta = np.sqrt(np.maximum(da2 - R2, 0.0))            # end point inside R: no tangent
        tb = np.sqrt(np.maximum(cx * cx + cy * cy - R2, 0.0))
        P = ax * cx + ay * cy
        Q = np.abs(ax * cy - ay * cx)
        U = R2 - ta * tb
        W = Rv * (ta + tb)
        arc = np.arctan2(Q * U - P * W, P * U + Q * W)
        length = ta + tb + Rv * np.maximum(arc, 0.0)
        extra = np.maximum(length - np.sqrt(L2[row, col]), 0.0)
        self.penalty += self.cost_per_m * np.bincount(col, weights=extra, minlength=len(self.penalty))
        self._timed(now, len(R))


def cost_per_metre(grid, V: np.ndarray, v_max: float, tol_p: float) -> float:
    """A lower bound of V's cost per metre of distance to the target, from the table: min over
    nodes farther than 2 m + 2 tol of V / (distance - tolerance). 0 if none qualifies."""
    axes = [np.linspace(grid.lower[i], grid.upper[i], grid.shape[i], endpoint=not grid.periodic[i])
            for i in range(2)]
    X, Y = np.meshgrid(*axes, indexing="ij")
    dist = np.hypot(X, Y)
    Vxy = np.asarray(V).reshape(grid.shape[0], grid.shape[1], -1).min(axis=2)
    sel = (dist > 2.0 + 2.0 * tol_p) & (Vxy < v_max)
    if not sel.any():
        return 0.0
    return float(np.min(Vxy[sel] / (dist[sel] - tol_p)))
