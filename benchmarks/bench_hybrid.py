"""make bench: the decision time with the range sensor and the hybrid automata active (issue 11).

Flies the thesis scenarios (examples/fig6_12_a..f, fig6_10_a, no_passage) with the default
tables, each from ``--seeds`` sensor seeds and slightly moved starts, and reports per decision:
the controller's step (with the sensed circles and chains), the automata and the crossover
choice, the sweep processing (contours, circles, crossover candidates) of the sweeps taken at
the decision's instant, and their sum: the time a single-threaded onboard loop would spend on
that decision. Medians, p99, p99.9 and max, against the tables' budget.

Each run is flown a second time with the sweeps processed in their own process
(``[sensor] sweeps = "process"``: :class:`asmpc.onboard.sweeps.SweepProcess`, as on a vehicle):
the control side then spends per decision the automata and the step, which gets what is left of
the budget; a sweep's result is adopted (received, unpickled) and its contours prepared on the
controller (``Controller.prepare_contours``) when it arrives, between ticks (on arrival: reported
per sweep, not per decision). The simulation waits for each sweep's result before flying on, so
both flights are the same mission (the same final modes are checked); the wait is not
control-side time. The controller is warmed up first (``Controller.warm_up``), as an onboard
process does before its loop. ``--realtime PRIO`` runs the bench at SCHED_FIFO (the
onboard setting), so preemption by other jobs on the host does not count as step time.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["fig6_12_a", "fig6_12_b", "fig6_12_c", "fig6_12_d", "fig6_12_e", "fig6_12_f", "fig6_10_a", "no_passage"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True, help="the unicycle tables to fly (e.g. build/unicycle.h5)")
    ap.add_argument("--config", default=str(ROOT / "examples" / "unicycle.toml"))
    ap.add_argument("--seeds", type=int, default=12, help="runs per scenario (sensor seed, start offset)")
    ap.add_argument("--json", default="build/bench_hybrid.json")
    ap.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                    help="run at SCHED_FIFO priority PRIO (1-99; needs the right to; 0: ordinary scheduling)")
    a = ap.parse_args(argv)
    from asmpc.config import ConfigError, load_scenario_config, load_vehicle_config
    from asmpc.online import Controller, load_tables
    from asmpc.onboard import set_realtime
    from asmpc.sim import run_mission
    if a.seeds < 1:
        ap.error(f"--seeds {a.seeds}: expected at least 1")
    if not 0 <= a.realtime <= 99:
        ap.error(f"--realtime {a.realtime}: expected 0 (ordinary scheduling) or a priority in 1..99")
    out_json = Path(a.json)
    try:                                   # checked before the runs, not after them
        out_json.parent.mkdir(parents=True, exist_ok=True)
        with open(out_json, "a"):          # a directory, a read-only place: refused now
            pass
    except OSError as e:
        ap.error(f"--json {a.json}: {e}")
    try:
        cfg = load_vehicle_config(a.config)
    except (ConfigError, OSError) as e:
        ap.error(f"--config {a.config}: {e}")
    try:
        tb = load_tables(a.tables)
    except Exception as e:                 # ArtifactError: missing, not sealed, not HDF5, ...
        ap.error(f"--tables {a.tables}: {e}")
    if tb.model_name != cfg.model.name:
        ap.error(f"--tables {a.tables} were built for the {tb.model_name} model, but --config {a.config} "
                 f"is the {cfg.model.name} model: give tables built from that config")
    if a.realtime:
        try:
            set_realtime(a.realtime)
        except (OSError, ValueError) as e:
            ap.error(f"--realtime {a.realtime}: {e}")
    ctl = Controller(tb)
    ctl.warm_up()          # as an onboard process does before its loop: the step's cut times measured
    # and as it does with Python's cyclic garbage collector: off in the loop, run between
    # missions (a collection inside a step took 350-370 µs here); reference counting frees the rest
    gc.collect()
    gc.freeze()
    gc.disable()
    step, auto, sweep, total, modes = [], [], [], [], {}
    ctl_total, adopt_all, arrival_all, child_us, split_modes, worst = [], [], [], [], {}, []
    rng = np.random.default_rng(0)
    for name in SCENARIOS:
        base = load_scenario_config(ROOT / "examples" / f"{name}.toml")
        for k in range(a.seeds):
            sc = dataclasses.replace(base, start=(0.0, float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1))),
                                     sensor={**base.sensor, "seed": 100 + k})
            gc.collect()
            res = run_mission(ctl, cfg.model, cfg.cost, sc)
            hy = res.hybrid
            modes[hy["final_mode"]] = modes.get(hy["final_mode"], 0) + 1
            s = np.asarray(res.step_us, float)
            h = np.asarray(hy["_decision_hybrid_us"], float)
            w = np.asarray(hy["_decision_sweep_us"], float)
            n = min(len(s), len(h), len(w))
            step.extend(s[:n]), auto.extend(h[:n]), sweep.extend(hy["_sweep_us"]), total.extend(s[:n] + h[:n] + w[:n])
            # the same run, the sweeps in their own process ([sensor] sweeps = "process")
            sc2 = dataclasses.replace(sc, sensor={**sc.sensor, "sweeps": "process"})
            gc.collect()
            res2 = run_mission(ctl, cfg.model, cfg.cost, sc2)
            hy2 = res2.hybrid
            split_modes[hy2["final_mode"]] = split_modes.get(hy2["final_mode"], 0) + 1
            s2 = np.asarray(res2.step_us, float)
            pre = np.asarray(hy2["_pre_step_us"], float)
            n2 = min(len(s2), len(pre))
            ctl_total.extend(s2[:n2] + pre[:n2])
            worst.extend((float(s2[i] + pre[i]), float(pre[i]), float(s2[i]), name, k, float(res2.records[i].t))
                         for i in range(n2))
            worst.sort(reverse=True)
            del worst[3:]
            adopt_all.extend(hy2["_adopt_us"])
            arrival_all.extend(hy2["_arrival_us"])
            child_us.extend(hy2["_sweep_us"])
    budget = float(ctl.budget_us)
    out = {"budget_us": budget, "final_modes": modes, "final_modes_split": split_modes,
           "runs": len(SCENARIOS) * a.seeds, "realtime_priority": a.realtime}
    print(f"\nhybrid architecture, {out['runs']} runs of {len(SCENARIOS)} scenarios; final modes {modes}")
    print(f"{'per decision':46s} {'n':>6s} {'p50 µs':>9s} {'p99 µs':>9s} {'p99.9 µs':>9s} {'max µs':>9s}")
    for label, v in (("controller step (sensed circles + chains)", step), ("automata + crossover choice", auto),
                     ("sweep processing (per sweep)", sweep),
                     ("decision total: step + automata + sweep at t", total),
                     ("sweeps in their own process: sweep (child)", child_us),
                     ("  on arrival: adopting a sweep's snapshot", adopt_all),
                     ("  on arrival: adoption + contours prepared", arrival_all),
                     ("  control side per decision: step + automata", ctl_total)):
        v = np.asarray(v, float)
        row = {"n": int(v.size), "p50_us": float(np.percentile(v, 50)), "p99_us": float(np.percentile(v, 99)),
               "p999_us": float(np.percentile(v, 99.9)), "max_us": float(v.max())}
        out[label] = row
        print(f"{label:46s} {row['n']:6d} {row['p50_us']:9.1f} {row['p99_us']:9.1f} {row['p999_us']:9.1f} "
              f"{row['max_us']:9.1f}")
    tot = out["decision total: step + automata + sweep at t"]["p999_us"]
    print(f"budget target, one thread: decision total p99.9 <= {budget:.0f} µs: {'met' if tot <= budget else 'MISSED'} "
          f"({tot:.0f} µs)")
    tot2 = out["  control side per decision: step + automata"]["p999_us"]
    print(f"budget target, sweeps in their own process: control side p99.9 <= {budget:.0f} µs: "
          f"{'met' if tot2 <= budget else 'MISSED'} ({tot2:.0f} µs); same final modes: {split_modes == modes}")
    over = int((np.asarray(ctl_total, float) > budget).sum())
    out["control_side_over_budget"] = {"decisions": over, "of": len(ctl_total)}
    print(f"control side over the budget: {over} of {len(ctl_total)} decisions (the step's own minimum — the "
          f"nearest obstacles masked, one chunk of points — runs past a deadline already spent)")
    for tot, pre, st, name, k, t in worst:
        print(f"  slowest: {tot:.0f} µs = automata {pre:.0f} + step {st:.0f} ({name}, seed {k}, t = {t:.2f} s)")
    out["slowest_decisions"] = [{"total_us": w[0], "automata_us": w[1], "step_us": w[2], "scenario": w[3],
                                 "seed": w[4], "t_s": w[5]} for w in worst]
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    sys.exit(main())
