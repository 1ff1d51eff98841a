"""The safe-passage test of Fig. 6.7 (SPEC §8) on constructed geometry."""

import math

import pytest

from asmpc.online.passage import safe_passage, segment_intersection

# Vehicle at the origin looking along +x; the two obstacles' centres on the line x = 8,
# so A = (8, 0); R1 = R2 = 3, d_s = 2: sqrt((R1 + d_s)² − R1²) = 4, so L1 = 8 − 4 = 4,
# H1 = 5; with P_L = (12, 0), L2 = 4, H2 = 5 and the margin is 5 + 5 − 3 − 3 − 4 = 0 exactly.
PV, C1, C2, R, DS = (0.0, 0.0), (8.0, 5.0), (8.0, -5.0), 3.0, 2.0


def test_boundary_is_not_safe():
    p = safe_passage(PV, C1, R, C2, R, (12.0, 0.0), DS)
    assert p.crossing and p.A == (8.0, 0.0)
    assert (p.L1, p.L2, p.H1, p.H2) == (4.0, 4.0, 5.0, 5.0)
    assert p.margin == 0.0 and not p.safe


def test_safe_outcome():
    p = safe_passage(PV, C1, R, C2, R, (20.0, 0.0), DS)       # L2 = 12, H2 = sqrt(153)
    assert p.safe
    assert p.margin == pytest.approx(5.0 + math.sqrt(9.0 + 144.0) - 6.0 - 4.0)
    assert p.gap_m == pytest.approx(10.0 - 6.0)


def test_unsafe_outcome():
    p = safe_passage((6.0, 0.0), C1, R, C2, R, (9.0, 0.0), DS)   # L1 = 2 − 4 = −2, L2 = 1
    assert p.L1 == pytest.approx(-2.0) and p.L2 == pytest.approx(1.0)
    assert p.margin == pytest.approx(math.sqrt(13.0) + math.sqrt(10.0) - 6.0 - 4.0)
    assert p.margin < 0 and not p.safe


def test_bigger_safety_distance_turns_safe_into_unsafe():
    assert safe_passage(PV, C1, R, C2, R, (13.0, 0.0), 2.0).safe
    assert not safe_passage(PV, C1, R, C2, R, (13.0, 0.0), 3.0).safe


def test_line_of_passage_not_between_the_obstacles_is_not_safe():
    p = safe_passage(PV, C1, R, C2, R, (12.0, 20.0), DS)       # passes above C1
    assert not p.crossing and p.A is None and not p.safe and math.isnan(p.margin)
    p = safe_passage(PV, C1, R, C2, R, (5.0, 0.0), DS)         # stops short of the centre line
    assert not p.crossing and not p.safe


def test_general_position_matches_the_formula():
    pv, c1, c2, pl, r1, r2, ds = (1.0, -2.0), (7.0, 3.0), (9.0, -4.0), (15.0, 1.0), 2.0, 1.5, 0.5
    p = safe_passage(pv, c1, r1, c2, r2, pl, ds)
    a = segment_intersection(c1, c2, pv, pl)
    l1 = math.dist(a, pv) - math.sqrt((r1 + ds) ** 2 - r1 ** 2)
    l2 = math.dist(pl, a)
    want = math.hypot(r1, l1) + math.hypot(r2, l2) - r1 - r2 - 2 * ds
    assert p.margin == pytest.approx(want, rel=1e-12) and p.safe == (want > 0)


def test_segment_intersection():
    assert segment_intersection((0, 0), (2, 0), (1, -1), (1, 1)) == (1.0, 0.0)
    assert segment_intersection((0, 0), (2, 0), (0, 1), (2, 1)) is None      # parallel
    assert segment_intersection((0, 0), (2, 0), (3, -1), (3, 1)) is None     # beyond the end


@pytest.mark.parametrize("bad", [dict(r1=-1.0), dict(d_s=float("nan")), dict(p_v=(0.0,)), dict(c2=(1.0, "x"))])
def test_bad_input_is_refused(bad):
    args = dict(p_v=PV, c1=C1, r1=R, c2=C2, r2=R, p_l=(12.0, 0.0), d_s=DS)
    args.update(bad)
    with pytest.raises(ValueError):
        safe_passage(**args)
