"""Tables: the verified contents of an artifact, in the layout the runtime steps on.

An artifact (schema v2, docs/artifact_schema.md) holds named clouds and value tables; the
runtime steps on the default pair (``/runtime@cloud``, ``/runtime@value``). ``Tables``
gives them as :class:`CloudTable` / :class:`ValueTable` in ``clouds`` / ``values``, and
keeps the single-table properties of schema v1 (``V``, ``grid``, ``cloud_points`` ... of the
default tables; ``cloud_points`` is slice 0) so that code written for one cloud and one
value function keeps working.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Mapping
from typing import Sequence
from dataclasses import dataclass, field

import numpy as np

from asmpc.artifacts_schema.io import ArtifactError, read_artifact
from asmpc.artifacts_schema.layout import (CHANNEL_ATTRIBUTES, LayoutProblem, channel_group, channel_tables, cloud_group,
                                           mode_group, parse_manifest, slice_grid, value_group)
from asmpc.models import make_model
from asmpc.numerics.grid import GridSpec

SUPPORTED_INVARIANCE = ("se2",)
#: the invariance of a decoupled channel's model (the depth channel: translation in z)
CHANNEL_INVARIANCE = "translation"
SELECTIONS = ("nearest", "interpolate")
VALUE_KINDS = ("first_exit", "infinite", "finite_horizon")


@dataclass(frozen=True)
class CloudTable:
    """One named cloud: the attainable points over Δ from each slice's initial velocity.

    Slice p (row-major over the slice grid, ``np.ravel_multi_index``) starts at the pose
    origin with the velocity axes ``slice_axes`` at ``slice_values()`` of p. Point i of every
    slice is the control sequence ``controls[i]``, so slices can be interpolated point by
    point. Pose axes of ``points``/``paths`` are in the body frame of the start pose;
    velocity axes are absolute values."""
    name: str
    points: np.ndarray = field(repr=False)          # (P, N, n)
    controls: np.ndarray = field(repr=False)        # (N, K, m), shared by every slice
    cost: np.ndarray = field(repr=False)            # (P, N)
    paths: np.ndarray = field(repr=False)           # (P, N, S, n), start included
    slice_axes: tuple = ()                          # state indices (the model's velocity axes; () for P = 1)
    slice_lower: tuple = ()
    slice_upper: tuple = ()
    slice_points: tuple = ()
    selection: str = "interpolate"                  # "nearest" | "interpolate"
    delta_s: float = 0.0
    segments: int = 1
    time_s: float = 0.0                             # time of the end points [s] (Δ)
    margin: np.ndarray | None = field(default=None, repr=False)   # (P, N) distance to the boundary [m], or None
    attrs: dict = field(default_factory=dict, repr=False)

    @property
    def n_slices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.points.shape[1])

    @property
    def segment_s(self) -> float:
        return self.delta_s / self.segments

    def slice_values(self) -> list[np.ndarray]:
        """The slice grid's values per slice axis (1-D arrays)."""
        from asmpc.online.slices import slice_grid_values
        return slice_grid_values(self.slice_lower, self.slice_upper, self.slice_points)

    def slice_states(self) -> np.ndarray:
        """(P, len(slice_axes)) the initial velocities of the slices, row-major."""
        from asmpc.online.slices import slice_grid_states
        return slice_grid_states(self.slice_lower, self.slice_upper, self.slice_points)


@dataclass(frozen=True)
class ValueTable:
    """One named value function over ``grid``, whose axes are the state indices ``state_axes``
    (relative to the target). ``dp_model``: {"name", "parameters"} of the model the DP ran
    (the kinematic reduction for a pose-only table)."""
    name: str
    grid: GridSpec
    state_axes: tuple
    V: np.ndarray = field(repr=False)               # grid.shape, cost units
    kind: str = "first_exit"
    v_max: float = 1e3
    target: dict = field(default_factory=dict)
    running_cost_json: str = "{}"
    V_T: np.ndarray | None = field(default=None, repr=False)     # (J+1, *grid.shape) finite horizon
    times_s: np.ndarray | None = None
    dp_model: dict = field(default_factory=dict)
    compiled_obstacles: tuple = ()                  # circles (x, y, r) in the target frame, compiled into V
    attrs: dict = field(default_factory=dict, repr=False)


class LazyTables(Mapping):
    """Named tables built (verified and checked) on first access; eager loads fill them all."""

    def __init__(self, names, build: Callable[[str], object]):
        self._names, self._build, self._done = tuple(names), build, {}

    def __getitem__(self, name):
        t = self._done.get(name)
        if t is None:
            if name not in self._names:
                raise KeyError(name)
            t = self._build(name)
            self._done[name] = t
        return t

    def __iter__(self):
        return iter(self._names)

    def __len__(self):
        return len(self._names)

    def __contains__(self, name):
        return name in self._names

    def __eq__(self, other):
        return isinstance(other, Mapping) and dict(self.items()) == dict(other.items())

    def __repr__(self):
        return f"LazyTables({list(self._names)}, built={list(self._done)})"

    @property
    def built(self) -> tuple:
        return tuple(self._done)


@dataclass(frozen=True)
class Tables:
    """Read-only lookup tables of one vehicle config (see docs/artifact_schema.md).

    ``attrs``: every attribute of the file by group path, plus two aliases for code written
    against schema 1: ``"/cloud"`` and ``"/value"`` are the attributes of the default cloud
    and value table (``/clouds/<cloud_name>``, ``/values/<value_name>``)."""
    path: str
    sha256: str
    model_name: str
    model_parameters: dict
    state_names: tuple
    control_names: tuple
    invariance: str
    symmetry: dict                                  # {"kind", "pose_axes", "velocity_axes"} (tuples of ints)
    clouds: Mapping = field(repr=False)             # name -> CloudTable
    values: Mapping = field(repr=False)             # name -> ValueTable
    cloud_name: str = "main"
    value_name: str = "main"
    manifest: dict = field(default_factory=dict, repr=False)
    control_levels: np.ndarray | None = field(default=None, repr=False)   # Ω_ε (Nu, m)
    fallback_controls: np.ndarray = field(default=None, repr=False)
    fallback_point: np.ndarray = field(default=None, repr=False)
    budget_us: float = 2000.0
    chunk_size: int = 4096
    attrs: dict = field(default_factory=dict, repr=False)
    time_to_reach: np.ndarray | None = field(default=None, repr=False)   # backward set table [s]
    backward: dict | None = None                                 # its set, horizon
    compiled_obstacles: tuple = ()        # circles (x, y, r) in the target frame, compiled into V
    obstacle_margin_m: float = 0.0        # clearance kept from on-line obstacles [m]
    replan_s: float | None = None         # the controller decides every replan_s [s] (None: every Δ)
    signed_by: str | None = None          # key id (hex) of the trusted key that signed the file
    lazy: bool = False                    # tables other than the default pair are checked on first access
    channels: Mapping = field(default_factory=dict, repr=False)   # name -> ChannelTables (e.g. "depth")
    #: table sets of the vehicle ([modes.<name>]): name -> a Tables whose default cloud and value
    #: table, Ω_ε, fallback and runtime settings are the set's (everything else is shared)
    modes: Mapping = field(default_factory=dict, repr=False)
    #: supervisor place -> the table set it flies ([hybrid] tables; places not named fly these tables)
    place_tables: Mapping = field(default_factory=dict)
    #: the name of the table set these tables are (None: the artifact's default tables)
    table_set: str | None = None

    def for_place(self, place: str | None) -> "Tables":
        """The tables place ``place`` flies: its bound set, else these."""
        name = self.place_tables.get(place) if place is not None else None
        return self if name is None else self.modes[name]

    # --- the default tables -------------------------------------------------------------------
    @property
    def cloud(self) -> CloudTable:
        return self.clouds[self.cloud_name]

    @property
    def value(self) -> ValueTable:
        return self.values[self.value_name]

    # --- schema-1 view of the default tables (the unicycle code paths use them) --------------
    @property
    def grid(self) -> GridSpec:
        return self.value.grid

    @property
    def V(self) -> np.ndarray:
        return self.value.V

    @property
    def value_kind(self) -> str:
        return self.value.kind

    @property
    def v_max(self) -> float:
        return self.value.v_max

    @property
    def target(self) -> dict:
        return self.value.target

    @property
    def V_T(self) -> np.ndarray | None:
        return self.value.V_T

    @property
    def times_s(self) -> np.ndarray | None:
        return self.value.times_s

    @property
    def delta_s(self) -> float:
        return self.cloud.delta_s

    @property
    def segments(self) -> int:
        return self.cloud.segments

    @property
    def segment_s(self) -> float:
        return self.cloud.segment_s

    @property
    def cloud_points(self) -> np.ndarray:
        """(N, n) slice 0 of the default cloud."""
        return self.cloud.points[0]

    @property
    def cloud_controls(self) -> np.ndarray:
        return self.cloud.controls

    @property
    def cloud_cost(self) -> np.ndarray:
        """(N,) slice 0 of the default cloud."""
        return self.cloud.cost[0]

    @property
    def cloud_paths(self) -> np.ndarray:
        """(N, S, n) slice 0 of the default cloud."""
        return self.cloud.paths[0]

    def with_value(self, V: np.ndarray, name: str | None = None) -> "Tables":
        """A copy whose value table ``name`` (default: the default one) has ``V`` (benchmarks)."""
        name = self.value_name if name is None else name
        values = {k: self.values[k] for k in self.values}
        values[name] = dataclasses.replace(values[name], V=V)
        return dataclasses.replace(self, values=values)


def _compiled_obstacles(path, group, value_attrs) -> tuple:
    try:
        raw = json.loads(value_attrs.get("constraints_json", "null") or "null")
        obs = tuple(tuple(float(v) for v in o) for o in (raw or {}).get("obstacles", []))
    except (TypeError, ValueError, AttributeError) as e:
        raise ArtifactError(path, "attributes", f"{group}@constraints_json is not a constraint set: {e}") from None
    for o in obs:
        if len(o) != 3 or not all(math.isfinite(v) for v in o) or o[2] < 0:
            raise ArtifactError(path, "attributes", f"compiled obstacle {o}: expected finite (x, y, r >= 0)")
    return obs


def _number(path, group, a, name, *, positive=False, nonneg=False, integer=False, default=None):
    v = a.get(name, default)
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    if ok and integer:
        ok = isinstance(v, int)
    if ok and positive:
        ok = v > 0
    if ok and nonneg:
        ok = v >= 0
    if not ok:
        want = ("a positive " if positive else "a non-negative " if nonneg else "a finite ") + \
            ("integer" if integer else "number")
        raise ArtifactError(path, "segments" if name == "segments" else "attributes",
                            f"{group}@{name} is {v!r}; expected {want}")
    return v


def _json(path, group, a, name):
    try:
        return json.loads(a[name])
    except (TypeError, ValueError, KeyError) as e:
        raise ArtifactError(path, "attributes", f"{group}@{name} is not JSON: {e}") from None


def _within(path, check, name, arr, lo, hi):
    """Every row of ``arr`` (..., m) inside [lo, hi] per control axis."""
    tol = 1e-9 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    bad = (arr < lo - tol) | (arr > hi + tol)
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ArtifactError(path, check, f"{name}{list(idx)} = {arr[idx]!r} is outside the model's control "
                                         f"bounds [{lo[idx[-1]]}, {hi[idx[-1]]}]")


def _finite(path, check, name, arr):
    if not np.all(np.isfinite(arr)):
        k = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ArtifactError(path, check, f"{name} holds {k} non-finite value(s)")


def _axes_list(v) -> tuple | None:
    if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int) for x in v):
        return None
    return tuple(v)


def load_tables(path: str | os.PathLike, trusted_keys: Sequence | None = None, *,
                max_bytes: int | None = None, lazy: bool = False) -> Tables:
    """Load and verify an artifact; raises :class:`ArtifactError` naming the file and check.

    ``trusted_keys``: Ed25519 public keys (PEM or raw files/bytes); when given, the artifact
    must be signed by one of them (needs the optional ``cryptography`` package, imported only
    then). After the file, seal, structure and digest checks of :func:`read_artifact`, the
    contents are checked for sense: finite tables, controls within the model's bounds,
    shapes consistent with the model, usable runtime parameters (docs/artifact_schema.md).

    ``lazy=False`` (default): every table of the file is verified and checked before this
    returns. ``lazy=True``: the file is memory-mapped (``read_artifact(lazy=True)``); the
    default cloud and value table are verified and checked here, any other table on its
    first access through ``clouds`` / ``values`` (which may then raise ArtifactError).
    """
    art = read_artifact(path, trusted_keys=trusted_keys, max_bytes=max_bytes, lazy=lazy)
    try:
        return _tables(path, art, lazy)
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001 -- a resealed file may hold anything: refuse, never a traceback
        raise ArtifactError(path, "layout", f"unusable table metadata: {type(e).__name__}: {e}") from None


def _guarded(path, fn):
    """``fn`` with any exception other than ArtifactError turned into a refusal (lazy tables)."""
    def run(*a):
        try:
            return fn(*a)
        except ArtifactError:
            raise
        except Exception as e:  # noqa: BLE001
            raise ArtifactError(path, "layout", f"unusable table metadata: {type(e).__name__}: {e}") from None
    return run


def _read_model(path, g: str, model: dict, allowed=SUPPORTED_INVARIANCE):
    """The model described by the attributes ``model`` of group ``g`` (``/model``, or a channel's
    group), checked against the registered model it names. Returns (model, control lower,
    control upper, symmetry, state names, control names, parameters, invariance)."""
    state_names = tuple(_json(path, g, model, "state_names"))
    control_names = tuple(_json(path, g, model, "control_names"))
    n, m = len(state_names), len(control_names)
    inv = model["invariance"]
    if inv not in allowed:
        raise ArtifactError(path, "invariance",
                            f"{g}@invariance {inv!r}: this runtime steps on {allowed} clouds only")
    params = _json(path, g, model, "parameters_json")
    try:
        vehicle = make_model(model["name"], params)
        lo, hi = (np.asarray(b, dtype=np.float64) for b in vehicle.control_bounds())
    except Exception as e:  # noqa: BLE001 -- whatever the stored parameters make the model raise
        raise ArtifactError(path, "model", f"model {model['name']!r} with parameters {params!r}: {e}") from None
    if tuple(vehicle.state_names) != state_names or tuple(vehicle.control_names) != control_names:
        raise ArtifactError(path, "model", f"states {state_names} / controls {control_names} are not those of "
                                           f"model {vehicle.name!r}")
    if vehicle.invariance != inv:
        raise ArtifactError(path, "model", f"{g}@invariance {inv!r} but model {vehicle.name!r} is "
                                           f"{vehicle.invariance!r}")
    if lo.shape != (m,) or hi.shape != (m,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ArtifactError(path, "model", f"model {vehicle.name!r} gives unusable control bounds {lo}, {hi}")
    sym_raw = _json(path, g, model, "symmetry_json")
    vs = vehicle.symmetry
    want_sym = {"kind": vs.kind, "pose_axes": list(vs.pose_axes), "velocity_axes": list(vs.velocity_axes)}
    if sym_raw != want_sym:
        raise ArtifactError(path, "model", f"{g}@symmetry_json {sym_raw!r} is not model {vehicle.name!r}'s "
                                           f"{want_sym!r}")
    symmetry = {"kind": vs.kind, "pose_axes": tuple(vs.pose_axes), "velocity_axes": tuple(vs.velocity_axes)}
    dist = _json(path, g, model, "disturbance_names")
    if dist != list(getattr(vehicle, "disturbance_names", ())):
        raise ArtifactError(path, "model", f"{g}@disturbance_names {dist!r} are not model {vehicle.name!r}'s")

    return vehicle, lo, hi, symmetry, state_names, control_names, params, inv


@dataclass(frozen=True)
class ChannelTables:
    """A decoupled channel of the artifact (the depth channel, docs/depth.md): its own model,
    its cloud and value table (read and checked with that model), and its runtime settings.

    ``limits``: the channel's state limits (depth: ``depth_min_m``/``depth_max_m`` [m, z
    positive down], ``pitch_max_rad``); ``fallback_control`` (m,): the control held by the
    fallback decision; ``control_lower``/``control_upper``: the model's bounds."""
    name: str
    model_name: str
    model_parameters: dict
    state_names: tuple
    control_names: tuple
    symmetry: dict
    cloud: CloudTable = field(repr=False)
    value: ValueTable = field(repr=False)
    budget_us: float = 1000.0
    replan_s: float = 0.0
    fallback_control: np.ndarray = field(default=None, repr=False)
    limits: dict = field(default_factory=dict)
    control_lower: np.ndarray = field(default=None, repr=False)
    control_upper: np.ndarray = field(default=None, repr=False)


def _channel(path, a, name, entry, make_readers) -> ChannelTables:
    """Channel ``name`` of the manifest: its model from /channels/<name>, its tables read with it."""
    g = channel_group(name)
    at = a.get(g)
    if not isinstance(at, dict):
        raise ArtifactError(path, "layout", f"{g} is missing (channel {name!r} of the manifest)")
    for k in CHANNEL_ATTRIBUTES:
        if k not in at:
            raise ArtifactError(path, "attributes", f"{g}@{k} is missing ({CHANNEL_ATTRIBUTES[k]})")
    model, lo, hi, sym, states, controls, params, _ = _read_model(path, g, at, (CHANNEL_INVARIANCE,))
    cloud_table, value_table = make_readers(sym, lo, hi, len(states), len(controls))
    if at.get("cloud") != entry["cloud"] or at.get("value") != entry["value"]:
        raise ArtifactError(path, "manifest", f"{g}@cloud/@value {at.get('cloud')!r}/{at.get('value')!r} disagree "
                                              f"with the manifest's channel {entry!r}")
    cloud, value = _guarded(path, cloud_table)(entry["cloud"]), _guarded(path, value_table)(entry["value"])
    if tuple(value.state_axes) != tuple(range(len(states))):
        raise ArtifactError(path, "grid", f"{value_group(entry['value'])}@state_axes: a channel's value table is "
                                          f"over its whole state {list(range(len(states)))}")
    budget = _number(path, g, at, "budget_us", positive=True)
    replan = _number(path, g, at, "replan_s", positive=True)
    fb = np.asarray(_json(path, g, at, "fallback_control_json"), dtype=np.float64)
    if fb.shape != (len(controls),) or not np.all(np.isfinite(fb)) or np.any(fb < lo - 1e-12) or np.any(fb > hi + 1e-12):
        raise ArtifactError(path, "fallback", f"{g}@fallback_control_json {fb.tolist()!r}: expected "
                                              f"{len(controls)} controls within {lo.tolist()} .. {hi.tolist()}")
    limits = _json(path, g, at, "limits_json")
    if not isinstance(limits, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               and math.isfinite(v) for v in limits.values()):
        raise ArtifactError(path, "attributes", f"{g}@limits_json {limits!r}: expected an object of finite numbers")
    need = ("depth_min_m", "depth_max_m", "pitch_max_rad") if "pitch_max_rad" in model.parameters() else ()
    miss = [k for k in need if k not in limits]
    if miss or (need and not (limits["depth_min_m"] < limits["depth_max_m"] and limits["pitch_max_rad"] > 0)):
        raise ArtifactError(path, "attributes", f"{g}@limits_json {limits!r}: expected depth_min_m < depth_max_m "
                                                f"and pitch_max_rad > 0" + (f" (missing {', '.join(miss)})" if miss else ""))
    _check_replan(path, g, replan, cloud)
    for arr in (fb, lo, hi):
        arr.setflags(write=False)
    return ChannelTables(name=name, model_name=model.name, model_parameters=params, state_names=states,
                         control_names=controls, symmetry=sym, cloud=cloud, value=value, budget_us=float(budget),
                         replan_s=float(replan), fallback_control=fb, limits=dict(limits), control_lower=lo,
                         control_upper=hi)


def _check_replan(path, g, replan: float, cloud) -> None:
    """``g``@replan_s is a multiple of ``cloud``'s path sample time, at most Δ."""
    step = cloud.delta_s / (cloud.paths.shape[2] - 1)
    k = replan / step
    if not (step - 1e-12 <= replan <= cloud.delta_s + 1e-9) or abs(k - round(k)) > 1e-6:
        raise ArtifactError(path, "attributes", f"{g}@replan_s {replan!r}: expected a multiple of the path sample "
                                                f"time {step:.6g} s, at most Δ = {cloud.delta_s} s")


def _mode_set(path, d, a, name, entry, base: Tables, lo, hi) -> Tables:
    """Table set ``name`` of the manifest as a :class:`Tables` of the vehicle's model: its cloud,
    value table, Ω_ε, fallback and runtime settings from /modes/<name>, checked."""
    g = mode_group(name)
    at = a[g]
    if at.get("cloud") != entry["cloud"] or at.get("value") != entry["value"]:
        raise ArtifactError(path, "manifest", f"{g}@cloud/@value {at.get('cloud')!r}/{at.get('value')!r} disagree "
                                              f"with the manifest's table set {entry!r}")
    params = _json(path, g, at, "parameters_json")
    try:
        lo_s, hi_s = (np.asarray(b, dtype=np.float64) for b in make_model(base.model_name, params).control_bounds())
    except Exception as e:  # noqa: BLE001
        raise ArtifactError(path, "model", f"{g}@parameters_json {params!r}: not parameters of model "
                                           f"{base.model_name!r}: {e}") from None
    if lo_s.shape != lo.shape or np.any(lo_s < lo - 1e-12) or np.any(hi_s > hi + 1e-12):
        raise ArtifactError(path, "model", f"{g}@parameters_json: the set's control bounds {lo_s.tolist()} .. "
                                           f"{hi_s.tolist()} are not within the vehicle's {lo.tolist()} .. {hi.tolist()}")
    cloud, value = base.clouds[entry["cloud"]], base.values[entry["value"]]
    if tuple(value.state_axes) != tuple(base.value.state_axes):
        raise ArtifactError(path, "grid", f"{value_group(entry['value'])}@state_axes {list(value.state_axes)}: a table "
                                          f"set's V is over the default's state axes {list(base.value.state_axes)}")
    _within(path, "bounds", f"{cloud_group(entry['cloud'])}/controls", cloud.controls, lo_s, hi_s)
    levels = np.asarray(d[f"{g}/levels"], dtype=np.float64)
    fb_ctl = np.asarray(d[f"{g}/fallback_controls"], dtype=np.float64)
    fb_pt = np.asarray(d[f"{g}/fallback_point"], dtype=np.float64)
    n, m = len(base.state_names), len(base.control_names)
    if fb_ctl.shape != (cloud.segments, m) or fb_pt.shape != (n,) or levels.ndim != 2 or levels.shape[1] != m:
        raise ArtifactError(path, "fallback", f"{g}: fallback controls {fb_ctl.shape} / point {fb_pt.shape} / levels "
                                              f"{levels.shape}; expected ({cloud.segments}, {m}) / ({n},) / (Nu, {m})")
    for k, arr in (("levels", levels), ("fallback_controls", fb_ctl), ("fallback_point", fb_pt)):
        _finite(path, "finite" if k == "levels" else "fallback", f"{g}/{k}", arr)
    _within(path, "bounds", f"{g}/levels", levels, lo_s, hi_s)
    _within(path, "fallback", f"{g}/fallback_controls", fb_ctl, lo_s, hi_s)
    budget_us = _number(path, g, at, "budget_us", positive=True)
    chunk_size = _number(path, g, at, "chunk_size", positive=True, integer=True)
    margin = _number(path, g, at, "obstacle_margin_m", nonneg=True)
    replan = _number(path, g, at, "replan_s", positive=True)
    _check_replan(path, g, replan, cloud)
    for arr in (levels, fb_ctl, fb_pt):
        arr.setflags(write=False)
    attrs = dict(base.attrs)
    attrs["/cloud"], attrs["/value"] = a[cloud_group(entry["cloud"])], a[value_group(entry["value"])]
    return dataclasses.replace(base, model_parameters=params, cloud_name=entry["cloud"], value_name=entry["value"],
                               control_levels=levels, fallback_controls=fb_ctl, fallback_point=fb_pt,
                               budget_us=float(budget_us), chunk_size=int(chunk_size), obstacle_margin_m=float(margin),
                               replan_s=float(replan), compiled_obstacles=value.compiled_obstacles, attrs=attrs,
                               modes={}, place_tables={}, table_set=name)


def _tables(path, art, lazy=False) -> Tables:
    d, a = art.datasets, art.attrs
    model, rt = a["/model"], a["/runtime"]
    try:
        manifest = parse_manifest(a["/"]["manifest_json"])
    except LayoutProblem as e:
        raise ArtifactError(path, e.check, e.detail) from None
    vehicle, lo, hi, symmetry, state_names, control_names, params, inv = _read_model(path, "/model", model)
    n, m = len(state_names), len(control_names)

    def make_readers(symmetry, lo, hi, n, m):
        """The checked readers of one model's clouds and value tables (the vehicle's, or a channel's)."""
        def f64(name):
            return np.asarray(d[name], dtype=np.float64)

        def cloud_table(name) -> CloudTable:
            g = cloud_group(name)
            cl = a[g]
            pts, ctl, cost, paths = (f64(f"{g}/{k}") for k in ("points", "controls", "cost", "paths"))
            margin = f64(f"{g}/margin") if f"{g}/margin" in d else None
            K = _number(path, g, cl, "segments", positive=True, integer=True)
            try:
                s_lo, s_hi, s_pts = slice_grid(a, g)
            except LayoutProblem as e:
                raise ArtifactError(path, e.check, e.detail) from None
            axes = _axes_list(_json(path, g, cl, "slice_axes"))
            if axes is None or axes != (symmetry["velocity_axes"] if s_pts else ()):
                raise ArtifactError(path, "slices", f"{g}@slice_axes {cl['slice_axes']!r}: expected the model's velocity "
                                                    f"axes {list(symmetry['velocity_axes'])} (none for one slice)")
            P = math.prod(s_pts)
            checks = [   # shapes were checked against the layout before the read; re-asserted where used
                (pts.ndim == 3 and pts.shape[0] == P and pts.shape[2] == n and pts.shape[1] > 0,
                 f"{g}/points has shape {pts.shape}"),
                (ctl.shape == (pts.shape[1], K, m), f"{g}/controls has shape {ctl.shape}, expected "
                                                    f"({pts.shape[1]}, {K}, {m})"),
                (cost.shape == pts.shape[:2], f"{g}/cost has shape {cost.shape}"),
                (paths.ndim == 4 and paths.shape[:2] == pts.shape[:2] and paths.shape[2] >= 2 and paths.shape[3] == n,
                 f"{g}/paths has shape {paths.shape}, expected ({P}, {pts.shape[1]}, S >= 2, {n})"),
                (margin is None or margin.shape == pts.shape[:2], f"{g}/margin has shape "
                                                                  f"{None if margin is None else margin.shape}"),
            ]
            for ok, why in checks:
                if not ok:
                    raise ArtifactError(path, "layout", why)
            for k, arr in (("points", pts), ("controls", ctl), ("cost", cost), ("paths", paths), ("margin", margin)):
                if arr is not None:
                    _finite(path, "finite", f"{g}/{k}", arr)
            _within(path, "bounds", f"{g}/controls", ctl, lo, hi)
            delta_s = _number(path, g, cl, "delta_s", positive=True)
            time_s = _number(path, g, cl, "time_s", positive=True)
            sel = cl.get("selection")
            if sel not in SELECTIONS:
                raise ArtifactError(path, "attributes", f"{g}@selection is {sel!r}; expected one of {SELECTIONS}")
            for arr in (pts, ctl, cost, paths, margin):
                if arr is not None:
                    arr.setflags(write=False)      # decisions hand out views: nobody may edit the tables
            return CloudTable(name=name, points=pts, controls=ctl, cost=cost, paths=paths, slice_axes=axes,
                              slice_lower=s_lo, slice_upper=s_hi, slice_points=s_pts, selection=sel,
                              delta_s=float(delta_s), segments=int(K), time_s=float(time_s), margin=margin, attrs=cl)

        def value_table(name) -> ValueTable:
            g = value_group(name)
            val = a[g]
            try:
                grid = GridSpec.from_attrs(val)
            except (KeyError, ValueError, TypeError) as e:
                raise ArtifactError(path, "grid", f"{g} grid attributes: {e}") from None
            if not (all(math.isfinite(v) for v in grid.lower + grid.upper) and
                    all(isinstance(p, bool) for p in val["periodic"])):
                raise ArtifactError(path, "grid", f"{g}@lower/upper must be finite, {g}@periodic booleans")
            axes = _axes_list(_json(path, g, val, "state_axes"))
            if (axes is None or len(axes) != grid.ndim or any(not 0 <= x < n for x in axes)
                    or list(axes) != sorted(set(axes)) or not set(symmetry["pose_axes"]) <= set(axes)):
                raise ArtifactError(path, "grid", f"{g}@state_axes {val['state_axes']!r}: expected {grid.ndim} increasing "
                                                  f"state indices in [0, {n}) holding the pose axes "
                                                  f"{list(symmetry['pose_axes'])}")
            V = f64(f"{g}/V")
            if V.shape != grid.shape:
                raise ArtifactError(path, "layout", f"{g}/V has shape {V.shape}, grid says {grid.shape}")
            _finite(path, "finite", f"{g}/V", V)
            V_T = d.get(f"{g}/V_T")
            if V_T is not None:
                _finite(path, "finite", f"{g}/V_T", V_T)
            kind = val.get("kind")
            if kind not in VALUE_KINDS:
                raise ArtifactError(path, "attributes", f"{g}@kind is {kind!r}; expected one of {VALUE_KINDS}")
            v_max = _number(path, g, val, "v_max", positive=True)
            times_s = None
            if "times_s" in val:
                times_s = np.asarray(val["times_s"], dtype=np.float64)
                _finite(path, "attributes", f"{g}@times_s", times_s)
            target = _json(path, g, val, "target_json")
            rc = _json(path, g, val, "running_cost_json")
            dp = _json(path, g, val, "dp_model_json")
            if not isinstance(rc, dict):
                raise ArtifactError(path, "attributes", f"{g}@running_cost_json is not a JSON object")
            if not (isinstance(dp, dict) and isinstance(dp.get("name"), str) and isinstance(dp.get("parameters"), dict)):
                raise ArtifactError(path, "attributes", f"{g}@dp_model_json is not {{name, parameters}}")
            V.setflags(write=False)
            return ValueTable(name=name, grid=grid, state_axes=axes, V=V, kind=kind, v_max=float(v_max), target=target,
                              running_cost_json=val["running_cost_json"], V_T=V_T, times_s=times_s, dp_model=dp,
                              compiled_obstacles=_compiled_obstacles(path, g, val), attrs=val)

        return cloud_table, value_table

    cloud_table, value_table = make_readers(symmetry, lo, hi, n, m)

    def f64(name):
        return np.asarray(d[name], dtype=np.float64)

    cname, vname = rt.get("cloud"), rt.get("value")
    if cname not in manifest["clouds"] or vname not in manifest["values"]:
        raise ArtifactError(path, "manifest", f"/runtime@cloud {cname!r} / @value {vname!r} are not in the manifest")
    own = channel_tables(manifest)          # read below with their channel's model
    clouds = LazyTables({k: e for k, e in manifest["clouds"].items() if ("clouds", k) not in own},
                        _guarded(path, cloud_table))
    values = LazyTables({k: e for k, e in manifest["values"].items() if ("values", k) not in own},
                        _guarded(path, value_table))
    channels = {name: _channel(path, a, name, entry, make_readers) for name, entry in
                manifest.get("channels", {}).items()}
    default_cloud, default_value = clouds[cname], values[vname]     # checked now, lazy or not
    if not lazy:                                                    # eager: every table checked at load
        clouds = {k: clouds[k] for k in clouds}
        values = {k: values[k] for k in values}

    levels = f64("/controls/levels")
    fb_ctl, fb_pt = f64("/runtime/fallback_controls"), f64("/runtime/fallback_point")
    K = default_cloud.segments
    if fb_ctl.shape != (K, m) or fb_pt.shape != (n,):
        raise ArtifactError(path, "fallback", f"fallback controls {fb_ctl.shape} / point {fb_pt.shape}; "
                                              f"expected ({K}, {m}) / ({n},)")
    _finite(path, "finite", "/controls/levels", levels)
    _finite(path, "fallback", "/runtime/fallback_controls", fb_ctl)
    _finite(path, "fallback", "/runtime/fallback_point", fb_pt)
    _within(path, "bounds", "/controls/levels", levels, lo, hi)
    _within(path, "fallback", "/runtime/fallback_controls", fb_ctl, lo, hi)
    ttr = d.get("/backward/time_to_reach")
    if ttr is not None and (np.any(np.isnan(ttr)) or np.any(ttr < 0)):
        raise ArtifactError(path, "finite", "/backward/time_to_reach holds NaN or negative times")
    budget_us = _number(path, "/runtime", rt, "budget_us", positive=True)
    chunk_size = _number(path, "/runtime", rt, "chunk_size", positive=True, integer=True)
    margin = _number(path, "/runtime", rt, "obstacle_margin_m", nonneg=True, default=0.0)
    replan = _number(path, "/runtime", rt, "replan_s", positive=True, default=default_cloud.delta_s)
    backward = None
    if "/backward" in a:
        backward = {"target": _json(path, "/backward", a["/backward"], "target_json"),
                    "horizon_s": float(_number(path, "/backward", a["/backward"], "horizon_s"))}
    for arr in (levels, fb_ctl, fb_pt):
        arr.setflags(write=False)
    attrs = dict(a)
    attrs["/cloud"], attrs["/value"] = a[cloud_group(cname)], a[value_group(vname)]    # schema-1 aliases
    base = Tables(path=str(path), sha256=art.sha256, model_name=model["name"],
                  model_parameters=params, state_names=state_names, control_names=control_names, invariance=inv,
                  symmetry=symmetry, clouds=clouds, values=values, cloud_name=cname, value_name=vname,
                  manifest=manifest, control_levels=levels, fallback_controls=fb_ctl, fallback_point=fb_pt,
                  budget_us=float(budget_us), chunk_size=int(chunk_size), attrs=attrs, time_to_reach=ttr,
                  backward=backward, compiled_obstacles=default_value.compiled_obstacles,
                  obstacle_margin_m=float(margin), replan_s=float(replan), signed_by=art.signed_by, lazy=lazy,
                  channels=channels)
    if not manifest.get("modes"):
        return base
    modes = {name: _mode_set(path, d, a, name, entry, base, lo, hi) for name, entry in manifest["modes"].items()}
    return dataclasses.replace(base, modes=modes, place_tables=dict(manifest.get("place_tables", {})))
