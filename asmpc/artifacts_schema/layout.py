"""Schema v1 of the asmpc tables artifact: what must be in the file, with units.

n = number of states, m = number of controls, Nu = |Ω_ε|, N = cloud points, K = segments
N_Δ, S = path samples per point (K × substeps + 1). Every dataset carries attributes
``sha256`` (digest of dtype, shape and bytes) and ``units``. The root attribute
``attributes_sha256`` digests every other attribute in the file. Groups may hold more
than listed here (later schema minors add, never remove); readers ignore what they do not
know.
"""

SCHEMA_VERSION = 1
FORMAT = "asmpc-tables"

#: dataset path -> (dtype kind, shape in symbols, units, meaning)
DATASETS = {
    "/value/V": ("float", "grid.shape", "cost", "value function V(e) on the grid, e = state relative to the target"),
    "/controls/levels": ("float", "(Nu, m)", "control units", "Ω_ε, the discrete control set"),
    "/cloud/points": ("float", "(N, n)", "state units, body frame", "end state of each attainable point after Δ"),
    "/cloud/controls": ("float", "(N, K, m)", "control units", "piecewise-constant control sequence reaching the point"),
    "/cloud/cost": ("float", "(N,)", "cost", "running cost accumulated along the point's path"),
    "/cloud/paths": ("float", "(N, S, n)", "state units, body frame", "intermediate states of each path, start included"),
    "/runtime/fallback_controls": ("float", "(K, m)", "control units", "control sequence of the fallback decision"),
    "/runtime/fallback_point": ("float", "(n,)", "state units, body frame", "end state of the fallback sequence"),
}

#: datasets present only when the config asks for them
OPTIONAL_DATASETS = {
    "/value/V_T": ("float", "(J+1, *grid.shape)", "cost",
                   "finite-horizon values V_{jΔ}, time to go /value@times_s; /value/V is V_{T-Δ}"),
    "/backward/time_to_reach": ("float", "grid.shape", "s",
                                "minimum time to reach the set /backward@target_json (inf: not from inside the grid)"),
}

#: group path -> required attributes (name: meaning)
ATTRIBUTES = {
    "/": {
        "format": "always 'asmpc-tables'",
        "schema_version": "integer, 1 for this layout",
        "asmpc_version": "version of the compiler that wrote the file",
        "created": "UTC time of the build, ISO 8601",
        "config_toml": "the vehicle config text the tables were built from",
        "config_sha256": "SHA-256 of config_toml",
        "attributes_sha256": "SHA-256 of every other attribute in the file (canonical JSON)",
        "structure_sha256": "SHA-256 of the sorted [path, kind, dtype, shape] of every group and dataset",
    },
    "/model": {
        "name": "model name (asmpc.models registry)",
        "parameters_json": "model parameters as JSON",
        "state_names": "JSON list", "state_units": "JSON list",
        "control_names": "JSON list", "control_units": "JSON list",
        "invariance": "'se2' (cloud stored in the body frame, moved by SE(2) online), 'translation' or 'none'",
    },
    "/value": {
        "lower": "grid lower bounds (state units)", "upper": "grid upper bounds",
        "shape": "points per axis", "periodic": "periodic axes (bool)",
        "kind": "'first_exit' (target set), 'infinite' or 'finite_horizon'",
        "dt_s": "DP time step h [s]", "running_cost_json": "running-cost weights",
        "target_json": "target set in target-relative coordinates", "v_max": "value meaning 'cannot reach'",
        "iterations": "value-iteration sweeps", "residual": "max |V_k+1 - V_k| at the end", "converged": "bool",
    },
    "/cloud": {
        "delta_s": "control horizon Δ [s]", "segments": "N_Δ", "integration_step_s": "RK4 step [s]",
        "merge_resolution": "ε-net cell per state axis", "n_sequences": "sequences before merging",
        "epsilon": "covering radius of Ω_ε in velocity space", "hausdorff_bound": "ε Δ e^{K_f Δ} (Prop. 5.5.1)",
        "hausdorff_estimate": "measured d_H to a denser reference cloud", "heading_scale_m": "m per rad in d_H",
    },
    "/runtime": {
        "budget_us": "per-step time budget [µs]", "chunk_size": "cloud points evaluated between budget checks",
    },
    "/build": {
        "seconds": "total build wall time [s]", "cloud_seconds": "cloud build [s]", "value_seconds": "DP [s]",
        "devices": "JAX devices used", "platform": "JAX platform", "jax_version": "JAX version",
        "dtype": "DP float type",
    },
}


class LayoutProblem(ValueError):
    """A declared shape disagrees with the layout; ``check`` names the failed check."""

    def __init__(self, check: str, detail: str):
        self.check, self.detail = check, detail
        super().__init__(detail)


def _json_list(attrs, group, name) -> list:
    import json
    try:
        v = json.loads(attrs[group][name])
    except (TypeError, ValueError) as e:
        raise LayoutProblem("layout", f"{group}@{name} is not JSON: {e}") from None
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise LayoutProblem("layout", f"{group}@{name} is not a JSON list of names")
    return v


def _int(v) -> int | None:
    if isinstance(v, bool) or not isinstance(v, int):
        return None
    return v


def check_shapes(attrs: dict, shapes: dict) -> None:
    """Check every declared dataset shape against the layout's symbols, before any data is read.

    ``attrs``: {group: {name: plain value}}, ``shapes``: {dataset path: declared shape}. The
    symbols come from the attributes (n, m: state and control names; the grid: /value@shape;
    K: /cloud@segments) and the cloud (N: /cloud/points rows, S: /cloud/paths samples).
    Raises :class:`LayoutProblem` (checks ``shape``, ``segments``, ``fallback``, ``layout``).
    """
    n = len(_json_list(attrs, "/model", "state_names"))
    m = len(_json_list(attrs, "/model", "control_names"))
    if n < 1 or m < 1:
        raise LayoutProblem("layout", f"the model has {n} states and {m} controls")
    raw_grid = attrs["/value"]["shape"]
    grid = tuple(_int(v) for v in raw_grid) if isinstance(raw_grid, list) else None
    if grid is None or len(grid) != n or any(g is None or g < 2 for g in grid):
        raise LayoutProblem("shape", f"/value@shape is {raw_grid!r}; expected {n} integers >= 2 (one per state)")
    K = _int(attrs["/cloud"]["segments"])
    if K is None or K < 1:
        raise LayoutProblem("segments", f"/cloud@segments is {attrs['/cloud']['segments']!r}; expected an integer >= 1")
    pts = shapes["/cloud/points"]
    if len(pts) != 2 or pts[0] < 1 or pts[1] != n:
        raise LayoutProblem("shape", f"/cloud/points has shape {pts}, expected (N >= 1, {n})")
    N = pts[0]
    paths = shapes["/cloud/paths"]
    if len(paths) != 3 or paths[0] != N or paths[2] != n or paths[1] < 2:
        raise LayoutProblem("shape", f"/cloud/paths has shape {paths}, expected ({N}, S >= 2, {n})")
    if (paths[1] - 1) % K:
        raise LayoutProblem("segments", f"/cloud/paths has {paths[1]} samples per point: not K x substeps + 1 "
                                        f"for K = /cloud@segments = {K}")
    want = {"/value/V": grid, "/cloud/controls": (N, K, m), "/cloud/cost": (N,),
            "/runtime/fallback_controls": (K, m), "/runtime/fallback_point": (n,)}
    for name, w in want.items():
        if tuple(shapes[name]) != w:
            check = "fallback" if name.startswith("/runtime/") else \
                "segments" if name == "/cloud/controls" and len(shapes[name]) == 3 and shapes[name][1] != K else "shape"
            raise LayoutProblem(check, f"{name} has shape {tuple(shapes[name])}, expected {w}")
    lv = shapes["/controls/levels"]
    if len(lv) != 2 or lv[0] < 1 or lv[1] != m:
        raise LayoutProblem("shape", f"/controls/levels has shape {lv}, expected (Nu >= 1, {m})")
    per_axis = attrs.get("/controls", {}).get("levels_per_axis")
    if isinstance(per_axis, list) and all(_int(v) is not None for v in per_axis):
        import math
        if len(per_axis) != m or math.prod(per_axis) != lv[0]:
            raise LayoutProblem("shape", f"/controls/levels has {lv[0]} rows; /controls@levels_per_axis "
                                         f"{per_axis} gives {math.prod(per_axis)}")
    if "/backward/time_to_reach" in shapes and tuple(shapes["/backward/time_to_reach"]) != grid:
        raise LayoutProblem("shape", f"/backward/time_to_reach has shape {shapes['/backward/time_to_reach']}, "
                                     f"expected the grid {grid}")
    if "/value/V_T" in shapes:
        vt = tuple(shapes["/value/V_T"])
        times = attrs["/value"].get("times_s")
        J1 = len(times) if isinstance(times, list) else None
        if J1 is None or vt != (J1, *grid):
            raise LayoutProblem("shape", f"/value/V_T has shape {vt}, expected ({J1}, *{grid}) "
                                         "(one table per /value@times_s)")
