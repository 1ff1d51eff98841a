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
