"""``asmpc-experiment``: the conventional-MPC formation experiments of thesis Ch. 4 (Tables 4.2, 4.3).

``asmpc-experiment table-4.2 [--json]`` runs every cell (3 situations × 7 noise levels, ``--runs``
seeded runs each) of the two-AUV side-by-side formation and prints the averages of TM, FM, CM and
C beside the thesis's numbers (or, with ``--json``, ``{"cells": [...], "trends": {...}, ...}``).
Bad input exits 2 with a message naming the option; docs/formations.md has the choices made.
"""

from __future__ import annotations

import json
import sys

import click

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
def cli():
    """Conventional-MPC formation experiments of thesis Ch. 4 (OSQP, Kalman filters, acoustic
    channel). `asmpc-experiment COMMAND --help` for each."""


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


def main(args=None, prog_name: str = "asmpc-experiment"):
    cli.main(args=args, prog_name=prog_name)


if __name__ == "__main__":
    main()
