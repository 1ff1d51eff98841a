"""The depth channel: its step time and a seeded suite of depth changes (issue 12; docs/depth.md).

    python benchmarks/bench_depth.py --tables build/lauv_depth.h5 [--runs 200] [--missions 100] [--seed 0] [--json]

1. Step time: DepthController.step at random states and targets (--repeats), median and p99
   of wall time and of this thread's CPU time (a loaded host preempts; the CPU time is the
   step's own work), beside the horizontal Controller.step of the same artifact in the same run.
2. Suite: --runs depth changes on the vertical-plane plant alone, coupled to a surge speed drawn
   per run (0.9-1.8 m/s: the planner assumes U0 = 1.5), start depth 3-40 m, a change of 5-20 m
   up or down (inside the band), initial pitch / pitch rate drawn inside the slice grid, depth
   sensor noise 2 cm. Per run: settling time into ±0.5 m, the largest error after settling, the
   largest error from 10 s after settling, the largest |θ| against the limit, samples outside
   the depth band. Reported as p50 / p90 / max, with the runs that did not hold the band listed.
3. Missions: --missions random transits of the LAUV with depth changes on the coupled plant
   (horizontal controller + depth channel), see :func:`missions`.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from asmpc.config import DepthMissionConfig                      # noqa: E402
from asmpc.online import Controller, DepthController, load_tables  # noqa: E402
from asmpc.online.clock import work_ns                           # noqa: E402
from asmpc.sim.depth_loop import DepthLoop                       # noqa: E402


def step_times(tables, repeats: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    dc = DepthController(tables)
    ch = tables.channels["depth"]
    lo, hi = ch.cloud.slice_lower, ch.cloud.slice_upper
    states = [np.array([rng.uniform(2, 45), *rng.uniform(lo, hi)]) for _ in range(repeats)]
    targets = rng.uniform(2, 45, repeats)
    wall, cpu = [], []
    for s, z in zip(states, targets):
        c0, t0 = work_ns(), time.perf_counter_ns()
        dc.step(s, float(z))
        wall.append((time.perf_counter_ns() - t0) / 1e3)
        cpu.append((work_ns() - c0) / 1e3)
    hc = Controller(tables)
    hw = []
    for _ in range(repeats):
        x = np.array([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-3, 3), rng.uniform(0.9, 1.8),
                      rng.uniform(-0.3, 0.3)])
        t0 = time.perf_counter_ns()
        hc.step(x, (0.0, 0.0, 0.0))
        hw.append((time.perf_counter_ns() - t0) / 1e3)
    q = lambda a, p: float(np.percentile(a, p))      # noqa: E731
    return {"repeats": repeats, "depth_wall_us": {"p50": q(wall, 50), "p99": q(wall, 99), "p99.9": q(wall, 99.9)},
            "depth_cpu_us": {"p50": q(cpu, 50), "p99": q(cpu, 99), "p99.9": q(cpu, 99.9)},
            "horizontal_wall_us": {"p50": q(hw, 50), "p99": q(hw, 99)}, "budget_us": ch.budget_us}


def suite(tables, runs: int, seed: int, dt: float = 0.05, kind: str = "interior") -> dict:
    """``kind`` "interior": initial |θ| <= 0.25 rad, |q| <= 0.05 rad/s (well inside the pitch limit);
    "edge": |θ| within 0.05 rad of the limit and q pitching further out (0-0.1 rad/s): starts from
    which keeping the limit may be impossible (adversarial; reported apart)."""
    ch = tables.channels["depth"]
    lo_b, hi_b = ch.limits["depth_min_m"], ch.limits["depth_max_m"]
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(runs):
        z0 = rng.uniform(3.0, 40.0)
        for _ in range(100):
            dz = rng.uniform(5.0, 20.0) * rng.choice([-1.0, 1.0])
            if lo_b + 1.0 <= z0 + dz <= hi_b - 1.0:
                break
        w0 = rng.uniform(ch.cloud.slice_lower[1], ch.cloud.slice_upper[1])
        if kind == "interior":
            th0, q0 = rng.uniform(-0.25, 0.25), rng.uniform(-0.05, 0.05)
        else:
            sg = rng.choice([-1.0, 1.0])
            th0, q0 = sg * rng.uniform(ch.limits["pitch_max_rad"] - 0.05, ch.limits["pitch_max_rad"]), \
                sg * rng.uniform(0.0, 0.1)
        speed = rng.uniform(0.9, 1.8)
        m = DepthMissionConfig((z0, th0, w0, q0), 0.5, (0.02, 0.002, 0.002, 0.002))
        loop = DepthLoop(DepthController(tables), m, [z0 + dz], seed=seed * 100_000 + i)
        loop.begin()
        T = 40.0 + 3.0 * abs(dz)
        times = [0.0]
        for _ in range(int(round(T / dt))):
            loop.advance(dt, 0, speed)
            times.append(loop.t)
        s = loop.summary(times)
        g = s["targets"][0]
        rows.append({"run": i, "z0": z0, "dz": dz, "speed": speed, "settle_s": g["settle_s"],
                     "max_error_after_settling_m": g["max_error_after_settling_m"],
                     "max_error_late_m": g["max_error_late_m"], "final_error_m": g["final_error_m"],
                     "max_abs_pitch_rad": s["max_abs_pitch_rad"], "pitch_exceeded": s["pitch_limit_exceeded_samples"],
                     "outside_band": s["outside_depth_band_samples"], "held": s["held"],
                     "fallbacks": s["steps"] - s["statuses"].get("ok", 0) - s["statuses"].get("budget_exceeded", 0)})

    def pct(key):
        v = np.array([r[key] for r in rows if r[key] is not None], float)
        return {"p50": float(np.percentile(v, 50)), "p90": float(np.percentile(v, 90)), "max": float(v.max()),
                "n": int(len(v))} if len(v) else None
    return {"kind": kind, "runs": runs, "seed": seed, "held": int(sum(r["held"] for r in rows)),
            "never_settled": [r["run"] for r in rows if r["settle_s"] is None],
            "not_held": [r["run"] for r in rows if not r["held"]],
            "settle_s": pct("settle_s"), "settle_s_per_m": {"p50": float(np.median([r["settle_s"] / abs(r["dz"])
                                                                                      for r in rows if r["settle_s"]]))},
            "max_error_after_settling_m": pct("max_error_after_settling_m"),
            "max_error_late_m": pct("max_error_late_m"), "final_error_m": pct("final_error_m"),
            "max_abs_pitch_rad": pct("max_abs_pitch_rad"), "pitch_max_rad": ch.limits["pitch_max_rad"],
            "pitch_exceeded": [r["run"] for r in rows if r["pitch_exceeded"] > 0],
            "pitch_exceeded_runs": int(sum(r["pitch_exceeded"] > 0 for r in rows)),
            "outside_band_runs": int(sum(r["outside_band"] > 0 for r in rows)),
            "fallback_decisions": int(sum(r["fallbacks"] for r in rows))}


def missions(tables, config: str, n: int, seed: int) -> dict:
    """``n`` random transits of 2-4 legs (60-160 m each, any direction) on the coupled plant:
    each waypoint's depth moves up to ±20 m from the previous one within 2-48 m, the start depth is
    drawn apart (3-45 m), position and depth sensor noise. Reached, held, settling, limits."""
    from asmpc.config import load_scenario_config, load_vehicle_config
    from asmpc.sim.engine import run_mission
    cfg = load_vehicle_config(config)
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        z = rng.uniform(2, 45)
        wps, px, py = [], 0.0, 0.0
        for _ in range(int(rng.integers(2, 5))):
            ang, L = rng.uniform(-np.pi, np.pi), rng.uniform(60, 160)
            px, py = px + L * np.cos(ang), py + L * np.sin(ang)
            z = float(np.clip(z + rng.uniform(-20, 20), 2, 48))
            wps.append(f"[[mission.waypoints]]\nx = {px:.2f}\ny = {py:.2f}\ndepth_m = {z:.2f}\n")
        z0 = rng.uniform(3, 45)
        text = (f"[mission]\nstart = [0.0, 0.0, {rng.uniform(-3, 3):.3f}, 1.2, 0.0]\ntime_limit_s = 900.0\n"
                f"sim_dt_s = 0.05\nposition_tolerance_m = 3.0\n" + "".join(wps) +
                f"[depth]\nstart = [{z0:.2f}, 0.0, 0.0, 0.0]\nsensor_std = [0.02, 0.002, 0.002, 0.002]\n"
                f"[noise]\nseed = {i}\nsensor_std = [0.1, 0.1, 0.01, 0.01, 0.005]\n")
        sc = load_scenario_config(f"<missions {seed}/{i}>", 5, text=text, model=cfg.model)
        r = run_mission(Controller(tables), cfg.model, cfg.cost, sc)
        d = r.depth
        rows.append({"reached": r.reached, "held": d["held"], "targets": d["targets"],
                     "pitch": d["max_abs_pitch_rad"], "over": d["pitch_limit_exceeded_samples"],
                     "band": d["outside_depth_band_samples"],
                     "fallbacks": d["steps"] - d["statuses"].get("ok", 0) - d["statuses"].get("budget_exceeded", 0)})
    legs = [g for r in rows for g in r["targets"]]
    unsettled = [g for g in legs if g["settle_s"] is None]
    late = [g["max_error_late_m"] for g in legs if g["max_error_late_m"] is not None]
    st = [g["settle_s"] for g in legs if g["settle_s"] is not None]
    q = lambda v: {"p50": float(np.percentile(v, 50)), "p90": float(np.percentile(v, 90)),   # noqa: E731
                   "max": float(np.max(v))} if len(v) else None
    return {"missions": n, "seed": seed, "reached": int(sum(r["reached"] for r in rows)),
            "held": int(sum(r["held"] for r in rows)), "legs": len(legs), "unsettled_legs": len(unsettled),
            "unsettled_changes_m": [round(abs(g["target_m"] - g["from_m"]), 1) for g in unsettled],
            "unsettled_leg_s": [round(g["duration_s"], 1) for g in unsettled],
            "settle_s": q(st), "max_error_late_m": q(late), "max_abs_pitch_rad": max(r["pitch"] for r in rows),
            "pitch_exceeded_samples": int(sum(r["over"] for r in rows)),
            "outside_band_samples": int(sum(r["band"] for r in rows)),
            "fallback_decisions": int(sum(r["fallbacks"] for r in rows))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", default="build/lauv_depth.h5", help="an artifact with a depth channel")
    ap.add_argument("--repeats", type=int, default=2000, help="step-time samples (default 2000)")
    ap.add_argument("--runs", type=int, default=200, help="depth changes in the suite (default 200)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--missions", type=int, default=100, help="random coupled transits (default 100; 0: none)")
    ap.add_argument("--config", default="examples/lauv_depth.toml", help="the vehicle config of --tables")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    t = load_tables(a.tables)
    out = {"step": step_times(t, a.repeats, a.seed), "suite": suite(t, a.runs, a.seed),
           "edge": suite(t, max(1, a.runs // 4), a.seed, kind="edge")}
    if a.missions > 0:
        out["missions"] = missions(t, a.config, a.missions, a.seed)
    if a.json:
        print(json.dumps(out, indent=1))
        return
    st = out["step"]
    print(f"depth step ({st['repeats']} repeats): wall µs p50 {st['depth_wall_us']['p50']:.0f} p99 "
          f"{st['depth_wall_us']['p99']:.0f} p99.9 {st['depth_wall_us']['p99.9']:.0f}; CPU µs p50 "
          f"{st['depth_cpu_us']['p50']:.0f} p99 {st['depth_cpu_us']['p99']:.0f} (budget {st['budget_us']:.0f}); "
          f"horizontal step same run p50 {st['horizontal_wall_us']['p50']:.0f} p99 {st['horizontal_wall_us']['p99']:.0f}")
    f = lambda d, k=".2f": "-" if d is None else f"p50 {d['p50']:{k}} p90 {d['p90']:{k}} max {d['max']:{k}}"  # noqa: E731
    for su in (out["suite"], out["edge"]):
        print(f"suite '{su['kind']}': {su['runs']} depth changes (seed {su['seed']}): held ±0.5 m in "
              f"{su['held']}/{su['runs']}; not held {su['not_held'][:20]}")
        print(f"  settle s {f(su['settle_s'], '.1f')}; error after settling m {f(su['max_error_after_settling_m'])}; "
              f"from 10 s after m {f(su['max_error_late_m'])}")
        print(f"  max |pitch| rad {f(su['max_abs_pitch_rad'], '.3f')} (limit {su['pitch_max_rad']:.3f}); runs over "
              f"the pitch limit {su['pitch_exceeded_runs']} {su['pitch_exceeded'][:20]}, outside the depth band "
              f"{su['outside_band_runs']}; fallback decisions {su['fallback_decisions']}")
    m = out.get("missions")
    if m:
        print(f"missions {m['missions']} coupled transits (seed {m['seed']}): reached {m['reached']}, depth held "
              f"{m['held']}; {m['unsettled_legs']}/{m['legs']} legs ended before settling (changes m "
              f"{m['unsettled_changes_m']}, leg s {m['unsettled_leg_s']})")
        print(f"  settle s {f(m['settle_s'], '.1f')}; error from 10 s after settling m {f(m['max_error_late_m'])}; "
              f"max |pitch| {m['max_abs_pitch_rad']:.3f}; samples over the pitch limit {m['pitch_exceeded_samples']}, "
              f"outside the band {m['outside_band_samples']}; fallback decisions {m['fallback_decisions']}")


if __name__ == "__main__":
    main()
