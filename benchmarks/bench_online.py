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
    with_obs = []
    for s in states[: repeats // 4]:
        t0 = time.perf_counter()
        ctl.step(s, target, obs)
        with_obs.append(time.perf_counter() - t0)
    return {"step": np.asarray(outer), "step_inner": np.asarray(inner), "step_obstacles": np.asarray(with_obs),
            "step_cold": np.asarray(cold),
            "cloud_points": len(ctl.tables.cloud_cost), "budget_us": ctl.budget_us}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True, help="default tables (build/unicycle.h5)")
    ap.add_argument("--repeats", type=int, default=5000, help="AS-MPC steps timed")
    ap.add_argument("--nmpc-steps", type=int, default=150, help="NMPC closed-loop steps timed")
    ap.add_argument("--json", default="build/bench.json", help="where to write the figures")
    a = ap.parse_args(argv)

    from baselines import run_nmpc, run_osqp
    rows = []
    res = bench_asmpc(a.tables, a.repeats)
    rows.append((f"AS-MPC step ({res['cloud_points']} points)", res["step"]))
    rows.append(("AS-MPC step, 2 obstacles", res["step_obstacles"]))
    rows.append(("AS-MPC step, cold cache", res["step_cold"]))
    for N in (5, 20):
        t, _ = run_osqp(N)
        rows.append((f"OSQP condensed linear MPC, Np={N}", t))
    t, x_end = run_nmpc((0.0, 0.0, 0.0), (10.0, 6.0, np.pi), steps=a.nmpc_steps)
    rows.append(("CasADi+IPOPT NMPC, N=20 @0.1 s", t))
    base = np.median(res["step"])
    print(f"\nonline step timings on {platform.node()} ({platform.processor() or platform.machine()}), "
          f"python {platform.python_version()}")
    print(f"{'controller':42s} {'n':>6s} {'p50 µs':>10s} {'p99 µs':>10s} {'max µs':>10s} {'p50 / AS-MPC':>13s}")
    out = {}
    for name, t in rows:
        r = np.median(t) / base
        print(f"{name:42s} {len(t):6d} {pct(t, 50):10.1f} {pct(t, 99):10.1f} {1e6 * np.max(t):10.1f} {r:12.1f}x")
        out[name] = {"n": len(t), "p50_us": pct(t, 50), "p99_us": pct(t, 99), "max_us": float(1e6 * np.max(t)),
                     "ratio_p50": float(r)}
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
