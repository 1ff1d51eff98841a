"""What the runtime accepts (asmpc/online/inputs.py), by property tests over every input
class: step never raises, every status is a documented one, invalid input gets its own
INVALID_* status, an OK decision never flies a path into an on-line obstacle, and a vehicle
inside an obstacle gets INSIDE_OBSTACLE with the escape path. The oracles here are
independent of the runtime's arithmetic (exact fractions, world-frame numpy samples)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from asmpc.online import Controller, Status
from asmpc.online.inputs import FAR_M, MAX_OBSTACLES, parse_obstacles, parse_pose

TARGET = (3.0, 2.0, 1.0)
SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
CHOSEN = {Status.OK} | ({Status.MARGIN_RELAXED} if hasattr(Status, "MARGIN_RELAXED") else set())


@pytest.fixture(scope="module")
def ctl(small_tables):
    return Controller(small_tables, budget_us=1e9)       # no budget cut: decisions are deterministic


# ------------------------------------------------------------------ strategies
finite = st.floats(allow_nan=False, allow_infinity=False)
near = st.floats(-6.0, 6.0, allow_nan=False)
real_scalar = st.one_of(
    finite, near, st.integers(-10**6, 10**6),
    near.map(np.float64), near.map(np.float32), st.integers(-1000, 1000).map(np.int64),
    st.integers(0, 1000).map(np.uint16))


def _container(draw, elems):
    kind = draw(st.sampled_from(["tuple", "list", "f64", "f32", "int"]))
    if kind == "tuple":
        return tuple(elems)
    if kind == "list":
        return list(elems)
    if kind == "int":
        return np.array([int(e) if abs(float(e)) < 2**62 else 0 for e in elems], dtype=np.int64)
    with np.errstate(over="ignore"):
        return np.array([float(e) for e in elems], dtype=np.float64 if kind == "f64" else np.float32)


@st.composite
def good_pose(draw, element=real_scalar):
    """A pose the runtime must accept, in every accepted container; returns (value, floats)."""
    v = _container(draw, [draw(element) for _ in range(3)])
    floats = tuple(float(e) for e in (v.tolist() if isinstance(v, np.ndarray) else v))
    assume(all(math.isfinite(f) for f in floats))         # float32 can overflow a finite double
    return v, floats


bad_scalar = st.one_of(
    st.booleans(), st.just(np.bool_(True)), st.text(max_size=3), st.binary(max_size=3),
    st.complex_numbers(max_magnitude=10), st.just(np.complex128(1 + 1j)), st.none(),
    st.sampled_from([math.nan, math.inf, -math.inf, np.float64(np.nan), np.float32(np.inf)]),
    st.integers(min_value=2**1024, max_value=10**400), st.integers(min_value=-10**400, max_value=-2**1024), st.just([1.0]), st.just((1.0, 2.0)), st.just(np.array(1.0)),
    st.just({}), st.just(object()))


@st.composite
def bad_pose(draw):
    """Something that is not a pose: a bad element in a good container, or a bad container."""
    which = draw(st.integers(0, 7))
    if which == 0:
        elems = [draw(real_scalar) for _ in range(3)]
        elems[draw(st.integers(0, 2))] = draw(bad_scalar)
        return tuple(elems) if draw(st.booleans()) else elems
    if which == 1:                                          # wrong length
        n = draw(st.sampled_from([0, 1, 2, 4, 5]))
        return [draw(near) for _ in range(n)]
    if which == 2:                                          # arrays of the wrong kind or shape
        return draw(st.sampled_from([
            np.array([1, 0, 0], dtype=bool), np.array([1, 2, 3], dtype=complex), np.array(["1", "2", "3"]),
            np.array([1.0, 2.0, 3.0], dtype=object), np.ma.array([1.0, 2.0, 3.0]),
            np.ma.array([1.0, 2.0, 3.0], mask=[0, 1, 0]), np.zeros((1, 3)), np.zeros((3, 1)), np.zeros(4),
            np.array([np.nan, 0, 0]), np.array([0, np.inf, 0]), np.array(1.0)]))
    if which == 3:                                          # nested junk
        return [[draw(near), draw(near), draw(near)]] if draw(st.booleans()) else [(1, 2), 3, 4]
    if which == 4:
        return draw(st.one_of(st.text(max_size=5), st.binary(max_size=5), st.none(), st.booleans(), finite,
                              st.complex_numbers(max_magnitude=5)))
    if which == 5:                                          # other containers of 3 numbers
        return draw(st.sampled_from([{1.0, 2.0, 3.0}, {"x": 1, "y": 2, "t": 3}, range(3), iter([1.0, 2.0, 3.0]),
                                     b"\x00\x01\x02", bytearray(3), memoryview(b"abc")]))
    if which == 6:
        return [10**400, 0, 0]
    return (np.float64(0), np.float64(0), np.nan)


@st.composite
def good_obstacles(draw, around=(0.0, 0.0)):
    """Valid obstacles near ``around`` (the vehicle), in every accepted container; returns
    (value as passed, rows as Python floats)."""
    k = draw(st.integers(0, 5))
    rows = []
    for _ in range(k):
        kind = draw(st.sampled_from(["near", "near", "near", "huge", "far", "point"]))
        if kind == "near":
            rows.append((around[0] + draw(near), around[1] + draw(near), draw(st.floats(0.0, 2.0))))
        elif kind == "point":
            rows.append((around[0] + draw(near), around[1] + draw(near), 0.0))
        elif kind == "far":
            rows.append((draw(finite), draw(finite), draw(st.floats(0.0, 1e300))))
        else:            # a huge circle whose edge passes within a few metres of the vehicle, or contains it
            D = 10.0 ** draw(st.floats(6.5, 15.0))
            a = draw(st.floats(-math.pi, math.pi))
            gap = draw(st.floats(-5.0, 5.0))
            rows.append((around[0] + D * math.cos(a), around[1] + D * math.sin(a), D - gap))
    form = draw(st.sampled_from(["list", "tuple", "generator", "array", "lists", "arrays"]))
    if form == "list":
        value = list(rows)
    elif form == "tuple":
        value = tuple(rows)
    elif form == "generator":
        value = (r for r in rows)
    elif form == "array":
        value = np.array(rows, dtype=float).reshape(-1, 3)
    elif form == "lists":
        value = [list(r) for r in rows]
    else:
        value = [np.array(r) for r in rows]
    return value, rows


bad_obstacles = st.one_of(
    st.just([(1, 2), (3, 4), (5, 6)]), st.just([(1.0, 1.0)]), st.just([(1.0, 1.0, 1.0, 1.0)]),
    st.just(np.zeros((3, 2))), st.just(np.zeros((2, 4))), st.just(np.zeros(3)), st.just(np.zeros((1, 1, 3))),
    st.just([(1.0, 1.0, -0.1)]), st.just([(np.nan, 1.0, 1.0)]), st.just([(1.0, 1.0, math.inf)]),
    st.just(np.array([[0.0, 0.0, -1.0]])), st.just(np.array([[0.0, np.inf, 1.0]])),
    st.just([(10**400, 0, 1)]), st.just([(True, 0.0, 1.0)]), st.just([("1", 0.0, 1.0)]), st.just([(1j, 0.0, 1.0)]),
    st.just("xyz"), st.just(b"xyz"), st.just(5), st.just(3.0), st.just(np.ma.array([[1.0, 2.0, 3.0]])),
    st.just(np.array([[1.0, 2.0, 3.0]], dtype=object)), st.just(np.array([[1, 0, 1]], dtype=bool)),
    st.just([[(1.0, 2.0, 3.0)]]), st.just([None]), st.just([(1.0, 2.0, 3.0), "abc"]),
    st.just(range(3)), st.builds(lambda: iter([(1.0, 2.0, 3.0), (1.0, 2.0)])))   # a fresh iterator each time


# ------------------------------------------------------------------ oracles
def _exactly_inside(s, rows):
    """The on-line obstacles that contain the vehicle (|c − p| < r, in exact arithmetic)."""
    x, y = Fraction(s[0]), Fraction(s[1])
    return [i for i, (ox, oy, r) in enumerate(rows) if (Fraction(ox) - x) ** 2 + (Fraction(oy) - y) ** 2 < Fraction(r) ** 2]


def _near_boundary(s, rows):
    """True when the vehicle is within a few ulps of an obstacle's edge (either answer is right)."""
    for ox, oy, r in rows:
        d = math.hypot(ox - s[0], oy - s[1])
        if abs(d - r) <= 16 * math.ulp(max(d, r, abs(s[0]) + abs(s[1]), 1e-300)):
            return True
    return False


def _world_samples(tables, s, i):
    p = tables.cloud_paths[i, 1:, :2]
    c, sn = math.cos(s[2]), math.sin(s[2])
    return s[0] + c * p[:, 0] - sn * p[:, 1], s[1] + sn * p[:, 0] + c * p[:, 1]


def _entered(tables, s, i, rows):
    """Obstacles (indices) that the path of cloud point ``i`` flown from ``s`` enters
    (a sample after the start closer than r to the centre, beyond rounding)."""
    wx, wy = _world_samples(tables, s, i)
    out = []
    with np.errstate(over="ignore", invalid="ignore"):
        for j, (ox, oy, r) in enumerate(rows):
            clr = np.hypot(wx - ox, wy - oy) - r
            tol = 1e-9 + 16 * math.ulp(max(abs(ox) + abs(s[0]), abs(oy) + abs(s[1]), r))
            if np.any(clr < -tol):
                out.append(j)
    return out


# ------------------------------------------------------------------ parsers
@SETTINGS
@given(good_pose())
def test_parse_pose_accepts_real_finite_triples_as_python_floats(p):
    v, floats = p
    got, why = parse_pose(v)
    assert why is None and got == floats and all(type(e) is float for e in got)


@SETTINGS
@given(bad_pose())
def test_parse_pose_refuses_everything_else_with_a_reason(v):
    got, why = parse_pose(v)
    assert got is None and isinstance(why, str) and why


@SETTINGS
@given(good_obstacles())
def test_parse_obstacles_accepts_any_iterable_of_triples(o):
    value, rows = o
    got, why = parse_obstacles(value)
    assert why is None
    if not rows:
        assert got is None
    else:
        assert got.dtype == np.float64 and got.shape == (len(rows), 3)
        np.testing.assert_array_equal(got, np.array(rows))


@SETTINGS
@given(bad_obstacles)
def test_parse_obstacles_refuses_what_is_not_a_list_of_triples(o):
    got, why = parse_obstacles(o)
    assert got is None and isinstance(why, str) and why


def test_wrong_lengths_are_refused_never_reshaped(ctl):
    d = ctl.step((0.0, 0.0, 0.0), TARGET, [(1, 2), (3, 4), (5, 6)])
    assert d.status is Status.INVALID_OBSTACLES and "obstacle 0" in d.message and "2 element" in d.message


def test_an_endless_generator_is_refused_at_the_cap(ctl):
    def endless():
        while True:
            yield (50.0, 50.0, 1.0)
    d = ctl.step((0.0, 0.0, 0.0), TARGET, endless())
    assert d.status is Status.INVALID_OBSTACLES and str(MAX_OBSTACLES) in d.message


def test_a_generator_that_raises_is_an_invalid_input_not_an_error(ctl):
    def broken():
        yield (5.0, 5.0, 1.0)
        raise RuntimeError("sensor gone")
    d = ctl.step((0.0, 0.0, 0.0), TARGET, broken())
    assert d.status is Status.INVALID_OBSTACLES and "sensor gone" in d.message


def test_messages_name_the_input_and_the_reason(ctl):
    assert "state" in (m := ctl.step([10**400, 0, 0], TARGET).message) and "beyond float range" in m
    assert "bool" in ctl.step((True, 0.0, 0.0), TARGET).message
    assert "target" in (m := ctl.step((0.0, 0.0, 0.0), "abc").message) and "str" in m
    assert "complex" in ctl.step((0.0, 0.0, 1j), TARGET).message
    assert "masked" in ctl.step(np.ma.array([0.0, 0.0, 0.0]), TARGET).message


# ------------------------------------------------------------------ the step
@SETTINGS
@given(st.one_of(good_pose(), bad_pose().map(lambda v: (v, None))),
       st.one_of(good_pose(), bad_pose().map(lambda v: (v, None))),
       st.one_of(good_obstacles(), bad_obstacles.map(lambda v: (v, None))))
def test_step_never_raises_and_invalid_inputs_get_their_status(ctl, state, target, obstacles):
    (sv, s), (tv, t), (ov, rows) = state, target, obstacles
    d = ctl.step(sv, tv, ov)
    assert isinstance(d.status, Status) and d.message is not None
    if s is None:
        assert d.status is Status.INVALID_STATE
    elif t is None:
        assert d.status is Status.INVALID_TARGET
    elif rows is None:
        assert d.status is Status.INVALID_OBSTACLES
    else:
        assert d.status not in (Status.INVALID_STATE, Status.INVALID_TARGET, Status.INVALID_OBSTACLES,
                                Status.INTERNAL_ERROR), d.message
    if s is None or t is None:
        assert math.isnan(ctl.value(sv, tv))


@st.composite
def flight(draw):
    """A valid state near the target (in the table), and valid obstacles around it."""
    s = (draw(st.floats(-3.0, 6.0)), draw(st.floats(-3.0, 5.0)), draw(st.floats(-math.pi, math.pi)))
    value, rows = draw(good_obstacles(around=s[:2]))
    return s, value, rows


@SETTINGS
@given(flight())
def test_no_ok_decision_flies_into_an_obstacle_and_inside_gets_its_status(ctl, small_tables, f):
    s, value, rows = f
    assume(not _near_boundary(s, rows))
    d = ctl.step(s, TARGET, value)
    inside = _exactly_inside(s, rows)
    if inside:
        assert d.status is Status.INSIDE_OBSTACLE, d.message
        assert d.index >= 0 and d.is_fallback and d.value == math.inf
        np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index])
    else:
        assert d.status is not Status.INSIDE_OBSTACLE
    if d.status in CHOSEN:
        assert _entered(small_tables, s, d.index, rows) == [], (d.status, d.message)


def test_a_huge_obstacle_that_contains_the_vehicle_is_not_ignored(ctl):
    d = ctl.step((0.0, 0.0, 0.0), TARGET, [(2e154, 0.0, 2.5e154)])
    assert d.status is Status.INSIDE_OBSTACLE and d.index >= 0
    d = ctl.step((1e300, -1e300, 0.0), TARGET, np.array([[-1.7e308, 1.7e308, 1.7e308]]))
    assert d.status is not Status.INTERNAL_ERROR


@pytest.mark.parametrize("D", [2e6, 1e9, 1e13])
def test_a_huge_circle_just_ahead_masks_like_a_wall(small_tables, D):
    """Its edge 1 m ahead, its centre D away: the step must not lose it to rounding (the
    conservative local circle) nor treat it as out of reach."""
    ctl = Controller(small_tables, budget_us=1e9, obstacle_margin_m=0.0)
    s = (0.0, 0.0, 0.0)
    rows = [(1.0 + D, 0.0, D)]
    free = ctl.step(s, (6.0, 0.0, 0.0))
    assert _entered(small_tables, s, free.index, rows)           # unmasked, the best path crosses x = 1
    d = ctl.step(s, (6.0, 0.0, 0.0), rows)
    assert d.status in CHOSEN | {Status.ALL_BLOCKED} and _entered(small_tables, s, d.index, rows) == []
    assert d.status in CHOSEN                                   # turning away is possible


def test_inside_an_obstacle_flies_the_path_that_ends_clearest(ctl, small_tables):
    s, obs = (0.0, 0.0, 0.3), [(0.4, 0.1, 1.5), (-2.5, 0.0, 0.5)]
    d = ctl.step(s, TARGET, obs)
    assert d.status is Status.INSIDE_OBSTACLE and "inside obstacle 0" in d.message
    ends = []
    for i in range(len(small_tables.cloud_paths)):
        wx, wy = _world_samples(small_tables, s, i)
        ends.append(min(math.hypot(wx[-1] - ox, wy[-1] - oy) - r for ox, oy, r in obs))
    assert ends[d.index] == pytest.approx(max(ends), abs=1e-9)
    np.testing.assert_array_equal(d.controls, small_tables.cloud_controls[d.index])


def test_far_obstacles_change_nothing(ctl):
    s = (0.5, -1.0, 0.3)
    far = [(FAR_M * 10, 0.0, 5.0), (-1e300, 1e300, 1e200), (1.7e308, -1.7e308, 0.0)]
    a, b = ctl.step(s, TARGET), ctl.step(s, TARGET, far)
    assert b.status is a.status is Status.OK and b.index == a.index


def test_the_except_branch_never_raises(small_tables):
    class Nasty(Exception):
        def __str__(self):
            raise ValueError("no str")

    c = Controller(small_tables)

    def boom(*a):
        raise Nasty()
    c._step = boom
    d = c.step([10**400, 0, 0], TARGET)              # the state cannot be parsed either
    assert d.status is Status.INTERNAL_ERROR and "Nasty" in d.message and math.isnan(d.predicted_state[0])
    d = c.step((0.0, 0.0, 0.0), TARGET)
    assert d.status is Status.INTERNAL_ERROR and np.isfinite(d.predicted_state).all()


@SETTINGS
@given(st.one_of(bad_pose(), good_pose().map(lambda p: p[0])), st.one_of(bad_pose(), bad_scalar, finite))
def test_value_never_raises(ctl, state, time_to_go):
    v = ctl.value(state, TARGET, time_to_go)
    assert isinstance(v, float)
