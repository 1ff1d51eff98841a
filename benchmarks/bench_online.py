"""make bench: the AS-MPC online step against OSQP linear MPC and CasADi/IPOPT NMPC.

All numbers come from this run on this machine; medians and p99 over repeated steps.
Writes build/bench.json as well as printing the table.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def pct(a, q):
    return float(np.percentile(np.asarray(a) * 1e6, q))


def bench_asmpc(tables_path, repeats):
    from asmpc.online import Controller, load_tables
    ctl = Controller(load_tables(tables_path))
    rng = np.random.default_rng(0)
    target = np.array([10.0, 6.0, np.pi])
    # states spread over the mission area, all inside the table
    states = np.column_stack([rng.uniform(-1, 11, repeats), rng.uniform(-1, 7, repeats),
                              rng.uniform(-np.pi, np.pi, repeats)])
    for s in states[:200]:
        ctl.step(s, target)
    inner, outer = [], []
    for s in states:
        t0 = time.perf_counter()
        d = ctl.step(s, target)
        outer.append(time.perf_counter() - t0)
        inner.append(d.elapsed_us * 1e-6)
    # cold cache, as on board where other work runs between two steps 2 s apart: sweep a
    # 64 MB buffer before each timed step
    junk = np.ones(8 << 20)
    cold = []
    for s in states[: repeats // 10]:
        junk += 1.0
        t0 = time.perf_counter()
        ctl.step(s, target)
        cold.append(time.perf_counter() - t0)
    obs = [(5.0, 3.0, 1.0), (8.0, 5.0, 0.5)]
    out = {"step": np.asarray(outer), "step_inner": np.asarray(inner), "step_cold": np.asarray(cold),
           "cloud_points": len(ctl.tables.cloud_cost), "budget_us": ctl.budget_us, "statuses": {}}

    def timed(name, sts, obstacles, n):
        ts, counts, ok_past = [], {}, 0
        for s in sts[:n]:
            t0 = time.perf_counter()
            d = ctl.step(s, target, obstacles)
            ts.append(time.perf_counter() - t0)
            counts[d.status.value] = counts.get(d.status.value, 0) + 1
            ok_past += int(d.status.value == "ok" and d.elapsed_us > ctl.budget_us)
        out[name] = np.asarray(ts)
        out["statuses"][name] = {**counts, "ok_past_budget": ok_past}

    free = [s for s in states if min(np.hypot(s[0] - o[0], s[1] - o[1]) - o[2] for o in obs) > 0.6]
    timed("step_obstacles", free, obs, repeats // 4)
    # near the target: paths that enter it part-way are scored (issue 7)
    near = np.column_stack([target[0] + rng.uniform(-2, 2, repeats), target[1] + rng.uniform(-2, 2, repeats),
                            target[2] + rng.uniform(-1, 1, repeats)])
    timed("step_near_target", near, None, repeats // 4)
    # 20 obstacles scattered over the mission area, and 10,000 (as an array and as a list)
    o20 = np.column_stack([rng.uniform(-1, 11, 60), rng.uniform(-1, 7, 60), rng.uniform(0.2, 0.6, 60)])
    o20 = o20[np.hypot(o20[:, 0] - target[0], o20[:, 1] - target[1]) > o20[:, 2] + 0.8][:20]
    clear20 = [s for s in states if (np.hypot(o20[:, 0] - s[0], o20[:, 1] - s[1]) - o20[:, 2]).min() > 0.6]
    timed("step_20_obstacles", clear20, o20, repeats // 4)
    o10k = np.column_stack([rng.uniform(-40, 50, 10000), rng.uniform(-40, 50, 10000), rng.uniform(0.02, 0.1, 10000)])
    clear10k = [s for s in states[:400] if (np.hypot(o10k[:, 0] - s[0], o10k[:, 1] - s[1]) - o10k[:, 2]).min() > 0.2]
    timed("step_10k_obstacles_array", clear10k, o10k, 200)
    timed("step_10k_obstacles_list", clear10k, [tuple(o) for o in o10k.tolist()], 100)
    return out


def random_states(tb, R, repeats, rng):
    """(repeats, n) full states: positions in [-R, R]² [m], any heading, body velocities over
    the cloud's slice grid (the same rows for any model)."""
    c = tb.clouds[tb.cloud_name]
    pose_axes, vel_axes = tb.symmetry["pose_axes"], tb.symmetry["velocity_axes"]
    states = np.zeros((repeats, len(tb.state_names)))
    states[:, pose_axes[0]] = rng.uniform(-R, R, repeats)
    states[:, pose_axes[1]] = rng.uniform(-R, R, repeats)
    states[:, pose_axes[2]] = rng.uniform(-np.pi, np.pi, repeats)
    for j, a in enumerate(vel_axes):
        states[:, a] = rng.uniform(c.slice_lower[j], c.slice_upper[j], repeats)
    return states


def bench_auv(tables_path, repeats):
    """The step of a dynamic AUV (sliced clouds): random full states over the table's range,
    velocities over the slice grid, a random current of up to 0.3 m/s, no obstacles."""
    import os
    from asmpc.online import Controller, load_tables
    tb = load_tables(tables_path)
    ctl = Controller(tb)
    c = tb.clouds[tb.cloud_name]
    rng = np.random.default_rng(1)
    states = random_states(tb, 0.8 * ctl.position_range_m, repeats, rng)
    ang = rng.uniform(-np.pi, np.pi, repeats)
    spd = rng.uniform(0.0, 0.3, repeats)
    currents = [(float(v * np.cos(a)), float(v * np.sin(a))) for v, a in zip(spd, ang)]
    sts = [tuple(float(x) for x in s) for s in states]
    target = (0.0, 0.0, 0.0)
    for s, cur in zip(sts[:200], currents):
        ctl.step(s, target, current=cur)
    ts, counts = [], {}
    for s, cur in zip(sts, currents):
        t0 = time.perf_counter()
        d = ctl.step(s, target, current=cur)
        ts.append(time.perf_counter() - t0)
        counts[d.status.value] = counts.get(d.status.value, 0) + 1
    b = tb.attrs.get("/build", {})
    return {"step": np.asarray(ts), "statuses": counts, "model": tb.model_name, "slices": c.points.shape[0],
            "points": c.points.shape[1], "selection": c.selection,
            "value_axes": [tb.state_names[a] for a in tb.values[tb.value_name].state_axes],
            "table_mb": os.path.getsize(tables_path) / 1e6, "build_s": float(b.get("seconds", float("nan")))}


def bench_ras(tables_path, repeats):
    """RAS-MPC (issue 10): the step in mode "ras" (drift observer on, γ "auto" when the tables
    hold margins) and the corrections inside Δ (through the intermediate clouds when the
    tables hold them, else the Δ cloud's path samples), on random states like the AS rows;
    every step is preceded by a correction pair, as in the closed loop."""
    from asmpc.online import Controller, load_tables
    tb = load_tables(tables_path)
    has_margin = getattr(tb.clouds[tb.cloud_name], "margin", None) is not None
    S1 = tb.clouds[tb.cloud_name].paths.shape[2] - 1
    ng = max(d for d in (1, 2, 3) if S1 % d == 0)          # 3, or the largest that divides the samples
    ctl = Controller(tb, mode="ras", n_gamma=ng, gamma_m="auto" if has_margin else 0.0)
    vel_axes = tb.symmetry["velocity_axes"]
    states = random_states(tb, 0.8 * ctl.position_range_m if vel_axes else 5.0, repeats, np.random.default_rng(2))
    sts = [tuple(float(x) for x in s) for s in states]
    target = (0.0, 0.0, 0.0) if vel_axes else (6.0, 4.0, np.pi)
    D = tb.delta_s
    steps, corr = [], []
    for k, s in enumerate(sts):
        t0 = time.perf_counter()
        d = ctl.step(s, target)
        t1 = time.perf_counter()
        plan = ctl.last_plan
        if k >= 200:
            steps.append(t1 - t0)
        if plan is None:
            continue
        for left in [j * D / ng for j in range(ng - 1, 0, -1)]:
            s2 = tuple(float(x) for x in d.predicted_state)
            t0 = time.perf_counter()
            d = ctl.correct(s2, plan, left)
            if k >= 200:
                corr.append(time.perf_counter() - t0)
    return {"step": np.asarray(steps), "correct": np.asarray(corr), "model": tb.model_name,
            "gamma": "auto" if has_margin else 0.0, "intermediate": ctl._inter is not None, "n_gamma": ng}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True, help="default tables (build/unicycle.h5)")
    ap.add_argument("--repeats", type=int, default=5000, help="AS-MPC steps timed")
    ap.add_argument("--nmpc-steps", type=int, default=150, help="NMPC closed-loop steps timed")
    ap.add_argument("--json", default="build/bench.json", help="where to write the figures")
    ap.add_argument("--auv", nargs="*", default=[], help="AUV tables (build/lauv.h5 build/remus100.h5): step rows")
    a = ap.parse_args(argv)

    from baselines import run_nmpc, run_osqp
    rows = []
    res = bench_asmpc(a.tables, a.repeats)
    rows.append((f"AS-MPC step ({res['cloud_points']} points)", res["step"]))
    rows.append(("AS-MPC step, 2 obstacles", res["step_obstacles"]))
    rows.append(("AS-MPC step, near the target (entry)", res["step_near_target"]))
    rows.append(("AS-MPC step, 20 obstacles", res["step_20_obstacles"]))
    rows.append(("AS-MPC step, 10,000 obstacles (array)", res["step_10k_obstacles_array"]))
    rows.append(("AS-MPC step, 10,000 obstacles (list)", res["step_10k_obstacles_list"]))
    rows.append(("AS-MPC step, cold cache", res["step_cold"]))
    auv = []
    for path in a.auv:
        r = bench_auv(path, a.repeats)
        auv.append(r)
        rows.append((f"AUV {r['model']} step ({r['slices']}x{r['points']}, current)", r["step"]))
    ras = [bench_ras(a.tables, a.repeats)] + [bench_ras(p, a.repeats) for p in a.auv]
    for r in ras:
        how = "A_f ∩ A_b" if r["intermediate"] else "path samples"
        rows.append((f"RAS-MPC {r['model']} step (γ {r['gamma']}, observer)", r["step"]))
        rows.append((f"RAS-MPC {r['model']} correction ({how})", r["correct"]))
    for N in (5, 20):
        t, _ = run_osqp(N)
        rows.append((f"OSQP condensed linear MPC, Np={N}", t))
    t, x_end = run_nmpc((0.0, 0.0, 0.0), (10.0, 6.0, np.pi), steps=a.nmpc_steps)
    rows.append(("CasADi+IPOPT NMPC, N=20 @0.1 s", t))
    base = np.median(res["step"])
    print(f"\nonline step timings on {platform.node()} ({platform.processor() or platform.machine()}), "
          f"python {platform.python_version()}")
    print(f"{'controller':42s} {'n':>6s} {'p50 µs':>10s} {'p99 µs':>10s} {'p99.9 µs':>10s} {'max µs':>10s} "
          f"{'p50 / AS-MPC':>13s}")
    out = {}
    for name, t in rows:
        r = np.median(t) / base
        print(f"{name:42s} {len(t):6d} {pct(t, 50):10.1f} {pct(t, 99):10.1f} {pct(t, 99.9):10.1f} "
              f"{1e6 * np.max(t):10.1f} {r:12.1f}x")
        out[name] = {"n": len(t), "p50_us": pct(t, 50), "p99_us": pct(t, 99), "p999_us": pct(t, 99.9),
                     "max_us": float(1e6 * np.max(t)), "ratio_p50": float(r)}
    print(f"\nstatuses of the obstacle rows (budget {res['budget_us']:.0f} µs; 'ok_past_budget' must be 0):")
    for name, counts in res["statuses"].items():
        print(f"  {name:28s} {counts}")
    out["statuses"] = res["statuses"]
    if auv:
        print("\nAUV tables (targets: step p50 <= 60 µs on the issue's 2-core reference; table <= 64 MB; "
              "build <= 2 min):")
        for r in auv:
            p50 = pct(r["step"], 50)
            print(f"  {r['model']:10s} {r['slices']} slices x {r['points']} points ({r['selection']}), V over "
                  f"{'/'.join(r['value_axes'])}: step p50 {p50:.1f} µs ({p50 / pct(res['step'], 50):.2f}x the "
                  f"unicycle's in this run), p99 {pct(r['step'], 99):.1f}, p99.9 {pct(r['step'], 99.9):.1f}; "
                  f"table {r['table_mb']:.1f} MB ({'met' if r['table_mb'] <= 64 else 'MISSED'}); build "
                  f"{r['build_s']:.1f} s ({'met' if r['build_s'] <= 120 else 'MISSED'}); statuses {r['statuses']}")
        out["auv"] = [{k: v for k, v in r.items() if k != "step"} | {"p50_us": pct(r["step"], 50),
                      "p99_us": pct(r["step"], 99), "p999_us": pct(r["step"], 99.9)} for r in auv]
    b = res["budget_us"]
    print(f"budget targets: p99.9 with 20 obstacles <= {b:.0f} µs "
          f"({'met' if pct(res['step_20_obstacles'], 99.9) <= b else 'MISSED'}); 10,000 obstacles max <= 1.5 x budget: "
          f"array {'met' if 1e6 * res['step_10k_obstacles_array'].max() <= 1.5 * b else 'MISSED'}, "
          f"list {'met' if 1e6 * res['step_10k_obstacles_list'].max() <= 1.5 * b else 'MISSED'}")
    nm = out[rows[-1][0]]
    delta = 2.0
    per_s = (nm["p50_us"] / 0.1) / (out[rows[0][0]]["p50_us"] / delta)
    print(f"\nper second of controlled time (AS-MPC decides every Δ = {delta} s, the NMPC every 0.1 s): "
          f"NMPC needs {per_s:.0f}x the compute of AS-MPC")
    out["per_controlled_second_ratio_nmpc"] = per_s
    print(f"AS-MPC targets: p50 <= 150 µs ({'met' if pct(res['step'], 50) <= 150 else 'MISSED'}), "
          f"p99 <= 400 µs ({'met' if pct(res['step'], 99) <= 400 else 'MISSED'}), "
          f">= 100x faster than NMPC ({'met' if out[rows[-1][0]]['ratio_p50'] >= 100 else 'MISSED'}); "
          f"NMPC closed loop ended {np.hypot(x_end[0] - 10, x_end[1] - 6):.2f} m from the target")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"online": out}, indent=2))
    print(f"figures written to {a.json}")


if __name__ == "__main__":
    main()
