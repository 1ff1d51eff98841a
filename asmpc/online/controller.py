"""The AS-MPC step (SPEC §6): move the stored cloud to the sampled state, mask points whose
path enters an obstacle, evaluate running cost + V at every remaining point by simplex
interpolation, apply the control sequence of the best point.

SE(2) reduction: V is tabulated over e = the pose relative to the target, so with
φ = θ - θ_t and R(·) a planar rotation, a body-frame cloud point d = (dx, dy, dθ) lands at

    e_point = (R(-θ_t)(p - p_t) + R(φ) d_xy,  θ - θ_t + dθ)

— one rotation of the cloud per step, for any target. Obstacles are moved into the body
frame instead of moving every path sample into the world (cheaper: few obstacles, many
samples). The step never raises: see :class:`~asmpc.online.decision.Status`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.online.cloud_values import CloudValues, HaloTable, se2_grid_bounds
from asmpc.online.decision import Decision, Status
from asmpc.online.frames import GridBounds, as_pose, relative_pose, wrap as _wrap
from asmpc.online.tables import Tables


class Controller:
    """Set up once per artifact (OSQP-style), then call :meth:`step` every Δ.

    ``budget_us`` / ``chunk_size`` / ``obstacle_margin_m`` override the artifact's values. The
    cloud is evaluated in chunks of ``chunk_size`` points (cheapest paths first); when the
    budget is spent after a chunk, the best point so far is returned with status
    BUDGET_EXCEEDED. A path is masked when it comes within radius + ``obstacle_margin_m``
    of an obstacle (the margin leaves room to turn away at the next step; it is dropped,
    with a message, only when no path keeps it).
    """

    def __init__(self, tables: Tables, budget_us: float | None = None, chunk_size: int | None = None,
                 obstacle_margin_m: float | None = None):
        self.tables = tables
        self.obstacle_margin_m = float(tables.obstacle_margin_m if obstacle_margin_m is None else obstacle_margin_m)
        self.budget_us = float(tables.budget_us if budget_us is None else budget_us)
        self.chunk_size = int(tables.chunk_size if chunk_size is None else chunk_size)
        self._interp = SimplexInterpolator(tables.grid, np)      # single-point queries (value())
        self._Vp = self._interp.pad(tables.V)
        # the step's evaluator: halo-padded V, preallocated buffers, cloud in chunks
        reach = se2_grid_bounds(tables.grid, tables.cloud_points)
        self._halo = HaloTable(tables.grid, tables.V, *reach)
        self._values = CloudValues(self._halo, tables.cloud_points, tables.cloud_cost, *reach,
                                   chunk_size=self.chunk_size)
        self._VTp = None if tables.V_T is None else [self._interp.pad(v) for v in tables.V_T]
        self._cost = np.ascontiguousarray(tables.cloud_cost)
        self._px = np.ascontiguousarray(tables.cloud_paths[:, :, 0])
        self._py = np.ascontiguousarray(tables.cloud_paths[:, :, 1])
        # path samples after the start, sample-major (S-1, N), their |p|², buffers (see _mask)
        self._px1, self._py1 = np.ascontiguousarray(self._px[:, 1:].T), np.ascontiguousarray(self._py[:, 1:].T)
        self._q1 = self._px1 ** 2 + self._py1 ** 2
        self._d2, self._d2_tmp = np.empty_like(self._q1), np.empty_like(self._q1)
        self._n = len(self._cost)
        self._reach = float(np.sqrt(self._px ** 2 + self._py ** 2).max())
        self._grid_bounds = GridBounds(tables.grid)
        self._v_max = tables.v_max
        self._nan3 = np.full(3, np.nan)
        self._lo = [float(v) for v in self._interp.lower]
        self._inv = [float(v) for v in self._interp.inv_spacing]
        self._map = np.zeros((3, 4))          # body-frame [d; 1] -> grid units, filled per step
        self._map[2, 2] = self._inv[2]

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _world(state, dx, dy, dth):
        """World pose reached from ``state`` by the body-frame displacement (dx, dy, dθ)."""
        c, s = math.cos(state[2]), math.sin(state[2])
        return np.array([state[0] + c * dx - s * dy, state[1] + s * dx + c * dy, _wrap(state[2] + dth)])

    def _fallback(self, status, t0, state=None, message=""):
        fp = self.tables.fallback_point
        pred = self._world(state, fp[0], fp[1], fp[2]) if state is not None else self._nan3.copy()
        return Decision(self.tables.fallback_controls.copy(), self.tables.segment_s, pred, math.inf, -1,
                        status, (time.perf_counter_ns() - t0) / 1e3, 0, message)

    _pose = staticmethod(as_pose)

    def compiled_obstacles_world(self, target):
        """The obstacles compiled into V (target frame), placed in the world for ``target``."""
        ct, st = math.cos(target[2]), math.sin(target[2])
        return [(target[0] + ct * cx - st * cy, target[1] + st * cx + ct * cy, r)
                for cx, cy, r in self.tables.compiled_obstacles]

    def _mask(self, s, obs, margin):
        """One pass over the obstacles in reach. Returns None when none is in reach (nothing
        to mask: the step runs unmasked), else (kept, hit, clearance): ``kept`` marks paths
        that come within radius + margin (or, for a vehicle already inside the margin,
        closer than it is now), ``hit`` paths that enter an obstacle, and ``clearance()``
        gives every path's smallest and end clearance [m] (computed only when needed). The
        start sample is left out: where the vehicle already is is no choice.

        Per obstacle centre b (body frame), |p - b|² - |b|² = |p|² - 2 p·b over every sample
        in four in-place passes on preallocated sample-major buffers, then its minimum over
        samples; the tests compare that with r² - |b|² and (r + keep)² - |b|²."""
        cb, sb = math.cos(s[2]), math.sin(s[2])
        blocked = hit = None
        found = []
        d2, tmp = self._d2, self._d2_tmp
        for ox, oy, r in obs.tolist():        # Python floats: cheap scalar arithmetic
            bx = cb * (ox - s[0]) + sb * (oy - s[1])
            by = -sb * (ox - s[0]) + cb * (oy - s[1])
            dist = math.hypot(bx, by)
            if dist > r + margin + self._reach:
                continue                      # out of reach of every path
            np.multiply(self._px1, -2.0 * bx, out=d2)
            np.add(d2, self._q1, out=d2)
            np.multiply(self._py1, -2.0 * by, out=tmp)
            np.add(d2, tmp, out=d2)
            low = d2.min(axis=0)
            b2 = bx * bx + by * by
            # keep the margin; already inside it, at least do not come any closer
            keep_r = r + min(margin, dist - r)
            inside = low <= r * r - b2
            near = (low < keep_r * keep_r - b2) if keep_r > 0.0 else inside
            if blocked is None:
                blocked, hit = near | inside, inside
            else:
                blocked |= near
                blocked |= inside
                hit |= inside
            found.append((low, bx, by, r))
        if not found:
            return None

        def clearance():
            along = np.full(self._n, math.inf)
            end = np.full(self._n, math.inf)
            for low, bx, by, r in found:
                np.minimum(along, np.sqrt(np.maximum(low + (bx * bx + by * by), 0.0)) - r, out=along)
                np.minimum(end, np.hypot(self._px1[-1] - bx, self._py1[-1] - by) - r, out=end)
            return along, end
        return blocked, hit, clearance

    def _least_bad(self, t0, s, clearance):
        """Every path enters an obstacle: fly the one that stays clearest, ties broken by the
        clearance of its end point (documented fallback)."""
        along, end = clearance()
        i = int(np.lexsort((-end, -along))[0])
        pred = self._world(s, *self.tables.cloud_points[i].tolist())
        return Decision(self.tables.cloud_controls[i], self.tables.segment_s, pred, math.inf, i, Status.ALL_BLOCKED,
                        (time.perf_counter_ns() - t0) / 1e3, self._n,
                        f"every cloud path enters an obstacle; flying the clearest ({along[i]:.2f} m)")

    relative_pose = staticmethod(relative_pose)

    def _in_table(self, e):
        return self._grid_bounds.contains(e)

    def value(self, state, target, time_to_go_s: float | None = None) -> float:
        """Interpolated V at ``state`` for ``target`` (NaN if invalid or outside the table).

        For finite-horizon tables ``time_to_go_s`` picks V_T at that time to go (a multiple
        of Δ; default: the full horizon T); otherwise it must be None.
        """
        s, t = self._pose(state), self._pose(target)
        if s is None or t is None:
            return math.nan
        e = self.relative_pose(s, t)
        if not self._in_table(e):
            return math.nan
        table = self._Vp
        tb = self.tables
        if tb.V_T is not None:
            j = len(tb.times_s) - 1 if time_to_go_s is None else int(np.argmin(np.abs(tb.times_s - time_to_go_s)))
            if time_to_go_s is not None and abs(tb.times_s[j] - time_to_go_s) > 1e-9:
                return math.nan
            table = self._VTp[j]
        elif time_to_go_s is not None:
            return math.nan
        return float(self._interp(table, np.array(e, dtype=float).reshape(3, 1))[0])

    # ------------------------------------------------------------------ the step
    def step(self, state, target, obstacles=()) -> Decision:
        """One AS-MPC decision for ``state`` = (x, y, θ) towards ``target`` = (x, y, θ) [m, rad].

        ``obstacles``: iterable of circles (x, y, radius) [m] in the world frame, known now.
        """
        t0 = time.perf_counter_ns()
        try:
            return self._step(t0, state, target, obstacles)
        except Exception as exc:   # the control loop must never see an exception
            s = self._pose(state)
            return self._fallback(Status.INTERNAL_ERROR, t0, s, f"{type(exc).__name__}: {exc}")

    def _step(self, t0, state, target, obstacles):
        s = self._pose(state)
        if s is None:
            return self._fallback(Status.INVALID_STATE, t0, None, f"state must be 3 finite numbers, got {state!r}")
        t = self._pose(target)
        if t is None:
            return self._fallback(Status.INVALID_TARGET, t0, s, f"target must be 3 finite numbers, got {target!r}")
        obs = None
        if obstacles is not None and len(obstacles):
            try:
                obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
            except (TypeError, ValueError):
                obs = None
            if obs is None or not np.all(np.isfinite(obs)) or np.any(obs[:, 2] < 0):
                return self._fallback(Status.INVALID_OBSTACLES, t0, s,
                                      "obstacles must be finite (x, y, radius >= 0) triples")
        if self.tables.compiled_obstacles:
            # compiled obstacles move with the target; paths through them are masked too
            world = np.asarray(self.compiled_obstacles_world(t), float).reshape(-1, 3)
            obs = world if obs is None else np.vstack([obs, world])
        ex, ey, eth = self.relative_pose(s, t)
        if not self._in_table((ex, ey, eth)):
            return self._fallback(Status.OUT_OF_TABLE, t0, s,
                                  f"pose relative to target ({ex:.2f}, {ey:.2f}) m is outside the value grid")
        # cloud in the target frame, directly in grid units: g = (e - lower) * inv_spacing
        phi = s[2] - t[2]
        kx, ky, kt = self._inv
        c, sn = math.cos(phi), math.sin(phi)
        A = self._map
        A[0, 0], A[0, 1], A[0, 3] = c * kx, -sn * kx, (ex - self._lo[0]) * kx
        A[1, 0], A[1, 1], A[1, 3] = sn * ky, c * ky, (ey - self._lo[1]) * ky
        A[2, 3] = (eth - self._lo[2]) * kt
        self._values.set_map(A)
        blocked, relaxed = None, False
        if obs is not None:
            masked = self._mask(s, obs, self.obstacle_margin_m)
            if masked is not None:
                blocked, hit, clearance = masked
                if blocked.all() and self.obstacle_margin_m > 0:
                    blocked, relaxed = hit, True                  # keep the radius, drop the margin
                if blocked.all():
                    return self._least_bad(t0, s, clearance)
        budget_ns = self.budget_us * 1e3
        best_j, best_i, evaluated, status = math.inf, -1, 0, Status.OK
        for chunk, (lo, hi) in enumerate(self._values.bounds):
            j = self._values.values(chunk)
            if blocked is not None:
                np.copyto(j, math.inf, where=blocked[lo:hi])
            k = int(j.argmin())
            if j[k] < best_j:
                best_j, best_i = float(j[k]), lo + k
            evaluated = hi
            if hi < self._n and time.perf_counter_ns() - t0 > budget_ns:
                status = Status.BUDGET_EXCEEDED
                break
        if best_i < 0 or not math.isfinite(best_j):
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point has a finite value")
        if best_j - self._cost[best_i] >= self._v_max:
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point can reach the target (V = v_max)")
        pred = self._world(s, *self.tables.cloud_points[best_i].tolist())
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        msg = "" if status is Status.OK else f"budget {self.budget_us:.0f} us spent after {evaluated} points"
        if relaxed:
            msg = (msg + "; " if msg else "") + f"clearance margin {self.obstacle_margin_m} m relaxed: no path kept it"
        return Decision(self.tables.cloud_controls[best_i], self.tables.segment_s, pred, best_j, best_i,
                        status, elapsed, evaluated, msg)
