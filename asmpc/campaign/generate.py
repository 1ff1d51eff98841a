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
    if spec.placement == "wall":
        return _wall(rng, spec, count, (sx, sy), (nx, ny), margin, tol_p, fixed_rel)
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


def _wall(rng, spec: ObstacleSpec, count: int, start_rel, normal, margin: float, tol_p: float, fixed_rel):
    """The circles of a "wall" (ObstacleSpec): across the start→target line at one fraction of
    ``along``, the first centre at lateral offset ``lateral_m[0]``, neighbours ``gap_m`` apart
    (at least ``min_gap_m``) until a circle reaches ``lateral_m[1]`` (or ``count`` are drawn).
    A circle that would come too near the start, the target or a fixed obstacle is left out
    (its place stays free). Returns
    (circles, places drawn): a wall complete before ``count`` asks for no more."""
    sx, sy = start_rel
    nx, ny = normal
    L = math.hypot(sx, sy)
    ux, uy = (-sx / L, -sy / L) if L > 0 else (1.0, 0.0)     # along the start→target line
    f = _uniform(rng, spec.along)
    px, py = (1 - f) * sx, (1 - f) * sy
    lo, hi = spec.lateral_m
    out, lat, prev_r, places = [], lo, None, 0
    for _ in range(count):
        r = _uniform(rng, spec.radius_m)
        if prev_r is not None:
            lat += prev_r + max(_uniform(rng, spec.gap_m), spec.min_gap_m) + r
        places += 1
        j = float(rng.uniform(-spec.jitter_m, spec.jitter_m)) if spec.jitter_m > 0 else 0.0
        cx, cy = px + lat * nx + j * ux, py + lat * ny + j * uy
        prev_r = r
        if not (math.hypot(cx - sx, cy - sy) < r + margin + spec.clear_m or
                math.hypot(cx, cy) < r + margin + tol_p + spec.clear_m or
                any(math.hypot(cx - ox, cy - oy) < r + orad + spec.min_gap_m for ox, oy, orad in out + fixed_rel)):
            out.append((cx, cy, r))
        if lat + r >= hi:                 # the wall reaches across the lateral range
            break
    return out, places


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


def run_area(base, T, kind):
    """The operating area (x_min, x_max, y_min, y_max) of a run of ``kind`` whose target pose is
    ``T``, or None. The mission's ``[mission] area_m`` is in the world frame of its target; a
    kind with its own target carries it along: each corner, taken relative to the mission's
    target pose, is placed relative to ``T``, and the run's area is the axis-aligned box of the
    four (the same box moved when the headings agree, exact for any multiple of 90°, larger
    otherwise). A transit kind flies without an area (its legs go in every direction)."""
    a = getattr(base, "area", None)
    if a is None or kind.transit is not None:
        return None
    B = tuple(float(v) for v in base.target[:3])
    T = tuple(float(v) for v in T[:3])
    if T == B:
        return tuple(map(float, a))
    c, s = math.cos(B[2]), math.sin(B[2])
    xs, ys = [], []
    for x in (a[0], a[1]):
        for y in (a[2], a[3]):
            dx, dy = x - B[0], y - B[1]
            wx, wy, _ = _compose(T, (c * dx + s * dy, -s * dx + c * dy, 0.0))
            xs.append(wx)
            ys.append(wy)
    return (min(xs), max(xs), min(ys), max(ys))


def _in_area(p, area, tol=1e-9) -> bool:
    return area is None or (area[0] - tol <= p[0] <= area[1] + tol and area[2] - tol <= p[1] <= area[3] + tol)


def make_run(campaign: Campaign, seed: int, index: int, margin: float, info: dict | None = None):
    """The mission (a :class:`asmpc.config.ScenarioConfig`) of run ``index`` with ``seed``, and
    the name of its kind. ``margin``: the controller's obstacle margin [m]: drawn starts are
    redrawn until they are this far from every fixed obstacle (and ``min_distance_m`` from the
    target), random obstacles keep start and target clear of it. Raises
    :class:`CampaignError` when 1000 draws find no such start. ``info``, if given, receives
    ``obstacles_requested`` / ``obstacles_placed`` (random ones that could not be placed are
    left out), and for a kind with ``model_error`` e: ``model_error`` and ``model_error_seed``.

    A kind's ``model_error`` sets the run's ``plant.model_error`` = e and draws
    ``plant.model_error_seed`` (the last draw of the run but the sensor seed); the plant turns
    them into factors on its model's perturbable parameters
    (:func:`asmpc.models.perturb.draw_parameter_scale`: each uniform in [1 - e, 1 + e], a draw that leaves the model invalid redrawn whole from
    the next attempt, at most 100 times), times the mission's own ``plant.parameter_scale``.
    The factors are a function of the run's scenario: ``--run-index`` replays them and reports
    them as ``plant_parameter_scale``; :func:`run_parameter_scale` gives them for a model.

    The hybrid architecture: the mission's ``[sensor]`` table reaches every run, with its
    ``seed`` replaced by one drawn from the run's generator (after every other draw, model
    error included, and only when the mission has a sensor: a campaign's other draws are the
    same with and without one), so runs see different noise and dropouts; ``info`` then gets
    ``sensor_seed``. The operating area is :func:`run_area`'s; a start outside it raises
    :class:`CampaignError` (:func:`campaign_problems` finds it before flying)."""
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
        start = _compose(T, rel) + tuple(base.start[3:])     # AUVs: velocity axes from the mission
    else:
        start = tuple(base.start)
    area = run_area(base, T, kind)
    if not _in_area(start, area):
        raise CampaignError(campaign.source, f"campaign.kind[{ki}].start" if kind.start_ranges is not None else
                            f"campaign.kind[{ki}].starts" if kind.starts is not None else "mission.start",
                            f"the start ({start[0]:.6g}, {start[1]:.6g}) is outside the operating area "
                            f"{list(area)} (mission.area_m)")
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
        # drawn last (but the sensor seed), so that a kind's other draws do not change with its
        # model error: the plant draws each perturbable parameter's factor in [1 - e, 1 + e]
        # from this seed (asmpc.sim.plant.plant_parameter_scale; the model is the plant's, not known here)
        err_seed = int(rng.integers(2 ** 31))
        extra["plant"] = dataclasses.replace(base.plant, model_error=float(kind.model_error),
                                             model_error_seed=err_seed)
        if info is not None:
            info["model_error"] = float(kind.model_error)
            info["model_error_seed"] = err_seed
    sensor = getattr(base, "sensor", None)
    if sensor is not None:
        # drawn after everything else (model error included): the other draws do not depend on it
        sensor = dict(sensor, seed=int(rng.integers(2 ** 31)))
        extra["sensor"] = sensor
        if info is not None:
            info["sensor_seed"] = sensor["seed"]
    if hasattr(base, "area"):
        extra["area"] = area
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
        if dt <= o.radius:
            out.append(f"obstacles[{i}]: it covers the target (centre {dt:.2f} m from it, radius {o.radius} m)")
        elif dt <= o.radius + target_tolerance_m:
            out.append(f"obstacles[{i}]: its edge is {dt - o.radius:.2f} m from the target, within the target's "
                       f"position tolerance ({target_tolerance_m} m): the target set is partly inside it")
    return out


def campaign_problems(campaign: Campaign, grid, margin: float) -> list:
    """What no run of ``campaign`` could fly, found before flying: (key, reason) pairs for
    start ranges or start poses outside the value grid (target frame, axes x and y), the
    mission's start outside it or inside a fixed obstacle's margin (kinds without their own
    start), fixed obstacles over a kind's target, and a kind's ``model_error`` outside [0, 1)
    (the reader refuses it in a file; this catches kinds built in Python). A kind with
    ``carrot`` may start beyond the grid (the engine gives the vehicle a carrot on the leg);
    every start must lie in the run's operating area (:func:`run_area`) when there is one."""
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
        far = bool(getattr(kind, "carrot", False))   # starts beyond the grid: flown by carrot
        area = run_area(base, T, kind)
        if kind.start_ranges is not None:
            (x0, x1), (y0, y1) = kind.start_ranges[0], kind.start_ranges[1]
            if not far and (outside(x0, y0) or outside(x1, y1)):
                out.append((f"{key}.start", f"start ranges x {[x0, x1]}, y {[y0, y1]} (target frame) leave the "
                            f"tables' grid [{lo[0]}, {hi[0]}] x [{lo[1]}, {hi[1]}] (kind.carrot = true flies "
                            "far starts by carrot)"))
            bad = [(x, y) for x in (x0, x1) for y in (y0, y1) if not _in_area(_compose(T, (x, y, 0.0)), area)]
            if bad:
                out.append((f"{key}.start", f"start ranges x {[x0, x1]}, y {[y0, y1]} (target frame) leave the "
                            f"operating area {list(area)} (mission.area_m)"))
        elif kind.starts is not None:
            for i, p in enumerate(kind.starts):
                if not far and outside(p[0], p[1]):
                    out.append((f"{key}.starts[{i}]", f"start {list(p)} (target frame) is outside the tables' grid "
                                f"[{lo[0]}, {hi[0]}] x [{lo[1]}, {hi[1]}]"))
                if not _in_area(_compose(T, (p[0], p[1], 0.0)), area):
                    out.append((f"{key}.starts[{i}]", f"start {list(p)} (target frame) is outside the operating "
                                f"area {list(area)} (mission.area_m)"))
        else:
            c, s = math.cos(T[2]), math.sin(T[2])
            dx, dy = base.start[0] - T[0], base.start[1] - T[1]
            if not far and outside(c * dx + s * dy, -s * dx + c * dy):
                out.append(("mission.start", f"the start is outside the tables' grid relative to the target of {key}"))
            if not _in_area(base.start, area):
                out.append(("mission.start", f"the start is outside the operating area {list(area)} of {key} "
                            "(mission.area_m, moved with the kind's target)"))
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
