"""The formation term of Controller.step (issue 13): Σ w |p_end − a|² at the cloud's end points."""

import math

import numpy as np
import pytest


def _world_ends(c, s):
    pts = c._slice.paths[:, -1]
    cs, sn = math.cos(s[2]), math.sin(s[2])
    return np.column_stack([s[0] + cs * pts[:, 0] - sn * pts[:, 1], s[1] + sn * pts[:, 0] + cs * pts[:, 1]])


def test_a_dominant_attractor_picks_the_cloud_point_nearest_it(small_tables):
    from asmpc.online import Controller
    c = Controller(small_tables, budget_us=1e7)
    s = (0.3, -0.2, 0.4)
    ends = _world_ends(c, s)
    for a in ((1.0, 2.0), (-0.5, 0.7), (2.0, -1.0)):
        d = c.step(s, (6.0, 0.0, 0.0), formation=[(a[0], a[1], 1e6)])
        assert d.status.value == "ok"
        near = np.hypot(ends[:, 0] - a[0], ends[:, 1] - a[1])
        assert np.hypot(d.predicted_state[0] - a[0], d.predicted_state[1] - a[1]) == pytest.approx(near.min(),
                                                                                                    abs=1e-9)


def test_zero_weight_or_no_attractor_changes_nothing_and_the_cost_adds_exactly(small_tables):
    from asmpc.online import Controller
    c = Controller(small_tables, budget_us=1e7)
    s, t = (0.0, 0.0, 0.0), (6.0, 1.0, 0.0)
    base = c.step(s, t)
    for f in ([], [(3.0, 3.0, 0.0)]):
        d = c.step(s, t, formation=f)
        assert d.index == base.index and d.value == pytest.approx(base.value)
    # J grows by exactly Δw |p_end − a|² at a fixed chosen point
    a, w1, w2 = (2.0, 2.0), 0.3, 0.3001
    d1 = c.step(s, t, formation=[(a[0], a[1], w1)])
    d2 = c.step(s, t, formation=[(a[0], a[1], w2)])
    assert d1.index == d2.index
    e = _world_ends(c, s)[c._inv_order[d1.index]]
    assert d2.value - d1.value == pytest.approx((w2 - w1) * ((e[0] - a[0]) ** 2 + (e[1] - a[1]) ** 2), rel=1e-6)
    # and the term moved the choice towards the attractor
    assert np.hypot(*(e - a)) <= np.hypot(*(_world_ends(c, s)[c._inv_order[base.index]] - a)) + 1e-12


@pytest.mark.parametrize("bad", [[(1.0, math.nan, 1.0)], [(1.0, 2.0, -1.0)], "abc", [(1.0, 2.0)], 5])
def test_bad_attractors_get_the_fallback(small_tables, bad):
    from asmpc.online import Controller, Status
    d = Controller(small_tables).step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), formation=bad)
    assert d.status is Status.INVALID_FORMATION and d.is_fallback


def test_the_fast_path_scores_exactly_the_direct_sum_and_decides_as_the_general_path(small_tables):
    """Without obstacles the formation term runs on the fast path (W |p − ā|² + spread, body
    frame); with a far obstacle (which changes nothing) the general path runs. Both must pick the
    same point with J = values + Σ w |p_end − a|² computed directly, under a current too, and far
    from the origin (no cancellation)."""
    from asmpc.online import Controller
    c = Controller(small_tables, budget_us=1e7)
    rng = np.random.default_rng(3)
    for k in range(40):
        off = 1e5 if k % 4 == 0 else 0.0
        s = (off + rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3))
        t = (s[0] + rng.uniform(3, 6), s[1] + rng.uniform(-2, 2), 0.0)
        att = [(s[0] + rng.uniform(-1, 3), s[1] + rng.uniform(-2, 2), float(rng.choice([0.0, 0.5, 5.0, 20.0])))
               for _ in range(int(rng.integers(1, 4)))]
        cur = None if k % 2 else (float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)))
        fast = c.step(s, t, current=cur, formation=att)
        far = (s[0] - 500.0, s[1] + 500.0, 1.0)
        general = c.step(s, t, obstacles=[far], current=cur, formation=att)
        assert fast.status.value == general.status.value == "ok"
        assert fast.index == general.index
        assert fast.value == pytest.approx(general.value, rel=1e-12, abs=1e-9)
        # the direct sum at the chosen point
        plain = c.step(s, t, current=cur)
        ends = _world_ends(c, s)
        if cur is not None:
            ends = ends + np.asarray(cur) * c._delta_s
        i, j = c._order_list.index(fast.index), c._order_list.index(plain.index)   # controller order
        direct = sum(w * ((ends[:, 0] - x) ** 2 + (ends[:, 1] - y) ** 2) for x, y, w in att)
        assert plain.status.value == "ok"
        tol = 1e-9 + 1e-12 * abs(fast.value)
        assert fast.value - direct[i] >= plain.value - tol          # its cost + V, no better than the best
        assert fast.value <= plain.value + direct[j] + tol          # no worse than the plain choice with its term
