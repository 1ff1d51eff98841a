"""The step's time planning (issue 11, budget): peak estimates, the detours' batch model, the
contours prepared between ticks, the warm-up. None of these may change a decision made with
time to spare; they only move work or plan the cuts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asmpc.online import Controller
from asmpc.online.obstacles import ALWAYS_MASKED, DetourCost, decaying_peak

WALL = [(3.0, y) for y in np.linspace(-2.0, 2.0, 9)]
OBSTACLES = [(2.0, 1.5, 0.4), (2.5, -1.2, 0.5), (1.0, -2.0, 0.3)]


def test_decaying_peak_follows_a_rise_at_once_and_a_fall_slowly():
    assert decaying_peak(100.0, 300.0) == 300.0
    p = 300.0
    for _ in range(10):
        p = decaying_peak(p, 100.0)
    assert 100.0 < p < 300.0 and p == pytest.approx(max(100.0, 300.0 * 0.97 ** 10))
    for _ in range(200):
        p = decaying_peak(p, 100.0)
    assert p == 100.0                           # never below what was measured last


def test_detour_batch_fits_by_the_peak_unit_less_the_batch_overhead():
    d = DetourCost(np.zeros(4), np.zeros(4), np.zeros(4), reach=5.0, cost_per_m=1.0)
    d.unit_peak_ns = 10_000.0
    assert d.fits(-1.0) == 0 and d.fits(0.0) == 0 and d.fits(math.nan) == 0 and d.fits(math.inf) >= 10**9
    assert d.fits(d.BATCH_OVERHEAD * 10_000.0 + 1.0) == 0          # the overhead alone
    assert d.fits((d.BATCH_OVERHEAD + 3) * 10_000.0 + 1.0) == 3
    assert all(d.fits(x) <= d.fits(x + 5_000.0) for x in np.linspace(0, 1e6, 50))


def test_prepared_contours_give_the_same_decisions_and_spare_the_step_their_shapes(small_tables):
    """Controller.prepare_contours (called when a sweep arrives): the step that then passes the
    same polylines finds their chain and enclosing circle kept, and decides exactly as a
    controller that computed them itself."""
    a = Controller(small_tables, budget_us=1e7)
    b = Controller(small_tables, budget_us=1e7)
    assert b.prepare_contours([WALL]) is True and len(b._contours) == 1
    calls = []
    orig = b._contour_shapes

    def counting(polys):
        before = len(b._contours)
        out = orig(polys)
        calls.append(len(b._contours) - before)      # shapes computed in this call
        return out
    b._contour_shapes = counting
    for s in [(0.0, 0.0, 0.0), (0.5, 0.3, 0.2), (-0.5, -0.4, -0.3)]:
        da = a.step(s, (6.0, 0.0, 0.0), OBSTACLES, contours=[WALL])
        db = b.step(s, (6.0, 0.0, 0.0), OBSTACLES, contours=[WALL])
        assert (da.index, da.value, da.status) == (db.index, db.value, db.status)
    assert calls == [0, 0, 0]


@pytest.mark.parametrize("bad", ["not contours", [[(0.0, math.nan)]], [[("x", 1.0)]], 5])
def test_prepare_contours_refuses_what_the_step_would_and_never_raises(small_tables, bad):
    c = Controller(small_tables)
    assert c.prepare_contours(bad) is False
    assert c._contours == {}
    assert c.prepare_contours(None) is True and c.prepare_contours([]) is True


def test_warm_up_measures_the_cut_times_and_changes_no_decision(small_tables):
    """Controller.warm_up: steps on a made-up scene set the planning times to measured ones
    (the set-up's guesses replaced), and a warmed controller with time to spare decides as a
    cold one; its plan and contour cache are left empty."""
    cold = Controller(small_tables, budget_us=1e7)
    warm = Controller(small_tables, budget_us=1e7)
    guesses = (warm._tail_peak_ns, warm._detour.unit_peak_ns, warm._pathmask.pass_peak_ns)
    assert warm.warm_up() == 6
    now = (warm._tail_peak_ns, warm._detour.unit_peak_ns, warm._pathmask.pass_peak_ns)
    assert now != guesses and all(v > 0 for v in now)
    assert warm._contours == {} and warm._plan is None
    rng = np.random.default_rng(3)
    for _ in range(6):
        s = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
        da = cold.step(s, (6.0, 1.0, 0.0), OBSTACLES, contours=[WALL])
        db = warm.step(s, (6.0, 1.0, 0.0), OBSTACLES, contours=[WALL])
        assert (da.index, da.value, da.status) == (db.index, db.value, db.status)


def test_a_spent_budget_still_masks_the_nearest_obstacles(small_tables):
    """The step's safety minimum whatever the estimates say: with no time left (budget ~0) the
    ALWAYS_MASKED nearest obstacles are still masked and one chunk is evaluated."""
    import re
    c = Controller(small_tables, budget_us=1e7)
    c.warm_up()
    R = c._reach                                       # all of them within the cloud's reach
    obs = [(R * (0.3 + 0.6 * k / 22) * math.cos(a), R * (0.3 + 0.6 * k / 22) * math.sin(a), 0.02 * R)
           for k, a in enumerate(np.linspace(-2.5, 2.5, ALWAYS_MASKED + 6))]
    d = c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), obs, budget_us=1e-3)
    assert d.status.value == "budget_exceeded" and d.evaluated > 0, d.message
    m = re.search(r"(\d+) of (\d+) obstacles in reach masked", d.message)
    assert m is not None, d.message
    assert int(m.group(1)) >= ALWAYS_MASKED and int(m.group(2)) > ALWAYS_MASKED


SCENE = [(1.0, 0.15, 0.2), (1.6, -0.3, 0.2), (2.5, 0.4, 0.3)]


@pytest.mark.parametrize("which", ["escape_setup", "escape_batch", "detour_unit"])
def test_one_slow_spike_does_not_switch_a_stage_off(small_tables, which):
    """A peak is only measured when its work runs: one spike (a page fault, a preemption) set
    it so high that the work was skipped at every later step (found by review). Skipped, the
    peak is halved, so the work runs again within a few steps."""
    c = Controller(small_tables, budget_us=1e5)          # 100 ms: everything fits normally
    c.warm_up()
    spike = 1e9                                          # 1 s: nothing fits
    if which == "escape_setup":
        c._esc_setup_peak_ns = spike
    elif which == "escape_batch":
        c._esc_peak_ns = spike
    else:
        c._detour.unit_peak_ns = spike
    word = "escape test on 0" if which != "detour_unit" else "detours around 0"
    msgs = [c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), SCENE).message for _ in range(12)]
    assert word in msgs[0]
    assert not any(word in m for m in msgs[8:]), msgs


def test_no_escape_cut_is_reported_when_no_maneuver_reaches_an_obstacle(small_tables):
    """An obstacle the step keeps but no maneuver reaches: the escape test has nothing to do,
    so a tight budget must not report it cut (found by review: budget_exceeded at every step)."""
    c = Controller(small_tables, budget_us=1e7)
    far = c._escape.reach + c._call_keep_m + c._esc_slack_max + 0.5
    obs = [(far, 0.0, 0.1)]
    c._esc_setup_peak_ns = c._esc_peak_ns = 1e12         # would never fit
    d = c.step((0.0, 0.0, 0.0), (6.0, 0.0, 0.0), obs)
    assert "escape test" not in d.message


def test_warm_up_mid_mission_leaves_the_drift_observer_and_plan_alone(small_tables):
    """warm_up between two steps of a mission with a drift observer (found by a stranger
    trial: it reset the observer, and the next steps differed): the steps after it are those of
    a controller never warmed up."""
    a = Controller(small_tables, budget_us=1e7, observe_current=True)
    b = Controller(small_tables, budget_us=1e7, observe_current=True)
    s = (0.0, 0.0, 0.0)
    for k in range(12):
        da = a.step(s, (6.0, 1.0, 0.0), OBSTACLES)
        db = b.step(s, (6.0, 1.0, 0.0), OBSTACLES)
        assert (da.index, da.value, da.status) == (db.index, db.value, db.status), k
        if k == 3:
            assert b.warm_up() == 6
        p = da.predicted_state
        s = (float(p[0]) + 0.02, float(p[1]) - 0.01, float(p[2]))     # a small drift to observe
