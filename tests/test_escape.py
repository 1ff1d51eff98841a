"""Issue 11: the escape test at the cloud's end points (asmpc/online/escape.py) on constructed
clouds, its place in the step, and the obstacle manager's changes that go with it (the contour
reading judged on what is in view, the flanks of chains)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asmpc.online.escape import MANEUVERS, EscapeManeuvers, clear_fraction, corner_weights

SAMPLES = 31                       # path samples per horizon (30 intervals)


def _unicycle_cloud(delta=2.0, speeds=(0.2, 0.6, 1.0), rates=np.linspace(-1.0, 1.0, 9)):
    """A one-slice unicycle cloud: constant (v, ω) for Δ, poses (1, N, S, 3), exact arcs."""
    t = np.linspace(0.0, delta, SAMPLES)
    paths = []
    for v in speeds:
        for w in rates:
            psi = w * t
            if abs(w) < 1e-12:
                x, y = v * t, 0.0 * t
            else:
                x, y = v / w * np.sin(psi), v / w * (1.0 - np.cos(psi))
            paths.append(np.column_stack([x, y, psi]))
    poses = np.asarray(paths)[None]
    return poses, delta / (SAMPLES - 1)


def _lag_cloud(delta=1.5, speed=1.5, gain=0.2, r_grid=(-0.6, -0.3, 0.0, 0.3, 0.6), rudders=(-1, -0.5, 0, 0.5, 1)):
    """A yaw-lag vehicle, r' = gain δ at constant speed, one slice per initial yaw rate r0:
    poses (P, N, S, 3), end yaw rates (P, N, 1), the points that leave the r grid (P, N)."""
    t = np.linspace(0.0, delta, SAMPLES)
    dt = t[1] - t[0]
    poses, ends = [], []
    for r0 in r_grid:
        ps, es = [], []
        for d in rudders:
            r = r0 + gain * d * t
            psi = r0 * t + 0.5 * gain * d * t * t
            # positions by fine trapezoids of the exact heading
            fine = np.linspace(0.0, delta, 30 * (SAMPLES - 1) + 1)
            pf = r0 * fine + 0.5 * gain * d * fine * fine
            xf = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(pf[1:]) + np.cos(pf[:-1])) * np.diff(fine))]) * speed
            yf = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(pf[1:]) + np.sin(pf[:-1])) * np.diff(fine))]) * speed
            ps.append(np.column_stack([xf[::30], yf[::30], psi]))
            es.append([r[-1]])
        poses.append(ps)
        ends.append(es)
    poses, ends = np.asarray(poses), np.asarray(ends)
    leaves = np.abs(ends[..., 0]) > 0.6 * 1.0001
    return poses, ends, leaves, dt


def _maneuver(em, name):
    return list(em.maneuvers).index(name)


def test_corner_weights_match_the_slice_selector():
    from asmpc.online.slices import SliceSelector
    lo, hi, pts = (0.8, -0.6), (1.9, 0.6), (5, 7)
    sel = SliceSelector(lo, hi, pts)
    v = np.array([[1.0, 0.1], [0.5, -0.9], [1.9, 0.6], [1.23, -0.45]])
    idx, w = corner_weights(v, lo, hi, pts)
    for k in range(len(v)):
        sel.select(v[k])
        assert list(idx[k]) == sel.index
        assert np.allclose(w[k], sel.weights)


def test_unicycle_maneuvers_turn_hardest_and_hold_straight():
    poses, dt = _unicycle_cloud()
    em = EscapeManeuvers(poses, np.zeros((1, poses.shape[1], 0)), np.zeros((1, poses.shape[1]), bool),
                         (), (), (), dt)
    assert em.links == 2                                   # ω = 1 rad/s: π takes two 2 s links
    straight = int(np.argmin(np.abs(poses[0, :, -1, 2]) - 1e-3 * poses[0, :, -1, 0]))
    X, Y = em.samples([(1.0, 0)], np.array([straight]))
    end = poses[0, straight, -1]
    hold = _maneuver(em, ("hold", "hold"))
    assert np.allclose(Y[0, hold], end[1], atol=1e-5)               # straight on
    assert np.all(np.diff(X[0, hold]) > 0)
    # the hardest left turn: at the slowest speed (the tightest circle, radius 0.2 m), to the left
    left, right = _maneuver(em, ("left", "left")), _maneuver(em, ("right", "right"))
    assert Y[0, left].min() > end[1] - 1e-5 and Y[0, right].max() < end[1] + 1e-5
    assert np.hypot(X[0, left] - end[0], Y[0, left] - end[1]).max() <= 2 * 0.2 + 1e-4
    # the chained samples are the exact arcs (no blending with one slice)
    theta = np.linspace(0.0, 2.0 * 2.0, 2 * (SAMPLES - 1) + 1)[1:][em.stride - 1::em.stride][:X.shape[2]]
    assert np.allclose(X[0, left], end[0] + 0.2 * np.sin(theta), atol=1e-4)
    assert np.allclose(Y[0, left], 0.2 * (1.0 - np.cos(theta)), atol=1e-4)


def test_a_point_heading_at_a_wall_closer_than_its_turn_is_flagged_one_turning_away_is_not():
    poses, dt = _unicycle_cloud(speeds=(1.0,), rates=np.linspace(-0.5, 0.5, 5))   # radius >= 2 m
    N = poses.shape[1]
    em = EscapeManeuvers(poses, np.zeros((1, N, 0)), np.zeros((1, N), bool), (), (), (), dt)
    ends = poses[0, :, -1]
    straight = int(np.argmin(np.abs(ends[:, 2])))
    hard_left = int(np.argmax(ends[:, 2]))
    X, Y = em.samples([(1.0, 0)], np.array([straight, hard_left]))
    # a wall of circles across the way, 1 m beyond the straight point's end (x = 3 m)
    wall = np.array([[3.0, y, 0.3] for y in np.arange(-6.0, 0.6, 0.5)], np.float32)
    frac = clear_fraction(X, Y, wall)
    assert frac[0] < 0.5                                     # straight at it: nearly doomed
    assert frac[1] == 1.0                                    # turning left: clear (the wall ends at y = 0.8)
    # no obstacle: clear
    assert np.all(clear_fraction(X, Y, np.zeros((0, 3), np.float32)) == 1.0)
    # a keep radius that grows along the maneuvers blocks what the fixed one lets through: a
    # small obstacle at the end point itself, which every maneuver leaves at 1 m/s
    here = np.array([[ends[hard_left, 0], ends[hard_left, 1], 0.05]], np.float32)
    assert clear_fraction(X[1:], Y[1:], here)[0] == 1.0
    grow = (em.t * 1.5).astype(np.float32)                    # faster than any maneuver leaves it
    assert clear_fraction(X[1:], Y[1:], here, grow=grow)[0] == 0.0


def test_yaw_lag_a_vehicle_turning_left_first_unwinds_before_turning_right():
    poses, ends, leaves, dt = _lag_cloud()
    em = EscapeManeuvers(poses, ends, leaves, (-0.6,), (0.6,), (5,), dt)
    p_left = 4                                               # slice r0 = +0.6 (turning left)
    i = 2                                                    # rudder 0: it keeps turning left
    X, Y = em.samples([(1.0, p_left)], np.array([i]))
    right = _maneuver(em, ("right", "right"))
    end = poses[p_left, i, -1]
    # heading of the first chords, world: still turning left at first
    d = np.diff(np.concatenate([[end[0]], X[0, right]])), np.diff(np.concatenate([[end[1]], Y[0, right]]))
    ang = np.unwrap(np.arctan2(d[1], d[0]))
    # r' = -0.2 rad/s²: 3 s to stop r = 0.6 rad/s, 0.9 rad more to the left, then to the right
    assert ang[1] > end[2] and ang.max() == pytest.approx(end[2] + 0.9, abs=0.1)
    assert ang[-1] < ang.max() - 0.5


def test_chained_links_on_the_slice_grid_are_the_exact_integration():
    """Δ = 1.5 s, r' = 0.2 δ: full left rudder moves r by 0.3 rad/s per link, exactly one slice
    step, so the hardest left from r0 = 0 is δ = 1, 1, then 0 (r stays at 0.6: δ = 1 would leave
    the grid): the chain equals the direct integration of that schedule."""
    poses, ends, leaves, dt = _lag_cloud()
    em = EscapeManeuvers(poses, ends, leaves, (-0.6,), (0.6,), (5,), dt, links=2)
    p0, i = 2, 2                                             # r0 = 0, rudder 0 for the cloud path
    X, Y = em.samples([(1.0, p0)], np.array([i]))
    left = _maneuver(em, ("left", "left"))
    # direct: from the end of that straight path, δ = 1 for 1.5 s (r 0 -> 0.3), then δ = 1 (0.3 -> 0.6)
    fine = np.linspace(0.0, 3.0, 6001)
    r = np.minimum(0.2 * fine, 0.6)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(fine))])
    x = poses[p0, i, -1, 0] + 1.5 * np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(psi[1:]) + np.cos(psi[:-1])) * np.diff(fine))])
    y = 1.5 * np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(psi[1:]) + np.sin(psi[:-1])) * np.diff(fine))])
    at = (em.t / 3.0 * 6000).round().astype(int)
    assert np.allclose(X[0, left], x[at], atol=2e-3) and np.allclose(Y[0, left], y[at], atol=2e-3)


def test_blending_chords_stays_on_the_arc():
    """Between two slices (r0 = 0.3 and 0.6, equal weights) the blended hardest-right maneuver
    keeps its length: positions blended across the corners would cut the chord short."""
    poses, ends, leaves, dt = _lag_cloud()
    em = EscapeManeuvers(poses, ends, leaves, (-0.6,), (0.6,), (5,), dt, links=3)
    right = _maneuver(em, ("right", "right"))
    X, Y = em.samples([(0.5, 3), (0.5, 4)], np.array([2]))
    step = np.hypot(np.diff(X[0, right]), np.diff(Y[0, right]))
    assert np.allclose(step, 1.5 * dt * em.stride, rtol=0.02)      # speed 1.5 m/s all along


def test_the_step_scores_the_escape_and_keeps_the_obstacle_free_step(small_tables):
    from asmpc.online import Controller
    on = Controller(small_tables, budget_us=1e7)
    off = Controller(small_tables, budget_us=1e7, escape=False)
    s, t = (0.0, 0.0, 0.0), (8.0, 0.0, 0.0)
    a, b = on.step(s, t), off.step(s, t)
    assert a.index == b.index and a.status == b.status            # no obstacle: the same step
    assert on._escape.reach > on._reach                            # maneuvers go beyond the cloud
    assert len(on._escape.maneuvers) == len(MANEUVERS)
    # a wall across the way just beyond the cloud: the decision keeps a way out
    wall = [(2.6, y, 0.2) for y in np.arange(-3.0, 3.01, 0.35)]
    d = on.step(s, t, wall)
    assert d.status.value in ("ok", "margin_relaxed")
    assert "no maneuver" not in d.message


def test_the_escape_maneuvers_keep_the_safety_distance_given_not_the_margin(small_tables):
    """A point is an inevitable-collision state only when no maneuver keeps d_s: tested against
    the margin (0.5 m here) a narrow gap looked like a dead end (docs/hybrid.md). Every point
    with a way out at the margin keeps it at a smaller d_s, and some more do; d_s equal to the
    margin, or none (or a bad value), is the margin."""
    from asmpc.online import Controller
    from asmpc.online.escape import clear_fraction
    c = Controller(small_tables, budget_us=1e7)
    margin = c.obstacle_margin_m
    assert margin > 0.3
    s = (0.0, 0.0, 0.0)
    I = np.arange(c._N)
    # a wall 2.5 m ahead with a 1.4 m gap (sensed circles of radius 0.6 m) on the way
    wall = np.array([(2.5, side * (1.3 + 1.2 * k), 0.6) for k in range(6) for side in (1, -1)])
    clear = {}
    for keep in (margin, 0.3):
        obs_b, corners = c._escape_setup(s, wall, keep)
        X, Y = c._escape_samples(corners, I, 5.5, 0.0)
        clear[keep] = clear_fraction(X, Y, obs_b, None, c._esc_t, c._esc_grow) == 1.0
    assert np.all(clear[0.3][clear[margin]])                       # monotone
    assert clear[0.3].sum() > clear[margin].sum()                 # and more points have a way out
    # the step passes it on: from poses before the gap, some decisions change with d_s = 0.3 m
    rng = np.random.default_rng(0)
    poses = [(rng.uniform(-1.0, 1.2), rng.uniform(-1.5, 1.5), rng.uniform(-0.8, 0.8)) for _ in range(40)]
    tg = (5.5, 0.0, 0.0)
    changed = sum(c.step(p, tg, wall).index != c.step(p, tg, wall, safety_distance_m=0.3).index for p in poses)
    assert changed > 0
    for p in poses[:5]:
        d0 = c.step(p, tg, wall)
        for ds in (margin, None, float("nan"), -1.0, "x"):
            d = c.step(p, tg, wall, safety_distance_m=ds)
            assert d.index == d0.index and d.status == d0.status


# ---------------------------------------------------------------- the obstacle manager
T_RD = 0.5


def _sensor(**kw):
    from asmpc.sim.range_sensor import RangeSensor, RangeSensorConfig
    return RangeSensor(RangeSensorConfig(**{"sweep_period_s": T_RD, "max_range_m": 8.0, "noise_std_m": 0.0,
                                            "dropout_p": 0.0, **kw}))


def _manager(**kw):
    from asmpc.online.obstacle_manager import ManagerConfig, ObstacleManager
    return ObstacleManager(ManagerConfig(**{"T_rd_s": T_RD, "delta_s": 2.0, "safety_distance_m": 0.3,
                                            "margin_m": 0.5, "pad_m": 0.1, "max_range_m": 8.0, **kw}))


def _sweep(m, s, circles, pose, t):
    m.sweep(s.sweep(pose, np.asarray(circles, float), t), pose, t)


def _returns(points, pose, t):
    from asmpc.online.contours import RangeReturn
    out = []
    for x, y in points:
        dx, dy = x - pose[0], y - pose[1]
        out.append(RangeReturn(math.atan2(dy, dx) - pose[2], math.hypot(dx, dy), (x, y), t))
    return out


def test_an_obstacle_passed_out_of_view_does_not_hold_up_the_reading():
    """Obstacle A (a half circle of radius 3 m) was seen once; the vehicle then passes beside it
    (no return from it: out of the ±45° view) and its extremes as seen from the moving vehicle
    swing by metres, while obstacle B ahead returns the same points every sweep. The reading
    concludes one sweep period later; the whole map never holds still."""
    m = _manager()
    ang = np.linspace(-math.pi / 2, math.pi / 2, 40)
    A = np.column_stack([2.0 - 3.0 * np.cos(ang), 6.0 + 3.0 * np.sin(ang)])     # its face towards -x
    B = np.column_stack([7.0 + 0.0 * ang[:8], np.linspace(-0.5, 0.5, 8)])
    m.sweep(_returns(np.vstack([A, B]), (-6.0, 0.0, 0.7), 0.0), (-6.0, 0.0, 0.7), 0.0)
    m.context(0.0, "read_contour")
    detected, whole = [], []
    for k in range(4):
        pose, t = (-1.0 + 1.5 * k, 0.0, 0.0), (k + 1) * T_RD
        m.sweep(_returns(B, pose, t), pose, t)
        detected.append(m.context(t, "read_contour", pose[:2], (12.0, 0.0))["contour_detected"])
        whole.append(m.map.fixed_s(t))
    assert max(whole) < T_RD                                 # A's extremes keep moving
    assert detected[-1] and not detected[0]


def test_no_crossover_point_is_concluded_only_after_a_second_sweep_period():
    s, m = _sensor(max_range_m=20.0), _manager(max_range_m=20.0)
    wall = [(4.0, -10.0 + 0.8 * i, 0.35) for i in range(26)]   # wider than the view: no crossover point
    m.context(0.0, "read_contour")
    for k in range(4):
        _sweep(m, s, wall, (0.0, 0.0, 0.0), k * T_RD)
    c1 = m.context(1 * T_RD + 1e-6, "read_contour", (0.0, 0.0), (10.0, 0.0))
    assert not c1["contour_detected"]                        # held still one period: not yet
    c2 = m.context(3 * T_RD, "read_contour", (0.0, 0.0), (10.0, 0.0))
    assert c2["contour_detected"] and c2["crossover_points"] == 0


def test_the_flanks_at_a_chains_ends_are_masked_as_their_circles():
    """Two obstacles 0.4 m apart are one contour, masked as a chain of their seen faces; the arc
    at each end is masked as its circle too, so the unseen back of each obstacle is known."""
    s, m = _sensor(), _manager()
    a, b = (6.0, 2.2, 2.0), (6.0, -2.2, 2.0)
    _sweep(m, s, [a, b], (0.0, 0.0, 0.0), 0.0)
    assert [sh.kind for sh in m.shapes] == ["chain"]
    for cx, cy, r in (a, b):
        near = [c for c in m.circles if math.hypot(c[0] - cx, c[1] - cy) < 0.3]
        assert near, m.circles
        assert all(abs(c[2] - (r + 0.1)) < 0.3 for c in near)
