"""The fixed-rate loop (asmpc.onboard.loop): hold between decisions, replan cadence, and the safe
fallback on a stale state, an invalid state and a missed deadline, each within one control period."""

import math
import threading

import numpy as np
import pytest

from asmpc.online import Controller
from asmpc.onboard import DEADLINE, STALE, FixedRateLoop, StateMailbox

P = 0.1          # 10 Hz


@pytest.fixture(scope="module")
def tables(request):
    """build/unicycle.h5 when built (fast), else the session's small unicycle build (CI)."""
    from pathlib import Path
    from asmpc.online import load_tables
    p = Path(__file__).resolve().parents[1] / "build" / "unicycle.h5"
    if p.exists():
        return load_tables(p)
    return request.getfixturevalue("small_tables")


@pytest.fixture
def loop(tables):
    # a budget no loaded host exceeds: these tests are about holding and replanning, and a
    # budget_exceeded step is (rightly) retried at the next tick
    lp = FixedRateLoop(Controller(tables, budget_us=1e6), rate_hz=10.0, max_state_age_s=0.35)
    lp.set_target((4.0, 3.0, 0.5))
    return lp


def fallback_of(tables):
    return tuple(float(v) for v in np.asarray(tables.fallback_controls)[0])


def test_holds_the_decisions_controls_zero_order_and_replans_every_replan_s(loop):
    cmds = []
    for k in range(int(3 * loop.replan_s / P) + 1):
        t = k * P
        loop.feed(t, (0.2 * t, 0.1 * t, 0.05))
        cmds.append(loop.tick(t))
    assert not any(c.fallback for c in cmds)
    stepped = [c for c in cmds if c.stepped]
    gaps = np.diff([c.t for c in stepped])
    assert np.allclose(gaps, loop.replan_s, atol=P / 2), gaps          # one step per replan period
    for c in cmds:
        d = c.decision
        t0 = max(s.t for s in stepped if s.t <= c.t + 1e-9)
        j = min(int((c.t - t0 + 1e-9) // d.segment_s), len(d.controls) - 1)
        assert c.controls == tuple(d.controls[j])                       # the segment in force, unblended


def test_reference_interpolates_to_the_predicted_state(loop):
    loop.feed(0.0, (0.0, 0.0, 0.0))
    c0 = loop.tick(0.0)
    d = c0.decision
    assert c0.reference == pytest.approx((0.0, 0.0, 0.0))
    loop.feed(d.hold_s / 2, (9.0, 9.0, 9.0))          # a later sample does not move the held plan's reference
    c = loop.tick(d.hold_s / 2)
    want = 0.5 * d.predicted_state
    assert c.reference[:2] == pytest.approx(tuple(want[:2]))
    assert math.cos(c.reference[2] - want[2]) > 0.999


def test_stale_state_gives_the_fallback_within_one_control_period(loop, tables):
    loop.feed(0.0, (0.0, 0.0, 0.3))
    t, cmd = 0.0, loop.tick(0.0)
    assert not cmd.fallback
    while not cmd.fallback:                       # no more samples: the sensor died
        t = round(t + P, 9)
        cmd = loop.tick(t)
        assert t < 5.0
    # the first tick at which the sample is older than the limit commands the fallback
    assert loop.max_state_age_s < t <= loop.max_state_age_s + P
    assert cmd.status == STALE and cmd.controls == fallback_of(tables)
    assert cmd.reference[2] == pytest.approx(0.3) and cmd.reference[:2] == (0.0, 0.0)   # straight on
    # a fresh sample: a decision again at the next tick
    loop.feed(t + P, (0.0, 0.0, 0.3))
    cmd = loop.tick(t + P)
    assert cmd.stepped and not cmd.fallback


def test_no_sample_at_all_is_stale(loop, tables):
    c = loop.tick(0.0)
    assert c.fallback and c.status == STALE and c.controls == fallback_of(tables)
    assert all(math.isnan(v) for v in c.reference)


def test_invalid_state_gives_the_fallback_at_once_and_retries_every_tick(loop, tables):
    loop.feed(0.0, (0.0, 0.0, 0.0))
    assert not loop.tick(0.0).fallback
    loop.feed(0.1, (float("nan"), 0.0, 0.0))
    c = loop.tick(0.1)                                   # the held decision is not trusted any more
    assert c.fallback and c.status == "invalid_state" and c.controls == fallback_of(tables)
    assert c.reference[:2] == (0.0, 0.0)                  # the last valid sample, held straight
    loop.feed(0.2, (0.0, 0.0, 0.0))
    c = loop.tick(0.2)
    assert c.stepped and not c.fallback                  # not a replan period later


def test_missed_deadline_gives_the_fallback_and_retries(tables):
    lp = FixedRateLoop(Controller(tables), rate_hz=10.0, deadline_s=1e-9)
    lp.set_target((4.0, 3.0, 0.5))
    for k in range(3):
        lp.feed(k * P, (0.0, 0.0, 0.0))
        c = lp.tick(k * P)
        assert c.stepped and c.fallback and c.status == DEADLINE
        assert c.controls == fallback_of(tables)
    tm = lp.timing(2000.0)
    assert tm["missed"] == 3 and tm["steps"] == 3 and tm["statuses"] == {DEADLINE: 3}
    assert {"p50", "p99", "p99.9", "max"} <= set(tm["step_us"])


def test_timing_ring_buffer_wraps(tables):
    lp = FixedRateLoop(Controller(tables), rate_hz=10.0, history=4, replan_s=0.5)
    lp.set_target((4.0, 3.0, 0.5))
    for k in range(40):
        lp.feed(k * P, (0.0, 0.0, 0.0))
        lp.tick(k * P)
    tm = lp.timing()
    assert lp.steps == 8 and tm["steps"] == 4 and tm["step_us"]["n"] == 4


def test_bad_settings_are_refused(tables):
    for kw in ({"rate_hz": 0}, {"max_state_age_s": -1}, {"deadline_s": float("nan")}, {"history": 0}):
        with pytest.raises(ValueError):
            FixedRateLoop(Controller(tables), **kw)


def test_tick_never_raises(loop):
    loop.feed(0.0, (0.0, 0.0, 0.0))
    loop.target = "nonsense"                        # broken by hand: the runtime says invalid_target
    c = loop.tick(0.0)
    assert c.fallback


def test_mailbox_handoff_is_consistent_under_a_writer_thread():
    box = StateMailbox()
    stop = threading.Event()

    def writer():
        k = 0
        while not stop.is_set():
            k += 1
            box.put(float(k), (float(k), float(k), float(k)), (float(k),) * 4)

    th = threading.Thread(target=writer)
    th.start()
    try:
        last = 0
        for _ in range(20000):
            s = box.latest()
            if s is None:
                continue
            seq, t, st, ds = s
            assert st == (t, t, t) and ds == (t,) * 4 and seq == int(t)     # never torn
            assert seq >= last                                               # newest wins, never older
            last = seq
    finally:
        stop.set()
        th.join()
    assert last > 0


def test_feed_never_raises_and_garbage_is_invalid_state(loop, tables):
    """The sensor thread must not die on a bad sample: what is not numbers is an invalid state."""
    for bad in (("a", 0.0, 0.0), None, 5, object()):
        loop.feed(0.0, bad)
        c = loop.tick(0.0)
        assert c.fallback and c.status == "invalid_state" and c.controls == fallback_of(tables)
        loop.mailbox.clear()
    loop.feed("not a time", (0.0, 0.0, 0.0))
    assert loop.tick(0.0).status == STALE
    loop.feed(0.1, (0.0, 0.0, 0.0))                      # and the next good sample flies again
    assert not loop.tick(0.1).fallback


def test_a_late_out_of_order_sample_does_not_replace_a_newer_one(loop):
    loop.feed(10.0, (0.0, 0.0, 0.0))
    loop.feed(9.5, (1.0, 1.0, 1.0))                      # delayed in the network, arrives second
    assert loop.mailbox.latest()[1] == 10.0 and loop.mailbox.dropped == 1
    c = loop.tick(10.05)                                 # was stale (the 9.5 s sample, 0.55 s old)
    assert not c.fallback and c.status != STALE


def test_a_restarted_clock_recovers_after_one_stale_tick(loop):
    loop.feed(500.0, (0.0, 0.0, 0.0))
    assert not loop.tick(500.0).fallback
    # the caller's clock restarts at 0: the held sample is "from the future"
    loop.feed(0.0, (0.0, 0.0, 0.0))                      # dropped (older than the one held)...
    assert loop.tick(0.0).status == STALE                # ...the fallback, and the mailbox let go
    loop.feed(0.1, (0.0, 0.0, 0.0))
    assert not loop.tick(0.1).fallback                   # was stale forever


def test_tick_at_a_time_that_is_no_number_is_the_fallback(loop, tables):
    loop.feed(0.0, (0.0, 0.0, 0.0))
    for now in ("x", None, float("nan"), float("inf")):
        c = loop.tick(now)
        assert c.fallback and c.controls == fallback_of(tables) and isinstance(c.t, float)


def test_carrot_flies_to_a_waypoint_300_m_away(tables):
    """Farther than the grid covers (unicycle ±12 m) the loop aims at the carrot on the line to the
    target: the vehicle gets there with every status a decision (was out_of_table, the fallback)."""
    ctl = Controller(tables)
    lp = FixedRateLoop(ctl, rate_hz=10.0)
    assert lp.carrot_m == pytest.approx(ctl.carrot_m) and lp.position_range_m == ctl.position_range_m
    assert 0 < lp.carrot_m < lp.position_range_m < 300.0
    goal = (300.0 * math.cos(0.6), 300.0 * math.sin(0.6), 0.6)
    lp.set_target(goal)
    x = np.array([0.0, 0.0, -2.0])                       # facing away from it
    iw, iv = tables.control_names.index("turn_rate"), tables.control_names.index("speed")
    statuses, best = set(), 1e9
    for k in range(6000):
        t = k * P
        lp.feed(t, tuple(x))
        c = lp.tick(t)
        statuses.add(c.status)
        assert not c.fallback, (k, c.status)
        if c.stepped:
            d = math.hypot(goal[0] - x[0], goal[1] - x[1])
            if d > lp.position_range_m:                   # the carrot: carrot_m along the line, its heading
                assert math.hypot(c.aim[0] - x[0], c.aim[1] - x[1]) == pytest.approx(lp.carrot_m)
                assert math.cos(c.aim[2] - math.atan2(goal[1] - x[1], goal[0] - x[0])) == pytest.approx(1.0)
            else:
                assert c.aim == goal
        # unicycle kinematics under the held control (turn rate, speed)
        w, v = c.controls[iw], c.controls[iv]
        x = x + P * np.array([v * math.cos(x[2]), v * math.sin(x[2]), w])
        best = min(best, math.hypot(goal[0] - x[0], goal[1] - x[1]))
        if best < 0.5:
            break
    assert best < 0.5, best
    assert statuses <= {"ok", "budget_exceeded", "margin_relaxed"}, statuses
    assert lp.carrot_steps > 50


def test_set_realtime_refuses_bad_priorities():
    from asmpc.onboard import set_realtime
    for bad in (0, 100, -3, 1.5, "10"):
        with pytest.raises(ValueError, match="priority"):
            set_realtime(bad)
