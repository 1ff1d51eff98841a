"""make bench: the decision time with the range sensor and the hybrid automata active (issue 11).

Flies the thesis scenarios (examples/fig6_12_a..f, fig6_10_a, no_passage) with the default
tables, each from ``--seeds`` sensor seeds and slightly moved starts, and reports per decision:
the controller's step (with the sensed circles and chains), the automata and the crossover
choice, the sweep processing (contours, circles, crossover candidates) of the sweeps taken at
the decision's instant, and their sum: the time a single-threaded onboard loop would spend on
that decision. Medians, p99, p99.9 and max, against the tables' budget.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["fig6_12_a", "fig6_12_b", "fig6_12_c", "fig6_12_d", "fig6_12_e", "fig6_12_f", "fig6_10_a", "no_passage"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True, help="default tables (build/unicycle.h5)")
    ap.add_argument("--config", default=str(ROOT / "examples" / "unicycle.toml"))
    ap.add_argument("--seeds", type=int, default=12, help="runs per scenario (sensor seed, start offset)")
    ap.add_argument("--json", default="build/bench_hybrid.json")
    a = ap.parse_args(argv)
    from asmpc.config import load_scenario_config, load_vehicle_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    cfg = load_vehicle_config(a.config)
    tb = load_tables(a.tables)
    ctl = Controller(tb)
    step, auto, sweep, total, modes = [], [], [], [], {}
    rng = np.random.default_rng(0)
    for name in SCENARIOS:
        base = load_scenario_config(ROOT / "examples" / f"{name}.toml")
        for k in range(a.seeds):
            sc = dataclasses.replace(base, start=(0.0, float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1))),
                                     sensor={**base.sensor, "seed": 100 + k})
            res = run_mission(ctl, cfg.model, cfg.cost, sc)
            hy = res.hybrid
            modes[hy["final_mode"]] = modes.get(hy["final_mode"], 0) + 1
            s = np.asarray(res.step_us, float)
            h = np.asarray(hy["_decision_hybrid_us"], float)
            w = np.asarray(hy["_decision_sweep_us"], float)
            n = min(len(s), len(h), len(w))
            step.extend(s[:n]), auto.extend(h[:n]), sweep.extend(hy["_sweep_us"]), total.extend(s[:n] + h[:n] + w[:n])
    budget = float(ctl.budget_us)
    out = {"budget_us": budget, "final_modes": modes, "runs": len(SCENARIOS) * a.seeds}
    print(f"\nhybrid architecture, {out['runs']} runs of {len(SCENARIOS)} scenarios; final modes {modes}")
    print(f"{'per decision':46s} {'n':>6s} {'p50 µs':>9s} {'p99 µs':>9s} {'p99.9 µs':>9s} {'max µs':>9s}")
    for label, v in (("controller step (sensed circles + chains)", step), ("automata + crossover choice", auto),
                     ("sweep processing (per sweep)", sweep),
                     ("decision total: step + automata + sweep at t", total)):
        v = np.asarray(v, float)
        row = {"n": int(v.size), "p50_us": float(np.percentile(v, 50)), "p99_us": float(np.percentile(v, 99)),
               "p999_us": float(np.percentile(v, 99.9)), "max_us": float(v.max())}
        out[label] = row
        print(f"{label:46s} {row['n']:6d} {row['p50_us']:9.1f} {row['p99_us']:9.1f} {row['p999_us']:9.1f} "
              f"{row['max_us']:9.1f}")
    tot = out["decision total: step + automata + sweep at t"]["p999_us"]
    print(f"budget target: decision total p99.9 <= {budget:.0f} µs: {'met' if tot <= budget else 'MISSED'} "
          f"({tot:.0f} µs)")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    sys.exit(main())
