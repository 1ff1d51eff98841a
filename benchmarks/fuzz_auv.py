"""AUV runtime fuzz: Controller.step on sliced tables (LAUV, REMUS) over every input class, seeded.

Counts, over ``--calls`` steps per artifact:
- exceptions out of ``step`` (must be 0; exit 1 otherwise);
- invalid input (state of the wrong length or with a NaN, a bad current) that did not get its
  INVALID_* status (must be 0);
- OK / MARGIN_RELAXED decisions whose path, in the slice the controller used and drifted by
  the current estimate (c·t), enters an obstacle: judged by numpy ``hypot`` on world-frame
  samples after the start (must be 0);
- the statuses per input class.

    python benchmarks/fuzz_auv.py build/lauv.h5 build/remus100.h5 [--calls 20000] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter, defaultdict

import numpy as np

from asmpc.online import Controller, Status, load_tables

CHOSEN = {Status.OK, Status.MARGIN_RELAXED}


def _state(rng, ctl, cloud, inside=True):
    n = ctl.n_states
    s = np.zeros(n)
    R = 0.6 * ctl.position_range_m
    s[0], s[1], s[2] = rng.uniform(-R, R), rng.uniform(-R, R), rng.uniform(-4, 4)
    for j, a in enumerate(cloud.slice_axes):
        lo, hi = cloud.slice_lower[j], cloud.slice_upper[j]
        w = hi - lo
        s[a] = rng.uniform(lo, hi) if inside else rng.uniform(lo - 2 * w - 1, hi + 2 * w + 1)
    return s


def _form(rng, s):
    k = int(rng.integers(4))
    if k == 0:
        return tuple(float(v) for v in s)
    if k == 1:
        return [float(v) for v in s]
    if k == 2:
        return np.asarray(s, dtype=np.float64)
    return np.asarray(s, dtype=np.float32)


def _obstacles(rng, s, k):
    out = []
    for _ in range(k):
        a, d = rng.uniform(-math.pi, math.pi), rng.uniform(1.0, 12.0)
        r = rng.uniform(0.2, 2.0)
        if d - r < 0.3:
            continue
        out.append((s[0] + d * math.cos(a), s[1] + d * math.sin(a), r))
    return out


def _current(rng):
    v, a = rng.uniform(0, 0.4), rng.uniform(-math.pi, math.pi)
    return (v * math.cos(a), v * math.sin(a))


def enters(ctl, s, d, rows, current):
    """The decision's path (slice the controller used) drifted by the current, in the world,
    comes within r of a centre beyond rounding."""
    sl = ctl._slice
    inv = {int(a): i for i, a in enumerate(ctl._order)}
    i = inv.get(int(d.index))
    if i is None:
        return False
    p = sl.paths[i, 1:]
    c, sn = math.cos(s[2]), math.sin(s[2])
    t = np.arange(1, sl.paths.shape[1]) * ctl._sample_s
    wx = s[0] + c * p[:, 0] - sn * p[:, 1] + (current[0] * t if current else 0.0)
    wy = s[1] + sn * p[:, 0] + c * p[:, 1] + (current[1] * t if current else 0.0)
    for ox, oy, r in rows:
        if np.min(np.hypot(wx - ox, wy - oy)) - r < -1e-9:
            return True
    return False


def run(path, calls, seed):
    tb = load_tables(path)
    ctl = Controller(tb, budget_us=1e7)
    cloud = tb.clouds[tb.cloud_name]
    rng = np.random.default_rng(seed)
    n = ctl.n_states
    exc, wrong_status, entered = 0, 0, 0
    stats = defaultdict(Counter)
    target = (0.0, 0.0, 0.0)
    for call in range(calls):
        kind = ("valid", "valid_current", "obstacles", "obstacles_current", "outside_slices", "bad_state",
                "bad_current")[call % 7]
        s = _state(rng, ctl, cloud, inside=kind != "outside_slices")
        state, current, obs, expect = _form(rng, s), None, (), None
        if kind in ("valid_current", "obstacles_current"):
            current = _current(rng)
        if kind.startswith("obstacles"):
            obs = _obstacles(rng, s, int(rng.integers(1, 6)))
        if kind == "bad_state":
            choice = int(rng.integers(5))
            state = [(float(v) for v in s[:n - 1]), list(s[:3]), list(s) + [0.0],
                     [float(v) if j != 3 else float("nan") for j, v in enumerate(s)], "x" * n][choice]
            if choice == 0:
                state = tuple(state)
            expect = Status.INVALID_STATE
        if kind == "bad_current":
            current = [(1.0,), (float("nan"), 0.0), "north", (50.0, 0.0), {"x": 1}, (True, 0.0)][int(rng.integers(6))]
            expect = Status.INVALID_CURRENT
        try:
            d = ctl.step(state, target, obs, current=current)
        except Exception as e:  # noqa: BLE001 -- what the fuzz counts
            exc += 1
            stats[kind][f"raised {type(e).__name__}"] += 1
            continue
        stats[kind][d.status.value] += 1
        if expect is not None and d.status != expect:
            wrong_status += 1
        if obs and d.status in CHOSEN and enters(ctl, s.astype(float), d, obs, current):
            entered += 1
    return {"artifact": path, "calls": calls, "seed": seed, "exceptions": exc, "wrong_status": wrong_status,
            "ok_into_obstacle": entered, "statuses": {k: dict(v) for k, v in stats.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+")
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    bad = 0
    for p in a.tables:
        r = run(p, a.calls, a.seed)
        print(f"{p}: {r['calls']} calls, exceptions {r['exceptions']}, invalid input without its status "
              f"{r['wrong_status']}, ok decisions into an obstacle {r['ok_into_obstacle']}")
        for k, v in r["statuses"].items():
            print(f"  {k:18s} {v}")
        bad += r["exceptions"] + r["wrong_status"] + r["ok_into_obstacle"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
