"""The result of one vehicle's mission (a dataclass) and its JSON form (``asmpc-run --json``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class StepRecord:
    """One decision: the time, the (noisy) sample given to the controller, the chosen point,
    its value, the predicted state, status, step time, the target given (waypoint or carrot),
    the current estimate given (None: none) and the waypoint index."""
    t: float
    sampled_state: np.ndarray
    index: int
    value: float
    predicted_state: np.ndarray
    status: str
    elapsed_us: float
    target: tuple = ()
    current: tuple | None = None
    waypoint: int = 0


def _f(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _pcts(a, qs=(50, 95)) -> dict:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if not len(a):
        return {**{f"p{q}": None for q in qs}, "max": None}
    return {**{f"p{q}": float(np.percentile(a, q)) for q in qs}, "max": float(a.max())}


@dataclass
class MissionResult:
    reached: bool                           # every waypoint reached (in order)
    final_position_error_m: float           # to the last waypoint reached / being flown to
    final_heading_error_rad: float
    steps: int                              # controller decisions
    sim_time_s: float
    realized_cost: float                    # ∫ running cost along the flown path (actuator values)
    predicted_cost: float                   # Σ over legs of V(state at leg start, waypoint); NaN if unknown
    collisions: int
    min_clearance_m: float
    step_us: np.ndarray
    budget_us: float
    overruns: int
    statuses: dict
    log: dict = field(repr=False)           # column -> array, one row per simulation sample
    records: list = field(repr=False, default_factory=list)
    stop_reason: str = ""                   # why the loop stopped early ("" : reached or time limit)
    margin_relaxed_steps: int = 0           # decisions for which the obstacle margin was dropped
    # waypoints and legs
    n_waypoints: int = 1
    waypoints_reached: int = 0
    waypoints: list = field(default_factory=list)        # resolved (x, y, heading, tol_m, heading_tol_rad)
    leg_starts: list = field(default_factory=list)       # (x, y) where each straight leg begins
    leg_times_s: list = field(default_factory=list)      # per leg: time from its start to reaching it; None
    leg_lengths_m: list = field(default_factory=list)
    nominal_speed_mps: float | None = None
    cross_track_m: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)   # per sample
    carrot_steps: int = 0                   # decisions given a carrot target instead of the waypoint
    current_capped_steps: int = 0           # decisions whose current estimate was capped at Controller.MAX_CURRENT_MPS
    # plant
    samples: int = 0
    saturated_samples: int = 0
    clamped_samples: int = 0
    saturated_by_control: dict = field(default_factory=dict)
    limit_violations: int = 0
    control_lower: list = field(default_factory=list)
    control_upper: list = field(default_factory=list)
    lag_s: list = field(default_factory=list)
    current_kind: str = "none"
    current_estimate: str = "none"
    # controller mode (RAS-MPC: docs/design.md)
    mode: str = "as"
    gamma_m: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)   # γ per RAS step [m]
    corrections: int = 0                    # RAS feasibility-only corrections inside Δ
    observed_current: tuple | None = None   # the drift observer's last estimate (c_x, c_y) [m/s]
    sensor: dict | None = None              # [sensor]: sweeps made, the circles last fitted to contours
    hybrid: dict | None = None              # [sensor] with the automata: asmpc.sim.hybrid.HybridRun.summary()
    #: the plant's model error flown: {parameter: factor} ({} = the nominal model; asmpc.sim.plant)
    plant_parameter_scale: dict = field(default_factory=dict)
    #: the depth channel's figures (asmpc.sim.depth_loop.DepthLoop.summary) and its log columns, or None
    depth: dict | None = None
    depth_log: dict | None = field(default=None, repr=False)

    @property
    def leg_time_ratio(self) -> list:
        """Per leg: time / (length / nominal speed) (None: not reached, or no nominal speed)."""
        v = self.nominal_speed_mps
        out = []
        for t, L in zip(self.leg_times_s, self.leg_lengths_m):
            out.append(t / (L / v) if (t is not None and v and L > 0) else None)
        return out

    def to_json_dict(self) -> dict:
        us = np.asarray(self.step_us, float)
        pct = (lambda q: float(np.percentile(us, q))) if len(us) else (lambda q: None)
        ratios = [r for r in self.leg_time_ratio if r is not None]
        pred = self.predicted_cost
        return {
            "reached": bool(self.reached),
            "waypoints_reached": int(self.waypoints_reached), "n_waypoints": int(self.n_waypoints),
            "final_position_error_m": float(self.final_position_error_m),
            "final_heading_error_rad": float(self.final_heading_error_rad),
            "steps": int(self.steps), "sim_time_s": float(self.sim_time_s),
            "realized_cost": float(self.realized_cost), "predicted_cost": _f(pred),
            "cost_ratio": (self.realized_cost / pred) if (pred and math.isfinite(pred)) else None,
            "collisions": int(self.collisions),
            "min_clearance_m": _f(self.min_clearance_m),
            "step_us": {"p50": pct(50), "p99": pct(99), "max": float(us.max()) if len(us) else None},
            "budget_us": self.budget_us, "overruns": int(self.overruns), "statuses": dict(self.statuses),
            "stop_reason": self.stop_reason or None,
            "margin_relaxed_steps": int(self.margin_relaxed_steps),
            "leg_times_s": [_f(t) for t in self.leg_times_s],
            "leg_lengths_m": [float(L) for L in self.leg_lengths_m],
            "nominal_speed_mps": _f(self.nominal_speed_mps),
            "leg_time_ratio": [_f(r) for r in self.leg_time_ratio],
            "leg_time_ratio_p50": float(np.median(ratios)) if ratios else None,
            "cross_track_m": _pcts(self.cross_track_m, (50, 95)),
            "carrot_steps": int(self.carrot_steps),
            "current_capped_steps": int(self.current_capped_steps),
            "samples": int(self.samples),
            "saturated_samples": int(self.saturated_samples),
            "clamped_samples": int(self.clamped_samples),
            "saturated_by_control": dict(self.saturated_by_control),
            "limit_violations": int(self.limit_violations),
            "actuator_limits": {"lower": list(self.control_lower), "upper": list(self.control_upper),
                                "lag_s": list(self.lag_s)},
            "current": {"kind": self.current_kind, "estimate": self.current_estimate},
            "mode": self.mode,
            "gamma_m": _pcts(self.gamma_m, (50, 95)) if len(self.gamma_m) else None,
            "ras_corrections": int(self.corrections),
            "observed_current_mps": None if self.observed_current is None else [float(v) for v in self.observed_current],
            "sensor": None if self.sensor is None else {
                "sweeps": int(self.sensor["sweeps"]),
                "sensed_circles": [[float(v) for v in c] for c in self.sensor["sensed_circles"]]},
            "plant_parameter_scale": {k: float(v) for k, v in self.plant_parameter_scale.items()},
            # the hybrid architecture (thesis Ch. 6): None without [sensor] automata
            "final_mode": None if self.hybrid is None else self.hybrid["final_mode"],
            "safety_distance_m": None if self.hybrid is None else float(self.hybrid["safety_distance_m"]),
            "transitions": None if self.hybrid is None else list(self.hybrid["transitions"]),
            "clearance_below_safety_distance": None if self.hybrid is None else
            bool(math.isfinite(self.min_clearance_m) and self.min_clearance_m < float(self.hybrid["safety_distance_m"])),
            # the depth channel (docs/depth.md): None without one
            "depth": self.depth,
            "hybrid": None if self.hybrid is None else {
                k: v for k, v in self.hybrid.items()
                if k not in ("final_mode", "safety_distance_m", "transitions", "contours") and not k.startswith("_")},
        }
