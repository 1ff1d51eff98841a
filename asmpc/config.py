"""Vehicle and scenario configuration files (TOML): parsing and validation.

A vehicle config says what to compile (model, control set, horizon, cost, target set,
value grid, cloud, runtime budget); a scenario config says what mission to fly with it.
Every error names the file, the dotted key, the value found and what was expected
(:class:`ConfigError`; the CLI turns it into exit code 2). See ``docs/config.md``.

Everything is checked here, before any JAX work: types, finiteness, the physical ranges
each model declares (``parameter_ranges``, ``state_limits``), cross-field relations
(integration step <= segment, a DP step that does not leave the grid, a target set that
holds a grid node, enough sweeps to reach the grid's far side) and work estimates against
the caps below (:func:`estimate_work`). This module imports numpy only.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import os
import re
import stat
import tomllib
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from asmpc.models import MODELS, Model, QuadraticRunningCost, make_model
from asmpc.numerics.grid import GridSpec

_MISSING = object()

# --- caps on the work a config may ask for (docs/config.md, "Limits") -----------------------
MAX_CONFIG_BYTES = 1 << 20          # a config file larger than 1 MiB is refused
MAX_CONTROLS = 1024                 # |Ω_ε| = prod(controls.levels)
MAX_SEQUENCES = 2_000_000           # |Ω_ε|^segments, for the cloud and for the reference cloud
MAX_SUBSTEPS_PER_SEGMENT = 10_000   # segment / integration_step_s
MAX_CLOUD_STEPS = 500_000_000       # RK4 steps of the cloud + reference cloud (sequences x steps)
MAX_CELLS = 100_000_000             # value-grid nodes
MAX_DP_SUBSTEPS = 1000              # value.substeps
MAX_TRANSITIONS = 2_000_000_000     # grid nodes x controls (one DP step's transitions)
MAX_DP_RK4 = 20_000_000_000         # grid nodes x controls x value.substeps
MAX_ITERATIONS = 1_000_000          # value.max_iterations
MAX_TIME_S = 1.0e5                  # any duration: horizons, time limits [s]
MAX_WEIGHT = 1.0e6                  # cost weights
MAX_WORLD_M = 1.0e7                 # |coordinate| of a pose or obstacle in a mission [m]
MAX_SLICES = 1024                   # cloud slices: prod(cloud.slices.points)
MAX_SLICE_POINTS = 64               # cloud.slices.points per velocity axis


class ConfigError(ValueError):
    """A configuration value is missing, mistyped or out of range."""

    def __init__(self, source: str, key: str, value: Any, expected: str):
        self.source, self.key, self.value, self.expected = source, key, value, expected
        super().__init__(f"{source}: {key} = {_show(value)}: expected {expected}")


def _show(value) -> str:
    if value is _MISSING:
        return "<missing>"
    s = repr(value)
    return s if len(s) <= 120 else s[:100] + f"… ({len(s)} characters)"


def _num_ok(x, integer=False) -> bool:
    if isinstance(x, bool):
        return False
    if integer:
        return isinstance(x, int) and abs(x) < 2 ** 63
    # an int beyond float range would overflow wherever it is used as a float
    return (isinstance(x, int) and abs(x) <= 1e308) or (isinstance(x, float) and math.isfinite(x))


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


#: how close (difflib ratio) an unread key must be to a missing required one to be reported as
#: its misspelling ("strat" 0.8, "stat" 0.89 for "start"; "target" 0.73 is not)
MISSPELT_CUTOFF = 0.8


def _did_you_mean(name: str, candidates, cutoff: float = 0.7) -> str | None:
    m = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=cutoff)
    return m[0] if m else None


class _Reader:
    """Typed access to a TOML table with errors that name the dotted key."""

    def __init__(self, data: dict, source: str, prefix: str = ""):
        self.data, self.source, self.prefix = data, source, prefix
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def error(self, name, value, expected):
        return ConfigError(self.source, self.key(name), value, expected)

    def _missing(self, name, expected):
        """A required key is absent: report a close misspelling as the unknown key it is."""
        unused = [k for k in self.data if k not in self.used and isinstance(k, str)]
        # closer than for an unknown key: a key not read yet may be another valid one
        # ("target" is 0.73 like "start"; a missing start was reported as a misspelt target)
        close = _did_you_mean(name, unused, cutoff=MISSPELT_CUTOFF)
        if close is not None:
            return ConfigError(self.source, self.key(close), self.data[close],
                               f"no such key (did you mean {name!r}? {self.key(name)} is required)")
        return self.error(name, _MISSING, expected)

    def table(self, name: str, required: bool = True) -> "_Reader":
        self.used.add(name)
        v = self.data.get(name, _MISSING)
        if v is _MISSING:
            if required:
                raise self._missing(name, "a table [" + self.key(name) + "]")
            v = {}
        if not isinstance(v, dict):
            raise self.error(name, v, "a table")
        return _Reader(v, self.source, self.key(name) + ".")

    def get(self, name, default=_MISSING):
        self.used.add(name)
        v = self.data.get(name, default)
        if v is _MISSING:
            raise self._missing(name, "a value (required)")
        return v

    def number(self, name, default=_MISSING, *, low=None, high=None, low_open=False, integer=False,
               unit=""):
        v = self.get(name, default)
        kind = "an integer" if integer else "a number"
        want = kind
        if low is not None:
            want += f" {'>' if low_open else '>='} {_fmt(low)}"
        if high is not None:
            want += f"{' and' if low is not None else ''} <= {_fmt(high)}"
        if unit:
            want += f" {unit}"
        if not _num_ok(v, integer):
            raise self.error(name, v, want)
        if low is not None and (v <= low if low_open else v < low):
            raise self.error(name, v, want)
        if high is not None and v > high:
            raise self.error(name, v, want)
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
               high=None, what=None):
        v = self.get(name, default)
        want = f"a list of {length} " if length is not None else "a list of "
        want += "integers" if integer else "numbers"
        if low is not None:
            want += f" each {'>' if low_open else '>='} {_fmt(low)}"
        if high is not None:
            want += f"{' and' if low is not None else ' each'} <= {_fmt(high)}"
        if what:
            want += f" ({what})"
        if not isinstance(v, list) or (length is not None and len(v) != length):
            raise self.error(name, v, want)
        for x in v:
            if not _num_ok(x, integer):
                raise self.error(name, v, want)
            if low is not None and (x <= low if low_open else x < low):
                raise self.error(name, v, want)
            if high is not None and x > high:
                raise self.error(name, v, want)
        return list(v)

    def bools(self, name, length, default=_MISSING):
        v = self.get(name, default)
        if not isinstance(v, list) or len(v) != length or not all(isinstance(x, bool) for x in v):
            raise self.error(name, v, f"a list of {length} booleans")
        return list(v)

    def check_unknown(self):
        extra = sorted((k for k in self.data if k not in self.used), key=str)
        if extra:
            k = extra[0]
            close = _did_you_mean(k, self.used)
            hint = f"no such key (did you mean {close!r}?)" if close else \
                "no such key (known here: " + ", ".join(sorted(self.used)) + ")"
            raise ConfigError(self.source, self.key(k), self.data[k], hint)


def _parse_toml(path: Path | str, text: str | None):
    source = str(path)
    if text is None:
        try:
            p = Path(path)
            if p.is_dir():
                raise ConfigError(source, "<file>", source, "a config file (this is a directory)")
            st = p.stat()
            if not stat.S_ISREG(st.st_mode):        # a FIFO or a device would block or never end
                raise ConfigError(source, "<file>", source, "a regular file (not a FIFO, socket or device)")
            size = st.st_size
            if size > MAX_CONFIG_BYTES:
                raise ConfigError(source, "<file>", f"{size} bytes", f"a config file under {MAX_CONFIG_BYTES} bytes")
            raw = p.read_bytes()
        except OSError as e:
            raise ConfigError(source, "<file>", source, f"a readable file ({e.strerror or e})") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ConfigError(source, "<file>", f"{len(raw)} bytes, not UTF-8 at byte {e.start}",
                              "a UTF-8 text file (TOML)") from None
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(source, "<file>", f"{len(text)} characters", f"a config under {MAX_CONFIG_BYTES} bytes")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(source, "<syntax>", str(e), "valid TOML") from None
    except (ValueError, RecursionError) as e:   # e.g. embedded NUL, absurd nesting
        raise ConfigError(source, "<syntax>", type(e).__name__, "valid TOML text") from None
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
        """RK4 steps per segment: segment / integration_step_s rounded (the step actually used,
        segment / substeps, is recorded in the artifact as /cloud@integration_step_s)."""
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
    allow_unconverged: bool = False  # write tables whose value iteration stopped at max_iterations
    #: "full": the grid is over every state axis and the DP runs the vehicle model; "pose": the
    #: grid is over the pose axes and the DP runs ``model.kinematic_reduction()``
    state: str = "full"
    controls: tuple[int, ...] | None = None   # Ω_ε levels of the reduced model ("pose" only)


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
    #: [cloud.slices]: the grid of initial velocities (one entry per velocity axis of the
    #: model; empty for a model without velocity axes: one slice)
    slice_lower: tuple[float, ...] = ()
    slice_upper: tuple[float, ...] = ()
    slice_points: tuple[int, ...] = ()
    selection: str = "interpolate"        # how the runtime picks a cloud: "interpolate" | "nearest"
    merge: str = "union"                  # ε-net over slices: "union" (of every slice's net) | "middle"
    margins: bool = False                 # store each point's distance to the cloud's boundary (/clouds/<name>/margin)
    #: RAS-MPC: also store the clouds at the intermediate times jΔ/N (j = 1..N-1), N = this
    #: (1: none); each as /clouds/main_t<j>of<N> with its margins (asmpc/offline/intermediate.py)
    intermediate: int = 1

    @property
    def n_slices(self) -> int:
        return int(math.prod(self.slice_points))

    def slice_values(self) -> list[np.ndarray]:
        """The slice grid's values per velocity axis (slice p is row-major over them)."""
        from asmpc.online.slices import slice_grid_values
        return slice_grid_values(self.slice_lower, self.slice_upper, self.slice_points)

    def slice_states(self) -> np.ndarray:
        """(P, len(slice axes)) initial velocities of the slices, row-major (np.ravel_multi_index)."""
        from asmpc.online.slices import slice_grid_states
        return slice_grid_states(self.slice_lower, self.slice_upper, self.slice_points)


@dataclass(frozen=True)
class RuntimeConfig:
    budget_us: float
    chunk_size: int
    fallback_control: tuple[float, ...]
    obstacle_margin_m: float = 0.5      # clearance kept from obstacles known on line [m]
    replan_s: float | None = None       # decide every replan_s <= Δ [s]; None: every Δ (the thesis's scheme)
    #: "as" (AS-MPC, the default) or "ras" (RAS-MPC, issue 10: choose among points with cloud margin
    #: >= gamma_m, close the loop n_gamma times per Δ); asmpc-run --mode overrides it
    mode: str = "as"
    #: [runtime.ras], read in either mode but used only in "ras": γ [m] (>= 0) or "auto" (estimated on
    #: line), the loop closures per Δ, and the on-line current observer from prediction errors
    gamma_m: float | str = 0.0
    n_gamma: int = 3
    observe_current: bool = True
    #: inside Δ: "feasibility" (SPEC §7: corrections towards z*, no V) or "redecide" (a full step
    #: every Δ / n_gamma); see docs/design.md "RAS-MPC" for the measurements behind the default
    corrections: str = "redecide"


@dataclass(frozen=True)
class WorkEstimate:
    """What a build of a config will do, estimated from the config alone (no JAX)."""
    controls: int             # |Ω_ε|
    sequences: int            # cloud sequences |Ω_ε|^segments
    reference_sequences: int  # reference cloud sequences
    cloud_steps: int          # RK4 steps of both clouds
    cloud_bytes: int          # their paths (float64)
    cells: int                # value-grid nodes
    transitions: int          # cells x controls
    dp_rk4: int               # cells x controls x value.substeps
    dp_bytes: int             # peak DP memory (asmpc.offline.value.estimate_bytes, plus V_T tables)
    memory_limit_bytes: int   # min(value.max_memory_gb, 80% of physical memory)
    min_sweeps: int           # sweeps for information to cross the grid (first-exit problems)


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
    depth: "DepthChannelConfig | None" = None   # [depth]: the decoupled vertical-plane channel
    #: [modes.<name>]: table sets of the same vehicle (name -> VehicleConfig of the merged config)
    modes: dict = field(default_factory=dict)
    #: [hybrid] tables: supervisor place -> the name of the table set it flies (docs/hybrid.md)
    place_tables: dict = field(default_factory=dict)

    @property
    def velocity_axes(self) -> tuple[int, ...]:
        """The model's velocity axes (the cloud's slice axes)."""
        sym = getattr(self.model, "symmetry", None)
        return tuple(sym.velocity_axes) if sym is not None else ()

    @property
    def pose_axes(self) -> tuple[int, ...]:
        sym = getattr(self.model, "symmetry", None)
        return tuple(sym.pose_axes) if sym is not None else ()

    @property
    def value_state_axes(self) -> tuple[int, ...]:
        """The state indices the value grid is over: the pose axes ("pose") or all ("full")."""
        if self.value.state == "pose":
            return self.pose_axes
        return tuple(range(len(self.model.state_names)))

    @property
    def dp_model(self):
        """The model the DP runs: ``model.kinematic_reduction()`` for value.state = "pose",
        the vehicle model for "full"."""
        return self.model.kinematic_reduction() if self.value.state == "pose" else self.model

    @property
    def dp_cost(self) -> QuadraticRunningCost:
        """The DP's running cost: the config's for "full"; for "pose" the time cost alone
        (cost.time; state and control weights are the vehicle's, not the reduced model's)."""
        if self.value.state == "pose":
            m = self.dp_model
            return QuadraticRunningCost(self.cost.time, (0.0,) * len(m.state_names), (0.0,) * len(m.control_names))
        return self.cost

    @property
    def dp_levels(self) -> tuple[int, ...]:
        return tuple(self.value.controls) if self.value.state == "pose" else tuple(self.control_levels)

    def dp_control_set(self) -> np.ndarray:
        """Ω_ε of the DP: value.controls over the reduced model's bounds ("pose"), else control_set()."""
        if self.value.state != "pose":
            return self.control_set()
        return _box(self.dp_model.control_bounds(), self.value.controls)

    @property
    def sha256(self) -> str:
        """SHA-256 of the raw config text (provenance; stored as /@config_sha256)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    def canonical(self) -> dict:
        """The parsed, defaulted config as plain JSON data: what the tables depend on.

        Comments, key order, spelling of numbers (``2`` vs ``2.0``) and the build-resource
        knobs ``value.max_memory_gb`` and ``value.allow_unconverged`` do not enter it."""
        v = self.value
        c = v.constraints
        f = lambda xs: [float(x) for x in xs]          # noqa: E731
        cl = self.cloud
        return {
            "canonical_version": 2,
            "model": {"name": self.model.name,
                      "parameters": {k: (x if isinstance(x, int) and not isinstance(x, bool) else float(x))
                                     for k, x in sorted(self.model.parameters().items())}},
            "controls": {"levels": [int(x) for x in self.control_levels]},
            "horizon": {"delta_s": float(self.horizon.delta_s), "segments": int(self.horizon.segments),
                        "integration_step_s": float(self.horizon.integration_step_s)},
            "cost": {"time": float(self.cost.time), "state": f(self.cost.state), "control": f(self.cost.control),
                     "terminal": f(self.terminal_weights)},
            "target": {k: (x if isinstance(x, str) else float(x)) for k, x in asdict(self.target).items()},
            "value": {"lower": f(v.grid.lower), "upper": f(v.grid.upper), "points": [int(x) for x in v.grid.shape],
                      "periodic": [bool(x) for x in v.grid.periodic], "dt_s": float(v.dt_s),
                      "substeps": int(v.substeps), "max_iterations": int(v.max_iterations),
                      "tolerance": float(v.tolerance), "v_max": float(v.v_max), "dtype": v.dtype,
                      "horizon_s": None if v.horizon_s is None else float(v.horizon_s),
                      "state": v.state, "controls": None if v.controls is None else [int(x) for x in v.controls],
                      "obstacles": [f(o) for o in c.obstacles] if c is not None else [],
                      "state_lower": f(c.lower) if c is not None and c.lower is not None else None,
                      "state_upper": f(c.upper) if c is not None and c.upper is not None else None},
            "cloud": {"merge_resolution": f(self.cloud.merge_resolution),
                      "reference_levels": [int(x) for x in self.cloud.reference_levels],
                      "heading_scale_m": float(self.cloud.heading_scale_m),
                      "slices": None if not cl.slice_points else {
                          "lower": f(cl.slice_lower), "upper": f(cl.slice_upper),
                          "points": [int(x) for x in cl.slice_points], "selection": cl.selection,
                          "merge": cl.merge},
                      # only when on, so the canonical hash of every config without it is unchanged
                      **({"margins": True} if cl.margins else {}),
                      **({"intermediate": int(cl.intermediate)} if cl.intermediate > 1 else {})},
            # runtime.mode and [runtime.ras] are left out on purpose: they choose how the runtime flies
            # the tables, not what the tables are (nothing of them is compiled or stored), and this dict
            # is what asmpc-run compares with the tables' config_canonical_sha256 (and keys the run
            # cache): in it they would make every artifact built before them, or built in the other
            # mode, mismatch its config. They are in :meth:`runtime_mode` instead.
            "runtime": {"budget_us": float(self.runtime.budget_us), "chunk_size": int(self.runtime.chunk_size),
                        "fallback_control": f(self.runtime.fallback_control),
                        "obstacle_margin_m": float(self.runtime.obstacle_margin_m),
                        "replan_s": None if self.runtime.replan_s is None else float(self.runtime.replan_s)},
            # only when present, so the canonical hash of every config without it is unchanged
            **({"depth": self.depth.canonical()} if self.depth is not None else {}),
            **({"modes": {k: _mode_canonical(m) for k, m in sorted(self.modes.items())}} if self.modes else {}),
            **({"hybrid": {"tables": dict(sorted(self.place_tables.items()))}} if self.place_tables else {}),
            "backward": None if self.backward is None else {
                "target": {k: (x if isinstance(x, str) else float(x)) for k, x in asdict(self.backward.target).items()},
                "horizon_s": float(self.backward.horizon_s)},
        }

    def runtime_mode(self, mode: str | None = None) -> dict:
        """The runtime mode and its RAS settings as plain JSON data (not part of :meth:`canonical`):
        ``{"mode": "as", "ras": None}`` or ``{"mode": "ras", "ras": {"gamma_m", "n_gamma",
        "observe_current"}}``; ``mode`` overrides runtime.mode (asmpc-run --mode)."""
        return runtime_mode_dict(self.runtime, mode)

    @property
    def canonical_json(self) -> str:
        return json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"), allow_nan=False)

    @property
    def canonical_sha256(self) -> str:
        """SHA-256 of :meth:`canonical` (stored as /@config_canonical_sha256; asmpc-run compares it)."""
        return hashlib.sha256(self.canonical_json.encode()).hexdigest()

    def control_set(self, levels=None) -> np.ndarray:
        """Ω_ε: the box grid of controls with ``levels`` values per axis (vertices included)."""
        return _box(self.model.control_bounds(), self.control_levels if levels is None else levels)

    def control_epsilon(self, levels=None) -> float:
        """ε of Prop. 5.5.1: the covering radius of Ω_ε in velocity space, computed by the model
        (``Model.control_epsilon``: sup over the states of |f(x, u) - f(x, u_ε)|, which carries
        the control gains)."""
        levels = self.control_levels if levels is None else levels
        return float(self.model.control_epsilon(tuple(levels)))


def _box(bounds, levels) -> np.ndarray:
    lo, hi = bounds
    axes = [np.linspace(lo[i], hi[i], levels[i]) if levels[i] > 1 else np.array([0.5 * (lo[i] + hi[i])])
            for i in range(len(levels))]
    return np.array(list(itertools.product(*axes)), dtype=float)


def _target(t: "_Reader", model, default_kind=None) -> TargetConfig:
    kind = t.string("kind", default_kind or ("pose" if model.invariance == "se2" else "ball"),
                    choices=("pose", "ball", "none"))
    if kind == "pose":
        if model.invariance != "se2":
            raise t.error("kind", kind, "'ball' or 'none' for a model without heading")
        target = TargetConfig(kind, position_tolerance_m=float(t.number("position_tolerance_m", low=0, low_open=True,
                                                                         high=MAX_WORLD_M, unit="m")),
                              heading_tolerance_rad=float(t.number("heading_tolerance_rad", low=0, low_open=True,
                                                                   high=2 * math.pi, unit="rad")))
    elif kind == "ball":
        target = TargetConfig(kind, radius=float(t.number("radius", low=0, high=MAX_WORLD_M)))
    else:
        target = TargetConfig(kind)
    return target


def _replan(rt: "_Reader", horizon) -> float | None:
    """runtime.replan_s: a multiple of the cloud's path sample time, at most Δ; None = Δ."""
    if rt.get("replan_s", None) is None:
        return None
    sample = horizon.segment_s / horizon.substeps_per_segment
    v = float(rt.number("replan_s", low=0, low_open=True, high=horizon.delta_s, unit="s"))
    k = v / sample
    if abs(k - round(k)) > 1e-6 or round(k) < 1:
        raise rt.error("replan_s", v, f"a multiple of the cloud's path sample time {sample:.6g} s "
                       f"(horizon.delta_s / segments / RK4 steps per segment), at most Δ = {horizon.delta_s} s")
    return v


RAS_CORRECTIONS = ("redecide", "feasibility")
RUNTIME_MODES = ("as", "ras")
MAX_N_GAMMA = 64                    # runtime.ras.n_gamma


def _mode(rt: RuntimeConfig, mode_override: str | None) -> str:
    mode = rt.mode if mode_override is None else mode_override
    if mode not in RUNTIME_MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, RUNTIME_MODES))}, got {mode!r}")
    return mode


def controller_kwargs(runtime_cfg: RuntimeConfig, mode_override: str | None = None) -> dict:
    """The keyword arguments of ``asmpc.online.Controller`` for the runtime mode: ``{}`` in "as"
    (the controller is built exactly as without a mode), ``{"mode": "ras", "gamma_m", "n_gamma",
    "observe_current"}`` in "ras". ``mode_override`` ("as" | "ras") replaces runtime.mode
    (asmpc-run --mode). Every value is hashable (float or "auto", int, bool)."""
    if _mode(runtime_cfg, mode_override) == "as":
        return {}
    g = runtime_cfg.gamma_m
    return {"mode": "ras", "gamma_m": g if isinstance(g, str) else float(g), "n_gamma": int(runtime_cfg.n_gamma),
            "observe_current": bool(runtime_cfg.observe_current), "corrections": str(runtime_cfg.corrections)}


def runtime_mode_dict(runtime_cfg: RuntimeConfig, mode_override: str | None = None) -> dict:
    """``{"mode", "ras"}`` for JSON output: ``ras`` is None in "as", else the RAS settings flown."""
    kw = controller_kwargs(runtime_cfg, mode_override)
    if not kw:
        return {"mode": "as", "ras": None}
    return {"mode": "ras", "ras": {k: kw[k] for k in ("gamma_m", "n_gamma", "observe_current", "corrections")}}


def _ras_replan_problem(horizon: HorizonConfig, n_gamma: int) -> str | None:
    """In "ras" each decision is flown for Δ / n_gamma: a whole number of the cloud's path samples."""
    sample = horizon.segment_s / horizon.substeps_per_segment
    k = horizon.delta_s / n_gamma / sample
    if abs(k - round(k)) > 1e-6 or round(k) < 1:
        steps = horizon.substeps_per_segment * horizon.segments
        ok = [d for d in range(1, min(steps, MAX_N_GAMMA) + 1) if steps % d == 0]
        return (f"a divisor of the {steps} path-sample intervals per Δ ({steps + 1} samples with the start; "
                f"Δ / n_gamma = {horizon.delta_s / n_gamma:.6g} s is not a multiple of the cloud's path sample "
                f"time {sample:.6g} s): one of {ok}")
    return None


def check_ras(cfg: "VehicleConfig", mode_override: str | None = None) -> None:
    """The cross-field checks of [runtime.ras], for the mode flown (ConfigError naming the key):
    Δ / n_gamma a whole number of path samples, and observe_current on with gamma_m = "auto".
    The reader runs them when runtime.mode = "ras"; asmpc-run again for --mode ras."""
    if _mode(cfg.runtime, mode_override) != "ras":
        return
    why = _ras_replan_problem(cfg.horizon, cfg.runtime.n_gamma)
    if why:
        raise ConfigError(cfg.source, "runtime.ras.n_gamma", cfg.runtime.n_gamma, why)
    if cfg.runtime.gamma_m == "auto" and not cfg.runtime.observe_current:
        raise ConfigError(cfg.source, "runtime.ras.observe_current", False,
                          "true with runtime.ras.gamma_m = 'auto' (γ is estimated by the on-line current observer)")


def _ras(rt: "_Reader") -> dict:
    """runtime.mode and [runtime.ras] (read, and their values checked, in either mode)."""
    mode = rt.string("mode", "as", choices=RUNTIME_MODES)
    ras = rt.table("ras", required=False)
    g = ras.get("gamma_m", 0.0)
    if isinstance(g, str):
        if g != "auto":
            raise ras.error("gamma_m", g, "a number >= 0 m or the string 'auto' (γ estimated on line)")
    elif not _num_ok(g) or g < 0 or g > MAX_WORLD_M:
        raise ras.error("gamma_m", g, f"a number >= 0 and <= {_fmt(MAX_WORLD_M)} m, or the string 'auto' "
                        "(γ estimated on line)")
    else:
        g = float(g)
    n_gamma = int(ras.number("n_gamma", 3, integer=True, low=1, high=MAX_N_GAMMA))
    observe = ras.boolean("observe_current", True)
    corrections = ras.string("corrections", "redecide", choices=RAS_CORRECTIONS)
    ras.check_unknown()
    return {"mode": mode, "gamma_m": g, "n_gamma": n_gamma, "observe_current": observe, "corrections": corrections}


def _multiple(a: float, b: float) -> bool:
    return abs(a / b - round(a / b)) < 1e-9 and round(a / b) >= 1


def _constraints(v: "_Reader", n: int, target: TargetConfig, limits):
    """[[value.obstacles]] (circles on axes 0, 1 in the target frame) and a state box."""
    from asmpc.models.constraints import Constraints
    raw = v.get("obstacles", [])
    if not isinstance(raw, list):
        raise v.error("obstacles", raw, "an array of tables [[value.obstacles]]")
    if len(raw) > 1000:
        raise v.error("obstacles", f"{len(raw)} obstacles", "at most 1000 compiled obstacles")
    obs = []
    for i, o in enumerate(raw):
        if not isinstance(o, dict):
            raise v.error(f"obstacles[{i}]", o, "a table with center = [x, y] and radius")
        if n < 2:
            raise v.error(f"obstacles[{i}]", o, "no obstacles for a model with fewer than 2 state axes")
        r = _Reader(o, v.source, v.key(f"obstacles[{i}]."))
        c = r.vector("center", 2, low=-MAX_WORLD_M, high=MAX_WORLD_M)
        rad = r.number("radius", low=0, low_open=True, high=MAX_WORLD_M, unit="m")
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
        lo = v.vector("state_lower", n, low=-MAX_WORLD_M, high=MAX_WORLD_M)
        hi = v.vector("state_upper", n, low=-MAX_WORLD_M, high=MAX_WORLD_M)
        if not all(h > l for l, h in zip(lo, hi)):
            raise v.error("state_upper", hi, "each upper bound > its lower bound (value.state_lower)")
    if not obs and lo is None:
        return None
    return Constraints(tuple(obs), tuple(map(float, lo)) if lo else None, tuple(map(float, hi)) if hi else None)


def _parameters_files(m: _Reader, cls) -> dict:
    """``model.parameters_file``: a path (or a list of paths) to TOML files with a ``[parameters]``
    table, as ``asmpc-identify`` writes them; relative paths are relative to the config file. Their
    values are checked against the model's ranges (errors name the parameters file and its key);
    a later file overrides an earlier one, and ``[model.parameters]`` overrides them all."""
    raw = m.get("parameters_file", None)
    if raw is None:
        return {}
    paths = raw if isinstance(raw, list) else [raw]
    if not paths or not all(isinstance(x, str) and x for x in paths):
        raise m.error("parameters_file", raw, "a path (string) or a list of paths to TOML files with a [parameters] "
                                              "table (asmpc-identify -o PARAMS.toml)")
    base = Path(m.source).parent
    out: dict = {}
    for x in paths:
        path = Path(x) if Path(x).is_absolute() else base / x
        try:
            src, _, data = _parse_toml(path, None)
        except ConfigError as e:
            what = e.expected if e.value == str(path) else f"{e.value}: {e.expected}"
            raise m.error("parameters_file", raw, f"a readable TOML parameters file ({path}: {what})") from None
        f = _Reader(data, src)
        table = f.table("parameters")                   # ConfigError naming the file when absent
        for k in table.data:
            if k not in cls.parameter_ranges:
                close = _did_you_mean(str(k), cls.parameter_ranges)
                raise ConfigError(src, table.key(str(k)), table.data[k],
                                  f"a parameter of model {cls.name!r} (" +
                                  (f"did you mean {close!r}? " if close else "") +
                                  f"its parameters: {', '.join(cls.parameter_ranges)}; the file is "
                                  f"model.parameters_file of {m.source})")
            rng = cls.parameter_ranges[k]
            out[k] = table.number(k, low=rng.low, high=rng.high, low_open=rng.low_open, integer=rng.integer,
                                  unit=rng.unit)
    return out


def _model(r: _Reader, channel: str | None = None):
    """[model]: a registered model the runtime can fly, with parameters in the model's ranges
    (``channel`` "depth": a model the depth channel's runtime can fly)."""
    m = r.table("model")
    name = m.string("name", choices=sorted(MODELS))
    cls = MODELS[name]
    from asmpc.online.tables import CHANNEL_INVARIANCE, SUPPORTED_INVARIANCE   # the runtime's own rules
    if channel is not None and getattr(cls, "channel", None) != channel:
        fit = sorted(k for k, c in MODELS.items() if getattr(c, "channel", None) == channel)
        raise m.error("name", name, f"a model of the {channel} channel ({', '.join(map(repr, fit))}): the channel "
                                    f"steps on {CHANNEL_INVARIANCE}-invariant clouds and {name!r} has invariance "
                                    f"{cls.invariance!r}")
    if channel is None and cls.invariance not in SUPPORTED_INVARIANCE:
        flyable = sorted(k for k, c in MODELS.items() if c.invariance in SUPPORTED_INVARIANCE)
        raise m.error("name", name,
                      f"a model the runtime can fly ({', '.join(map(repr, flyable))}): the runtime steps only on "
                      f"{'/'.join(SUPPORTED_INVARIANCE)}-invariant clouds and {name!r} has invariance "
                      f"{cls.invariance!r}; " + (
                          f"it is the model of a decoupled channel: put it under [depth.model] of a vehicle "
                          f"config (docs/depth.md)" if cls.invariance == CHANNEL_INVARIANCE else
                          "it is a reference model for checking the DP from Python "
                          "(asmpc.offline.ValueProblem, asmpc.verification), not an asmpc-build target"))
    p = m.table("parameters", required=False)
    defaults = {f.name: (_MISSING if f.default is MISSING else f.default) for f in fields(cls)}
    for k, v in _parameters_files(m, cls).items():
        defaults[k] = v                     # a parameters file's value, unless [model.parameters] gives one
    params = {}
    for k, rng in cls.parameter_ranges.items():
        params[k] = p.number(k, defaults.get(k, _MISSING), low=rng.low, high=rng.high, low_open=rng.low_open,
                             integer=rng.integer, unit=rng.unit)
    p.check_unknown()
    m.check_unknown()
    try:
        model = make_model(name, params)
    except (TypeError, ValueError) as e:
        raise m.error("parameters", p.data, f"parameters of model {name!r} that fit together: {e}") from None
    return model


def _dp_bytes(model, grid: GridSpec, n_controls: int, state_cost, dtype: str) -> int:
    """Peak DP memory; the same formula as asmpc.offline.value.estimate_bytes (a test checks
    they agree), computed here without importing JAX."""
    cells, n = grid.size, grid.ndim
    item = 8 if dtype == "float64" else 4
    values = 8 * cells * item
    inv = [a for a in getattr(model, "translation_axes", ()) if not grid.periodic[a] and state_cost[a] == 0.0]
    if not inv:
        stencils = n_controls * cells * (n + 1) * (4 + item) + n_controls * cells * item
        work = n_controls * cells * (n + 1) * item + 4 * cells * (3 * n + 6) * 8
        return int(stencils + work + values)
    return int((n + 1) * cells * item * 2 + values + cells * 8)


def _memory_limit(max_memory_gb: float) -> int:
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 1 << 62
    return int(min(max_memory_gb * (1 << 30), 0.8 * phys))


def estimate_work(cfg: "VehicleConfig") -> WorkEstimate:
    """Sizes of a build of ``cfg``, from the config alone (nothing is allocated)."""
    h, v = cfg.horizon, cfg.value
    nu = int(np.prod(cfg.control_levels, dtype=object))
    nu_dp = int(np.prod(cfg.dp_levels, dtype=object))
    seq = nu ** h.segments
    ref = int(np.prod(cfg.cloud.reference_levels, dtype=object)) ** h.segments
    sub = h.substeps_per_segment
    P = cfg.cloud.n_slices                 # every slice integrates every sequence; the reference: the middle slice
    steps = (P * seq + ref) * h.segments * sub
    n = len(cfg.model.state_names)
    cloud_bytes = (P * seq + ref) * (h.segments * sub + 1) * (n + 1) * 8
    cells = v.grid.size
    dp = _dp_bytes(cfg.dp_model, v.grid, nu_dp, cfg.dp_cost.state, v.dtype)
    if v.horizon_s is not None:
        dp += (int(round(v.horizon_s / h.delta_s)) + 1) * cells * 8
    return WorkEstimate(controls=nu, sequences=seq, reference_sequences=ref, cloud_steps=steps,
                        cloud_bytes=cloud_bytes, cells=cells, transitions=cells * nu_dp,
                        dp_rk4=cells * nu_dp * v.substeps, dp_bytes=dp,
                        memory_limit_bytes=_memory_limit(v.max_memory_gb), min_sweeps=_min_sweeps(cfg))


def _min_sweeps(cfg) -> int:
    """Sweeps before "reachable" can travel from the target to the grid's farthest node: each
    sweep moves information at most rate_i x dt_s along axis i (first-exit problems only)."""
    if cfg.target.kind == "none" or cfg.value.horizon_s is not None:
        return 0
    g = cfg.value.grid
    rates = cfg.dp_model.rate_bounds(g.lower, g.upper)
    need = 0.0
    for i in range(g.ndim):
        extent = math.pi if g.periodic[i] else max(abs(g.lower[i]), abs(g.upper[i]))
        if rates[i] > 0:
            need = max(need, extent / (rates[i] * cfg.value.dt_s))
    return int(math.ceil(min(need, 1e15)))      # a subnormal rate or dt_s gives inf: capped, then refused


def check_work(cfg: "VehicleConfig") -> WorkEstimate:
    """Refuse a config whose build would exceed a cap, naming the key to change; returns the
    estimate. Called by :func:`load_vehicle_config` and again by the compiler before any work."""
    w = estimate_work(cfg)
    src = cfg.source
    levels = list(cfg.control_levels)
    if w.controls > MAX_CONTROLS:
        raise ConfigError(src, "controls.levels", levels,
                          f"at most {MAX_CONTROLS} controls in Ω_ε (prod(levels) = {w.controls})")
    if w.sequences > MAX_SEQUENCES:
        raise ConfigError(src, "controls.levels", levels,
                          f"fewer sequences: {w.controls}^{cfg.horizon.segments} (horizon.segments) = "
                          f"{w.sequences} > {MAX_SEQUENCES:,}")
    if w.reference_sequences > MAX_SEQUENCES:
        raise ConfigError(src, "cloud.reference_levels", list(cfg.cloud.reference_levels),
                          f"fewer reference sequences: {w.reference_sequences} > {MAX_SEQUENCES:,}")
    if w.cloud_steps > MAX_CLOUD_STEPS:
        raise ConfigError(src, "horizon.integration_step_s", cfg.horizon.integration_step_s,
                          f"a coarser step or fewer sequences: the clouds need {w.cloud_steps:.3g} RK4 steps "
                          f"> {MAX_CLOUD_STEPS:.3g}")
    if w.dp_bytes + w.cloud_bytes > w.memory_limit_bytes:
        raise ConfigError(src, "value.points", list(cfg.value.grid.shape),
                          f"a build that fits the memory allowed: about {(w.dp_bytes + w.cloud_bytes) / 2**30:.2f} GiB "
                          f"(DP {w.dp_bytes / 2**30:.2f}, clouds {w.cloud_bytes / 2**30:.2f}) > "
                          f"{w.memory_limit_bytes / 2**30:.2f} GiB (value.max_memory_gb or 80% of physical memory); "
                          f"coarsen the grid or use fewer controls")
    if w.cells > MAX_CELLS:
        raise ConfigError(src, "value.points", list(cfg.value.grid.shape),
                          f"at most {MAX_CELLS:.3g} grid nodes (got {w.cells:.3g})")
    if w.transitions > MAX_TRANSITIONS:
        raise ConfigError(src, "value.points", list(cfg.value.grid.shape),
                          f"fewer grid nodes x controls: {w.cells} x {w.transitions // max(1, w.cells)} = "
                          f"{w.transitions:.3g} "
                          f"> {MAX_TRANSITIONS:.3g} (or fewer controls.levels)")
    if w.dp_rk4 > MAX_DP_RK4:
        raise ConfigError(src, "value.substeps", cfg.value.substeps,
                          f"fewer substeps: grid nodes x controls x substeps = {w.dp_rk4:.3g} > {MAX_DP_RK4:.3g}")
    return w


def _check_target_nodes(v: _Reader, grid: GridSpec, target: TargetConfig, constraints, model):
    """The target set must contain a grid node that no compiled constraint blocks. Exact for
    the product grid: containment is monotone in |x_i|, so the (at most 64) axis values nearest
    the set's centre per axis are enumerated."""
    if target.kind == "none":
        return
    from asmpc.numerics.se2 import wrap_angle
    cand, capped = [], False
    for i, a in enumerate(grid.axes()):
        if target.kind == "pose" and i == 2:
            d, tol = np.abs(wrap_angle(a)), target.heading_tolerance_rad
        elif target.kind == "pose" and i > 2:       # velocity axes of a "full" grid: the set does not constrain them
            d, tol = np.abs(a), math.inf
        else:
            d, tol = np.abs(a), (target.position_tolerance_m if target.kind == "pose" else target.radius)
        order = np.argsort(d, kind="stable")
        sel = order[d[order] <= tol + 1e-12]
        capped |= len(sel) > 64
        cand.append(a[sel[:64]])
    if all(len(c) for c in cand):
        nodes = np.stack([m.ravel() for m in np.meshgrid(*cand, indexing="ij")], axis=-1)
        inside = np.asarray(target.contains(nodes))
        if inside.any():
            if constraints is not None and constraints.active and not capped:
                if not (inside & ~np.asarray(constraints.violated(nodes))).any():
                    raise v.error("obstacles", "(compiled obstacles / state bounds)",
                                  "constraints that leave a grid node of the target set free (every node of "
                                  "the target set is blocked by value.obstacles or value.state_lower/upper)")
            return
    spacing = ", ".join(f"{model.state_names[i]} {s:.3g}" for i, s in enumerate(grid.spacing))
    key = "target.position_tolerance_m" if target.kind == "pose" else "target.radius"
    raise ConfigError(v.source, "value.points", list(grid.shape),
                      f"a grid with a node inside the target set (spacing {spacing}; none lies within the "
                      f"target): refine value.points, shift value.lower/upper or widen {key}")


def _slices(cl: _Reader, model, velocity_axes) -> dict:
    """[cloud.slices]: the grid of initial velocities the cloud is stored for (one entry per
    velocity axis); required for a model with velocity axes, refused for one without."""
    if not velocity_axes:
        if "slices" in cl.data:
            raise cl.error("slices", cl.data["slices"], f"no [cloud.slices] for model {model.name!r}: it has no "
                                                        "velocity axes (one cloud, P = 1)")
        return {}
    sl = cl.table("slices")
    names = [model.state_names[a] for a in velocity_axes]
    k = len(velocity_axes)
    what = "one per velocity axis: " + ", ".join(names)
    limits = model.state_limits()
    lower = sl.vector("lower", k, what=what)
    upper = sl.vector("upper", k, what=what)
    points = sl.vector("points", k, integer=True, low=1, high=MAX_SLICE_POINTS, what=what)
    for j, a in enumerate(velocity_axes):
        lo_a, hi_a = limits[a]
        for name, vec in (("lower", lower), ("upper", upper)):
            if not lo_a <= vec[j] <= hi_a:
                raise sl.error(name, vec, f"axis {names[j]} within the model's range [{lo_a:g}, {hi_a:g}] "
                                          f"{model.state_units[a]}")
        if points[j] > 1 and not upper[j] > lower[j]:
            raise sl.error("upper", upper, f"upper > lower on axis {names[j]} ({points[j]} points)")
        if points[j] == 1 and upper[j] != lower[j]:
            raise sl.error("upper", upper, f"upper = lower on axis {names[j]} (1 point)")
    P = int(np.prod(points, dtype=object))
    if P > MAX_SLICES:
        raise sl.error("points", points, f"at most {MAX_SLICES} slices in all (prod(points) = {P})")
    out = {"slice_lower": tuple(map(float, lower)), "slice_upper": tuple(map(float, upper)),
           "slice_points": tuple(int(x) for x in points),
           "selection": sl.string("selection", "interpolate", choices=("interpolate", "nearest")),
           "merge": sl.string("merge", "union", choices=("union", "middle"))}
    sl.check_unknown()
    return out


def load_vehicle_config(path, text: str | None = None, runtime_mode: str | None = None) -> VehicleConfig:
    """Read and validate a vehicle config; raises :class:`ConfigError` (never anything else).
    ``runtime_mode`` ("as" | "ras"): the mode that will be flown when it overrides runtime.mode
    (asmpc-run --mode): the [runtime.ras] cross-checks run for that mode."""
    source, text, data = _parse_toml(path, text)
    return _vehicle(_Reader(data, source), source, text, runtime_mode)


def _vehicle(r: _Reader, source: str, text: str, runtime_mode: str | None = None,
             channel: str | None = None, mode_of: str | None = None) -> VehicleConfig:
    """A vehicle config from the table ``r`` (the file's root, or with ``channel`` = "depth" its
    [depth] table: a decoupled channel with its own model and tables, :func:`_depth`; with
    ``mode_of`` = a set name, the main config merged with ``[modes.<name>]``, :func:`_modes`)."""
    data = r.data
    model = _model(r, channel)
    n = len(model.state_names)
    nu = len(model.control_names)
    lo_u, hi_u = model.control_bounds()

    c = r.table("controls")
    levels = tuple(c.vector("levels", nu, integer=True, low=1, high=MAX_CONTROLS))
    for i in range(nu):
        fixed = lo_u[i] == hi_u[i]
        if levels[i] == 1 and not fixed:
            raise c.error("levels", list(levels),
                          f">= 2 values on axis {model.control_names[i]} (it spans {lo_u[i]:g}..{hi_u[i]:g} "
                          f"{model.control_units[i]}; 1 value is allowed only for an axis fixed on purpose, "
                          f"i.e. whose bounds are equal)")
        if levels[i] > 1 and fixed:
            raise c.error("levels", list(levels),
                          f"1 value on axis {model.control_names[i]} (its bounds are equal: {lo_u[i]:g})")
    c.check_unknown()

    h = r.table("horizon")
    delta = float(h.number("delta_s", low=0, low_open=True, high=1000.0, unit="s"))
    segments = int(h.number("segments", integer=True, low=1, high=8))
    step = float(h.number("integration_step_s", low=1e-4, high=MAX_TIME_S, unit="s"))
    if step > delta / segments * (1 + 1e-9):
        raise h.error("integration_step_s", step,
                      f"a step <= one segment, horizon.delta_s / horizon.segments = {delta / segments:g} s")
    horizon = HorizonConfig(delta, segments, step)
    n_controls = int(np.prod(levels, dtype=object))
    if n_controls > MAX_CONTROLS:
        raise c.error("levels", list(levels), f"at most {MAX_CONTROLS} controls in Ω_ε (prod(levels) = {n_controls})")
    if n_controls ** segments > MAX_SEQUENCES:
        raise c.error("levels", list(levels), f"fewer sequences: {n_controls}^{segments} (horizon.segments) = "
                                              f"{n_controls ** segments} > {MAX_SEQUENCES:,}")
    if round(horizon.segment_s / step) > MAX_SUBSTEPS_PER_SEGMENT:
        raise h.error("integration_step_s", step,
                      f"at most {MAX_SUBSTEPS_PER_SEGMENT} RK4 steps per segment ({horizon.segment_s:g} s)")
    h.check_unknown()

    k = r.table("cost")
    cost = QuadraticRunningCost(
        time=float(k.number("time", 1.0, low=0, high=MAX_WEIGHT)),
        state=tuple(float(x) for x in k.vector("state", n, [0.0] * n, low=0, high=MAX_WEIGHT)),
        control=tuple(float(x) for x in k.vector("control", nu, [0.0] * nu, low=0, high=MAX_WEIGHT)))
    terminal = tuple(float(x) for x in k.vector("terminal", n, [0.0] * n, low=0, high=MAX_WEIGHT))
    k.check_unknown()
    if model.invariance == "se2" and cost.depends_on_state:
        raise ConfigError(source, "cost.state", list(cost.state),
                          "zeros for an SE(2)-invariant model (the cloud's running cost must not depend on pose)")

    tt = r.table("target")
    if channel is not None and tt.data.get("kind", "none") != "none":
        raise tt.error("kind", tt.data.get("kind"), f"'none' for the {channel} channel: it regulates the depth "
                                                    "(an infinite-horizon cost with a weight on z), it has no target set")
    target = _target(tt, model, "none" if channel is not None else None)
    tt.check_unknown()
    if target.kind != "none" and cost.time == 0.0 and not any(cost.control) and not cost.depends_on_state:
        raise ConfigError(source, "cost.time", cost.time,
                          "a running cost > 0 (cost.time, cost.control or cost.state): with a zero cost every "
                          "path is free and V = 0 everywhere")

    v = r.table("value")
    velocity_axes = tuple(getattr(getattr(model, "symmetry", None), "velocity_axes", ()))
    state = v.string("state", "pose" if velocity_axes and hasattr(model, "kinematic_reduction") else "full",
                     choices=("pose", "full"))
    dp_levels = None
    if state == "pose":
        if not velocity_axes:
            raise v.error("state", state, f"'full' for model {model.name!r}: it has no velocity axes (its state "
                                          "is the pose)")
        if not hasattr(model, "kinematic_reduction"):
            raise v.error("state", state, f"'full': model {model.name!r} has no kinematic_reduction()")
        dp_model = model.kinematic_reduction()
        dp_lo, dp_hi = dp_model.control_bounds()
        dp_levels = tuple(v.vector("controls", len(dp_model.control_names), [5, 3], integer=True, low=1,
                                   high=MAX_CONTROLS,
                                   what="Ω_ε levels of the kinematic reduction: " +
                                        ", ".join(dp_model.control_names)))
        for i in range(len(dp_levels)):
            if (dp_levels[i] == 1) != (dp_lo[i] == dp_hi[i]):
                raise v.error("controls", list(dp_levels),
                              f">= 2 levels on {dp_model.control_names[i]} of the kinematic reduction "
                              f"(it spans {dp_lo[i]:g}..{dp_hi[i]:g}; 1 level only where the bounds are equal)")
        if int(np.prod(dp_levels, dtype=object)) > MAX_CONTROLS:
            raise v.error("controls", list(dp_levels), f"at most {MAX_CONTROLS} controls in the DP's Ω_ε")
        if cost.time <= 0.0 and target.kind != "none":
            raise ConfigError(source, "cost.time", cost.time,
                              "a time cost > 0 with value.state = 'pose' (the pose-only DP uses cost.time alone; "
                              "state and control weights are dropped)")
    else:
        if "controls" in v.data:
            raise v.error("controls", v.data["controls"], "no value.controls with value.state = 'full' (the DP "
                                                          "uses controls.levels of the vehicle)")
        dp_model = model
    nd = len(dp_model.state_names)
    limits = dp_model.state_limits()
    lower = v.vector("lower", nd, what="one per axis of the value grid: " + ", ".join(dp_model.state_names))
    upper = v.vector("upper", nd, what="one per axis of the value grid: " + ", ".join(dp_model.state_names))
    for name, vec in (("lower", lower), ("upper", upper)):
        for i in range(nd):
            lo_i, hi_i = limits[i]
            if not lo_i <= vec[i] <= hi_i:
                raise v.error(name, vec, f"axis {dp_model.state_names[i]} within the model's range "
                                         f"[{lo_i:g}, {hi_i:g}] {dp_model.state_units[i]}")
    shape = v.vector("points", nd, integer=True, low=2, high=100_000)
    periodic = v.bools("periodic", nd, [i in dp_model.heading_axes for i in range(nd)])
    for i in range(nd):
        if not upper[i] > lower[i]:
            raise v.error("upper", upper, f"each upper bound > its lower bound (axis {dp_model.state_names[i]})")
    for i in range(nd):
        if periodic[i] and i not in dp_model.heading_axes:
            raise v.error("periodic", periodic, f"periodic only on heading axes ({dp_model.state_names[i]} is not one)")
    for i in dp_model.heading_axes:
        if periodic[i] and not math.isclose(upper[i] - lower[i], 2 * math.pi, rel_tol=1e-6):
            raise v.error("upper", upper, f"heading axis {dp_model.state_names[i]} spanning 2π (periodic)")
    grid = GridSpec(tuple(map(float, lower)), tuple(map(float, upper)), tuple(shape), tuple(periodic))
    dt = float(v.number("dt_s", low=0, low_open=True, high=1000.0, unit="s"))
    rates = dp_model.rate_bounds(grid.lower, grid.upper)
    for i in range(nd):
        if periodic[i]:
            continue
        half = 0.5 * (upper[i] - lower[i])
        if rates[i] * dt > half:
            raise v.error("dt_s", dt,
                          f"a DP step that stays inside the grid: in {dt:g} s axis {dp_model.state_names[i]} moves "
                          f"up to {rates[i] * dt:.3g} {dp_model.state_units[i]}, more than half the grid's extent "
                          f"({half:.3g}); a step <= {half / rates[i]:.3g} s")
    substeps = int(v.number("substeps", 2, integer=True, low=1, high=MAX_DP_SUBSTEPS))
    max_it = int(v.number("max_iterations", 1000, integer=True, low=1, high=MAX_ITERATIONS))
    value = ValueConfig(
        grid=grid, dt_s=dt, substeps=substeps, max_iterations=max_it,
        tolerance=float(v.number("tolerance", 1e-6, low=0, low_open=True, high=1e6)),
        v_max=float(v.number("v_max", 1000.0, low=0, low_open=True, high=1e12)),
        dtype=v.string("dtype", "float64", choices=("float64", "float32")),
        max_memory_gb=float(v.number("max_memory_gb", 8.0, low=0, low_open=True, high=1e5, unit="GiB")),
        constraints=_constraints(v, nd, target, limits),
        horizon_s=None,
        allow_unconverged=v.boolean("allow_unconverged", False),
        state=state, controls=dp_levels)
    hz = v.get("horizon_s", None)
    if hz is not None:
        hz = float(v.number("horizon_s", low=0, low_open=True, high=MAX_TIME_S, unit="s"))
        if not _multiple(hz, horizon.delta_s):
            raise v.error("horizon_s", hz, f"a multiple of horizon.delta_s ({horizon.delta_s} s)")
        if not _multiple(horizon.delta_s, value.dt_s):
            raise v.error("dt_s", value.dt_s, f"a divisor of horizon.delta_s ({horizon.delta_s} s) for a finite horizon")
        if hz / dt > MAX_ITERATIONS:
            raise v.error("horizon_s", hz, f"at most {MAX_ITERATIONS} DP steps of value.dt_s = {dt:g} s")
        value = ValueConfig(**{**value.__dict__, "horizon_s": hz})
    if hz is None and target.kind == "none" and any(terminal):
        raise k.error("terminal", list(terminal), "zeros unless value.horizon_s sets a finite horizon")
    v.check_unknown()
    if channel is not None and value.constraints is not None and value.constraints.obstacles:
        raise v.error("obstacles", [list(o) for o in value.constraints.obstacles],
                      f"no compiled obstacles in the {channel} channel (its state is not a plane)")
    if channel is not None and hasattr(model, "pitch_max_rad"):
        value = ValueConfig(**{**value.__dict__, "constraints": _pitch_box(value.constraints, model, nd)})
    _check_target_nodes(v, grid, target, value.constraints, dp_model)

    cl = r.table("cloud", required=False)
    res = cl.vector("merge_resolution", n, [0.05] * n, low=0, high=MAX_WORLD_M)
    if any(0 < x < 1e-6 for x in res):
        raise cl.error("merge_resolution", res, "cells of 0 (keep the axis exact) or >= 1e-6 "
                       "(smaller ones overflow the cell index and collapse the cloud)")
    ref = cl.vector("reference_levels", nu, [2 * x - 1 if x > 1 else 1 for x in levels], integer=True, low=1,
                    high=MAX_CONTROLS)
    for i in range(nu):
        if ref[i] < levels[i] or (ref[i] > 1 and lo_u[i] == hi_u[i]):
            raise cl.error("reference_levels", ref,
                           f"at least controls.levels {list(levels)} per axis (a denser Ω_ε), "
                           f"and 1 on an axis whose bounds are equal")
    slices = _slices(cl, model, velocity_axes)
    cloud = CloudConfig(tuple(map(float, res)), tuple(ref),
                        float(cl.number("heading_scale_m", 1.0, low=0, high=MAX_WORLD_M)), **slices,
                        margins=cl.boolean("margins", False),
                        intermediate=int(cl.number("intermediate", 1, integer=True, low=1, high=64)))
    if cloud.intermediate > 1:
        samples = horizon.segments * horizon.substeps_per_segment
        if samples % cloud.intermediate:
            raise cl.error("intermediate", cloud.intermediate,
                           f"a divisor of the cloud's {samples} path-sample intervals per Δ ({samples + 1} samples "
                           f"with the start; horizon.segments x "
                           f"substeps per segment), so every intermediate time jΔ/N is a path sample")
        if not cloud.margins:
            raise cl.error("intermediate", cloud.intermediate, "cloud.margins = true as well (RAS-MPC's "
                           "corrections use the intermediate clouds' margins)")
    cl.check_unknown()

    backward = None
    if "backward" in data:
        b = r.table("backward")
        bt = _target(b, model, "pose" if model.invariance == "se2" else "ball")
        if bt.kind == "none":
            raise b.error("kind", "none", "'pose' or 'ball': the set C to reach")
        backward = BackwardConfig(bt, float(b.number("horizon_s", low=0, low_open=True, high=MAX_TIME_S, unit="s")))
        b.check_unknown()

    rt = r.table("runtime", required=False)
    default_fb = [0.0 if lo_u[i] <= 0.0 <= hi_u[i] else float(lo_u[i]) for i in range(nu)]
    fb = rt.vector("fallback_control", nu, default_fb)
    for i in range(nu):
        if not lo_u[i] - 1e-12 <= fb[i] <= hi_u[i] + 1e-12:
            raise rt.error("fallback_control", fb, f"controls inside the bounds {lo_u.tolist()} .. {hi_u.tolist()}")
    runtime = RuntimeConfig(float(rt.number("budget_us", 2000.0, low=0, low_open=True, high=1e7, unit="µs")),
                            int(rt.number("chunk_size", 256, integer=True, low=1, high=10_000_000)),
                            tuple(map(float, fb)),
                            float(rt.number("obstacle_margin_m", 0.5, low=0, high=MAX_WORLD_M, unit="m")),
                            _replan(rt, horizon), **_ras(rt))
    rt.check_unknown()
    if channel is not None:
        _check_channel(r, channel, model, cost, target, value, backward, runtime)
        depth = None
    else:
        depth = _depth(r.table("depth"), source, text) if "depth" in data else None
        if depth is not None and not tuple(getattr(getattr(model, "symmetry", None), "velocity_axes", ()) or ()):
            raise ConfigError(source, "depth", "[depth]", f"a vehicle with a surge-speed state for the depth channel "
                                                          f"(the plant couples the planes through it); model "
                                                          f"{model.name!r} has no velocity axes")
        r.used.add("depth")                  # listed among the known tables of an unknown-key error
    if channel is None and mode_of is None:
        r.used.update(("modes", "hybrid"))   # read below, once the vehicle's own sections are checked
    r.check_unknown()
    cfg = VehicleConfig(source, text, model, levels, horizon, cost, target, value, cloud, runtime,
                        terminal, backward, depth)
    check_ras(cfg, runtime_mode)
    w = check_work(cfg)
    if max_it < w.min_sweeps:
        raise v.error("max_iterations", max_it,
                      f">= {w.min_sweeps}: each sweep moves 'reachable' at most rate x value.dt_s along an axis, "
                      f"so {max_it} sweeps cannot reach the grid's far side; raise it or raise value.dt_s")
    if channel is None and mode_of is None and ("modes" in data or "hybrid" in data):
        modes = _modes(r, cfg, runtime_mode) if "modes" in data else {}
        binding = _place_tables(r, modes)
        cfg = VehicleConfig(**{**{f.name: getattr(cfg, f.name) for f in fields(cfg)}, "modes": modes,
                               "place_tables": binding})
    return cfg


#: the sections of the vehicle config a table set ``[modes.<name>]`` may override
MODE_SECTIONS = ("model", "controls", "horizon", "cost", "target", "value", "cloud", "runtime")
#: table-set names the artifact already uses (the default tables, the decoupled channels)
RESERVED_SET_NAMES = ("main", "depth")


def _merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s keys replacing its own, sub-tables merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def _mode_canonical(m: "VehicleConfig") -> dict:
    c = m.canonical()
    for k in ("canonical_version", "backward"):
        c.pop(k, None)
    return c


def _modes(r: _Reader, main: "VehicleConfig", runtime_mode: str | None) -> dict:
    """[modes.<name>]: table sets of the same vehicle. Each is the main config with the set's
    sections merged over it (key by key), read and checked as a vehicle config whose keys are
    named ``modes.<name>.<section>.<key>``; a set flies the vehicle's model (same name, so the
    same states and controls; only ``model.parameters`` may change, within the vehicle's
    control bounds), keeps the vehicle's ``value.state`` and runtime mode, and has no
    finite horizon."""
    from asmpc.artifacts_schema.layout import TABLE_NAME
    mr = r.table("modes")
    out = {}
    for name in mr.data:
        mr.used.add(name)
        key = f"modes.{name}"
        raw = mr.data[name]
        if not isinstance(name, str) or not TABLE_NAME.fullmatch(name) or name in RESERVED_SET_NAMES or \
                re.search(r"_t\d+of\d+$", name):
            raise ConfigError(r.source, key, f"[{key}]", "a table-set name of letters, digits and '_' (at most 64), "
                              f"not {' or '.join(map(repr, RESERVED_SET_NAMES))} and not ending in _t<j>of<N> "
                              "(the names of intermediate clouds)")
        if not isinstance(raw, dict):
            raise ConfigError(r.source, key, raw, "a table [" + key + "] of section overrides")
        if not raw:
            raise ConfigError(r.source, key, raw, "at least one section to override (" + ", ".join(MODE_SECTIONS) +
                              "): an empty set would be the main tables again")
        for sec, v in raw.items():
            if sec not in MODE_SECTIONS:
                close = _did_you_mean(str(sec), MODE_SECTIONS)
                raise ConfigError(r.source, f"{key}.{sec}", v, "a section a table set may override (" +
                                  ", ".join(MODE_SECTIONS) + ")" + (f"; did you mean {close!r}?" if close else ""))
            if not isinstance(v, dict):
                raise ConfigError(r.source, f"{key}.{sec}", v, f"a table [{key}.{sec}]")
        mm = raw.get("model", {})
        if "name" in mm and mm["name"] != main.model.name:
            raise ConfigError(r.source, f"{key}.model.name", mm["name"],
                              f"{main.model.name!r}, the vehicle's model: a table set flies the same vehicle "
                              f"(same states and controls); only [{key}.model.parameters] may change")
        rt = raw.get("runtime", {})
        for k in ("mode", "ras"):
            if k in rt:
                raise ConfigError(r.source, f"{key}.runtime.{k}", rt[k],
                                  "no runtime mode in a table set: every set flies in the run's mode "
                                  "(runtime.mode of the vehicle, or asmpc-run --mode)")
        base = {k: v for k, v in r.data.items() if k not in ("modes", "hybrid", "depth", "backward")}
        merged = _merge(base, raw)
        sub = _vehicle(_Reader(merged, r.source, key + "."), r.source, main.text, runtime_mode, mode_of=name)
        lo, hi = (np.asarray(b, float) for b in main.model.control_bounds())
        slo, shi = (np.asarray(b, float) for b in sub.model.control_bounds())
        if np.any(slo < lo - 1e-12) or np.any(shi > hi + 1e-12):
            raise ConfigError(r.source, f"{key}.model.parameters", mm.get("parameters", {}),
                              f"control bounds within the vehicle's {lo.tolist()} .. {hi.tolist()} (a table set "
                              f"may restrict the vehicle, never extend it; the set's are {slo.tolist()} .. "
                              f"{shi.tolist()})")
        if sub.value.state != main.value.state:
            raise ConfigError(r.source, f"{key}.value.state", sub.value.state,
                              f"{main.value.state!r}, the vehicle's: every table set's V is over the same state "
                              "axes (the controllers of the modes are swapped on line)")
        if sub.value.horizon_s is not None:
            raise ConfigError(r.source, f"{key}.value.horizon_s", sub.value.horizon_s,
                              "no finite horizon in a table set (not built for table sets)")
        out[name] = sub
    return out


def _place_tables(r: _Reader, modes: dict) -> dict:
    """[hybrid] tables = { <supervisor place> = "<set>" }: the table set each place flies."""
    from asmpc.online.automata import supervisor as sup
    h = r.table("hybrid", required=False)
    raw = h.get("tables", {})
    if not isinstance(raw, dict):
        raise h.error("tables", raw, "a table { <place> = \"<table set>\" }")
    places = [p.name for p in sup.PLACES if not p.final]
    out = {}
    for place, name in raw.items():
        if place not in places:
            close = _did_you_mean(str(place), places)
            raise ConfigError(r.source, f"hybrid.tables.{place}", name,
                              "a place of the system supervisor (" + ", ".join(places) + ")" +
                              (f"; did you mean {close!r}?" if close else ""))
        if name == "main":
            continue                       # the default tables, spelt out
        if not isinstance(name, str) or name not in modes:
            have = ", ".join(map(repr, sorted(modes))) or "none: declare one with [modes.<name>]"
            raise ConfigError(r.source, f"hybrid.tables.{place}", name,
                              f"'main' or a table set of [modes] ({have})")
        out[place] = name
    h.check_unknown()
    return out


@dataclass(frozen=True)
class DepthChannelConfig:
    """[depth]: the vertical plane as its own decoupled channel (issue 12, docs/depth.md).

    ``vehicle``: the channel's own model, Ω_ε, horizon, cost, value grid, cloud and runtime,
    read with the same keys and rules as a vehicle config (``[depth.model]``, ``[depth.controls]``
    ...); ``depth_min_m`` / ``depth_max_m``: the absolute depth band the vehicle must stay in
    (z positive down) [m], enforced on line on every cloud path; the pitch limit is the model's
    ``pitch_max_rad``, compiled into the DP as a state box and enforced on every path."""

    vehicle: VehicleConfig
    depth_min_m: float
    depth_max_m: float

    def canonical(self) -> dict:
        c = self.vehicle.canonical()
        c.pop("canonical_version", None)
        c.pop("backward", None)
        return {**c, "limits": {"depth_min_m": float(self.depth_min_m), "depth_max_m": float(self.depth_max_m)}}


def _pitch_box(constraints, model, n: int):
    """The DP's state box with |θ| <= the model's pitch_max_rad added (state axis 1)."""
    from asmpc.models.constraints import Constraints
    big = MAX_WORLD_M
    lo = list(constraints.lower) if constraints is not None and constraints.lower is not None else [-big] * n
    hi = list(constraints.upper) if constraints is not None and constraints.upper is not None else [big] * n
    lo[1], hi[1] = max(lo[1], -model.pitch_max_rad), min(hi[1], model.pitch_max_rad)
    return Constraints((), tuple(map(float, lo)), tuple(map(float, hi)))


#: the names of the decoupled channels a vehicle config may add (one today)
CHANNELS = ("depth",)


def _depth(d: _Reader, source: str, text: str) -> DepthChannelConfig:
    """[depth]: a full channel config under the prefix ``depth.`` plus [depth.limits]."""
    lim = d.table("limits")
    lim.used.update({"depth_min_m", "depth_max_m"})     # a missing one is not "a misspelling" of the other
    lo = float(lim.number("depth_min_m", low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m"))
    hi = float(lim.number("depth_max_m", low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m"))
    if not hi > lo:
        raise lim.error("depth_max_m", hi, f"a depth > depth.limits.depth_min_m ({lo:g} m; z is positive down)")
    lim.check_unknown()
    vehicle = _vehicle(d, source, text, None, channel="depth")
    return DepthChannelConfig(vehicle, lo, hi)


def _check_channel(r: _Reader, channel: str, model, cost, target, value, backward, runtime) -> None:
    """What a decoupled channel's runtime (asmpc.online.depth) can fly: an infinite-horizon
    regulator (target kind 'none') with a weight on the depth error, V over the full state,
    no compiled obstacles, no [backward] set, runtime mode 'as'. The pitch limit of the model
    is added to the DP's state box."""
    if target.kind != "none":
        raise r.error("target.kind", target.kind, f"'none' for the {channel} channel: it regulates the depth "
                                                  "(an infinite-horizon cost with a weight on z), it has no target set")
    if cost.time > 0.0:
        raise r.error("cost.time", cost.time, f"0 for the {channel} channel: a regulator's cost must vanish at rest "
                                              "on the target depth, else V grows by time x dt each sweep and the "
                                              "value iteration never converges")
    if not cost.state or cost.state[0] <= 0.0:
        raise r.error("cost.state", list(cost.state), f"a weight > 0 on {model.state_names[0]} (the first entry): "
                                                      "without it nothing drives the depth error to zero")
    if value.state != "full":
        raise r.error("value.state", value.state, "'full' (the channel's value is over its whole state)")
    if value.horizon_s is not None:
        raise r.error("value.horizon_s", value.horizon_s, f"no finite horizon for the {channel} channel")
    g = value.grid
    for i in range(g.ndim):      # the regulator's zero-cost rest state must be a node, or V grows without bound
        sp = (g.upper[i] - g.lower[i]) / (g.shape[i] - 1)
        k = -g.lower[i] / sp
        if not (g.lower[i] <= 0.0 <= g.upper[i]) or abs(k - round(k)) > 1e-6:
            raise r.error("value.points", list(g.shape),
                          f"a grid with a node at 0 on every axis (axis {model.state_names[i]}: "
                          f"{g.lower[i]:g}..{g.upper[i]:g} in {g.shape[i]} points has none; e.g. an odd count "
                          f"for a symmetric range): the regulator's rest state must be a node, else no state has "
                          f"zero cost and the value iteration never converges")
    if value.constraints is not None and value.constraints.obstacles:
        raise r.error("value.obstacles", [list(o) for o in value.constraints.obstacles],
                      f"no compiled obstacles in the {channel} channel")
    if backward is not None:
        raise r.error("backward", "...", f"no [backward] set in the {channel} channel")
    if runtime.mode != "as":
        raise r.error("runtime.mode", runtime.mode, f"'as' for the {channel} channel")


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
class Waypoint:
    """A waypoint of ``[[mission.waypoints]]``: position (x, y) [m]; ``heading_rad`` None = the
    direction of the leg that ends here; reached when within ``tolerance_m`` and
    ``heading_tolerance_rad`` (π: any heading)."""
    x: float
    y: float
    tolerance_m: float
    heading_rad: float | None = None
    heading_tolerance_rad: float = math.pi
    #: the depth the depth channel holds on the leg that ends here [m, positive down]; None = the
    #: previous leg's (the scenario's [depth] start depth for the first leg)
    depth_m: float | None = None


@dataclass(frozen=True)
class DepthMissionConfig:
    """A scenario's ``[depth]`` (vehicles with a depth channel; docs/depth.md): the initial
    vertical-plane state ``start`` = (z [m, down], θ [rad], w [m/s], q [rad/s]), and the band
    ``hold_band_m`` the mission's depth must hold after settling on each leg's depth (the
    issue's ±0.5 m), reported in the results (``depth``)."""
    start: tuple
    hold_band_m: float = 0.5
    #: standard deviation of the depth channel's measurement noise on (z, θ, w, q) (seeded by noise.seed)
    sensor_std: tuple = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CurrentConfig:
    """The ``[current]`` table: an ocean-current field (world frame; ``direction_rad`` is the
    direction the water flows TO, counter-clockwise from the x axis). See asmpc.sim.currents."""
    kind: str = "none"                  # "none" | "constant" | "gauss_markov"
    speed_mps: float = 0.0              # constant speed, or the Gauss-Markov process's mean
    direction_rad: float = 0.0          # constant direction, or its process's mean
    mu_per_s: float = 0.0               # speed: dV = -mu (V - speed_mps) dt + sigma dW
    sigma: float = 0.0                  # [m/s/sqrt(s)]
    speed_min_mps: float = 0.0
    speed_max_mps: float = math.inf
    direction_mu_per_s: float = 0.0
    direction_sigma: float = 0.0        # [rad/sqrt(s)]
    direction_min_rad: float = -math.inf
    direction_max_rad: float = math.inf
    shear_axis: str = "none"            # "none" | "x" | "y": speed grows linearly with that coordinate
    shear_per_s: float = 0.0            # d(speed)/d(coordinate) [(m/s)/m]
    shear_origin_m: float = 0.0         # coordinate where the shear adds nothing
    seed: int = 0
    estimate: str = "true"              # what the controller is told: "none" | "true" | "mean"
    estimate_std_mps: float = 0.0       # white noise on each component of a "true" estimate


@dataclass(frozen=True)
class PlantConfig:
    """The ``[plant]`` table: actuator limits and first-order lag of the simulated vehicle, and
    its model error (the plant's model parameters scaled from the planning model's: asmpc.sim.plant)."""
    lag: bool = True                                   # apply the model's actuator_lag_s()
    lag_s: tuple[float | None, ...] | None = None      # per control, overrides the model (0 = none)
    actuator_limits_scale: float = 1.0                 # limits = centre ± scale · half-range of the bounds
    control_lower: tuple[float, ...] | None = None     # explicit limits (within the model's bounds)
    control_upper: tuple[float, ...] | None = None
    actuator_start: tuple[float, ...] | None = None    # initial actuator positions; None = the first command
    #: ((parameter, factor), ...): the plant's model parameters multiplied by these (perturbable ones only)
    parameter_scale: tuple[tuple[str, float], ...] = ()
    #: e in [0, 1): every perturbable parameter also scaled by a factor uniform in [1 - e, 1 + e],
    #: drawn from model_error_seed (asmpc.models.perturb.draw_parameter_scale)
    model_error: float = 0.0
    model_error_seed: int = 0

    @property
    def scale(self) -> dict:
        """``parameter_scale`` as a dict {parameter: factor}."""
        return dict(self.parameter_scale)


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
    #: () = the single waypoint ``target`` with the mission's tolerances
    waypoints: tuple[Waypoint, ...] = ()
    nominal_speed_mps: float | None = None
    current: CurrentConfig | None = None
    plant: PlantConfig = PlantConfig()
    #: [sensor]: None (the controller is told every obstacle's circle), or the forward range
    #: sensor's settings (asmpc.sim.range_sensor.RangeSensorConfig fields, plus circle_pad_m):
    #: the controller then sees only circles fitted to what the sensor returned
    sensor: dict | None = None
    #: [mission] area_m: the operating area (x_min, x_max, y_min, y_max) [m], or None. Crossover
    #: points outside it are not used (docs/hybrid.md); the vehicle itself is not confined to it
    area: tuple | None = None
    #: [depth]: the vertical plane's start state and hold band (a vehicle with a depth channel), or None
    depth: DepthMissionConfig | None = None


_CURRENT_KINDS = ("none", "constant", "gauss_markov")
_ESTIMATES = ("none", "true", "mean")
MAX_WAYPOINTS = 10_000
MAX_CURRENT_MPS = 20.0


def _waypoints(s: "_Reader", raw, tol_p, tol_h) -> tuple:
    if not isinstance(raw, list) or not raw:
        raise s.error("waypoints", raw, "a non-empty array of tables [[mission.waypoints]] (x, y, tolerance_m)")
    if len(raw) > MAX_WAYPOINTS:
        raise s.error("waypoints", f"{len(raw)} waypoints", f"at most {MAX_WAYPOINTS} waypoints")
    out = []
    for i, w in enumerate(raw):
        if not isinstance(w, dict):
            raise s.error(f"waypoints[{i}]", w, "a table with x, y, tolerance_m")
        wr = _Reader(w, s.source, s.key(f"waypoints[{i}]."))
        x = wr.number("x", low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m")
        y = wr.number("y", low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m")
        tol = wr.number("tolerance_m", _MISSING if tol_p is None else tol_p, low=0, low_open=True,
                        high=MAX_WORLD_M, unit="m")
        head = wr.get("heading_rad", None)
        if head is not None:
            head = wr.number("heading_rad", low=-4 * math.pi, high=4 * math.pi, unit="rad")
        htol = wr.number("heading_tolerance_rad", math.pi if tol_h is None else tol_h, low=0, low_open=True,
                         high=2 * math.pi, unit="rad")
        dep = wr.get("depth_m", None)
        if dep is not None:
            dep = float(wr.number("depth_m", low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m"))
        wr.check_unknown()
        out.append(Waypoint(float(x), float(y), float(tol), None if head is None else float(head), float(htol),
                            dep))
    return tuple(out)


def _current(r: "_Reader") -> CurrentConfig:
    c = r.table("current")
    kind = c.string("kind", "constant", choices=_CURRENT_KINDS)
    speed = c.number("speed_mps", 0.0, low=-MAX_CURRENT_MPS, high=MAX_CURRENT_MPS, unit="m/s")
    direction = c.number("direction_rad", 0.0, low=-4 * math.pi, high=4 * math.pi, unit="rad")
    gm = kind == "gauss_markov"
    kw = {}
    if gm:
        kw["mu_per_s"] = c.number("mu_per_s", 0.0, low=0, high=1e3, unit="1/s")
        kw["sigma"] = c.number("sigma", 0.0, low=0, high=MAX_CURRENT_MPS, unit="m/s/sqrt(s)")
        kw["speed_min_mps"] = c.number("speed_min_mps", 0.0, low=-MAX_CURRENT_MPS, high=MAX_CURRENT_MPS, unit="m/s")
        kw["speed_max_mps"] = c.number("speed_max_mps", MAX_CURRENT_MPS, low=-MAX_CURRENT_MPS, high=MAX_CURRENT_MPS,
                                       unit="m/s")
        if kw["speed_min_mps"] > kw["speed_max_mps"]:
            raise c.error("speed_min_mps", kw["speed_min_mps"], f"<= current.speed_max_mps ({_fmt(kw['speed_max_mps'])})")
        if not kw["speed_min_mps"] <= speed <= kw["speed_max_mps"]:
            raise c.error("speed_mps", speed, "a mean speed within [current.speed_min_mps, current.speed_max_mps]")
        kw["direction_mu_per_s"] = c.number("direction_mu_per_s", kw["mu_per_s"], low=0, high=1e3, unit="1/s")
        kw["direction_sigma"] = c.number("direction_sigma", 0.0, low=0, high=10.0, unit="rad/sqrt(s)")
        kw["direction_min_rad"] = c.number("direction_min_rad", -4 * math.pi, low=-4 * math.pi, high=4 * math.pi,
                                           unit="rad")
        kw["direction_max_rad"] = c.number("direction_max_rad", 4 * math.pi, low=-4 * math.pi, high=4 * math.pi,
                                           unit="rad")
        if kw["direction_min_rad"] > kw["direction_max_rad"]:
            raise c.error("direction_min_rad", kw["direction_min_rad"],
                          f"<= current.direction_max_rad ({_fmt(kw['direction_max_rad'])})")
        if not kw["direction_min_rad"] <= direction <= kw["direction_max_rad"]:
            raise c.error("direction_rad", direction,
                          "a mean direction within [current.direction_min_rad, current.direction_max_rad]")
    if kind != "none":
        kw["shear_axis"] = c.string("shear_axis", "none", choices=("none", "x", "y"))
        kw["shear_per_s"] = c.number("shear_per_s", 0.0, low=-10.0, high=10.0, unit="(m/s)/m")
        kw["shear_origin_m"] = c.number("shear_origin_m", 0.0, low=-MAX_WORLD_M, high=MAX_WORLD_M, unit="m")
        kw["estimate"] = c.string("estimate", "true", choices=_ESTIMATES)
        kw["estimate_std_mps"] = c.number("estimate_std_mps", 0.0, low=0, high=MAX_CURRENT_MPS, unit="m/s")
    kw["seed"] = c.number("seed", 0, integer=True, low=0, high=2**63 - 1)
    c.check_unknown()
    return CurrentConfig(kind=kind, speed_mps=float(speed), direction_rad=float(direction),
                         **{k: (float(v) if isinstance(v, (int, float)) and k != "seed" else v) for k, v in kw.items()})


def _plant(r: "_Reader", n_controls: int | None, model=None) -> PlantConfig:
    p = r.table("plant")
    lag = p.boolean("lag", True)
    lag_s = p.get("lag_s", None)
    if lag_s is not None and not lag:
        raise p.error("lag_s", lag_s, "no lag_s with plant.lag = false (lag_s sets the lags that plant.lag = true applies)")
    if lag_s is not None:
        if n_controls is None:
            lag_s = p.vector("lag_s", low=0, high=MAX_TIME_S)
        else:
            lag_s = p.vector("lag_s", n_controls, low=0, high=MAX_TIME_S,
                             what="a first-order time constant [s] per control, 0 = no lag")
        lag_s = tuple(float(v) if v > 0 else None for v in lag_s)
    scale = p.number("actuator_limits_scale", 1.0, low=0, low_open=True, high=1.0)
    lo = p.get("control_lower", None)
    hi = p.get("control_upper", None)
    if (lo is None) != (hi is None):
        missing = "control_upper" if hi is None else "control_lower"
        raise p.error(missing, _MISSING, "given together with plant." +
                      ("control_lower" if hi is None else "control_upper"))
    if lo is not None:
        if scale != 1.0:
            raise p.error("actuator_limits_scale", scale, "1 (or no key) when plant.control_lower/upper are given")
        lo = tuple(map(float, p.vector("control_lower", n_controls, low=-1e9, high=1e9)))
        hi = tuple(map(float, p.vector("control_upper", n_controls, low=-1e9, high=1e9)))
        for i, (a, b) in enumerate(zip(lo, hi)):
            if a > b:
                raise p.error("control_lower", list(lo), f"<= plant.control_upper on every control (control {i})")
    start = p.get("actuator_start", None)
    if start is not None:
        start = tuple(map(float, p.vector("actuator_start", n_controls, low=-1e9, high=1e9)))
    factors = ()
    if p.get("parameter_scale", None) is not None:
        if not isinstance(p.data["parameter_scale"], dict):
            raise p.error("parameter_scale", p.data["parameter_scale"],
                          "a table { name = factor, ... }: factors on the model's parameters for the plant")
        ps = p.table("parameter_scale")
        factors = tuple((k, float(ps.number(k, low=0, low_open=True))) for k in sorted(ps.data))
    error = p.get("model_error", 0.0)
    if not _num_ok(error) or not 0 <= error < 1:
        raise p.error("model_error", error, "a number >= 0 and < 1 (every perturbable parameter scaled by a "
                      "factor uniform in [1 - e, 1 + e])")
    err_seed = p.get("model_error_seed", None)
    if err_seed is not None and not error > 0:
        raise p.error("model_error_seed", err_seed, "no model_error_seed without plant.model_error > 0 (it seeds "
                      "that draw)")
    err_seed = int(p.number("model_error_seed", 0, integer=True, low=0, high=2**63 - 1))
    p.check_unknown()
    cfg = PlantConfig(lag=lag, lag_s=lag_s, actuator_limits_scale=float(scale), control_lower=lo,
                      control_upper=hi, actuator_start=start, parameter_scale=factors,
                      model_error=float(error), model_error_seed=err_seed)
    if model is not None:
        _check_plant_model(p, cfg, model)
    return cfg


def _check_plant_model(p: "_Reader", cfg: PlantConfig, model) -> None:
    """``[plant]``'s model error against the vehicle's model (ConfigError naming the key)."""
    from asmpc.sim.plant import plant_parameter_scale
    from asmpc.models.perturb import ParameterScaleError
    try:
        plant_parameter_scale(model, cfg)
    except ParameterScaleError as e:
        raise ConfigError(p.source, e.key, e.value, e.expected) from None


def load_scenario_config(path, n_states: int = 3, text: str | None = None, *,
                         segment_s: float | None = None, n_controls: int | None = None,
                         model=None) -> ScenarioConfig:
    """Read and validate a scenario (mission) config; raises :class:`ConfigError`.

    ``segment_s`` (the vehicle config's Δ / segments), when given, bounds ``mission.sim_dt_s``.
    ``n_controls``, when given, is the length of the per-control lists of ``[plant]``.
    ``model``, when given (the vehicle config's model), checks ``[plant] parameter_scale`` and
    ``model_error`` against it (perturbable parameters, a perturbed model that passes its checks).
    A top-level ``[campaign]`` table is accepted here and parsed by :mod:`asmpc.campaign`.
    Keys: docs/config.md, "Mission".
    """
    source, text, data = _parse_toml(path, text)
    r = _Reader(data, source)
    r.used.add("campaign")          # parsed by asmpc.campaign (Monte-Carlo options)
    s = r.table("mission")
    name = s.string("name", Path(source).stem)
    start = s.vector("start", n_states, low=-MAX_WORLD_M, high=MAX_WORLD_M)
    has_wp = "waypoints" in s.data
    if has_wp:
        if "target" in s.data:
            raise s.error("target", s.data["target"], "no mission.target when [[mission.waypoints]] are given "
                          "(the last waypoint is the target)")
        tol_p = s.number("position_tolerance_m", None, low=0, low_open=True, high=MAX_WORLD_M, unit="m") \
            if "position_tolerance_m" in s.data else None
        tol_h = s.number("heading_tolerance_rad", None, low=0, low_open=True, high=2 * math.pi, unit="rad") \
            if "heading_tolerance_rad" in s.data else None
        waypoints = _waypoints(s, s.get("waypoints"), tol_p, tol_h)
        last = waypoints[-1]
        prev = waypoints[-2] if len(waypoints) > 1 else None
        px, py = (prev.x, prev.y) if prev is not None else (start[0], start[1])
        head = last.heading_rad if last.heading_rad is not None else math.atan2(last.y - py, last.x - px)
        target = (last.x, last.y, head)
        tol_p, tol_h = last.tolerance_m, last.heading_tolerance_rad
    else:
        waypoints = ()
        raw_t = s.get("target")
        if n_states > 3 and isinstance(raw_t, list) and len(raw_t) == 3:
            target = s.vector("target", 3, low=-MAX_WORLD_M, high=MAX_WORLD_M, what="the pose [x, y, heading]")
        else:
            target = s.vector("target", n_states, low=-MAX_WORLD_M, high=MAX_WORLD_M)
        tol_p = s.number("position_tolerance_m", low=0, low_open=True, high=MAX_WORLD_M, unit="m")
        tol_h = s.number("heading_tolerance_rad", low=0, low_open=True, high=2 * math.pi, unit="rad")
    nominal = s.get("nominal_speed_mps", None)
    if nominal is not None:
        nominal = float(s.number("nominal_speed_mps", low=0, low_open=True, high=100.0, unit="m/s"))
    limit = s.number("time_limit_s", low=0, low_open=True, high=MAX_TIME_S, unit="s")
    area = None
    if "area_m" in s.data:          # the operating area: crossover points must lie in it (docs/hybrid.md)
        area = tuple(map(float, s.vector("area_m", 4, low=-MAX_WORLD_M, high=MAX_WORLD_M,
                                         what="the operating area [x_min, x_max, y_min, y_max] in metres")))
        if not (area[0] < area[1] and area[2] < area[3]):
            raise s.error("area_m", list(area), "x_min < x_max and y_min < y_max")
        pts = [("start", start[0], start[1])] + ([(f"waypoints[{i}]", w.x, w.y) for i, w in enumerate(waypoints)]
                                                 if waypoints else [("target", target[0], target[1])])
        for what, x, y in pts:
            if not (area[0] <= x <= area[1] and area[2] <= y <= area[3]):
                raise s.error("area_m", list(area), f"an area that contains the {what} ({x:g}, {y:g})")
    dt = s.number("sim_dt_s", 0.01, low=1e-5, high=10.0, unit="s")
    if segment_s is not None and dt > segment_s * (1 + 1e-9):
        raise s.error("sim_dt_s", dt, f"a plant step <= one control segment of the vehicle config "
                                      f"(horizon.delta_s / horizon.segments = {segment_s:g} s)")
    if limit / dt > 1e8:
        raise s.error("time_limit_s", limit, f"at most 1e8 plant steps of mission.sim_dt_s = {dt:g} s")
    s.check_unknown()
    obstacles = []
    raw = r.get("obstacles", [])
    if not isinstance(raw, list):
        raise r.error("obstacles", raw, "an array of tables [[obstacles]]")
    if len(raw) > 10_000:
        raise r.error("obstacles", f"{len(raw)} obstacles", "at most 10000 obstacles")
    for i, o in enumerate(raw):
        if not isinstance(o, dict):
            raise r.error(f"obstacles[{i}]", o, "a table with center = [x, y] and radius")
        orr = _Reader(o, source, f"obstacles[{i}].")
        cxy = orr.vector("center", 2, low=-MAX_WORLD_M, high=MAX_WORLD_M)
        rad = orr.number("radius", low=0, low_open=True, high=MAX_WORLD_M, unit="m")
        orr.check_unknown()
        obstacles.append(Obstacle(float(cxy[0]), float(cxy[1]), float(rad)))
    pair = _overlapping(obstacles)
    if pair is not None:
        i, j, d = pair
        a, b = obstacles[i], obstacles[j]
        raise ConfigError(source, f"obstacles[{j}]", f"center = [{b.x:g}, {b.y:g}], radius = {b.radius:g}",
                          f"an obstacle apart from obstacles[{i}] (center [{a.x:g}, {a.y:g}], radius {a.radius:g}): "
                          f"their centres are {d:.3g} m apart, less than the sum of the radii "
                          f"{a.radius + b.radius:.3g} m (overlapping obstacles are one obstacle: give it as one "
                          f"circle that covers both; the obstacle manager takes obstacles as convex and apart)")
    noise = None
    if "noise" in data:
        nz = r.table("noise")
        noise = NoiseConfig(tuple(map(float, nz.vector("process_std", n_states, [0.0] * n_states, low=0, high=1e3))),
                            tuple(map(float, nz.vector("sensor_std", n_states, [0.0] * n_states, low=0, high=1e3))),
                            int(nz.number("seed", 0, integer=True, low=0, high=2**63 - 1)))
        nz.check_unknown()
    current = _current(r) if "current" in data else None
    plant = _plant(r, n_controls, model) if "plant" in data else PlantConfig()
    sensor = _sensor(r) if "sensor" in data else None
    r.used.update({"noise", "current", "plant", "sensor", "depth"})    # the tables an unknown-key error lists
    depth = None
    if "depth" in data:
        dr = r.table("depth")
        dstart = dr.vector("start", 4, low=-MAX_WORLD_M, high=MAX_WORLD_M,
                           what="the vertical-plane start state [z (m, down), theta (rad), w (m/s), q (rad/s)]")
        band = float(dr.number("hold_band_m", 0.5, low=0, low_open=True, high=MAX_WORLD_M, unit="m"))
        sstd = dr.vector("sensor_std", 4, [0.0] * 4, low=0, high=1e3,
                         what="the measurement noise std of [z (m), theta (rad), w (m/s), q (rad/s)]")
        dr.check_unknown()
        depth = DepthMissionConfig(tuple(map(float, dstart)), band, tuple(map(float, sstd)))
    r.check_unknown()            # first: a misspelt [depth] is named as such
    if depth is None and any(w.depth_m is not None for w in waypoints):
        i = next(i for i, w in enumerate(waypoints) if w.depth_m is not None)
        raise ConfigError(source, f"mission.waypoints[{i}].depth_m", waypoints[i].depth_m,
                          "a [depth] table with start = [z, theta, w, q] as well (the vertical plane's start state)")
    return ScenarioConfig(source, tuple(map(float, start)), tuple(map(float, target)), float(tol_p),
                          float(tol_h), float(limit), float(dt), tuple(obstacles), noise, name,
                          waypoints=waypoints, nominal_speed_mps=nominal, current=current, plant=plant,
                          sensor=sensor, area=area, depth=depth)


def _overlapping(obstacles) -> tuple | None:
    """The first pair (i, j, distance) of obstacles whose discs overlap (centre distance below
    the sum of the radii by more than a relative 1e-9: touching, up to round-off, is allowed), or None. A sweep over x sorted by the left edge:
    O(n log n + overlapping candidates)."""
    order = sorted(range(len(obstacles)), key=lambda k: obstacles[k].x - obstacles[k].radius)
    active: list = []
    for k in order:
        o = obstacles[k]
        left = o.x - o.radius
        active = [a for a in active if obstacles[a].x + obstacles[a].radius > left]
        for a in active:
            p = obstacles[a]
            d = math.hypot(o.x - p.x, o.y - p.y)
            if d < (o.radius + p.radius) * (1.0 - 1e-9):      # touching (up to round-off) is allowed
                i, j = min(a, k), max(a, k)
                return i, j, d
        active.append(k)
    return None


def _sensor(r: "_Reader") -> dict:
    """[sensor]: the forward range sensor of the simulated vehicle (asmpc/sim/range_sensor.py)."""
    t = r.table("sensor")
    out = {"aperture_deg": float(t.number("aperture_deg", 45.0, low=0, low_open=True, high=180.0, unit="deg")),
           "sweep_period_s": float(t.number("sweep_period_s", 5.0, low=0, low_open=True, high=MAX_TIME_S, unit="s")),
           "max_range_m": float(t.number("max_range_m", 20.0, low=0, low_open=True, high=MAX_WORLD_M, unit="m")),
           "rays": int(t.number("rays", 91, integer=True, low=1, high=100_000)),
           "noise_std_m": float(t.number("noise_std_m", 0.0, low=0, high=MAX_WORLD_M, unit="m")),
           "dropout_p": float(t.number("dropout_p", 0.0, low=0, high=1.0)),
           "seed": int(t.number("seed", 0, integer=True, low=0, high=2**63 - 1)),
           "circle_pad_m": float(t.number("circle_pad_m", 0.2, low=0, high=MAX_WORLD_M, unit="m")),
           # the hybrid architecture (asmpc/sim/hybrid.py, docs/hybrid.md)
           "hybrid": bool(t.boolean("hybrid", True)),
           "safety_distance_m": None if t.get("safety_distance_m", None) is None else
           float(t.number("safety_distance_m", low=0, high=MAX_WORLD_M, unit="m")),
           "link_m": None if t.get("link_m", None) is None else
           float(t.number("link_m", low=0, low_open=True, high=MAX_WORLD_M, unit="m")),
           "contour_resolution_m": float(t.number("contour_resolution_m", 0.1, low=0.001, high=100.0, unit="m")),
           # where sweeps are processed: in the control loop, or in a child process as on board
           # (asmpc/onboard/sweeps.py; the decision's budget then excludes them)
           "sweeps": str(t.string("sweeps", "inline", choices=("inline", "process")))}
    t.check_unknown()
    return out
