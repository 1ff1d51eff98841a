"""Run i of a campaign: a complete mission drawn from ``default_rng([seed, i])`` alone."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from asmpc.config import NoiseConfig, Obstacle
from asmpc.campaign.spec import Campaign, CurrentSpec, ObstacleSpec, TransitSpec


def _compose(T, rel):
    """World pose of ``rel`` given in the frame of the world pose ``T``."""
    c, s = math.cos(T[2]), math.sin(T[2])
    th = (T[2] + rel[2] + math.pi) % (2 * math.pi) - math.pi
    return (T[0] + c * rel[0] - s * rel[1], T[1] + s * rel[0] + c * rel[1], th)


def _uniform(rng, lo_hi):
    lo, hi = lo_hi
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def _obstacles(rng, spec: ObstacleSpec, start_rel, margin: float, tol_p: float, fixed_rel):
    """Random circles in the target frame that keep start and target clear (by the margin plus
    ``clear_m``) and keep ``min_gap_m`` between each other; a circle that cannot be placed in
    200 tries is left out. Returns (circles, how many were drawn for)."""
    count = int(rng.integers(spec.count[0], spec.count[1] + 1))
    if count == 0:
        return [], 0
    sx, sy = start_rel[0], start_rel[1]
    L = math.hypot(sx, sy)
    nx, ny = (-sy / L, sx / L) if L > 0 else (0.0, 1.0)
    out = []
    for _ in range(count):
        for _try in range(200):
            r = _uniform(rng, spec.radius_m)
            if spec.placement == "line":
                f = _uniform(rng, spec.along)
                lat = _uniform(rng, spec.lateral_m)
                cx, cy = (1 - f) * sx + lat * nx, (1 - f) * sy + lat * ny
            else:
                m = spec.box_margin_m
                cx = float(rng.uniform(min(sx, 0.0) - m, max(sx, 0.0) + m))
                cy = float(rng.uniform(min(sy, 0.0) - m, max(sy, 0.0) + m))
            if math.hypot(cx - sx, cy - sy) < r + margin + spec.clear_m:
                continue
            if math.hypot(cx, cy) < r + margin + tol_p + spec.clear_m:
                continue
            if any(math.hypot(cx - ox, cy - oy) < r + orad + spec.min_gap_m for ox, oy, orad in out + fixed_rel):
                continue
            out.append((cx, cy, r))
            break
    return out, count


class CampaignError(ValueError):
    """A run of a campaign cannot be generated as specified (``key`` names the campaign key)."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


def _clear(p, obstacles, margin):
    return all(math.hypot(p[0] - ox, p[1] - oy) >= r + margin for ox, oy, r in obstacles)


def _transit(rng, spec: TransitSpec, base_start):
    """(start state, waypoints) of a random transit from the world origin."""
    from asmpc.config import Waypoint
    n_wp = int(rng.integers(spec.waypoints[0], spec.waypoints[1] + 1))
    heading = float(rng.uniform(-math.pi, math.pi))
    x = y = 0.0
    wps = []
    for k in range(n_wp):
        if k:
            heading += _uniform(rng, spec.turn_rad)
        L = _uniform(rng, spec.leg_m)
        x, y = x + L * math.cos(heading), y + L * math.sin(heading)
        wps.append(Waypoint(float(x), float(y), float(spec.tolerance_m)))
    h0 = math.atan2(wps[0].y, wps[0].x) + _uniform(rng, spec.start_heading_rad)
    start = list(base_start)
    start[0], start[1], start[2] = 0.0, 0.0, (h0 + math.pi) % (2 * math.pi) - math.pi
    if spec.start_speed_mps is not None and len(start) > 3:
        start[3] = _uniform(rng, spec.start_speed_mps)
    return tuple(float(v) for v in start), tuple(wps)


def _current(rng, spec: CurrentSpec, base_current):
    """The run's current: the mission's [current] parameters with a drawn mean speed and direction."""
    from asmpc.config import CurrentConfig
    cur = base_current if base_current is not None else CurrentConfig()
    v = _uniform(rng, spec.speed_mps)
    d = _uniform(rng, spec.direction_rad)
    return dataclasses.replace(cur, kind=spec.kind, speed_mps=v, direction_rad=d,
                               speed_min_mps=max(0.0, v - spec.speed_band_mps), speed_max_mps=v + spec.speed_band_mps,
                               direction_min_rad=d - spec.direction_band_rad, direction_max_rad=d + spec.direction_band_rad,
                               seed=int(rng.integers(2 ** 31)))


def make_run(campaign: Campaign, seed: int, index: int, margin: float, info: dict | None = None):
    """The mission (a :class:`asmpc.config.ScenarioConfig`) of run ``index`` with ``seed``, and
    the name of its kind. ``margin``: the controller's obstacle margin [m]: drawn starts are
    redrawn until they are this far from every fixed obstacle (and ``min_distance_m`` from the
    target), random obstacles keep start and target clear of it. Raises
    :class:`CampaignError` when 1000 draws find no such start. ``info``, if given, receives
    ``obstacles_requested`` / ``obstacles_placed`` (random ones that could not be placed are
    left out), and for a kind with ``model_error`` e: ``model_error`` and ``model_error_seed``.

    A kind's ``model_error`` sets the run's ``plant.model_error`` = e and draws
    ``plant.model_error_seed`` (the last draw of the run); the plant turns them into factors
    on its model's perturbable parameters (:func:`asmpc.models.perturb.draw_parameter_scale`:
    each uniform in [1 - e, 1 + e], a draw that leaves the model invalid redrawn whole from
    the next attempt, at most 100 times), times the mission's own ``plant.parameter_scale``.
    The factors are a function of the run's scenario: ``--run-index`` replays them and reports
    them as ``plant_parameter_scale``; :func:`run_parameter_scale` gives them for a model."""
    base = campaign.base
    ki = campaign.cycle[index % len(campaign.cycle)]
    kind = campaign.kinds[ki]
    rng = np.random.default_rng([int(seed), int(index)])
    T = tuple(kind.target) if kind.target is not None else tuple(base.target)
    c, s = math.cos(T[2]), math.sin(T[2])
    fixed = kind.fixed_obstacles if kind.fixed_obstacles is not None else tuple((o.x, o.y, o.radius) for o in base.obstacles)
    fixed_rel = [(c * (ox - T[0]) + s * (oy - T[1]), -s * (ox - T[0]) + c * (oy - T[1]), r) for ox, oy, r in fixed]
    if kind.start_ranges is not None or kind.starts is not None:
        for _try in range(1000):
            if kind.start_ranges is not None:
                rel = tuple(_uniform(rng, r) for r in kind.start_ranges)
            else:
                rel = kind.starts[int(rng.integers(len(kind.starts)))]
            if math.hypot(rel[0], rel[1]) >= kind.min_distance_m and _clear(rel, fixed_rel, margin):
                break
        else:
            key = f"campaign.kind[{ki}].{'start' if kind.start_ranges is not None else 'starts'}"
            raise CampaignError(campaign.source, key, f"1000 draws found no start at least {kind.min_distance_m} m "
                                f"from the target and {margin} m (the obstacle margin) clear of the fixed obstacles")
        start = _compose(T, rel)
    else:
        start = tuple(base.start)
    # the start in the target frame (for obstacle placement)
    dx, dy = start[0] - T[0], start[1] - T[1]
    start_rel = (c * dx + s * dy, -s * dx + c * dy)
    obstacles = list(fixed)
    requested = 0
    if kind.obstacles is not None:
        placed, requested = _obstacles(rng, kind.obstacles, start_rel, margin, base.position_tolerance_m, fixed_rel)
        for cx, cy, r in placed:
            wx, wy, _ = _compose(T, (cx, cy, 0.0))
            obstacles.append((wx, wy, r))
    if kind.noise is not None:
        noise = NoiseConfig(kind.noise[0], kind.noise[1], int(rng.integers(2 ** 31)))
    elif base.noise is not None:
        noise = NoiseConfig(base.noise.process_std, base.noise.sensor_std, int(rng.integers(2 ** 31)))
    else:
        noise = None
    extra = {}
    if kind.transit is not None:
        start, wps = _transit(rng, kind.transit, base.start)
        last = wps[-1]
        T = (last.x, last.y, 0.0)
        extra["waypoints"] = wps
    if kind.current is not None:
        extra["current"] = _current(rng, kind.current, getattr(base, "current", None))
    if kind.model_error is not None:
        # drawn last, so that a kind's other draws do not change with its model error: the
        # plant draws each perturbable parameter's factor in [1 - e, 1 + e] from this seed
        # (asmpc.sim.plant.plant_parameter_scale; the model is the plant's, not known here)
        err_seed = int(rng.integers(2 ** 31))
        extra["plant"] = dataclasses.replace(base.plant, model_error=float(kind.model_error),
                                             model_error_seed=err_seed)
        if info is not None:
            info["model_error"] = float(kind.model_error)
            info["model_error_seed"] = err_seed
    sc = dataclasses.replace(
        base, start=tuple(map(float, start)), target=tuple(map(float, T)),
        obstacles=tuple(Obstacle(float(x), float(y), float(r)) for x, y, r in obstacles), noise=noise,
        time_limit_s=float(kind.time_limit_s if kind.time_limit_s is not None else base.time_limit_s),
        name=f"{campaign.name}[{index}] {kind.name}", **extra)
    if info is not None:
        info["obstacles_requested"] = requested
        info["obstacles_placed"] = len(obstacles) - len(fixed)
    return sc, kind.name


def run_parameter_scale(sc, model) -> dict:
    """{parameter: factor} the plant of ``model`` flies in the run scenario ``sc`` ({} = nominal)."""
    from asmpc.sim.plant import plant_parameter_scale
    return plant_parameter_scale(model, getattr(sc, "plant", None))


def mission_problems(sc, margin: float, target_tolerance_m: float) -> list:
    """Why a mission cannot be flown as given (empty if it can): a start inside an obstacle or
    its clearance margin, or an obstacle over the target position (within its radius plus the
    target's position tolerance)."""
    out = []
    for i, o in enumerate(sc.obstacles):
        d = math.hypot(sc.start[0] - o.x, sc.start[1] - o.y)
        if d < o.radius + margin:
            out.append(f"obstacles[{i}]: the start is {d - o.radius:.2f} m from its surface, inside the "
                       f"clearance margin ({margin} m)" if d >= o.radius else
                       f"obstacles[{i}]: the start is inside the obstacle")
        dt = math.hypot(sc.target[0] - o.x, sc.target[1] - o.y)
        if dt <= o.radius + target_tolerance_m:
            out.append(f"obstacles[{i}]: it covers the target (centre {dt:.2f} m from it, radius {o.radius} m)")
    return out


def campaign_problems(campaign: Campaign, grid, margin: float) -> list:
    """What no run of ``campaign`` could fly, found before flying: (key, reason) pairs for
    start ranges or start poses outside the value grid (target frame, axes x and y), the
    mission's start outside it or inside a fixed obstacle's margin (kinds without their own
    start), fixed obstacles over a kind's target, and a kind's ``model_error`` outside [0, 1)
    (the reader refuses it in a file; this catches kinds built in Python)."""
    out = []
    lo, hi = grid.lower, grid.upper
    base = campaign.base
    tol = base.position_tolerance_m

    def outside(x, y):
        return not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1])
    for ki, kind in enumerate(campaign.kinds):
        key = f"campaign.kind[{ki}]"
        e = getattr(kind, "model_error", None)
        if e is not None and not (isinstance(e, (int, float)) and not isinstance(e, bool) and 0 <= e < 1):
            out.append((f"{key}.model_error", f"model_error = {e!r}: expected a number e >= 0 and < 1 (factors "
                        "uniform in [1 - e, 1 + e])"))
        if kind.transit is not None:
            continue           # transits draw their own waypoints; far ones are flown by carrot
        T = tuple(kind.target) if kind.target is not None else tuple(base.target)
        fixed = kind.fixed_obstacles if kind.fixed_obstacles is not None else tuple(
            (o.x, o.y, o.radius) for o in base.obstacles)
        if kind.start_ranges is not None:
            (x0, x1), (y0, y1) = kind.start_ranges[0], kind.start_ranges[1]
            if outside(x0, y0) or outside(x1, y1):
                out.append((f"{key}.start", f"start ranges x {[x0, x1]}, y {[y0, y1]} (target frame) leave the "
                            f"tables' grid [{lo[0]}, {hi[0]}] x [{lo[1]}, {hi[1]}]"))
        elif kind.starts is not None:
            for i, p in enumerate(kind.starts):
                if outside(p[0], p[1]):
                    out.append((f"{key}.starts[{i}]", f"start {list(p)} (target frame) is outside the tables' grid "
                                f"[{lo[0]}, {hi[0]}] x [{lo[1]}, {hi[1]}]"))
        else:
            c, s = math.cos(T[2]), math.sin(T[2])
            dx, dy = base.start[0] - T[0], base.start[1] - T[1]
            if outside(c * dx + s * dy, -s * dx + c * dy):
                out.append(("mission.start", f"the start is outside the tables' grid relative to the target of {key}"))
            for i, (ox, oy, r) in enumerate(fixed):
                d = math.hypot(base.start[0] - ox, base.start[1] - oy)
                if d < r + margin:
                    out.append((f"{key}.obstacles[{i}]" if kind.fixed_obstacles is not None else f"obstacles[{i}]",
                                f"the start is {'inside the obstacle' if d < r else 'inside its clearance margin'}"
                                f" ({margin} m)"))
        for i, (ox, oy, r) in enumerate(fixed):
            if math.hypot(T[0] - ox, T[1] - oy) <= r + tol:
                out.append((f"{key}.obstacles[{i}]" if kind.fixed_obstacles is not None else f"obstacles[{i}]",
                            f"the obstacle covers the target of {key}"))
    return out
