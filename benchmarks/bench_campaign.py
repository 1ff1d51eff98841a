"""make bench: closed-loop quality over seeded mission suites (issue 7's figures).

1. the mixed campaign (examples/campaign_mixed.toml), >= 200 runs, no noise, at the artifact's
   budget and with the budget lifted (decisions independent of machine load);
2. the noisy corridor (examples/campaign_corridor_noise.toml), 3 levels x 50 seeds;
3. obstacle runs of the mixed suite flown again on tables with those obstacles compiled into V
   (``[[value.obstacles]]``): realized time on line / compiled.

Prints the tables and writes build/bench_campaign.json. Targets are from the issue, checked
and reported (met / MISSED), never tuned here.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from asmpc.campaign import load_campaign, make_run, run_campaign, summarize  # noqa: E402

CONFIG = ROOT / "examples" / "unicycle.toml"
MIXED = ROOT / "examples" / "campaign_mixed.toml"
CORRIDOR = ROOT / "examples" / "campaign_corridor_noise.toml"


def _line(name, s):
    tr, cr, mc = s["time_ratio"], s["cost_ratio"], s["min_clearance_m"]
    f = lambda v: "-" if v is None else f"{v:.3f}"   # noqa: E731
    return (f"{name:24s} {s['runs']:5d} {s['reached']:5d} {s['collisions']:4d} {f(mc['min']):>7s} {f(mc['p5']):>7s} "
            f"{f(tr['p50']):>7s} {f(tr['p90']):>7s} {f(tr['max']):>7s} {f(cr['p50']):>7s} {f(cr['p90']):>7s} "
            f"{f(cr['max']):>7s} {s['margin_relaxed_steps']:4d}")


def _table(title, s):
    print(f"\n{title}")
    print(f"{'kind':24s} {'runs':>5s} {'reach':>5s} {'coll':>4s} {'clr min':>7s} {'clr p5':>7s} {'T/D p50':>7s} "
          f"{'p90':>7s} {'max':>7s} {'C/V p50':>7s} {'p90':>7s} {'max':>7s} {'relx':>4s}")
    print(_line("all", s))
    for k, v in s.get("by_kind", {}).items():
        print(_line(k, v))
    us = s["step_us"]
    print(f"step µs p50 {us['p50']:.0f}, p99 {us['p99']:.0f}, p99.9 {us['p999']:.0f}; overruns {s['overruns']}; "
          f"statuses {s['statuses']}")


def compiled_comparison(tables, records, n, workdir):
    """Fly the first ``n`` obstacle runs again on tables with their obstacles compiled into V."""
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    import dataclasses
    camp = load_campaign(MIXED)
    base_text = CONFIG.read_text()
    rows = []
    for r in [r for r in records if r["obstacles"]][:n]:
        sc, _ = make_run(camp, r["seed"], r["index"], 0.5)
        obst = "".join(f"\n[[value.obstacles]]\ncenter = [{o.x!r}, {o.y!r}]\nradius = {o.radius!r}\n" for o in sc.obstacles)
        text = base_text.replace("[cloud]", obst + "\n[cloud]", 1)
        cfg_path = workdir / f"compiled_{r['index']}.toml"
        cfg_path.write_text(text)
        cfg = load_vehicle_config(cfg_path)
        out = workdir / f"compiled_{r['index']}.h5"
        t0 = time.perf_counter()
        build_tables(cfg, out, progress=False)
        build_s = time.perf_counter() - t0
        ctl = Controller(load_tables(out), budget_us=1e7)
        res = run_mission(ctl, cfg.model, cfg.cost, dataclasses.replace(sc, obstacles=()))
        rows.append({"index": r["index"], "online_s": r["sim_time_s"], "compiled_s": res.sim_time_s,
                     "compiled_reached": res.reached, "ratio": r["sim_time_s"] / res.sim_time_s,
                     "compiled_min_clearance_m": res.min_clearance_m, "build_s": build_s})
        print(f"  run {r['index']:4d}: on line {r['sim_time_s']:6.2f} s, compiled {res.sim_time_s:6.2f} s "
              f"(reached {res.reached}, clearance {res.min_clearance_m:.2f} m), ratio {rows[-1]['ratio']:.3f}",
              flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True, help="default tables (build/unicycle.h5)")
    ap.add_argument("--runs", type=int, default=210, help="mixed runs")
    ap.add_argument("--corridor-runs", type=int, default=150, help="corridor runs (3 levels)")
    ap.add_argument("--compiled", type=int, default=16, help="obstacle runs re-flown on compiled tables")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--json", default="build/bench_campaign.json")
    a = ap.parse_args(argv)
    out = {}
    for label, kw in (("mixed, artifact budget", {}), ("mixed, budget lifted", {"budget_us": 1e7})):
        t0 = time.perf_counter()
        rec = run_campaign(CONFIG, a.tables, MIXED, a.seed, a.runs, a.workers, progress=True, controller_kwargs=kw)
        s = summarize(rec, seed=a.seed)
        _table(f"{label}: {a.runs} runs, seed {a.seed} ({time.perf_counter() - t0:.0f} s)", s)
        free = summarize([r for r in rec if not r["obstacles"]])
        obst = summarize([r for r in rec if r["obstacles"]])
        ok = (s["success_rate"] == 1.0, free["time_ratio"]["p50"] <= 1.0, free["time_ratio"]["max"] <= 1.3,
              0.95 <= free["cost_ratio"]["p50"] <= 1.05, free["cost_ratio"]["p90"] <= 1.15,
              obst["collisions"] == 0, (obst["min_clearance_m"]["min"] or 0) >= 0.4)
        names = ("100% reached", "free T/Dubins p50<=1.0", "free T/Dubins max<=1.3", "free C/V p50 in [.95,1.05]",
                 "free C/V p90<=1.15", "obstacles: 0 collisions", "obstacles: clearance>=0.4 m")
        print("  obstacle-free: T/Dubins p50 {:.3f} max {:.3f}; C/V p50 {:.3f} p90 {:.3f}".format(
            free["time_ratio"]["p50"], free["time_ratio"]["max"], free["cost_ratio"]["p50"], free["cost_ratio"]["p90"]))
        print("  targets: " + ", ".join(f"{n} {'met' if o else 'MISSED'}" for n, o in zip(names, ok)))
        for r in rec:
            r["seed"] = a.seed
        out[label] = {"all": s, "obstacle_free": free, "obstacles": obst}
        records = rec
    for label, kw in (("noisy corridor, artifact budget", {}), ("noisy corridor, budget lifted", {"budget_us": 1e7})):
        t0 = time.perf_counter()
        crec = run_campaign(CONFIG, a.tables, CORRIDOR, a.seed, a.corridor_runs, a.workers, progress=True,
                            controller_kwargs=kw)
        cs = summarize(crec, seed=a.seed)
        _table(f"{label}: {a.corridor_runs} runs ({time.perf_counter() - t0:.0f} s)", cs)
        print("  targets: 0 collisions {}, >= 95% reached {}".format(
            "met" if cs["collisions"] == 0 else "MISSED", "met" if cs["reached"] / cs["runs"] >= 0.95 else "MISSED"))
        out[label] = cs
    if a.compiled:
        import tempfile
        print(f"\nobstacle runs re-flown on tables with the obstacles compiled into V ({a.compiled} runs):")
        with tempfile.TemporaryDirectory() as d:
            rows = compiled_comparison(a.tables, records, a.compiled, Path(d))
        ratios = [r["ratio"] for r in rows]
        on = np.median([r["online_s"] for r in rows])
        comp = np.median([r["compiled_s"] for r in rows])
        print(f"  realized time p50: on line {on:.2f} s, compiled {comp:.2f} s -> {on / comp:.3f} "
              f"({'met' if on / comp <= 1.2 else 'MISSED'}: <= 1.2); per-run ratio p50 {np.median(ratios):.3f}, "
              f"max {np.max(ratios):.3f}")
        out["compiled_comparison"] = {"runs": rows, "p50_online_s": float(on), "p50_compiled_s": float(comp),
                                      "ratio_of_p50": float(on / comp)}
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=1, default=float))
    print(f"figures written to {a.json}")


if __name__ == "__main__":
    main()
