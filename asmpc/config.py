"""Vehicle and scenario configuration files (TOML): parsing and validation.

A vehicle config says what to compile (model, control set, horizon, cost, target set,
value grid, cloud, runtime budget); a scenario config says what mission to fly with it.
Every error names the file, the key, the value found and what was expected
(:class:`ConfigError`; the CLI turns it into exit code 2). See ``docs/config.md``.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asmpc.models import MODELS, Model, QuadraticRunningCost, make_model
from asmpc.numerics.grid import GridSpec

_MISSING = object()


class ConfigError(ValueError):
    """A configuration value is missing, mistyped or out of range."""

    def __init__(self, source: str, key: str, value: Any, expected: str):
        self.source, self.key, self.value, self.expected = source, key, value, expected
        shown = "<missing>" if value is _MISSING else repr(value)
        super().__init__(f"{source}: {key} = {shown}: expected {expected}")


class _Reader:
    """Typed access to a TOML table with errors that name the dotted key."""

    def __init__(self, data: dict, source: str, prefix: str = ""):
        self.data, self.source, self.prefix = data, source, prefix
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def error(self, name, value, expected):
        return ConfigError(self.source, self.key(name), value, expected)

    def table(self, name: str, required: bool = True) -> "_Reader":
        self.used.add(name)
        v = self.data.get(name, _MISSING)
        if v is _MISSING:
            if required:
                raise self.error(name, v, "a table [" + self.key(name) + "]")
            v = {}
        if not isinstance(v, dict):
            raise self.error(name, v, "a table")
        return _Reader(v, self.source, self.key(name) + ".")

    def get(self, name, default=_MISSING):
        self.used.add(name)
        v = self.data.get(name, default)
        if v is _MISSING:
            raise self.error(name, v, "a value (required)")
        return v

    def number(self, name, default=_MISSING, *, low=None, high=None, low_open=False, integer=False):
        v = self.get(name, default)
        kind = "an integer" if integer else "a number"
        ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type or (not integer and not math.isfinite(v)):
            raise self.error(name, v, kind)
        if low is not None and (v <= low if low_open else v < low):
            raise self.error(name, v, f"{kind} {'>' if low_open else '>='} {low}")
        if high is not None and v > high:
            raise self.error(name, v, f"{kind} <= {high}")
        return v

    def boolean(self, name, default=_MISSING):
        v = self.get(name, default)
        if not isinstance(v, bool):
            raise self.error(name, v, "true or false")
        return v

    def string(self, name, default=_MISSING, choices=None):
        v = self.get(name, default)
        if not isinstance(v, str) or (choices is not None and v not in choices):
            raise self.error(name, v, "one of " + ", ".join(map(repr, choices)) if choices else "a string")
        return v

    def vector(self, name, length=None, default=_MISSING, *, integer=False, low=None, low_open=False,
               kind=None):
        v = self.get(name, default)
        want = f"a list of {length if length is not None else ''} {'integers' if integer else 'numbers'}"
        if low is not None:
            want += f" each {'>' if low_open else '>='} {low}"
        if not isinstance(v, list) or (length is not None and len(v) != length):
            raise self.error(name, v, want.replace("  ", " "))
        for x in v:
            bad_type = isinstance(x, bool) or not (isinstance(x, int) if integer else isinstance(x, (int, float)))
            if bad_type or (not integer and not math.isfinite(x)):
                raise self.error(name, v, want.replace("  ", " "))
            if low is not None and (x <= low if low_open else x < low):
                raise self.error(name, v, want.replace("  ", " "))
        return list(v)

    def bools(self, name, length, default=_MISSING):
        v = self.get(name, default)
        if not isinstance(v, list) or len(v) != length or not all(isinstance(x, bool) for x in v):
            raise self.error(name, v, f"a list of {length} booleans")
        return list(v)

    def check_unknown(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ConfigError(self.source, self.key(extra[0]), self.data[extra[0]], "no such key (misspelt?)")


def _parse_toml(path: Path | str, text: str | None):
    source = str(path)
    if text is None:
        try:
            text = Path(path).read_text()
        except OSError as e:
            raise ConfigError(source, "<file>", source, f"a readable file ({e.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(source, "<syntax>", str(e), "valid TOML") from None
    return source, text, data


@dataclass(frozen=True)
class HorizonConfig:
    delta_s: float             # control horizon Δ [s]
    segments: int              # N_Δ piecewise-constant segments
    integration_step_s: float  # RK4 step for the cloud [s]

    @property
    def segment_s(self) -> float:
        return self.delta_s / self.segments

    @property
    def substeps_per_segment(self) -> int:
        return max(1, int(round(self.segment_s / self.integration_step_s)))


@dataclass(frozen=True)
class TargetConfig:
    """Target set of the first-exit problem, in target-relative coordinates.

    kind "pose": |position| <= position_tolerance_m and |heading| <= heading_tolerance_rad
    (se2 models); kind "ball": Euclidean norm of the state <= radius; kind "none": no
    target set (infinite-horizon problem, e.g. LQ).
    """

    kind: str
    position_tolerance_m: float = 0.0
    heading_tolerance_rad: float = 0.0
    radius: float = 0.0

    def contains(self, e, xp=np):
        from asmpc.numerics.se2 import wrap_angle
        if self.kind == "pose":
            d = xp.sqrt(e[..., 0] ** 2 + e[..., 1] ** 2)
            return (d <= self.position_tolerance_m) & (xp.abs(wrap_angle(e[..., 2], xp)) <= self.heading_tolerance_rad)
        if self.kind == "ball":
            return xp.sqrt(xp.sum(e * e, axis=-1)) <= self.radius
        return xp.zeros(e.shape[:-1], dtype=bool)


@dataclass(frozen=True)
class ValueConfig:
    grid: GridSpec
    dt_s: float             # DP time step h [s]
    substeps: int           # RK4 substeps per DP step
    max_iterations: int
    tolerance: float        # stop when max |V_k+1 - V_k| < tolerance [cost units]
    v_max: float            # value of "cannot reach" (cost units)
    dtype: str              # "float64" or "float32"
    max_memory_gb: float    # refuse builds whose estimate exceeds this
    constraints: object = None   # asmpc.models.constraints.Constraints (obstacles, state box) or None
    horizon_s: float | None = None   # None: V (first exit / infinite); T: time-indexed V_T tables


@dataclass(frozen=True)
class BackwardConfig:
    """Time-to-reach table of a set C (target-relative), up to ``horizon_s`` (RAS-MPC's A_b)."""
    target: "TargetConfig"
    horizon_s: float


@dataclass(frozen=True)
class CloudConfig:
    merge_resolution: tuple[float, ...]   # ε-net cell per state axis (units of the axis)
    reference_levels: tuple[int, ...]     # denser Ω_ε for the Hausdorff estimate
    heading_scale_m: float                # metric weight of heading [m/rad] in distances


@dataclass(frozen=True)
class RuntimeConfig:
    budget_us: float
    chunk_size: int
    fallback_control: tuple[float, ...]
    obstacle_margin_m: float = 0.5      # clearance kept from obstacles known on line [m]


@dataclass(frozen=True)
class VehicleConfig:
    source: str
    text: str
    model: Model
    control_levels: tuple[int, ...]
    horizon: HorizonConfig
    cost: QuadraticRunningCost
    target: TargetConfig
    value: ValueConfig
    cloud: CloudConfig
    runtime: RuntimeConfig
    terminal_weights: tuple = ()          # ½ Σ w_i e_i² at the end of a finite horizon
    backward: BackwardConfig | None = None

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    def control_set(self, levels=None) -> np.ndarray:
        """Ω_ε: the box grid of controls with ``levels`` values per axis (vertices included)."""
        lo, hi = self.model.control_bounds()
        levels = self.control_levels if levels is None else levels
        axes = [np.linspace(lo[i], hi[i], levels[i]) if levels[i] > 1 else np.array([0.5 * (lo[i] + hi[i])])
                for i in range(len(levels))]
        return np.array(list(itertools.product(*axes)), dtype=float)

    def control_epsilon(self, levels=None) -> float:
        """Covering radius of Ω_ε in velocity space, for models whose f is affine in u with unit
        gain (the unicycle: |f(u) - f(u')| = |u - u'|): half the spacing per axis, Euclidean."""
        lo, hi = self.model.control_bounds()
        levels = self.control_levels if levels is None else levels
        half = [(hi[i] - lo[i]) / (2 * (levels[i] - 1)) if levels[i] > 1 else (hi[i] - lo[i]) / 2
                for i in range(len(levels))]
        return float(np.sqrt(np.sum(np.square(half))))


def _target(t: "_Reader", model, default_kind=None) -> TargetConfig:
    kind = t.string("kind", default_kind or ("pose" if model.invariance == "se2" else "ball"),
                    choices=("pose", "ball", "none"))
    if kind == "pose":
        if model.invariance != "se2":
            raise t.error("kind", kind, "'ball' or 'none' for a model without heading")
        target = TargetConfig(kind, position_tolerance_m=float(t.number("position_tolerance_m", low=0, low_open=True)),
                              heading_tolerance_rad=float(t.number("heading_tolerance_rad", low=0, low_open=True)))
    elif kind == "ball":
        target = TargetConfig(kind, radius=float(t.number("radius", low=0)))
    else:
        target = TargetConfig(kind)
    return target


def _multiple(a: float, b: float) -> bool:
    return abs(a / b - round(a / b)) < 1e-9 and round(a / b) >= 1


def _constraints(v: "_Reader", n: int, target: TargetConfig):
    """[[value.obstacles]] (circles on axes 0, 1 in the target frame) and a state box."""
    from asmpc.models.constraints import Constraints
    raw = v.get("obstacles", [])
    if not isinstance(raw, list):
        raise v.error("obstacles", raw, "an array of tables [[value.obstacles]]")
    obs = []
    for i, o in enumerate(raw):
        if not isinstance(o, dict):
            raise v.error(f"obstacles[{i}]", o, "a table with center = [x, y] and radius")
        r = _Reader(o, v.source, v.key(f"obstacles[{i}]."))
        c = r.vector("center", 2)
        rad = r.number("radius", low=0, low_open=True)
        r.check_unknown()
        if target.kind != "none" and math.hypot(*c) <= rad + (target.position_tolerance_m or target.radius):
            raise ConfigError(v.source, v.key(f"obstacles[{i}]"), o,
                              "an obstacle clear of the target set (it covers the target: the mission "
                              "could never end; obstacles are in the target frame, the target at the origin)")
        obs.append((float(c[0]), float(c[1]), float(rad)))
    lo = v.get("state_lower", None)
    hi = v.get("state_upper", None)
    if (lo is None) != (hi is None):
        raise v.error("state_lower" if lo is None else "state_upper", lo if lo is None else hi,
                      "both value.state_lower and value.state_upper, or neither")
    if lo is not None:
        lo = v.vector("state_lower", n)
        hi = v.vector("state_upper", n)
        if not all(h > l for l, h in zip(lo, hi)):
            raise v.error("state_upper", hi, "each upper bound > its lower bound")
    if not obs and lo is None:
        return None
    return Constraints(tuple(obs), tuple(map(float, lo)) if lo else None, tuple(map(float, hi)) if hi else None)


def load_vehicle_config(path, text: str | None = None) -> VehicleConfig:
    """Read and validate a vehicle config; raises :class:`ConfigError`."""
    source, text, data = _parse_toml(path, text)
    r = _Reader(data, source)

    m = r.table("model")
    name = m.string("name", choices=sorted(MODELS))
    params = m.get("parameters", {})
    if not isinstance(params, dict):
        raise m.error("parameters", params, "a table of model parameters")
    try:
        model = make_model(name, params)
    except TypeError as e:
        raise m.error("parameters", params, f"parameters of model {name!r} ({e})") from None
    except ValueError as e:
        raise m.error("parameters", params, str(e)) from None
    m.check_unknown()
    n = len(model.state_names)
    nu = len(model.control_names)

    c = r.table("controls")
    levels = tuple(c.vector("levels", nu, integer=True, low=1))
    c.check_unknown()

    h = r.table("horizon")
    horizon = HorizonConfig(
        delta_s=float(h.number("delta_s", low=0, low_open=True)),
        segments=int(h.number("segments", integer=True, low=1, high=8)),
        integration_step_s=float(h.number("integration_step_s", low=0, low_open=True)))
    h.check_unknown()
    n_seq = int(np.prod(levels)) ** horizon.segments
    if n_seq > 2_000_000:
        raise ConfigError(source, "controls.levels", list(levels),
                          f"fewer sequences: {np.prod(levels)}^{horizon.segments} = {n_seq} > 2,000,000")

    k = r.table("cost")
    cost = QuadraticRunningCost(
        time=float(k.number("time", 1.0, low=0)),
        state=tuple(float(x) for x in k.vector("state", n, [0.0] * n, low=0)),
        control=tuple(float(x) for x in k.vector("control", nu, [0.0] * nu, low=0)))
    terminal = tuple(float(x) for x in k.vector("terminal", n, [0.0] * n, low=0))
    k.check_unknown()
    if model.invariance == "se2" and cost.depends_on_state:
        raise ConfigError(source, "cost.state", list(cost.state),
                          "zeros for an SE(2)-invariant model (the cloud's running cost must not depend on pose)")

    tt = r.table("target")
    target = _target(tt, model)
    tt.check_unknown()

    v = r.table("value")
    lower = v.vector("lower", n)
    upper = v.vector("upper", n)
    shape = v.vector("points", n, integer=True, low=2)
    periodic = v.bools("periodic", n, [i in model.heading_axes for i in range(n)])
    for i in range(n):
        if not upper[i] > lower[i]:
            raise v.error("upper", upper, f"each upper bound > its lower bound (axis {model.state_names[i]})")
    for i in model.heading_axes:
        if periodic[i] and not math.isclose(upper[i] - lower[i], 2 * math.pi, rel_tol=1e-6):
            raise v.error("upper", upper, f"heading axis {model.state_names[i]} spanning 2π (periodic)")
    grid = GridSpec(tuple(map(float, lower)), tuple(map(float, upper)), tuple(shape), tuple(periodic))
    value = ValueConfig(
        grid=grid,
        dt_s=float(v.number("dt_s", low=0, low_open=True)),
        substeps=int(v.number("substeps", 2, integer=True, low=1)),
        max_iterations=int(v.number("max_iterations", 1000, integer=True, low=1)),
        tolerance=float(v.number("tolerance", 1e-6, low=0, low_open=True)),
        v_max=float(v.number("v_max", 1000.0, low=0, low_open=True)),
        dtype=v.string("dtype", "float64", choices=("float64", "float32")),
        max_memory_gb=float(v.number("max_memory_gb", 8.0, low=0, low_open=True)),
        constraints=_constraints(v, n, target),
        horizon_s=None)
    hz = v.get("horizon_s", None)
    if hz is not None:
        hz = float(v.number("horizon_s", low=0, low_open=True))
        if not _multiple(hz, horizon.delta_s):
            raise v.error("horizon_s", hz, f"a multiple of horizon.delta_s ({horizon.delta_s} s)")
        if not _multiple(horizon.delta_s, value.dt_s):
            raise v.error("dt_s", value.dt_s, f"a divisor of horizon.delta_s ({horizon.delta_s} s) for a finite horizon")
        value = ValueConfig(**{**value.__dict__, "horizon_s": hz})
    if hz is None and target.kind == "none" and any(terminal):
        raise k.error("terminal", list(terminal), "zeros unless value.horizon_s sets a finite horizon")
    v.check_unknown()

    cl = r.table("cloud", required=False)
    res = cl.vector("merge_resolution", n, [0.05] * n, low=0)
    ref = cl.vector("reference_levels", nu, [2 * x - 1 if x > 1 else 1 for x in levels], integer=True, low=1)
    cloud = CloudConfig(tuple(map(float, res)), tuple(ref),
                        float(cl.number("heading_scale_m", 1.0, low=0)))
    cl.check_unknown()

    backward = None
    if "backward" in data:
        b = r.table("backward")
        bt = _target(b, model, "pose" if model.invariance == "se2" else "ball")
        if bt.kind == "none":
            raise b.error("kind", "none", "'pose' or 'ball': the set C to reach")
        backward = BackwardConfig(bt, float(b.number("horizon_s", low=0, low_open=True)))
        b.check_unknown()

    rt = r.table("runtime", required=False)
    lo, hi = model.control_bounds()
    default_fb = [0.0 if lo[i] <= 0.0 <= hi[i] else float(lo[i]) for i in range(nu)]
    fb = rt.vector("fallback_control", nu, default_fb)
    for i in range(nu):
        if not lo[i] - 1e-12 <= fb[i] <= hi[i] + 1e-12:
            raise rt.error("fallback_control", fb, f"controls inside the bounds {lo.tolist()} .. {hi.tolist()}")
    runtime = RuntimeConfig(float(rt.number("budget_us", 2000.0, low=0, low_open=True)),
                            int(rt.number("chunk_size", 4096, integer=True, low=1)), tuple(map(float, fb)),
                            float(rt.number("obstacle_margin_m", 0.5, low=0)))
    rt.check_unknown()
    r.check_unknown()
    return VehicleConfig(source, text, model, levels, horizon, cost, target, value, cloud, runtime,
                         terminal, backward)


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle in the world frame: centre (x, y) [m], radius [m]."""
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class NoiseConfig:
    process_std: tuple[float, ...]   # per state, per sqrt(s) (Brownian increment scale)
    sensor_std: tuple[float, ...]    # per state, on each sample given to the controller
    seed: int


@dataclass(frozen=True)
class ScenarioConfig:
    source: str
    start: tuple[float, ...]
    target: tuple[float, ...]
    position_tolerance_m: float
    heading_tolerance_rad: float
    time_limit_s: float
    sim_dt_s: float
    obstacles: tuple[Obstacle, ...] = ()
    noise: NoiseConfig | None = None
    name: str = ""


def load_scenario_config(path, n_states: int = 3, text: str | None = None) -> ScenarioConfig:
    """Read and validate a scenario (mission) config; raises :class:`ConfigError`."""
    source, text, data = _parse_toml(path, text)
    r = _Reader(data, source)
    s = r.table("mission")
    name = s.string("name", Path(source).stem)
    start = s.vector("start", n_states)
    target = s.vector("target", n_states)
    tol_p = s.number("position_tolerance_m", low=0, low_open=True)
    tol_h = s.number("heading_tolerance_rad", low=0, low_open=True)
    limit = s.number("time_limit_s", low=0, low_open=True)
    dt = s.number("sim_dt_s", 0.01, low=0, low_open=True)
    s.check_unknown()
    obstacles = []
    raw = r.get("obstacles", [])
    if not isinstance(raw, list):
        raise r.error("obstacles", raw, "an array of tables [[obstacles]]")
    for i, o in enumerate(raw):
        if not isinstance(o, dict):
            raise r.error(f"obstacles[{i}]", o, "a table with center = [x, y] and radius")
        orr = _Reader(o, source, f"obstacles[{i}].")
        cxy = orr.vector("center", 2)
        rad = orr.number("radius", low=0, low_open=True)
        orr.check_unknown()
        obstacles.append(Obstacle(float(cxy[0]), float(cxy[1]), float(rad)))
    noise = None
    if "noise" in data:
        nz = r.table("noise")
        noise = NoiseConfig(tuple(map(float, nz.vector("process_std", n_states, [0.0] * n_states, low=0))),
                            tuple(map(float, nz.vector("sensor_std", n_states, [0.0] * n_states, low=0))),
                            int(nz.number("seed", 0, integer=True, low=0)))
        nz.check_unknown()
    r.check_unknown()
    return ScenarioConfig(source, tuple(map(float, start)), tuple(map(float, target)), float(tol_p),
                          float(tol_h), float(limit), float(dt), tuple(obstacles), noise, name)
