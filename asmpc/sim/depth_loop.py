"""The depth channel in the simulator: the vertical-plane plant, coupled to the horizontal one,
flown by :class:`~asmpc.online.depth.DepthController` on its own decision schedule.

The planners are decoupled (the horizontal controller never sees z or θ; the depth controller
assumes the cruise speed U0); the plant is not:

- the vertical plane is integrated (RK4, the engine's plant sample h) at the horizontal
  plant's actual surge speed u (``LauvDepth.f_at_speed``: z' = w cos θ - u sin θ, fin terms
  ∝ (u / U0)²);
- the horizontal plane's water-relative displacement over the sample is scaled by cos θ
  (the body's forward speed projected on the horizontal; the current's drift is not).

The depth target of leg k is waypoint k's ``depth_m`` (else the previous leg's; the first leg
starts from ``[depth] start``'s z). Each sample logs z, θ, w, q, the stern plane and its
command, and the target depth; :meth:`DepthLoop.summary` gives the figures of the issue's
"Depth change": settling time per target, the largest error after settling (the hold band),
and the largest |θ| and |δs| against their limits.
"""

from __future__ import annotations

import math

import numpy as np

from asmpc.models import make_model

DEPTH_COLUMNS = ("z", "theta", "w", "q")


class DepthLoop:
    """One vehicle's depth channel over a mission (module docstring)."""

    def __init__(self, controller, mission, depths, *, surge_axis: int = 3, seed: int = 0):
        """``depths``: per leg, the waypoint's ``depth_m`` or None (keep the previous leg's)."""
        self.ctl = controller
        ch = controller.channel
        self.model = make_model(ch.model_name, ch.model_parameters)
        self.lo, self.hi = (float(v[0]) for v in self.model.control_bounds())
        self.mission = mission
        z0 = float(mission.start[0])
        self.targets, last = [], z0
        for d in depths:
            last = last if d is None else float(d)
            self.targets.append(last)
        self.surge_axis = surge_axis
        self.band = float(mission.hold_band_m)
        self.sensor_std = np.asarray(getattr(mission, "sensor_std", (0.0,) * 4), float)
        self.rng = np.random.default_rng([int(seed), 12])

    def begin(self) -> None:
        self.x = np.asarray(self.mission.start, float).copy()
        self.t = 0.0
        self.queue: list = []          # [(command, until time)]
        self.u = 0.0                   # the stern plane applied
        self.cmd = 0.0
        self.steps, self.statuses, self.step_us = 0, {}, []
        self.rows = {c: [self.x[i]] for i, c in enumerate(DEPTH_COLUMNS)}
        self.rows.update({"stern": [math.nan], "stern_cmd": [math.nan], "depth_target": [self.targets[0]]})

    def _decide(self, k: int) -> None:
        sample = self.x + self.sensor_std * self.rng.standard_normal(4)
        d = self.ctl.step(sample, self.targets[min(k, len(self.targets) - 1)])
        self.steps += 1
        self.step_us.append(d.elapsed_us)
        self.statuses[d.status.value] = self.statuses.get(d.status.value, 0) + 1
        t, q = self.t, []
        hold = d.hold_s
        for j, u in enumerate(d.controls):
            end = min((j + 1) * d.segment_s, hold)
            if end <= j * d.segment_s + 1e-12:
                break
            q.append((float(u[0]), t + end))
        self.queue = q or [(self.cmd, t + max(hold, 1e-3))]

    def new_leg(self) -> None:
        """A waypoint was reached: the running decision is cut, the next sample decides anew."""
        self.queue = []

    def cos_pitch(self) -> float:
        """cos θ now (the horizontal plant's coupling factor)."""
        return math.cos(float(self.x[1]))

    def advance(self, h: float, k: int, surge_mps: float) -> None:
        """One plant sample of ``h`` s on leg ``k`` at the horizontal plant's surge speed."""
        while self.queue and self.queue[0][1] <= self.t + 1e-9:
            self.queue.pop(0)
        if not self.queue:
            self._decide(k)
        cmd = self.queue[0][0]
        self.cmd = cmd
        u = np.array([min(max(cmd, self.lo), self.hi)])
        self.u = float(u[0])
        f, x = self.model.f_at_speed, self.x
        k1 = f(x, u, surge_mps)
        k2 = f(x + 0.5 * h * k1, u, surge_mps)
        k3 = f(x + 0.5 * h * k2, u, surge_mps)
        k4 = f(x + h * k3, u, surge_mps)
        self.x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        self.t += h
        for i, c in enumerate(DEPTH_COLUMNS):
            self.rows[c].append(self.x[i])
        self.rows["stern"].append(self.u)
        self.rows["stern_cmd"].append(cmd)
        self.rows["depth_target"].append(self.targets[min(k, len(self.targets) - 1)])

    def summary(self, t_log) -> dict:
        """The depth figures of the run (JSON-ready): per target depth (a run of samples with one
        target) the first time within the hold band (``first_in_band_s``) and the largest |z - z_t|
        after it (``max_error_after_settling_m``; ``held``: never out of the band again on any
        leg), the settling time (``settle_s``: from the last sample outside the band on; None when
        the leg ends outside it); the largest |θ| and |δs| with their limits; samples outside the
        depth band."""
        t = np.asarray(t_log, float)
        z = np.asarray(self.rows["z"], float)
        zt = np.asarray(self.rows["depth_target"], float)
        th = np.asarray(self.rows["theta"], float)
        st = np.asarray(self.rows["stern"][1:], float)
        n = min(len(t), len(z))
        t, z, zt, th = t[:n], z[:n], zt[:n], th[:n]
        legs, i0 = [], 0
        for i in range(1, n + 1):
            if i == n or zt[i] != zt[i0]:
                err = np.abs(z[i0:i] - zt[i0])
                inside = np.flatnonzero(err <= self.band)
                j = int(inside[0]) if inside.size else None
                out = np.flatnonzero(err > self.band)
                # settling time: from the last sample outside the band on (None: the leg ends outside it)
                js = None if err[-1] > self.band else (0 if out.size == 0 else int(out[-1]) + 1)
                legs.append({"target_m": float(zt[i0]), "from_m": float(z[i0]), "t_start_s": float(t[i0]),
                             "duration_s": float(t[i - 1] - t[i0]),
                             "first_in_band_s": None if j is None else float(t[i0 + j] - t[i0]),
                             "settle_s": None if js is None else float(t[i0 + js] - t[i0]),
                             "max_error_after_settling_m": None if j is None else float(err[j:].max()),
                             # 10 s after settling: what the channel holds once the approach is over
                             "max_error_late_m": None if j is None or not np.any(t[i0:i] >= t[i0 + j] + 10.0)
                             else float(err[t[i0:i] >= t[i0 + j] + 10.0].max()),
                             "final_error_m": float(err[-1])})
                i0 = i
        lim = self.ctl.pitch_max_rad
        held = [g for g in legs if g["first_in_band_s"] is not None]
        worst = max((g["max_error_after_settling_m"] for g in held), default=None)
        return {
            "hold_band_m": self.band, "targets": legs,
            "held": bool(held) and len(held) == len(legs) and worst is not None and worst <= self.band,
            "max_error_after_settling_m": worst,
            "max_abs_pitch_rad": float(np.abs(th).max()), "pitch_max_rad": float(lim),
            "pitch_limit_exceeded_samples": int(np.sum(np.abs(th) > lim + 1e-9)),
            "max_abs_stern_rad": float(np.abs(st).max()) if st.size else 0.0, "stern_max_rad": float(self.hi),
            "stern_limit_exceeded_samples": int(np.sum(np.abs(st) > self.hi + 1e-12)),
            "depth_band_m": [self.ctl.depth_min_m, self.ctl.depth_max_m],
            "outside_depth_band_samples": int(np.sum((z < self.ctl.depth_min_m) | (z > self.ctl.depth_max_m))),
            "steps": self.steps, "statuses": dict(self.statuses),
            "step_us": {"p50": _q(self.step_us, 50), "p99": _q(self.step_us, 99), "max": _q(self.step_us, 100)},
        }


def _q(a, p):
    return float(np.percentile(a, p)) if len(a) else None
