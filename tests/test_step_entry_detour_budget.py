"""The step's three issue-7 pieces: finishing inside the horizon, detours around on-line
obstacles, and one deadline over the whole step."""

import math

import numpy as np
import pytest

from asmpc.online import Controller, Status
from asmpc.online.cloud_order import coarse_to_fine_order
from asmpc.online.entry import path_running_cost
from asmpc.online.obstacles import DetourCost, cost_per_metre

TARGET = (3.0, 2.0, 1.0)


def test_detour_length_closed_form():
    """From (-2, 0) to (2, 0) around the unit disk: two tangents of √3 and an arc of π/3."""
    det = DetourCost(np.array([-2.0]), np.array([0.0]), np.array([0.0]), reach=0.0, cost_per_m=1.0)
    det.add(0.0, 0.0, 1.0, 2.0, 0.0)
    assert det.penalty[0] == pytest.approx(2 * math.sqrt(3) + math.pi / 3 - 4.0, abs=1e-12)
    # a line that misses the disk costs nothing; the cost scales with cost_per_m
    det2 = DetourCost(np.array([-2.0, -2.0]), np.array([1.5, 0.0]), np.array([0.0, 0.0]), reach=0.0, cost_per_m=3.0)
    det2.add(0.0, 0.0, 1.0, 2.0, 1.5)
    assert det2.penalty[0] == 0.0 and det2.penalty[1] > 0.0


def test_detour_matches_a_polygonal_shortest_path():
    """Against a brute-force shortest path: tangent-free check by walking a fine polygon of the
    circle (the shortest path around a convex obstacle hugs its boundary)."""
    rng = np.random.default_rng(3)
    R = 1.0
    th = np.linspace(0, 2 * np.pi, 20001)
    circle = np.column_stack([np.cos(th), np.sin(th)]) * R
    for _ in range(20):
        a = rng.uniform(-4, -1.5, 2) * [1, 0.5]
        b = rng.uniform(1.5, 4, 2) * [1, 0.5]
        if np.hypot(*a) <= R or np.hypot(*b) <= R:
            continue
        det = DetourCost(np.array([a[0]]), np.array([a[1]]), np.array([0.0]), reach=0.0, cost_per_m=1.0)
        det.add(0.0, 0.0, R, b[0], b[1])
        d = b - a
        s = np.clip(-(a @ d) / (d @ d), 0, 1)
        if np.hypot(*(a + s * d)) >= R:
            assert det.penalty[0] == 0.0
            continue
        # tangent points from a and b: (c - a) ⊥ c on the circle, within the polygon's resolution
        best = math.inf
        ta = np.flatnonzero(np.abs(np.einsum("ij,ij->i", circle - a, circle)) < 2e-3)
        tb = np.flatnonzero(np.abs(np.einsum("ij,ij->i", circle - b, circle)) < 2e-3)
        for i in ta:
            for j in tb:
                arc = abs(th[i] - th[j])
                arc = min(arc, 2 * np.pi - arc)
                best = min(best, np.hypot(*(circle[i] - a)) + R * arc + np.hypot(*(circle[j] - b)))
        assert det.penalty[0] == pytest.approx(best - np.hypot(*d), abs=2e-3)


def test_barrier_only_inside_the_inflated_disk_and_larger_when_heading_in():
    ex = np.array([1.5, 0.5, 0.5])
    ey = np.zeros(3)
    eth = np.array([0.0, math.pi, 0.0])       # point 1 heads at the centre (0, 0), point 2 away
    det = DetourCost(ex, ey, eth, reach=0.0, cost_per_m=1.0)
    det.add(0.0, 0.0, 1.0, 10.0, 0.0)          # target far to the right: point 0's line misses the disk
    pen = det.penalty
    assert pen[0] == 0.0                       # outside R
    # same position, so the same detour; the barrier (R - |p - c|)(1 + inward) differs by 0.5
    assert pen[1] - pen[2] == pytest.approx((1.0 - 0.5) * 2.0 - (1.0 - 0.5) * 1.0, abs=1e-12)
    assert pen[2] > 0.0


def test_cost_per_metre_of_the_default_table(default_build):
    from asmpc.online import load_tables
    t = load_tables(default_build.path)
    c = cost_per_metre(t.grid, t.V, t.v_max, 0.25)
    # time-optimal at 1 m/s with a time weight of 1: about one cost unit per metre, never above
    assert 0.9 <= c <= 1.01


def test_path_running_cost_reconstructs_the_stored_cost(small_tables):
    t = small_tables
    cum = path_running_cost(t.cloud_controls, t.attrs["/value"]["running_cost_json"], t.segment_s,
                            t.cloud_paths.shape[1], t.cloud_cost)
    assert cum.shape == t.cloud_paths.shape[:2]
    np.testing.assert_allclose(cum[:, -1], t.cloud_cost, rtol=1e-12)
    assert np.all(np.diff(cum, axis=1) > 0) and np.all(cum[:, 0] == 0)


def test_coarse_to_fine_order_is_a_permutation_and_prefixes_spread():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (500, 3))
    order = coarse_to_fine_order(pts)
    assert sorted(order.tolist()) == list(range(500))
    # the first 50 points cover the set far better than 50 random ones
    def cover(idx):
        d = np.linalg.norm(pts[:, None, :] - pts[None, idx, :], axis=2)
        return d.min(axis=1).max()
    assert cover(order[:50]) < 0.8 * cover(rng.permutation(500)[:50])


def test_a_path_entering_the_target_part_way_is_flown_until_entry(small_tables):
    ctl = Controller(small_tables, budget_us=1e7)
    tol_p = small_tables.target["position_tolerance_m"]
    # 0.6 m straight behind the target, heading at it: entering at speed takes under Δ
    s = (TARGET[0] - 0.6 * math.cos(TARGET[2]), TARGET[1] - 0.6 * math.sin(TARGET[2]), TARGET[2])
    d = ctl.step(s, TARGET)
    assert d.status is Status.OK and d.hold_s < small_tables.delta_s and "enters the target" in d.message
    # the predicted state (the path's state at entry) is inside the target set
    assert math.hypot(d.predicted_state[0] - TARGET[0], d.predicted_state[1] - TARGET[1]) <= tol_p + 1e-9
    n = len(d.controls)
    assert n <= small_tables.cloud_controls.shape[1]
    np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index][:n])
    # its value is the running cost up to entry (V = 0 there): below the full path's cost
    assert d.value < small_tables.cloud_cost[d.index]


def test_replan_period_shortens_every_decision(small_tables):
    t = small_tables
    sample = t.delta_s / (t.cloud_paths.shape[1] - 1)
    ctl = Controller(t, replan_s=t.segment_s, budget_us=1e7)
    d = ctl.step((0.0, 0.0, 0.0), TARGET)
    assert d.hold_s == pytest.approx(t.segment_s) and len(d.controls) == 1
    with pytest.raises(ValueError):
        Controller(t, replan_s=sample * 0.5)
    with pytest.raises(ValueError):
        Controller(t, replan_s=t.delta_s * 2)


def test_obstacles_are_masked_nearest_first_and_a_short_budget_says_so(small_tables):
    rng = np.random.default_rng(5)
    obs = np.column_stack([rng.uniform(-3, 3, 400), rng.uniform(-3, 3, 400), np.full(400, 0.05)])
    obs = obs[np.hypot(obs[:, 0], obs[:, 1]) > 0.6]
    big = Controller(small_tables, budget_us=1e7).step((0.0, 0.0, 0.0), TARGET, obs)
    assert big.status in (Status.OK, Status.MARGIN_RELAXED, Status.ALL_BLOCKED)
    tight = Controller(small_tables, budget_us=50.0)
    for _ in range(3):                                    # let its time estimates settle
        d = tight.step((0.0, 0.0, 0.0), TARGET, obs)
    assert d.status is Status.BUDGET_EXCEEDED and "obstacles in reach masked" in d.message
    # the masked obstacles were the nearest: the decision keeps clear of the closest ones
    near = obs[np.argsort(np.hypot(obs[:, 0], obs[:, 1]) - obs[:, 2])[:1]]
    if d.index >= 0:
        p = small_tables.cloud_paths[d.index, 1:, :2]
        assert np.hypot(p[:, 0] - near[0, 0], p[:, 1] - near[0, 1]).min() > near[0, 2]


def test_a_step_past_its_budget_is_never_ok(small_tables):
    ctl = Controller(small_tables, budget_us=1.0)
    rng = np.random.default_rng(2)
    for _ in range(50):
        s = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3))
        d = ctl.step(s, TARGET, [(s[0] + 2.0, s[1], 0.5)])
        if d.elapsed_us > ctl.budget_us:
            assert d.status is not Status.OK


def test_a_per_call_budget_only_shrinks_the_step_and_never_raises(small_tables):
    """step(..., budget_us=) is the decision's time left after the caller's own work (issue 11:
    the automata before the step); it can only lower the controller's budget."""
    from asmpc.online import Controller
    c = Controller(small_tables, budget_us=1e6)
    s, t = (0.0, 0.0, 0.0), (6.0, 1.0, 0.0)
    obs = [(3.0, 0.5, 0.6), (2.0, -1.5, 0.4)]
    base = c.step(s, t, obs)
    assert base.status.value == "ok"
    for same in (None, float("nan"), 1e9, "not a number", object()):
        d = c.step(s, t, obs, budget_us=same)
        assert d.status.value == "ok" and d.index == base.index and d.value == base.value
    for tiny, said in ((0.0, "budget 0 us"), (-5.0, "budget 0 us"), (1.0, "budget 1 us")):
        d = c.step(s, t, obs, budget_us=tiny)
        assert d.status.value == "budget_exceeded" and d.message.startswith(said)
        assert "detours around 0 of 2 obstacles" in d.message      # work was cut, a decision still made
        assert len(d.controls) and d.index >= 0
    assert c.step(s, t, obs).index == base.index               # the next call has the full budget again
