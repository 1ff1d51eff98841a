"""How well the stored cloud slices stand for the attainable set from the actual body velocities.

For seeded random initial velocities inside (and at the edge of) the slice grid of a sliced
artifact, and random cloud points, the end state of the point's control sequence integrated
from the actual velocities (RK4 at the cloud's own step, numpy) is compared with
- the nearest slice's stored end point, and
- the multilinear blend of the corner slices (what ``selection = "interpolate"`` evaluates).
Errors: position [m], heading [rad], and each velocity axis. Reported as p50 / p90 / max.

    python benchmarks/slice_accuracy.py build/lauv.h5 [--samples 400] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def integrate(model, x0, controls, segment_s, step_s, current=None):
    """End state of a piecewise-constant control sequence from ``x0`` (RK4, numpy)."""
    from asmpc.numerics.integrate import rk4_step
    x = np.array(x0, float)
    d = None if current is None else np.asarray(current, float)
    sub = max(1, int(round(segment_s / step_s)))
    h = segment_s / sub
    for u in controls:
        for _ in range(sub):
            x = rk4_step(lambda z, uu, xp: model.f(z, uu, d, xp), x, np.asarray(u, float), h, np)
    return x


def measure(tables, samples: int = 400, seed: int = 0):
    from asmpc.models import make_model
    from asmpc.online.slices import SliceSelector
    model = make_model(tables.model_name, tables.model_parameters)
    cloud = tables.clouds[tables.cloud_name]
    sym = tables.symmetry
    ix, iy, ipsi = sym["pose_axes"]
    vel = list(sym["velocity_axes"])
    lo, hi = np.asarray(cloud.slice_lower, float), np.asarray(cloud.slice_upper, float)
    sel = SliceSelector(lo, hi, cloud.slice_points, "interpolate")
    step_s = float(tables.attrs[f"/clouds/{tables.cloud_name}"]["integration_step_s"])
    rng = np.random.default_rng(seed)
    n = cloud.points.shape[2]
    err = {"nearest": [], "interpolate": []}
    for _ in range(samples):
        v0 = rng.uniform(lo, hi)
        i = int(rng.integers(cloud.points.shape[1]))
        x0 = np.zeros(n)
        x0[vel] = v0
        truth = integrate(model, x0, cloud.controls[i], cloud.delta_s / cloud.segments, step_s)
        near, _ = sel.select(list(v0))
        blend = sum(w * cloud.points[p, i] for w, p in zip(sel.weights, sel.index))
        for name, est in (("nearest", cloud.points[near, i]), ("interpolate", blend)):
            dpos = math.hypot(est[ix] - truth[ix], est[iy] - truth[iy])
            dh = abs((est[ipsi] - truth[ipsi] + math.pi) % (2 * math.pi) - math.pi)
            err[name].append([dpos, dh] + [abs(est[a] - truth[a]) for a in vel])
    names = ["position_m", "heading_rad"] + [f"{tables.state_names[a]}_abs" for a in vel]
    out = {}
    for k, rows in err.items():
        a = np.asarray(rows)
        out[k] = {nm: {"p50": float(np.percentile(a[:, j], 50)), "p90": float(np.percentile(a[:, j], 90)),
                       "max": float(a[:, j].max())} for j, nm in enumerate(names)}
    spacing = [(h - l) / (p - 1) if p > 1 else 0.0 for l, h, p in zip(lo, hi, cloud.slice_points)]
    return {"artifact": tables.path, "samples": samples, "seed": seed, "slice_spacing": spacing,
            "delta_s": cloud.delta_s, "errors": out}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from asmpc.online import load_tables
    res = measure(load_tables(a.tables), a.samples, a.seed)
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"{res['artifact']}: {res['samples']} (velocity, point) samples, seed {res['seed']}, "
          f"slice spacing {res['slice_spacing']}, Δ = {res['delta_s']} s")
    for k, e in res["errors"].items():
        print(f"  {k:12s} " + "  ".join(f"{nm} p50 {v['p50']:.3g} p90 {v['p90']:.3g} max {v['max']:.3g}"
                                         for nm, v in e.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
