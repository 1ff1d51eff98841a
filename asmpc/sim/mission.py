"""Fly a scenario in closed loop: sample, decide, apply the control sequence for Δ.

The plant integrates the model's true dynamics with RK4 at ``scenario.sim_dt_s`` (the
running cost is integrated alongside, as an augmented state, exactly as the compiler
does), adds seeded process noise (Brownian, std per sqrt(s)) and gives the controller a
noisy sample (sensor noise) at the start of every Δ. The mission ends when the true state
is within the scenario's tolerances of the target (checked at every simulation sample), or
at the time limit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from asmpc.numerics.integrate import rk4_step
from asmpc.numerics.se2 import wrap_angle


@dataclass
class StepRecord:
    t: float
    sampled_state: np.ndarray
    index: int
    value: float
    predicted_state: np.ndarray
    status: str
    elapsed_us: float


@dataclass
class MissionResult:
    reached: bool
    final_position_error_m: float
    final_heading_error_rad: float
    steps: int
    sim_time_s: float
    realized_cost: float
    predicted_cost: float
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


def _errors(x, target):
    pos = math.hypot(x[0] - target[0], x[1] - target[1])
    head = abs(float(wrap_angle(x[2] - target[2])))
    return pos, head


def run_mission(controller, model, running_cost, scenario, *, max_wall_s: float | None = None) -> MissionResult:
    """Run ``scenario`` (ScenarioConfig) with ``controller`` on ``model``; never raises on
    controller trouble (fallback decisions are applied and counted in ``statuses``).
    ``max_wall_s``: wall-clock guard, checked once per control step; past it the mission stops
    with ``reached`` False and ``stop_reason`` saying why."""
    target = np.asarray(scenario.target, float)
    x = np.asarray(scenario.start, float)
    n = len(x)
    dt = scenario.sim_dt_s
    obstacles = [(o.x, o.y, o.radius) for o in scenario.obstacles]
    compiled = getattr(controller, "compiled_obstacles_world", lambda _t: [])(target)
    all_obstacles = obstacles + list(compiled)      # for collisions and clearance
    rng = np.random.default_rng(scenario.noise.seed if scenario.noise else 0)
    p_std = np.asarray(scenario.noise.process_std) if scenario.noise else np.zeros(n)
    s_std = np.asarray(scenario.noise.sensor_std) if scenario.noise else np.zeros(n)

    def aug(z, u, xp):
        return xp.concatenate([model.f(z[:n], u, None, xp), [running_cost(z[:n], u, xp)]])

    predicted = controller.value(x, target)
    t, cost, collisions, inside = 0.0, 0.0, 0, False
    clearance = math.inf
    rows = {"t": [0.0], **{name: [x[i]] for i, name in enumerate(model.state_names)},
            **{name: [math.nan] for name in model.control_names}, "step": [0]}
    records, step_us, statuses = [], [], {}
    reached = _errors(x, target)[0] <= scenario.position_tolerance_m and \
        _errors(x, target)[1] <= scenario.heading_tolerance_rad
    steps = relaxed_steps = 0
    wall0, stop_reason = time.monotonic(), ""
    while not reached and t < scenario.time_limit_s - 1e-9:
        if max_wall_s is not None and time.monotonic() - wall0 > max_wall_s:
            stop_reason = f"wall-clock limit of {max_wall_s:g} s reached at simulated t = {t:.2f} s"
            break
        sample = x + s_std * rng.standard_normal(n)
        d = controller.step(sample, target, obstacles)
        steps += 1
        step_us.append(d.elapsed_us)
        statuses[d.status.value] = statuses.get(d.status.value, 0) + 1
        records.append(StepRecord(t, sample, d.index, d.value, d.predicted_state, d.status.value, d.elapsed_us))
        relaxed_steps += int(getattr(d, "margin_relaxed", False))
        hold = d.hold_s if hasattr(d, "hold_s") else len(d.controls) * d.segment_s
        for j, u in enumerate(d.controls):
            seg = min(d.segment_s, hold - j * d.segment_s)    # the last segment may be cut (entry, replan)
            if not seg > 1e-12:
                break
            n_sub = max(1, int(round(seg / dt)))
            h = seg / n_sub
            for _ in range(n_sub):
                z = rk4_step(aug, np.concatenate([x, [0.0]]), u, h, np)
                x = z[:n] + p_std * math.sqrt(h) * rng.standard_normal(n)
                cost += z[n]
                t += h
                rows["t"].append(t)
                for i, name in enumerate(model.state_names):
                    rows[name].append(x[i])
                for i, name in enumerate(model.control_names):
                    rows[name].append(u[i])
                rows["step"].append(steps)
                for ox, oy, r in all_obstacles:
                    clearance = min(clearance, math.hypot(x[0] - ox, x[1] - oy) - r)
                now_inside = any(math.hypot(x[0] - ox, x[1] - oy) < r for ox, oy, r in all_obstacles)
                collisions += int(now_inside and not inside)
                inside = now_inside
                pe, he = _errors(x, target)
                if pe <= scenario.position_tolerance_m and he <= scenario.heading_tolerance_rad:
                    reached = True
                    break
                if t >= scenario.time_limit_s - 1e-9:
                    break
            if reached or t >= scenario.time_limit_s - 1e-9:
                break
    pe, he = _errors(x, target)
    us = np.asarray(step_us, float)
    return MissionResult(stop_reason=stop_reason, reached=reached, final_position_error_m=pe, final_heading_error_rad=he, steps=steps,
                         sim_time_s=t, realized_cost=float(cost), predicted_cost=float(predicted),
                         collisions=collisions, min_clearance_m=clearance, step_us=us,
                         budget_us=controller.budget_us, overruns=int(np.sum(us > controller.budget_us)),
                         statuses=statuses, margin_relaxed_steps=relaxed_steps, log={k: np.asarray(v, float) for k, v in rows.items()},
                         records=records)
