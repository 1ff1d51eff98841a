"""The depth channel's runtime: one AS-MPC decision of the stern planes towards a target depth.

The vertical plane is its own decoupled channel (issue 12; docs/depth.md): a model invariant
to translation in depth (``lauv_depth``: z, θ, w, q; stern planes), a cloud stored from z = 0
for a grid of initial (θ, w, q) (slices), and a value table over (z - z_target, θ, w, q) for an
infinite-horizon regulator ℓ = Σ q_i x_i² + Σ r_j u_j². Each step, as the horizontal
controller does: choose the slice(s) for the sampled (θ, w, q), move the cloud by the sampled
depth (a translation: add z), and take the point of least J = cost + V(end point).

Because ℓ weighs the depth error q_z (z - z_t)², the cost of a stored path depends on where it
starts: with e = z0 - z_t and dz(t) the stored path's depth from 0,

    ∫ q_z (e + dz)² dt = q_z (e² Δ + 2 e ∫dz dt) + (the stored q_z ∫dz² dt),

so the step adds q_z (e² Δ + 2 e I) to the stored cost, I = ∫dz dt per point, integrated once
at set-up from the stored path samples (Simpson's rule; the trapezoid for an odd count).

Constraints, enforced on every stored path sample: the depth band [depth_min_m, depth_max_m]
(absolute, z positive down) and |θ| <= pitch_max_rad (also a state box of the DP). A point
whose path leaves them is never chosen while another is left; when none is left, the path of
least violation is flown (status ALL_BLOCKED). A target depth outside the band is clamped
into it, and one farther than 0.7 of the grid's depth half-extent is approached by a carrot
at that distance (both said in the message). Never raises: bad input gets the fallback
(the channel's ``fallback_control`` held for replan_s) with INVALID_STATE / INVALID_TARGET.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.online.decision import Decision, Status
from asmpc.online.inputs import parse_vector
from asmpc.online.slices import SliceSelector

#: the carrot: a target depth farther than this fraction of the grid's half-extent in z is approached
#: through a nearer one (the value table holds only relative depths inside its grid)
CARROT_FRACTION = 0.7


def path_integral(samples: np.ndarray, dt: float) -> np.ndarray:
    """∫ x dt over the last axis of ``samples`` (S equally spaced samples, ``dt`` apart):
    Simpson's rule when S - 1 is even, the trapezoid otherwise [units of x · s]."""
    S = samples.shape[-1]
    if S >= 3 and (S - 1) % 2 == 0:
        w = np.ones(S)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        return samples @ (w * dt / 3.0)
    w = np.ones(S)
    w[0] = w[-1] = 0.5
    return samples @ (w * dt)


def parse_depth(v):
    """A target depth as ``((z,), None)`` or ``(None, reason)``: one real finite number (a Python
    or numpy scalar, or a 0-d numpy array of one; not a bool, a string or a sequence). Never raises."""
    if type(v) is np.ndarray and v.ndim == 0 and v.dtype.kind in "iuf":
        v = v.item()                     # a 0-d numpy array of a real number
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None, f"got {type(v).__name__}"
    try:
        z = float(v)
    except Exception:
        return None, "not convertible to a float"
    return ((z,), None) if math.isfinite(z) else (None, "not finite")


class DepthController:
    """Set up once per artifact (the channel ``channel`` of ``tables``), then :meth:`step` every
    ``replan_s``. ``budget_us`` overrides the channel's budget (the step is one vectorised pass;
    a step over budget keeps its decision with BUDGET_EXCEEDED)."""

    def __init__(self, tables, channel: str = "depth", budget_us: float | None = None):
        chans = getattr(tables, "channels", {}) or {}
        if channel not in chans:
            have = ", ".join(sorted(chans)) or "none"
            raise ValueError(f"the tables {getattr(tables, 'path', '')!r} hold no {channel!r} channel (channels: "
                             f"{have}); build them from a vehicle config with a [{channel}] section")
        ch = chans[channel]
        self.channel = ch
        self.budget_us = float(ch.budget_us if budget_us is None else budget_us)
        if not (self.budget_us > 0 and math.isfinite(self.budget_us)):
            raise ValueError(f"budget_us must be a positive number of microseconds, got {budget_us!r}")
        cloud, value = ch.cloud, ch.value
        P, N, S, n = cloud.paths.shape
        self.n_states = n
        self._N, self._P = N, P
        self._delta_s = cloud.delta_s
        self._sample_s = cloud.delta_s / (S - 1)
        self._segment_s = cloud.delta_s / cloud.segments
        self.replan_s = float(ch.replan_s)
        self._k = int(round(self.replan_s / self._sample_s))
        self._segs = min(cloud.segments, int(math.ceil(self.replan_s / self._segment_s - 1e-9)))
        self._controls = cloud.controls
        self._fallback = np.tile(ch.fallback_control, (self._segs, 1))
        self._fallback.setflags(write=False)
        lim = ch.limits
        self.depth_min_m = float(lim.get("depth_min_m", -math.inf))
        self.depth_max_m = float(lim.get("depth_max_m", math.inf))
        self.pitch_max_rad = float(lim.get("pitch_max_rad", math.inf))
        rc = json.loads(value.running_cost_json)
        self._qz = float(rc["state"][0])
        grid = value.grid
        self._grid = grid
        self._interp = SimplexInterpolator(grid, np)
        self._Vp = self._interp.pad(value.V)
        self._v_max = float(value.v_max)
        self.range_m = float(min(-grid.lower[0], grid.upper[0]))
        self.carrot_m = CARROT_FRACTION * self.range_m
        z = cloud.paths[..., 0]                                     # (P, N, S) depth from 0 [m]
        th = np.abs(cloud.paths[..., 1])
        self._I = path_integral(z, self._sample_s)                  # (P, N) ∫dz dt [m s]
        self._dz_min, self._dz_max = z.min(axis=2), z.max(axis=2)   # (P, N) [m]
        self._th_max = th.max(axis=2)                               # (P, N) [rad]
        self._pts = np.ascontiguousarray(np.moveaxis(cloud.points, 2, 1))   # (P, n, N) end states
        self._cost = cloud.cost                                     # (P, N)
        self._pred = cloud.paths[:, :, self._k, :]                  # (P, N, n) state at replan_s
        self._sel = SliceSelector(cloud.slice_lower, cloud.slice_upper, cloud.slice_points,
                                  cloud.selection if P > 1 else "nearest")
        self._vel = tuple(ch.symmetry["velocity_axes"])
        self._blend = P > 1 and self._sel.selection == "interpolate"
        self._q = np.empty((n, N))
        self._nan = np.full(n, np.nan)

    # ------------------------------------------------------------------ helpers
    def _slices(self, s):
        """(weights, slice indices) for the sampled velocities (one slice when nearest)."""
        near, clamped = self._sel.select([s[a] for a in self._vel]) if self._P > 1 else (0, False)
        if self._blend:
            idx = np.asarray(self._sel.index)
            w = self._sel.weights.copy()
            keep = w > 0.0
            return w[keep], idx[keep], clamped
        return np.ones(1), np.array([near]), clamped

    def _fallback_decision(self, status, t0, message):
        return Decision(self._fallback.copy(), self._segment_s, self._nan.copy(), math.inf, -1, status,
                        (time.perf_counter_ns() - t0) / 1e3, 0, message, duration_s=self.replan_s)

    def value(self, state, target_depth_m) -> float:
        """V at ``state`` (z, θ, w, q) for ``target_depth_m`` (NaN when invalid; never raises)."""
        try:
            s, why = parse_vector(state, self.n_states)
            t, why_t = parse_depth(target_depth_m)
            if why is not None or why_t is not None:
                return math.nan
            e = s[0] - t[0]
            if abs(e) > self.range_m:
                return math.nan
            q = np.array([e, *s[1:]], float).reshape(-1, 1)
            return float(self._interp(self._Vp, q)[0])
        except Exception:
            return math.nan

    # ------------------------------------------------------------------ the step
    def step(self, state, target_depth_m) -> Decision:
        """One decision for ``state`` = (z [m, down], θ [rad], w [m/s], q [rad/s]) towards the depth
        ``target_depth_m`` [m]. Never raises (see the module docstring for the rules)."""
        t0 = time.perf_counter_ns()
        try:
            return self._step(t0, state, target_depth_m)
        except Exception as exc:      # the control loop must never see an exception
            try:
                msg = f"{type(exc).__name__}: {exc}"[:300]
            except Exception:
                msg = type(exc).__name__
            return self._fallback_decision(Status.INTERNAL_ERROR, t0, msg)

    def _step(self, t0, state, target_depth_m):
        s, why = parse_vector(state, self.n_states)
        if why is not None:
            return self._fallback_decision(Status.INVALID_STATE, t0, f"state must be {self.n_states} real finite "
                                                                     f"numbers (z, theta, w, q): {why}")
        t, why = parse_depth(target_depth_m)
        if why is not None:
            return self._fallback_decision(Status.INVALID_TARGET, t0, f"target depth must be a real finite number "
                                                                      f"[m]: {why}")
        notes = []
        zt = t[0]
        if zt < self.depth_min_m or zt > self.depth_max_m:
            zc = min(max(zt, self.depth_min_m), self.depth_max_m)
            notes.append(f"target depth {zt:.3g} m outside the band [{self.depth_min_m:g}, {self.depth_max_m:g}] m: "
                         f"{zc:.3g} m used")
            zt = zc
        z0 = s[0]
        e = z0 - zt
        if abs(e) > self.carrot_m:
            e = math.copysign(self.carrot_m, e)
            notes.append(f"carrot: the target depth is {abs(z0 - zt):.3g} m away, {self.carrot_m:.3g} m used")
        w, idx, clamped = self._slices(s)
        if clamped:
            notes.append("pitch/heave/pitch-rate outside the cloud's slice grid: the nearest slice at its edge is used")
        if len(idx) == 1:
            p = int(idx[0])
            pts, cost, I = self._pts[p], self._cost[p], self._I[p]
            dzmin, dzmax, thmax = self._dz_min[p], self._dz_max[p], self._th_max[p]
        else:   # the blend of the corner slices; its constraint bounds are conservative (max/min are convex/concave)
            pts = np.tensordot(w, self._pts[idx], axes=1)
            cost, I = w @ self._cost[idx], w @ self._I[idx]
            dzmin, dzmax, thmax = w @ self._dz_min[idx], w @ self._dz_max[idx], w @ self._th_max[idx]
        q = self._q
        np.copyto(q, pts)
        q[0] += e
        V = self._interp(self._Vp, q)
        J = cost + V + self._qz * (e * e * self._delta_s + 2.0 * e * I)
        viol = (np.maximum(0.0, self.depth_min_m - (z0 + dzmin)) + np.maximum(0.0, (z0 + dzmax) - self.depth_max_m)
                + np.maximum(0.0, thmax - self.pitch_max_rad - 1e-9))
        ok = viol == 0.0
        status = Status.OK
        if ok.any():
            Jm = np.where(ok, J, math.inf)
            i = int(np.argmin(Jm))
            best = float(Jm[i])
        else:
            i = int(np.lexsort((J, viol))[0])
            best = math.inf
            status = Status.ALL_BLOCKED
            notes.append(f"every path leaves the depth band or the pitch limit; flying the least violating "
                         f"({float(viol[i]):.3g})")
        if status is Status.OK and best - float(cost[i]) >= self._v_max:
            return self._fallback_decision(Status.UNREACHABLE, t0, "every admissible point has V = v_max (the "
                                                                   "tables see no way to keep the pitch limit)")
        if len(idx) == 1:
            pr = self._pred[int(idx[0]), i]
        else:
            pr = w @ self._pred[idx, i]
        pred = np.array([z0 + pr[0], *pr[1:]])
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        if elapsed > self.budget_us and status is Status.OK:
            status = Status.BUDGET_EXCEEDED
            notes.insert(0, f"budget {self.budget_us:g} us: step took {elapsed:.0f} us")
        return Decision(self._controls[i][:self._segs], self._segment_s, pred, best, i, status, elapsed, self._N,
                        "; ".join(notes), duration_s=self.replan_s)
