"""make bench (offline part): value-function compiler speed, hj_reachability in the same
run, float32 vs float64, and the peak memory of 3-D, 4-D and 5-D grids."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def our_brt(points, horizon_s, dtype="float64", levels=9):
    """Time to reach {|p| <= 1} for a Dubins car (speed 1, |u| <= 1) over horizon_s: the
    same problem hj_reachability solves below, as K = T/h value-iteration sweeps."""
    import asmpc.offline  # noqa: F401
    from asmpc.config import TargetConfig
    from asmpc.models import QuadraticRunningCost, Unicycle
    from asmpc.numerics import GridSpec
    from asmpc.offline.value import ValueProblem, solve_value
    g = GridSpec((-6.0, -6.0, -np.pi), (6.0, 6.0, np.pi), points, (False, False, True))
    h = 0.1
    U = np.column_stack([np.linspace(-1, 1, levels), np.ones(levels)])
    p = ValueProblem(Unicycle(1.0, 1.0, 1.0), g, U, QuadraticRunningCost(1.0, (0.0,) * 3, (0.0,) * 2), dt_s=h,
                     substeps=2, target=TargetConfig("pose", position_tolerance_m=1.0, heading_tolerance_rad=np.pi),
                     v_max=horizon_s + 1.0, max_iterations=int(round(horizon_s / h)), tolerance=1e-300, dtype=dtype)
    t0 = time.perf_counter()
    s = solve_value(p)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    s = solve_value(p)
    warm = time.perf_counter() - t0
    return {"cold_s": cold, "warm_s": warm, "sweeps": s.iterations, "controls": len(U), "cells": g.size,
            "updates_per_s": g.size * len(U) * s.iterations / warm}, s.V, g


def hj_brt(points, horizon_s):
    import jax
    import jax.numpy as jnp
    import hj_reachability as hj

    class Dubins(hj.dynamics.ControlAndDisturbanceAffineDynamics):
        def __init__(self):
            super().__init__("min", "max", hj.sets.Box(jnp.array([-1.0]), jnp.array([1.0])),
                             hj.sets.Box(jnp.array([0.0]), jnp.array([0.0])))

        def open_loop_dynamics(self, state, time):
            return jnp.array([jnp.cos(state[2]), jnp.sin(state[2]), 0.0])

        def control_jacobian(self, state, time):
            return jnp.array([[0.0], [0.0], [1.0]])

        def disturbance_jacobian(self, state, time):
            return jnp.zeros((3, 1))

    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([-6.0, -6.0, -np.pi]), np.array([6.0, 6.0, np.pi])), points, periodic_dims=2)
    values = jnp.linalg.norm(grid.states[..., :2], axis=-1) - 1.0
    settings = hj.SolverSettings.with_accuracy("high", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube)
    t0 = time.perf_counter()
    v = hj.step(settings, Dubins(), grid, 0.0, values, -horizon_s, progress_bar=False)
    jax.block_until_ready(v)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    v = hj.step(settings, Dubins(), grid, 0.0, values, -horizon_s, progress_bar=False)
    jax.block_until_ready(v)
    warm = time.perf_counter() - t0
    return {"cold_s": cold, "warm_s": warm, "cells": int(np.prod(points)), "scheme": "WENO5 + TVD-RK3 ('high')"}, np.asarray(v)


MEM_SCRIPT = r"""
import json, resource, sys, time
import numpy as np
import asmpc.offline
from asmpc.config import TargetConfig
from asmpc.models import QuadraticRunningCost, SingleIntegrator, Unicycle
from asmpc.numerics import GridSpec
from asmpc.offline.value import ValueProblem, solve_value, estimate_bytes
kind, method = sys.argv[1], sys.argv[2]
if kind == "3d":
    from asmpc.config import load_vehicle_config
    from asmpc.offline import problem_from_config
    p = problem_from_config(load_vehicle_config(sys.argv[3]))
else:
    d, n = {"4d": (4, 31), "5d": (5, 17)}[kind]
    g = GridSpec((-3.0,) * d, (3.0,) * d, (n,) * d, (False,) * d)
    U = np.vstack([np.eye(d), -np.eye(d)])
    p = ValueProblem(SingleIntegrator(d, 1.0), g, U, QuadraticRunningCost(1.0, (0.0,) * d, (0.0,) * d),
                     dt_s=6.0 / (n - 1), substeps=1, target=TargetConfig("ball", radius=0.5), v_max=100.0,
                     max_iterations=200, tolerance=1e-9)
t0 = time.perf_counter()
s = solve_value(p, method=method)
print(json.dumps({"cells": p.grid.size, "shape": list(p.grid.shape), "controls": len(p.controls), "method": s.method,
                  "seconds": time.perf_counter() - t0, "sweeps": s.iterations,
                  "estimate_mb": estimate_bytes(p, method) / 2**20,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def memory_rows():
    rows = []
    for kind, method in (("3d", "shift"), ("3d", "general"), ("4d", "shift"), ("4d", "general"), ("5d", "shift"),
                         ("5d", "general")):
        args = [sys.executable, "-c", MEM_SCRIPT, kind, method, str(ROOT / "examples" / "unicycle.toml")]
        r = subprocess.run(args, capture_output=True, text=True)
        if r.returncode:
            rows.append({"kind": kind, "method": method, "error": r.stderr.strip().splitlines()[-1]})
        else:
            rows.append({"kind": kind, **json.loads(r.stdout.strip().splitlines()[-1])})
    base = subprocess.run([sys.executable, "-c", "import resource, jax, jax.numpy as jnp; jnp.zeros(1).block_until_ready();"
                           "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024)"],
                          capture_output=True, text=True)
    return rows, float(base.stdout.strip() or "nan")


def build_fine(config):
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "asmpc-build"), str(config), "-o", str(ROOT / "build" / "fine.h5"),
                        "--quiet", "--json"], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(r.stderr)
    return json.loads(r.stdout)


def precision(tables_path):
    """float32 DP against float64 on the default config: V difference and the mission."""
    import asmpc.offline  # noqa: F401
    from asmpc.config import load_scenario_config, load_vehicle_config
    from asmpc.offline import problem_from_config, solve_value
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    import dataclasses
    cfg = load_vehicle_config(ROOT / "examples" / "unicycle.toml")
    p = problem_from_config(cfg)
    out = {}
    sols = {}
    for dt in ("float64", "float32"):
        t0 = time.perf_counter()
        sols[dt] = solve_value(dataclasses.replace(p, dtype=dt, tolerance=1e-6 if dt == "float64" else 1e-4))
        out[dt] = {"seconds": time.perf_counter() - t0, "sweeps": sols[dt].iterations}
    reach = sols["float64"].V < p.v_max
    d = np.abs(sols["float32"].V - sols["float64"].V)[reach]
    out["max_abs_diff"] = float(d.max())
    out["max_rel_diff"] = float((d / np.maximum(sols["float64"].V[reach], 1.0)).max())
    t = load_tables(tables_path)
    sc = load_scenario_config(ROOT / "examples" / "thesis_5_6_2.toml")
    for dt in ("float64", "float32"):
        tt = t.with_value(sols[dt].V)
        m = run_mission(Controller(tt), cfg.model, cfg.cost, sc)
        out[dt]["mission"] = {"reached": m.reached, "cost_ratio": m.realized_cost / m.predicted_cost}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tables", required=True)
    ap.add_argument("--horizon", type=float, default=2.0)
    ap.add_argument("--json", default="build/bench_offline.json")
    ap.add_argument("--skip-hj", action="store_true", help="leave out hj_reachability (bench extra)")
    a = ap.parse_args(argv)
    out = {}
    from asmpc.online import load_tables
    t = load_tables(a.tables)
    b = t.attrs["/build"]
    out["default_build"] = {"seconds": b["seconds"], "value_seconds": b["value_seconds"],
                            "grid": list(t.grid.shape), "sweeps": t.attrs["/value"]["iterations"]}
    fine = build_fine(ROOT / "examples" / "unicycle_fine.toml")
    cells = int(np.prod(fine["value"]["shape"]))
    nu = 15
    out["fine_build"] = {"seconds": fine["build"]["seconds"], "value_seconds": fine["build"]["value_seconds"],
                         "grid": fine["value"]["shape"], "sweeps": fine["value"]["iterations"],
                         "updates_per_s": cells * nu * fine["value"]["iterations"] / fine["build"]["value_seconds"]}
    pts = (101, 101, 64)
    ours, V_ours, g = our_brt(pts, a.horizon)
    out["brt_asmpc"] = ours
    print(f"\nvalue-function compiler on this machine (2 cores), grid {pts}, Dubins car BRT over {a.horizon} s")
    print(f"{'solver':44s} {'cold s':>8s} {'warm s':>8s} {'ns / (cell·s of horizon)':>26s}")
    per = lambda s: 1e9 * s / (ours["cells"] * a.horizon)  # noqa: E731
    print(f"{'asmpc DP (' + str(ours['controls']) + ' turn rates, h = 0.1 s, ' + str(ours['sweeps']) + ' sweeps)':44s} "
          f"{ours['cold_s']:8.2f} {ours['warm_s']:8.2f} {per(ours['warm_s']):26.1f}")
    if not a.skip_hj:
        hjr, V_hj = hj_brt(pts, a.horizon)
        out["brt_hj_reachability"] = hjr
        inside_ours = V_ours <= a.horizon + 1e-9
        inside_hj = V_hj <= 0
        out["brt_agreement"] = float((inside_ours == inside_hj).mean())
        print(f"{'hj_reachability 0.7 (' + hjr['scheme'] + ')':44s} {hjr['cold_s']:8.2f} {hjr['warm_s']:8.2f} "
              f"{per(hjr['warm_s']):26.1f}")
        r = hjr["warm_s"] / ours["warm_s"]
        out["speedup_vs_hj_warm"] = r
        print(f"asmpc is {r:.1f}x faster warm ({hjr['cold_s'] / ours['cold_s']:.1f}x cold); the two tubes agree on "
              f"{100 * out['brt_agreement']:.1f}% of the cells")
    print(f"\nbuilds: default {out['default_build']['grid']} in {out['default_build']['seconds']:.1f} s "
          f"(DP {out['default_build']['value_seconds']:.1f} s); fine {out['fine_build']['grid']} in "
          f"{out['fine_build']['seconds']:.1f} s (DP {out['fine_build']['value_seconds']:.1f} s, "
          f"{out['fine_build']['sweeps']} sweeps, {out['fine_build']['updates_per_s'] / 1e6:.0f} M cell-control "
          f"updates/s)")
    out["precision"] = precision(a.tables)
    pr = out["precision"]
    print(f"\nfloat32 vs float64 DP (default config): max |ΔV| {pr['max_abs_diff']:.2e} "
          f"(rel {pr['max_rel_diff']:.1e}); time {pr['float32']['seconds']:.1f} s vs {pr['float64']['seconds']:.1f} s; "
          f"mission cost ratio {pr['float32']['mission']['cost_ratio']:.3f} vs {pr['float64']['mission']['cost_ratio']:.3f}")
    rows, base = memory_rows()
    out["memory"] = {"rows": rows, "jax_baseline_rss_mb": base}
    print(f"\npeak memory of the DP (each in a fresh process; JAX alone: {base:.0f} MB RSS)")
    print(f"{'grid':22s} {'method':8s} {'cells':>9s} {'controls':>8s} {'estimate MB':>12s} {'peak RSS MB':>12s} {'s':>6s}")
    for r in rows:
        if "error" in r:
            print(f"{r['kind']:22s} {r['method']:8s} error: {r['error']}")
            continue
        print(f"{'x'.join(map(str, r['shape'])):22s} {r['method']:8s} {r['cells']:9d} {r['controls']:8d} "
              f"{r['estimate_mb']:12.0f} {r['peak_rss_mb']:12.0f} {r['seconds']:6.1f}")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2, default=float))
    print(f"figures written to {a.json}")


if __name__ == "__main__":
    main()
