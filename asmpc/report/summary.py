"""Readable and JSON summaries of an artifact (for asmpc-inspect)."""

from __future__ import annotations

import json

import numpy as np


def artifact_summary(tables) -> dict:
    a = tables.attrs
    V = tables.V
    reach = V < tables.v_max
    return {
        "path": tables.path, "sha256": tables.sha256,
        "schema_version": a["/"]["schema_version"], "asmpc_version": a["/"]["asmpc_version"],
        "created": a["/"]["created"], "config_sha256": a["/"]["config_sha256"],
        "model": {"name": tables.model_name, "parameters": tables.model_parameters,
                  "states": list(tables.state_names), "controls": list(tables.control_names),
                  "invariance": tables.invariance},
        "value": {"shape": list(tables.grid.shape), "lower": list(tables.grid.lower),
                  "upper": list(tables.grid.upper), "periodic": list(tables.grid.periodic),
                  "kind": tables.value_kind, "dt_s": a["/value"]["dt_s"], "target": tables.target,
                  "iterations": a["/value"]["iterations"], "residual": a["/value"]["residual"],
                  "converged": a["/value"]["converged"], "v_max": tables.v_max,
                  "reachable_fraction": float(reach.mean()),
                  "v_min": float(V.min()), "v_max_reachable": float(V[reach].max()) if reach.any() else None},
        "cloud": {"points": int(len(tables.cloud_cost)), "sequences": a["/cloud"]["n_sequences"],
                  "delta_s": tables.delta_s, "segments": tables.segments,
                  "path_samples": int(tables.cloud_paths.shape[1]),
                  "epsilon": a["/cloud"]["epsilon"], "hausdorff_bound": a["/cloud"]["hausdorff_bound"],
                  "hausdorff_estimate": a["/cloud"]["hausdorff_estimate"],
                  "reference_points": a["/cloud"].get("reference_points")},
        "runtime": {"budget_us": tables.budget_us, "chunk_size": tables.chunk_size,
                    "obstacle_margin_m": tables.obstacle_margin_m, "replan_s": tables.replan_s},
        "build": dict(a["/build"]),
        "finite_horizon": (None if tables.V_T is None else
                           {"times_s": [float(t) for t in tables.times_s], "tables": int(tables.V_T.shape[0])}),
        "backward": tables.backward,
        "compiled_obstacles": [list(o) for o in tables.compiled_obstacles],
        "method": a["/value"].get("method"),
    }


def format_summary(s: dict) -> str:
    v, c, b, m = s["value"], s["cloud"], s["build"], s["model"]
    lines = [
        f"{s['path']}  (schema v{s['schema_version']}, asmpc {s['asmpc_version']}, built {s['created']})",
        f"  sha256        {s['sha256']}",
        f"  model         {m['name']} {json.dumps(m['parameters'])}  invariance={m['invariance']}",
        f"  value V       {v['kind']} on grid {' x '.join(map(str, v['shape']))}, dt {v['dt_s']} s; "
        f"{v['iterations']} sweeps, residual {v['residual']:.2e} ({'converged' if v['converged'] else 'NOT converged'})"
        f", {s['method'] or '?'} transitions",
        f"                V in [{v['v_min']:.3g}, {v['v_max_reachable'] or float('nan'):.3g}] where reachable "
        f"({100 * v['reachable_fraction']:.1f}% of nodes); target {json.dumps(v['target'])}",
        f"  cloud         {c['points']} points (from {c['sequences']} sequences), Δ = {c['delta_s']} s in "
        f"{c['segments']} segments, {c['path_samples']} path samples each",
        f"                ε = {c['epsilon']:.3f}; Hausdorff estimate {c['hausdorff_estimate']:.3f} "
        f"(bound ε Δ e^(K Δ) = {c['hausdorff_bound']:.3f})",
        f"  runtime       budget {s['runtime']['budget_us']:.0f} µs, chunk {s['runtime']['chunk_size']}, "
        f"obstacle margin {s['runtime']['obstacle_margin_m']} m, replan every {s['runtime']['replan_s']} s",
        f"  build         {b['seconds']:.1f} s (cloud {b['cloud_seconds']:.1f} s, value {b['value_seconds']:.1f} s) "
        f"on {b['devices']} {b['platform']} device(s), {b['dtype']}, jax {b['jax_version']}",
    ]
    if s["finite_horizon"]:
        lines.append(f"  V_T           {s['finite_horizon']['tables']} tables, time to go "
                     f"{s['finite_horizon']['times_s']} s (the runtime steps on V_(T-Δ))")
    if s["backward"]:
        lines.append(f"  backward      time-to-reach of {json.dumps(s['backward']['target'])}, "
                     f"queries up to {s['backward']['horizon_s']} s")
    if s["compiled_obstacles"]:
        lines.append(f"  obstacles     compiled into V (target frame): {s['compiled_obstacles']}")
    return "\n".join(lines)


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def to_json(o) -> str:
    return json.dumps(_jsonable(o), indent=None, sort_keys=False)
