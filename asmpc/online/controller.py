"""The AS-MPC step (SPEC §6): select the stored cloud for the vehicle's body velocities, move
it to the sampled pose, mask points whose path enters an obstacle, evaluate running cost + V
at every remaining point by simplex interpolation, apply the control sequence of the best point.

Reduction by the model's symmetry (``Tables.symmetry``: pose axes (x, y, ψ), velocity axes):
V is tabulated over e = the pose relative to the target (and, for a "full" value table, the
absolute body velocities). With φ = ψ - ψ_t and R(·) a planar rotation, a cloud point with
body-frame displacement d = (dx, dy, dψ) and end velocities w lands at

    e_point = (R(-ψ_t)(p - p_t) + R(φ) d_xy + R(-ψ_t) c Δ,  ψ - ψ_t + dψ,  w)

— one affine map of the cloud per step (built from the symmetry, no 3-D assumption), for any
target; c is the current estimate (world frame, m/s): with body velocities relative to the
water a constant current drifts every path by c t exactly. The cloud is chosen by the
sampled body velocities: the slice nearest to them, or (``selection = "interpolate"``) the
multilinear blend of the 2^k slices around them — point i of every slice is the same control
sequence, so the blend is point by point. Obstacles are moved into the body frame instead of
moving every path sample into the world. The step never raises: see
:class:`~asmpc.online.decision.Status`.
"""

from __future__ import annotations

import math
import time
from typing import Iterable, Optional, Sequence, Union

import numpy as np

from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.online.cloud_values import CloudValues, HaloTable
from asmpc.online.decision import Decision, Status
from asmpc.online.frames import GridBounds, as_pose, relative_pose, wrap as _wrap
from asmpc.online.contour_circles import enclosing_circle, polyline_chain
from asmpc.online.inputs import (local_obstacles, parse_contours, parse_obstacles, parse_pose, parse_vector,
                                 path_clearance)
from asmpc.online.slices import SliceSelector, cloud_view, cloud_view_margin, slice_stack, symmetry_of, value_view
from asmpc.online.tables import Tables
from asmpc.online.clock import work_ns
from asmpc.online.cloud_order import coarse_to_fine_order
from asmpc.online.entry import TargetEntry, path_running_cost
from asmpc.online.obstacles import PEAK_DECAY, SKIPPED_DECAY, DetourCost, PathMask, cost_per_metre, decaying_peak, running_estimate
from asmpc.online.observer import DriftObserver
from asmpc.online.escape import FIXED as FIXED_MANEUVERS, EscapeManeuvers, clear_fraction


#: what the step accepts as a state: the model's n state values (x, y, ψ and, for a dynamic
#: AUV, its body velocities) [SI units] as a tuple, list or (n,) array of real numbers
#: (asmpc/online/inputs.py says exactly what is refused); a target is a pose (x, y, ψ)
PoseLike = Union[Sequence[float], np.ndarray]
#: obstacles: None or an iterable of (x, y, r) [m] triples, e.g. a float64 (k, 3) array
ObstaclesLike = Optional[Union[Iterable[Sequence[float]], np.ndarray]]

_INSIDE = "already inside the tables' target set (V = 0): the mission's own tolerances decide when it ends"


class _Slice:
    """What the step needs of one cloud slice, in the controller's (coarse-to-fine) order:
    pose paths for obstacles and entry, the cost, the states where decisions end."""

    def __init__(self, ctl, points, paths, cost, pose_axes, replan_k, tol_p, tol_h, cost_per_m, rc_json,
                 segment_s, controls):
        ix, iy, ipsi = pose_axes
        order = ctl._order
        self.points = np.ascontiguousarray(points[order])                     # (N, n)
        full = paths[order]                                                   # (N, S, n)
        self.paths = np.ascontiguousarray(full[:, :, [ix, iy, ipsi]])         # pose columns
        self.paths.setflags(write=False)
        self.cost = np.ascontiguousarray(cost[order])
        self.cost.setflags(write=False)
        px1 = np.ascontiguousarray(self.paths[:, 1:, 0].T)
        py1 = np.ascontiguousarray(self.paths[:, 1:, 1].T)
        th1 = np.ascontiguousarray(self.paths[:, 1:, 2].T)
        q1 = px1 ** 2 + py1 ** 2
        self.pathmask = PathMask(px1, py1, q1, ctl._maskbuf(q1.shape))
        self.reach = self.pathmask.reach
        samples = full.shape[1]
        cum = path_running_cost(controls, rc_json, segment_s, samples, self.cost)
        self.entry = TargetEntry(px1, py1, th1, q1, cum, ctl._sample_s, tol_p, tol_h)
        self.detour = DetourCost(self.paths[:, -1, 0], self.paths[:, -1, 1], self.paths[:, -1, 2], self.reach,
                                 cost_per_m)
        self.full_paths = full                                # for predictions (velocities too)
        ex, ey = self.paths[:, -1, 0], self.paths[:, -1, 1]   # end positions, x, y, |p|² (formation term)
        self.formation_end = np.ascontiguousarray(np.stack([ex, ey, ex * ex + ey * ey]))
        self.formation_end.setflags(write=False)
        self.pred_list = full[:, replan_k].tolist()           # state where a replanned decision ends


class _Intermediate:
    """One intermediate cloud A(jΔ/N_γ) (asmpc/offline/intermediate.py) as RAS corrections use
    it: pose points per slice (P, N_j, 3), margins (P, N_j), per-sample controls (N_j, k_j, m),
    full end states (P, N_j, n) for predictions."""

    def __init__(self, cloud, pose_axes):
        ix, iy, ipsi = pose_axes
        pts = np.asarray(cloud.points, float)
        self.full = pts
        self.pose = np.ascontiguousarray(pts[:, :, [ix, iy, ipsi]])
        mg = getattr(cloud, "margin", None)
        self.margin = np.zeros(pts.shape[:2]) if mg is None else np.asarray(mg, float)
        self.controls = np.asarray(cloud.controls, float)
        self.time_s = float(cloud.time_s)
        self.sample_s = self.time_s / self.controls.shape[1]


class Controller:
    """Set up once per artifact (OSQP-style), then call :meth:`step` every Δ (or every
    ``replan_s``).

    ``budget_us`` / ``chunk_size`` / ``obstacle_margin_m`` / ``replan_s`` override the
    artifact's values. The whole step (validation, slice selection, obstacle mask, detour
    costs, evaluation) runs against one deadline, ``budget_us`` of this thread's CPU time (a
    preempted step keeps its complete decision, see :mod:`asmpc.online.clock`): obstacles are
    masked nearest first and the deadline is checked before each one; the cloud is evaluated
    in one pass when the time left allows it (the common case: no per-chunk overhead), else in
    chunks of ``chunk_size`` points, each started only if its measured time still fits.
    Whatever was cut short gives BUDGET_EXCEEDED with the best decision so far; a step past
    its budget is never OK. The cloud is stored in a coarse-to-fine order (farthest-point),
    so any prefix of chunks covers the attainable set evenly.

    A path is masked when it comes within radius + ``obstacle_margin_m`` of an obstacle (the
    margin leaves room to turn away at the next step); the margin is dropped only when no
    path keeps it (status MARGIN_RELAXED). On-line obstacles also add a detour cost to the
    points whose straight line to the target they cross (:class:`~asmpc.online.obstacles.DetourCost`),
    so the vehicle turns away while margin-keeping paths still exist. With ``escape`` (the
    default), an end point from which no maneuver (the hardest turns, holding the course, or
    steering to a heading towards the target and holding it; chained from the cloud itself,
    :mod:`asmpc.online.escape`) keeps the safety distance d_s (``step(..., safety_distance_m=)``;
    by default the margin) from the obstacles known costs up to v_max more
    (v_max × the fraction of the way it is blocked): the vehicle turns away while it still can,
    which a slow-turning vehicle with a yaw lag must do horizons before every path is blocked.
    The best points by J are tested first, in batches, until none left can beat the best total
    or the budget is spent. A path that enters the
    target set part-way is scored by its running cost up to entry (V = 0 there, as in the
    DP) and the decision lasts until entry only (``Decision.duration_s``).

    Dynamic vehicles (velocity axes in the symmetry): the cloud slice is chosen from the
    sampled velocities (see the module docstring); obstacles, target entry and detours use
    the nearest slice's paths (the blend is used for the values only). With a current
    estimate, the end points are shifted by c Δ exactly; obstacles are inflated by |c| Δ
    (conservative: the drift of any sample is at most that) and target entry is scored on the
    drifted path samples (sample k moved by c t_k).
    """

    def __init__(self, tables: Tables, budget_us: float | None = None, chunk_size: int | None = None,
                 obstacle_margin_m: float | None = None, replan_s: float | None = None,
                 detour_slack_m: float | None = None, detours: bool = True, mode: str = "as",
                 gamma_m: float | str = 0.0, n_gamma: int = 3, observe_current: bool | None = None,
                 observer_gain: float = 0.3, corrections: str = "redecide", escape: bool = True):
        self.tables = tables
        # RAS-MPC (SPEC §7): choose z* among points with margin >= γ (fixed, or "auto": estimated
        # on line by the drift observer), decide for Δ / n_gamma, and correct n_gamma - 1 times
        # inside Δ (:meth:`correct`); the drift observer (asmpc/online/observer.py) adds the
        # current learnt from prediction errors to the caller's estimate
        if mode not in ("as", "ras"):
            raise ValueError(f"mode must be 'as' or 'ras', got {mode!r}")
        self.mode, self.n_gamma = mode, n_gamma
        self.gamma_auto = isinstance(gamma_m, str)
        if self.gamma_auto and gamma_m != "auto":
            raise ValueError(f"gamma_m must be a number of metres >= 0 or 'auto', got {gamma_m!r}")
        if not self.gamma_auto:
            if isinstance(gamma_m, bool):
                raise ValueError(f"gamma_m must be a number of metres >= 0 or 'auto', got {gamma_m!r}")
            try:
                gamma_m = float(gamma_m)
            except (TypeError, ValueError):
                raise ValueError(f"gamma_m must be a number of metres >= 0 or 'auto', got {gamma_m!r}") from None
            if not (math.isfinite(gamma_m) and gamma_m >= 0):
                raise ValueError(f"gamma_m must be a number of metres >= 0 or 'auto', got {gamma_m!r}")
        if isinstance(n_gamma, bool) or not isinstance(n_gamma, (int, np.integer)) or not 1 <= n_gamma <= 64:
            raise ValueError(f"n_gamma must be an integer in 1..64, got {n_gamma!r}")
        self.n_gamma = int(n_gamma)
        # inside Δ: "feasibility" (SPEC §7 step 5: corrections towards z* with no V, :meth:`correct`)
        # or "redecide" (every Δ/N_γ a full step from the measured state: V, the γ-shrunk set and
        # the observed current); docs/design.md, "RAS-MPC", for what each measured
        if corrections not in ("feasibility", "redecide"):
            raise ValueError(f"corrections must be 'feasibility' or 'redecide', got {corrections!r}")
        self.corrections = corrections
        #: feasibility-only corrections the caller makes after each step (0: every decision is a step)
        self.corrections_per_step = self.n_gamma - 1 if (mode == "ras" and corrections == "feasibility") else 0
        self.gamma_m = 0.0 if self.gamma_auto else float(gamma_m)
        if observe_current is not None and not isinstance(observe_current, (bool, np.bool_)):
            raise ValueError(f"observe_current must be True, False or None, got {observe_current!r}")
        self.observe_current = (mode == "ras") if observe_current is None else bool(observe_current)
        if isinstance(observer_gain, bool) or not isinstance(observer_gain, (int, float, np.floating, np.integer)):
            raise ValueError(f"observer_gain must be a number in (0, 1], got {observer_gain!r}")
        self.observer = DriftObserver(float(observer_gain), max_mps=self.MAX_CURRENT_MPS) \
            if self.observe_current else None
        self.gamma_in_use_m = None if mode == "as" else self.gamma_m    # γ of the last RAS decision [m]
        self.current_in_use = None                                      # current the last step planned with
        if mode == "ras":
            if (self.gamma_auto or self.gamma_m > 0) and getattr(cloud_view_margin(tables), "size", 0) == 0:
                raise ValueError("mode 'ras' with gamma_m > 0 or 'auto' needs cloud margins in the tables "
                                 "(build with [cloud] margins = true)")
            want = tables.delta_s / self.n_gamma
            if replan_s is not None and abs(float(replan_s) - want) > 1e-9:
                raise ValueError(f"replan_s = {replan_s!r} s conflicts with n_gamma = {self.n_gamma}: in mode 'ras' "
                                 f"every decision lasts Δ / n_gamma = {want:.6g} s (leave replan_s out)")
            k = want / (tables.delta_s / (tables.clouds[tables.cloud_name].paths.shape[2] - 1))
            if abs(k - round(k)) > 1e-6:
                S1 = tables.clouds[tables.cloud_name].paths.shape[2] - 1
                ok = [d for d in range(1, min(S1, 64) + 1) if S1 % d == 0]
                raise ValueError(f"n_gamma = {self.n_gamma}: Δ / n_gamma = {want:.6g} s is not a whole number of the "
                                 f"cloud's path-sample intervals ({S1} per Δ); n_gamma must be one of {ok}")
            replan_s = want
        self.obstacle_margin_m = float(tables.obstacle_margin_m if obstacle_margin_m is None else obstacle_margin_m)
        self.budget_us = float(tables.budget_us if budget_us is None else budget_us)
        self.chunk_size = int(tables.chunk_size if chunk_size is None else chunk_size)
        if not (self.budget_us > 0 and math.isfinite(self.budget_us)):
            raise ValueError(f"budget_us must be a positive number of microseconds, got {budget_us!r}")
        self._call_budget_us = self.budget_us        # this step's budget (step(..., budget_us=))
        self._call_keep_m = self.obstacle_margin_m   # what the escape maneuvers keep (step(..., safety_distance_m=))
        self._contours = {}                           # polyline -> (chain, enclosing circle): _contour_shapes
        self._tail_ns = 50_000.0                      # running estimate of the step's tail after its cuts [ns]
        self._tail_peak_ns = 50_000.0                 # and its recent peak (obstacles.decaying_peak)
        if self.chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size!r}")
        if not (self.obstacle_margin_m >= 0 and math.isfinite(self.obstacle_margin_m)):
            raise ValueError(f"obstacle_margin_m must be >= 0, got {obstacle_margin_m!r}")
        # detours are planned around radius + margin + slack: aiming exactly at the margin
        # leaves no cloud path that keeps it one step later
        self.detours = bool(detours)                 # False: mask only (V alone is the cost to go)
        # end points from which no maneuver turns away from the known obstacles cost up to v_max
        # more (asmpc/online/escape.py); False: the mask and the detours only
        self.escape = bool(escape)
        # the maneuvers keep the margin plus a slack that grows along them, by a quarter of the
        # margin per horizon Δ: what one step found clear by its maneuvers, the next step (Δ
        # further along them) still finds clear with that much to spare for the chaining's errors
        self.escape_slack_per_delta_m = 0.25 * self.obstacle_margin_m
        self.detour_slack_m = float(self.obstacle_margin_m if detour_slack_m is None else detour_slack_m)
        if not (self.detour_slack_m >= 0 and math.isfinite(self.detour_slack_m)):
            raise ValueError(f"detour_slack_m must be >= 0, got {detour_slack_m!r}")
        cloud, value = cloud_view(tables), value_view(tables)
        self._cloud, self._value = cloud, value
        pose_axes, vel_axes = symmetry_of(tables)
        self._pose_axes, self._vel_axes = pose_axes, vel_axes
        self._n = cloud.points.shape[2]                     # states
        n_state = self._n
        self.n_states = n_state
        if tuple(cloud.slice_axes) not in ((), tuple(vel_axes)):
            raise ValueError(f"cloud slice axes {cloud.slice_axes} are not the model's velocity axes {vel_axes}")
        grid = value.grid
        axes = tuple(value.state_axes)                      # the state axis of each grid axis
        self._grid_axes = axes
        self._pose_grid = axes == tuple(pose_axes)           # V over the pose only (in the pose axes' order)
        # per grid axis: (True, index into the relative pose e) or (False, index into the state)
        self._qmap = [(True, pose_axes.index(a)) if a in pose_axes else (False, a) for a in axes]
        ng = len(axes)
        self._interp = SimplexInterpolator(grid, np)      # single-point queries (value())
        self._Vp = self._interp.pad(value.V)
        self._VTp = None if value.V_T is None else [self._interp.pad(v) for v in value.V_T]
        # the cloud in coarse-to-fine order (of the middle slice's end poses); point i is the
        # same control sequence in every slice, so one order serves them all
        P = cloud.n_slices
        mid = P // 2
        order = coarse_to_fine_order(cloud.points[mid][:, list(pose_axes)])
        self._order = order
        self._controls = cloud.controls[order]
        self._controls.setflags(write=False)
        self._N = len(order)
        self._order_list = [int(v) for v in order]      # Decision.index: the artifact's order
        self._inv_order = {v: i for i, v in enumerate(self._order_list)}
        self._plan, self._plan_args = None, None         # RAS: z* of the last step (world), lazily
        self._ras_full = None                            # RAS: the state parsed by _ras_prepare
        samples = cloud.paths.shape[2]
        self._sample_s = cloud.delta_s / (samples - 1)
        self._segment_s = cloud.delta_s / cloud.segments
        self._delta_s = cloud.delta_s
        rp = getattr(tables, "replan_s", None) if replan_s is None else replan_s
        self.replan_s = float(cloud.delta_s if rp is None or rp == 0 else rp)
        k = self.replan_s / self._sample_s
        if not (self._sample_s - 1e-12 <= self.replan_s <= cloud.delta_s + 1e-9) or abs(k - round(k)) > 1e-6:
            raise ValueError(f"replan_s = {self.replan_s} s: expected a multiple of the path sample time "
                             f"{self._sample_s:.6g} s, at most Δ = {cloud.delta_s} s")
        self._replan_k = int(round(k))                # path sample at which a replanned decision ends
        self._n_samples = samples - 1
        self._replan_segs = min(cloud.segments, int(math.ceil(self.replan_s / self._segment_s - 1e-9)))
        tgt = value.target or {}
        pose_target = tgt.get("kind") == "pose"
        tol_p = float(tgt.get("position_tolerance_m", 0.0)) if pose_target else 0.0
        tol_h = float(tgt.get("heading_tolerance_rad", 0.0)) if pose_target else 0.0
        cpm = cost_per_metre(grid, value.V, value.v_max, tol_p)     # grid axes x, y first
        self._bufs = {}
        self._slices = [_Slice(self, cloud.points[p], cloud.paths[p], cloud.cost[p], pose_axes, self._replan_k,
                               tol_p, tol_h, cpm, value.running_cost_json, self._segment_s, self._controls)
                        for p in range(P)]
        self._selector = SliceSelector(cloud.slice_lower, cloud.slice_upper, cloud.slice_points,
                                       cloud.selection if P > 1 else "nearest")
        # the evaluator's points: the cloud columns of the grid axes, per slice (P, ng, N)
        cols = list(axes)
        gpts = np.stack([s.points[:, cols].T for s in self._slices])            # (P, ng, N)
        gcost = np.stack([s.cost for s in self._slices])                         # (P, N)
        # points whose end velocities leave the slice grid lead to states the tables do not
        # describe (the next step would fly a clamped slice): they cost v_max more, so they are
        # chosen only when no other point is left (a soft state constraint, docs/design.md)
        self._leaves = np.zeros((P, self._N), dtype=bool)
        # (axes with one slice value are not a grid: every end velocity is "off" them, so they
        # are left out of the test)
        spread = [j for j, n_ in enumerate(cloud.slice_points) if n_ > 1]
        if P > 1 and spread:
            lo_v = np.asarray(cloud.slice_lower, float)[spread]
            hi_v = np.asarray(cloud.slice_upper, float)[spread]
            tol = 0.02 * (hi_v - lo_v)
            cols = [vel_axes[j] for j in spread]
            for p_, sl in enumerate(self._slices):
                end = sl.points[:, cols]
                self._leaves[p_] = np.any((end < lo_v - tol) | (end > hi_v + tol), axis=1)
            gcost = gcost + value.v_max * self._leaves
        # the γ-shrunk set (RAS): points closer than γ to the cloud's boundary (in any slice:
        # the smallest margin over the slices, so the blend never needs its own) cost v_max more;
        # γ may change per step ("auto"), so the penalty is added to the evaluator's cost row
        self._ras = mode == "ras"
        self._gpen, self._gpen_gamma = None, None
        if self._ras and (self.gamma_auto or self.gamma_m > 0):
            mg = np.asarray(cloud_view_margin(tables), float)[:, order]          # (P, N), controller order
            self._margin_min = mg.min(axis=0)
            top = float(self._margin_min.max())
            if self.gamma_m > top:
                raise ValueError(f"gamma_m = {self.gamma_m:.6g} m is larger than the largest margin in the cloud "
                                 f"({top:.6g} m): no point could ever be chosen")
            if self.observer is not None:         # "auto" keeps at least a quarter of the points eligible
                self.observer.gamma_cap_m = float(np.quantile(self._margin_min, 0.75))
            elif self.gamma_auto:
                raise ValueError("gamma_m = 'auto' is estimated by the drift observer: observe_current must be on")
            self.max_margin_m = top
        else:
            self._margin_min = None
            self.max_margin_m = None
        self._gpts, self._gcost = gpts, gcost
        # the maneuvers that follow every end point (hardest left / right, hold the course),
        # chained from the cloud itself: the escape test of the step (asmpc/online/escape.py)
        self._escape = None
        if self.escape:
            va = list(vel_axes) if P > 1 else []
            self._escape = EscapeManeuvers(
                np.stack([s_.paths for s_ in self._slices]),
                np.stack([s_.points[:, va] for s_ in self._slices]) if va else np.zeros((P, self._N, 0)),
                self._leaves, cloud.slice_lower, cloud.slice_upper, cloud.slice_points, self._sample_s)
            self._esc_t = (self._escape.t + cloud.delta_s).astype(np.float32)   # sample times from now [s]
            self._esc_grow = (self.escape_slack_per_delta_m * self._escape.t / cloud.delta_s).astype(np.float32)
            self._esc_slack_max = float(self._esc_grow.max()) if self._esc_grow.size else 0.0
        self._jall = np.full(self._N, math.inf)                      # J of every point (escape test)
        self._esc_ns = 30_000.0                                      # running estimate of one batch [ns]
        # and its recent peak (obstacles.decaying_peak): a batch costs 0.1-0.5 ms, and the budget is
        # kept at p99.9 only if the cut plans for the slow ones, not the mean
        self._esc_peak_ns = 30_000.0
        self._esc_setup_peak_ns = 20_000.0        # the test's set-up (obstacles in reach, corners) [ns]
        self._near = mid
        # RAS corrections through A_f ∩ A_b: the clouds at the intermediate times jΔ/N_γ, when
        # the tables hold them ([cloud] intermediate = N_γ); else the Δ cloud's path samples
        self._inter = None
        if self._ras and self.n_gamma > 1:
            clouds = getattr(tables, "clouds", None) or {}
            names = [f"{tables.cloud_name}_t{j}of{self.n_gamma}" for j in range(1, self.n_gamma)]
            if all(nm in clouds for nm in names):
                self._inter = [_Intermediate(clouds[nm], pose_axes) for nm in names]
        self._blend = P > 1 and self._selector.selection == "interpolate"
        if self._blend:          # per interpolation cell, the corner slices stacked for one matmul
            self._stack_pts = slice_stack(gpts.reshape(P, -1), self._selector)     # (cells, 2^k, ng*N)
            self._stack_cost = slice_stack(gcost, self._selector)                  # (cells, 2^k, N)
            # the states where decisions end, per cell and corner: (cells, 2^k, N, n)
            self._stack_pred = slice_stack(np.stack([np.asarray(sl.pred_list) for sl in self._slices]),
                                           self._selector)
        # the frame map: grid units g = A [p; 1], built from the symmetry once
        self._lo = [float(v) for v in self._interp.lower]
        self._inv = [float(v) for v in self._interp.inv_spacing]
        ix, iy, ipsi = pose_axes
        self._gx, self._gy, self._gpsi = axes.index(ix), axes.index(iy), axes.index(ipsi)
        A = np.zeros((ng, ng + 1))
        A[self._gpsi, self._gpsi] = self._inv[self._gpsi]
        self._vel_rows = [(j, a) for j, a in enumerate(axes) if a not in pose_axes]
        for j, _a in self._vel_rows:           # absolute end velocities: g = (w - lower) / spacing
            A[j, j] = self._inv[j]
            A[j, -1] = -self._lo[j] * self._inv[j]
        self._map = A
        # grid-unit bounds of every slice moved anywhere in the table
        # pose axes as se2_grid_bounds does: any rotation of the cloud about any point of the table
        allp = np.concatenate([g.T for g in gpts])
        inv = np.asarray(self._inv)
        top = np.where(grid.periodic, np.asarray(grid.shape, float), np.asarray(grid.shape, float) - 1.0)
        reach_xy = float(np.sqrt(allp[:, self._gx] ** 2 + allp[:, self._gy] ** 2).max())
        g_low, g_high = np.zeros(ng), np.zeros(ng)
        for j in (self._gx, self._gy):
            g_low[j], g_high[j] = -reach_xy * inv[j] - 1e-9, top[j] + reach_xy * inv[j] + 1e-9
        j = self._gpsi
        g_low[j] = allp[:, j].min() * inv[j] - 1e-9
        g_high[j] = top[j] + allp[:, j].max() * inv[j] + 1e-9
        for j, _a in self._vel_rows:
            g_low[j] = (gpts[:, j].min() - self._lo[j]) * self._inv[j] - 1e-9
            g_high[j] = (gpts[:, j].max() - self._lo[j]) * self._inv[j] + 1e-9
        # a current shifts the end points by up to |c| Δ: room for MAX_CURRENT_MPS in the halo
        drift = self.MAX_CURRENT_MPS * cloud.delta_s
        for j in (self._gx, self._gy):
            g_low[j] -= drift * self._inv[j]
            g_high[j] += drift * self._inv[j]
        self._halo = HaloTable(grid, value.V, g_low, g_high)
        self._full = CloudValues(self._halo, gpts[mid].T, gcost[mid], g_low, g_high, chunk_size=self._N)
        self._parts = CloudValues(self._halo, gpts[mid].T, gcost[mid], g_low, g_high, chunk_size=self.chunk_size)
        self._full_pts, self._full_cost = self._full.point_rows(0)
        self._loaded = mid          # slice (or -1: a blend) held by the evaluator's buffers
        self._parts_loaded = mid
        self._wbuf = np.empty((1, self._selector.n_corners))
        self._full_ns = 50_000.0                 # running estimates of the evaluation [ns]
        self._chunk_ns = 50_000.0
        self._full_peak_ns = 50_000.0            # and their recent peaks (obstacles.decaying_peak)
        self._chunk_peak_ns = 50_000.0
        # the evaluation's minimum (set-up and its first chunk: it always runs), recent peak [ns]
        self._eval_min_peak_ns = 100_000.0
        self._use(self._slices[mid])
        self._multi = P > 1
        self._entry_on = self._entry.enabled()
        self._entry_r2 = (self._entry.reach + self._entry.tol_p) ** 2
        # only the position axes decide "outside the table": velocity axes of a full value table
        # are edge-extended (a velocity beyond the grid takes the value at its edge)
        self._grid_bounds = GridBounds(grid, (self._gx, self._gy, self._gpsi))
        self._v_max = value.v_max
        self._nan = np.full(n_state, np.nan)
        self._heading_scale = float(tables.attrs.get("/cloud", {}).get("heading_scale_m", 1.0))
        self._t_names = tuple(getattr(tables, "state_names", ()))

    #: the largest current estimate the step accepts [m/s] (the halo is sized for it)
    MAX_CURRENT_MPS = 5.0

    def _maskbuf(self, shape):
        """Two scratch arrays of ``shape`` shared by every slice's PathMask."""
        if shape not in self._bufs:
            self._bufs[shape] = (np.empty(shape), np.empty(shape))
        return self._bufs[shape]

    def _use(self, sl):
        """Make slice ``sl`` the one whose paths the obstacle mask, entry and detours use."""
        self._slice = sl
        self._pathmask, self._entry, self._detour = sl.pathmask, sl.entry, sl.detour
        self._paths, self._cost, self._pred_list = sl.paths, sl.cost, sl.pred_list
        self._reach = sl.reach

    @property
    def pose_only_value(self) -> bool:
        """Whether V is over the pose alone (no velocity axes): V from a point then does not
        depend on the rest of the vehicle's state, so it can be computed before the state is
        sampled (the crossover candidates' V when a sweep arrives: asmpc/sim/hybrid.py)."""
        return bool(self._pose_grid)

    @property
    def cost_per_m(self) -> float:
        """V's cost per metre used for detours around on-line obstacles [cost units / m]."""
        return self._detour.cost_per_m

    @property
    def position_range_m(self) -> float:
        """The largest distance to the target [m] the value grid covers in every direction
        (its smaller half-extent over x and y). A caller with a farther waypoint gives the
        controller a nearer target on the leg (a carrot) at :attr:`carrot_m`."""
        g = self._value.grid
        return float(min(-g.lower[self._gx], g.upper[self._gx], -g.lower[self._gy], g.upper[self._gy]))

    @property
    def carrot_m(self) -> float:
        """How far ahead a carrot target goes [m]: 0.7 of :attr:`position_range_m`, so that a
        vehicle off the leg (cross-track error) or drifting in a current keeps the carrot
        inside the table until the next decision (at the full range, 20 of 4,800 LAUV decisions
        fell outside it)."""
        return 0.7 * self.position_range_m

    # ------------------------------------------------------------------ helpers
    def _world(self, state, sample, drift=None):
        """World state reached from ``state`` by the body-frame cloud state ``sample`` (pose
        axes: displacement; velocity axes: absolute), plus a world ``drift`` (dx, dy) [m]."""
        ix, iy, ipsi = self._pose_axes
        th = state[ipsi]
        c, s = math.cos(th), math.sin(th)
        out = sample.tolist() if type(sample) is np.ndarray else list(sample)     # Python floats: cheaper
        dx, dy = out[ix], out[iy]
        out[ix] = state[ix] + c * dx - s * dy + (0.0 if drift is None else drift[0])
        out[iy] = state[iy] + s * dx + c * dy + (0.0 if drift is None else drift[1])
        out[ipsi] = _wrap(th + out[ipsi])
        return np.array(out)

    def _fallback(self, status, t0, state=None, message="", escape_from=None):
        """The documented fallback (see :class:`Decision`). With ``escape_from`` (obstacles
        (k, 3) that contain the vehicle or are in reach): the cloud path whose end point is
        clearest of them, ties broken by the clearance along the path (artifact order)."""
        tb = self.tables
        seg = self._segment_s
        if escape_from is not None and state is not None:
            sl = self._slice
            pose = self._pose(state)
            # end points first (cheap); the whole paths only of those tied for the clearest end
            _, end = path_clearance(sl.paths[:, [0, -1]], pose, escape_from)
            tied = np.flatnonzero(end == end.max())
            i = int(tied[0])
            if len(tied) > 1:
                along, _ = path_clearance(sl.paths[tied], pose, escape_from)
                i = int(tied[int(np.argmax(along))])
            pred = self._world(state, sl.full_paths[i, -1])
            return Decision(self._controls[i], seg, pred, math.inf, self._order_list[i], status,
                            (time.perf_counter_ns() - t0) / 1e3, 0,
                            f"{message}; flying the path that ends clearest ({end[i]:.3g} m)")
        fp = tb.fallback_point
        pred = self._world(state, fp) if state is not None and len(fp) == len(state) else self._nan.copy()
        return Decision(tb.fallback_controls.copy(), seg, pred, math.inf, -1,
                        status, (time.perf_counter_ns() - t0) / 1e3, 0, message)

    def _sample_at(self, i: int, k: int):
        """Body-frame state of point ``i`` at path sample ``k`` of the cloud the step evaluated:
        the nearest slice's, or the blend of the corner slices (the same weights as the values)."""
        if self._loaded != -1:
            return self._slice.full_paths[i, k] if k != self._replan_k else self._pred_list[i]
        sel = self._selector
        if k == self._replan_k:          # one product of the corner weights with the precomputed stack
            return np.dot(self._wbuf[0], self._stack_pred[sel.cell, :, i])
        return sum(w * self._slices[p].full_paths[i, k] for w, p in zip(sel.weights.tolist(), sel.index) if w)

    def _pose(self, state):
        """(x, y, ψ) of a parsed full state."""
        ix, iy, ipsi = self._pose_axes
        return state[ix], state[iy], state[ipsi]

    def compiled_obstacles_world(self, target):
        """The obstacles compiled into V (target frame), placed in the world for ``target``."""
        ct, st = math.cos(target[2]), math.sin(target[2])
        return [(target[0] + ct * cx - st * cy, target[1] + st * cx + ct * cy, r)
                for cx, cy, r in self.tables.compiled_obstacles]

    def _mask(self, s, obs, margin, deadline_ns=math.inf):
        """Masks for the obstacles ``obs`` (k, 3), world frame, nearest first until
        ``deadline_ns``: None when none is in reach (the step runs unmasked), else
        (blocked, hit, clearance, done, in_reach) — see :meth:`PathMask.mask`; the arrays are
        in the controller's (coarse-to-fine) cloud order. ``s`` is the pose (x, y, ψ)."""
        near = self._pathmask.in_reach(s, obs, margin)
        if not near:
            return None
        blocked, hit, clearance, done = self._pathmask.mask(near, margin, deadline_ns)
        return blocked, hit, clearance, done, len(near)

    def _least_bad(self, t0, s, state, clearance, status=Status.ALL_BLOCKED, message=None):
        """Every path enters an obstacle: fly the one that stays clearest, ties broken by the
        clearance of its end point (documented fallback)."""
        along, end = clearance()
        i = int(np.lexsort((-end, -along))[0])
        pred = self._world(state, self._slice.full_paths[i, -1])
        return Decision(self._controls[i], self._segment_s, pred, math.inf, int(self._order[i]), status,
                        (time.perf_counter_ns() - t0) / 1e3, self._N,
                        message or f"every cloud path enters an obstacle; flying the clearest ({along[i]:.2f} m)",
                        duration_s=self._delta_s)

    relative_pose = staticmethod(relative_pose)

    def _in_table(self, e):
        return self._grid_bounds.contains(e)

    def _query(self, s, e):
        """The grid point of a full state ``s`` with relative pose ``e``: e on the pose axes,
        the state's own values on the velocity axes."""
        return tuple(e[j] if rel else s[j] for rel, j in self._qmap)

    def value(self, state: PoseLike, target: PoseLike, time_to_go_s: float | None = None) -> float:
        """Interpolated V at ``state`` for ``target`` (NaN if invalid or outside the table; never raises).

        For finite-horizon tables ``time_to_go_s`` picks V_T at that time to go (a multiple
        of Δ; default: the full horizon T); otherwise it must be None.
        """
        try:                      # never raises: NaN for anything it cannot answer
            s, t = parse_vector(state, self._n)[0], parse_pose(target)[0]
            if s is None or t is None:
                return math.nan
            e = self._query(s, self.relative_pose(self._pose(s), t))
            if not self._in_table(e):
                return math.nan
            table = self._Vp
            vv = self._value
            if vv.V_T is not None:
                times = np.asarray(vv.times_s)
                j = len(times) - 1 if time_to_go_s is None else int(np.argmin(np.abs(times - time_to_go_s)))
                if time_to_go_s is not None and abs(times[j] - time_to_go_s) > 1e-9:
                    return math.nan
                table = self._VTp[j]
            elif time_to_go_s is not None:
                return math.nan
            return float(self._interp.interpolate_point(table, e))      # the same bits, ~5x faster
        except Exception:
            return math.nan

    #: up to this many states, :meth:`values` interpolates point by point in Python floats
    #: (~6-10 µs each, the numpy pass's result to the bit) rather than in one numpy pass (~35 µs
    #: of set-up whatever the number)
    VALUES_BY_POINT = 8

    def values(self, states, target: PoseLike) -> np.ndarray:
        """:meth:`value` for many states at once (k, n) towards one ``target``: one interpolation
        pass instead of k (a crossover choice weighs several candidate points: ~75 µs a
        :meth:`value` call, mostly the per-call interpolation set-up). NaN where a state is
        invalid or outside the table; never raises (all NaN if ``target`` is bad). Finite-horizon
        tables: V_T at the full horizon, as :meth:`value`'s default."""
        try:
            S = np.asarray(states, dtype=float)
            if S.ndim == 1:
                S = S.reshape(1, -1)
            out = np.full(len(S), math.nan)
            t = parse_pose(target)[0]
            if t is None or S.ndim != 2 or S.shape[1] != self._n or not len(S):
                return out
            table = self._Vp if self._value.V_T is None else self._VTp[len(self._value.times_s) - 1]
            ix, iy, ipsi = self._pose_axes
            ct, st = math.cos(t[2]), math.sin(t[2])
            with np.errstate(invalid="ignore", over="ignore"):      # non-finite rows are dropped by ok
                dx, dy = S[:, ix] - t[0], S[:, iy] - t[1]
                E = (ct * dx + st * dy, -st * dx + ct * dy, (S[:, ipsi] - t[2] + math.pi) % (2 * math.pi) - math.pi)
                Q = np.stack([E[j] if rel else S[:, j] for rel, j in self._qmap])      # (grid axes, k)
                ok = np.isfinite(S).all(axis=1) & self._grid_bounds.contains_columns(Q)
            if ok.any():
                idx = np.flatnonzero(ok)
                if len(idx) <= self.VALUES_BY_POINT:     # a few: point by point (the same bits)
                    for j, q in zip(idx.tolist(), Q[:, idx].T.tolist()):
                        out[j] = self._interp.interpolate_point(table, q)
                else:
                    out[ok] = self._interp(table, np.ascontiguousarray(Q[:, ok]))
            return out
        except Exception:
            return np.full(len(np.atleast_2d(np.asarray(states, dtype=object))), math.nan)

    def _select(self, s):
        """Choose the slice(s) for the sampled state ``s``: the nearest slice's paths for the
        geometry, the evaluator's points (nearest, or the blend). Returns a message or ""."""
        if len(self._slices) == 1:
            return ""
        v = [s[a] for a in self._vel_axes]
        near, clamped = self._selector.select(v)
        self._near = near
        self._use(self._slices[near])
        if self._gpen is not None:
            self._loaded = None      # the γ penalty is added to the cost row below: reload it
        if self._blend:
            cell = self._selector.cell
            w = self._wbuf
            w[0] = self._selector.weights
            np.matmul(w, self._stack_pts[cell], out=self._full_pts.reshape(1, -1))
            np.matmul(w, self._stack_cost[cell], out=self._full_cost.reshape(1, -1))
            self._loaded = -1
        elif self._loaded != near:
            np.copyto(self._full_pts, self._gpts[near])
            np.copyto(self._full_cost, self._gcost[near])
            self._loaded = near
        self._parts_loaded = None
        if clamped:
            return "body velocities outside the cloud's slice grid: the nearest slice at its edge is used"
        return ""

    def _sync_parts(self):
        """Copy the evaluator's current points into the chunked evaluator (rarely needed)."""
        if self._parts_loaded != self._loaded:       # None after every slice selection
            self._parts.load(self._full_pts, self._full_cost)
            self._parts_loaded = self._loaded

    # ------------------------------------------------------------------ RAS corrections
    def reset(self) -> None:
        """Forget the last plan and the drift observer's estimates (a new mission)."""
        self._plan, self._plan_args = None, None
        self.current_in_use = None
        if self.observer is not None:
            self.observer.reset()

    def discard_prediction(self) -> None:
        """The caller did not fly the last decision to its end (its hold was cut): the drift
        observer must not compare the next state with that decision's prediction."""
        if self.observer is not None:
            self.observer.discard()

    def _ras_prepare(self, state, current):
        """RAS, before a step or correction: update the drift observer from the measured
        position, choose γ, put the γ penalty in the cost row; returns the current to plan with
        (the caller's, or an invalid one unchanged for the step to refuse)."""
        full = parse_vector(state, self._n)[0]
        self._ras_full = full
        obs = self.observer
        if obs is not None and full is not None:
            ix, iy = self._pose_axes[0], self._pose_axes[1]
            obs.update(float(full[ix]), float(full[iy]))
        if obs is not None:
            c = None
            if current is not None:
                c, why = parse_vector(current, 2)
                if why is not None or not math.hypot(c[0], c[1]) <= self.MAX_CURRENT_MPS:
                    return current                   # refused by the step as invalid_current
            current = obs.current(c)
        self.current_in_use = current
        if self._margin_min is not None:
            g = obs.gamma_m() if self.gamma_auto else self.gamma_m
            self.gamma_in_use_m = g
            if g != self._gpen_gamma:
                self._gpen = self._v_max * (self._margin_min < g)
                self._gpen_gamma = g
                if not self._multi:                  # one slice: its cost row plus the penalty, once per γ
                    np.add(self._gcost[0], self._gpen, out=self._full_cost)
                    self._parts_loaded = None
        return current

    def _ras_expect(self, d):
        """RAS, after a decision: the drift observer expects its predicted position."""
        if self.observer is None:
            return
        if d.is_fallback or d.index < 0 or not d.hold_s > 0:
            self.observer.discard()
            return
        ix, iy = self._pose_axes[0], self._pose_axes[1]
        self.observer.expect(float(d.predicted_state[ix]), float(d.predicted_state[iy]), d.hold_s,
                             self._delta_s)

    def _remember_plan(self, state, d, current):
        """RAS: what z* (the world state at Δ of the point the step chose) is made of; the state
        itself is computed on first access of :attr:`last_plan` (the "redecide" loop never
        needs it). None for a fallback."""
        self._plan, self._plan_args = None, None
        self._ras_expect(d)
        if d.is_fallback or d.index < 0:
            return
        full = self._ras_full if self._ras_full is not None else parse_vector(state, self._n)[0]
        i = self._inv_order.get(int(d.index))
        if full is None or i is None:
            return
        c = current if (type(current) is tuple and len(current) == 2) else \
            (parse_vector(current, 2)[0] if current is not None else None)
        # the blend weights (or the slice) of this step: the next step changes them
        sel = list(zip(self._selector.weights.tolist(), self._selector.index)) if self._loaded == -1 else None
        self._plan_args = (full, i, sel, self._slice, c)

    @property
    def last_plan(self):
        """RAS: z*, the world state at Δ of the point the last :meth:`step` chose (the current's
        drift over Δ included); None before a step, after a fallback or a :meth:`reset`."""
        if self._plan is None and self._plan_args is not None:
            full, i, sel, sl, c = self._plan_args
            k = self._n_samples
            sample = sl.full_paths[i, k] if sel is None else \
                sum(w * self._slices[p].full_paths[i, k] for w, p in sel if w)
            D = self._delta_s
            self._plan = self._world(full, sample, None if not c else (c[0] * D, c[1] * D))
        return self._plan

    def correct(self, state: PoseLike, plan_state, remaining_s: float, current=None) -> Decision:
        """RAS-MPC's feasibility-only correction (SPEC §7 step 5; ``corrections = "feasibility"``):
        from the sampled ``state``, with ``remaining_s`` [s] left to the plan's end state
        ``plan_state`` (z*, world, from :attr:`last_plan` of the last :meth:`step`), the controls
        for the next Δ / n_gamma. With the tables' intermediate clouds: the point y of A(Δ/n_gamma)
        from which z* lies deepest inside A(remaining_s − Δ/n_gamma) (A_f ∩ A_b, see
        :meth:`_correct_inter`); else the cloud path whose state ``remaining_s`` ahead (blended
        over the slices) is nearest z*. Pose metric with the heading weighted like the Hausdorff
        distance; the current's drift over ``remaining_s`` is included. Works in either mode.
        Never raises: bad input gets a fallback with the status saying why (INVALID_TARGET for a
        bad ``plan_state`` or ``remaining_s``)."""
        t0 = time.perf_counter_ns()
        try:
            if self._ras or self.observer is not None:
                current = self._ras_prepare(state, current)
            d = self._correct(t0, state, plan_state, remaining_s, current)
            if self._ras or self.observer is not None:
                self._ras_expect(d)
            return d
        except Exception as exc:
            return self._fallback(Status.INTERNAL_ERROR, t0, None, f"{type(exc).__name__}: {exc}"[:300])

    def _correct(self, t0, state, plan_state, remaining_s, current):
        full, why = parse_vector(state, self._n)
        if why is not None:
            return self._fallback(Status.INVALID_STATE, t0, None, f"state: {why}")
        z, why = parse_vector(plan_state, self._n)
        if why is not None:
            return self._fallback(Status.INVALID_TARGET, t0, full, f"plan state: {why}")
        if isinstance(remaining_s, bool) or not isinstance(remaining_s, (int, float, np.floating, np.integer)) \
                or not (self._sample_s - 1e-9 <= remaining_s <= self._delta_s + 1e-9):
            return self._fallback(Status.INVALID_TARGET, t0, full,
                                  f"remaining_s must be a number of seconds in [{self._sample_s:.6g}, "
                                  f"{self._delta_s:.6g}] (the time left to the plan's end), got {remaining_s!r}")
        ix, iy = self._pose_axes[0], self._pose_axes[1]
        gap = math.hypot(z[ix] - full[ix], z[iy] - full[iy])
        far = self._reach + self.MAX_CURRENT_MPS * self._delta_s
        if not gap <= far:       # also inf / NaN from huge coordinates
            return self._fallback(Status.INVALID_TARGET, t0, full,
                                  f"plan state {gap:.6g} m away: farther than anything reachable in Δ ({far:.3g} m "
                                  f"with the fastest current accepted)")
        cx = cy = 0.0
        if current is not None:
            c, why = parse_vector(current, 2)
            if why is not None or math.hypot(c[0], c[1]) > self.MAX_CURRENT_MPS:
                return self._fallback(Status.INVALID_CURRENT, t0, full, f"current: {why or 'too fast'}")
            cx, cy = c
        if self._multi:
            self._select(full)
        s = self._pose(full)
        if self._inter is not None:
            d = self._correct_inter(t0, full, s, z, remaining_s, cx, cy)
            if d is not None:
                return d
        k = int(round(min(max(remaining_s, self._sample_s), self._delta_s) / self._sample_s))
        ix, iy, ipsi = self._pose_axes
        zx, zy = z[ix] - cx * remaining_s - s[0], z[iy] - cy * remaining_s - s[1]
        cb, sb = math.cos(s[2]), math.sin(s[2])
        bx, by = cb * zx + sb * zy, -sb * zx + cb * zy
        dpsi = _wrap(z[ipsi] - s[2])
        if self._multi and self._loaded == -1:
            # the blend of the corner slices' samples (as the step's values and predictions):
            # the nearest slice alone is off by up to ~0.6 m on the LAUV (benchmarks/slice_accuracy.py)
            sel = self._selector
            Pk = sum(w * self._slices[q].paths[:, k] for w, q in zip(sel.weights.tolist(), sel.index) if w)
        else:
            Pk = self._slice.paths[:, k]
        hs = self._heading_scale
        d2 = (Pk[:, 0] - bx) ** 2 + (Pk[:, 1] - by) ** 2 + (hs * (np.remainder(Pk[:, 2] - dpsi + math.pi,
                                                                             2 * math.pi) - math.pi)) ** 2
        i = int(np.argmin(d2))
        kk = self._replan_k
        dur = kk * self._sample_s
        segs = min(len(self._controls[i]), int(math.ceil(dur / self._segment_s - 1e-9)))
        pred = self._world(full, self._sample_at(i, kk), (cx * dur, cy * dur) if cx or cy else None)
        return Decision(self._controls[i][:segs], self._segment_s, pred, math.nan, self._order_list[i], Status.OK,
                        (time.perf_counter_ns() - t0) / 1e3, self._N,
                        f"ras correction: {math.sqrt(float(d2[i])):.3g} from the plan", duration_s=dur)

    def _correct_inter(self, t0, full, s, z, remaining_s, cx, cy):
        """The correction through A_f ∩ A_b with the intermediate clouds: among the points y of
        A_f(x, h) (h = Δ/N_γ, the hold), the one from which z* lies deepest inside A_f(y, τ − h)
        (τ = ``remaining_s``): score = margin of the nearest point of A(τ − h) to y⁻¹ z* minus
        the distance to it (distance only when τ − h = 0: y must be z*). None when
        ``remaining_s`` is not a multiple of h (the caller then uses the path samples)."""
        inter = self._inter
        h = inter[0].time_s
        left = remaining_s / h
        j = int(round(left))
        if j < 1 or abs(left - j) > 1e-6 or j > len(inter) + 1:
            return None
        p = self._near if self._multi else 0
        ix, iy, ipsi = self._pose_axes
        # z* in the body frame at x, the current's drift over τ taken off (samples drift by c t)
        zx, zy = z[ix] - cx * remaining_s - s[0], z[iy] - cy * remaining_s - s[1]
        cb, sb = math.cos(s[2]), math.sin(s[2])
        bx, by = cb * zx + sb * zy, -sb * zx + cb * zy
        bpsi = _wrap(z[ipsi] - s[2])
        Y = inter[0].pose[p]                                        # candidates y (C, 3), body frame
        # z* relative to each candidate: r = y⁻¹ z*
        c_, s_ = np.cos(Y[:, 2]), np.sin(Y[:, 2])
        dx, dy = bx - Y[:, 0], by - Y[:, 1]
        rx, ry = c_ * dx + s_ * dy, -s_ * dx + c_ * dy
        rpsi = np.remainder(bpsi - Y[:, 2] + math.pi, 2 * math.pi) - math.pi
        hs = self._heading_scale
        if j == 1:                                                  # the last hold: y must be z*
            score = -np.sqrt(rx * rx + ry * ry + (hs * rpsi) ** 2)
            dist = -score
        else:
            Q = inter[j - 2].pose[p]                                # A(τ − h) (M, 3)
            mq = inter[j - 2].margin[p]
            ex = rx[:, None] - Q[None, :, 0]
            ey = ry[:, None] - Q[None, :, 1]
            ep = np.remainder(rpsi[:, None] - Q[None, :, 2] + math.pi, 2 * math.pi) - math.pi
            d2 = ex * ex + ey * ey + (hs * ep) ** 2                 # (C, M)
            q = d2.argmin(axis=1)
            dist = np.sqrt(d2[np.arange(len(q)), q])
            score = mq[q] - dist
        i = int(np.argmax(score))
        dur = h
        ctl = inter[0].controls[i]
        pred = self._world(full, inter[0].full[p, i], (cx * dur, cy * dur) if cx or cy else None)
        return Decision(ctl, inter[0].sample_s, pred, math.nan, -1 - i, Status.OK,
                        (time.perf_counter_ns() - t0) / 1e3, len(Y),
                        f"ras correction (A_f ∩ A_b): z* {float(dist[i]):.3g} from the set reachable in "
                        f"{remaining_s - h:.3g} s", duration_s=dur)

    # ------------------------------------------------------------------ the step
    def step(self, state: PoseLike, target: PoseLike, obstacles: ObstaclesLike = (), current=None,
             contours=None, formation=None, budget_us: float | None = None,
             safety_distance_m: float | None = None) -> Decision:
        """One AS-MPC decision for the full ``state`` (n values: x, y, ψ and the model's body
        velocities) towards ``target`` = (x, y, ψ) [m, rad].

        ``obstacles``: None or any iterable of circles (x, y, radius) [m] in the world frame,
        known now. ``current``: None or the current estimate (c_x, c_y) in the world frame
        [m/s], |c| <= ``MAX_CURRENT_MPS``. ``contours``: None or an iterable of obstacle
        contours, each a polyline of (x, y) [m] (world): a contour is masked as a solid chain of
        circles along it (:func:`~asmpc.online.contour_circles.polyline_chain`), and its detour
        cost goes around a circle that contains it
        (:func:`~asmpc.online.contour_circles.enclosing_circle`). What is accepted is defined in
        :mod:`asmpc.online.inputs`; anything else gets INVALID_STATE / INVALID_TARGET /
        INVALID_OBSTACLES / INVALID_CURRENT. Never raises (an Exception inside gives
        INTERNAL_ERROR; KeyboardInterrupt / SystemExit pass through).

        ``formation``: None or an iterable of attractors (x, y, weight) [m, m, cost units / m²]
        in the world frame (e.g. the slot next to each neighbour's predicted position, issue 13):
        every cloud point's J gains Σ weight · |p_end − (x, y)|², p_end its end position after Δ
        (drifted by the current). Parsed like obstacles (weight in the radius's place); bad ones
        give INVALID_FORMATION.

        ``budget_us``: this call's budget [µs], at most the controller's ``budget_us`` (None, NaN
        or more: the controller's; below 0: 0). A caller that spent part of a decision's time
        before the step (the automata, a sweep's adoption: asmpc.sim.hybrid) passes what is left,
        so the decision as a whole keeps the budget.

        ``safety_distance_m``: d_s [m], the distance the escape test's maneuvers must keep from
        the obstacles (asmpc/online/escape.py; the hybrid engine passes ``[sensor]
        safety_distance_m``). The chosen path keeps the obstacle margin, room to turn away; a
        point is only an inevitable-collision state when no continuation keeps d_s, so testing
        the maneuvers against the margin made narrow passable gaps look like dead ends. None
        (or not a finite number >= 0): the obstacle margin.
        """
        t0 = time.perf_counter_ns()
        cb = self.budget_us
        if budget_us is not None:
            try:
                b = float(budget_us)
                cb = min(max(b, 0.0), cb) if b == b else cb
            except (TypeError, ValueError):
                pass
        self._call_budget_us = cb
        self._call_keep_m = self.obstacle_margin_m
        if safety_distance_m is not None:
            try:
                k = float(safety_distance_m)
                if k >= 0.0 and math.isfinite(k):
                    self._call_keep_m = k
            except (TypeError, ValueError):
                pass
        try:
            if self._ras or self.observer is not None:
                current = self._ras_prepare(state, current)
            d = self._step(t0, state, target, obstacles, current, contours, formation)
            if self._ras:
                self._remember_plan(state, d, current)
            elif self.observer is not None:
                self._ras_expect(d)
            return d
        except Exception as exc:   # the control loop must never see an exception
            try:                   # nothing here may raise either: parse_vector never does
                try:
                    msg = f"{type(exc).__name__}: {exc}"[:300]
                except Exception:  # an exception whose __str__ raises
                    msg = type(exc).__name__
                try:
                    return self._fallback(Status.INTERNAL_ERROR, t0, parse_vector(state, self._n)[0], msg)
                except Exception:  # the prediction failed too: the fallback without one
                    return self._fallback(Status.INTERNAL_ERROR, t0, None, msg)
            except Exception:      # even the artifact's fallback cannot be read: no control
                return Decision(np.zeros((0, len(self._controls[0][0]) if len(self._controls) else 0)), math.nan,
                                np.full(self._n, math.nan), math.inf, -1,
                                Status.INTERNAL_ERROR, (time.perf_counter_ns() - t0) / 1e3, 0,
                                "internal error; the fallback could not be built either")

    def _step(self, t0, state, target, obstacles, current, contours=None, formation=None):
        # the CPU clock is read only when something may be cut (obstacles, entries, a tight
        # budget): the obstacle-free step far from the target never needs it
        c0 = None if obstacles is None or (type(obstacles) in (list, tuple) and not obstacles) else work_ns()
        n = self._n
        full, why = parse_vector(state, n)       # asmpc/online/inputs.py: never raises
        if why is not None:
            names = ", ".join(self._t_names) if len(self._t_names) == n else f"{n} state values"
            return self._fallback(Status.INVALID_STATE, t0, None,
                                  f"state must be {n} real finite numbers ({names}): {why}")
        s = full if n == 3 else self._pose(full)
        t, why = parse_pose(target)
        if why is not None:
            return self._fallback(Status.INVALID_TARGET, t0, full,
                                  f"target must be 3 real finite numbers (x, y, heading): {why}")
        cx = cy = 0.0
        if current is not None:
            c, why = parse_vector(current, 2)
            if why is None and math.hypot(c[0], c[1]) > self.MAX_CURRENT_MPS:
                why = f"speed {math.hypot(c[0], c[1]):.9g} m/s above {self.MAX_CURRENT_MPS:g} m/s"
            if why is not None:
                return self._fallback(Status.INVALID_CURRENT, t0, full,
                                      f"current must be 2 real finite numbers (c_x, c_y) [m/s]: {why}")
            cx, cy = c
        drifting = cx != 0.0 or cy != 0.0
        # None or float64 (k, 3). Every obstacle is read, whatever the budget: one left unread
        # could be the one ahead (a list of 10,000 costs milliseconds; an array microseconds)
        obs, why = parse_obstacles(obstacles)
        if why is not None:
            return self._fallback(Status.INVALID_OBSTACLES, t0, full,
                                  f"obstacles must be an iterable of (x, y, radius >= 0) triples of real "
                                  f"finite numbers: {why}")
        attract = None
        if formation is not None:
            attract, why = parse_obstacles(formation)        # (k, 3): x, y, weight >= 0
            if why is not None:
                return self._fallback(Status.INVALID_FORMATION, t0, full,
                                      f"formation must be an iterable of (x, y, weight >= 0) triples of real "
                                      f"finite numbers: {why}")
        detour_src = None                          # None: the detours go around the masked circles
        if contours is not None:
            polys, why = parse_contours(contours)
            if why is not None:
                return self._fallback(Status.INVALID_OBSTACLES, t0, full,
                                      f"contours must be an iterable of polylines of (x, y) points of real "
                                      f"finite numbers: {why}")
            if polys is not None:
                chains, encl = self._contour_shapes(polys)
                detour_src = encl if obs is None else np.vstack([obs, encl])
                obs = chains if obs is None else np.vstack([obs, chains])
        notes = self._select(full) if self._multi else ""
        if self._multi and self._gpen is not None:
            self._full_cost += self._gpen              # RAS: the γ-shrunk set (after the slice choice)
        if obs is not None:
            # far centres dropped or made local (nothing below can overflow); inside = contains s
            reach = self._reach + self.obstacle_margin_m + 1.0
            obs, inside = local_obstacles(s, obs, reach)
            if inside:
                i, d, r = inside[0]
                near = [o for o in obs.tolist() if math.hypot(o[0] - s[0], o[1] - s[1]) - o[2] <= reach]
                return self._fallback(Status.INSIDE_OBSTACLE, t0, full,
                                      f"the vehicle is inside obstacle {i} ({r - d:.3g} m from its edge)",
                                      escape_from=near)
        budget_ns = self._call_budget_us * 1e3
        online = obs                               # obstacles known on line (not compiled into V)
        if detour_src is not None:                 # contours: one detour circle each, not their chains
            online, _ = local_obstacles(s, detour_src, self._reach + self.obstacle_margin_m + 1.0)
        if self.tables.compiled_obstacles:
            # compiled obstacles move with the target; paths through them are masked too
            world = np.asarray(self.compiled_obstacles_world(t), float).reshape(-1, 3)
            obs = world if obs is None else np.vstack([obs, world])
        esc_obs = obs                              # what the escape test keeps clear of (drift: by sample)
        if drifting and obs is not None:
            # any path sample drifts by at most |c| Δ: masking against the inflated circles is conservative
            obs = obs.copy()
            obs[:, 2] += math.hypot(cx, cy) * self._delta_s
        ex, ey, eth = self.relative_pose(s, t)
        q = (ex, ey, eth) if self._pose_grid else self._query(full, (ex, ey, eth))
        if not self._in_table(q):
            return self._fallback(Status.OUT_OF_TABLE, t0, full,
                                  f"pose relative to target ({ex:.2f}, {ey:.2f}) m is outside the value grid")
        # cloud in the target frame, directly in grid units: g = (e - lower) * inv_spacing
        phi = s[2] - t[2]
        gx, gy, gp = self._gx, self._gy, self._gpsi
        kx, ky, kt = self._inv[gx], self._inv[gy], self._inv[gp]
        c, sn = math.cos(phi), math.sin(phi)
        if drifting:                     # the end points drift by c Δ (world) = R(-ψ_t) c Δ (target frame)
            ct, st = math.cos(t[2]), math.sin(t[2])
            D = self._delta_s
            ex_d, ey_d = ex + (ct * cx + st * cy) * D, ey + (-st * cx + ct * cy) * D
        else:
            ex_d, ey_d = ex, ey
        A = self._map
        A[gx, gx], A[gx, gy], A[gx, -1] = c * kx, -sn * kx, (ex_d - self._lo[gx]) * kx
        A[gy, gx], A[gy, gy], A[gy, -1] = sn * ky, c * ky, (ey_d - self._lo[gy]) * ky
        A[gp, -1] = (eth - self._lo[gp]) * kt
        # the target in the body frame (b = R(-θ)(p_t - p))
        cb, sb = math.cos(s[2]), math.sin(s[2])
        tx = cb * (t[0] - s[0]) + sb * (t[1] - s[1])
        ty = -sb * (t[0] - s[0]) + cb * (t[1] - s[1])
        # finishing inside the horizon is scored only from outside the target set: inside it
        # (V = 0) every path would "enter" at its first sample and the vehicle would creep
        near_target = inside_target = False
        r_entry2 = self._entry_r2 if not drifting else \
            (math.sqrt(self._entry_r2) + math.hypot(cx, cy) * self._delta_s) ** 2
        if self._entry_on and tx * tx + ty * ty <= r_entry2:     # the target within reach
            inside_target = math.hypot(ex, ey) <= self._entry.tol_p and abs(eth) <= self._entry.tol_h
            near_target = not inside_target
        if obs is None and not near_target:
            fast = self._fast(t0, full, budget_ns, inside_target, (cx, cy) if drifting else None, notes, attract)
            if fast is not None:   # no obstacle, no entry: the common step
                return fast
        if c0 is None:                                  # CPU clock at the step's start, estimated
            c0 = work_ns() - (time.perf_counter_ns() - t0)
        # on this thread's CPU clock (asmpc/online/clock.py), less the measured time the step
        # takes after its last cut (the entry choice, the prediction, the Decision)
        deadline = c0 + budget_ns * (1.0 - self.DEADLINE_GUARD) - max(self._tail_ns, self._tail_peak_ns)
        margin = self.obstacle_margin_m
        blocked, relaxed, kept, cut = None, False, margin, []
        if obs is not None:
            # the nearest obstacle is always masked; the others while what follows still fits
            # (the evaluation, a possible relaxation of the margin: ~2 passes' worth)
            masked = self._mask(s, obs, margin, deadline - max(2.5 * self._full_ns, 1.5 * self._eval_min_peak_ns))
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
                        return self._least_bad(t0, s, full, clearance, Status.BUDGET_EXCEEDED,
                                               f"budget {self._call_budget_us:g} us: {cut[0]}; every masked path "
                                               "enters an obstacle; flying the clearest")
                    return self._least_bad(t0, s, full, clearance)
        # finishing inside the horizon: paths that enter the target set part-way (before the
        # detours, which take what time is left; the entries are never cut)
        entries = None
        if near_target:
            # under a current, sample k drifts by c t_k (body frame: R(-θ) c)
            entries = self._entry.entries(tx, ty, _wrap(phi),
                                          (cb * cx + sb * cy, -sb * cx + cb * cy) if drifting else None)
            if not len(entries[0]):
                entries = None
        penalty = None
        if self.detours and online is not None and len(online) and self._detour.cost_per_m > 0:
            if drifting:         # detours are scored from the drifted end points: move the rest instead
                D = self._delta_s
                dbx, dby = (cb * cx + sb * cy) * D, (-sb * cx + cb * cy) * D
                wdx, wdy = cx * D, cy * D
                online_d = online.copy()
                online_d[:, 0] -= wdx
                online_d[:, 1] -= wdy
                penalty = self._detours(s, online_d, margin, tx - dbx, ty - dby, deadline, cut)
            else:
                penalty = self._detours(s, online, margin, tx, ty, deadline, cut)
        if attract is not None:
            fp = self._formation_cost(s, attract, (cx, cy) if drifting else None)
            penalty = fp if penalty is None else penalty + fp
        escaping = self._escape is not None and esc_obs is not None
        best_j, best_i, evaluated = self._evaluate(deadline, blocked, penalty, cut, self._jall if escaping else None)
        esc_pen = 0.0
        if escaping and best_i >= 0 and math.isfinite(best_j):
            cur_b = (cb * cx + sb * cy, -sb * cx + cb * cy) if drifting else None
            best_j, best_i, esc_pen = self._escape_pick(s, esc_obs, self._call_keep_m, cur_b, deadline, cut,
                                                        best_j, best_i, tx, ty)
        tail0 = work_ns()                               # the cuts are over: what follows is the tail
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
            return self._fallback(Status.UNREACHABLE, t0, full, "no cloud point has a finite value")
        if best_k is None and best_j - self._full_cost[best_i] - (0.0 if penalty is None else penalty[best_i]) \
                - esc_pen >= self._v_max:
            return self._fallback(Status.UNREACHABLE, t0, full, "no cloud point can reach the target (V = v_max)")
        k = self._replan_k if best_k is None else min(best_k, self._replan_k)
        duration = k * self._sample_s
        segs = min(len(self._controls[best_i]), int(math.ceil(duration / self._segment_s - 1e-9)))
        drift = (cx * duration, cy * duration) if drifting else None
        pred = self._world(full, self._sample_at(best_i, k), drift)
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        if elapsed > self._call_budget_us and not cut:
            cut.append(f"step took {elapsed:.0f} us")
        status = Status.BUDGET_EXCEEDED if cut else (Status.MARGIN_RELAXED if relaxed else Status.OK)
        msg = "; ".join(([f"budget {self._call_budget_us:g} us: " + ", ".join(cut)] if cut else []) +
                        ([f"clearance margin {margin} m relaxed to {kept:g} m: no path kept it"] if relaxed else []) +
                        ([f"enters the target after {duration:.2f} s"] if best_k is not None and best_k == k else []) +
                        ([_INSIDE] if inside_target else []) + ([notes] if notes else []) +
                        ([f"no maneuver after the chosen path stays clear of the obstacles known "
                          f"({1.0 - esc_pen / self._v_max:.0%} of the way)"] if esc_pen > 0 and best_k is None else []))
        d = Decision(self._controls[best_i][:segs], self._segment_s, pred, best_j, self._order_list[best_i],
                     status, elapsed, evaluated, msg, duration_s=duration, margin_relaxed=relaxed,
                     clearance_kept_m=float(kept) if relaxed else None)
        took = work_ns() - tail0
        self._tail_ns = running_estimate(self._tail_ns, took, 0.1)
        self._tail_peak_ns = decaying_peak(self._tail_peak_ns, took)
        return d

    def _fast(self, t0, s, budget_ns, inside_target=False, current=None, notes="", attract=None):
        """The obstacle-free step far from the target: one pass over the cloud, plus the
        formation term if ``attract`` (k, 3) is given, nothing else. None when the budget does
        not cover 1.5 passes (the general path chunks it)."""
        start = time.perf_counter_ns()
        if (start - t0) + 1.5 * self._full_ns > budget_ns:
            return None
        cv = self._full
        cv.set_map(self._map)
        j = cv.values(0)
        fp = 0.0
        if attract is not None:
            pen = self._formation_cost(s, attract, current)
            j = j + pen
        i = int(j.argmin())
        best_j = float(j[i])
        if attract is not None:
            fp = float(pen[i])
        end = time.perf_counter_ns()
        self._full_ns = running_estimate(self._full_ns, end - start, 0.1)
        if not math.isfinite(best_j):
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point has a finite value")
        if best_j - self._full_cost[i] - fp >= self._v_max:
            return self._fallback(Status.UNREACHABLE, t0, s, "no cloud point can reach the target (V = v_max)")
        k = self._replan_k
        ctl = self._controls[i] if k == self._n_samples else self._controls[i][:self._replan_segs]
        dur = k * self._sample_s
        pred = self._world(s, self._pred_list[i] if self._loaded != -1 else self._sample_at(i, k),
                           None if current is None else (current[0] * dur, current[1] * dur))
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        if elapsed > self._call_budget_us:
            return Decision(ctl, self._segment_s, pred, best_j, self._order_list[i], Status.BUDGET_EXCEEDED,
                            elapsed, self._N, "; ".join([f"budget {self._call_budget_us:g} us: step took {elapsed:.0f} us"]
                                                        + ([notes] if notes else [])),
                            duration_s=dur)
        msg = _INSIDE if inside_target else ""
        if notes:
            msg = f"{msg}; {notes}" if msg else notes
        return Decision(ctl, self._segment_s, pred, best_j, self._order_list[i], Status.OK, elapsed,
                        self._N, msg, duration_s=dur)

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
        # what is left once one chunk of points is kept for (the evaluation's minimum)
        left = deadline - work_ns() - max(1.5 * self._full_ns, self._eval_min_peak_ns)
        fit = det.fits(left)
        if fit < idx.size:
            cut.append(f"detours around {fit} of {idx.size} obstacles on the way")
            idx = idx[:fit]
            if fit == 0:
                det.unit_peak_ns *= SKIPPED_DECAY         # skipped, not measured: forgotten
                return None
        det.penalty.fill(0.0)
        det.add_many(np.column_stack([bx[idx], by[idx]]), R[idx], tx, ty)
        return det.penalty

    #: contours whose chain and enclosing circle are kept (a sensor's contours stay the same
    #: from one sweep to the next, and the step is called several times per sweep)
    CONTOUR_CACHE = 128

    def warm_up(self, repeats: int = 3) -> int:
        """Run a few steps on a made-up scene (obstacles and a contour in reach, a far and a near
        target) so that the times the step plans its cuts by are measured ones, not the
        set-up's guesses: call it once after set-up, before the control loop (the first
        obstacle step of a cold controller ran up to 1.3 ms past its budget). The controller
        decides as before afterwards, also mid-mission: the steps bypass the RAS plan and the
        drift observer (they are not the vehicle's), and the contour cache is emptied.
        Returns the number of steps that ran; never raises."""
        done = 0
        try:
            g = self._value.grid
            state = np.zeros(self._n)
            for i, (rel, j) in enumerate(self._qmap):
                if not rel:                       # velocity axes: the middle of the table
                    state[j] = 0.5 * (float(g.lower[i]) + float(g.upper[i]))
            R = max(self._reach, 1e-3)
            obstacles = [(0.5 * R * math.cos(a), 0.5 * R * math.sin(a), 0.15 * R) for a in (0.6, -0.6, 1.6, -1.6)]
            wall = [(0.9 * R, y) for y in np.linspace(-0.6 * R, 0.6 * R, 13).tolist()]
            rng = self.position_range_m
            targets = [(min(2.0 * R, 0.6 * rng), 0.0, 0.0), (0.6 * R, 0.1 * R, 0.0)]
            self._call_budget_us, self._call_keep_m = self.budget_us, self.obstacle_margin_m
            for _ in range(max(int(repeats), 0)):
                for tgt in targets:
                    self._step(time.perf_counter_ns(), state, tgt, obstacles, None, [wall])
                    done += 1
        except Exception:
            pass
        self._contours.clear()
        return done

    def prepare_contours(self, contours) -> bool:
        """Compute and keep the chain and the enclosing circle of each polyline of ``contours``
        (as :meth:`step` takes them), so that the steps that pass them do not: call it when a
        sweep's contours arrive, between ticks (a new contour costs 0.1-0.3 ms in the loop).
        Never raises; False when ``contours`` would be refused by the step (nothing kept)."""
        try:
            polys, why = parse_contours(contours)
            if why is not None:
                return False
            if polys is not None:
                self._contour_shapes(polys)
            return True
        except Exception:      # a cache: whatever went wrong, the step computes the shapes itself
            return False

    def _contour_shapes(self, polys):
        """The chain circles (k, 3) and enclosing circles (m, 3) [m] of the polylines ``polys``
        (parsed: float arrays), each computed once per distinct polyline (~100 µs a step saved
        where a sensor's contours are passed)."""
        cache = self._contours
        chains, encl = [], []
        for p in polys:
            key = (p.shape, p.tobytes())
            got = cache.get(key)
            if got is None:
                if len(cache) >= self.CONTOUR_CACHE:
                    cache.clear()
                got = cache[key] = (polyline_chain(p), enclosing_circle(p))
            chains.append(got[0])
            encl.append(got[1])
        return np.vstack(chains), np.array(encl, dtype=float).reshape(-1, 3)

    def _formation_cost(self, s, attract, drift=None):
        """Σ_k w_k |p_end − a_k|² (N,) over the cloud's end positions (the nearest slice's,
        controller order; the vehicle at ``s``, drifted by ``drift`` · Δ) [cost units].

        Computed as W |p − ā|² + Σ_k w_k |a_k − ā|² with W = Σ w_k and ā the weighted mean of
        the attractors, in the body frame: three passes over the cloud whatever the number of
        attractors, with the end points' |p|² stored per slice."""
        end = self._slice.formation_end                      # (3, N): x, y, |p|² [m, m, m²]
        ox, oy = s[0], s[1]
        if drift is not None:
            ox, oy = ox + drift[0] * self._delta_s, oy + drift[1] * self._delta_s
        W = sx = sy = sq = 0.0            # the attractors are few: scalar sums, relative to (ox, oy)
        for x, y, w in attract.tolist():
            if w > 0.0:
                x, y = x - ox, y - oy
                W, sx, sy, sq = W + w, sx + w * x, sy + w * y, sq + w * (x * x + y * y)
        if W <= 0.0:
            return np.zeros(end.shape[1])
        ax, ay = sx / W, sy / W                              # ā − o (world axes) [m]
        spread = max(sq - W * (ax * ax + ay * ay), 0.0)      # Σ w_k |a_k − ā|²
        c, sn = math.cos(s[2]), math.sin(s[2])
        bx, by = c * ax + sn * ay, -sn * ax + c * ay         # ā, body frame [m]
        out = end[2] * W
        out += end[0] * (-2.0 * W * bx)
        out += end[1] * (-2.0 * W * by)
        out += W * (bx * bx + by * by) + spread
        return out

    #: the share of a step's budget its cuts leave unplanned: the work they plan by its recent
    #: peak times still varies by up to ~30 % from one step to the next in the control loop
    #: (cold caches), and the last unit of a stage (an escape batch: 0.3-0.6 ms) can run past
    #: its estimate by that much (docs/hybrid.md, Budget)
    DEADLINE_GUARD = 0.03

    #: candidates tested per batch by the escape test (best J first)
    ESCAPE_BATCH = 32

    def _escape_reach(self, s, obs, keep):
        """The obstacles of ``obs`` (k, 3, world) that a maneuver can reach, as (dx, dy, dist,
        r) arrays relative to the pose ``s`` [m]; None when there is none (a few numpy calls)."""
        dx, dy = obs[:, 0] - s[0], obs[:, 1] - s[1]
        dist = np.sqrt(dx * dx + dy * dy)
        r = obs[:, 2]
        sel = np.flatnonzero(dist - r <= keep + self._esc_slack_max + self._escape.reach)
        if sel.size == 0:
            return None
        return dx[sel], dy[sel], dist[sel], r[sel]

    def _escape_setup(self, s, obs, keep, near=None):
        """The obstacles of ``obs`` (k, 3, world) that a maneuver can reach, in the body frame
        with their keep radius (k', 3): radius + ``keep`` [m] (the step's safety distance d_s),
        and the corner slices (weight, slice) the maneuvers are blended from; None when no
        obstacle is in reach of a maneuver. ``near``: :meth:`_escape_reach`'s result, if known."""
        near = self._escape_reach(s, obs, keep) if near is None else near
        if near is None:
            return None
        cb, sb = math.cos(s[2]), math.sin(s[2])
        dx, dy, dist, r = near
        # the maneuvers keep d_s (a vehicle already inside it: no closer than now), plus the
        # growing slack (clear_fraction's ``grow``)
        keep_r = r + np.minimum(keep, np.maximum(dist - r, 0.0))
        obs_b = np.column_stack([cb * dx + sb * dy, -sb * dx + cb * dy, keep_r]).astype(np.float32)
        if self._loaded == -1:          # the blend of the corner slices, as the values and predictions
            corners = [(w, q) for w, q in zip(self._selector.weights.tolist(), self._selector.index) if w]
        else:
            corners = [(1.0, self._near if self._multi else 0)]
        return obs_b, corners

    #: steer-then-hold maneuvers tested per candidate: those whose line passes nearest the target
    ESCAPE_AIMS = 2

    def _escape_samples(self, corners, I, tx, ty):
        """Maneuver samples x, y (B, C', M) [m] of the points ``I``, body frame: the fixed
        maneuvers (hardest turns, hold) and the ESCAPE_AIMS steer-then-hold ones whose held line
        passes nearest the target (tx, ty) [m, body frame] ahead of it."""
        em = self._escape
        end = em.end_pose(corners, I)
        F, C = FIXED_MANEUVERS, len(em.maneuvers)
        if C <= F + self.ESCAPE_AIMS:
            return em.samples(corners, I, end)
        # which to test: from the heaviest corner slice alone (a choice, not a test)
        Lz = em.lines([max(corners)] if len(corners) > 1 else corners, I, end, F)   # (B, C - F, 2)
        p1 = Lz[..., 0]
        d = Lz[..., 1] - p1
        w = d.conj() * (complex(tx, ty) - p1)                          # |d| (along + i across)
        off = np.abs(w.imag) / np.maximum(np.abs(d), 1e-6)
        off[w.real <= 0.0] = np.inf                                # the target behind the held line
        sel = np.empty((len(I), F + self.ESCAPE_AIMS), dtype=np.int64)
        sel[:, :F] = np.arange(F)
        sel[:, F:] = F + np.argpartition(off, self.ESCAPE_AIMS - 1, axis=1)[:, :self.ESCAPE_AIMS]
        return em.samples(corners, I, end, sel)

    def _escape_pick(self, s, obs, keep, cur_b, deadline, cut, best_j, best_i, tx, ty):
        """The escape test (asmpc/online/escape.py) on the best points first: J + v_max × (1 −
        clear fraction), batch by batch in increasing J until no untested point can beat the best
        total (the penalty is >= 0), or the deadline. ``obs`` (k, 3) world circles, ``cur_b`` the
        current in the body frame [m/s] or None. Returns (J, index, escape penalty) of the pick."""
        near = self._escape_reach(s, obs, keep)
        if near is None:                                   # no maneuver reaches an obstacle
            return best_j, best_i, 0.0
        now = work_ns()
        if now + self._esc_setup_peak_ns + max(self._esc_ns, self._esc_peak_ns) > deadline:
            cut.append("escape test on 0 of the points")      # not even one batch fits: no set-up
            # a peak is only measured when its work runs: forget it while it is skipped, so
            # that one slow spike (a page fault, a preemption) cannot switch the test off
            self._esc_setup_peak_ns *= SKIPPED_DECAY
            self._esc_peak_ns *= SKIPPED_DECAY
            return best_j, best_i, 0.0
        setup = self._escape_setup(s, obs, keep, near)
        self._esc_setup_peak_ns = decaying_peak(self._esc_setup_peak_ns, work_ns() - now)
        obs_b, corners = setup
        J = self._jall
        order = np.argsort(J, kind="stable")
        tot_best, i_best, pen_best = math.inf, best_i, 0.0
        B, vmax = self.ESCAPE_BATCH, self._v_max
        tested = 0
        for lo in range(0, self._N, B):
            I = order[lo:lo + B]
            Jb = J[I]
            if not Jb[0] < tot_best:          # sorted: nothing here (or later) beats the best total
                break
            start = work_ns()
            if start + max(self._esc_ns, self._esc_peak_ns) > deadline:
                cut.append(f"escape test on {tested} of the points")
                if not tested:
                    self._esc_peak_ns *= SKIPPED_DECAY     # skipped: forgotten (as above)
                break
            X, Y = self._escape_samples(corners, I, tx, ty)
            frac = clear_fraction(X, Y, obs_b, cur_b, self._esc_t, self._esc_grow)
            tot = Jb + vmax * (1.0 - frac)
            k = int(np.argmin(tot))
            if tot[k] < tot_best:
                tot_best, i_best, pen_best = float(tot[k]), int(I[k]), float(vmax * (1.0 - frac[k]))
            tested += len(I)
            took = work_ns() - start
            self._esc_ns = running_estimate(self._esc_ns, took, 0.1)
            self._esc_peak_ns = decaying_peak(self._esc_peak_ns, took)
        if not tested:
            return best_j, best_i, 0.0
        return tot_best, i_best, pen_best

    def _evaluate(self, deadline, blocked, penalty, cut, keep=None):
        """cost + V (+ detour) at the cloud points, masked; one pass if the time left allows it,
        else chunk by chunk while each chunk's measured time fits. Returns (J, index, points);
        ``keep`` (N,), if given, receives every point's J (inf where masked or not evaluated)."""
        if keep is not None:
            keep.fill(math.inf)
        now = work_ns()
        if now + max(1.5 * self._full_ns, self._full_peak_ns) <= deadline:
            parts = [(self._full, 0, (0, self._N))]
            # the chunked minimum is not measured on this path: its peak is forgotten slowly
            self._eval_min_peak_ns *= PEAK_DECAY
        else:
            if now + 1.5 * self._full_ns <= deadline:      # skipped by its peak alone: forget it
                self._full_peak_ns *= SKIPPED_DECAY
            self._sync_parts()
            parts = [(self._parts, k, b) for k, b in enumerate(self._parts.bounds)]
        best_j, best_i, evaluated = math.inf, -1, 0
        values = None
        for cv, chunk, (lo, hi) in parts:
            start = work_ns()
            if evaluated and start + max(self._chunk_ns, self._chunk_peak_ns) > deadline:
                cut.append(f"{evaluated} of {self._N} points evaluated")
                break
            if cv is not values:
                cv.set_map(self._map)
                values = cv
            j = cv.values(chunk)
            if penalty is not None:
                np.add(j, penalty[lo:hi], out=j)
            if blocked is not None:
                np.copyto(j, math.inf, where=blocked[lo:hi])
            if keep is not None:
                keep[lo:hi] = j
            k = int(j.argmin())
            if j[k] < best_j:
                best_j, best_i = float(j[k]), lo + k
            if not evaluated and cv is not self._full:
                self._eval_min_peak_ns = decaying_peak(self._eval_min_peak_ns, work_ns() - now)
            evaluated = hi
            took = work_ns() - start
            if cv is self._full:
                self._full_ns = running_estimate(self._full_ns, took, 0.1)
                self._full_peak_ns = decaying_peak(self._full_peak_ns, took)
            else:
                self._chunk_ns = running_estimate(self._chunk_ns, took, 0.1)
                self._chunk_peak_ns = decaying_peak(self._chunk_peak_ns, took)
        return best_j, best_i, evaluated
