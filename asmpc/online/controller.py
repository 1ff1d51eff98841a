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
from typing import Iterable, Optional, Sequence, Union

import numpy as np

from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.online.cloud_values import CloudValues, HaloTable, se2_grid_bounds
from asmpc.online.decision import Decision, Status
from asmpc.online.frames import GridBounds, as_pose, relative_pose, wrap as _wrap
from asmpc.online.inputs import local_obstacles, parse_obstacles, parse_pose, path_clearance
from asmpc.online.tables import Tables
from asmpc.online.clock import work_ns
from asmpc.online.cloud_order import coarse_to_fine_order
from asmpc.online.entry import TargetEntry, path_running_cost
from asmpc.online.obstacles import DetourCost, PathMask, cost_per_metre, running_estimate


#: what the step accepts as a pose: (x, y, θ) [m, m, rad] as a tuple, list or (3,) array of
#: real numbers (asmpc/online/inputs.py says exactly what is refused)
PoseLike = Union[Sequence[float], np.ndarray]
#: obstacles: None or an iterable of (x, y, r) [m] triples, e.g. a float64 (k, 3) array
ObstaclesLike = Optional[Union[Iterable[Sequence[float]], np.ndarray]]

_INSIDE = "already inside the tables' target set (V = 0): the mission's own tolerances decide when it ends"


class Controller:
    """Set up once per artifact (OSQP-style), then call :meth:`step` every Δ (or every
    ``replan_s``).

    ``budget_us`` / ``chunk_size`` / ``obstacle_margin_m`` / ``replan_s`` override the
    artifact's values. The whole step (validation, obstacle mask, detour costs, evaluation)
    runs against one deadline, ``budget_us`` of this thread's CPU time (a preempted step keeps
    its complete decision, see :mod:`asmpc.online.clock`): obstacles are masked nearest first
    and the deadline is checked before each one; the cloud is evaluated in one pass when the time left
    allows it (the common case: no per-chunk overhead), else in chunks of ``chunk_size``
    points, each started only if its measured time still fits. Whatever was cut short gives
    BUDGET_EXCEEDED with the best decision so far; a step past its budget is never OK. The
    cloud is stored in a coarse-to-fine order (farthest-point), so any prefix of chunks covers
    the attainable set evenly.

    A path is masked when it comes within radius + ``obstacle_margin_m`` of an obstacle (the
    margin leaves room to turn away at the next step); the margin is dropped only when no
    path keeps it (status MARGIN_RELAXED). On-line obstacles also add a detour cost to the
    points whose straight line to the target they cross (:class:`~asmpc.online.obstacles.DetourCost`),
    so the vehicle turns away while margin-keeping paths still exist. A path that enters the
    target set part-way is scored by its running cost up to entry (V = 0 there, as in the
    DP) and the decision lasts until entry only (``Decision.duration_s``).
    """

    def __init__(self, tables: Tables, budget_us: float | None = None, chunk_size: int | None = None,
                 obstacle_margin_m: float | None = None, replan_s: float | None = None,
                 detour_slack_m: float | None = None, detours: bool = True):
        self.tables = tables
        self.obstacle_margin_m = float(tables.obstacle_margin_m if obstacle_margin_m is None else obstacle_margin_m)
        self.budget_us = float(tables.budget_us if budget_us is None else budget_us)
        self.chunk_size = int(tables.chunk_size if chunk_size is None else chunk_size)
        if not (self.budget_us > 0 and math.isfinite(self.budget_us)):
            raise ValueError(f"budget_us must be a positive number of microseconds, got {budget_us!r}")
        if self.chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size!r}")
        if not (self.obstacle_margin_m >= 0 and math.isfinite(self.obstacle_margin_m)):
            raise ValueError(f"obstacle_margin_m must be >= 0, got {obstacle_margin_m!r}")
        # detours are planned around radius + margin + slack: aiming exactly at the margin
        # leaves no cloud path that keeps it one step later
        self.detours = bool(detours)                 # False: mask only (V alone is the cost to go)
        self.detour_slack_m = float(self.obstacle_margin_m if detour_slack_m is None else detour_slack_m)
        if not (self.detour_slack_m >= 0 and math.isfinite(self.detour_slack_m)):
            raise ValueError(f"detour_slack_m must be >= 0, got {detour_slack_m!r}")
        self._interp = SimplexInterpolator(tables.grid, np)      # single-point queries (value())
        self._Vp = self._interp.pad(tables.V)
        self._VTp = None if tables.V_T is None else [self._interp.pad(v) for v in tables.V_T]
        # the cloud in coarse-to-fine order; Decision.index maps back to the artifact's order
        order = coarse_to_fine_order(tables.cloud_points)
        self._order = order
        pts = np.ascontiguousarray(tables.cloud_points[order])
        paths = tables.cloud_paths[order]
        self._paths = paths
        self._controls = tables.cloud_controls[order]
        self._cost = np.ascontiguousarray(tables.cloud_cost[order])
        self._n = len(self._cost)
        for a in (self._paths, self._controls, self._cost):
            a.setflags(write=False)              # decisions hand out views: nobody may edit them
        # the step's evaluator: halo-padded V, preallocated buffers; one pass or chunks
        reach = se2_grid_bounds(tables.grid, pts)
        self._halo = HaloTable(tables.grid, tables.V, *reach)
        self._full = CloudValues(self._halo, pts, self._cost, *reach, chunk_size=self._n)
        self._parts = CloudValues(self._halo, pts, self._cost, *reach, chunk_size=self.chunk_size)
        self._full_ns = 50_000.0                 # running estimates of the evaluation [ns]
        self._chunk_ns = 50_000.0
        # path samples after the start, sample-major (S-1, N), their |p|², shared buffers
        px1 = np.ascontiguousarray(paths[:, 1:, 0].T)
        py1 = np.ascontiguousarray(paths[:, 1:, 1].T)
        th1 = np.ascontiguousarray(paths[:, 1:, 2].T)
        q1 = px1 ** 2 + py1 ** 2
        buf = (np.empty_like(q1), np.empty_like(q1))
        self._pathmask = PathMask(px1, py1, q1, buf)
        self._reach = self._pathmask.reach
        samples = paths.shape[1]
        self._sample_s = tables.delta_s / (samples - 1)
        cum = path_running_cost(self._controls, tables.attrs.get("/value", {}).get("running_cost_json", "{}"),
                                tables.segment_s, samples, self._cost)
        tgt = tables.target or {}
        self._entry = TargetEntry(px1, py1, th1, q1, cum, self._sample_s,
                                  float(tgt.get("position_tolerance_m", 0.0)) if tgt.get("kind") == "pose" else 0.0,
                                  float(tgt.get("heading_tolerance_rad", 0.0)) if tgt.get("kind") == "pose" else 0.0)
        tol_p = self._entry.tol_p
        self._detour = DetourCost(paths[:, -1, 0], paths[:, -1, 1], paths[:, -1, 2], self._reach,
                                  cost_per_metre(tables.grid, tables.V, tables.v_max, tol_p))
        rp = getattr(tables, "replan_s", None) if replan_s is None else replan_s
        self.replan_s = float(tables.delta_s if rp is None or rp == 0 else rp)
        k = self.replan_s / self._sample_s
        if not (self._sample_s - 1e-12 <= self.replan_s <= tables.delta_s + 1e-9) or abs(k - round(k)) > 1e-6:
            raise ValueError(f"replan_s = {self.replan_s} s: expected a multiple of the path sample time "
                             f"{self._sample_s:.6g} s, at most Δ = {tables.delta_s} s")
        self._replan_k = int(round(k))                # path sample at which a replanned decision ends
        self._n_samples = samples - 1
        self._replan_segs = min(tables.segments, int(math.ceil(self.replan_s / tables.segment_s - 1e-9)))
        # Python-level copies for the fast path (list indexing beats numpy scalar access)
        self._order_list = [int(v) for v in order]
        self._pred_list = paths[:, self._replan_k].tolist()      # body-frame state where a decision ends
        self._entry_on = self._entry.enabled()
        self._entry_r2 = (self._entry.reach + self._entry.tol_p) ** 2
        self._grid_bounds = GridBounds(tables.grid)
        self._v_max = tables.v_max
        self._nan3 = np.full(3, np.nan)
        self._lo = [float(v) for v in self._interp.lower]
        self._inv = [float(v) for v in self._interp.inv_spacing]
        self._map = np.zeros((3, 4))          # body-frame [d; 1] -> grid units, filled per step
        self._map[2, 2] = self._inv[2]

    @property
    def cost_per_m(self) -> float:
        """V's cost per metre used for detours around on-line obstacles [cost units / m]."""
        return self._detour.cost_per_m

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _world(state, dx, dy, dth):
        """World pose reached from ``state`` by the body-frame displacement (dx, dy, dθ)."""
        c, s = math.cos(state[2]), math.sin(state[2])
        return np.array([state[0] + c * dx - s * dy, state[1] + s * dx + c * dy, _wrap(state[2] + dth)])

    def _fallback(self, status, t0, state=None, message="", escape_from=None):
        """The documented fallback (see :class:`Decision`). With ``escape_from`` (obstacles
        (k, 3) that contain the vehicle or are in reach): the cloud path whose end point is
        clearest of them, ties broken by the clearance along the path (artifact order)."""
        tb = self.tables
        if escape_from is not None and state is not None:
            # end points first (cheap); the whole paths only of those tied for the clearest end
            _, end = path_clearance(tb.cloud_paths[:, [0, -1]], state, escape_from)
            tied = np.flatnonzero(end == end.max())
            i = int(tied[0])
            if len(tied) > 1:
                along, _ = path_clearance(tb.cloud_paths[tied], state, escape_from)
                i = int(tied[int(np.argmax(along))])
            pred = self._world(state, *tb.cloud_points[i].tolist())
            return Decision(tb.cloud_controls[i], tb.segment_s, pred, math.inf, i, status,
                            (time.perf_counter_ns() - t0) / 1e3, 0,
                            f"{message}; flying the path that ends clearest ({end[i]:.3g} m)")
        fp = tb.fallback_point
        pred = self._world(state, fp[0], fp[1], fp[2]) if state is not None else self._nan3.copy()
        return Decision(tb.fallback_controls.copy(), tb.segment_s, pred, math.inf, -1,
                        status, (time.perf_counter_ns() - t0) / 1e3, 0, message)

    _pose = staticmethod(as_pose)

    def compiled_obstacles_world(self, target):
        """The obstacles compiled into V (target frame), placed in the world for ``target``."""
        ct, st = math.cos(target[2]), math.sin(target[2])
        return [(target[0] + ct * cx - st * cy, target[1] + st * cx + ct * cy, r)
                for cx, cy, r in self.tables.compiled_obstacles]

    def _mask(self, s, obs, margin, deadline_ns=math.inf):
        """Masks for the obstacles ``obs`` (k, 3), world frame, nearest first until
        ``deadline_ns``: None when none is in reach (the step runs unmasked), else
        (blocked, hit, clearance, done, in_reach) — see :meth:`PathMask.mask`; the arrays are
        in the controller's (coarse-to-fine) cloud order."""
        near = self._pathmask.in_reach(s, obs, margin)
        if not near:
            return None
        blocked, hit, clearance, done = self._pathmask.mask(near, margin, deadline_ns)
        return blocked, hit, clearance, done, len(near)

    def _least_bad(self, t0, s, clearance, status=Status.ALL_BLOCKED, message=None):
        """Every path enters an obstacle: fly the one that stays clearest, ties broken by the
        clearance of its end point (documented fallback)."""
        along, end = clearance()
        i = int(np.lexsort((-end, -along))[0])
        pred = self._world(s, *self._paths[i, -1].tolist())
        return Decision(self._controls[i], self.tables.segment_s, pred, math.inf, int(self._order[i]), status,
                        (time.perf_counter_ns() - t0) / 1e3, self._n,
                        message or f"every cloud path enters an obstacle; flying the clearest ({along[i]:.2f} m)",
                        duration_s=self.tables.delta_s)

    relative_pose = staticmethod(relative_pose)

    def _in_table(self, e):
        return self._grid_bounds.contains(e)

    def value(self, state: PoseLike, target: PoseLike, time_to_go_s: float | None = None) -> float:
        """Interpolated V at ``state`` for ``target`` (NaN if invalid or outside the table; never raises).

        For finite-horizon tables ``time_to_go_s`` picks V_T at that time to go (a multiple
        of Δ; default: the full horizon T); otherwise it must be None.
        """
        try:                      # never raises: NaN for anything it cannot answer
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
        except Exception:
            return math.nan

    # ------------------------------------------------------------------ the step
    def step(self, state: PoseLike, target: PoseLike, obstacles: ObstaclesLike = ()) -> Decision:
        """One AS-MPC decision for ``state`` = (x, y, θ) towards ``target`` = (x, y, θ) [m, rad].

        ``obstacles``: None or any iterable of circles (x, y, radius) [m] in the world frame,
        known now. What is accepted is defined in :mod:`asmpc.online.inputs`; anything else
        gets INVALID_STATE / INVALID_TARGET / INVALID_OBSTACLES. Never raises (an Exception
        inside gives INTERNAL_ERROR; KeyboardInterrupt / SystemExit pass through).
        """
        t0 = time.perf_counter_ns()
        try:
            return self._step(t0, state, target, obstacles)
        except Exception as exc:   # the control loop must never see an exception
            try:                   # nothing here may raise either: parse_pose never does
                try:
                    msg = f"{type(exc).__name__}: {exc}"[:300]
                except Exception:  # an exception whose __str__ raises
                    msg = type(exc).__name__
                try:
                    return self._fallback(Status.INTERNAL_ERROR, t0, parse_pose(state)[0], msg)
                except Exception:  # the prediction failed too: the fallback without one
                    return self._fallback(Status.INTERNAL_ERROR, t0, None, msg)
            except Exception:      # even the artifact's fallback cannot be read: no control
                return Decision(np.zeros((0, 2)), math.nan, np.full(3, math.nan), math.inf, -1,
                                Status.INTERNAL_ERROR, (time.perf_counter_ns() - t0) / 1e3, 0,
                                "internal error; the fallback could not be built either")

    def _step(self, t0, state, target, obstacles):
        # the CPU clock is read only when something may be cut (obstacles, entries, a tight
        # budget): the obstacle-free step far from the target never needs it
        c0 = None if obstacles is None or (type(obstacles) in (list, tuple) and not obstacles) else work_ns()
        s, why = parse_pose(state)              # asmpc/online/inputs.py: never raises
        if why is not None:
            return self._fallback(Status.INVALID_STATE, t0, None,
                                  f"state must be 3 real finite numbers (x, y, heading): {why}")
        t, why = parse_pose(target)
        if why is not None:
            return self._fallback(Status.INVALID_TARGET, t0, s,
                                  f"target must be 3 real finite numbers (x, y, heading): {why}")
        # None or float64 (k, 3). Every obstacle is read, whatever the budget: one left unread
        # could be the one ahead (a list of 10,000 costs milliseconds; an array microseconds)
        obs, why = parse_obstacles(obstacles)
        if why is not None:
            return self._fallback(Status.INVALID_OBSTACLES, t0, s,
                                  f"obstacles must be an iterable of (x, y, radius >= 0) triples of real "
                                  f"finite numbers: {why}")
        if obs is not None:
            # far centres dropped or made local (nothing below can overflow); inside = contains s
            reach = self._reach + self.obstacle_margin_m + 1.0
            obs, inside = local_obstacles(s, obs, reach)
            if inside:
                i, d, r = inside[0]
                near = [o for o in obs.tolist() if math.hypot(o[0] - s[0], o[1] - s[1]) - o[2] <= reach]
                return self._fallback(Status.INSIDE_OBSTACLE, t0, s,
                                      f"the vehicle is inside obstacle {i} ({r - d:.3g} m from its edge)",
                                      escape_from=near)
        budget_ns = self.budget_us * 1e3
        online = obs                               # obstacles known on line (not compiled into V)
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
        # the target in the body frame (b = R(-θ)(p_t - p))
        cb, sb = math.cos(s[2]), math.sin(s[2])
        tx = cb * (t[0] - s[0]) + sb * (t[1] - s[1])
        ty = -sb * (t[0] - s[0]) + cb * (t[1] - s[1])
        # finishing inside the horizon is scored only from outside the target set: inside it
        # (V = 0) every path would "enter" at its first sample and the vehicle would creep
        near_target = inside_target = False
        if self._entry_on and tx * tx + ty * ty <= self._entry_r2:     # the target within reach
            inside_target = math.hypot(ex, ey) <= self._entry.tol_p and abs(eth) <= self._entry.tol_h
            near_target = not inside_target
        if obs is None and not near_target:
            fast = self._fast(t0, s, budget_ns, inside_target)   # no obstacle, no entry: the common step
            if fast is not None:
                return fast
        if c0 is None:                                  # CPU clock at the step's start, estimated
            c0 = work_ns() - (time.perf_counter_ns() - t0)
        deadline = c0 + budget_ns                       # on this thread's CPU clock (asmpc/online/clock.py)
        margin = self.obstacle_margin_m
        blocked, relaxed, kept, cut = None, False, margin, []
        if obs is not None:
            # the nearest obstacle is always masked; the others while what follows still fits
            # (the evaluation, a possible relaxation of the margin: ~2 passes' worth)
            masked = self._mask(s, obs, margin, deadline - 2.5 * self._full_ns)
            if masked is not None:
                blocked, hit, clearance, done, in_reach = masked
                if done < in_reach:
                    cut.append(f"{done} of {in_reach} obstacles in reach masked")
                if blocked.all() and margin > 0:
                    # keep as much of the margin as some path can: halve it twice, then the radius
                    relaxed = True
                    for keep in (0.5 * margin, 0.25 * margin):
                        b = self._pathmask.blocked_with(keep)
                        if not b.all():
                            blocked, kept = b, keep
                            break
                    else:
                        blocked, kept = hit, 0.0
                if blocked.all():
                    if cut:
                        return self._least_bad(t0, s, clearance, Status.BUDGET_EXCEEDED,
                                               f"budget {self.budget_us:g} us: {cut[0]}; every masked path "
                                               "enters an obstacle; flying the clearest")
                    return self._least_bad(t0, s, clearance)
        penalty = None
        if self.detours and online is not None and len(online) and self._detour.cost_per_m > 0:
            penalty = self._detours(s, online, margin, tx, ty, deadline, cut)
        # finishing inside the horizon: paths that enter the target set part-way
        entries = None
        if near_target:
            entries = self._entry.entries(tx, ty, _wrap(phi))
            if not len(entries[0]):
                entries = None
        best_j, best_i, evaluated = self._evaluate(deadline, blocked, penalty, cut)
        best_k = None
        if entries is not None:
            paths, ks, costs = entries
            if blocked is not None:
                free = ~blocked[paths]
                paths, ks, costs = paths[free], ks[free], costs[free]
            if len(paths):
                e = int(np.argmin(costs))
                if costs[e] <= best_j:
                    best_j, best_i, best_k = float(costs[e]), int(paths[e]), int(ks[e])
        if best_i < 0 or not math.isfinite(best_j):
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point has a finite value")
        if best_k is None and best_j - self._cost[best_i] - (0.0 if penalty is None else penalty[best_i]) >= self._v_max:
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point can reach the target (V = v_max)")
        k = self._replan_k if best_k is None else min(best_k, self._replan_k)
        duration = k * self._sample_s
        segs = min(len(self._controls[best_i]), int(math.ceil(duration / self.tables.segment_s - 1e-9)))
        pred = self._world(s, *self._paths[best_i, k].tolist())
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        if elapsed > self.budget_us and not cut:
            cut.append(f"step took {elapsed:.0f} us")
        status = Status.BUDGET_EXCEEDED if cut else (Status.MARGIN_RELAXED if relaxed else Status.OK)
        msg = "; ".join(([f"budget {self.budget_us:g} us: " + ", ".join(cut)] if cut else []) +
                        ([f"clearance margin {margin} m relaxed to {kept:g} m: no path kept it"] if relaxed else []) +
                        ([f"enters the target after {duration:.2f} s"] if best_k is not None and best_k == k else []) +
                        ([_INSIDE] if inside_target else []))
        return Decision(self._controls[best_i][:segs], self.tables.segment_s, pred, best_j, self._order_list[best_i],
                        status, elapsed, evaluated, msg, duration_s=duration, margin_relaxed=relaxed)

    def _fast(self, t0, s, budget_ns, inside_target=False):
        """The obstacle-free step far from the target: one pass over the cloud, nothing else.
        None when the budget does not cover 1.5 passes (the general path chunks it)."""
        start = time.perf_counter_ns()
        if (start - t0) + 1.5 * self._full_ns > budget_ns:
            return None
        cv = self._full
        cv.set_map(self._map)
        j = cv.values(0)
        i = int(j.argmin())
        best_j = float(j[i])
        end = time.perf_counter_ns()
        self._full_ns = running_estimate(self._full_ns, end - start, 0.1)
        if not math.isfinite(best_j):
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point has a finite value")
        if best_j - self._cost[i] >= self._v_max:
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point can reach the target (V = v_max)")
        k = self._replan_k
        ctl = self._controls[i] if k == self._n_samples else self._controls[i][:self._replan_segs]
        pred = self._world(s, *self._pred_list[i])
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        if elapsed > self.budget_us:
            return Decision(ctl, self.tables.segment_s, pred, best_j, self._order_list[i], Status.BUDGET_EXCEEDED,
                            elapsed, self._n, f"budget {self.budget_us:g} us: step took {elapsed:.0f} us",
                            duration_s=k * self._sample_s)
        return Decision(ctl, self.tables.segment_s, pred, best_j, self._order_list[i], Status.OK, elapsed,
                        self._n, _INSIDE if inside_target else "", duration_s=k * self._sample_s)

    def _detours(self, s, online, margin, tx, ty, deadline, cut):
        """Detour and barrier costs (N,) of the on-line obstacles that can matter (a disk of
        radius r + margin + slack within the cloud's reach of the segment vehicle -> target),
        nearest first, as many as the deadline allows, in one batch; None when none matters."""
        det = self._detour
        cb, sb = math.cos(s[2]), math.sin(s[2])
        dx, dy = online[:, 0] - s[0], online[:, 1] - s[1]
        bx, by = cb * dx + sb * dy, -sb * dx + cb * dy
        R = online[:, 2] + (margin + self.detour_slack_m)
        L2 = tx * tx + ty * ty
        u = np.clip((bx * tx + by * ty) / max(L2, 1e-300), 0.0, 1.0)
        qx, qy = bx - u * tx, by - u * ty                  # local coordinates: squares cannot overflow
        gap = np.sqrt(qx * qx + qy * qy) - R               # (np.hypot costs 25 ns a value here)
        idx = np.flatnonzero(gap < det.reach)                 # NaN never passes
        if idx.size == 0:
            return None
        if idx.size > 1:
            bi, ci = bx[idx], by[idx]
            idx = idx[np.argsort(np.sqrt(bi * bi + ci * ci) - R[idx], kind="stable")]
        left = deadline - work_ns() - 1.5 * self._full_ns
        fit = int(max(0.0, left) // max(det.pass_ns, 1.0))
        if fit < idx.size:
            cut.append(f"detours around {fit} of {idx.size} obstacles on the way")
            idx = idx[:fit]
            if fit == 0:
                return None
        det.penalty.fill(0.0)
        det.add_many(np.column_stack([bx[idx], by[idx]]), R[idx], tx, ty)
        return det.penalty

    def _evaluate(self, deadline, blocked, penalty, cut):
        """cost + V (+ detour) at the cloud points, masked; one pass if the time left allows it,
        else chunk by chunk while each chunk's measured time fits. Returns (J, index, points)."""
        now = work_ns()
        if now + 1.5 * self._full_ns <= deadline:
            parts = [(self._full, 0, (0, self._n))]
        else:
            parts = [(self._parts, k, b) for k, b in enumerate(self._parts.bounds)]
        best_j, best_i, evaluated = math.inf, -1, 0
        values = None
        for cv, chunk, (lo, hi) in parts:
            start = work_ns()
            if evaluated and start + self._chunk_ns > deadline:
                cut.append(f"{evaluated} of {self._n} points evaluated")
                break
            if cv is not values:
                cv.set_map(self._map)
                values = cv
            j = cv.values(chunk)
            if penalty is not None:
                np.add(j, penalty[lo:hi], out=j)
            if blocked is not None:
                np.copyto(j, math.inf, where=blocked[lo:hi])
            k = int(j.argmin())
            if j[k] < best_j:
                best_j, best_i = float(j[k]), lo + k
            evaluated = hi
            took = work_ns() - start
            if cv is self._full:
                self._full_ns = running_estimate(self._full_ns, took, 0.1)
            else:
                self._chunk_ns = running_estimate(self._chunk_ns, took, 0.1)
        return best_j, best_i, evaluated
