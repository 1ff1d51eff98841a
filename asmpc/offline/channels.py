"""Compile a decoupled channel (the depth channel, [depth] of a vehicle config) into named tables.

A channel is a mode of the vehicle with its own model, planned apart from the horizontal
plane (the thesis's decoupled models, App. C): its cloud is built from the channel model's
slices, its value function by the same DP, and both are written as the named cloud and value
table ``<name>`` beside the vehicle's, with the model and runtime settings in
``/channels/<name>`` (docs/artifact_schema.md, "Channels"). The runtime reads them with that
model (asmpc.online.tables.ChannelTables) and flies them with asmpc.online.depth.
"""

from __future__ import annotations

import json
import time

import numpy as np

from asmpc.offline.cloud import hausdorff_distance, middle_slice
from asmpc.offline.value import GridTooLarge, problem_from_config, solve_value


def build_channel(name: str, ch, *, build_cloud_for, devices=None, say=lambda msg: None, progress=None):
    """Cloud + value of channel ``name`` (a :class:`~asmpc.config.DepthChannelConfig`).

    Returns (datasets, attrs, manifest entries {"clouds": {...}, "values": {...}, "channels":
    {...}}, summary dict). ``build_cloud_for`` is the vehicle builder's cloud routine (one code
    path for every cloud). Raises ValueError (GridTooLarge included) for a config that cannot
    be compiled; the caller turns it into a BuildError."""
    cfg = ch.vehicle
    m, h = cfg.model, cfg.horizon
    t0 = time.perf_counter()
    sliced = build_cloud_for(cfg)
    P, N = sliced.points.shape[:2]
    mid = middle_slice(cfg.cloud.slice_points)
    ref = build_cloud_for(cfg, cfg.cloud.reference_levels, tuple(r / 2 for r in cfg.cloud.merge_resolution),
                          initial_states=sliced.paths[mid:mid + 1, 0, 0])
    eps = cfg.control_epsilon()
    bound = eps * h.delta_s * float(np.exp(m.lipschitz_x() * h.delta_s))
    d_h = hausdorff_distance(sliced.points[mid], ref.points[0], m.heading_axes, cfg.cloud.heading_scale_m)
    t_cloud = time.perf_counter() - t0
    say(f"{name} channel cloud: {N} points per slice, {P} slice(s) ({t_cloud:.1f} s); Hausdorff estimate "
        f"{d_h:.3g} vs bound {bound:.3g}")
    problem = problem_from_config(cfg)
    try:
        value = solve_value(problem, devices=devices, progress=progress)
    except GridTooLarge:
        raise
    say(f"{name} channel value: grid {cfg.value.grid.shape}, {value.iterations} sweeps, residual "
        f"{value.residual:.2e} ({'converged' if value.converged else 'NOT converged'}), {value.seconds:.1f} s")
    if not value.converged and not cfg.value.allow_unconverged:
        raise ValueError(f"depth.value.max_iterations = {cfg.value.max_iterations}: expected enough sweeps to "
                         f"converge (residual {value.residual:.2e} > depth.value.tolerance = {cfg.value.tolerance:g}); "
                         f"raise depth.value.max_iterations or set depth.value.allow_unconverged = true")
    sym = m.symmetry
    cg, vg, gg = f"/clouds/{name}", f"/values/{name}", f"/channels/{name}"
    slice_axes = list(cfg.velocity_axes) if cfg.cloud.slice_points else []
    state_axes = list(range(len(m.state_names)))
    rc = problem.running_cost
    c = problem.constraints
    attrs = {
        cg: {"delta_s": h.delta_s, "segments": h.segments, "time_s": h.delta_s,
             "integration_step_s": h.segment_s / h.substeps_per_segment,
             "merge_resolution": np.asarray(cfg.cloud.merge_resolution), "n_sequences": sliced.n_sequences,
             "epsilon": eps, "hausdorff_bound": bound, "hausdorff_estimate": d_h, "hausdorff_slice": mid,
             "heading_scale_m": cfg.cloud.heading_scale_m, "reference_points": len(ref.cost[0]),
             "reference_levels": np.asarray(cfg.cloud.reference_levels, np.int64),
             "slice_axes": json.dumps(slice_axes), "slice_lower": json.dumps(list(cfg.cloud.slice_lower)),
             "slice_upper": json.dumps(list(cfg.cloud.slice_upper)),
             "slice_points": json.dumps(list(cfg.cloud.slice_points)), "selection": cfg.cloud.selection,
             "merge": cfg.cloud.merge, "channel": name},
        vg: {**cfg.value.grid.to_attrs(), "state_axes": json.dumps(state_axes), "kind": problem.kind,
             "dt_s": problem.dt_s, "substeps": problem.substeps,
             "running_cost_json": json.dumps({"time": rc.time, "state": list(rc.state), "control": list(rc.control)}),
             "dp_model_json": json.dumps({"name": m.name, "parameters": m.parameters()}, sort_keys=True),
             "dp_controls_levels": np.asarray(cfg.dp_levels, np.int64),
             "target_json": json.dumps(cfg.target.__dict__), "v_max": problem.v_max,
             "iterations": value.iterations, "residual": value.residual, "converged": value.converged,
             "tolerance": problem.tolerance, "method": value.method,
             "constraints_json": json.dumps(None if c is None else {"obstacles": [], "lower": c.lower,
                                                                    "upper": c.upper}),
             "horizon_s": -1.0, "terminal_weights": np.zeros(len(m.state_names)), "channel": name},
        gg: {"name": m.name, "parameters_json": json.dumps(m.parameters(), sort_keys=True),
             "state_names": json.dumps(list(m.state_names)), "state_units": json.dumps(list(m.state_units)),
             "control_names": json.dumps(list(m.control_names)),
             "control_units": json.dumps(list(m.control_units)), "invariance": m.invariance,
             "symmetry_json": json.dumps({"kind": sym.kind, "pose_axes": list(sym.pose_axes),
                                          "velocity_axes": list(sym.velocity_axes)}),
             "disturbance_names": json.dumps(list(m.disturbance_names)),
             "cloud": name, "value": name, "budget_us": cfg.runtime.budget_us,
             "replan_s": h.delta_s if cfg.runtime.replan_s is None else cfg.runtime.replan_s,
             "fallback_control_json": json.dumps([float(x) for x in cfg.runtime.fallback_control]),
             "limits_json": json.dumps({"depth_min_m": ch.depth_min_m, "depth_max_m": ch.depth_max_m,
                                        "pitch_max_rad": float(m.pitch_max_rad)}),
             "seconds": time.perf_counter() - t0, "cloud_seconds": t_cloud, "value_seconds": value.seconds},
    }
    datasets = {f"{cg}/points": sliced.points, f"{cg}/controls": sliced.controls, f"{cg}/cost": sliced.cost,
                f"{cg}/paths": sliced.paths,
                f"{vg}/V": value.V.astype(np.float64 if problem.dtype == "float64" else np.float32)}
    manifest = {"clouds": {name: {"slices": P, "slice_axes": slice_axes, "time_s": h.delta_s}},
                "values": {name: {"state_axes": state_axes, "shape": [int(x) for x in cfg.value.grid.shape]}},
                "channels": {name: {"cloud": name, "value": name}}}
    summary = {"points": int(N), "slices": int(P), "cloud_seconds": t_cloud, "value_seconds": value.seconds,
               "iterations": value.iterations, "converged": bool(value.converged), "hausdorff_estimate": d_h,
               "hausdorff_bound": bound}
    return datasets, attrs, manifest, summary
