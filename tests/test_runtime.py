"""The online step: decisions, SE(2) transform, obstacles, budget, statused fallbacks."""

import json
import math

import numpy as np
import pytest

from asmpc.numerics import simplex_interpolate
from asmpc.online import Controller, Status

TARGET = (3.0, 2.0, 1.0)


@pytest.fixture(scope="module")
def ctl(small_tables):
    return Controller(small_tables, budget_us=1e7)   # no budget cut on a loaded machine (tested apart)


def _to_target_frame(tables, state, target, p):
    x, y, th = state
    wx = x + np.cos(th) * p[..., 0] - np.sin(th) * p[..., 1]
    wy = y + np.sin(th) * p[..., 0] + np.cos(th) * p[..., 1]
    wth = th + p[..., 2]
    tx, ty, tth = target
    ex = np.cos(tth) * (wx - tx) + np.sin(tth) * (wy - ty)
    ey = -np.sin(tth) * (wx - tx) + np.cos(tth) * (wy - ty)
    eth = (wth - tth + np.pi) % (2 * np.pi) - np.pi
    return ex, ey, eth


def _brute_force(tables, state, target, blocked=None, entry=True):
    """Reference: move every cloud point to the world, then to the target frame, evaluate V;
    a path with a sample (after the start) inside the target set scores its running cost up
    to the first such sample (the cost rate of a control is time + Σ w u², constant per segment)."""
    ex, ey, eth = _to_target_frame(tables, state, target, tables.cloud_points)
    J = tables.cloud_cost + simplex_interpolate(tables.V, tables.grid, np.column_stack([ex, ey, eth]))
    if entry:
        tol_p, tol_h = tables.target["position_tolerance_m"], tables.target["heading_tolerance_rad"]
        px, py, pth = _to_target_frame(tables, state, target, tables.cloud_paths)
        inside = (np.hypot(px, py) <= tol_p) & (np.abs(pth) <= tol_h)
        inside[:, 0] = False
        S, K = tables.cloud_paths.shape[1], tables.cloud_controls.shape[1]
        sub = (S - 1) // K
        w = np.asarray(json.loads(tables.attrs["/value"]["running_cost_json"])["control"])
        rate = 1.0 + (w * tables.cloud_controls ** 2).sum(-1)              # (N, K) per second
        step_cost = np.repeat(rate, sub, axis=1) * tables.segment_s / sub
        cum = np.concatenate([np.zeros((len(J), 1)), np.cumsum(step_cost, axis=1)], axis=1)
        for i in np.flatnonzero(inside.any(axis=1)):
            J[i] = cum[i, int(np.argmax(inside[i]))]
    if blocked is not None:
        J = np.where(blocked, np.inf, J)
    return J


def test_step_picks_the_argmin_of_cost_plus_value(ctl, small_tables):
    rng = np.random.default_rng(0)
    entering = 0
    for k in range(60):
        if k % 3:
            s = (rng.uniform(-3, 6), rng.uniform(-3, 5), rng.uniform(-np.pi, np.pi))
        else:                                    # near the target: paths that enter it part-way
            s = (TARGET[0] + rng.uniform(-1.5, 1.5), TARGET[1] + rng.uniform(-1.5, 1.5),
                 TARGET[2] + rng.uniform(-0.8, 0.8))
        d = ctl.step(s, TARGET)
        assert d.status is Status.OK
        J = _brute_force(small_tables, s, TARGET)
        # the argmin (paths sharing their first segment tie when they enter during it)
        assert J[d.index] == pytest.approx(J.min(), abs=1e-9) and d.value == pytest.approx(J.min(), abs=1e-9)
        if d.hold_s == pytest.approx(small_tables.delta_s):
            np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index])
            p = small_tables.cloud_points[d.index]
            assert d.predicted_state[0] == pytest.approx(s[0] + math.cos(s[2]) * p[0] - math.sin(s[2]) * p[1])
        else:                                    # enters the target part-way: controls up to entry
            entering += 1
            n = len(d.controls)
            np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index][:n])
            assert (n - 1) * small_tables.segment_s < d.hold_s <= n * small_tables.segment_s + 1e-12
    assert entering >= 1                         # the suite exercises both kinds of decision


def test_decision_is_invariant_under_a_rigid_motion_of_state_and_target(ctl):
    """SE(2) invariance: moving state and target together changes nothing but the frame."""
    s, t = np.array([0.5, -1.0, 0.3]), np.array(TARGET)
    d0 = ctl.step(s, t)
    a, off = 0.7, np.array([10.0, -4.0])
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    s1 = np.r_[R @ s[:2] + off, s[2] + a]
    t1 = np.r_[R @ t[:2] + off, t[2] + a]
    d1 = ctl.step(s1, t1)
    assert d1.index == d0.index and d1.value == pytest.approx(d0.value, abs=1e-9)


def test_obstacles_mask_points_whose_path_enters_them(small_tables):
    ctl = Controller(small_tables, obstacle_margin_m=0.0, detours=False, budget_us=1e7)
    s = (0.0, 0.0, 0.0)
    free = ctl.step(s, TARGET)
    ox, oy = free.predicted_state[:2]
    obs = [(ox, oy, 0.3)]
    d = ctl.step(s, TARGET, obs)
    assert d.status is Status.OK and d.index != free.index
    p = small_tables.cloud_paths[d.index]            # body frame == world frame at s = 0
    assert np.all(np.hypot(p[:, 0] - ox, p[:, 1] - oy) > 0.3)
    blocked = np.any(np.hypot(small_tables.cloud_paths[:, :, 0] - ox, small_tables.cloud_paths[:, :, 1] - oy) <= 0.3,
                     axis=1)
    assert d.index == int(np.argmin(_brute_force(small_tables, s, TARGET, blocked)))


def _unorder(order, a):
    out = np.empty_like(a)
    out[order] = a
    return out


def test_mask_equals_its_definition_on_random_states_and_obstacles(small_tables):
    """kept/hit/clearance of the in-place mask against the definition, sample by sample:
    hit = a sample (after the start) within r; kept = within r + min(margin, now)."""
    margin = 0.5
    ctl = Controller(small_tables, obstacle_margin_m=margin)
    rng = np.random.default_rng(7)
    paths = small_tables.cloud_paths[:, 1:, :2]
    checked = 0
    for _ in range(60):
        s = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi))
        obs = np.column_stack([s[0] + rng.uniform(-3, 3, 3), s[1] + rng.uniform(-3, 3, 3), rng.uniform(0, 1, 3)])
        got = ctl._mask(s, obs, margin)
        c, sn = math.cos(s[2]), math.sin(s[2])
        wx = s[0] + c * paths[..., 0] - sn * paths[..., 1]
        wy = s[1] + sn * paths[..., 0] + c * paths[..., 1]
        dist = np.stack([np.hypot(wx - ox, wy - oy) - r for ox, oy, r in obs])        # (K, N, S)
        now = np.hypot(obs[:, 0] - s[0], obs[:, 1] - s[1]) - obs[:, 2]
        reach = ctl._reach
        in_reach = now + obs[:, 2] <= obs[:, 2] + margin + reach
        if not in_reach.any():
            assert got is None
            continue
        d = dist[in_reach]
        hit = (d.min(axis=2) <= 0).any(axis=0)
        kept = hit | (d.min(axis=2) < np.minimum(margin, now[in_reach])[:, None]).any(axis=0)
        blocked, got_hit, clearance, done, n_reach = got
        assert done == n_reach == int(in_reach.sum())
        order = ctl._order                       # the controller's cloud order -> the artifact's
        blocked, got_hit = _unorder(order, blocked), _unorder(order, got_hit)
        np.testing.assert_array_equal(got_hit, hit)
        np.testing.assert_array_equal(blocked, kept)
        along, end = (_unorder(order, a) for a in clearance())
        np.testing.assert_allclose(along, d.min(axis=2).min(axis=0), atol=1e-9)
        np.testing.assert_allclose(end, d[:, :, -1].min(axis=0), atol=1e-9)
        checked += 1
    assert checked > 30


def _assert_fallback(d, status, tables):
    assert d.status is status and d.is_fallback and d.index == -1 and d.value == math.inf
    np.testing.assert_array_equal(d.controls, tables.fallback_controls)
    assert d.message


@pytest.mark.parametrize("state", [(np.nan, 0, 0), (0, np.inf, 0), (0, 0, -np.inf), (1, 2), "abc", None,
                                   (1, 2, 3, 4), [[1, 2, 3]]])
def test_bad_states_get_a_statused_fallback(ctl, small_tables, state):
    _assert_fallback(ctl.step(state, TARGET), Status.INVALID_STATE, small_tables)


@pytest.mark.parametrize("target", [(np.nan, 0, 0), (0, 0), None])
def test_bad_targets_get_a_statused_fallback(ctl, small_tables, target):
    _assert_fallback(ctl.step((0, 0, 0), target), Status.INVALID_TARGET, small_tables)


@pytest.mark.parametrize("obs", [[(1, 1)], [(np.nan, 1, 1)], [(1, 1, -1)], "xyz"])
def test_bad_obstacles_get_a_statused_fallback(ctl, small_tables, obs):
    _assert_fallback(ctl.step((0, 0, 0), TARGET, obs), Status.INVALID_OBSTACLES, small_tables)


def test_state_outside_the_table_gets_a_fallback_with_a_prediction(ctl, small_tables):
    d = ctl.step((500.0, 0.0, 0.0), TARGET)
    _assert_fallback(d, Status.OUT_OF_TABLE, small_tables)
    fp = small_tables.fallback_point
    np.testing.assert_allclose(d.predicted_state, [500.0 + fp[0], fp[1], fp[2]], atol=1e-12)


def test_paths_keep_the_clearance_margin_and_it_is_relaxed_only_when_needed(small_tables):
    ctl = Controller(small_tables, obstacle_margin_m=0.5, budget_us=1e7)
    s = (0.0, 0.0, 0.0)
    ox, oy = ctl.step(s, TARGET).predicted_state[:2]
    d = ctl.step(s, TARGET, [(ox, oy, 0.3)])
    p = small_tables.cloud_paths[d.index]
    assert d.status is Status.OK and np.hypot(p[:, 0] - ox, p[:, 1] - oy).min() > 0.3 + 0.5
    # the vehicle starts inside the margin zone of an obstacle just behind it: not blocked
    d = ctl.step(s, TARGET, [(-0.5, 0.0, 0.2)])
    assert d.status is Status.OK and "relaxed" not in d.message
    # facing an obstacle 3 m ahead with a 5 m margin: every path (speed >= α) approaches it,
    # none touches it, so the margin is relaxed and the radius alone is kept
    wide = Controller(small_tables, obstacle_margin_m=5.0, budget_us=1e7)
    d = wide.step(s, TARGET, [(3.0, 0.0, 0.5)])
    assert d.status is Status.MARGIN_RELAXED and d.margin_relaxed and "relaxed" in d.message
    p = small_tables.cloud_paths[d.index]
    assert np.hypot(p[:, 0] - 3.0, p[:, 1]).min() > 0.5
    # the clearance kept is reported (half, a quarter of the margin, or 0) and the path keeps it
    assert d.clearance_kept_m in (2.5, 1.25, 0.0) and f"relaxed to {d.clearance_kept_m:g} m" in d.message
    assert np.hypot(p[:, 0] - 3.0, p[:, 1]).min() >= 0.5 + d.clearance_kept_m - 1e-9
    assert ctl.step(s, TARGET).clearance_kept_m is None


def test_cloud_fully_blocked_flies_the_clearest_path(ctl, small_tables):
    # a closed ring of circles around the vehicle (outside all of them) that every path enters
    ring = [(0.9 * math.cos(a), 0.9 * math.sin(a), 0.6) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    d = ctl.step((0, 0, 0), TARGET, ring)
    assert d.status is Status.ALL_BLOCKED and d.is_fallback and d.value == math.inf and d.index >= 0
    # the path whose closest approach (after the start) keeps farthest from every surface,
    # ties broken by the clearance of its end point
    P = small_tables.cloud_paths[:, 1:, :2]
    clear = np.min([np.hypot(P[..., 0] - ox, P[..., 1] - oy) - r for ox, oy, r in ring], axis=0)   # (N, S-1)
    assert (clear.min(axis=1) < 0).all()                     # the ring does block every path
    best = np.lexsort((-clear[:, -1], -clear.min(axis=1)))[0]
    assert clear[d.index].min() == pytest.approx(clear[best].min())
    assert clear[d.index, -1] == pytest.approx(clear[best, -1])
    np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index])


def test_budget_exhausted_returns_best_so_far(small_tables):
    c = Controller(small_tables, budget_us=1e-3, chunk_size=10)
    d = c.step((0.0, 0.0, 0.0), TARGET)
    assert d.status is Status.BUDGET_EXCEEDED and not d.is_fallback
    assert d.evaluated == 10                     # stopped after the first chunk
    J = _brute_force(small_tables, (0.0, 0.0, 0.0), TARGET)
    first = c._order[:10]                        # the first chunk of the coarse-to-fine order
    assert d.index == int(first[np.argmin(J[first])])


def test_internal_errors_are_caught_and_statused(small_tables):
    c = Controller(small_tables)
    c._full = c._parts = None                    # sabotage: the evaluator will raise
    d = c.step((0.0, 0.0, 0.0), TARGET)
    assert d.status is Status.INTERNAL_ERROR and "Error" in d.message and d.is_fallback


def test_value_query(ctl):
    assert ctl.value(TARGET, TARGET) == 0.0
    assert ctl.value((0, 0, 0), TARGET) > 0
    assert math.isnan(ctl.value((np.nan, 0, 0), TARGET)) and math.isnan(ctl.value((900, 0, 0), TARGET))


def test_decisions_cannot_corrupt_the_tables(ctl, small_tables):
    d = ctl.step((0.0, 0.0, 0.0), TARGET)
    with pytest.raises(ValueError):
        d.controls[0, 0] = 99.0
    assert not small_tables.V.flags.writeable and not small_tables.cloud_points.flags.writeable


def test_values_is_value_for_many_states_at_once(small_tables):
    """Controller.values (the crossover choice's batched V): the same numbers as value(), NaN
    for invalid rows and states outside the table, all NaN for a bad target; never raises."""
    import math
    from asmpc.online import Controller
    c = Controller(small_tables)
    rng = np.random.default_rng(5)
    S = np.column_stack([rng.uniform(-8, 8, 300), rng.uniform(-8, 8, 300), rng.uniform(-10, 10, 300)])
    S[3, 0], S[5, 1], S[7, 2] = 1e6, np.nan, np.inf
    for tg in ((4.0, 0.5, 0.0), (-2.0, 3.0, 2.9), (0.0, 0.0, -math.pi)):
        one = np.array([c.value(s, tg) for s in S])
        many = c.values(S, tg)
        assert np.array_equal(np.isnan(one), np.isnan(many)) and 0 < np.isnan(one).sum() < len(S)
        np.testing.assert_array_equal(one[~np.isnan(one)], many[~np.isnan(many)])
    assert np.isnan(c.values(S[:4], (0.0, 0.0))).all()                 # a bad target
    assert np.isnan(c.values([[1.0, 2.0]], (0.0, 0.0, 0.0))).all()      # wrong width
    assert np.isnan(c.values("not states", (0.0, 0.0, 0.0))).all()
    assert c.values(np.zeros((0, 3)), (0.0, 0.0, 0.0)).shape == (0,)
