"""make bench: per-step compute of AS-MPC formations against the conventional MPC (issue 13).

The same 2-vehicle scenario (``asmpc.formation.compare_scenario``: Table 4.2 slowed to the
unicycle's speeds), comms on, noise (0, 0.02), runs 0..R-1 of ``--seed``: run r of the
conventional MPC (OSQP, one warm solve per vehicle every T = 0.1 s) and run r of AS-MPC (one
``Controller.step`` with the formation term per vehicle per decision, every 0.5 s) are flown
back to back, so both see the same machine load. Reports the step time (wall, this process)
median / p99 of each, the per-step ratio (the issue's target: AS-MPC ≥ 10× lower at p50), and the
compute per second of mission (steps per second × p50), and FM of both.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", required=True, help="unicycle tables (build/unicycle.h5)")
    ap.add_argument("--runs", type=int, default=4, help="runs of each controller (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="build/bench_formation.json")
    a = ap.parse_args(argv)
    from asmpc.baselines.experiment import run_formation, situation_comms
    from asmpc.formation.asmpc_formation import SIM_BUDGET_US, AsmpcFormationConfig, run_asmpc_formation
    from asmpc.formation.compare import SPEEDUP, compare_scenario
    from asmpc.online import Controller, load_tables

    tables = load_tables(a.tables)
    sc = compare_scenario()
    cc = situation_comms("comms_on")
    cfg = AsmpcFormationConfig()
    ctls = [Controller(tables, budget_us=SIM_BUDGET_US) for _ in sc.vehicles]
    conv_us, as_us, conv_fm, as_fm, decisions = [], [], [], [], 0
    for r in range(a.runs):
        res = run_formation(sc, cc, 0.0, 0.02, a.seed, r, "condensed", timings=True)
        conv_us += res["step_us"]
        conv_fm.append(res["FM"])
        res = run_asmpc_formation(sc, cc, 0.0, 0.02, a.seed, r, tables=tables, cfg=cfg, controllers=ctls)
        as_us += res["step_us"]
        as_fm.append(res["FM"])
        decisions += res["decisions"]
    cu, au = np.asarray(conv_us, float), np.asarray(as_us, float)
    conv_rate = len(sc.vehicles) / sc.T_s
    as_rate = decisions / (a.runs * sc.duration_s)
    out = {"runs": a.runs, "seed": a.seed, "noise": [0.0, 0.02], "situation": "comms_on"}
    for name, u, rate, fm in (("conventional", cu, conv_rate, conv_fm), ("asmpc", au, as_rate, as_fm)):
        out[name] = {"steps": int(u.size), "step_us_p50": float(np.median(u)), "step_us_p99": float(np.percentile(u, 99)),
                     "steps_per_mission_s": rate, "compute_us_per_mission_s": float(rate * np.median(u)),
                     "FM_mean": float(np.mean(fm))}
    gain = out["conventional"]["step_us_p50"] / out["asmpc"]["step_us_p50"]
    gain_s = out["conventional"]["compute_us_per_mission_s"] / out["asmpc"]["compute_us_per_mission_s"]
    out["per_step_gain_p50"], out["per_mission_s_gain"] = float(gain), float(gain_s)
    out["target_per_step_gain"] = SPEEDUP
    print(f"\nformations: conventional MPC (OSQP) vs AS-MPC, {a.runs} runs each, interleaved, seed {a.seed}")
    print(f"{'':14s} {'steps':>7s} {'p50 µs':>8s} {'p99 µs':>9s} {'steps/s':>8s} {'µs per mission s':>17s} {'FM':>6s}")
    for name in ("conventional", "asmpc"):
        o = out[name]
        print(f"{name:14s} {o['steps']:7d} {o['step_us_p50']:8.0f} {o['step_us_p99']:9.0f} {o['steps_per_mission_s']:8.1f} "
              f"{o['compute_us_per_mission_s']:17.0f} {o['FM_mean']:6.2f}")
    verdict = "meets" if gain >= SPEEDUP else "MISSES"
    print(f"per-step gain at p50: {gain:.2f}x ({verdict} the {SPEEDUP:g}x target); per second of mission: {gain_s:.1f}x")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
