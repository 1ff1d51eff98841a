"""Issue 11: the obstacle manager (asmpc/online/obstacle_manager.py) on constructed sweeps, the
contour chains the step masks, and the step's ``contours`` input."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from asmpc.online.contour_circles import polyline_chain
from asmpc.online.contours import RangeReturn
from asmpc.online.obstacle_manager import ManagerConfig, ObstacleManager

T_RD = 0.5


def _sensor(**kw):
    from asmpc.sim.range_sensor import RangeSensor, RangeSensorConfig
    return RangeSensor(RangeSensorConfig(**{"sweep_period_s": T_RD, "max_range_m": 8.0, **kw}))


def _manager(**kw):
    return ObstacleManager(ManagerConfig(**{"T_rd_s": T_RD, "delta_s": 2.0, "safety_distance_m": 0.3,
                                            "margin_m": 0.5, "pad_m": 0.1, "max_range_m": 8.0, **kw}))


def _feed(m, sensor, circles, poses, t0=0.0):
    for i, pose in enumerate(poses):
        t = t0 + i * T_RD
        m.sweep(sensor.sweep(pose, np.asarray(circles, float), t), pose, t)
    return t0 + (len(poses) - 1) * T_RD


def test_presence_rules_are_strict_and_timed_from_the_sweeps():
    """In range after more than 3 T_rd of sweeps with returns; overcome after more than 3 T_rd
    of sweeps without; both strict."""
    s, m = _sensor(), _manager()
    circ = [(5.0, 0.0, 0.5)]
    t = _feed(m, s, circ, [(0.0, 0.0, 0.0)] * 4)             # sweeps at 0, .5, 1, 1.5
    ctx = m.context(t, "no_obstacle_in_range")
    assert ctx["time_in_range_s"] == pytest.approx(1.5) and ctx["time_clear_s"] == 0.0
    assert m.context(1.5 + 1e-9, "no_obstacle_in_range")["time_in_range_s"] > 3 * T_RD
    # turn away: nothing in view
    t = _feed(m, s, circ, [(0.0, 0.0, math.pi)] * 3, t0=2.0)
    ctx = m.context(3.0, "update_contour")
    assert ctx["time_in_range_s"] == 0.0
    assert ctx["time_clear_s"] == pytest.approx(3.0 - 1.5)  # from the last sweep that saw it


def test_contour_detected_after_one_sweep_period_fixed_and_latched():
    s, m = _sensor(), _manager()
    circ = [(5.0, 0.0, 0.5)]
    m.sweep(s.sweep((0, 0, 0), np.array(circ), 0.0), (0, 0, 0), 0.0)
    m.context(0.0, "read_contour")                          # the read starts
    c = m.context(0.2, "read_contour")
    assert not c["contour_detected"] and c["contour_time_s"] == pytest.approx(0.2)
    m.sweep(s.sweep((0, 0, 0), np.array(circ), 0.5), (0, 0, 0), 0.5)
    c = m.context(0.5, "read_contour")
    assert c["contour_detected"] and c["contour_time_s"] == 0.0
    assert c["crossover_points"] >= 2                        # both sides of one circle
    assert m.context(0.7, "update_contour")["contour_detected"]
    assert not m.context(0.8, "no_obstacle_in_range")["contour_detected"]   # overcome: reset


def test_one_circle_gives_both_sides_clear_of_it():
    s, m = _sensor(noise_std_m=0.0), _manager()
    _feed(m, s, [(5.0, 0.0, 0.6)], [(0.0, 0.0, 0.0)] * 2)
    kinds = [c.kind for c in m.candidates]
    assert kinds == ["right", "left"]
    keep = m.config.keep_m
    for c in m.candidates:
        d = math.hypot(c.point[0] - 5.0, c.point[1]) - 0.6
        assert d >= keep
    r, l = m.candidates
    assert r.point[1] < -0.6 and l.point[1] > 0.6                 # right is negative y seen heading +x
    assert [sh.kind for sh in m.shapes] == ["circle"]
    cx, cy, rr = m.circles[0]
    assert math.hypot(cx - 5.0, cy) < 0.05 and rr == pytest.approx(0.6 + 0.1, abs=0.05)


def test_a_wall_wider_than_the_view_has_no_crossover_point():
    """A wall across the view: its ends are on the outermost beams (unresolved); the sweep
    sees no crossover point, and the straight line to the target is blocked."""
    s, m = _sensor(max_range_m=20.0), _manager(max_range_m=20.0)
    wall = [(4.0, -10.0 + 0.8 * i, 0.35) for i in range(26)]  # 0.1 m apart: one contour
    _feed(m, s, wall, [(0.0, 0.0, 0.0)] * 2)
    assert len(m.shapes) == 1 and m.shapes[0].kind == "chain"
    assert m.candidates == []
    ctx = m.context(0.5, "read_contour", (0.0, 0.0), (10.0, 0.0))
    assert ctx["crossover_points"] == 0


def test_gaps_are_offered_only_when_wide_and_safe():
    s = _sensor(noise_std_m=0.0)
    wide = _manager()
    _feed(wide, s, [(5.0, 1.5, 0.5), (5.0, -1.5, 0.5)], [(0.0, 0.0, 0.0)] * 2)
    assert [c.kind for c in wide.candidates] == ["right", "gap", "left"]
    gap = wide.candidates[1].point
    assert abs(gap[1]) < 0.2 and abs(gap[0] - 4.6) < 0.6
    # 0.4 m apart: one contour (link 2 max(d_s, margin) = 1 m), no gap
    narrow = _manager()
    _feed(narrow, s, [(5.0, 0.7, 0.5), (5.0, -0.7, 0.5)], [(0.0, 0.0, 0.0)] * 2)
    assert [c.kind for c in narrow.candidates] == ["right", "left"]
    assert len(narrow.shapes) == 1 and narrow.shapes[0].kind == "chain"


def test_the_operating_area_drops_crossover_points_outside_it():
    s = _sensor(noise_std_m=0.0)
    m = _manager(area=(0.0, 10.0, -0.5, 5.0))
    _feed(m, s, [(5.0, 0.0, 0.6)], [(0.0, 0.0, 0.0)] * 2)
    assert [c.kind for c in m.candidates] == ["left"]


def test_crossover_by_minimum_cost_with_hysteresis():
    s = _sensor(noise_std_m=0.0)
    m = _manager()
    _feed(m, s, [(5.0, 0.2, 0.6)], [(0.0, 0.0, 0.0)] * 2)      # a bit left of the line: right is shorter
    target = (10.0, 0.0)
    dist = lambda p: math.hypot(target[0] - p[0], target[1] - p[1])   # noqa: E731
    p = m.crossover_target((0.0, 0.0), target, dist, 1.0, t=1.0)
    assert p is not None and p[1] < 0 and m.chosen.kind == "right"
    # a cost that favours the left by 5 %: the choice is kept; by 50 %: it switches
    left = [c for c in m.candidates if c.kind == "left"][0].point
    right = m.chosen.point
    base = {left: 10.0, right: 10.0}
    jr = math.hypot(*right) + base[right]
    base[left] = jr * 0.97 - math.hypot(*left)
    m._v_cache.clear()            # V from a point to a target is cached (it is a table lookup); a new V here
    assert m.crossover_target((0.0, 0.0), target, lambda q: base[q], 1.0, t=1.5) == right
    base[left] = jr * 0.5 - math.hypot(*left)
    m._v_cache.clear()
    assert m.crossover_target((0.0, 0.0), target, lambda q: base[q], 1.0, t=2.0) == left
    assert [k for *_, k in m.choices] == ["right", "left"]
    # an open line to the target: no crossover point is flown
    assert m.crossover_target((5.0, 3.0), (10.0, 3.0), dist, 1.0) is None


def test_unknown_cost_falls_back_to_distance_and_nothing_raises_on_bad_returns():
    m = _manager()
    bad = [RangeReturn(0.0, 1.0, (math.nan, 0.0), 0.0), RangeReturn(0.1, 1.0, (math.inf, 1.0), 0.0)]
    m.sweep(bad, (0.0, 0.0, 0.0), 0.0)
    assert m.shapes == [] and m.candidates == []
    s = _sensor(noise_std_m=0.0)
    _feed(m, s, [(5.0, 0.0, 0.6)], [(0.0, 0.0, 0.0)] * 2, t0=1.0)
    assert m.crossover_target((0.0, 0.0), (10.0, 0.0), lambda p: math.nan, 1.0) is not None


def test_polyline_chain_is_a_solid_wall_covering_the_polyline():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = np.cumsum(rng.normal(0, 0.6, (rng.integers(2, 30), 2)), axis=0)
        ch = polyline_chain(pts, pad_m=0.05)
        # every point of the polyline (sampled densely) lies within a circle of the chain
        seg = np.concatenate([np.linspace(a, b, 25) for a, b in zip(pts[:-1], pts[1:])])
        d = np.hypot(seg[:, None, 0] - ch[None, :, 0], seg[:, None, 1] - ch[None, :, 1]) - ch[None, :, 2]
        assert d.min(axis=1).max() <= 1e-9
        # neighbouring circles overlap (no gap even with no margin)
        step = np.hypot(*np.diff(ch[:, :2], axis=0).T)
        assert np.all(step <= ch[:-1, 2] + ch[1:, 2] + 1e-9)
    assert polyline_chain([(1.0, 2.0)], pad_m=0.2).tolist() == [[1.0, 2.0, 0.2]]
    assert polyline_chain(np.zeros((0, 2))).shape == (0, 3)


def test_step_masks_a_contour_and_refuses_a_bad_one(small_tables):
    from asmpc.online import Controller
    from asmpc.online.decision import Status
    c = Controller(small_tables, budget_us=1e7)
    wall = np.column_stack([np.full(40, 1.2), np.linspace(-4, 4, 40)])
    free = c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0))
    d = c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), contours=[wall])
    assert free.status == Status.OK and d.status in (Status.OK, Status.MARGIN_RELAXED, Status.ALL_BLOCKED)
    assert free.predicted_state[0] > 1.2                     # without the wall it crosses x = 1.2
    assert d.predicted_state[0] < 1.2                        # with it, it does not
    for bad in (5, [[1.0, 2.0, 3.0]], [[(0.0, math.nan)]], [[(1e9, 0.0)]], [[]]):
        r = c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), contours=bad)
        assert r.status == Status.INVALID_OBSTACLES and "contour" in r.message, (bad, r.message)


def test_a_contour_is_masked_the_same_from_the_cache_and_a_moved_one_is_not_stale(small_tables):
    """The step keeps each contour's chain and enclosing circle (Controller._contour_shapes):
    the same contour again gives the same decision as a fresh controller; a contour moved by
    a hair is a new one; the cache stays bounded."""
    from asmpc.online import Controller
    from asmpc.online.contour_circles import enclosing_circle, polyline_chain
    c = Controller(small_tables, budget_us=1e7)
    wall = np.column_stack([np.full(40, 1.2), np.linspace(-4, 4, 40)])
    s, t = (0.0, 0.0, 0.0), (6.0, 0.0, 0.0)
    a, b = c.step(s, t, contours=[wall]), c.step(s, t, contours=[wall])
    fresh = Controller(small_tables, budget_us=1e7).step(s, t, contours=[wall])
    assert a.index == b.index == fresh.index and a.status == b.status == fresh.status
    moved = wall + np.array([1.5, 0.0])
    chains, encl = c._contour_shapes([wall, moved])
    np.testing.assert_array_equal(chains, np.vstack([polyline_chain(wall), polyline_chain(moved)]))
    np.testing.assert_allclose(encl, [enclosing_circle(wall), enclosing_circle(moved)])
    for k in range(3 * Controller.CONTOUR_CACHE):
        c._contour_shapes([wall + k * 1e-3])
    assert len(c._contours) <= Controller.CONTOUR_CACHE


def test_manager_modules_follow_the_runtime_dependency_rule():
    code = ("import sys, asmpc.online.obstacle_manager, asmpc.online.contours, asmpc.online.automata.system; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'jax', 'scipy', 'osqp', 'click', 'matplotlib'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


def test_endless_or_huge_contour_inputs_are_refused_not_followed():
    import itertools
    import time
    from asmpc.online.inputs import parse_contours
    t0 = time.perf_counter()
    out, why = parse_contours(itertools.repeat([(0.0, 1.0), (1.0, 1.0)]))
    assert out is None and "more than 1000 contours" in why
    out, why = parse_contours([np.zeros((60_000, 2)), np.zeros((60_000, 2))])
    assert out is None and "vertices" in why
    assert time.perf_counter() - t0 < 5.0
    assert parse_contours(None) == (None, None) and parse_contours([]) == (None, None)


def test_contours_are_refused_by_the_obstacles_rules_not_coerced():
    """parse_contours (what step(..., contours=) and prepare_contours read): bools, strings,
    complex, masked or object arrays are refused as for obstacles (a stranger trial found them
    coerced); any iterable of points is a contour, a generator too."""
    import numpy as np
    from asmpc.online.inputs import parse_contours
    for bad in ([[(True, 1.0), (1.0, 2.0)]], [[("4", 1.0)]], [np.array([[1 + 1j, 2.0]])],
                [np.ma.array([[1.0, 2.0]], mask=[[True, False]])], [np.array([[1.0, None]], dtype=object)],
                "abc", [[(1.0, 2.0, 3.0)]]):
        got, why = parse_contours(bad)
        assert got is None and why, bad
    got, why = parse_contours([((float(i), 0.0) for i in range(5)), [(0, 1), (2, 3)], np.array([[1, 2]])])
    assert why is None and [g.shape for g in got] == [(5, 2), (2, 2), (1, 2)]
    assert all(g.dtype == np.float64 for g in got)
