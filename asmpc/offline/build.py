"""Compile a vehicle config into an artifact: cloud + Hausdorff check + value function."""

from __future__ import annotations

import dataclasses
import json
import platform
import os
import socket
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import jax
import numpy as np

from asmpc.offline._x64 import float64
import asmpc
from asmpc.artifacts_schema import write_artifact
from asmpc.artifacts_schema.io import check_writable, remove_stale_temporaries
from asmpc.offline.cloud import (Cloud, SlicedCloud, build_cloud, build_sliced_cloud, hausdorff_distance,
                                 integrate_sequences, middle_slice)
from asmpc.models import QuadraticRunningCost
from asmpc.offline.horizon import solve_finite_horizon, terminal_quadratic
from asmpc.offline.value import (GridTooLarge, ValueSolution, choose_method, estimate_bytes, problem_from_config,
                                 solve_value)

if TYPE_CHECKING:
    from asmpc.config import VehicleConfig


class BuildError(ValueError):
    """The config cannot be compiled (grid too large, empty target set, ...)."""


@dataclass(frozen=True)
class BuildResult:
    path: str
    sha256: str
    seconds: float
    cloud: Cloud                 # slice 0 of the default cloud (the whole cloud of a model without velocity axes)
    value: ValueSolution
    cloud_seconds: float
    epsilon: float
    hausdorff_bound: float
    hausdorff_estimate: float    # on the middle slice
    reference_points: int
    clouds: dict = dataclasses.field(default_factory=dict)    # name -> SlicedCloud


class _Progress:
    """tqdm progress bar over value iterations (stderr), or nothing."""

    def __init__(self, enabled: bool, total: int):
        self.bar = None
        if enabled and sys.stderr.isatty():      # no \r updates into log files
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc="value iteration", unit="sweep", leave=False)
        self.done = 0

    def __call__(self, it, residual):
        if self.bar is not None:
            self.bar.update(it - self.done)
            self.bar.set_postfix(residual=f"{residual:.2e}")
        self.done = it

    def close(self):
        if self.bar is not None:
            self.bar.close()


def slice_initial_states(cfg) -> np.ndarray:
    """(P, n) initial states of the cloud's slices: pose axes at 0, velocity axes on the
    slice grid (row-major, np.ravel_multi_index order); one zero state without velocity axes."""
    n = len(cfg.model.state_names)
    vel = cfg.velocity_axes if cfg.cloud.slice_points else ()
    grid = cfg.cloud.slice_states()
    x0 = np.zeros((grid.shape[0], n))
    for j, a in enumerate(vel):
        x0[:, a] = grid[:, j]
    return x0


def build_cloud_for(cfg, levels=None, resolution=None, initial_states=None, middle=None) -> SlicedCloud:
    """The merged cloud of ``cfg`` over its slices (or over ``initial_states`` (P, n))."""
    h = cfg.horizon
    lv = cfg.control_set(levels)
    res = cfg.cloud.merge_resolution if resolution is None else resolution
    x0 = slice_initial_states(cfg) if initial_states is None else np.asarray(initial_states, float)
    mid = (middle_slice(cfg.cloud.slice_points) if initial_states is None else 0) if middle is None else middle
    return build_sliced_cloud(cfg.model, cfg.cost, lv, h.segments, h.delta_s, h.substeps_per_segment, res, x0,
                              middle=mid, merge=cfg.cloud.merge)


@dataclass
class _TableSet:
    """What one table set (the main tables, or a [modes.<name>] set) compiled to."""
    sliced: SlicedCloud
    ref: Any
    eps: float
    bound: float
    d_h: float
    mid: int
    fb_seq: np.ndarray
    fb_paths: np.ndarray
    t_cloud: float
    margin: Any
    t_margin: float
    inter: list
    problem: Any
    value: ValueSolution
    horizon_tables: Any
    backward: Any

    def runtime_attrs(self, cfg, cname, vname) -> dict:
        h = cfg.horizon
        return {"budget_us": cfg.runtime.budget_us, "chunk_size": cfg.runtime.chunk_size,
                "obstacle_margin_m": cfg.runtime.obstacle_margin_m,
                "replan_s": h.delta_s if cfg.runtime.replan_s is None else cfg.runtime.replan_s,
                "cloud": cname, "value": vname, "fallback_slice": self.mid}

    def tables(self, cfg, cname, vname, manifest) -> tuple[dict, dict]:
        """(datasets, attrs) of the set's cloud ``cname`` (+ its intermediate clouds) and value
        table ``vname``; their manifest entries are added to ``manifest``."""
        h, sliced, value, problem = cfg.horizon, self.sliced, self.value, self.problem
        P = sliced.points.shape[0]
        cg, vg = f"/clouds/{cname}", f"/values/{vname}"
        slice_axes = list(cfg.velocity_axes) if cfg.cloud.slice_points else []
        state_axes = list(cfg.value_state_axes)
        manifest["clouds"][cname] = {"slices": P, "slice_axes": slice_axes, "time_s": h.delta_s}
        manifest["values"][vname] = {"state_axes": state_axes, "shape": [int(x) for x in cfg.value.grid.shape]}
        dm = problem.model
        dp_cost = problem.running_cost
        attrs = {
            vg: {**cfg.value.grid.to_attrs(), "state_axes": json.dumps(state_axes), "kind": problem.kind,
                 "dt_s": problem.dt_s, "substeps": problem.substeps,
                 "running_cost_json": json.dumps({"time": dp_cost.time, "state": list(dp_cost.state),
                                                  "control": list(dp_cost.control)}),
                 "dp_model_json": json.dumps({"name": dm.name, "parameters": dm.parameters()}, sort_keys=True),
                 "dp_controls_levels": np.asarray(cfg.dp_levels, np.int64),
                 "target_json": json.dumps(cfg.target.__dict__), "v_max": problem.v_max,
                 "iterations": value.iterations, "residual": value.residual, "converged": value.converged,
                 "tolerance": problem.tolerance, "method": value.method,
                 "constraints_json": json.dumps(None if problem.constraints is None else
                                                {"obstacles": [list(o) for o in problem.constraints.obstacles],
                                                 "lower": problem.constraints.lower,
                                                 "upper": problem.constraints.upper}),
                 "horizon_s": -1.0 if cfg.value.horizon_s is None else cfg.value.horizon_s,
                 "terminal_weights": np.asarray(cfg.terminal_weights, float)},
            cg: {"delta_s": h.delta_s, "segments": h.segments, "time_s": h.delta_s,
                 "integration_step_s": h.segment_s / h.substeps_per_segment,
                 "merge_resolution": np.asarray(cfg.cloud.merge_resolution), "n_sequences": sliced.n_sequences,
                 "epsilon": self.eps, "hausdorff_bound": self.bound, "hausdorff_estimate": self.d_h,
                 "hausdorff_slice": self.mid,
                 "heading_scale_m": cfg.cloud.heading_scale_m, "reference_points": len(self.ref.cost[0]),
                 "reference_levels": np.asarray(cfg.cloud.reference_levels, np.int64),
                 "slice_axes": json.dumps(slice_axes), "slice_lower": json.dumps(list(cfg.cloud.slice_lower)),
                 "slice_upper": json.dumps(list(cfg.cloud.slice_upper)),
                 "slice_points": json.dumps(list(cfg.cloud.slice_points)), "selection": cfg.cloud.selection,
                 "merge": cfg.cloud.merge},
        }
        datasets = {
            f"{vg}/V": value.V.astype(np.float64 if problem.dtype == "float64" else np.float32),
            f"{cg}/points": sliced.points, f"{cg}/controls": sliced.controls,
            f"{cg}/cost": sliced.cost, f"{cg}/paths": sliced.paths,
        }
        if self.margin is not None:
            datasets[f"{cg}/margin"] = self.margin
        for name, tau, pts_j, ctl_j, cost_j, paths_j, mg_j in self.inter:
            g = f"/clouds/{name}"
            manifest["clouds"][name] = {"slices": P, "slice_axes": slice_axes, "time_s": tau}
            attrs[g] = {**attrs[cg], "delta_s": tau, "time_s": tau, "segments": int(ctl_j.shape[1]),
                        "n_sequences": int(ctl_j.shape[0]), "intermediate_of": cname}
            datasets.update({f"{g}/points": pts_j, f"{g}/controls": ctl_j, f"{g}/cost": cost_j,
                             f"{g}/paths": paths_j, f"{g}/margin": mg_j})
        if self.horizon_tables is not None:
            attrs[vg]["kind"] = "finite_horizon"
            attrs[vg]["times_s"] = self.horizon_tables.times_s
            datasets[f"{vg}/V_T"] = self.horizon_tables.V
        return datasets, attrs


def _set_differences(cfg, mcfg) -> dict:
    """The canonical sections of table set ``mcfg`` that differ from the main config ``cfg``."""
    a, b = cfg.canonical(), mcfg.canonical()
    out = {}
    for sec in ("model", "controls", "horizon", "cost", "target", "value", "cloud", "runtime"):
        if a.get(sec) != b.get(sec):
            diff = {k: v for k, v in (b.get(sec) or {}).items() if (a.get(sec) or {}).get(k) != v}
            if sec == "model":
                diff = {k: v for k, v in b["model"]["parameters"].items() if a["model"]["parameters"].get(k) != v}
            out[sec] = json.dumps(diff, sort_keys=True)
    return out or {"(no section differs)": ""}


def _compile_set(cfg, cname: str, *, devices=None, progress=False, say=lambda msg: None, label: str = "",
                 key_prefix: str = "", backward: bool = False) -> _TableSet:
    """Cloud (+ Hausdorff check, fallback, margins, intermediate clouds) and value function of
    one table set; raises BuildError. ``label`` prefixes the progress lines; ``key_prefix`` the
    config keys named in errors (a table set's are ``modes.<name>.``)."""
    t0 = time.perf_counter()
    h = cfg.horizon
    x0 = slice_initial_states(cfg)
    P = len(x0)
    mid = middle_slice(cfg.cloud.slice_points)
    say(f"{label}cloud: {np.prod(cfg.control_levels)}^{h.segments} sequences over Δ = {h.delta_s} s"
        + (f", from {P} initial velocities" if P > 1 else ""))
    sliced = build_cloud_for(cfg)
    # the Hausdorff estimate: the middle slice against a denser reference cloud from the same start
    ref = build_cloud_for(cfg, cfg.cloud.reference_levels, tuple(r / 2 for r in cfg.cloud.merge_resolution),
                          initial_states=x0[mid:mid + 1])
    eps = cfg.control_epsilon()
    bound = eps * h.delta_s * float(np.exp(cfg.model.lipschitz_x() * h.delta_s))
    d_h = hausdorff_distance(sliced.points[mid], ref.points[0], cfg.model.heading_axes, cfg.cloud.heading_scale_m)
    fb_seq = np.tile(np.asarray(cfg.runtime.fallback_control, float), (h.segments, 1))[None]
    # the fallback end state from the middle slice's start (the unicycle: the origin; an AUV: the
    # middle of its velocity grid, r0 = 0 for a symmetric one -- slice 0 would predict a turn at r0 = r_min)
    fb_paths, _ = integrate_sequences(cfg.model, cfg.cost, fb_seq, h.segment_s, h.substeps_per_segment,
                                      initial_states=x0[mid:mid + 1])
    t_cloud = time.perf_counter() - t0
    N = sliced.points.shape[1]
    say(f"{label}cloud: {N} points per slice after merging, {P} slice(s) ({t_cloud:.1f} s); "
        f"Hausdorff estimate {d_h:.3f} vs bound {bound:.3f}")
    margin, t_margin = None, 0.0
    if cfg.cloud.margins:
        from asmpc.offline.margins import margins_for
        tm = time.perf_counter()
        margin = margins_for(cfg, sliced.points)
        t_margin = time.perf_counter() - tm
        say(f"{label}margins: distance to the cloud's boundary over the pose axes, largest {margin.max():.3f} m "
            f"(median over slices of each slice's largest: {float(np.median(margin.max(axis=1))):.3f} m), "
            f"{t_margin:.2f} s")
    inter = []                      # (name, τ, points, controls, cost, paths, margin) of A(jΔ/N)
    if cfg.cloud.intermediate > 1:
        from asmpc.offline.intermediate import intermediate_name, prefix_cloud, running_cost_json
        from asmpc.offline.margins import margins_for
        Ng, S1 = cfg.cloud.intermediate, sliced.paths.shape[2] - 1
        rc = running_cost_json(cfg.cost)
        for j in range(1, Ng):
            k = j * S1 // Ng
            pts_j, ctl_j, cost_j, paths_j, _ = prefix_cloud(sliced.paths, sliced.controls, sliced.cost, k, rc,
                                                             h.segment_s)
            inter.append((intermediate_name(j, Ng, cname), j * h.delta_s / Ng, pts_j, ctl_j, cost_j, paths_j,
                          margins_for(cfg, pts_j)))
            say(f"{label}intermediate cloud t = {j * h.delta_s / Ng:.3g} s: {pts_j.shape[1]} points, largest margin "
                f"{inter[-1][-1].max():.3f} m")

    problem = problem_from_config(cfg)
    bar = _Progress(progress, problem.max_iterations)
    horizon_tables = None
    bw = None
    try:
        if cfg.value.horizon_s is None:
            value = solve_value(problem, devices=devices, progress=bar)
        else:
            tw = tuple(cfg.terminal_weights[a] for a in cfg.value_state_axes)
            fh = solve_finite_horizon(problem, terminal_quadratic(cfg.value.grid, tw), cfg.value.horizon_s, h.delta_s)
            horizon_tables = fh
            sweeps = int(round(cfg.value.horizon_s / cfg.value.dt_s))
            value = ValueSolution(V=fh.V[-2], iterations=sweeps, residual=0.0, converged=True,
                                  seconds=fh.seconds, stencil_seconds=0.0, devices=1,
                                  peak_bytes_estimate=estimate_bytes(problem), method=choose_method(problem))
        if backward and cfg.backward is not None:
            dm = problem.model
            bp = dataclasses.replace(problem, running_cost=QuadraticRunningCost(1.0, (0.0,) * len(dm.state_names),
                                                                                 (0.0,) * len(dm.control_names)),
                                     target=cfg.backward.target)
            # solved to convergence and thresholded afterwards: capping the DP at the horizon
            # would blend "unreachable" into the values at the frontier
            bw = solve_value(bp, devices=devices)
    except GridTooLarge as e:
        raise BuildError(f"{key_prefix and f'[{key_prefix[:-1]}] '}{e}") from None
    except ValueError as e:
        raise BuildError(f"{cfg.source}: {e}") from None
    finally:
        bar.close()
    say(f"{label}value: grid {cfg.value.grid.shape} over {cfg.value.state} state, {value.iterations} sweeps, "
        f"residual {value.residual:.2e} ({'converged' if value.converged else 'NOT converged'}), {value.seconds:.1f} s")
    if not value.converged and not getattr(cfg.value, "allow_unconverged", False):
        k = key_prefix
        raise BuildError(f"{cfg.source}: {k}value.max_iterations = {cfg.value.max_iterations}: expected enough "
                         f"sweeps to converge (residual {value.residual:.2e} > {k}value.tolerance = "
                         f"{cfg.value.tolerance:g} after {value.iterations} sweeps); raise {k}value.max_iterations, "
                         f"loosen {k}value.tolerance, or set {k}value.allow_unconverged = true to write the tables "
                         "anyway")
    return _TableSet(sliced, ref, eps, bound, d_h, mid, fb_seq, fb_paths, t_cloud, margin, t_margin, inter, problem,
                     value, horizon_tables, bw)


def prepare_output(out) -> None:
    """Before any work: remove stale temporaries of dead builds of ``out`` and check that
    ``out`` can be written (raises OSError)."""
    remove_stale_temporaries(out)
    check_writable(out)


@float64
def build_tables(cfg: VehicleConfig, out: str | os.PathLike, *, progress: bool = False,
                 devices: Sequence[Any] | None = None, log: Callable[[str], None] | None = None,
                 signing_key: Any = None) -> BuildResult:
    """Compile ``cfg`` (a VehicleConfig) into the artifact ``out``; returns what was built.

    ``out`` is checked writable before the work starts. The written file is verified with
    the runtime's own loader (signature included when ``signing_key``, an Ed25519 private
    key or key file, is given) before it replaces ``out``: a refusal raises ArtifactError
    and leaves the previous ``out`` in place.
    """
    say = log or (lambda msg: None)
    from asmpc.config import ConfigError, check_work
    try:
        check_work(cfg)                   # the work caps, again, before any JAX work
    except ConfigError as e:
        raise BuildError(str(e)) from None
    if signing_key is not None:
        from asmpc.artifacts_schema.seal import SealError, load_private_key
        from asmpc.artifacts_schema.io import ArtifactError
        try:
            signing_key = load_private_key(signing_key)
        except SealError as e:
            raise ArtifactError(out, e.check, e.detail) from None
    prepare_output(out)
    t0 = time.perf_counter()
    cname, vname = "main", "main"
    ts = _compile_set(cfg, cname, devices=devices, progress=progress, say=say, backward=True)
    sliced, value, problem = ts.sliced, ts.value, ts.problem
    seconds = time.perf_counter() - t0
    m = cfg.model
    sym = m.symmetry
    manifest = {"clouds": {}, "values": {}, "default": {"cloud": cname, "value": vname}}
    datasets, set_attrs = ts.tables(cfg, cname, vname, manifest)
    attrs = {
        "/": {"asmpc_version": asmpc.__version__, "created": datetime.now(timezone.utc).isoformat(),
              "config_toml": cfg.text, "config_sha256": cfg.sha256,
              "config_canonical_sha256": cfg.canonical_sha256,
              "manifest_json": ""},
        "/model": {"name": m.name, "parameters_json": json.dumps(m.parameters(), sort_keys=True),
                   "state_names": json.dumps(list(m.state_names)), "state_units": json.dumps(list(m.state_units)),
                   "control_names": json.dumps(list(m.control_names)),
                   "control_units": json.dumps(list(m.control_units)), "invariance": m.invariance,
                   "heading_axes": np.asarray(m.heading_axes, np.int64),
                   "symmetry_json": json.dumps({"kind": sym.kind, "pose_axes": list(sym.pose_axes),
                                                "velocity_axes": list(sym.velocity_axes)}),
                   "disturbance_names": json.dumps(list(getattr(m, "disturbance_names", ())))},
        **set_attrs,
        "/runtime": {**ts.runtime_attrs(cfg, cname, vname)},
        "/controls": {"levels_per_axis": np.asarray(cfg.control_levels, np.int64)},
        "/build": {"seconds": seconds, "cloud_seconds": ts.t_cloud, "value_seconds": value.seconds,
                   "stencil_seconds": value.stencil_seconds, "devices": value.devices,
                   "platform": jax.devices()[0].platform, "jax_version": jax.__version__,
                   "dtype": problem.dtype, "peak_bytes_estimate": value.peak_bytes_estimate,
                   "host": socket.gethostname(), "python": platform.python_version()},
    }
    datasets.update({"/controls/levels": cfg.control_set(),
                     "/runtime/fallback_controls": ts.fb_seq[0], "/runtime/fallback_point": ts.fb_paths[0, 0, -1]})
    if ts.margin is not None:
        attrs["/build"]["margin_seconds"] = ts.t_margin
    backward = ts.backward
    if backward is not None:
        # converged times, +inf only where the set cannot be reached inside the grid; the
        # query thresholds (thresholding here would blend "unreachable" into the frontier)
        datasets["/backward/time_to_reach"] = np.where(backward.V >= problem.v_max, np.inf, backward.V)
        attrs["/backward"] = {"target_json": json.dumps(cfg.backward.target.__dict__),
                              "horizon_s": cfg.backward.horizon_s, "dt_s": problem.dt_s,
                              "seconds": backward.seconds, "value": vname}
    clouds = {cname: sliced}
    # the table sets of [modes.<name>]: the same vehicle, its own cloud, V, Ω_ε and fallback
    for name, mcfg in cfg.modes.items():
        tm = time.perf_counter()
        say(f"table set {name!r}: " + ", ".join(f"{k} {v}" for k, v in _set_differences(cfg, mcfg).items()))
        ms = _compile_set(mcfg, name, devices=devices, progress=progress, say=say, label=f"{name}: ",
                          key_prefix=f"modes.{name}.")
        d_s, a_s = ms.tables(mcfg, name, name, manifest)
        datasets.update(d_s)
        attrs.update(a_s)
        g = f"/modes/{name}"
        attrs[g] = {**ms.runtime_attrs(mcfg, name, name),
                    "parameters_json": json.dumps(mcfg.model.parameters(), sort_keys=True),
                    "levels_per_axis": np.asarray(mcfg.control_levels, np.int64),
                    "seconds": time.perf_counter() - tm, "cloud_seconds": ms.t_cloud,
                    "value_seconds": ms.value.seconds}
        datasets.update({f"{g}/levels": mcfg.control_set(), f"{g}/fallback_controls": ms.fb_seq[0],
                         f"{g}/fallback_point": ms.fb_paths[0, 0, -1]})
        manifest.setdefault("modes", {})[name] = {"cloud": name, "value": name}
        clouds[name] = ms.sliced
        say(f"table set {name!r}: {time.perf_counter() - tm:.1f} s")
    if cfg.place_tables:
        manifest["place_tables"] = dict(sorted(cfg.place_tables.items()))
    attrs["/"]["manifest_json"] = json.dumps(manifest, sort_keys=True)
    attrs["/build"]["seconds"] = time.perf_counter() - t0
    if cfg.depth is not None:
        from asmpc.offline.channels import build_channel
        try:
            ch_data, ch_attrs, ch_man, _ = build_channel("depth", cfg.depth, build_cloud_for=build_cloud_for,
                                                         devices=devices, say=say)
        except GridTooLarge as e:
            raise BuildError(f"[depth] {e}") from None
        except ValueError as e:
            raise BuildError(f"{cfg.source}: {e}") from None
        datasets.update(ch_data)
        attrs.update(ch_attrs)
        for k, v in ch_man.items():
            manifest.setdefault(k, {}).update(v)
        attrs["/"]["manifest_json"] = json.dumps(manifest, sort_keys=True)
        attrs["/build"]["seconds"] = time.perf_counter() - t0
    from asmpc.online.tables import load_tables
    trusted = None if signing_key is None else [signing_key.public_key()]
    sha = write_artifact(Path(out), datasets, attrs, signing_key=signing_key,
                         verify=lambda tmp: load_tables(tmp, trusted_keys=trusted))
    return BuildResult(str(out), sha, seconds, sliced.slice(0), value, ts.t_cloud, ts.eps, ts.bound, ts.d_h,
                       len(ts.ref.cost[0]), clouds=clouds)
