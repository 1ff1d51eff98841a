"""Issue 11: gaps as crossover points (asmpc/online/obstacle_manager.py), on constructed fields:
the gap's point on the line of centres, the point flown to beyond the neck, gaps remembered while
clear, crossover points given up when not reached in time, and sensed circles grown by the pad
(not by the pad on top of the noisiest return)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asmpc.online.obstacle_manager import GIVE_UP_FACTOR, GIVE_UP_HORIZONS, MEMORY_SWEEPS, ManagerConfig, \
    ObstacleManager

T_RD = 0.5


def _sensor(**kw):
    from asmpc.sim.range_sensor import RangeSensor, RangeSensorConfig
    return RangeSensor(RangeSensorConfig(**{"sweep_period_s": T_RD, "max_range_m": 12.0, "noise_std_m": 0.0,
                                            "dropout_p": 0.0, **kw}))


def _manager(**kw):
    return ObstacleManager(ManagerConfig(**{"T_rd_s": T_RD, "delta_s": 2.0, "safety_distance_m": 0.3,
                                            "margin_m": 0.5, "pad_m": 0.1, "max_range_m": 12.0, **kw}))


def _feed(m, sensor, circles, poses, t0=0.0):
    for i, pose in enumerate(poses):
        t = t0 + i * T_RD
        m.sweep(sensor.sweep(pose, np.asarray(circles, float), t), pose, t)
    return t0 + (len(poses) - 1) * T_RD


PAIR = [(6.0, 1.6, 0.8), (6.0, -1.6, 0.8)]      # a 1.6 m gap, its neck at (6, 0), the way through +x


def _gaps(m):
    return [c for c in m.candidates if c.kind == "gap"]


def test_a_gap_seen_obliquely_has_its_point_in_the_middle_of_the_neck():
    """Seen from the side, the facing extremes of the two sides are on different flanks (one
    near, one far): the gap's point is the middle of the gap on the line of centres, half the
    gap from each side, not the middle of the two extremes."""
    m = _manager()
    pose = (0.0, -2.5, 0.3)
    _feed(m, _sensor(), PAIR, [pose] * 2)
    (g,) = _gaps(m)
    assert abs(g.point[0] - 6.0) < 0.05 and abs(g.point[1]) < 0.05
    ex = (np.array(g.contours[0].contour.left) + np.array(g.contours[1].contour.right)) / 2.0
    assert abs(ex[0] - 6.0) > 0.1                      # the extremes' middle is off the neck
    for cx, cy, r in m.circles:                        # half the sensed gap from each side
        d = math.hypot(g.point[0] - cx, g.point[1] - cy) - r
        assert d > m.config.keep_m
    for cx, cy, r in PAIR:
        assert math.hypot(g.point[0] - cx, g.point[1] - cy) - r > m.config.keep_m + m.config.pad_m


def test_the_point_flown_to_for_a_gap_lies_beyond_its_neck_and_reaching_it_means_through():
    m = _manager()
    _feed(m, _sensor(), PAIR, [(0.0, 0.0, 0.0)] * 2)
    (g,) = _gaps(m)
    push = m.config.keep_m + m.config.through_tolerance_m
    assert g.through is not None
    assert abs(g.through[0] - (g.point[0] + push)) < 0.05 and abs(g.through[1] - g.point[1]) < 0.05
    target = (9.0, 1.6)                        # behind the upper obstacle: the line is blocked
    via_gap = lambda q: 0.0 if abs(q[1]) < 0.3 else 50.0   # noqa: E731  (V: the gap is the cheapest)
    p = m.crossover_target((0.0, 0.0), target, via_gap, 1.0, t=1.0)
    assert m.chosen.kind == "gap" and p == g.through
    # at the neck (the gap's own point) the vehicle has not arrived: it flies on through
    assert m.crossover_target((g.point[0] - 0.5, g.point[1]), target, via_gap, 1.0, t=1.5) == g.through
    # a field with no room beyond the neck (a third obstacle right behind it): the point itself
    m2 = _manager()
    _feed(m2, _sensor(), PAIR + [(6.0 + push + 0.3, 0.0, 0.4)], [(0.0, 0.0, 0.0)] * 2)
    for x in _gaps(m2):
        assert x.through is None or m2._clear(x.through, m2.config.keep_m)


def test_a_gap_is_remembered_while_clear_and_an_outer_point_only_for_3_sweeps():
    """The vehicle turns away (the pair out of view, another obstacle in view): the gap stays a
    crossover point beyond MEMORY_SWEEPS T_rd; the pair's outer points do not."""
    m = _manager()
    s = _sensor()
    field = PAIR + [(-6.0, 0.0, 0.8)]
    t = _feed(m, s, field, [(0.0, 0.0, 0.0)] * 2)
    (g,) = _gaps(m)
    outer = [c.point for c in m.candidates if c.kind != "gap"]
    assert outer
    t = _feed(m, s, field, [(0.0, 0.0, math.pi)] * (2 * MEMORY_SWEEPS + 2), t0=t + T_RD)
    assert t > (2 * MEMORY_SWEEPS) * T_RD
    pts = [c.point for c in m.candidates]
    assert g.point in pts
    for q in outer:
        assert q not in pts
    # the gap closes (a new obstacle in its neck): it is dropped
    t = _feed(m, s, field + [(6.0, 0.0, 0.3)], [(0.0, 0.0, 0.0)] * 2, t0=t + T_RD)
    assert all(math.hypot(c.point[0] - 6.0, c.point[1]) > 0.5 for c in m.candidates)


def test_a_crossover_point_not_reached_in_time_is_given_up_for_good():
    m = _manager()
    _feed(m, _sensor(), [(5.0, 0.2, 0.6)], [(0.0, 0.0, 0.0)] * 2)
    target = (10.0, 0.0)
    dist = lambda q: math.hypot(target[0] - q[0], target[1] - q[1])   # noqa: E731
    first = m.crossover_target((0.0, 0.0), target, dist, 1.0, t=1.0)
    kind = m.chosen.kind
    d = math.hypot(*first)
    deadline = 1.0 + GIVE_UP_FACTOR * d + GIVE_UP_HORIZONS * m.config.delta_s
    assert m.crossover_target((0.0, 0.0), target, dist, 1.0, t=deadline - 0.01) == first
    n0 = m.context(deadline, "update_contour")["crossover_points"]
    second = m.crossover_target((0.0, 0.0), target, dist, 1.0, t=deadline + 0.01)
    assert [k for *_, k in m.given_up] == [kind]
    assert second is not None and math.hypot(second[0] - first[0], second[1] - first[1]) > m.config.link
    # the point given up no longer counts (the other side and the chosen one do, once each)
    assert m.context(deadline + 0.02, "update_contour")["crossover_points"] < n0 + 1
    assert all(math.hypot(c.point[0] - first[0], c.point[1] - first[1]) >= m.config.link
               for c in m.candidates if not m._banned(c.point))
    # switching back and forth does not restart a point's clock: the second is given up on its
    # own deadline, and with nothing left nothing is flown
    later = deadline + 0.01 + GIVE_UP_FACTOR * math.hypot(*second) + GIVE_UP_HORIZONS * m.config.delta_s
    assert m.crossover_target((0.0, 0.0), target, dist, 1.0, t=later + 0.01) is None
    assert len(m.given_up) == 2
    assert m.context(later + 0.02, "update_contour")["crossover_points"] == 0


def test_a_crossover_point_reached_is_never_given_up():
    m = _manager()
    _feed(m, _sensor(), [(5.0, 0.2, 0.6)], [(0.0, 0.0, 0.0)] * 2)
    target = (7.0, 0.2)                        # right behind the obstacle: blocked from either side point
    dist = lambda q: math.hypot(target[0] - q[0], target[1] - q[1])   # noqa: E731
    p = m.crossover_target((0.0, 0.0), target, dist, 1.0, t=1.0)
    assert m.crossover_target(p, target, dist, 1.0, t=2.0) is None          # within d_s: reached
    q = m.crossover_target((0.0, 0.0), target, dist, 1.0, t=1e6)            # back before it: still flown
    assert q is not None and math.hypot(q[0] - p[0], q[1] - p[1]) < m.config.link
    assert m.given_up == []


def test_a_noisy_circle_is_grown_by_the_pad_and_still_holds_every_return():
    """The pad holds 3 sigma of range noise: the sensed circle is the fit grown by the pad, and
    grown further only where a return lies beyond that — not the noisiest return plus the pad
    (which made every gap look narrower than the campaigns' passability label by ~3 sigma a side)."""
    sigma = 0.05
    m = _manager(pad_m=0.1 + 3.0 * sigma, arc_residual_m=max(0.05, 2.0 * sigma))
    s = _sensor(noise_std_m=sigma, seed=3)
    _feed(m, s, [(6.0, 0.0, 1.5)], [(0.0, 0.0, 0.0)] * 3)
    assert [sh.kind for sh in m.shapes] == ["circle"]
    (cx, cy, r), = m.circles
    pts = m.shapes[0].points
    assert np.all(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) <= r + 1e-9)
    assert r <= 1.5 + 0.1 + 3.0 * sigma + 2.0 * sigma


@pytest.mark.parametrize("r, spacing, offset", [(0.5, 1.2, 0.7), (0.15, 0.4, 1.2)])
def test_a_gap_between_two_chains_of_small_circles_is_measured_from_the_circles_at_their_ends(r, spacing, offset):
    """A wall of circles (0.5 m ones 0.2 m apart; 0.15 m ones 0.1 m apart, found by a stranger
    trial) in two chains with a 1.6 m gap off the line of sight: each side facing the gap is the
    circle of the obstacle at the chain's end (its points within 1 or 0.5 link of the extreme),
    not the chain's enclosing circle, which left no gap (docs/hybrid.md, "The obstacle
    manager")."""
    n = int(round(6 * 1.2 / spacing))
    wall = [(6.0, s * (0.8 + r + spacing * k) + offset, r) for k in range(n) for s in (1, -1)]
    m, sensor = _manager(), _sensor(rays=181)
    _feed(m, sensor, wall, [(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0), (1.5, 0.0, 0.0)])
    gaps = _gaps(m)
    assert len(gaps) == 1
    g = gaps[0]
    assert abs(g.point[0] - 6.0) < 0.3 and abs(g.point[1] - offset) < 0.15     # the neck's middle
    sa, sb = g.contours
    assert sa.kind == sb.kind == "chain"
    for sh, end in ((sa, (6.0, offset - 0.8 - r)), (sb, (6.0, offset + 0.8 + r))):
        ext = sh.contour.left if sh is sa else sh.contour.right
        cx, cy, rs = m._side(sh, ext)
        # the side stands for the end obstacle: the 0.5 m circle itself, not the whole chain (of
        # the 0.15 m ones, what matters is that the gap is found at its neck: a side may be the
        # straight chain's own circle, which leaves the gap as wide)
        if r == 0.5:
            assert rs < sh.circle[2] / 2
            assert math.hypot(cx - end[0], cy - end[1]) < 0.15 and rs < r + 0.3


def test_a_short_arc_is_a_chain_not_a_circle_its_radius_cannot_tell():
    """A contour spanning under MIN_FIT_SPAN_RAD of its fitted circle is masked as a chain: the
    radius of a short arc is ill-determined (a 1.1 m obstacle seen from the side came out as a
    7.8 m circle holding the target: an abort at 2 s, unicycle campaign seed 5 run 28). Half of a
    small circle, seen from outside, stays a circle."""
    from asmpc.online.contours import Contour
    m = _manager()

    def contour(cx, cy, r, a0, a1):
        a = np.linspace(a0, a1, 25)
        p = np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])
        return Contour(p, tuple(p[0]), tuple(p[-1]), tuple(p.mean(axis=0)), 0.0, 0.0)

    half = math.radians(12.0)                            # a 24° arc (the minimum: 30°)
    short = m._shape(contour(8.0, 0.0, 7.8, math.pi - half, math.pi + half), (-3.0, 0.0, 0.0))
    assert short.kind == "chain"
    wide = m._shape(contour(2.0, 0.0, 0.8, 0.5 * math.pi, 1.5 * math.pi), (-3.0, 0.0, 0.0))
    assert wide.kind == "circle" and abs(wide.circle[2] - 0.9) < 0.05          # grown by the pad
