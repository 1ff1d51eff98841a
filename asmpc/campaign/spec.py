"""A mission campaign: seeded random variants of a mission (the ``[campaign]`` table).

A campaign file is a mission file (``[mission]``, optional ``[[obstacles]]`` and ``[noise]``)
with a ``[campaign]`` table of *kinds*; run i of a campaign with seed K is generated from
``numpy.random.default_rng([K, i])`` alone, so any run can be replayed by itself
(``asmpc-run ... --run-index i``) and a pool or a dask cluster gives the same runs.
Kinds are assigned to runs cyclically, each repeated ``weight`` times in the cycle
(deterministic and balanced). Keys: docs/config.md, "Campaigns".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from asmpc.config import MAX_WORLD_M, ConfigError, _parse_toml, _Reader, load_scenario_config

Range = tuple  # (lo, hi); lo == hi fixes the value


@dataclass(frozen=True)
class ObstacleSpec:
    """Random obstacles of a kind. ``placement`` "line": centres on the straight start→target
    line at a fraction in ``along`` with a lateral offset in ``lateral_m``; "random": uniform
    in the box around start and target widened by ``box_margin_m``; "wall": a row of circles
    across the start→target line at a fraction in ``along`` (one draw per run), side by side
    from lateral offset ``lateral_m[0]`` (the first centre) until a circle reaches
    ``lateral_m[1]`` or ``count`` circles are drawn, the free space between neighbours drawn
    from ``gap_m`` (at least ``min_gap_m``), each centre moved along the line by up to
    ± ``jitter_m``."""
    count: Range = (0, 0)
    radius_m: Range = (0.5, 0.5)
    placement: str = "line"
    along: Range = (0.25, 0.75)
    lateral_m: Range = (-0.5, 0.5)
    box_margin_m: float = 2.0
    min_gap_m: float = 1.0       # free space kept between two obstacles [m]
    clear_m: float = 0.5         # extra clearance of start and target beyond the margin [m]
    gap_m: Range = (1.0, 1.0)    # "wall": free space between neighbours [m]
    jitter_m: float = 0.0        # "wall": offset of each centre along the start→target line [m]


@dataclass(frozen=True)
class TransitSpec:
    """Random waypoint transits of a kind: ``waypoints`` legs in all, each ``leg_m`` long,
    turning by ``turn_rad`` from the previous leg (the first leg's direction is uniform in
    [-π, π)), each waypoint with ``tolerance_m``; the vehicle starts at the world origin
    heading along the first leg plus ``start_heading_rad``, its other state values from the
    mission's ``start`` (velocity axes: ``start_speed_mps`` for the surge speed axis 3 when given)."""
    waypoints: Range = (4, 4)
    leg_m: Range = (40.0, 40.0)
    turn_rad: Range = (-1.57, 1.57)
    tolerance_m: float = 3.0
    start_heading_rad: Range = (0.0, 0.0)
    start_speed_mps: Range | None = None


@dataclass(frozen=True)
class CurrentSpec:
    """Random currents of a kind: mean speed in ``speed_mps`` and direction in
    ``direction_rad`` (world frame, the direction the water flows to) drawn per run; the
    Gauss–Markov parameters (``mu_per_s``, ``sigma``, ...) come from the mission's
    ``[current]`` table, and the speed (direction) is clamped to the drawn mean ± ``speed_band_mps``
    (± ``direction_band_rad``)."""
    speed_mps: Range = (0.0, 0.0)
    direction_rad: Range = (-math.pi, math.pi)
    kind: str = "gauss_markov"
    speed_band_mps: float = 0.05
    direction_band_rad: float = 0.3


@dataclass(frozen=True)
class Kind:
    name: str
    weight: int = 1
    target: tuple | None = None             # world target pose; None: the mission's
    start_ranges: tuple | None = None       # ((lo, hi) x, y, heading) in the target frame
    starts: tuple | None = None             # or start poses in the target frame, one picked per run
    min_distance_m: float = 0.0
    obstacles: ObstacleSpec | None = None   # random obstacles (target frame)
    fixed_obstacles: tuple | None = None    # ((x, y, r), ...) in the world frame; None: the mission's
    noise: tuple | None = None              # (process_std, sensor_std); None: the mission's
    time_limit_s: float | None = None
    transit: TransitSpec | None = None      # random waypoint transits (replaces start/target)
    current: CurrentSpec | None = None      # random currents
    #: e in [0, 1): the plant's model error, every perturbable model parameter scaled by a factor
    #: uniform in [1 - e, 1 + e] per run (asmpc.models.perturb); None: the mission's [plant]
    model_error: float | None = None
    #: starts may lie beyond the tables' value grid: the engine flies a carrot on the leg until
    #: the target is within the grid's range (campaign_problems otherwise refuses such starts)
    carrot: bool = False


@dataclass(frozen=True)
class Campaign:
    source: str
    name: str
    base: object                   # asmpc.config.ScenarioConfig: tolerances, sim step, defaults
    kinds: tuple
    runs: int = 100
    seed: int = 0
    cycle: tuple = field(default=(), repr=False)    # kind index per position in the cycle


def _range(r: _Reader, name, default, low=None, bound=MAX_WORLD_M):
    v = r.get(name, default)
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v]
    if (not isinstance(v, list) or len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                       or abs(x) > bound or not math.isfinite(x) for x in v)
            or v[0] > v[1]):
        raise r.error(name, v, f"a number or a range [lo, hi] with lo <= hi, each within ±{bound:g}")
    if low is not None and v[0] < low:
        raise r.error(name, v, f"values >= {low}")
    return float(v[0]), float(v[1])


def _obstacle_spec(r: _Reader) -> ObstacleSpec:
    count = _range(r, "count", [0, 0], low=0)
    if count[0] != int(count[0]) or count[1] != int(count[1]) or count[1] > 200:
        raise r.error("count", list(count), "whole numbers in [0, 200]")
    spec = ObstacleSpec(
        count=(int(count[0]), int(count[1])),
        radius_m=_range(r, "radius_m", [0.5, 0.5], low=0.0),
        placement=r.string("placement", "line", choices=("line", "random", "wall")),
        along=_range(r, "along", [0.25, 0.75], low=0.0),
        lateral_m=_range(r, "lateral_m", [-0.5, 0.5]),
        box_margin_m=float(r.number("box_margin_m", 2.0, low=0)),
        min_gap_m=float(r.number("min_gap_m", 1.0, low=0)),
        clear_m=float(r.number("clear_m", 0.5, low=0)),
        gap_m=_range(r, "gap_m", [1.0, 1.0], low=0.0),
        jitter_m=float(r.number("jitter_m", 0.0, low=0, high=MAX_WORLD_M)))
    if spec.radius_m[0] <= 0:
        raise r.error("radius_m", list(spec.radius_m), "radii > 0")
    if spec.along[1] > 1:
        raise r.error("along", list(spec.along), "fractions of the start→target line in [0, 1]")
    r.check_unknown()
    return spec


def _transit_spec(r: _Reader) -> TransitSpec:
    wp = _range(r, "waypoints", [4, 4], low=1)
    if wp[0] != int(wp[0]) or wp[1] != int(wp[1]) or wp[1] > 1000:
        raise r.error("waypoints", list(wp), "whole numbers in [1, 1000]")
    leg = _range(r, "leg_m", [40.0, 40.0], low=0.0)
    if leg[0] <= 0:
        raise r.error("leg_m", list(leg), "leg lengths > 0 m")
    speed = r.get("start_speed_mps", None)
    spec = TransitSpec(
        waypoints=(int(wp[0]), int(wp[1])), leg_m=leg,
        turn_rad=_range(r, "turn_rad", [-1.57, 1.57], bound=math.pi),
        tolerance_m=float(r.number("tolerance_m", 3.0, low=0, low_open=True, high=MAX_WORLD_M, unit="m")),
        start_heading_rad=_range(r, "start_heading_rad", [0.0, 0.0], bound=math.pi),
        start_speed_mps=None if speed is None else _range(r, "start_speed_mps", None, low=0.0, bound=50.0))
    r.check_unknown()
    return spec


def _current_spec(r: _Reader) -> CurrentSpec:
    spec = CurrentSpec(
        speed_mps=_range(r, "speed_mps", [0.0, 0.0], low=0.0, bound=20.0),
        direction_rad=_range(r, "direction_rad", [-math.pi, math.pi], bound=2 * math.pi),
        kind=r.string("kind", "gauss_markov", choices=("constant", "gauss_markov")),
        speed_band_mps=float(r.number("speed_band_mps", 0.05, low=0, high=20.0, unit="m/s")),
        direction_band_rad=float(r.number("direction_band_rad", 0.3, low=0, high=2 * math.pi, unit="rad")))
    r.check_unknown()
    return spec


def _pose_list(r: _Reader, name, n):
    v = r.get(name)
    if not isinstance(v, list) or not v:
        raise r.error(name, v, f"a non-empty list of poses [x, y, heading]")
    out = []
    for i, p in enumerate(v):
        if (not isinstance(p, list) or len(p) != n or
                any(isinstance(x, bool) or not isinstance(x, (int, float)) or abs(x) > MAX_WORLD_M
                    or not math.isfinite(x) for x in p)):
            raise ConfigError(r.source, r.key(f"{name}[{i}]"), p, f"a pose of {n} finite numbers within ±{MAX_WORLD_M:g}")
        out.append(tuple(map(float, p)))
    return tuple(out)


def _kind(r: _Reader, index: int, n: int) -> Kind:
    name = r.string("name", f"kind{index}")
    weight = int(r.number("weight", 1, integer=True, low=1, high=1000))
    target = r.get("target", None)
    if target is not None:
        # a pose (x, y, heading), or n numbers as mission.target accepts (only the pose is used)
        target = tuple(map(float, r.vector("target", 3 if isinstance(target, list) and len(target) == 3 else n)))[:3] \
            if n != 3 else tuple(map(float, r.vector("target", n)))
        if any(abs(x) > MAX_WORLD_M for x in target):
            raise r.error("target", list(target), f"a pose within ±{MAX_WORLD_M:g} m")
    ranges = starts = None
    if "start" in r.data and "starts" in r.data:
        raise r.error("starts", r.data["starts"], "either start (ranges) or starts (a pose list), not both")
    if "start" in r.data:
        st = r.table("start")
        ranges = (_range(st, "x", 0.0), _range(st, "y", 0.0), _range(st, "heading", 0.0))
        st.check_unknown()
    elif "starts" in r.data:
        starts = _pose_list(r, "starts", n)
    obstacles = fixed = None
    raw = r.get("obstacles", None)
    if isinstance(raw, dict):
        obstacles = _obstacle_spec(r.table("obstacles"))
    elif isinstance(raw, list):
        fixed = []
        for i, o in enumerate(raw):
            if not isinstance(o, dict):
                raise ConfigError(r.source, r.key(f"obstacles[{i}]"), o, "a table {center = [x, y], radius = r}")
            orr = _Reader(o, r.source, r.key(f"obstacles[{i}]."))
            c = orr.vector("center", 2)
            rad = orr.number("radius", low=0, low_open=True)
            orr.check_unknown()
            fixed.append((float(c[0]), float(c[1]), float(rad)))
        fixed = tuple(fixed)
    elif raw is not None:
        raise r.error("obstacles", raw, "a table of random obstacles {count, radius_m, placement, ...} "
                      "or a list of fixed ones [{center, radius}, ...]")
    noise = None
    if "noise" in r.data:
        nz = r.table("noise")
        noise = (tuple(map(float, nz.vector("process_std", n, [0.0] * n, low=0))),
                 tuple(map(float, nz.vector("sensor_std", n, [0.0] * n, low=0))))
        nz.check_unknown()
    limit = r.get("time_limit_s", None)
    if limit is not None:
        limit = float(r.number("time_limit_s", low=0, low_open=True, high=1e5))
    min_d = float(r.number("min_distance_m", 0.0, low=0, high=MAX_WORLD_M))
    if min_d > 0:
        if ranges is not None:
            far = max(math.hypot(x, y) for x in ranges[0] for y in ranges[1])
            if far < min_d:
                raise r.error("min_distance_m", min_d, f"a distance some start of the ranges can keep (the "
                              f"farthest corner is {far:.3g} m from the target)")
        elif starts is not None:
            starts = tuple(p for p in starts if math.hypot(p[0], p[1]) >= min_d)
            if not starts:
                raise r.error("min_distance_m", min_d, "a distance some pose of kind.starts keeps from the target")
        else:
            raise r.error("min_distance_m", min_d, "no value: it filters drawn starts, and this kind has no "
                          "start ranges or starts")
    transit = _transit_spec(r.table("transit")) if "transit" in r.data else None
    if transit is not None and (ranges is not None or starts is not None or target is not None):
        raise r.error("transit", r.data["transit"], "a transit kind draws its own start and waypoints: "
                      "no start, starts or target with it")
    current = _current_spec(r.table("current")) if "current" in r.data else None
    error = r.get("model_error", None)
    if error is not None:
        if isinstance(error, bool) or not isinstance(error, (int, float)) or not math.isfinite(error) \
                or not 0 <= error < 1:
            raise r.error("model_error", error, "a number e >= 0 and < 1 (each perturbable model parameter of the "
                          "plant scaled by a factor uniform in [1 - e, 1 + e])")
        error = float(error)
    carrot = bool(r.boolean("carrot", False))
    kind = Kind(name, weight, target, ranges, starts, min_d, obstacles, fixed, noise, limit, transit, current,
                error, carrot)
    r.check_unknown()
    return kind


def load_campaign(path, n_states: int = 3, text: str | None = None, **scenario_kw) -> Campaign:
    """Read a campaign file; raises :class:`~asmpc.config.ConfigError` naming file and key.
    A mission file without ``[campaign]`` is a campaign of one kind: the mission itself (its
    runs differ by their noise seeds only). ``scenario_kw`` go to
    :func:`~asmpc.config.load_scenario_config` (e.g. ``segment_s``)."""
    base = load_scenario_config(path, n_states, text, **scenario_kw)
    source, _text, data = _parse_toml(path, text)
    r = _Reader(data, source)
    if "campaign" not in data:
        return Campaign(source, base.name, base, (Kind(base.name),), 1, 0, (0,))
    c = r.table("campaign")
    name = c.string("name", Path(source).stem)
    runs = int(c.number("runs", 100, integer=True, low=1, high=10_000_000))
    seed = int(c.number("seed", 0, integer=True, low=0))
    raw = c.get("kind", None)
    if raw is None:
        kinds = (Kind(base.name),)
    else:
        if not isinstance(raw, list) or not raw or not all(isinstance(k, dict) for k in raw):
            raise c.error("kind", raw, "an array of tables [[campaign.kind]]")
        kinds = tuple(_kind(_Reader(k, source, c.key(f"kind[{i}].")), i, n_states) for i, k in enumerate(raw))
        names = [k.name for k in kinds]
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise c.error("kind", dup, "distinct kind names")
    c.check_unknown()
    cycle = tuple(i for i, k in enumerate(kinds) for _ in range(k.weight))
    return Campaign(source, name, base, kinds, runs, seed, cycle)
