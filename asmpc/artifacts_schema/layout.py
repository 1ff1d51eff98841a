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
