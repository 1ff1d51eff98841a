"""Schema v2 of the asmpc tables artifact: what must be in the file, with units.

n = number of states, m = number of controls, Nu = |Ω_ε|; per cloud: P slices (initial
velocities on the slice grid; 1 when the model has no velocity axes), N points per slice,
K segments N_Δ, S path samples per point (K × substeps + 1); per value table: its grid
over its ``state_axes``. Every dataset carries attributes ``sha256`` (digest of dtype,
shape and bytes) and ``units``. The root attribute ``attributes_sha256`` digests every
other attribute in the file. The root ``manifest_json`` names the tables:

    {"clouds": {"main": {"slices": P, "slice_axes": [3, 4], "time_s": Δ}},
     "values": {"main": {"state_axes": [0, 1, 2], "shape": [81, 81, 48]}},
     "default": {"cloud": "main", "value": "main"},
     "channels": {"depth": {"cloud": "depth", "value": "depth"}},      # optional
     "modes": {"careful": {"cloud": "careful", "value": "careful"}},   # optional
     "place_tables": {"collision_avoidance": "careful"}}               # optional

A channel (optional, e.g. the depth channel) is a decoupled mode with its own model: its
group /channels/<name> holds the model's description and runtime settings
(``CHANNEL_ATTRIBUTES``); its cloud and value table are read with that model.

A table set (optional, a ``[modes.<name>]`` of the vehicle config) is another cloud and value
table of the vehicle's own model with its own Ω_ε, fallback and runtime settings: its group
/modes/<name> holds ``MODE_ATTRIBUTES`` and the datasets ``MODE_DATASETS``; ``place_tables``
binds places of the system supervisor to sets (docs/hybrid.md, "Places binding tables").

Groups may hold more than listed here (later schema minors add, never remove); readers
ignore attributes they do not know. Table names are ``[A-Za-z0-9_]{1,64}``.
"""

from __future__ import annotations

import json
import math
import re

SCHEMA_VERSION = 2
FORMAT = "asmpc-tables"
#: the largest number of slices one cloud may hold
MAX_SLICES = 4096
TABLE_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")

#: datasets outside the named tables: path -> (dtype kind, shape in symbols, units, meaning)
GLOBAL_DATASETS = {
    "/controls/levels": ("float", "(Nu, m)", "control units", "Ω_ε, the discrete control set"),
    "/runtime/fallback_controls": ("float", "(K, m)", "control units", "control sequence of the fallback decision"),
    "/runtime/fallback_point": ("float", "(n,)", "state units, body frame",
                                "end state of the fallback sequence (from the middle slice, /runtime@fallback_slice)"),
}

#: datasets of every cloud /clouds/<name>/: name -> (dtype kind, shape, units, meaning)
CLOUD_DATASETS = {
    "points": ("float", "(P, N, n)", "state units; pose axes in the body frame",
               "end state of each attainable point after Δ, per slice"),
    "controls": ("float", "(N, K, m)", "control units",
                 "piecewise-constant control sequence reaching point i (shared by every slice)"),
    "cost": ("float", "(P, N)", "cost", "running cost accumulated along the point's path, per slice"),
    "paths": ("float", "(P, N, S, n)", "state units; pose axes in the body frame",
              "intermediate states of each path, start included, per slice"),
}
CLOUD_OPTIONAL_DATASETS = {
    "margin": ("float", "(P, N)", "m", "each point's distance to the cloud's boundary over the pose axes "
               "(asmpc/offline/margins.py; written with cloud.margins = true)"),
}

#: datasets of every value table /values/<name>/
VALUE_DATASETS = {
    "V": ("float", "grid.shape", "cost", "value function V(e) on the grid, e = state relative to the target"),
}
VALUE_OPTIONAL_DATASETS = {
    "V_T": ("float", "(J+1, *grid.shape)", "cost",
            "finite-horizon values V_{jΔ}, time to go @times_s; V is V_{T-Δ}"),
}

#: datasets present only when the config asks for them (outside the named tables)
OPTIONAL_DATASETS = {
    "/backward/time_to_reach": ("float", "grid.shape (the default value table's grid)", "s",
                                "minimum time to reach the set /backward@target_json (inf: not from inside the grid)"),
}

#: every dataset, by path pattern (documentation; ``<cloud>``/``<value>`` stand for a table name)
DATASETS = {**GLOBAL_DATASETS,
            **{f"/clouds/<cloud>/{k}": v for k, v in CLOUD_DATASETS.items()},
            **{f"/values/<value>/{k}": v for k, v in VALUE_DATASETS.items()}}

#: group path -> required attributes (name: meaning)
ATTRIBUTES = {
    "/": {
        "format": "always 'asmpc-tables'",
        "schema_version": "integer, 2 for this layout",
        "asmpc_version": "version of the compiler that wrote the file",
        "created": "UTC time of the build, ISO 8601",
        "config_toml": "the vehicle config text the tables were built from",
        "config_sha256": "SHA-256 of config_toml",
        "attributes_sha256": "SHA-256 of every other attribute in the file (canonical JSON)",
        "structure_sha256": "SHA-256 of the sorted [path, kind, dtype, shape] of every group and dataset",
        "manifest_json": "the named tables: clouds (slices, slice axes, time), values (state axes, shape), default",
    },
    "/model": {
        "name": "model name (asmpc.models registry)",
        "parameters_json": "model parameters as JSON",
        "state_names": "JSON list", "state_units": "JSON list",
        "control_names": "JSON list", "control_units": "JSON list",
        "invariance": "'se2' (cloud stored in the body frame, moved by SE(2) online), 'translation' or 'none'",
        "symmetry_json": "{kind, pose_axes, velocity_axes}: the model's structured symmetry",
        "disturbance_names": "JSON list: the components of the disturbance input d",
    },
    "/controls": {},
    "/runtime": {
        "budget_us": "per-step time budget [µs]", "chunk_size": "cloud points evaluated between budget checks",
        "cloud": "name of the cloud the controller steps on", "value": "name of the value table it steps on",
    },
    "/build": {
        "seconds": "total build wall time [s]", "cloud_seconds": "cloud build [s]", "value_seconds": "DP [s]",
        "devices": "JAX devices used", "platform": "JAX platform", "jax_version": "JAX version",
        "dtype": "DP float type",
    },
}

#: required attributes of every /clouds/<name>
CLOUD_ATTRIBUTES = {
    "delta_s": "control horizon Δ [s]", "segments": "N_Δ", "integration_step_s": "RK4 step [s]",
    "time_s": "time of the stored end points [s] (Δ; intermediate times later)",
    "merge_resolution": "ε-net cell per state axis", "n_sequences": "sequences before merging",
    "epsilon": "covering radius of Ω_ε in velocity space", "hausdorff_bound": "ε Δ e^{K_f Δ} (Prop. 5.5.1)",
    "hausdorff_estimate": "measured d_H to a denser reference cloud (middle slice)",
    "heading_scale_m": "m per rad in d_H",
    "slice_axes": "JSON list: the state indices the slices are taken over (the model's velocity axes)",
    "slice_lower": "JSON list: slice grid lower bound per slice axis",
    "slice_upper": "JSON list: slice grid upper bound per slice axis",
    "slice_points": "JSON list: slice grid points per slice axis (P = their product; 1 when empty)",
    "selection": "'nearest' or 'interpolate': how the runtime picks a cloud for the current velocities",
}

#: required attributes of every /values/<name>
VALUE_ATTRIBUTES = {
    "lower": "grid lower bounds (state units)", "upper": "grid upper bounds",
    "shape": "points per axis", "periodic": "periodic axes (bool)",
    "state_axes": "JSON list: the state indices the grid is over",
    "kind": "'first_exit' (target set), 'infinite' or 'finite_horizon'",
    "dt_s": "DP time step h [s]", "running_cost_json": "running-cost weights of the DP",
    "target_json": "target set in target-relative coordinates", "v_max": "value meaning 'cannot reach'",
    "iterations": "value-iteration sweeps", "residual": "max |V_k+1 - V_k| at the end", "converged": "bool",
    "dp_model_json": "{name, parameters} of the model the DP used (e.g. the kinematic reduction)",
}


#: required attributes of every decoupled channel /channels/<name> (schema 2 minor addition: a
#: channel has its own model, named tables and runtime settings; e.g. the depth channel)
CHANNEL_ATTRIBUTES = {
    "name": "the channel's model name", "parameters_json": "its parameters as JSON",
    "state_names": "JSON list", "state_units": "JSON list", "control_names": "JSON list",
    "control_units": "JSON list", "invariance": "'translation' (the channel's pose axes translate)",
    "symmetry_json": "{kind, pose_axes, velocity_axes}", "disturbance_names": "JSON list",
    "cloud": "name of the channel's cloud", "value": "name of the channel's value table",
    "budget_us": "per-step time budget [µs]", "replan_s": "the channel decides every replan_s [s]",
    "fallback_control_json": "JSON list: the control held by the fallback decision",
    "limits_json": "JSON object: the channel's state limits (depth: depth_min_m, depth_max_m, pitch_max_rad)",
}


#: required attributes of every table set /modes/<name> (schema 2 minor addition)
MODE_ATTRIBUTES = {
    "cloud": "name of the set's cloud", "value": "name of the set's value table",
    "parameters_json": "the set's model parameters as JSON (the vehicle's model, e.g. with a lower speed limit)",
    "budget_us": "per-step time budget [µs]", "chunk_size": "cloud points evaluated between budget checks",
    "obstacle_margin_m": "clearance kept from on-line obstacles [m]", "replan_s": "decide every replan_s [s]",
}

#: datasets of every table set /modes/<name>/ (K = the set's cloud's segments)
MODE_DATASETS = {
    "levels": ("float", "(Nu, m)", "control units", "the set's Ω_ε"),
    "fallback_controls": ("float", "(K, m)", "control units", "control sequence of the set's fallback decision"),
    "fallback_point": ("float", "(n,)", "state units, body frame", "end state of the set's fallback sequence"),
}


def channel_group(name: str) -> str:
    return f"/channels/{name}"


def mode_group(name: str) -> str:
    return f"/modes/{name}"


def cloud_group(name: str) -> str:
    return f"/clouds/{name}"


def value_group(name: str) -> str:
    return f"/values/{name}"


def dataset_units(path: str) -> str:
    """The ``units`` attribute the writer stores for a dataset path."""
    if path in GLOBAL_DATASETS or path in OPTIONAL_DATASETS:
        return {**GLOBAL_DATASETS, **OPTIONAL_DATASETS}[path][2]
    parts = path.strip("/").split("/")
    if len(parts) == 3 and parts[0] == "clouds":
        return {**CLOUD_DATASETS, **CLOUD_OPTIONAL_DATASETS}.get(parts[2], ("", "", "", ""))[2]
    if len(parts) == 3 and parts[0] == "values":
        return {**VALUE_DATASETS, **VALUE_OPTIONAL_DATASETS}.get(parts[2], ("", "", "", ""))[2]
    if len(parts) == 3 and parts[0] == "modes":
        return MODE_DATASETS.get(parts[2], ("", "", "", ""))[2]
    return ""


class LayoutProblem(ValueError):
    """A declared shape disagrees with the layout; ``check`` names the failed check."""

    def __init__(self, check: str, detail: str):
        self.check, self.detail = check, detail
        super().__init__(detail)


def _int(v) -> int | None:
    if isinstance(v, bool) or not isinstance(v, int):
        return None
    return v


def _json(attrs, group, name):
    try:
        return json.loads(attrs[group][name])
    except (TypeError, ValueError) as e:
        raise LayoutProblem("layout", f"{group}@{name} is not JSON: {e}") from None


def _json_list(attrs, group, name) -> list:
    v = _json(attrs, group, name)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise LayoutProblem("layout", f"{group}@{name} is not a JSON list of names")
    return v


def _axes(v, n, what) -> tuple[int, ...]:
    """A list of distinct state indices in [0, n)."""
    if not isinstance(v, list) or any(_int(x) is None or not 0 <= x < n for x in v) or len(set(v)) != len(v):
        raise LayoutProblem("layout", f"{what} is {v!r}; expected a list of distinct state indices in [0, {n})")
    return tuple(v)


def parse_manifest(raw) -> dict:
    """The root ``manifest_json`` as {"clouds": {name: entry}, "values": {name: entry},
    "default": {"cloud", "value"}}; raises :class:`LayoutProblem` (check ``manifest``)."""
    try:
        man = json.loads(raw)
    except (TypeError, ValueError) as e:
        raise LayoutProblem("manifest", f"/@manifest_json is not JSON: {e}") from None
    if not isinstance(man, dict):
        raise LayoutProblem("manifest", "/@manifest_json is not a JSON object")
    for kind in ("clouds", "values"):
        tabs = man.get(kind)
        if not isinstance(tabs, dict) or not tabs:
            raise LayoutProblem("manifest", f"/@manifest_json: {kind!r} is not a non-empty object of named tables")
        for name, entry in tabs.items():
            if not TABLE_NAME.fullmatch(name):
                raise LayoutProblem("manifest", f"/@manifest_json: table name {name!r} is not [A-Za-z0-9_]{{1,64}}")
            if not isinstance(entry, dict):
                raise LayoutProblem("manifest", f"/@manifest_json: {kind}.{name} is not an object")
    d = man.get("default")
    if not isinstance(d, dict) or d.get("cloud") not in man["clouds"] or d.get("value") not in man["values"]:
        raise LayoutProblem("manifest", f"/@manifest_json: default {d!r} does not name a cloud and a value table "
                                        "of the manifest")
    ch = man.get("channels", {})
    if not isinstance(ch, dict):
        raise LayoutProblem("manifest", "/@manifest_json: 'channels' is not an object of named channels")
    claimed = {d["cloud"], d["value"]}

    def claim(kind, name, entry, others):
        """A channel's or table set's entry names a cloud and a value table no one else uses."""
        if (not isinstance(entry, dict) or entry.get("cloud") not in man["clouds"]
                or entry.get("value") not in man["values"]):
            raise LayoutProblem("manifest", f"/@manifest_json: {kind} {name!r} ({entry!r}) does not name a cloud "
                                            "and a value table of the manifest")
        if entry["cloud"] in claimed or entry["value"] in claimed:
            raise LayoutProblem("manifest", f"/@manifest_json: {kind} {name!r} shares a table with the default "
                                            f"tables{others}")
        claimed.update((entry["cloud"], entry["value"]))

    for name, entry in ch.items():
        if not TABLE_NAME.fullmatch(name):
            raise LayoutProblem("manifest", f"/@manifest_json: channel name {name!r} is not [A-Za-z0-9_]{{1,64}}")
        claim("channel", name, entry, " or another channel")
    modes = man.get("modes", {})
    if not isinstance(modes, dict):
        raise LayoutProblem("manifest", "/@manifest_json: 'modes' is not an object of named table sets")
    for name, entry in modes.items():
        if not TABLE_NAME.fullmatch(name) or name in ch:
            raise LayoutProblem("manifest", f"/@manifest_json: table-set name {name!r} is not [A-Za-z0-9_]{{1,64}} "
                                            "or is a channel's")
        claim("table set", name, entry, ", a channel or another set")
    binding = man.get("place_tables", {})
    if not isinstance(binding, dict) or not all(isinstance(k, str) for k in binding):
        raise LayoutProblem("manifest", "/@manifest_json: 'place_tables' is not an object {place: table set}")
    for place, name in binding.items():
        if name not in modes:
            raise LayoutProblem("manifest", f"/@manifest_json: place_tables binds place {place!r} to table set "
                                            f"{name!r}, which the artifact does not hold (its sets: "
                                            f"{sorted(modes) or 'none'})")
    return man


def channel_tables(manifest: dict) -> set:
    """The names of the clouds and value tables that belong to a channel (read with its model)."""
    out = set()
    for entry in manifest.get("channels", {}).values():
        out |= {("clouds", entry["cloud"]), ("values", entry["value"])}
    return out


def required_datasets(manifest: dict) -> list[str]:
    """Every dataset path a file with this manifest must hold."""
    out = list(GLOBAL_DATASETS)
    for c in manifest["clouds"]:
        out += [f"{cloud_group(c)}/{k}" for k in CLOUD_DATASETS]
    for v in manifest["values"]:
        out += [f"{value_group(v)}/{k}" for k in VALUE_DATASETS]
    for s in manifest.get("modes", {}):
        out += [f"{mode_group(s)}/{k}" for k in MODE_DATASETS]
    return out


def required_attributes(manifest: dict) -> dict:
    """{group: required attribute names} for a file with this manifest."""
    out = {g: list(a) for g, a in ATTRIBUTES.items()}
    for c in manifest["clouds"]:
        out[cloud_group(c)] = list(CLOUD_ATTRIBUTES)
    for v in manifest["values"]:
        out[value_group(v)] = list(VALUE_ATTRIBUTES)
    for c in manifest.get("channels", {}):
        out[channel_group(c)] = list(CHANNEL_ATTRIBUTES)
    for s in manifest.get("modes", {}):
        out[mode_group(s)] = list(MODE_ATTRIBUTES)
    return out


def check_tree(manifest: dict, groups, datasets) -> None:
    """Only the manifest's tables live under /clouds, /values and /modes (a table not in the
    manifest would be one nobody checks); raises :class:`LayoutProblem` (check ``manifest``)."""
    for kind in ("clouds", "values", "modes"):
        names = manifest.get(kind, {})
        for g in list(groups) + list(datasets):
            parts = g.strip("/").split("/")
            if parts[0] == kind and len(parts) >= 2 and parts[1] not in names:
                raise LayoutProblem("manifest", f"{g} belongs to no {kind[:-1]} of /@manifest_json")
            if parts[0] == kind and len(parts) == 1 and g in datasets:
                raise LayoutProblem("manifest", f"{g} is a dataset; /{kind} holds named tables")


def slice_grid(attrs: dict, group: str) -> tuple[tuple[float, ...], tuple[float, ...], tuple[int, ...]]:
    """(lower, upper, points) of a cloud's slice grid, checked; raises ``LayoutProblem("slices")``."""
    a = attrs[group]

    def vec(name):
        try:
            v = json.loads(a[name])
        except (TypeError, ValueError) as e:
            raise LayoutProblem("slices", f"{group}@{name} is not JSON: {e}") from None
        if not isinstance(v, list):
            raise LayoutProblem("slices", f"{group}@{name} is {v!r}; expected a JSON list")
        return v
    lo, hi, pts = vec("slice_lower"), vec("slice_upper"), vec("slice_points")
    if not len(lo) == len(hi) == len(pts):
        raise LayoutProblem("slices", f"{group}: slice_lower/upper/points have lengths {len(lo)}/{len(hi)}/{len(pts)}")
    for i in range(len(pts)):
        p = _int(pts[i])
        ok = p is not None and 1 <= p <= MAX_SLICES
        ok = ok and all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)
                        for x in (lo[i], hi[i]))
        ok = ok and (hi[i] > lo[i] if p > 1 else hi[i] == lo[i])
        if not ok:
            raise LayoutProblem("slices", f"{group}: slice axis {i}: lower {lo[i]!r}, upper {hi[i]!r}, points "
                                          f"{pts[i]!r}; expected finite bounds, upper > lower, an integer >= 1 "
                                          "(1 point: upper = lower)")
    P = math.prod(pts)
    if P > MAX_SLICES:
        raise LayoutProblem("slices", f"{group}: {P} slices (max {MAX_SLICES})")
    return tuple(float(x) for x in lo), tuple(float(x) for x in hi), tuple(int(x) for x in pts)


def _grid_shape(attrs, group, nd) -> tuple:
    raw = attrs[group]["shape"]
    grid = tuple(_int(v) for v in raw) if isinstance(raw, list) else None
    if grid is None or len(grid) != nd or any(g is None or g < 2 for g in grid):
        raise LayoutProblem("shape", f"{group}@shape is {raw!r}; expected {nd} integers >= 2 "
                                     f"(one per axis of @state_axes)")
    return grid


def _want(shapes, name, w, check="shape"):
    if tuple(shapes[name]) != tuple(w):
        raise LayoutProblem(check, f"{name} has shape {tuple(shapes[name])}, expected {tuple(w)}")


def check_shapes(attrs: dict, shapes: dict, manifest: dict | None = None) -> None:
    """Check every declared dataset shape against the layout's symbols, before any data is read.

    ``attrs``: {group: {name: plain value}}, ``shapes``: {dataset path: declared shape},
    ``manifest``: :func:`parse_manifest` of the root (parsed here when None). The symbols
    come from the attributes (n, m: state and control names; per cloud K = @segments and
    P = prod(@slice_points); per value table its grid @shape over @state_axes) and the
    datasets (N: points per slice, S: path samples). The manifest's entries must agree with
    the groups. Raises :class:`LayoutProblem` (checks ``shape``, ``segments``, ``slices``,
    ``fallback``, ``manifest``, ``layout``).
    """
    man = parse_manifest(attrs["/"]["manifest_json"]) if manifest is None else manifest
    n = len(_json_list(attrs, "/model", "state_names"))
    m = len(_json_list(attrs, "/model", "control_names"))
    if n < 1 or m < 1:
        raise LayoutProblem("layout", f"the model has {n} states and {m} controls")
    sizes = {}           # (kind, table) -> (n, m) of a channel's tables (its own model)
    for ch, centry in man.get("channels", {}).items():
        cg = channel_group(ch)
        if cg not in attrs:
            raise LayoutProblem("layout", f"{cg} is missing (channel {ch!r} of /@manifest_json)")
        nm = (len(_json_list(attrs, cg, "state_names")), len(_json_list(attrs, cg, "control_names")))
        if nm[0] < 1 or nm[1] < 1:
            raise LayoutProblem("layout", f"{cg}: the channel's model has {nm[0]} states and {nm[1]} controls")
        sizes[("clouds", centry["cloud"])] = sizes[("values", centry["value"])] = nm
    n0, m0 = n, m
    segments = {}
    for c, entry in man["clouds"].items():
        g = cloud_group(c)
        a = attrs[g]
        n, m = sizes.get(("clouds", c), (n0, m0))
        K = _int(a["segments"])
        if K is None or K < 1:
            raise LayoutProblem("segments", f"{g}@segments is {a['segments']!r}; expected an integer >= 1")
        segments[c] = K
        axes = _axes(_json(attrs, g, "slice_axes"), n, f"{g}@slice_axes")
        lo, hi, pts = slice_grid(attrs, g)
        if len(pts) != len(axes):
            raise LayoutProblem("slices", f"{g}: {len(axes)} slice axes and a slice grid of {len(pts)} axes")
        P = math.prod(pts)
        pts_shape = shapes[f"{g}/points"]
        if len(pts_shape) != 3 or pts_shape[0] != P or pts_shape[1] < 1 or pts_shape[2] != n:
            raise LayoutProblem("shape", f"{g}/points has shape {tuple(pts_shape)}, expected ({P}, N >= 1, {n})")
        N = pts_shape[1]
        paths = shapes[f"{g}/paths"]
        if len(paths) != 4 or paths[0] != P or paths[1] != N or paths[3] != n or paths[2] < 2:
            raise LayoutProblem("shape", f"{g}/paths has shape {tuple(paths)}, expected ({P}, {N}, S >= 2, {n})")
        if (paths[2] - 1) % K:
            raise LayoutProblem("segments", f"{g}/paths has {paths[2]} samples per point: not K x substeps + 1 "
                                            f"for K = {g}@segments = {K}")
        ctl = shapes[f"{g}/controls"]
        if tuple(ctl) != (N, K, m):
            check = "segments" if len(ctl) == 3 and ctl[1] != K else "shape"
            raise LayoutProblem(check, f"{g}/controls has shape {tuple(ctl)}, expected ({N}, {K}, {m})")
        _want(shapes, f"{g}/cost", (P, N))
        if f"{g}/margin" in shapes:
            _want(shapes, f"{g}/margin", (P, N))
        if entry.get("slices") != P or entry.get("slice_axes") != list(axes) or entry.get("time_s") != a["time_s"]:
            raise LayoutProblem("manifest", f"/@manifest_json clouds.{c} = {entry!r} disagrees with {g}: "
                                            f"{P} slices over {list(axes)}, time_s {a['time_s']!r}")
    grids = {}
    for v, entry in man["values"].items():
        g = value_group(v)
        n = sizes.get(("values", v), (n0, m0))[0]
        axes = _axes(_json(attrs, g, "state_axes"), n, f"{g}@state_axes")
        grid = _grid_shape(attrs, g, len(axes))
        if not axes:
            raise LayoutProblem("shape", f"{g}@state_axes is empty")
        grids[v] = grid
        _want(shapes, f"{g}/V", grid)
        if f"{g}/V_T" in shapes:
            vt = tuple(shapes[f"{g}/V_T"])
            times = attrs[g].get("times_s")
            J1 = len(times) if isinstance(times, list) else None
            if J1 is None or vt != (J1, *grid):
                raise LayoutProblem("shape", f"{g}/V_T has shape {vt}, expected ({J1}, *{grid}) "
                                             f"(one table per {g}@times_s)")
        if entry.get("state_axes") != list(axes) or entry.get("shape") != list(grid):
            raise LayoutProblem("manifest", f"/@manifest_json values.{v} = {entry!r} disagrees with {g}: "
                                            f"state_axes {list(axes)}, shape {list(grid)}")
    n, m = n0, m0
    rt = attrs["/runtime"]
    if rt.get("cloud") not in man["clouds"] or rt.get("value") not in man["values"]:
        raise LayoutProblem("manifest", f"/runtime@cloud {rt.get('cloud')!r} / @value {rt.get('value')!r} do not "
                                        "name a cloud and a value table of /@manifest_json")
    K = segments[rt["cloud"]]
    _want(shapes, "/runtime/fallback_controls", (K, m), "fallback")
    _want(shapes, "/runtime/fallback_point", (n,), "fallback")
    lv = shapes["/controls/levels"]
    if len(lv) != 2 or lv[0] < 1 or lv[1] != m:
        raise LayoutProblem("shape", f"/controls/levels has shape {tuple(lv)}, expected (Nu >= 1, {m})")
    per_axis = attrs.get("/controls", {}).get("levels_per_axis")
    if isinstance(per_axis, list) and all(_int(v) is not None for v in per_axis):
        if len(per_axis) != m or math.prod(per_axis) != lv[0]:
            raise LayoutProblem("shape", f"/controls/levels has {lv[0]} rows; /controls@levels_per_axis "
                                         f"{per_axis} gives {math.prod(per_axis)}")
    for s_, entry in man.get("modes", {}).items():
        g = mode_group(s_)
        _want(shapes, f"{g}/fallback_controls", (segments[entry["cloud"]], m), "fallback")
        _want(shapes, f"{g}/fallback_point", (n,), "fallback")
        lv_s = shapes[f"{g}/levels"]
        if len(lv_s) != 2 or lv_s[0] < 1 or lv_s[1] != m:
            raise LayoutProblem("shape", f"{g}/levels has shape {tuple(lv_s)}, expected (Nu >= 1, {m})")
    if "/backward/time_to_reach" in shapes and tuple(shapes["/backward/time_to_reach"]) != grids[rt["value"]]:
        raise LayoutProblem("shape", f"/backward/time_to_reach has shape {tuple(shapes['/backward/time_to_reach'])}, "
                                     f"expected the grid {grids[rt['value']]} of value table {rt['value']!r}")
