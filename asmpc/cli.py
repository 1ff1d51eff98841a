"""Command-line tools: asmpc-build, asmpc-run, asmpc-inspect.

Exit codes: 0 success (asmpc-run: mission reached), 1 mission not reached, 2 bad input
(config error, unusable artifact, bad option). Errors go to stderr as one line.
"""

from __future__ import annotations

import csv
import os
import sys
from pathlib import Path

import click

from asmpc.artifacts_schema.io import ArtifactError
from asmpc.config import ConfigError, load_scenario_config, load_vehicle_config

EXIT_BAD_INPUT = 2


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


def _build(cfg, out, devices, quiet):
    from asmpc.offline.build import BuildError, build_tables
    try:
        return build_tables(cfg, out, progress=not quiet, devices=devices,
                            log=None if quiet else (lambda m: click.echo(m, err=True)))
    except BuildError as e:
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
def build_main(config, output, devices, quiet, as_json):
    """Compile a vehicle CONFIG (TOML) into AS-MPC lookup tables: the attainable cloud over one
    control horizon and the value function on the configured grid."""
    try:
        cfg = load_vehicle_config(config)
    except ConfigError as e:
        _fail(str(e))
    import asmpc.offline  # noqa: F401  (enables float64)
    res = _build(cfg, output, _devices(devices), quiet or as_json)
    from asmpc.online import load_tables
    from asmpc.report.summary import artifact_summary, format_summary, to_json
    s = artifact_summary(load_tables(res.path))
    click.echo(to_json(s) if as_json else format_summary(s))


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("tables_path", metavar="TABLES", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def inspect_main(tables_path, as_json):
    """Verify an artifact (schema version, every digest) and summarise it: model, grid, value
    function, cloud, Hausdorff figures, build statistics."""
    from asmpc.online import load_tables
    from asmpc.report.summary import artifact_summary, format_summary, to_json
    try:
        t = load_tables(tables_path)
    except ArtifactError as e:
        _fail(str(e))
    s = artifact_summary(t)
    click.echo(to_json(s) if as_json else format_summary(s))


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
              help="Write a PNG: trajectory, cloud at each step, chosen points, target, obstacles.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Write a CSV, one row per simulation sample: t, states, applied controls, step.")
@click.option("--table", "show_table", is_flag=True,
              help="Print the per-step table (chosen point and its V at every step, like thesis Table 5.2).")
@click.option("--budget-us", type=float, default=None, help="Override the artifact's per-step time budget [µs].")
def run_main(config, scenario, tables_path, as_json, plot, log_path, show_table, budget_us):
    """Fly a mission in closed loop: the true plant of CONFIG, controlled by the AS-MPC runtime
    on compiled tables. Exit code 0 if the target was reached, 1 if not, 2 on bad input."""
    from asmpc.online import Controller, load_tables
    from asmpc.report.summary import to_json
    from asmpc.sim import run_mission
    try:
        cfg = load_vehicle_config(config)
        n = len(cfg.model.state_names)
        sc = load_scenario_config(scenario, n)
    except ConfigError as e:
        _fail(str(e))
    if budget_us is not None and not budget_us > 0:
        _fail(f"--budget-us {budget_us}: expected a positive number of microseconds")
    tables = None
    if tables_path is None:
        cache = _cache_dir() / f"{cfg.model.name}-{cfg.sha256[:16]}.h5"
        tables_path = str(cache)
        try:
            tables = load_tables(cache)                 # a valid cached build is verified once
        except ArtifactError:
            import asmpc.offline  # noqa: F401
            click.echo(f"building tables into {cache}", err=True)
            _build(cfg, cache, None, as_json)
    if tables is None:
        try:
            tables = load_tables(tables_path)
        except ArtifactError as e:
            _fail(str(e))
    config_matches = tables.attrs["/"]["config_sha256"] == cfg.sha256
    if not config_matches:
        click.echo(f"warning: {tables_path} was built from a different config than {config}", err=True)
    ctl = Controller(tables, budget_us=budget_us)
    e0 = ctl.relative_pose(sc.start, sc.target)
    g = tables.grid
    outside = [f"{tables.state_names[i]} = {e0[i]:.2f} not in [{g.lower[i]}, {g.upper[i]}]"
               for i in range(g.ndim) if not g.periodic[i] and not g.lower[i] <= e0[i] <= g.upper[i]]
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
    res = run_mission(ctl, cfg.model, cfg.cost, sc)
    import numpy as np
    us = res.step_us
    pct = (lambda q: float(np.percentile(us, q))) if len(us) else (lambda q: None)
    out = {
        "reached": res.reached, "final_position_error_m": res.final_position_error_m,
        "final_heading_error_rad": res.final_heading_error_rad, "steps": res.steps,
        "sim_time_s": res.sim_time_s, "realized_cost": res.realized_cost, "predicted_cost": res.predicted_cost,
        "cost_ratio": res.realized_cost / res.predicted_cost if res.predicted_cost else None,
        "collisions": res.collisions,
        "min_clearance_m": res.min_clearance_m if np.isfinite(res.min_clearance_m) else None,
        "step_us": {"p50": pct(50), "p99": pct(99), "max": float(us.max()) if len(us) else None},
        "budget_us": res.budget_us, "overruns": res.overruns, "statuses": res.statuses,
        "tables": {"path": str(tables_path), "sha256": tables.sha256, "config_matches": config_matches},
        "scenario": sc.name,
    }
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
        click.echo(f"mission {sc.name!r}: {'REACHED' if res.reached else 'NOT reached'} after {res.steps} steps, "
                   f"{res.sim_time_s:.2f} s")
        click.echo(f"  final error {res.final_position_error_m:.3f} m, {res.final_heading_error_rad:.3f} rad; "
                   f"collisions {res.collisions}")
        click.echo(f"  realized cost {res.realized_cost:.3f} vs predicted V(x0) {res.predicted_cost:.3f} "
                   f"(ratio {out['cost_ratio']:.3f})")
        click.echo(f"  step µs p50 {out['step_us']['p50']:.0f}, p99 {out['step_us']['p99']:.0f}, max "
                   f"{out['step_us']['max']:.0f} (budget {res.budget_us:.0f}, overruns {res.overruns}); "
                   f"statuses {res.statuses}")
        click.echo(f"  tables {tables_path} ({tables.sha256[:12]}…)")
    sys.exit(0 if res.reached else 1)
if __name__ == "__main__":  # python -m asmpc.cli {build,run,inspect} ...
    import sys as _sys
    _cmd = _sys.argv.pop(1) if len(_sys.argv) > 1 else ""
    {"build": build_main, "run": run_main, "inspect": inspect_main}.get(_cmd, lambda: (print("usage: python -m asmpc.cli build|run|inspect ..."), _sys.exit(2)))()
