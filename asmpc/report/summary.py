"""Readable and JSON summaries of an artifact (for asmpc-inspect)."""

from __future__ import annotations

import json
import os

import numpy as np


def _mb(*arrays) -> float:
    return float(sum(int(getattr(a, "nbytes", 0)) for a in arrays if a is not None)) / 1e6


def _names(tables, axes) -> list:
    return [tables.state_names[a] for a in axes]


def manifest_summary(tables) -> dict:
    """Every named table: clouds with their slices (axes, grid), values with their axes and
    grid, sizes in MB. Lazy tables are built (verified) here."""
    clouds, values = {}, {}
    for name in tables.clouds:
        c = tables.clouds[name]
        clouds[name] = {
            "slices": c.n_slices, "points_per_slice": c.n_points, "slice_axes": _names(tables, c.slice_axes),
            "slice_grid": {tables.state_names[a]: {"lower": lo, "upper": hi, "points": k}
                           for a, lo, hi, k in zip(c.slice_axes, c.slice_lower, c.slice_upper, c.slice_points)},
            "selection": c.selection, "time_s": c.time_s, "path_samples": int(c.paths.shape[2]),
            # RAS-MPC: gamma_m must not exceed the largest margin (None: the tables hold no margins)
            "max_margin_m": None if c.margin is None else float(np.max(c.margin)),
            "size_mb": _mb(c.points, c.controls, c.cost, c.paths, c.margin),
            "default": name == tables.cloud_name}
    for name in tables.values:
        v = tables.values[name]
        values[name] = {
            "state_axes": _names(tables, v.state_axes), "shape": list(v.grid.shape), "lower": list(v.grid.lower),
            "upper": list(v.grid.upper), "kind": v.kind, "dp_model": v.dp_model.get("name"),
            "size_mb": _mb(v.V, v.V_T), "default": name == tables.value_name}
    return {"clouds": clouds, "values": values, "default": {"cloud": tables.cloud_name, "value": tables.value_name}}


def artifact_summary(tables) -> dict:
    a = tables.attrs
    V = tables.V
    reach = V < tables.v_max
    ca, va = a["/cloud"], a["/value"]           # the default tables' groups
    try:
        file_mb = os.stat(tables.path).st_size / 1e6
    except OSError:
        file_mb = None
    return {
        "path": tables.path, "sha256": tables.sha256, "file_mb": file_mb,
        "schema_version": a["/"]["schema_version"], "asmpc_version": a["/"]["asmpc_version"],
        "created": a["/"]["created"], "config_sha256": a["/"]["config_sha256"],
        "model": {"name": tables.model_name, "parameters": tables.model_parameters,
                  "states": list(tables.state_names), "controls": list(tables.control_names),
                  "invariance": tables.invariance,
                  "pose_axes": _names(tables, tables.symmetry["pose_axes"]),
                  "velocity_axes": _names(tables, tables.symmetry["velocity_axes"])},
        "manifest": manifest_summary(tables),
        "value": {"name": tables.value_name, "state_axes": _names(tables, tables.value.state_axes),
                  "shape": list(tables.grid.shape), "lower": list(tables.grid.lower),
                  "upper": list(tables.grid.upper), "periodic": list(tables.grid.periodic),
                  "kind": tables.value_kind, "dt_s": va["dt_s"], "target": tables.target,
                  "iterations": va["iterations"], "residual": va["residual"],
                  "converged": va["converged"], "v_max": tables.v_max,
                  "dp_model": tables.value.dp_model,
                  "reachable_fraction": float(reach.mean()),
                  "v_min": float(V.min()), "v_max_reachable": float(V[reach].max()) if reach.any() else None},
        "cloud": {"name": tables.cloud_name, "slices": tables.cloud.n_slices,
                  "points": int(tables.cloud.n_points), "sequences": ca["n_sequences"],
                  "delta_s": tables.delta_s, "segments": tables.segments,
                  "path_samples": int(tables.cloud.paths.shape[2]),
                  "epsilon": ca["epsilon"], "hausdorff_bound": ca["hausdorff_bound"],
                  "hausdorff_estimate": ca["hausdorff_estimate"],
                  "reference_points": ca.get("reference_points")},
        "runtime": {"budget_us": tables.budget_us, "chunk_size": tables.chunk_size,
                    "obstacle_margin_m": tables.obstacle_margin_m, "replan_s": tables.replan_s},
        "build": dict(a["/build"]),
        "finite_horizon": (None if tables.V_T is None else
                           {"times_s": [float(t) for t in tables.times_s], "tables": int(tables.V_T.shape[0])}),
        "backward": tables.backward,
        "compiled_obstacles": [list(o) for o in tables.compiled_obstacles],
        "method": va.get("method"),
        "channels": {name: _channel_summary(tables, ch) for name, ch in (getattr(tables, "channels", None) or {}).items()},
        "modes": {name: _mode_summary(tables, name, t) for name, t in (getattr(tables, "modes", None) or {}).items()},
    }


def _mode_summary(tables, name, t) -> dict:
    """A table set ([modes.<name>]): its tables, Ω_ε, model parameters, the places it flies."""
    lv = tables.attrs.get(f"/modes/{name}", {}).get("levels_per_axis")
    return {"cloud": t.cloud_name, "value": t.value_name, "parameters": t.model_parameters,
            "levels": None if lv is None else [int(x) for x in lv], "points": int(t.cloud.points.shape[1]),
            "budget_us": t.budget_us, "replan_s": t.replan_s, "obstacle_margin_m": t.obstacle_margin_m,
            "places": sorted(p for p, n in (getattr(tables, "place_tables", None) or {}).items() if n == name)}


def _channel_summary(tables, ch) -> dict:
    """A decoupled channel (the depth channel): its model, tables, limits and build figures."""
    V, g = ch.value.V, ch.value.grid
    reach = V < ch.value.v_max
    at = tables.attrs.get(f"/channels/{ch.name}", {})
    va = ch.value.attrs
    return {"model": ch.model_name, "parameters": ch.model_parameters, "states": list(ch.state_names),
            "controls": list(ch.control_names), "limits": dict(ch.limits),
            "cloud": {"slices": ch.cloud.n_slices, "points": int(ch.cloud.points.shape[1]),
                      "delta_s": ch.cloud.delta_s, "segments": ch.cloud.segments,
                      "slice_axes": [ch.state_names[a] for a in ch.cloud.slice_axes],
                      "hausdorff_estimate": ch.cloud.attrs.get("hausdorff_estimate")},
            "value": {"kind": ch.value.kind, "shape": list(g.shape), "lower": list(g.lower), "upper": list(g.upper),
                      "iterations": va.get("iterations"), "residual": va.get("residual"),
                      "converged": va.get("converged"), "reachable_fraction": float(reach.mean())},
            "runtime": {"budget_us": ch.budget_us, "replan_s": ch.replan_s,
                        "fallback_control": [float(x) for x in ch.fallback_control]},
            "build_seconds": at.get("seconds")}


def format_summary(s: dict) -> str:
    v, c, b, m = s["value"], s["cloud"], s["build"], s["model"]
    size = f", {s['file_mb']:.1f} MB" if s.get("file_mb") is not None else ""
    lines = [
        f"{s['path']}  (schema v{s['schema_version']}, asmpc {s['asmpc_version']}, built {s['created']}{size})",
        f"  sha256        {s['sha256']}",
        f"  model         {m['name']} {json.dumps(m['parameters'])}  invariance={m['invariance']}"
        + (f", velocity axes {', '.join(m['velocity_axes'])}" if m.get("velocity_axes") else ""),
    ]
    man = s.get("manifest", {})
    for name, e in man.get("clouds", {}).items():
        grid = "; ".join(f"{ax} {g['lower']:g}..{g['upper']:g} in {g['points']}" for ax, g in e["slice_grid"].items())
        lines.append(f"  cloud {name:<8}{'*' if e['default'] else ' '}{e['slices']} slice(s)"
                     + (f" over ({grid}), {e['selection']}" if grid else "")
                     + f"; {e['points_per_slice']} points per slice, {e['path_samples']} path samples"
                     + (f" at {e['time_s']:g} s" if e.get("time_s") is not None else "")
                     + ("" if e.get("max_margin_m") is None else f", margins up to {e['max_margin_m']:.4g} m")
                     + f"; {e['size_mb']:.1f} MB")
    for name, e in man.get("values", {}).items():
        lines.append(f"  value {name:<8}{'*' if e['default'] else ' '}{e['kind']} over ({', '.join(e['state_axes'])}) "
                     f"on grid {' x '.join(map(str, e['shape']))} (DP model {e['dp_model']}); {e['size_mb']:.1f} MB")
    lines += [
        f"  value V       {v['kind']} on grid {' x '.join(map(str, v['shape']))}, dt {v['dt_s']} s; "
        f"{v['iterations']} sweeps, residual {v['residual']:.2e} ({'converged' if v['converged'] else 'NOT converged'})"
        f", {s['method'] or '?'} transitions",
        f"                V in [{v['v_min']:.3g}, {v['v_max_reachable'] or float('nan'):.3g}] where reachable "
        f"({100 * v['reachable_fraction']:.1f}% of nodes); target {json.dumps(v['target'])}",
        f"  cloud         {c['points']} points per slice x {c['slices']} slice(s) (from {c['sequences']} sequences), "
        f"Δ = {c['delta_s']} s in {c['segments']} segments, {c['path_samples']} path samples each",
        f"                ε = {c['epsilon']:.3f}; Hausdorff estimate {c['hausdorff_estimate']:.3f} "
        f"(bound ε Δ e^(K Δ) = {c['hausdorff_bound']:.3f})",
        f"  runtime       budget {s['runtime']['budget_us']:.0f} µs, chunk {s['runtime']['chunk_size']}, "
        f"obstacle margin {s['runtime']['obstacle_margin_m']} m, replan every {s['runtime']['replan_s']} s",
        f"  build         {b['seconds']:.1f} s (cloud {b['cloud_seconds']:.1f} s, value {b['value_seconds']:.1f} s) "
        f"on {b['devices']} {b['platform']} device(s), {b['dtype']}, jax {b['jax_version']}",
    ]
    for name, ch in (s.get("channels") or {}).items():
        cv, cc, lim = ch["value"], ch["cloud"], ch["limits"]
        lines.append(f"  channel {name:<6}{ch['model']} ({', '.join(ch['states'])}; {', '.join(ch['controls'])}): "
                     f"cloud {cc['points']} points x {cc['slices']} slices over ({', '.join(cc['slice_axes'])}), "
                     f"Δ = {cc['delta_s']} s; value {cv['kind']} on {' x '.join(map(str, cv['shape']))}, "
                     f"{cv['iterations']} sweeps ({'converged' if cv['converged'] else 'NOT converged'}); limits "
                     + ", ".join(f"{k} {v:g}" for k, v in lim.items())
                     + f"; replan {ch['runtime']['replan_s']} s, budget {ch['runtime']['budget_us']:.0f} µs")
    for name, ms in (s.get("modes") or {}).items():
        lines.append(f"  table set {name} cloud {ms['cloud']} ({ms['points']} points), value {ms['value']}, "
                     f"Ω_ε {ms['levels']}, parameters {json.dumps(ms['parameters'])}; flown in "
                     + (", ".join(ms["places"]) or "no place"))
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
