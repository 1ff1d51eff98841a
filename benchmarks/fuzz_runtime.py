"""Runtime fuzz (`make fuzz`): Controller.step over every input class, seeded.

Counts, over ``--calls`` steps (default 120,000) on the default tables:

- exceptions out of ``step`` (must be 0; the exit status is 1 otherwise);
- decisions chosen as OK (or MARGIN_RELAXED) whose path enters an on-line obstacle (must
  be 0; exit 1 otherwise), judged by an oracle independent of the runtime's arithmetic:
  world-frame path samples after the start, |sample − centre| − r by numpy ``hypot``,
  beyond a rounding tolerance; BUDGET_EXCEEDED decisions are checked and reported apart;
- a vehicle inside an obstacle (exact arithmetic) that did not get INSIDE_OBSTACLE, and
  invalid input that did not get its INVALID_* status (both must be 0; exit 1 otherwise);
- the statuses per input class.

    python benchmarks/fuzz_runtime.py [--tables build/unicycle.h5] [--calls N] [--seed S] [--budget-us B] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter, defaultdict
from fractions import Fraction

import numpy as np

from asmpc.online import Controller, Status, load_tables

CHOSEN = {Status.OK} | ({Status.MARGIN_RELAXED} if hasattr(Status, "MARGIN_RELAXED") else set())


class Case:
    """One generated call: the arguments, and what the input class requires."""
    __slots__ = ("state", "target", "obstacles", "rows", "expect", "pose", "contours")

    def __init__(self, state, target, obstacles=(), rows=(), expect=None, pose=None, contours=None):
        self.state, self.target, self.obstacles, self.contours = state, target, obstacles, contours
        self.rows = rows            # the obstacles as float triples (for the oracle)
        self.expect = expect        # the status required, or None (any documented one)
        self.pose = pose            # the state as floats (None when invalid)


# ------------------------------------------------------------------ generators
def _container(rng, xyz):
    k = rng.integers(6)
    if k == 0:
        return tuple(xyz)
    if k == 1:
        return list(xyz)
    if k == 2:
        return np.array(xyz, dtype=np.float64)
    if k == 3:
        return np.array(xyz, dtype=np.float32).astype(np.float64)      # float32-rounded, as float64
    if k == 4:
        return tuple(np.float64(v) for v in xyz)
    return [float(v) for v in xyz]


def _obstacle_container(rng, rows):
    k = rng.integers(6)
    if k == 0:
        return list(rows)
    if k == 1:
        return tuple(rows)
    if k == 2:
        return (r for r in rows)                                        # a generator
    if k == 3:
        return np.array(rows, dtype=np.float64).reshape(-1, 3)
    if k == 4:
        return [list(r) for r in rows]
    return [np.array(r) for r in rows]


def _near_state(rng, target):
    return (target[0] + rng.uniform(-9, 9), target[1] + rng.uniform(-9, 9), rng.uniform(-math.pi, math.pi))


def _target(rng):
    return (rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi))


def _near_rows(rng, s, k, outside=True):
    rows = []
    while len(rows) < k:
        row = (s[0] + rng.uniform(-5, 5), s[1] + rng.uniform(-5, 5), rng.uniform(0, 1.5) if rng.random() < 0.9 else 0.0)
        if not outside or math.hypot(row[0] - s[0], row[1] - s[1]) > row[2] + 1e-6:
            rows.append(row)
    return rows


def gen_valid(rng):
    """A state near the target, 0-6 obstacles around it, in every accepted container."""
    t = _target(rng)
    s = _near_state(rng, t)
    rows = _near_rows(rng, s, int(rng.integers(7)))
    return Case(_container(rng, s), _container(rng, t), _obstacle_container(rng, rows), rows, None, s)


def gen_huge_obstacles(rng):
    """Circles with centres 1e6.5-1e15 m away whose edge passes within 5 m of the vehicle
    (outside it), plus ordinary ones."""
    t = _target(rng)
    s = _near_state(rng, t)
    rows = _near_rows(rng, s, int(rng.integers(3)))
    for _ in range(int(rng.integers(1, 3))):
        D, a, gap = 10.0 ** rng.uniform(6.5, 15.0), rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 5.0)
        rows.append((s[0] + D * math.cos(a), s[1] + D * math.sin(a), D - gap))
    return Case(s, t, _obstacle_container(rng, rows), rows, None, s)


def gen_far_obstacles(rng):
    """Obstacles anywhere in float range, mostly far: huge centres, huge radii that do not
    reach the vehicle, radius 0."""
    t = _target(rng)
    s = _near_state(rng, t)
    rows = []
    for _ in range(int(rng.integers(1, 6))):
        e = rng.uniform(6, 308)
        c = (rng.choice([-1, 1]) * 10.0 ** e, rng.choice([-1, 1]) * 10.0 ** rng.uniform(0, e))
        r = 10.0 ** rng.uniform(0, e - 0.5) if rng.random() < 0.8 else 0.0
        rows.append((c[0], c[1], r))
    return Case(s, t, _obstacle_container(rng, rows), rows, None, s)


def gen_inside(rng):
    """The vehicle inside an obstacle: ordinary, or huge ((2e154, 0, 2.5e154) and the like)."""
    t = _target(rng)
    s = _near_state(rng, t)
    if rng.random() < 0.5:
        r = rng.uniform(0.2, 20)
        a, d = rng.uniform(-math.pi, math.pi), rng.uniform(0, 0.95) * r
        row = (s[0] + d * math.cos(a), s[1] + d * math.sin(a), r)
    else:
        e = rng.uniform(6, 307)
        a = rng.uniform(-math.pi, math.pi)
        row = (s[0] + 10.0 ** e * math.cos(a), s[1] + 10.0 ** e * math.sin(a), 1.25 * 10.0 ** e)
    rows = _near_rows(rng, s, int(rng.integers(3))) + [row]
    rng.shuffle(rows)
    return Case(s, t, _obstacle_container(rng, rows), rows, Status.INSIDE_OBSTACLE, s)


def gen_extreme_poses(rng):
    """Valid poses of every accepted element type and magnitude: ints, numpy scalars, huge
    but finite values (state and target far from each other or both huge)."""
    k = rng.integers(5)
    if k == 0:
        s = tuple(int(v) for v in rng.integers(-10, 10, 3))
        t = tuple(int(v) for v in rng.integers(-10, 10, 3))
    elif k == 1:
        big = 10.0 ** rng.uniform(10, 308)
        s = (big * rng.uniform(-1, 1), big * rng.uniform(-1, 1), rng.uniform(-1e6, 1e6))
        t = _target(rng)
    elif k == 2:
        big = 10.0 ** rng.uniform(10, 300)
        t = (big, -big, 0.5)
        s = (big + rng.uniform(-5, 5) * big * 1e-15, -big, rng.uniform(-3, 3))
    elif k == 3:
        s = (np.int64(rng.integers(-5, 5)), np.float32(rng.uniform(-5, 5)), np.uint8(1))
        t = (np.float64(0.0), np.int32(0), 0)
    else:
        s = (float(np.finfo(float).max), -float(np.finfo(float).max), float(np.finfo(float).tiny))
        t = (-float(np.finfo(float).max), 5e-324, 1e308)
    pose = tuple(float(v) for v in s)
    return Case(s, t, (), (), None, pose)


def gen_many_obstacles(rng):
    """600-3,000 obstacles (a list, a generator or an array), a third of the time one of them
    containing the vehicle, anywhere in the sequence."""
    t = _target(rng)
    s = _near_state(rng, t)
    k = int(rng.integers(600, 3001))
    xy = np.array(s[:2]) + rng.uniform(-60, 60, (k, 2))
    r = rng.uniform(0, 0.5, k)
    far = np.hypot(xy[:, 0] - s[0], xy[:, 1] - s[1]) > r + 1e-6
    rows = [tuple(v) for v in np.column_stack([xy, r])[far].tolist()]
    expect = None
    if rng.random() < 1 / 3:
        rows.insert(int(rng.integers(len(rows) + 1)), (s[0] + 0.1, s[1], 0.5))
        expect = Status.INSIDE_OBSTACLE
    form = rng.integers(3)
    value = rows if form == 0 else (r for r in rows) if form == 1 else np.array(rows)
    return Case(s, t, value, rows, expect, s)


BAD_POSES = [
    "abc", "", b"xyz", None, True, 1.0, 3, 1j, {}, object(), (True, 0.0, 0.0), (0.0, False, 0.0),
    (np.bool_(True), 0, 0), ("1", "2", "3"), (1 + 2j, 0.0, 0.0), (0.0, 0.0, np.complex128(1j)),
    [10**400, 0, 0], [0, -10**400, 0], (0, 0, 2**1024), (math.nan, 0, 0), (0, math.inf, 0), (0, 0, -math.inf),
    (np.float64(np.nan), 0.0, 0.0), np.array([np.nan, 0, 0]), np.array([0, 0, np.inf]),
    np.ma.array([0.0, 0.0, 0.0]), np.ma.array([1.0, 2.0, 3.0], mask=[0, 1, 0]), np.array([0.0, 1.0, 2.0], dtype=object),
    np.array([1, 0, 1], dtype=bool), np.array([1, 2, 3], dtype=complex), np.array(["1", "2", "3"]),
    np.zeros((1, 3)), np.zeros((3, 1)), np.zeros(2), np.zeros(4), np.array(1.0), [[1.0, 2.0, 3.0]], [(1, 2), 3, 4],
    (1.0, 2.0), (1.0, 2.0, 3.0, 4.0), [], (), {1.0, 2.0, 3.0}, range(3), memoryview(b"abc"), bytearray(3),
    ([1.0], 2.0, 3.0), (np.array([1.0]), 2.0, 3.0),
]


def gen_bad_state(rng):
    t = _target(rng)
    bad = BAD_POSES[int(rng.integers(len(BAD_POSES)))]
    return Case(bad, t, _near_rows(rng, t, int(rng.integers(2))), (), Status.INVALID_STATE, None)


def gen_bad_target(rng):
    t = _target(rng)
    s = _near_state(rng, t)
    bad = BAD_POSES[int(rng.integers(len(BAD_POSES)))]
    return Case(s, bad, (), (), Status.INVALID_TARGET, s)


def _raising():
    yield (1.0, 2.0, 0.5)
    raise RuntimeError("sensor lost")


def _endless():
    while True:
        yield (1e3, 1e3, 1.0)


BAD_OBSTACLES = [
    lambda: [(1, 2), (3, 4), (5, 6)], lambda: [(1.0, 1.0)], lambda: [(1.0, 1.0, 1.0, 1.0)], lambda: np.zeros((3, 2)),
    lambda: np.zeros((2, 4)), lambda: np.zeros(3), lambda: np.zeros((1, 1, 3)), lambda: [(1.0, 1.0, -0.1)],
    lambda: [(math.nan, 1.0, 1.0)], lambda: [(1.0, 1.0, math.inf)], lambda: np.array([[0.0, 0.0, -1.0]]),
    lambda: np.array([[0.0, np.inf, 1.0]]), lambda: [(10**400, 0, 1)], lambda: [(0, 0, 10**400)],
    lambda: [(True, 0.0, 1.0)], lambda: [("1", 0.0, 1.0)], lambda: [(1j, 0.0, 1.0)], lambda: "xyz", lambda: b"xyz",
    lambda: 5, lambda: 3.0, lambda: np.ma.array([[1.0, 2.0, 3.0]]), lambda: np.array([[1.0, 2.0, 3.0]], dtype=object),
    lambda: np.array([[1, 0, 1]], dtype=bool), lambda: [[(1.0, 2.0, 3.0)]], lambda: [None],
    lambda: [(1.0, 2.0, 3.0), "abc"], lambda: range(3), lambda: iter([(1.0, 2.0, 3.0), (1.0, 2.0)]),
    lambda: _raising(), lambda: _endless(), lambda: {"a": 1}, lambda: np.array([[1 + 1j, 0, 1]]),
]


def gen_bad_obstacles(rng):
    t = _target(rng)
    s = _near_state(rng, t)
    return Case(s, t, BAD_OBSTACLES[int(rng.integers(len(BAD_OBSTACLES)))](), (), Status.INVALID_OBSTACLES, s)


def _polyline(rng, s):
    """A contour near the vehicle: an arc or a broken wall, 2-60 vertices (world frame)."""
    k = int(rng.integers(2, 60))
    cx, cy = s[0] + rng.uniform(-4, 4), s[1] + rng.uniform(-4, 4)
    if rng.random() < 0.5:
        a = rng.uniform(-math.pi, math.pi) + np.linspace(0, rng.uniform(0.2, 3.0), k)
        r = rng.uniform(0.2, 3.0)
        return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])
    return np.column_stack([cx, cy]) + np.cumsum(rng.normal(0, 0.3, (k, 2)), axis=0)


def gen_contours(rng):
    """Valid contour polylines (and sometimes circles): a chosen path must stay out of their
    chains (the oracle masks the chains' circles)."""
    from asmpc.online.contour_circles import polyline_chain
    t = _target(rng)
    s = _near_state(rng, t)
    polys = [_polyline(rng, s) for _ in range(int(rng.integers(1, 4)))]
    circles = _near_rows(rng, s, int(rng.integers(0, 3))) if rng.random() < 0.5 else []
    rows = [tuple(map(float, c)) for p in polys for c in polyline_chain(p)] + list(circles)
    shape = polys if rng.random() < 0.5 else [p.tolist() for p in polys]
    return Case(s, t, _obstacle_container(rng, circles) if circles else (), rows, None, s, contours=shape)


BAD_CONTOURS = [lambda: 5, lambda: [[1.0, 2.0, 3.0]], lambda: [[(0.0, math.nan)]], lambda: [[(1e9, 0.0)]],
                lambda: [[]], lambda: [["a", "b"]], lambda: [[(0.0, 1.0)], None], lambda: _endless_contours()]


def _endless_contours():
    def gen():
        while True:
            yield [(0.0, 1.0), (1.0, 1.0)]
    return gen()


def gen_bad_contours(rng):
    t = _target(rng)
    s = _near_state(rng, t)
    return Case(s, t, (), (), Status.INVALID_OBSTACLES, s,
                contours=BAD_CONTOURS[int(rng.integers(len(BAD_CONTOURS)))]())


CLASSES = {
    "valid": (gen_valid, 0.30),
    "huge_obstacles": (gen_huge_obstacles, 0.10),
    "far_obstacles": (gen_far_obstacles, 0.08),
    "inside_obstacle": (gen_inside, 0.10),
    "extreme_poses": (gen_extreme_poses, 0.07),
    "bad_state": (gen_bad_state, 0.12),
    "bad_target": (gen_bad_target, 0.08),
    "bad_obstacles": (gen_bad_obstacles, 0.15),
    "many_obstacles": (gen_many_obstacles, 0.02),
    "contours": (gen_contours, 0.06),
    "bad_contours": (gen_bad_contours, 0.03),
}


# ------------------------------------------------------------------ oracles
def exactly_inside(s, rows):
    x, y = Fraction(s[0]), Fraction(s[1])
    return any((Fraction(ox) - x) ** 2 + (Fraction(oy) - y) ** 2 < Fraction(r) ** 2 for ox, oy, r in rows)


def near_edge(s, rows):
    for ox, oy, r in rows:
        d = math.hypot(ox - s[0], oy - s[1])
        if abs(d - r) <= 16 * math.ulp(max(d, r, abs(s[0]) + abs(s[1]), 1e-300)):
            return True
    return False


def enters(paths, s, i, rows):
    """Does the path of cloud point ``i`` (artifact order) flown from ``s`` enter a circle?"""
    p = paths[i, 1:, :2]
    c, sn = math.cos(s[2]), math.sin(s[2])
    wx, wy = s[0] + c * p[:, 0] - sn * p[:, 1], s[1] + sn * p[:, 0] + c * p[:, 1]
    with np.errstate(over="ignore", invalid="ignore"):
        for ox, oy, r in rows:
            tol = 1e-9 + 16 * math.ulp(max(abs(ox) + abs(s[0]), abs(oy) + abs(s[1]), r))
            if np.any(np.hypot(wx - ox, wy - oy) - r < -tol):
                return True
    return False


# ------------------------------------------------------------------ run
def run(tables_path: str, calls: int, seed: int, budget_us: float | None = None, mode: str = "as") -> dict:
    tables = load_tables(tables_path)
    if mode == "ras":        # RAS-MPC: the drift observer and γ "auto" (when the tables hold margins) learn
        has_margin = getattr(tables.clouds[tables.cloud_name], "margin", None) is not None   # from every call
        ctl = Controller(tables, budget_us=budget_us, mode="ras", n_gamma=3, gamma_m="auto" if has_margin else 0.0)
    else:
        ctl = Controller(tables, budget_us=budget_us)
    paths = tables.cloud_paths
    rng = np.random.default_rng(seed)
    names = list(CLASSES)
    weights = np.array([CLASSES[n][1] for n in names])
    picks = rng.choice(len(names), size=calls, p=weights / weights.sum())
    statuses: dict[str, Counter] = defaultdict(Counter)
    exceptions: Counter = Counter()
    examples: dict[str, list] = defaultdict(list)
    ok_inside = budget_inside = wrong_status = missed_inside = 0
    by_class: dict[str, Counter] = defaultdict(Counter)     # failures and budget entries per class
    step_us = []
    t_start = time.perf_counter()
    for k in picks:
        name = names[k]
        case = CLASSES[name][0](rng)
        t0 = time.perf_counter_ns()
        try:
            d = ctl.step(case.state, case.target, case.obstacles) if case.contours is None else \
                ctl.step(case.state, case.target, case.obstacles, contours=case.contours)
        except Exception as exc:        # what the fuzz counts: must never happen
            exceptions[f"{name}: {type(exc).__name__}"] += 1
            if len(examples["exception"]) < 5:
                examples["exception"].append(f"{name}: {type(exc).__name__}: {exc}"[:200])
            continue
        step_us.append((time.perf_counter_ns() - t0) / 1e3)
        st = d.status
        statuses[name][st.value] += 1
        if not isinstance(st, Status):
            wrong_status += 1
        if case.expect in (Status.INVALID_STATE, Status.INVALID_TARGET, Status.INVALID_OBSTACLES) and st is not case.expect:
            wrong_status += 1
            by_class[name]["invalid_input_wrong_status"] += 1
            if len(examples["wrong_status"]) < 5:
                examples["wrong_status"].append(f"{name}: {st.value}: {d.message}"[:200])
        if case.rows and case.pose is not None:
            ambiguous = near_edge(case.pose, case.rows)
            inside = exactly_inside(case.pose, case.rows)
            if not ambiguous and inside != (st is Status.INSIDE_OBSTACLE):
                missed_inside += 1
                by_class[name]["inside_obstacle_mismatch"] += 1
                if len(examples["inside"]) < 5:
                    examples["inside"].append(f"{name}: inside={inside}: {st.value}: {d.message}"[:200])
            if st in CHOSEN or st is Status.BUDGET_EXCEEDED:
                if enters(paths, case.pose, d.index, case.rows):
                    if st in CHOSEN:
                        ok_inside += 1
                        by_class[name]["ok_path_enters_obstacle"] += 1
                        if len(examples["ok_inside"]) < 5:
                            examples["ok_inside"].append(f"{name}: {case.pose} {case.rows}"[:300])
                    else:
                        budget_inside += 1
                        by_class[name]["budget_exceeded_path_enters_obstacle"] += 1
    wall = time.perf_counter() - t_start
    all_status = sorted({s for c in statuses.values() for s in c})
    step_us = np.array(step_us)
    return {
        "tables": tables_path, "calls": calls, "seed": seed, "budget_us": ctl.budget_us, "wall_s": round(wall, 1),
        "exceptions": sum(exceptions.values()), "exceptions_by_class": dict(exceptions),
        "ok_path_enters_obstacle": ok_inside, "budget_exceeded_path_enters_obstacle": budget_inside,
        "invalid_input_wrong_status": wrong_status, "inside_obstacle_mismatch": missed_inside,
        "counts_by_class": {n: dict(c) for n, c in by_class.items()},
        "statuses": {n: dict(statuses[n]) for n in names}, "status_columns": all_status,
        "step_us": {"median": float(np.median(step_us)) if len(step_us) else None,
                    "p99": float(np.percentile(step_us, 99)) if len(step_us) else None,
                    "max": float(step_us.max()) if len(step_us) else None},
        "examples": dict(examples),
    }


def table(res: dict) -> str:
    cols = res["status_columns"]
    w = max(len(c) for c in cols + ["class"])
    head = f"{'class':16s} {'calls':>7s} " + " ".join(f"{c:>{max(len(c), 6)}s}" for c in cols)
    lines = [head, "-" * len(head)]
    for name, cnt in res["statuses"].items():
        lines.append(f"{name:16s} {sum(cnt.values()):7d} " + " ".join(f"{cnt.get(c, 0):>{max(len(c), 6)}d}" for c in cols))
    del w
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", default="build/unicycle.h5")
    ap.add_argument("--calls", type=int, default=120_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget-us", type=float, default=None,
                    help="step budget [us] (default: the artifact's; a large one makes every decision complete)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--mode", choices=("as", "ras"), default="as",
                    help="controller mode (ras: observer and γ auto learn from the fuzzed calls)")
    a = ap.parse_args(argv)
    res = run(a.tables, a.calls, a.seed, a.budget_us, a.mode)
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"runtime fuzz ({a.mode}): {res['calls']} step calls, seed {res['seed']}, tables {res['tables']}, "
              f"budget {res['budget_us']:.0f} us, "
              f"{res['wall_s']} s (step median {res['step_us']['median']:.0f} us, p99 {res['step_us']['p99']:.0f} us)")
        print(table(res))
        print(f"exceptions out of step:                    {res['exceptions']}  (must be 0)")
        print(f"OK decisions whose path enters an obstacle: {res['ok_path_enters_obstacle']}  (must be 0)")
        print(f"budget_exceeded decisions entering one:    {res['budget_exceeded_path_enters_obstacle']}")
        print(f"invalid input without its INVALID_* status: {res['invalid_input_wrong_status']}  (must be 0)")
        print(f"inside an obstacle <> INSIDE_OBSTACLE:     {res['inside_obstacle_mismatch']}  (must be 0)")
        for name, c in res["counts_by_class"].items():
            print(f"  {name}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
        for k, v in res["examples"].items():
            for e in v:
                print(f"  {k}: {e}")
    bad = res["exceptions"] or res["ok_path_enters_obstacle"] or res["invalid_input_wrong_status"] \
        or res["inside_obstacle_mismatch"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
