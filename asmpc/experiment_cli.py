"""``asmpc-experiment``: the conventional-MPC formation experiments of thesis Ch. 4 (Tables 4.2, 4.3).

``asmpc-experiment formation-compare [--json]`` flies the conventional MPC and AS-MPC on the same
2-vehicle formation (:mod:`asmpc.formation.compare`).

``asmpc-experiment formation-passage [--json] [--seed N] [--runs K]`` flies 3 AS-MPC vehicles
triangle -> line -> triangle through a narrow passage on the formation-pattern automaton of
Fig. 6.9c (:mod:`asmpc.formation.passage`).

``asmpc-experiment table-4.2 [--json]`` runs every cell (3 situations × 7 noise levels, ``--runs``
seeded runs each) of the two-AUV side-by-side formation and prints the averages of TM, FM, CM and
C beside the thesis's numbers (or, with ``--json``, ``{"cells": [...], "trends": {...}, ...}``).
Bad input exits 2 with a message naming the option; docs/formations.md has the choices made.
"""

from __future__ import annotations

import json
import math
import sys

import click

from asmpc._version import __version__

from asmpc.baselines.experiment import NOISE_LEVELS, TABLES, THESIS, table_cells, trends
from asmpc.baselines.scenario import FormationScenario, ScenarioError, load_scenario

EXIT_BAD_INPUT = 2
_LABEL = {"comms_off": "comms off", "comms_on": "comms on, no delay", "delay_predictor": "delay 0.1 s, predictor",
          "delay_no_predictor": "delay 0.1 s, no predictor"}


def _fail(option: str, reason: str):
    click.echo(f"error: {option}: {reason}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def _text_table(table: str, cells: list[dict]) -> str:
    lines = [f"{table}: mean of {cells[0]['runs']} runs per cell; each entry: ours (thesis)", ""]
    head = "noise (mean,var)".ljust(34) + "".join(f"({m:g},{v:g})".rjust(17) for m, v in NOISE_LEVELS)
    lines.append(head)
    for s in TABLES[table]:
        for key in ("TM", "FM", "CM", "C"):
            row = [c for c in cells if c["situation"] == s]
            label = f"{_LABEL[s]} {key}".ljust(34)
            vals = "".join(f"{c[key]:.2f} ({THESIS[s][key][k]:.2f})".rjust(17) for k, c in enumerate(row))
            lines.append(label + vals)
        lines.append("")
    return "\n".join(lines)


def _common(f):
    f = click.option("--json", "as_json", is_flag=True, help="Print JSON ({\"cells\": [...]}) instead of a table.")(f)
    f = click.option("--runs", type=click.IntRange(1, 10000), default=10, show_default=True,
                     help="Seeded runs averaged per cell (the thesis used 10).")(f)
    f = click.option("--seed", type=click.IntRange(0, 2 ** 63 - 1), default=0, show_default=True,
                     help="Base seed; run r of every cell draws its noise from (seed, r), the channel from (seed, r, 1).")(f)
    f = click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True,
                     help="Processes of a local multiprocessing pool (one cell per task); 1: in this process. "
                          "Results do not depend on it.")(f)
    f = click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False), default=None,
                     help="A .toml/.json formation scenario (vehicles with slots, edges, tau_s, ...); default: "
                          "the two-AUV side-by-side formation of docs/formations.md.")(f)
    f = click.option("--formulation", type=click.Choice(["condensed", "sparse"]), default="condensed",
                     show_default=True, help="The QP OSQP solves: condensed (U only, (4.12)) or sparse ([X; U]).")(f)
    return f


def _run(table, as_json, runs, seed, workers, scenario_path, formulation):
    sc = FormationScenario()
    if scenario_path is not None:
        try:
            sc = load_scenario(scenario_path)
        except ScenarioError as exc:
            _fail("--scenario", str(exc))
    cells = table_cells(table, sc, runs=runs, seed=seed, workers=workers, formulation=formulation)
    tr = trends(cells)
    if as_json:
        for c in cells:
            c["thesis"] = {k: THESIS[c["situation"]][k][NOISE_LEVELS.index((c["noise_mean"], c["noise_var"]))]
                           for k in ("TM", "FM", "CM", "C")}
        click.echo(json.dumps({"table": table, "runs": runs, "seed": seed, "formulation": formulation,
                               "cells": cells, "trends": tr}, indent=1))
    else:
        click.echo(_text_table(table, cells))
        click.echo("trends:")
        for k, v in tr.items():
            click.echo(f"  {k}: {'holds' if v['holds'] else 'does not hold'}"
                       + (f" (failing at {v['failing_levels']})" if v.get("failing_levels") else ""))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="asmpc-experiment")
def cli():
    """Conventional-MPC formation experiments of thesis Ch. 4 (OSQP, Kalman filters, acoustic
    channel) and AS-MPC formations. `asmpc-experiment COMMAND --help` for each.

    Exit codes: 0 done; 1 (formation-compare, formation-passage) an AS-MPC vehicle collided or a
    passage run did not reach; 2 bad input (the option or file, key and reason on stderr)."""


@cli.command("table-4.2")
@_common
def table_42(**kw):
    """Table 4.2: comms off / comms on / 0.1 s delay with predictor, at the 7 noise levels."""
    _run("table-4.2", **kw)


@cli.command("table-4.3")
@_common
def table_43(**kw):
    """Table 4.3: 0.1 s delay with and without the predictor, at the 7 noise levels."""
    _run("table-4.3", **kw)


def _fc_text(r: dict) -> str:
    c, a, cmp_ = r["conventional"], r["asmpc"], r["comparison"]
    sc = r["scenario"]
    lines = [f"formation-compare: {len(sc['vehicles'])} vehicles, reference {sc['speed_mps']:g} m/s, amplitude "
             f"{sc['amplitude_m']:g} m, period {sc['period_s']:g} s, {sc['duration_s']:g} s; situation "
             f"{r['situation'] or 'custom'}, noise ({r['noise_mean']:g}, {r['noise_var']:g}); {r['runs']} runs, seed {r['seed']}",
             "", f"{'':28}{'conventional MPC':>18}{'AS-MPC':>14}"]
    for key, fmt in (("TM", ".3f"), ("FM", ".3f"), ("CM", ".3f"), ("step_us_p50", ".1f"), ("step_us_p99", ".1f"),
                     ("steps_per_mission_s", ".2f"), ("compute_us_per_mission_s_p50", ".0f")):
        lines.append(f"{key:28}{format(c[key], fmt):>18}{format(a[key], fmt):>14}")
    d = cmp_["FM_ratio_distribution"]
    lines += ["", f"FM (AS-MPC / conventional): {cmp_['FM_ratio_of_means']:.2f} of the means; per run median "
                  f"{d['median']:.2f}, min {d['min']:.2f}, max {d['max']:.2f}; {cmp_['runs_FM_within_2x']} of "
                  f"{r['runs']} runs within 2x",
              f"per-step compute (p50): {cmp_['step_p50_speedup']:.2f}x lower with AS-MPC; per second of mission: "
              f"{cmp_['mission_s_compute_speedup']:.2f}x lower",
              f"AS-MPC: {a['steps_note']}; conventional: {c['steps_note']}",
              f"CM units: conventional {c['CM_units']}; AS-MPC {a['CM_units']} (CM_velocity {a['CM_velocity']:.3f})",
              f"AS-MPC vehicles: min separation {a['min_separation_m']:.2f} m, {a['vehicle_collisions']} collisions "
              f"(< {a['collision_m']:g} m), {a['fallbacks']} fallback decisions",
              "must show (FM within 2x at >= 10x lower per-step p50): "
              + ("holds" if cmp_["must_show"]["holds"] else
                 "does not hold (" + ", ".join(k for k in ("FM_within_2x", "step_p50_10x_lower")
                                               if not cmp_["must_show"][k]) + " fails)")]
    return "\n".join(lines)


def _load_tables(tables_path):
    """--tables loaded, or exit 2 naming it (a missing file, an artifact that does not load)."""
    from pathlib import Path

    if not Path(tables_path).is_file():
        _fail("--tables", f"no such file: {tables_path} (build it: asmpc-build examples/unicycle.toml -o {tables_path})")
    from asmpc.online import load_tables
    try:
        return load_tables(tables_path)
    except Exception as exc:                     # an artifact that does not load: bad input, not a crash
        _fail("--tables", f"cannot load {tables_path}: {exc}")


def _positive(ctx, param, value):
    if value is not None and not (value > 0 and math.isfinite(value)):
        raise click.BadParameter(f"must be a finite number > 0, got {value!r}")
    return value


def _finite(ctx, param, value):
    """click's FloatRange lets NaN through (every comparison with it is false): refuse it, and inf."""
    if value is not None and not math.isfinite(value):
        raise click.BadParameter(f"must be a finite number, got {value!r}")
    return value


#: formation-compare: at most this many clock samples per run (duration_s / T_s): the runs keep
#: per-sample logs, so a scenario of 1e9 s asked for ~600 GiB
MAX_SAMPLES = 200_000


@cli.command("formation-compare")
@click.option("--json", "as_json", is_flag=True, help='Print JSON ({"conventional": {...}, "asmpc": {...}, ...}).')
@click.option("--runs", type=click.IntRange(1, 10000), default=10, show_default=True,
              help="Seeded runs of each controller (run r: noise from (seed, r), channel from (seed, r, 1)).")
@click.option("--seed", type=click.IntRange(0, 2 ** 63 - 1), default=0, show_default=True, help="Base seed.")
@click.option("--tables", "tables_path", type=click.Path(dir_okay=False), default="build/unicycle.h5",
              show_default=True, help="AS-MPC tables: a unicycle (asmpc-build examples/unicycle.toml) or a "
                                      "LAUV (examples/lauv.toml, examples/lauv_pose.toml).")
@click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False), default=None,
              help="A .toml/.json formation scenario, flown as given by both controllers (its slots must suit the "
                   "vehicle's speeds; keys it leaves out take Table 4.2's values, not this command's defaults); "
                   "default: unicycle tables the Table 4.2 scenario slowed to 0.5 m/s, period and duration 18 s; "
                   "LAUV tables two LAUVs 10 m apart at 1.3 m/s for 120 s.")
@click.option("--situation", type=click.Choice(["comms_off", "comms_on", "delay_predictor", "delay_no_predictor"]),
              default="comms_on", show_default=True, help="The comms situation of Tables 4.2/4.3, for both.")
@click.option("--noise-mean", type=float, default=0.0, show_default=True,
              help="Mean of the velocity disturbance per sample [m/s] (Table 4.2's first number).")
@click.option("--noise-var", type=click.FloatRange(0.0, 10.0), callback=_finite, default=0.02, show_default=True,
              help="Variance of the velocity disturbance per sample [(m/s)^2]; (0, 0): no noise at all.")
@click.option("--loss", type=click.FloatRange(0.0, 1.0), default=0.0, callback=_finite, show_default=True,
              help="Extra packet-loss probability of the channel (0..1).")
@click.option("--extra-delay-s", type=click.FloatRange(0.0, 60.0), callback=_finite, default=0.0, show_default=True,
              help="Extra one-way delay added to every packet [s] (beyond the window: late, discarded).")
@click.option("--replan-s", type=float, default=0.5, show_default=True, callback=_positive,
              help="AS-MPC decides every this many seconds (rounded up to the clock T; at most the tables' Δ).")
@click.option("--track-weight", type=click.FloatRange(0.0, 1e6), callback=_finite, default=None,
              help="AS-MPC attractor weight of the own slot at t+Δ [cost units (s) / m^2]. Default 5 for "
                   "unicycle tables, 2 for LAUV tables (asmpc.formation.LAUV_FORMATION).")
@click.option("--formation-weight", type=click.FloatRange(0.0, 1e6), callback=_finite, default=None,
              help="AS-MPC attractor weight of each neighbour-relative slot at t+Δ [cost units (s) / m^2]. "
                   "Default 20 (unicycle), 2 (LAUV).")
@click.option("--lead-s", type=float, default=None, callback=_positive,
              help="The V target is the slot at t + Δ + this [s]. Default 4 (unicycle), 8 (LAUV).")
@click.option("--prediction", type=click.Choice(["intent", "model"]), default="intent", show_default=True,
              help="How a neighbour is predicted to t+Δ: towards its communicated plan end, or by the unicycle "
                   "model with its control held.")
@click.option("--formulation", type=click.Choice(["condensed", "sparse"]), default="condensed", show_default=True,
              help="The conventional MPC's QP formulation.")
def formation_compare_cmd(as_json, runs, seed, tables_path, scenario_path, situation, noise_mean, noise_var, loss,
                          extra_delay_s, replan_s, track_weight, formation_weight, lead_s, prediction, formulation):
    """Conventional MPC (OSQP every T) vs AS-MPC (Controller.step every replan period) on the same
    2-vehicle formation, comms situation and noise draws: TM, FM, CM and step times of each.

    Unicycle tables fly Table 4.2's scenario slowed to 0.5 m/s; LAUV tables (build/lauv.h5) fly
    two LAUVs 10 m apart at 1.3 m/s (asmpc.formation.lauv_scenario), unless --scenario is given."""
    import dataclasses

    from asmpc.baselines.experiment import situation_comms
    from asmpc.formation import LAUV_FORMATION, AsmpcFormationConfig, compare_scenario, formation_compare, lauv_scenario
    if not math.isfinite(noise_mean) or abs(noise_mean) > 10:
        _fail("--noise-mean", f"must be a finite number in [-10, 10] m/s, got {noise_mean!r}")
    tables = _load_tables(tables_path)
    unicycle = tables.model_name == "unicycle"
    sc = compare_scenario() if unicycle else lauv_scenario()
    if scenario_path is not None:
        try:
            sc = load_scenario(scenario_path)
        except ScenarioError as exc:
            _fail("--scenario", str(exc))
    if sc.steps > MAX_SAMPLES:
        _fail("--scenario", f"duration_s / T_s = {sc.duration_s:g} / {sc.T_s:g} = {sc.steps} clock samples, above "
                            f"{MAX_SAMPLES} (shorten duration_s or lengthen T_s)")
    if replan_s > tables.delta_s + 1e-9:
        _fail("--replan-s", f"{replan_s:g} s is longer than the tables' horizon Δ = {tables.delta_s:g} s")
    base = AsmpcFormationConfig() if unicycle else LAUV_FORMATION
    cfg = dataclasses.replace(base, replan_s=replan_s, prediction=prediction,
                              track_weight=base.track_weight if track_weight is None else track_weight,
                              formation_weight=base.formation_weight if formation_weight is None else formation_weight,
                              lead_s=base.lead_s if lead_s is None else lead_s)
    cc = dataclasses.replace(situation_comms(situation), loss_prob=loss, extra_delay_s=extra_delay_s)
    try:
        from asmpc.formation import check_reference_feasible
        check_reference_feasible(sc, tables)
    except ScenarioError as exc:
        msg = str(exc)
        if msg.startswith("tables: "):
            _fail("--tables", msg[len("tables: "):])
        if scenario_path is None:                # the command's own scenario: the tables are at odds with it
            _fail("--tables", f"{tables_path} ({tables.model_name}) cannot fly the default scenario: {msg}; "
                              f"give a --scenario it can")
        _fail("--scenario", msg)
    r = formation_compare(sc, tables, cc, noise_mean, noise_var, seed, runs, cfg, formulation)
    r["situation"] = situation
    if as_json:
        click.echo(json.dumps(r, indent=1))
    else:
        click.echo(_fc_text(r))
    a = r["asmpc"]
    if a["vehicle_collisions"] or a["obstacle_collisions"]:
        sys.exit(1)



def _fp_text(r: dict) -> str:
    sc, sm = r["scenario"], r["summary"]
    lines = [f"formation-passage: 3 vehicles, triangle -> line -> triangle through a {sc['gap_width_m']:g} m gap at "
             f"{sc['gap_along_m']:g} m (the triangle needs {sc['triangle_width_m']:.2f} m, the line "
             f"{sc['line_width_m']:.2f} m); {sm['runs']} runs, seed {r['seed']}, noise var {sc['noise_var']:g}, "
             f"comms {r['config']['comms']}", ""]
    for k, run in enumerate(r["runs"]):
        lines.append(f"run {k}: {'reached' if run['reached'] else 'NOT reached'} at {run['time_s']:.1f} s; "
                     f"min vehicle distance {run['min_vehicle_distance_m']:.2f} m, min obstacle clearance "
                     f"{run['min_obstacle_clearance_m']:.2f} m, collisions {run['vehicle_collisions']} vehicle-vehicle, "
                     f"{run['obstacle_collisions']} vehicle-obstacle"
                     + ("" if run["logs_agree"] else "; the vehicles' automata disagree"))
        for e in run["transitions"]:
            lines.append(f"    {e['t_s']:7.2f} s  {e['from']:>12} -> {e['to']:<12} {e['event']}")
    d, c = sm["min_vehicle_distance_m"], sm["min_obstacle_clearance_m"]
    lines += ["", f"summary: reached {sm['reached']} of {sm['runs']}; collisions {sm['collisions']} "
                  f"({sm['vehicle_collisions']} vehicle-vehicle, {sm['obstacle_collisions']} vehicle-obstacle; "
                  f"vehicle radius {sc['vehicle_radius_m']:g} m); pattern sequence triangle -> line -> triangle in "
                  f"{sm['pattern_sequence_ok']} of {sm['runs']}",
              f"min vehicle distance [m] min / p50 / max: {d['min']:.2f} / {d['p50']:.2f} / {d['max']:.2f}; "
              f"min obstacle clearance [m]: {c['min']:.2f} / {c['p50']:.2f} / {c['max']:.2f}"]
    return "\n".join(lines)


@cli.command("formation-passage")
@click.option("--json", "as_json", is_flag=True, help='Print JSON ({"runs": [...], "summary": {...}, ...}).')
@click.option("--runs", type=click.IntRange(1, 10000), default=1, show_default=True,
              help="Seeded runs (run r: noise from (seed, r), the channel from (seed, r, 1)).")
@click.option("--seed", type=click.IntRange(0, 2 ** 63 - 1), default=0, show_default=True, help="Base seed.")
@click.option("--tables", "tables_path", type=click.Path(dir_okay=False), default="build/unicycle.h5",
              show_default=True, help="AS-MPC tables of a unicycle (asmpc-build examples/unicycle.toml).")
@click.option("--noise-var", type=click.FloatRange(0.0, 1.0), callback=_finite, default=0.002, show_default=True,
              help="Velocity disturbance variance per 0.1 s sample [(m/s)^2] (the Ch. 4 drift); 0: no noise at all.")
@click.option("--sensor-std", type=click.FloatRange(0.0, 5.0), callback=_finite, default=0.05, show_default=True,
              help="Position measurement noise [m] (with --noise-var > 0).")
@click.option("--comms", type=click.Choice(["acoustic", "perfect"]), default="acoustic", show_default=True,
              help="Neighbours known through the acoustic channel model, or at once and exactly.")
@click.option("--delay-s", type=click.FloatRange(0.0, 5.0), callback=_finite, default=0.1, show_default=True,
              help="The acoustic modem's latency [s].")
@click.option("--loss", type=click.FloatRange(0.0, 1.0), default=0.0, callback=_finite, show_default=True,
              help="Packet-loss probability of the acoustic channel (0..1).")
@click.option("--gap-width", type=float, default=2.0, show_default=True,
              help="Free width of the passage [m]: narrower than the triangle needs, wide enough for the line.")
@click.option("--vehicle-radius", type=float, default=0.2, show_default=True,
              help="Vehicle radius [m]: two vehicles closer than twice this collide.")
@click.option("--keep-out", type=float, default=1.2, show_default=True,
              help="No chosen path comes within this [m] of a neighbour's predicted position (moving keep-out).")
def formation_passage_cmd(as_json, runs, seed, tables_path, noise_var, sensor_std, comms, delay_s, loss, gap_width,
                          vehicle_radius, keep_out):
    """A 3-vehicle formation through a narrow passage: triangle -> line -> triangle on the
    formation-pattern automaton of thesis Fig. 6.9c (every vehicle its own copy), with neighbours'
    predicted positions as moving keep-out constraints. Per run: reached, the pattern transitions,
    min inter-vehicle distance, min obstacle clearance, collisions; and a summary."""
    from asmpc.formation.passage import PassageConfig, PassageError, PassageScenario, passage_experiment
    for name, v in (("--gap-width", gap_width), ("--vehicle-radius", vehicle_radius), ("--keep-out", keep_out)):
        if not (math.isfinite(v) and v > 0):
            _fail(name, f"must be a positive number of metres, got {v!r}")
    tables = _load_tables(tables_path)
    try:
        sc = PassageScenario(noise_var=noise_var, sensor_std_m=sensor_std, gap_width_m=gap_width,
                             vehicle_radius_m=vehicle_radius)
        cfg = PassageConfig(comms=comms, delay_s=delay_s, loss_prob=loss, keep_out_m=keep_out)
    except PassageError as exc:
        _passage_fail(str(exc))
    from asmpc.formation.passage import check_passage
    try:
        check_passage(sc, tables, cfg)
    except PassageError as exc:
        _passage_fail(str(exc))
    if comms == "perfect":
        given = [o for o, v, d in (("--loss", loss, 0.0), ("--delay-s", delay_s, 0.1)) if v != d]
        if given:
            click.echo(f"warning: {', '.join(given)} ignored with --comms perfect (no channel)", err=True)
    r = passage_experiment(sc, tables, seed, runs, cfg)
    if as_json:
        click.echo(json.dumps(r, indent=1))
    else:
        click.echo(_fp_text(r))
    sm = r["summary"]
    if sm["reached"] < sm["runs"] or sm["collisions"]:
        sys.exit(1)


#: PassageError field -> the CLI option(s) it comes from
_PASSAGE_OPTIONS = {"gap_width_m": "--gap-width / --vehicle-radius (the width a pattern needs)",
                    "vehicle_radius_m": "--vehicle-radius", "keep_out_m": "--keep-out", "tables": "--tables",
                    "speed_mps": "--gap-width", "gap_along_m": "--gap-width", "noise_var": "--noise-var",
                    "sensor_std_m": "--sensor-std", "loss_prob": "--loss", "delay_s": "--delay-s", "comms": "--comms"}


def _passage_fail(message: str):
    """exit 2 naming the option a PassageError is about (its field name first, not repeated)."""
    field_, _, rest = message.partition(":")
    option = _PASSAGE_OPTIONS.get(field_.strip())
    if option is None:
        _fail("--scenario", message)
    _fail(option, rest.strip() or message)


def main(args=None, prog_name: str = "asmpc-experiment"):
    cli.main(args=args, prog_name=prog_name)


if __name__ == "__main__":
    main()
