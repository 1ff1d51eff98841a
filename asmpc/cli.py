"""Command-line tools: asmpc-build, asmpc-run, asmpc-inspect.

Exit codes: 0 success (asmpc-run: mission reached), 1 mission not reached, 2 bad input
(config error, unusable artifact, bad option). Errors go to stderr as one line.
"""

from __future__ import annotations

import csv
import math
import os
import sys
from pathlib import Path

import click

from asmpc._version import __version__
from asmpc.artifacts_schema.io import ArtifactError
from asmpc.campaign.generate import mission_problems
from asmpc.config import (ConfigError, check_ras, controller_kwargs, load_scenario_config, load_vehicle_config,
                          runtime_mode_dict)

EXIT_BAD_INPUT = 2
DEFAULT_MAX_WALL_S = 600.0


def _same_file(a, b) -> bool:
    try:
        pa, pb = Path(a), Path(b)
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
        return pa.resolve() == pb.resolve()
    except OSError:
        return False


def _check_outputs(outputs, inputs):
    """Every output differs from every input and is writable — checked before any work."""
    for opt, out in outputs:
        if not out:
            continue
        for what, inp in inputs:
            if inp and _same_file(out, inp):
                _fail(f"{opt} {out}: is the same file as the {what} {inp}; choose another output path")
        p = Path(out)
        if p.is_dir():
            _fail(f"cannot write {out}: is a directory ({opt})")
        if p.exists() and not p.is_file():      # a FIFO or a device: writing it could block or fail
            _fail(f"cannot write {out}: not a regular file ({opt})")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            probe = p.parent / f".{p.name}.probe-{os.getpid()}"
            with open(probe, "w"):
                pass
            probe.unlink()
            if p.exists() and not os.access(p, os.W_OK):
                raise PermissionError(13, "Permission denied")
        except OSError as e:
            _fail(f"cannot write {out}: {e.strerror or e} ({opt})")


def _sensor_warnings(sc, ctl) -> list:
    """What a [sensor] cannot do, said before flying (the mission is flown anyway): a sensor that
    sees nothing, or not past the cloud's reach plus the clearance it must keep."""
    se = getattr(sc, "sensor", None)
    if not se:
        return []
    out = []
    if se.get("dropout_p", 0.0) >= 1.0:
        out.append("sensor.dropout_p = 1: the sensor never returns anything (the obstacles will not be seen)")
    if se.get("rays", 91) < 3:
        out.append(f"sensor.rays = {se['rays']}: fewer than 3 beams cannot outline an obstacle")
    if se.get("sweeps", "inline") == "process" and not se.get("hybrid", True):
        out.append('sensor.sweeps = "process" has no effect with sensor.hybrid = false (no obstacle manager '
                   'runs: the sweeps are matched to circles in the loop)')
    reach = float(getattr(ctl, "_reach", 0.0)) + float(ctl.obstacle_margin_m)
    ds = se.get("safety_distance_m")
    need = reach + float(ctl.obstacle_margin_m if ds is None else ds)
    if se.get("max_range_m", 20.0) < need:
        out.append(f"sensor.max_range_m = {se['max_range_m']:g} m is less than the cloud's reach + margin + "
                   f"safety distance ({need:.2f} m): obstacles are seen too late to keep the safety distance")
    return out


#: image formats --plot writes (matplotlib's, by the file's suffix)
PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def _check_plot_format(plot) -> None:
    """--plot names a file whose suffix is an image format (checked before any work)."""
    suffix = Path(plot).suffix.lower().lstrip(".")
    if not str(plot).strip():
        _fail("--plot: expected a file name, got an empty string")
    if suffix not in PLOT_FORMATS:
        _fail(f"--plot {plot}: the file's suffix says the image format; expected one of "
              f"{', '.join('.' + f for f in PLOT_FORMATS)}" + (f", got .{suffix}" if suffix else ", got none"))


def _config_matches(tables, cfg) -> bool:
    """Same parsed config (canonical form), whatever the comments or number spelling."""
    root = tables.attrs["/"]
    stored = root.get("config_canonical_sha256")
    if stored is None:            # tables written before the canonical hash: parse their config
        try:
            stored = load_vehicle_config(f"{tables.path}:/@config_toml", text=root["config_toml"]).canonical_sha256
        except ConfigError:
            return False
    return stored == cfg.canonical_sha256


def _fmt(x, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def _fail(msg: str):
    click.echo(f"error: {msg}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def _devices(n):
    import jax
    devs = jax.devices()
    if n is None:
        return devs
    if n < 1 or n > len(devs):
        _fail(f"--devices {n}: {len(devs)} JAX device(s) visible ({devs[0].platform}); "
              f"use 1..{len(devs)} (on CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N)")
    return devs[:n]


def _build(cfg, out, devices, quiet, signing_key=None):
    from asmpc.offline.build import BuildError, build_tables
    try:
        return build_tables(cfg, out, progress=not quiet, devices=devices,
                            log=None if quiet else (lambda m: click.echo(m, err=True)), signing_key=signing_key)
    except BuildError as e:
        _fail(str(e))
    except ArtifactError as e:          # the written file failed its own verification: previous file kept
        _fail(str(e))
    except OSError as e:
        _fail(f"cannot write {out}: {e.strerror or e}")


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="Artifact to write (HDF5). Written atomically: a temporary file, then a rename.")
@click.option("--devices", type=int, default=None,
              help="Use the first N JAX devices for the value-function DP (default: all visible).")
@click.option("--quiet", is_flag=True, help="No progress bar or build log on stderr.")
@click.option("--json", "as_json", is_flag=True, help="Print the artifact summary as one JSON object on stdout.")
@click.option("--sign", "sign_key", type=click.Path(dir_okay=False), default=None,
              help="Sign the artifact with this Ed25519 private key (PEM or 32 raw bytes; needs the 'sign' "
                   "extra). Make a pair with: python -m asmpc.artifacts_schema.seal keygen PATH")
@click.version_option(__version__, prog_name="asmpc-build")
def build_main(config, output, devices, quiet, as_json, sign_key):
    """Compile a vehicle CONFIG (TOML) into AS-MPC lookup tables: the attainable cloud over one
    control horizon and the value function on the configured grid."""
    try:
        cfg = load_vehicle_config(config)
    except ConfigError as e:
        _fail(str(e))
    _check_outputs([("-o", output)], [("config", config), ("--sign", sign_key)])
    import asmpc.offline  # noqa: F401  (build_tables computes in float64 inside its own scope)
    key = None
    if sign_key is not None:
        from asmpc.artifacts_schema.seal import SealError, load_private_key
        try:
            key = load_private_key(sign_key)
        except SealError as e:
            _fail(f"--sign {sign_key}: {e.detail}")
    res = _build(cfg, output, _devices(devices), quiet or as_json, key)
    from asmpc.online import load_tables
    from asmpc.report.summary import artifact_summary, format_summary, to_json
    try:
        s = artifact_summary(load_tables(res.path, trusted_keys=None if key is None else [key.public_key()]))
    except ArtifactError as e:
        _fail(str(e))
    click.echo(to_json(s) if as_json else format_summary(s))


def inspect_main(argv=None):
    """asmpc-inspect lives in asmpc.inspect_cli (argparse: it must work without click)."""
    from asmpc.inspect_cli import main
    sys.exit(main(argv))


def _cache_dir() -> Path:
    return Path(os.environ.get("ASMPC_CACHE_DIR", Path.home() / ".cache" / "asmpc"))


def _step_table(result, tables) -> str:
    lines = [f"{'step':>4} {'t[s]':>6} {'x':>7} {'y':>7} {'theta':>7} {'point':>6} {'cost':>7} "
             f"{'V(point)':>9} {'J=cost+V':>9} {'µs':>7}  status"]
    for k, r in enumerate(result.records):
        cost = tables.cloud_cost[r.index] if r.index >= 0 else float("nan")
        v = r.value - cost if r.index >= 0 else float("nan")
        lines.append(f"{k:>4} {r.t:>6.2f} {r.sampled_state[0]:>7.2f} {r.sampled_state[1]:>7.2f} "
                     f"{r.sampled_state[2]:>7.2f} {r.index:>6} {cost:>7.2f} {v:>9.2f} {r.value:>9.2f} "
                     f"{r.elapsed_us:>7.0f}  {r.status}")
    return "\n".join(lines)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--scenario", required=True, type=click.Path(dir_okay=False),
              help="Mission file (TOML): start, target, tolerances, time limit, obstacles, noise.")
@click.option("--tables", "tables_path", type=click.Path(dir_okay=False), default=None,
              help="Artifact to fly with. Default: build CONFIG into the cache "
                   "($ASMPC_CACHE_DIR or ~/.cache/asmpc, keyed by the config's SHA-256) and reuse it.")
@click.option("--json", "as_json", is_flag=True, help="Print the mission result as one JSON object on stdout.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Write a PNG: trajectory with waypoints (tolerance circles), legs, current arrows, the cloud "
                   "at each step, chosen points and obstacles; beside it velocities and actuator commands and "
                   "positions against their limits over time.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Write a CSV, one row per simulation sample: t, states, applied controls, step.")
@click.option("--table", "show_table", is_flag=True,
              help="Print the per-step table (chosen point and its V at every step, like thesis Table 5.2).")
@click.option("--budget-us", type=float, default=None, help="Override the artifact's per-step time budget [µs].")
@click.option("--mode", "mode", type=click.Choice(["as", "ras"]), default=None,
              help="Runtime mode, overriding CONFIG's runtime.mode: 'as' (AS-MPC) or 'ras' (RAS-MPC: choose among "
                   "points with cloud margin >= runtime.ras.gamma_m, close the loop runtime.ras.n_gamma times per Δ).")
@click.option("--trusted-key", "trusted_keys", multiple=True, type=click.Path(dir_okay=False),
              help="Ed25519 public key (PEM or 32 raw bytes); repeatable. When given, the tables must be signed "
                   "by one of these keys (unsigned or otherwise signed tables exit 2; needs the 'sign' extra).")
@click.option("--allow-config-mismatch", is_flag=True,
              help="Fly tables built from another config of the same model (a warning instead of exit 2).")
@click.option("--max-wall-s", type=float, default=DEFAULT_MAX_WALL_S, show_default=True,
              help="Wall-clock guard: stop the mission (not reached, exit 1) after this many seconds of real time.")
@click.option("--monte-carlo", "monte_carlo", type=int, default=None, metavar="N",
              help="Fly N seeded runs of the scenario's [campaign] (default: its campaign.runs; a file without "
                   "[campaign] repeats the mission with N noise seeds) and print their statistics.")
@click.option("--seed", type=int, default=None, metavar="K",
              help="Campaign seed (default: campaign.seed). Run i is drawn from seed K and i alone.")
@click.option("--workers", type=int, default=None, metavar="W",
              help="Local worker processes for a campaign (default: all cores; 1 = in this process).")
@click.option("--executor", default=None, metavar="dask://HOST:PORT",
              help="Send the campaign's runs to a dask.distributed scheduler (needs the 'campaign' extra; "
                   "the workers must see the same files at the same paths).")
@click.option("--run-index", type=int, default=None, metavar="I",
              help="Replay run I of the campaign alone, as one mission (--plot, --log and --table work).")
@click.option("--quiet", is_flag=True, help="No campaign progress on stderr.")
@click.version_option(__version__, prog_name="asmpc-run")
def run_main(config, scenario, tables_path, as_json, plot, log_path, show_table, budget_us, mode, trusted_keys,
             allow_config_mismatch, max_wall_s, monte_carlo, seed, workers, executor, run_index, quiet):
    """Fly a mission in closed loop: the true plant of CONFIG, controlled by the AS-MPC runtime
    on compiled tables. Exit code 0 if the target was reached without a collision (a campaign: every run),
    1 if not, 2 on bad input, 130 when a campaign is interrupted."""
    from asmpc.online import Controller, load_tables
    from asmpc.report.summary import to_json
    from asmpc.sim import run_mission
    try:
        try:
            cfg = load_vehicle_config(config, runtime_mode=mode)
        except ConfigError as e:
            if mode == "ras" and str(getattr(e, "key", "")).startswith("runtime.ras"):
                _fail(f"{e} (asmpc-run --mode ras; [runtime.ras] values not written are the defaults)")
            raise
        n = len(cfg.model.state_names)
        sc = load_scenario_config(scenario, n, segment_s=cfg.horizon.segment_s,
                                  n_controls=len(cfg.model.control_names))
    except ConfigError as e:
        _fail(str(e))
    try:
        check_ras(cfg, mode)                  # [runtime.ras] against the horizon, for --mode ras too
    except ConfigError as e:
        _fail(str(e) + (" (asmpc-run --mode ras)" if mode == "ras" and cfg.runtime.mode != "ras" else ""))
    mode_kw = controller_kwargs(cfg.runtime, mode)     # {} in "as": the controller is built as before RAS
    _check_plant(sc, cfg.model, scenario)
    if budget_us is not None and not (budget_us > 0 and budget_us < float("inf")):
        _fail(f"--budget-us {budget_us}: expected a positive, finite number of microseconds")
    if not (max_wall_s > 0 and max_wall_s < float("inf")):
        _fail(f"--max-wall-s {max_wall_s}: expected a positive, finite number of seconds")
    _check_outputs([("--log", log_path), ("--plot", plot)],
                   [("config", config), ("scenario", scenario), ("tables", tables_path)])
    if plot is not None:
        _check_plot_format(plot)
    if log_path and plot and _same_file(log_path, plot):
        _fail(f"--log and --plot name the same file {log_path}")
    tables = None
    trusted = list(trusted_keys) or None
    if trusted and tables_path is None:
        _fail("--trusted-key needs --tables: tables built into the cache are not signed")
    if tables_path is None:
        cache = _cache_dir() / f"{cfg.model.name}-{cfg.canonical_sha256[:16]}.h5"
        tables_path = str(cache)
        try:
            tables = load_tables(cache, trusted_keys=trusted)   # a valid cached build is verified once
        except ArtifactError:
            import asmpc.offline  # noqa: F401
            click.echo(f"building tables into {cache}", err=True)
            _build(cfg, cache, None, as_json)
    if tables is None:
        try:
            tables = load_tables(tables_path, trusted_keys=trusted)
        except ArtifactError as e:
            _fail(str(e))
    if (tables.model_name != cfg.model.name or tuple(tables.state_names) != tuple(cfg.model.state_names)
            or tuple(tables.control_names) != tuple(cfg.model.control_names)):
        _fail(f"{tables_path}: tables of model {tables.model_name!r} (states {list(tables.state_names)}) cannot "
              f"fly model.name = {cfg.model.name!r} of {config}; build tables for it: asmpc-build {config} -o TABLES")
    config_matches = _config_matches(tables, cfg)
    if not config_matches:
        msg = (f"{tables_path} was built from a different config than {config} (their parsed configs differ); "
               f"rebuild with asmpc-build {config} -o {tables_path}")
        if not allow_config_mismatch:
            _fail(msg + ", or pass --allow-config-mismatch")
        click.echo(f"warning: {msg} (flying anyway: --allow-config-mismatch)", err=True)
        want, have = dict(getattr(cfg, "place_tables", {}) or {}), dict(getattr(tables, "place_tables", {}) or {})
        if want != have:                       # the tables' binding is what flies: say so plainly
            click.echo(f"warning: [hybrid] tables: {config} binds {want or 'no place'}, {tables_path} binds "
                       f"{have or 'no place'} (sets in the file: {sorted(getattr(tables, 'modes', {}) or {}) or 'none'});"
                       f" the file's binding is flown", err=True)
    try:
        ctl = Controller(tables, budget_us=budget_us, **mode_kw)
    except (ValueError, MemoryError) as e:       # loaded, but its contents cannot be flown
        if mode_kw and isinstance(e, ValueError):
            _fail(_ras_refusal(e, cfg, config, mode, tables_path))
        _fail(f"{tables_path}: refused (controller): {e}")
    campaign_mode = monte_carlo is not None or run_index is not None or _has_campaign(scenario)
    if not campaign_mode:
        for flag, given in (("--seed", seed), ("--workers", workers), ("--executor", executor)):
            if given is not None:
                _fail(f"{flag} applies to campaigns: {scenario} has no [campaign] table (add --monte-carlo N "
                      "to repeat the mission with N noise seeds)")
    if campaign_mode:
        sc = _campaign_or_replay(cfg, ctl, tables, config, scenario, tables_path, as_json, plot, log_path,
                                 show_table, budget_us, max_wall_s, monte_carlo, seed, workers, executor,
                                 run_index, quiet, mode)
    tt = tables.target or {}
    if tt.get("kind") == "pose":
        from asmpc.sim.engine import resolve_waypoints
        tp, th = float(tt.get("position_tolerance_m", 0)), float(tt.get("heading_tolerance_rad", 0))
        for k, w in enumerate(resolve_waypoints(sc)):
            tighter = ([f"position {w[3]:g} m < {tp:g} m"] if w[3] < tp - 1e-12 else []) + \
                      ([f"heading {w[4]:g} rad < {th:g} rad"] if w[4] < th - 1e-9 else [])
            if tighter:
                which = f"waypoint {k + 1}" if getattr(sc, "waypoints", ()) else "the mission"
                click.echo(f"warning: {scenario}: {which}'s tolerance is tighter than the target set the tables "
                           f"were built for ({', '.join(tighter)}): the controller stops steering once inside "
                           "the latter", err=True)
    plant = getattr(sc, "plant", None)
    if plant is not None and plant.actuator_start is not None:
        lo_u, hi_u = cfg.model.control_bounds()
        for i, v in enumerate(plant.actuator_start):
            if not lo_u[i] - 1e-9 * max(1.0, abs(lo_u[i])) <= v <= hi_u[i] + 1e-9 * max(1.0, abs(hi_u[i])):
                _fail(f"{scenario}: plant.actuator_start = {list(plant.actuator_start)}: expected "
                      f"{cfg.model.control_names[i]} within the model's bounds [{lo_u[i]:g}, {hi_u[i]:g}] "
                      f"{cfg.model.control_units[i]}")
    cl = getattr(tables, "cloud", None)
    if cl is not None and getattr(cl, "slice_axes", ()):
        for j, a in enumerate(cl.slice_axes):
            v = sc.start[a] if a < len(sc.start) else None
            if v is not None and not cl.slice_lower[j] - 1e-9 <= v <= cl.slice_upper[j] + 1e-9:
                click.echo(f"warning: {scenario}: mission.start {tables.state_names[a]} = {v:g} is outside the "
                           f"cloud's slice grid [{cl.slice_lower[j]:g}, {cl.slice_upper[j]:g}]: the controller uses "
                           "the slice at the edge until the vehicle is back inside", err=True)
    cur = getattr(sc, "current", None)
    cap = getattr(ctl, "MAX_CURRENT_MPS", None)
    if cur is not None and cap is not None and cur.kind != "none" and cur.estimate != "none":
        import math as _m
        std = 0.0 if cur.kind == "constant" or cur.sigma == 0 else \
            (cur.sigma / _m.sqrt(2 * cur.mu_per_s) if cur.mu_per_s > 0 else _m.inf)
        top = min(abs(cur.speed_mps) + 3 * std, cur.speed_max_mps if cur.kind != "constant" else _m.inf)
        if abs(top) + 3 * cur.estimate_std_mps > cap or cur.shear_axis != "none":
            click.echo(f"warning: {scenario}: current estimates above {cap:g} m/s (current.speed_mps, "
                       f"speed_max_mps, shear or estimate noise) are capped at {cap:g} m/s for the controller "
                       "(Controller.MAX_CURRENT_MPS; counted in current_capped_steps)" if abs(top) + 3 *
                       cur.estimate_std_mps > cap else
                       f"warning: {scenario}: with shear the current grows along {cur.shear_axis}: estimates "
                       f"above {cap:g} m/s are capped for the controller (counted in current_capped_steps)",
                       err=True)
    for msg in _sensor_warnings(sc, ctl):
        click.echo(f"warning: {scenario}: {msg}", err=True)
    for msg in _depth_problems(sc, tables, config, tables_path):
        _fail(f"{scenario}: {msg}")
    for msg in _depth_warnings(sc, tables):
        click.echo(f"warning: {scenario}: {msg}", err=True)
    problems = mission_problems(sc, ctl.obstacle_margin_m, sc.position_tolerance_m)
    if problems:
        _fail(f"{scenario}: {problems[0]} (obstacles are world-frame circles; start outside every obstacle "
              f"and its clearance margin runtime.obstacle_margin_m = {ctl.obstacle_margin_m} m, target clear)")
    from asmpc.sim.engine import first_target
    e0 = ctl.relative_pose(sc.start, first_target(sc, getattr(ctl, "position_range_m", None), cfg.model,
                                                  getattr(ctl, "carrot_m", None)))
    g = tables.grid
    # the position axes of the value grid (a grid over pose + velocities edge-extends the velocities)
    pose_axes = tuple(getattr(tables, "symmetry", None) and tables.symmetry["pose_axes"] or (0, 1, 2))
    axes = tuple(getattr(getattr(tables, "value", None), "state_axes", range(g.ndim)))
    rel = {pose_axes[0]: e0[0], pose_axes[1]: e0[1]}
    outside = [f"{tables.state_names[a]} = {rel[a]:.2f} not in [{g.lower[i]}, {g.upper[i]}]"
               for i, a in enumerate(axes) if a in rel and not g.lower[i] <= rel[a] <= g.upper[i]]
    if outside:
        _fail(f"{scenario}: the start relative to the target is outside the tables' grid ({'; '.join(outside)}); "
              f"widen value.lower/upper in {config} or move the start")
    for path in (log_path, plot):
        if path:
            try:
                Path(path).parent.mkdir(parents=True, exist_ok=True)
                with open(path, "a"):
                    pass
            except OSError as e:
                _fail(f"cannot write {path}: {e.strerror or e}")
    set_ctls = None
    if getattr(sc, "sensor", None) is not None and tables.place_tables:
        from asmpc.sim.hybrid import mode_controllers
        try:          # one controller per bound table set, built once, with this run's settings
            set_ctls = mode_controllers(tables, lambda t: Controller(t, budget_us=budget_us, **mode_kw))
        except (ValueError, MemoryError) as e:
            _fail(f"{tables_path}: refused (the controller of a table set): {e}")
    res = run_mission(ctl, cfg.model, cfg.cost, sc, max_wall_s=max_wall_s, controllers=set_ctls)
    import numpy as np
    out = res.to_json_dict()
    out["tables"] = {"path": str(tables_path), "sha256": tables.sha256, "config_matches": config_matches}
    out["scenario"] = sc.name
    rm = runtime_mode_dict(cfg.runtime, mode)
    out.setdefault("mode", getattr(ctl, "mode", rm["mode"]))   # the result's own, once it reports one
    out["ras"] = rm["ras"]
    if log_path:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        cols = list(res.log)
        with open(log_path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in zip(*(res.log[c] for c in cols)):
                w.writerow([f"{v:.6g}" for v in row])
            fh.flush()
    if plot:
        from asmpc.report.plot import plot_mission
        Path(plot).parent.mkdir(parents=True, exist_ok=True)
        plot_mission(plot, res, tables, sc)
    if as_json:
        click.echo(to_json(out))
    else:
        if show_table:
            click.echo(_step_table(res, tables))
        verdict = ("REACHED" if not res.collisions else f"REACHED after {res.collisions} collision(s): FAILED") \
            if res.reached else "NOT reached"
        click.echo(f"mission {sc.name!r}: {verdict} after {res.steps} steps, {res.sim_time_s:.2f} s" +
                   (f"; waypoints {res.waypoints_reached}/{res.n_waypoints}" if res.n_waypoints > 1 else ""))
        click.echo(f"  final error {res.final_position_error_m:.3f} m, {res.final_heading_error_rad:.3f} rad; "
                   f"collisions {res.collisions}" +
                   (f"; min clearance {res.min_clearance_m:.3f} m, margin relaxed on {res.margin_relaxed_steps} "
                    f"step(s)" if np.isfinite(res.min_clearance_m) else ""))
        click.echo(f"  realized cost {res.realized_cost:.3f} vs predicted V(x0) {res.predicted_cost:.3f} "
                   f"(ratio {_fmt(out['cost_ratio'], '.3f')})")
        click.echo(f"  step µs p50 {_fmt(out['step_us']['p50'], '.0f')}, p99 {_fmt(out['step_us']['p99'], '.0f')}, "
                   f"max {_fmt(out['step_us']['max'], '.0f')} (budget {res.budget_us:g}, overruns {res.overruns}); "
                   f"statuses {res.statuses}")
        xt = out["cross_track_m"]
        click.echo(f"  actuators: saturated on {res.saturated_samples}/{res.samples} samples (clamped "
                   f"{res.clamped_samples}), limit violations {res.limit_violations}; cross-track m p50 "
                   f"{_fmt(xt['p50'], '.3f')}, p95 {_fmt(xt['p95'], '.3f')}, max {_fmt(xt['max'], '.3f')}; "
                   f"leg time ratio p50 {_fmt(out['leg_time_ratio_p50'], '.3f')}")
        if out["mode"] == "ras":
            click.echo(f"  mode ras: {_ras_text(rm['ras'])}" + (f"; γ used m {_gamma_text(out.get('gamma_m'))}"
                                                                  if out.get("gamma_m") else ""))
        if out.get("final_mode"):
            hy = out["hybrid"]
            if out.get("clearance_below_safety_distance"):
                click.echo(f"  WARNING: min clearance {res.min_clearance_m:.3f} m is below the safety distance "
                           f"{out['safety_distance_m']:g} m")
            click.echo(f"  hybrid: final mode {out['final_mode']}; safety distance {out['safety_distance_m']:g} m; "
                       f"supervisor {' -> '.join(hy['places']['supervisor'])}; {len(hy['sweeps'])} sweeps, "
                       f"{len(hy['crossovers'])} crossover choice(s); sweep µs p99 {_fmt(hy['sweep_us']['p99'], '.0f')}, "
                       f"automata µs p99 {_fmt(hy['hybrid_us']['p99'], '.0f')}")
        dep = out.get("depth")
        if dep:
            click.echo(f"  depth: {'held' if dep['held'] else 'NOT held'} within ±{dep['hold_band_m']:g} m after "
                       f"settling (worst {_fmt(dep['max_error_after_settling_m'], '.3f')} m); settle s " +
                       ", ".join(_fmt(g['settle_s'], '.1f') for g in dep['targets']) +
                       f"; max |pitch| {dep['max_abs_pitch_rad']:.3f} / {dep['pitch_max_rad']:.3f} rad, max |stern| "
                       f"{dep['max_abs_stern_rad']:.3f} / {dep['stern_max_rad']:.3f} rad; samples outside the depth "
                       f"band {dep['outside_depth_band_samples']}; depth step µs p99 {_fmt(dep['step_us']['p99'], '.0f')}")
        click.echo(f"  tables {tables_path} ({tables.sha256[:12]}…)")
    if out["stop_reason"]:
        why = "" if out.get("final_mode") else " (--max-wall-s)"
        click.echo(f"stopped: {out['stop_reason']}{why}", err=True)
    dep = out.get("depth") or {}
    band_n, pitch_n = dep.get("outside_depth_band_samples", 0), dep.get("pitch_limit_exceeded_samples", 0)
    broke = band_n + pitch_n
    if broke:
        click.echo(f"depth channel: outside the depth band on {band_n} sample(s), beyond the pitch limit on "
                   f"{pitch_n} sample(s)", err=True)
    sys.exit(0 if res.reached and not res.collisions and not broke else 1)     # as a campaign counts a run


def _depth_problems(sc, tables, config, tables_path) -> list:
    """Why a scenario's [depth] cannot be flown with these tables (exit 2), or []."""
    dm = getattr(sc, "depth", None)
    chans = getattr(tables, "channels", None) or {}
    if dm is None:
        return []
    if "depth" not in chans:
        return [f"[depth]: the tables {tables_path} hold no depth channel; build them from a vehicle config with "
                f"a [depth] section (e.g. examples/lauv_depth.toml; {config} has none)"]
    lim = chans["depth"].limits
    lo, hi = lim.get("depth_min_m", -math.inf), lim.get("depth_max_m", math.inf)
    out = []
    if not lo <= dm.start[0] <= hi:
        out.append(f"depth.start z = {dm.start[0]:g} m: expected a depth within the channel's band "
                   f"[{lo:g}, {hi:g}] m (depth.limits of the vehicle config)")
    pm = lim.get("pitch_max_rad", math.inf)
    if abs(dm.start[1]) > pm:
        out.append(f"depth.start theta = {dm.start[1]:g} rad: expected |theta| <= the pitch limit {pm:g} rad")
    g = chans["depth"].value.grid
    names = chans["depth"].state_names
    for i in (2, 3):          # w, q: the value grid's range (theta is bounded by the pitch limit above)
        if not g.lower[i] <= dm.start[i] <= g.upper[i]:
            out.append(f"depth.start {names[i]} = {dm.start[i]:g}: expected a value within the depth tables' grid "
                       f"[{g.lower[i]:g}, {g.upper[i]:g}]")
    cl = chans["depth"].cloud
    seg = cl.delta_s / cl.segments
    if sc.sim_dt_s > seg * (1 + 1e-9):
        out.append(f"mission.sim_dt_s = {sc.sim_dt_s:g} s: expected a plant step <= one control segment of the "
                   f"depth channel ({seg:g} s)")
    for i, w in enumerate(getattr(sc, "waypoints", ()) or ()):
        if w.depth_m is not None and not lo <= w.depth_m <= hi:
            out.append(f"mission.waypoints[{i}].depth_m = {w.depth_m:g} m: expected a depth within the channel's "
                       f"band [{lo:g}, {hi:g}] m")
    return out


def _depth_warnings(sc, tables) -> list:
    """Depth targets that the mission may well break a limit on (said before flying)."""
    dm, chans = getattr(sc, "depth", None), getattr(tables, "channels", None) or {}
    if dm is None or "depth" not in chans:
        return []
    lim = chans["depth"].limits
    lo, hi = lim.get("depth_min_m", -math.inf), lim.get("depth_max_m", math.inf)
    out = []
    for i, w in enumerate(getattr(sc, "waypoints", ()) or ()):
        if w.depth_m is not None and (w.depth_m - lo < dm.hold_band_m or hi - w.depth_m < dm.hold_band_m):
            out.append(f"mission.waypoints[{i}].depth_m = {w.depth_m:g} m is within depth.hold_band_m "
                       f"({dm.hold_band_m:g} m) of the depth band [{lo:g}, {hi:g}] m: an overshoot or the noise "
                       "may leave the band (exit 1)")
    return out


def _ras_text(ras) -> str:
    g = ras["gamma_m"]
    return (f"gamma_m {g if isinstance(g, str) else format(g, 'g') + ' m'}, n_gamma {ras['n_gamma']}, "
            f"observe_current {'on' if ras['observe_current'] else 'off'}")


def _gamma_text(g) -> str:
    f = lambda v: "-" if v is None else format(v, ".3f")    # noqa: E731
    return f"p50 {f(g.get('p50'))}, p95 {f(g.get('p95'))}, max {f(g.get('max'))}"


def _ras_refusal(e, cfg, config, mode, tables_path) -> str:
    """The controller refused the RAS settings: name the config key (and where the mode came from)."""
    rt, msg = cfg.runtime, str(e)
    low = msg.lower()
    if "observe_current" in low:
        key, val = "runtime.ras.observe_current", "true" if rt.observe_current else "false"
    elif "cloud margins" in low or "largest margin" in low or ("gamma" in low and "n_gamma" not in low):
        g = rt.gamma_m
        key, val = "runtime.ras.gamma_m", (repr(g) if isinstance(g, str) else f"{g:g} m")
    elif "n_gamma" in low or "replan" in low:
        key, val = "runtime.ras.n_gamma", f"{rt.n_gamma} (a decision every Δ / {rt.n_gamma})"
    else:
        key, val = "runtime.mode", "'ras'"
    how = " (asmpc-run --mode ras)" if mode == "ras" and rt.mode != "ras" else ""
    return f"{config}: {key} = {val}{how}: refused by the controller for {tables_path}: {msg}"


def _check_plant(sc, model, scenario):
    """The scenario's [plant] limits and lags against the model (exit 2 naming the key)."""
    from asmpc.sim.plant import plant_lags, plant_limits
    try:
        plant_limits(model, sc.plant)
        plant_lags(model, sc.plant)
    except ValueError as e:
        _fail(f"{scenario}: {e}")


def _has_campaign(scenario) -> bool:
    import tomllib
    try:
        return "campaign" in tomllib.loads(Path(scenario).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError):
        return False                        # the scenario loader has already named the problem


def _campaign_or_replay(cfg, ctl, tables, config, scenario, tables_path, as_json, plot, log_path, show_table,
                        budget_us, max_wall_s, monte_carlo, seed, workers, executor, run_index, quiet, mode=None):
    """Campaign mode of asmpc-run: fly the runs and exit, or return run ``run_index`` as the
    mission to fly alone (replay)."""
    from asmpc.campaign import load_campaign, make_run, mission_problems, run_campaign, summarize
    from asmpc.report.summary import to_json
    try:
        camp = load_campaign(scenario, len(cfg.model.state_names), segment_s=cfg.horizon.segment_s)
    except ConfigError as e:
        _fail(str(e))
    if monte_carlo is not None and not 1 <= monte_carlo <= 10_000_000:
        _fail(f"--monte-carlo {monte_carlo}: expected a number of runs in 1..10,000,000")
    if seed is not None and seed < 0:
        _fail(f"--seed {seed}: expected an integer >= 0")
    runs = camp.runs if monte_carlo is None else monte_carlo
    seed = camp.seed if seed is None else seed
    from asmpc.campaign.generate import CampaignError, campaign_problems
    problems = campaign_problems(camp, tables.grid, ctl.obstacle_margin_m)
    if problems:
        key, why = problems[0]
        _fail(f"{scenario}: {key}: {why}")
    if run_index is not None:
        if not 0 <= run_index:
            _fail(f"--run-index {run_index}: expected a run index >= 0")
        if run_index >= runs:              # --monte-carlo N, else the campaign's own runs
            src = "--monte-carlo" if monte_carlo is not None else f"{scenario}: campaign.runs"
            _fail(f"--run-index {run_index}: not a run of a {runs}-run campaign (0..{runs - 1}; {src} = {runs})")
        for flag, given in (("--workers", workers), ("--executor", executor)):
            if given is not None:
                _fail(f"{flag}: --run-index flies one run here, in this process")
        try:
            sc, _kind = make_run(camp, seed, run_index, ctl.obstacle_margin_m)
        except CampaignError as e:
            _fail(str(e))
        return sc
    for flag, given in (("--plot", plot), ("--log", log_path), ("--table", show_table)):
        if given:
            _fail(f"{flag} shows one mission: add --run-index I to replay run I of the campaign")
    if workers is not None and not 1 <= workers <= 1024:
        _fail(f"--workers {workers}: expected 1..1024 processes")
    if executor is not None:
        host, _, port = executor[len("dask://"):].rpartition(":") if executor.startswith("dask://") else ("", "", "")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            _fail(f"--executor {executor!r}: expected dask://HOST:PORT with PORT in 1..65535")
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            _fail("--executor dask://... needs dask.distributed: pip install 'asmpc[campaign]'")
    kinds_with_base_start = [k.name for k in camp.kinds if k.start_ranges is None and k.starts is None
                             and k.fixed_obstacles is None and k.obstacles is None]
    if kinds_with_base_start:
        probs = mission_problems(camp.base, ctl.obstacle_margin_m, camp.base.position_tolerance_m)
        if probs:
            _fail(f"{scenario}: [mission] (used by campaign kind {kinds_with_base_start[0]!r}): {probs[0]}")
    kw = {} if budget_us is None else {"budget_us": budget_us}
    kw.update(controller_kwargs(cfg.runtime, mode))     # every worker's Controller flies the same mode
    t0 = __import__("time").monotonic()
    from asmpc.campaign.runner import RunError
    try:
        records = run_campaign(config, tables_path, scenario, seed, runs, workers, executor,
                               progress=not quiet, controller_kwargs=kw, max_wall_s=max_wall_s)
    except RunError as e:
        _fail(f"{scenario}: {e}")
    except OSError as e:
        _fail(f"--executor {executor}: cannot reach the scheduler ({e})")
    except KeyboardInterrupt:
        click.echo("interrupted: no statistics (the campaign did not finish)", err=True)
        sys.exit(130)
    stats = summarize(records, ctl.budget_us, seed)
    stats = {"campaign": camp.name, "scenario": str(scenario), "tables": {"path": str(tables_path), "sha256": tables.sha256},
             "wall_s": __import__("time").monotonic() - t0, **runtime_mode_dict(cfg.runtime, mode), **stats}
    if as_json:
        click.echo(to_json(stats))
    else:
        click.echo(_campaign_text(stats))
    sys.exit(0 if not stats["failed"] else 1)


def _campaign_text(s) -> str:
    f = lambda v, spec=".3f": "-" if v is None else format(v, spec)   # noqa: E731
    rows = [("all", s)] + list(s.get("by_kind", {}).items())
    lines = [f"campaign {s['campaign']!r}, seed {s['seed']}: {s['runs']} runs in {s['wall_s']:.0f} s; "
             f"success {100 * s['success_rate']:.1f}%, {s['runs_with_collision']} run(s) with a collision "
             f"({s['collisions']} in all), margin relaxed on {s['margin_relaxed_steps']} step(s)" +
             (f", {s['obstacles_not_placed']} random obstacle(s) could not be placed" if s["obstacles_not_placed"] else "") +
             (f"; stopped by --max-wall-s: runs {s['stopped_by_wall_clock'][:10]}" if s["stopped_by_wall_clock"] else ""),
             f"{'kind':<20} {'runs':>5} {'reached':>7} {'coll':>4} {'clear min':>9} {'T/Dubins p50':>12} "
             f"{'p90':>6} {'max':>6} {'cost/V p50':>10} {'p90':>6} {'max':>6}"]
    for name, b in rows:
        tr, cr = b["time_ratio"], b["cost_ratio"]
        lines.append(f"{name:<20} {b['runs']:>5} {b['reached']:>7} {b['collisions']:>4} "
                     f"{f(b['min_clearance_m']['min'], '.2f'):>9} {f(tr['p50']):>12} {f(tr['p90']):>6} "
                     f"{f(tr['max']):>6} {f(cr['p50']):>10} {f(cr['p90']):>6} {f(cr['max']):>6}")
    us = s["step_us"]
    lines.append(f"step µs p50 {f(us['p50'], '.0f')}, p99 {f(us['p99'], '.0f')}, p99.9 {f(us['p999'], '.0f')} "
                 f"(budget {s['budget_us']:g}, overruns {s['overruns']}); statuses {s['statuses']}")
    fe, rc = s.get("final_position_error_m"), s.get("realized_cost")
    if fe is not None:
        lines.append(f"final position error m p50 {f(fe['p50'])}, p95 {f(fe['p95'])}, max {f(fe['max'])} (all runs)")
    if rc is not None:
        lines.append(f"realized cost p50 {f(rc['p50'])}, max {f(rc['max'])} (reached runs)")
    if s.get("mode") == "ras":
        lines.append(f"mode ras: {_ras_text(s['ras'])}; γ used m " +
                     (_gamma_text(s["gamma_m"]) if s.get("gamma_m") else "not reported"))
    elif s.get("gamma_m"):
        lines.append(f"γ used m {_gamma_text(s['gamma_m'])}")
    if s.get("final_modes"):         # the hybrid architecture ([sensor] automata)
        sp, fp = s["success_rate_passable"], s["failed_passable"]
        lines.append(f"final modes {s['final_modes']}; passable fields {s['passable_runs']}/{s['runs']}, success "
                     f"on them {'-' if sp is None else f'{100 * sp:.1f}%'}" +
                     (f" (failed: {', '.join(map(str, fp[:20]))}{' …' if len(fp) > 20 else ''})" if fp else "") +
                     f"; impassable {s['impassable_runs']}, {s['aborted_impassable']} ended mission_aborted")
        sw, hy = s.get("sweep_us") or {}, s.get("hybrid_us") or {}
        lines.append(f"sweep µs p50 {f(sw.get('p50'), '.0f')}, p99 {f(sw.get('p99'), '.0f')}; automata µs p50 "
                     f"{f(hy.get('p50'), '.0f')}, p99 {f(hy.get('p99'), '.0f')} (runs' own percentiles)" +
                     (f"; below the safety distance: runs {s['below_safety_distance'][:10]}"
                      if s.get("below_safety_distance") else ""))
    if s["failed"]:
        shown = ", ".join(map(str, s["failed"][:20])) + (" …" if len(s["failed"]) > 20 else "")
        lines.append(f"failed runs (replay one with --run-index I): {shown}")
    return "\n".join(lines)


def _pairs(opt: str, items, what: str, allowed, numeric: bool) -> dict:
    """NAME=VALUE options (--known, --column) as a dict; exit 2 naming the option on a bad one."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            _fail(f"{opt} {item!r}: expected NAME=VALUE")
        if name not in allowed:
            _fail(f"{opt} {item!r}: {name!r} is not {what} (one of {', '.join(allowed)})")
        if name in out:
            _fail(f"{opt} {item!r}: {name!r} given twice")
        if numeric:
            try:
                v = float(value)
            except ValueError:
                v = float("nan")
            if not (v == v and abs(v) != float("inf")):
                _fail(f"{opt} {item!r}: {value!r} is not a finite number")
            out[name] = v
        else:
            out[name] = value
    return out


def _positive_option(opt: str, v, allow_zero: bool = False):
    if v is None:
        return None
    if not (v == v and abs(v) != float("inf") and (v >= 0 if allow_zero else v > 0)):
        _fail(f"{opt} {v}: expected a {'non-negative' if allow_zero else 'positive'}, finite number")
    return v


def _identify_text(res, out, physical) -> str:
    d = res.as_dict()
    info = res.info
    lines = [f"{d['mode']} ({d['equation']}), {'least squares' if d['method'] == 'ls' else 'Kalman filter'} "
             f"on {info['identification']['rows_used']} rows of {info['log']}",
             f"{'parameter':<12} {'estimate':>13} {'std error':>11}"]
    for k, v in d["parameters"].items():
        lines.append(f"{k:<12} {v:>13.6g} {d['standard_errors'][k]:>11.2g}")
    js = ", ".join(f"J({k}) = {v:.4f}" for k, v in d["J_per_state"].items())
    ph = info["prefilter_hz"]
    lines.append(f"validation (free run, last {1 - info['split']:g} of the record): {js}")
    lines.append(f"condition number {info['condition_number']:.3g}; prefilter "
                 f"{'off' if not ph else f'{ph:.3g} Hz'}; {info['discretisation']} rows; "
                 f"{info['irregular_intervals']} irregular interval(s) skipped")
    if "kalman" in info:
        k = info["kalman"]
        s = k["settled_within_5pct_at_s"]
        lines.append(f"Kalman filter: q = {k['q']:g}, r = {k['r']:g}, p0 = {k['p0']:g}; within 5 % of its final value "
                     f"after {'never' if s is None else f'{s:.1f} s'}; max relative difference from least squares "
                     f"{k['max_rel_diff_from_ls']:.2g}")
    if "windows" in d:
        w = d["windows"]
        lines.append(f"moving windows ({res.options.window_s:g} s, step {res.options.window_s / 2:g} s): {w['count']} "
                     f"({w['ill_conditioned']} ill-conditioned)" +
                     (" -- warning: none fits the identification part (shorten --window-s, or it is below "
                      "10 rows per parameter)" if not w["count"] else ""))
        for name, sp in w["spread"].items():
            lines.append(f"  {name:<12} mean {sp['mean']:.6g}  std {sp['std']:.2g}  [{sp['min']:.6g}, {sp['max']:.6g}]")
    if physical:
        lines.append("physical: " + ", ".join(f"{k} = {v:.4g}" for k, v in physical.items()))
    lines.append(f"wrote {out}")
    return "\n".join(lines)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--mode", required=True, type=click.Choice(["surge", "yaw", "pitch", "heave"]),
              help="Decoupled model to identify (App. C, C.15-C.18): surge u' = alpha_u u|u| + beta_u n|n| "
                   "(columns u, n); yaw r' = alpha_r r + beta_r v + gamma_r delta_r (r, v, delta_r; see --yaw-form); "
                   "pitch q' = alpha_q "
                   "theta + beta_q q + gamma_q w + epsilon_q delta_s (theta, q, w, delta_s); heave w' = alpha_w w + "
                   "beta_w q + gamma_w delta_s (w, q, delta_s). Every log also needs t [s].")
@click.option("--method", default="ls", show_default=True, type=click.Choice(["ls", "kf"]),
              help="ls: batch least squares (C.22) over the identification part; kf: the Kalman filter on constant "
                   "parameters over the same rows (converges to the least-squares estimate with q = 0).")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="PARAMS.toml to write (atomically): [parameters] under the thesis's names, [standard_errors], "
                   "[fit] (J), [source], [windows], [physical]. Use it with model.parameters_file in a vehicle config.")
@click.option("--yaw-form", default="thesis", show_default=True, type=click.Choice(["thesis", "lauv"]),
              help="Yaw only. thesis: (C.18), needs sway v. lauv: r' = alpha_r r + beta_r u|u| delta_r, this repo's "
                   "LAUV model (columns r, u, delta_r): a log of that plant has v = 0 and cannot give the thesis form.")
@click.option("--split", default=0.5, show_default=True, type=float,
              help="Fraction of the record (by time) that identifies; the rest validates (free-run simulation, J).")
@click.option("--window-s", type=float, default=None,
              help="Also least squares over moving windows of this many seconds (step half a window): their estimates "
                   "and spread are reported (JSON: windows; TOML: [windows]).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Write a plot of the measured vs simulated states on the validation part; the suffix says "
                   "the format (.png, .pdf, .svg, ...).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object on stdout.")
@click.option("--discretisation", default="trapezoid", show_default=True, type=click.Choice(["trapezoid", "euler"]),
              help="Rows y_k = (x_{k+1} - x_k)/Ts_k against H_k: trapezoid (states averaged over the interval, inputs "
                   "held; no noise bias, O(Ts^2)) or euler (the thesis's (C.26)-(C.28), H at sample k).")
@click.option("--filter-hz", default="auto", show_default=True,
              help="Zero-phase low-pass applied alike to y and H (keeps y = H theta): 'auto' (5/(2 pi tau) from a "
                   "first pass), a cut-off in Hz, or 0 for none.")
@click.option("--max-condition", type=float, default=1000.0, show_default=True,
              help="Refuse a regressor matrix whose condition number (unit-norm columns) exceeds this.")
@click.option("--max-rel-stderr", type=float, default=0.10, show_default=True,
              help="Refuse a parameter whose standard error exceeds this fraction of its value and of the modelled "
                   "rate (not determined by the data: not enough excitation).")
@click.option("--known", multiple=True, metavar="NAME=VALUE",
              help="Hold a parameter at a known value (least squares: its column moves to y; Kalman filter: P(0) "
                   "entry 0). Repeatable.")
@click.option("--column", "columns", multiple=True, metavar="NAME=HEADER",
              help="Read column NAME (t, u, n, r, v, w, q, theta, delta_r, delta_s) from the log's column HEADER, "
                   "e.g. --column n=propeller. Repeatable.")
@click.option("--kf-q", type=float, default=0.0, show_default=True,
              help="Kalman filter process-noise variance per row (0: constant parameters).")
@click.option("--kf-r", type=float, default=1.0, show_default=True,
              help="Kalman filter measurement-noise variance (with q = 0 only p0/r matters).")
@click.option("--kf-p0", type=float, default=1e6, show_default=True,
              help="Kalman filter initial variance of each unknown parameter (prior 0).")
@click.option("--mass-kg", type=float, default=None,
              help="Vehicle mass [kg]: with --diameter-m, adds [physical] (prolate-ellipsoid added mass, Table C.2).")
@click.option("--length-m", type=float, default=None,
              help="Vehicle length [m] (reported against the volume-matched ellipsoid; default fin position -L/2).")
@click.option("--diameter-m", type=float, default=None, help="Hull diameter [m] (ellipsoid b = c = D/2).")
@click.option("--prop-diameter-m", type=float, default=None, help="Surge: propeller diameter [m], for K_T.")
@click.option("--rho", type=float, default=1025.0, show_default=True, help="Water density [kg/m^3].")
@click.option("--speed-mps", type=float, default=None,
              help="Rated surge speed U0 [m/s]: heave Z_q and the pitch/heave/yaw fin lift slopes.")
@click.option("--fin-x-m", type=float, default=None, help="Fins' x position [m] (negative: aft; default -length/2).")
@click.option("--fin-area-m2", type=float, default=None, help="Fin area A_f [m^2], for the fin lift slope dC_f/dalpha.")
@click.version_option(__version__, prog_name="asmpc-identify")
def identify_main(log, mode, method, output, yaw_form, split, window_s, plot, as_json, discretisation, filter_hz,
                  max_condition, max_rel_stderr, known, columns, kf_q, kf_r, kf_p0, mass_kg, length_m, diameter_m,
                  prop_diameter_m, rho, speed_mps, fin_x_m, fin_area_m2):
    """Identify a decoupled AUV model (thesis App. C) from the CSV LOG (header row: t and the mode's columns, SI
    units: m/s, rad/s, rad; n in the propeller's unit). Time need not be uniform (each interval's own Ts; intervals
    outside [median/3, 3 median] are skipped). Exit 0 on success, 2 on bad input (the file, column, line and
    reason on stderr). Workflow and output: docs/identification.md."""
    import json

    from asmpc.ident.identify import Options, identify
    from asmpc.ident.log import LogError, read_log
    from asmpc.ident.regressors import mode_spec

    spec = mode_spec(mode, yaw_form)
    if yaw_form != "thesis" and mode != "yaw":
        _fail(f"--yaw-form {yaw_form}: applies to --mode yaw only (not --mode {mode})")
    if not 0.0 < split < 1.0:
        _fail(f"--split {split}: expected a fraction strictly between 0 and 1")
    _positive_option("--window-s", window_s)
    _positive_option("--max-condition", max_condition)
    _positive_option("--max-rel-stderr", max_rel_stderr)
    _positive_option("--kf-q", kf_q, allow_zero=True)
    _positive_option("--kf-r", kf_r)
    _positive_option("--kf-p0", kf_p0)
    if filter_hz.strip().lower() == "auto":
        fhz = "auto"
    else:
        try:
            fhz = float(filter_hz)
        except ValueError:
            fhz = float("nan")
        if not (fhz >= 0 and fhz != float("inf")):
            _fail(f"--filter-hz {filter_hz!r}: expected 'auto', a cut-off > 0 [Hz] or 0 (no filter)")
    known_d = _pairs("--known", known, f"a parameter of --mode {mode}" + (f" --yaw-form {yaw_form}" if mode == "yaw"
                                                                       else ""), spec.parameters, True)
    if len(known_d) == spec.n_params:
        _fail(f"--known: every parameter of --mode {mode} is given; nothing is left to identify")
    colmap = _pairs("--column", columns, f"a column --mode {mode} reads", ("t",) + spec.columns, False)
    taken = {}
    for name in ("t",) + spec.columns:
        header = colmap.get(name, name)
        if header in taken:
            _fail(f"--column: {taken[header]!r} and {name!r} would both be read from the log's column {header!r}")
        taken[header] = name
    geometry = [mass_kg, diameter_m]
    want_physical = any(v is not None for v in (mass_kg, diameter_m, length_m, prop_diameter_m, speed_mps,
                                                fin_x_m, fin_area_m2))
    if want_physical and any(v is None for v in geometry):
        _fail("--mass-kg and --diameter-m: both are needed for the physical coefficients "
              f"(given: mass {mass_kg}, diameter {diameter_m})")
    geo = dict(mass_kg=mass_kg, diameter_m=diameter_m, length_m=length_m, prop_diameter_m=prop_diameter_m, rho=rho,
               speed_mps=speed_mps, fin_x_m=fin_x_m, fin_area_m2=fin_area_m2)
    if want_physical:                       # the geometry is checked before any work
        from asmpc.ident.physical import PhysicalError, physical_coefficients
        try:
            physical_coefficients(mode, spec.form, dict.fromkeys(spec.parameters, 1.0), **geo)
        except PhysicalError as e:
            _fail(str(e))
    if plot is not None:
        _check_plot_format(plot)
    _check_outputs([("-o", output), ("--plot", plot)], [("log", log)])
    if plot and _same_file(output, plot):
        _fail(f"-o and --plot name the same file {output}")
    try:
        lg = read_log(log, [colmap.get(c, c) for c in spec.columns], time=colmap.get("t", "t"),
                      what=f"--mode {mode}" + (f" --yaw-form {yaw_form}" if mode == "yaw" else "") +
                           (" (after --column)" if colmap else ""))
        if colmap:                          # the log's header names -> the model's names
            from dataclasses import replace
            inv = {v: k for k, v in colmap.items()}
            lg = replace(lg, columns={inv.get(k, k): v for k, v in lg.columns.items()})
        opts = Options(method=method, split=split, window_s=window_s, discretisation=discretisation, filter_hz=fhz,
                       max_condition=max_condition, max_rel_stderr=max_rel_stderr, known=known_d, kf_q=kf_q,
                       kf_r=kf_r, kf_p0=kf_p0)
        import warnings

        import numpy as np
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # a degenerate log trips numpy's RuntimeWarnings on the way to the error we give
            warnings.simplefilter("ignore", RuntimeWarning)
            res = identify(lg, spec, opts)
    except LogError as e:
        hint = ""
        if e.column == colmap.get("v", "v") and spec.mode == "yaw" and spec.form == "thesis":
            hint = " (a plant without sway, such as this repo's LAUV model, logs no v: use --yaw-form lauv)"
        _fail(str(e) + hint)
    except ValueError as e:                 # ExcitationError; numpy's LinAlgError on a pathological log
        _fail(f"{log}: {e}")
    physical = None
    if want_physical:
        try:
            physical = physical_coefficients(mode, spec.form, res.parameters, **geo)
        except PhysicalError as e:
            _fail(str(e))
    if plot:                                # before the TOML: a failure leaves no output behind
        from asmpc.ident.validate import plot_validation
        units = {"u": "m/s", "v": "m/s", "w": "m/s", "q": "rad/s", "r": "rad/s", "theta": "rad"}
        try:
            plot_validation(res.validation, plot, f"{mode} ({spec.equation}): validation, free run", units)
        except OSError as e:
            _fail(f"cannot write {plot}: {e.strerror or e} (--plot)")
    from asmpc.ident.output import write_result
    try:
        write_result(output, res, physical)
    except OSError as e:
        _fail(f"cannot write {output}: {e.strerror or e} (-o)")
    if as_json:
        d = res.as_dict()
        d.update({"output": str(output), "plot": plot, "physical": physical})
        click.echo(json.dumps(_jsonable(d), allow_nan=False))
    else:
        click.echo(_identify_text(res, output, physical))


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--mode", required=True, type=click.Choice(["surge", "yaw", "pitch", "heave"]),
              help="Mode to excite, and so the actuator the schedule drives: surge the propeller (log column n), yaw "
                   "the rudder (delta_r), pitch and heave the stern planes (delta_s).")
@click.option("--tau-s", "tau_s", required=True, type=float,
              help="The mode's first-order time constant tau [s] (e.g. surge 1/(2 |alpha_u| u): about 10 s for the "
                   "LAUV; yaw 1/|alpha_r|), from a previous log or a guess.")
@click.option("--range", "range_", required=True, type=float, nargs=2, metavar="LO HI",
              help="The two levels of the square wave, in the actuator's unit (propeller: the config's unit, e.g. V "
                   "or rpm; fins: rad). The thesis toggles the propeller between 50 % and 100 % (section C.3).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="PLAN.csv to write (atomically): header t,<input>, one row per switch (zero-order hold: each "
                   "value holds until the next row's time), a last row at the end of the record. Default: stdout.")
@click.option("--toggle-factor", type=float, default=2.0, show_default=True,
              help="T_f = factor x tau, the hold between toggles, rounded to 0.1 s (the 10 Hz log grid). The thesis "
                   "asks for 1.5-2 (C.25) and uses 2 (T_f = 20 s for tau_u = 10 s); outside 1.5-2 is a warning.")
@click.option("--duration-s", type=float, default=None,
              help="Length of the record [s]; default 20 T_f (10 holds in each half of a --split 0.5 "
                   "identification); at least 4 T_f.")
@click.option("--mission", type=click.Path(dir_okay=False), default=None,
              help="Also write the GoTo waypoint pattern of thesis section C.4 as a mission TOML for asmpc-run: surge "
                   "a straight line with waypoints 10, 10, 8, 8, 7, 7, 6, 6, 5, 5 m apart; yaw 90-degree turns with "
                   "legs 15, 10, 7, 5, 4, 3 m, each four times (surge and yaw only).")
@click.option("--config", "config", type=click.Path(dir_okay=False), default=None,
              help="Vehicle config (TOML): the range is checked against its model's actuator bounds, and the "
                   "mission's start state follows its model (default: the LAUV's x, y, psi, u, r).")
@click.option("--repeats", type=int, default=None,
              help="--mission: fly the section C.4 pattern this many times (1..100; default 1).")
@click.option("--turn", type=click.Choice(["alternate", "left", "right"]), default=None,
              help="--mission --mode yaw: which way the squares turn; alternate (the default) turns one group of four "
                   "left, the next right (both rudder signs; the thesis does not say).")
@click.option("--tolerance-m", type=float, default=None,
              help="--mission: every waypoint's tolerance [m]; default the --config's target.position_tolerance_m "
                   "(2.5 m without --config), at most half the shortest leg (surge 2.5 m, yaw 1.5 m).")
@click.option("--json", "as_json", is_flag=True, help="Print the plan's summary as one JSON object (needs -o).")
@click.version_option(__version__, prog_name="asmpc-identify plan")
def plan_main(mode, tau_s, range_, output, toggle_factor, duration_s, mission, config, repeats, turn, tolerance_m,
              as_json):
    """Write an excitation plan for identification (thesis App. C, sections C.3-C.4): a square wave on the mode's
    actuator between LO and HI, starting at HI and toggling every T_f = toggle-factor x tau, as CSV (t, input),
    and with --mission the section C.4 GoTo waypoint pattern as a mission TOML. Log the vehicle under it, then
    identify: asmpc-identify LOG.csv --mode MODE -o PARAMS.toml. Exit 0 on success, 2 on bad input (the option
    and the reason on stderr). Docs: docs/identification.md, "Excitation plans"."""
    import json

    from asmpc.ident.plan import TOGGLE_FACTOR_RANGE, PlanError, check_range, excitation_plan, mission_toml
    lo, hi = range_
    if as_json and output is None:
        _fail("--json: needs -o PLAN.csv (without -o the schedule itself goes to stdout)")
    if mission is not None and mode not in ("surge", "yaw"):
        _fail(f"--mission {mission}: thesis section C.4 gives GoTo patterns for surge and yaw only, and a mission "
              f"file here has no depth (--mode {mode}: write the schedule with -o and fly it on the vehicle's own "
              "depth plan)")
    for opt, given in (("--repeats", repeats), ("--turn", turn), ("--tolerance-m", tolerance_m)):
        if given is not None and mission is None:
            _fail(f"{opt} {given}: applies to the waypoint pattern, give --mission MISSION.toml")
    if turn is not None and mode != "yaw":
        _fail(f"--turn {turn}: applies to --mode yaw only (the surge pattern is a straight line)")
    repeats, turn = (1 if repeats is None else repeats), (turn or "alternate")
    if output and mission and _same_file(output, mission):
        _fail(f"-o and --mission name the same file {output}")
    model, target_tol = None, 2.5
    if config is not None:
        try:
            cfg = load_vehicle_config(config)
        except ConfigError as e:
            _fail(f"{e} (--config)")
        model = cfg.model
        if cfg.target.kind == "pose":
            target_tol = cfg.target.position_tolerance_m
    try:
        plan = excitation_plan(mode, tau_s, lo, hi, duration_s=duration_s, toggle_factor=toggle_factor)
        if model is not None:
            check_range(mode, lo, hi, model, config)
        text = mission_toml(plan, model=model, repeats=repeats, turn=turn, tolerance_m=tolerance_m,
                            schedule_path=output, config_path=config, mission_path=mission,
                            target_tolerance_m=target_tol) \
            if mission is not None else None
    except PlanError as e:
        _fail(str(e))
    _check_outputs([("-o", output), ("--mission", mission)], [("config", config)])
    f_lo, f_hi = TOGGLE_FACTOR_RANGE
    if not f_lo <= toggle_factor <= f_hi:
        click.echo(f"warning: --toggle-factor {toggle_factor:g}: outside the thesis's T_f = {f_lo:g}-{f_hi:g} tau "
                   "(C.25)", err=True)
    from asmpc.ident.output import atomic_write_text
    for opt, path, write in (("-o", output, lambda p: plan.write_csv(p)),
                             ("--mission", mission, lambda p: atomic_write_text(p, text))):
        if path is not None:
            try:
                write(path)
            except OSError as e:
                _fail(f"cannot write {path}: {e.strerror or e} ({opt})")
    half = plan.duration_s / 2
    summary = (f"{mode} plan: {plan.actuator} ({plan.column}) square wave between {lo:g} and {hi:g}, starting at "
               f"{hi:g}, toggling every T_f = {plan.toggle_s:g} s ({toggle_factor:g} tau, tau = {tau_s:g} s); "
               f"{plan.duration_s:g} s, {plan.holds} holds ({half:g} s, {sum(plan.times < half - 1e-9)} holds, "
               "in the identification half of --split 0.5)")
    if output is None:
        click.echo(plan.csv_text(), nl=False)
        click.echo(summary, err=True)
        if mission is not None:
            click.echo(f"wrote {mission}", err=True)
        return
    if as_json:
        d = plan.as_dict()
        d.update({"output": str(output), "mission": mission})
        click.echo(json.dumps(_jsonable(d), allow_nan=False))
        return
    click.echo(summary)
    click.echo(f"wrote {output}")
    if mission is not None:
        click.echo(f"wrote {mission} (the GoTo pattern of thesis section C.4; asmpc-run CONFIG --scenario {mission})")


#: asmpc-identify --help names the plan subcommand (asmpc._entry.identify dispatches `asmpc-identify plan ...`)
identify_main.epilog = ("Excitation plans: asmpc-identify plan --mode MODE --tau-s TAU --range LO HI [-o PLAN.csv] "
                        "[--mission MISSION.toml] writes the square-wave input schedule and the section C.4 waypoint "
                        "pattern to log the vehicle under (asmpc-identify plan --help).")


def _jsonable(x):
    """Plain JSON data: numpy scalars as Python numbers, non-finite floats as null."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float) and not (x == x and abs(x) != float("inf")):
        return None
    return x


if __name__ == "__main__":  # python -m asmpc.cli {build,run,inspect,identify} ...
    import sys as _sys
    _cmd = _sys.argv.pop(1) if len(_sys.argv) > 1 else ""
    {"build": build_main, "run": run_main, "inspect": inspect_main, "identify": identify_main}.get(_cmd, lambda: (print("usage: python -m asmpc.cli build|run|inspect|identify ..."), _sys.exit(2)))()
