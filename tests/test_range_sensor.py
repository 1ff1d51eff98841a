"""The forward range sensor (thesis §6.5) and the contour map built from its returns."""

import math

import numpy as np
import pytest

from asmpc.sim.range_sensor import ContourMap, RangeSensor, RangeSensorConfig


def _sensor(**kw):
    return RangeSensor(RangeSensorConfig(**kw))


def test_defaults_are_the_thesis_sensor():
    s = RangeSensor()
    assert s.config.aperture_deg == 45.0 and s.period_s == 5.0
    assert s.bearings[0] == pytest.approx(-math.pi / 4) and s.bearings[-1] == pytest.approx(math.pi / 4)


def test_exact_range_to_a_circle_ahead():
    s = _sensor(rays=3, aperture_deg=10.0)
    pose = (1.0, 2.0, math.pi / 2)                      # looking along +y
    out = s.sweep(pose, [(1.0, 12.0, 2.5)], t=3.0)
    centre = [r for r in out if r.bearing_rad == 0.0]
    assert len(centre) == 1
    assert centre[0].range_m == pytest.approx(7.5, abs=1e-12)
    assert centre[0].point == pytest.approx((1.0, 9.5), abs=1e-12)
    assert centre[0].t_s == 3.0
    # an off-centre beam: exact ray-circle intersection
    b = math.radians(10.0)
    d, r = 10.0, 2.5
    want = d * math.cos(b) - math.sqrt(r * r - (d * math.sin(b)) ** 2)
    assert s.true_ranges(pose, [(1.0, 12.0, 2.5)])[2] == pytest.approx(want, rel=1e-13)


def test_nearest_circle_wins_and_far_or_tangent_precision():
    s = _sensor(rays=1)
    assert s.true_ranges((0, 0, 0), [(10, 0, 1), (5, 0, 1), (30, 0, 1)])[0] == pytest.approx(4.0)
    # a far small circle: the stable root keeps full relative precision
    assert s.true_ranges((0, 0, 0), [(1e6, 0, 1e-3)])[0] == pytest.approx(1e6 - 1e-3, rel=1e-15)
    assert s.true_ranges((0, 0, 0), [(1, 0, 2)])[0] == 0.0          # inside a circle


def test_nothing_outside_the_aperture_or_beyond_max_range():
    s = _sensor(max_range_m=10.0)
    pose = (0.0, 0.0, 0.0)
    behind = [(-5.0, 0.0, 1.0)]
    side = [(3.0 * math.cos(math.radians(60)), 3.0 * math.sin(math.radians(60)), 0.5)]   # at 60°: out
    far = [(12.0, 0.0, 1.0)]                             # nearest surface at 11 m > 10 m
    assert s.sweep(pose, behind, 0.0) == []
    assert s.sweep(pose, side, 0.0) == []
    assert s.sweep(pose, far, 0.0) == []
    assert s.sweep(pose, [], 0.0) == []
    out = s.sweep(pose, [(10.5, 0.0, 1.0)], 0.0)          # 9.5 m ahead: seen by the middle beams
    assert out and all(r.range_m <= 10.0 for r in out)
    assert all(abs(r.bearing_rad) <= math.pi / 4 + 1e-12 for r in out)


def test_dropouts_are_seeded():
    circle = [(5.0, 0.0, 20.0)]                          # a wall filling the aperture
    a = _sensor(dropout_p=0.3, seed=7)
    b = _sensor(dropout_p=0.3, seed=7)
    c = _sensor(dropout_p=0.3, seed=8)
    sa = [a.sweep((-20.0, 0.0, 0.0), circle, t) for t in range(200)]
    sb = [b.sweep((-20.0, 0.0, 0.0), circle, t) for t in range(200)]
    sc = [c.sweep((-20.0, 0.0, 0.0), circle, t) for t in range(200)]
    assert sa == sb and sa != sc
    kept = sum(len(s) for s in sa) / (200 * 91)
    assert kept == pytest.approx(0.7, abs=0.02)
    assert len(_sensor(dropout_p=1.0).sweep((0, 0, 0), circle, 0)) == 0


def test_range_noise_statistics():
    s = _sensor(rays=1, noise_std_m=0.2, seed=3)
    r = np.array([s.sweep((0.0, 0.0, 0.0), [(10.0, 0.0, 2.0)], t)[0].range_m for t in range(4000)])
    assert r.mean() == pytest.approx(8.0, abs=0.02)       # 4 σ/sqrt(n) ≈ 0.013
    assert r.std() == pytest.approx(0.2, rel=0.05)


def test_due_every_sweep_period():
    s = RangeSensor()
    assert s.due(0.0)
    s.sweep((0, 0, 0), [], 0.0)
    assert not s.due(4.9) and s.due(5.0)


def test_config_validation():
    with pytest.raises(ValueError, match="aperture_deg"):
        RangeSensorConfig(aperture_deg=0.0)
    with pytest.raises(ValueError, match="dropout_p"):
        RangeSensorConfig(dropout_p=1.5)
    with pytest.raises(ValueError, match="rays"):
        RangeSensorConfig(rays=0)
    with pytest.raises(ValueError, match="unknown key"):
        RangeSensorConfig.from_table({"aperture": 45})
    assert RangeSensorConfig.from_table({"max_range_m": 30.0}).max_range_m == 30.0


TWO = [(10.0, 3.0, 1.5), (10.0, -3.0, 1.5)]


def _tangent_bearings(pose, circle):
    d = math.hypot(circle[0] - pose[0], circle[1] - pose[1])
    c = math.atan2(circle[1] - pose[1], circle[0] - pose[0])
    h = math.asin(circle[2] / d)
    return c - h, c + h


def test_contours_of_two_separate_circles_and_their_extreme_points():
    s = RangeSensor(RangeSensorConfig(rays=181, max_range_m=30.0))
    pose = (0.0, 0.0, 0.0)
    m = ContourMap(link_m=1.0, resolution_m=0.05)
    cs = m.update(s.sweep(pose, TWO, 0.0), pose, 0.0)
    assert len(cs) == 2
    right, left = cs                                      # right (y < 0) first
    assert right.centroid[1] < 0 < left.centroid[1]
    step = float(s.bearings[1] - s.bearings[0])
    for c, circle in ((right, TWO[1]), (left, TWO[0])):
        b = np.arctan2(c.points[:, 1], c.points[:, 0])
        assert np.all(np.diff(b) >= 0)                    # ordered by bearing
        for p in c.points:                                # every point on its own circle
            assert math.hypot(p[0] - circle[0], p[1] - circle[1]) == pytest.approx(circle[2], abs=1e-9)
        lo, hi = _tangent_bearings(pose, circle)
        assert c.bearing_right == pytest.approx(b[0]) and c.bearing_left == pytest.approx(b[-1])
        assert lo <= c.bearing_right < lo + step and hi - step < c.bearing_left <= hi
        assert c.right == tuple(c.points[0]) and c.left == tuple(c.points[-1])
    assert m.crossover_candidates(pose) == [right.right, right.left, left.right, left.left]


def test_close_circles_merge_into_one_contour():
    close = [(10.0, 1.0, 1.0), (10.0, -1.0, 1.0)]        # touching: one obstacle cluster
    s = RangeSensor(RangeSensorConfig(rays=181))
    m = ContourMap(link_m=1.0)
    assert len(m.update(s.sweep((0, 0, 0), close, 0.0), (0, 0, 0), 0.0)) == 1


def test_contours_accumulate_over_sweeps_and_extremes_fixed_time():
    s = RangeSensor(RangeSensorConfig(rays=181, max_range_m=30.0))
    m = ContourMap(link_m=1.0, resolution_m=0.05, fixed_tol_m=0.5)
    assert m.fixed_s(0.0) == 0.0 and m.contours((0, 0)) == []
    for k in range(4):
        pose = (0.2 * k, 0.0, 0.0)
        m.update(s.sweep(pose, TWO, 5.0 * k), pose, 5.0 * k)
    assert len(m.contours((0.6, 0.0, 0.0))) == 2
    assert m.fixed_s(15.0) == pytest.approx(15.0)         # the extremes moved less than 0.5 m
    n = len(m)
    m.update(s.sweep((0.6, 0.0, 0.0), TWO, 20.0), (0.6, 0.0, 0.0), 20.0)
    assert len(m) == n                                    # the same cells again: thinned, not grown
    new = TWO + [(14.0, 0.0, 1.0)]                        # a third obstacle appears: not fixed any more
    m.update(s.sweep((0.6, 0.0, 0.0), new, 25.0), (0.6, 0.0, 0.0), 25.0)
    assert len(m.contours((0.6, 0.0, 0.0))) == 3 and m.fixed_s(25.0) == 0.0


def test_contour_behind_the_viewpoint_does_not_wrap():
    m = ContourMap(link_m=1.0)
    from asmpc.sim.range_sensor import RangeReturn
    pts = [(-5.0, y) for y in np.linspace(-1.0, 1.0, 21)]
    m.add(RangeReturn(0.0, 0.0, p, 0.0) for p in pts)
    (c,) = m.contours((0.0, 0.0))
    assert c.right == pytest.approx((-5.0, 1.0)) and c.left == pytest.approx((-5.0, -1.0))
