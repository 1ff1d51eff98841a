"""The formation-pattern automaton of Fig. 6.9c and the 3-vehicle narrow passage (issue 13):
triangle -> line -> triangle, 0 collisions, on the small unicycle tables."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from asmpc.online.automata import formation_pattern as fp

SEQUENCE = [fp.BEGIN, fp.TRIANGLE, fp.TO_LINE, fp.LINE, fp.TO_TRIANGLE, fp.TRIANGLE, fp.END]


def _ctx(**kw):
    base = dict(track_length_m=28.0, gap_entry_along_m=11.0, gap_exit_along_m=13.0, gap_width_m=2.0,
                triangle_width_m=3.8, line_width_m=1.4, switch_distance_m=6.5, clear_m=1.0, switch_s=8.0)
    base.update(kw)
    return fp.PatternContext(**base)


# -- the automaton's guards on constructed situations ----------------------------------------------

def test_thin_passage_fires_only_for_a_gap_the_triangle_does_not_fit_and_the_line_does():
    assert not fp.thin_passage(_ctx(front_along_m=4.0))                     # 7 m ahead: not yet
    assert fp.thin_passage(_ctx(front_along_m=4.5))                         # 6.5 m: switch now
    assert fp.thin_passage(_ctx(front_along_m=12.0))                        # inside it, still thin
    assert not fp.thin_passage(_ctx(front_along_m=13.0))                    # front past the exit
    assert not fp.thin_passage(_ctx(front_along_m=5.0, gap_width_m=4.0))    # the triangle fits
    assert not fp.thin_passage(_ctx(front_along_m=5.0, gap_width_m=1.0))    # the line does not fit
    assert fp.thin_passage(_ctx(front_along_m=5.0, gap_width_m=1.4))        # exactly the line's width
    assert not fp.thin_passage(_ctx(front_along_m=5.0, gap_width_m=3.8))    # exactly the triangle's: fits
    assert not fp.thin_passage(_ctx(front_along_m=5.0, gap_entry_along_m=math.inf, gap_exit_along_m=math.inf))
    assert not fp.thin_passage(_ctx(front_along_m=math.nan))                # NaN compares false


def test_obstacle_overcome_needs_every_vehicle_past_the_exit_by_clear_m():
    assert fp.obstacle_overcome(_ctx(vehicles_along_m=(16.0, 14.5, 14.01)))
    assert not fp.obstacle_overcome(_ctx(vehicles_along_m=(16.0, 14.5, 14.0)))   # strict: more than clear_m
    assert not fp.obstacle_overcome(_ctx(vehicles_along_m=(16.0, 14.5, 12.0)))   # the last one still in it
    assert not fp.obstacle_overcome(_ctx(vehicles_along_m=()))                    # nobody known: not overcome
    assert not fp.obstacle_overcome(_ctx(vehicles_along_m=(16.0, math.nan, 15.0)))


def test_switch_done_and_end_of_track():
    c = _ctx(t_s=10.0, switch_started_s=2.0)
    assert fp.switch_done(c) and not fp.switch_done(_ctx(t_s=9.9, switch_started_s=2.0))
    assert not fp.switch_done(_ctx(t_s=10.0))                 # no switch begun (NaN)
    assert fp.end_of_track(_ctx(front_along_m=28.0)) and not fp.end_of_track(_ctx(front_along_m=27.9))


def test_the_automaton_walks_triangle_line_triangle_on_a_constructed_run():
    """The context driven by hand along the track: the place sequence and the resets' stamps."""
    r = fp.FORMATION_PATTERN.runner()
    c = _ctx()
    r.evaluate(c, 0.0)
    assert r.place == fp.BEGIN                         # Start Survey is manual
    r.fire("start_survey", c, 0.0)
    for t in np.arange(0.0, 70.0, 0.1):
        c.t_s, c.front_along_m = float(t), 0.5 * float(t)
        c.vehicles_along_m = (c.front_along_m, c.front_along_m - 1.6, c.front_along_m - 3.2)
        r.evaluate(c, float(t))
    assert r.places_visited() == SEQUENCE
    t = {e.event: e.t_s for e in r.log}
    assert t["thin_passage"] == pytest.approx(9.0)                    # front at 11 − 6.5 = 4.5 m
    assert t["line_formed"] == pytest.approx(17.0)                    # + switch_s
    assert t["obstacle_overcome"] == pytest.approx(34.5, abs=0.11)    # last at 13 + 1 m: front at 17.2 m
    assert t["triangle_formed"] == pytest.approx(t["obstacle_overcome"] + 8.0)
    assert t["end_of_track"] == pytest.approx(56.0)
    assert not r.faults


def test_a_wide_gap_keeps_the_triangle():
    r = fp.FORMATION_PATTERN.runner()
    c = _ctx(gap_width_m=5.0)
    r.fire("start_survey", c, 0.0)
    for t in np.arange(0.0, 60.0, 0.5):
        c.t_s, c.front_along_m = float(t), 0.5 * float(t)
        c.vehicles_along_m = (c.front_along_m,) * 3
        r.evaluate(c, float(t))
    assert r.places_visited() == [fp.BEGIN, fp.TRIANGLE, fp.END]


def test_pattern_blend_and_slot_distances():
    from asmpc.formation.patterns import LINE, TRIANGLE, blend, min_slot_distance, pattern_width
    half = blend(fp.TO_LINE, 4.0, 0.0, 8.0)          # narrowing: along over [0, .75], lateral over [.25, 1]
    assert half[:, 0] == pytest.approx(TRIANGLE[:, 0] + 2 / 3 * (LINE[:, 0] - TRIANGLE[:, 0]))
    assert half[:, 1] == pytest.approx(TRIANGLE[:, 1] + 1 / 3 * (LINE[:, 1] - TRIANGLE[:, 1]))
    back = blend(fp.TO_TRIANGLE, 4.0, 0.0, 8.0)      # widening: lateral first
    assert back[:, 1] == pytest.approx(LINE[:, 1] + 2 / 3 * (TRIANGLE[:, 1] - LINE[:, 1]))
    assert blend(fp.TO_LINE, 20.0, 0.0, 8.0) == pytest.approx(LINE)
    assert blend(fp.TO_TRIANGLE, 0.0, 0.0, 8.0) == pytest.approx(LINE)
    assert blend(fp.TO_TRIANGLE, 8.0, 0.0, 8.0) == pytest.approx(TRIANGLE)
    assert blend(fp.LINE, np.array([0.0, 1.0]), 0.0, 8.0).shape == (2, 3, 2)
    # no two slots closer than the line's spacing on either switch
    assert min_slot_distance(TRIANGLE, LINE) >= 1.6 - 1e-9 and min_slot_distance(LINE, TRIANGLE) >= 1.6 - 1e-9
    assert pattern_width(TRIANGLE, 0.2, 0.5) == pytest.approx(3.8)
    assert pattern_width(LINE, 0.2, 0.5) == pytest.approx(1.4)


# -- the scenario, closed loop ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def controllers(small_tables):
    from asmpc.online import Controller
    return [Controller(small_tables, budget_us=1e5) for _ in range(3)]


def _check(r):
    assert r["places"] == SEQUENCE, r["transitions"]
    assert r["logs_agree"], r["switch_times_s"]
    assert r["reached"], r["final_slot_error_m"]
    assert r["vehicle_collisions"] == 0 and r["obstacle_collisions"] == 0
    assert r["min_vehicle_distance_m"] >= 0.4 and r["min_obstacle_clearance_m"] > 0
    assert r["fallbacks"] == 0 and r["faults"] == 0


@pytest.mark.parametrize("noise_var, comms, run", [(0.0, "perfect", 0), (0.002, "acoustic", 0), (0.002, "acoustic", 1)])
def test_the_formation_passes_the_gap_in_line_and_returns_to_the_triangle(small_tables, controllers, noise_var,
                                                                         comms, run):
    from asmpc.formation.passage import PassageConfig, PassageScenario, run_passage
    # the small tables (3 x 2 controls, 2 segments) hold the slots less tightly than the default ones
    # (5 x 3, 3 segments; final slot errors <= 0.8 m in 80 seeded runs at the default noise, docs/formations.md)
    sc = PassageScenario(noise_var=noise_var, reach_tol_m=1.5)
    r = run_passage(sc, small_tables, 0, run, PassageConfig(comms=comms), controllers=controllers, record=True)
    _check(r)
    # in the gap the vehicles are in single file: nobody beside another there
    P, t = r["positions"], r["times"]
    inside = np.abs(P[..., 0] - sc.gap_along_m) < sc.wall_radius_m
    assert inside.any() and np.all(np.abs(P[..., 1][inside]) < sc.gap_width_m / 2 - sc.vehicle_radius_m)
    assert sc.gap_width_m < 2.4 + 2 * (sc.vehicle_radius_m + small_tables.obstacle_margin_m)   # the triangle does not fit


def test_bad_scenarios_are_refused(small_tables):
    from asmpc.formation.passage import PassageConfig, PassageError, PassageScenario, check_passage
    with pytest.raises(PassageError, match="fits the triangle"):
        check_passage(PassageScenario(gap_width_m=5.0), small_tables, PassageConfig())
    with pytest.raises(PassageError, match="narrower than the line"):
        check_passage(PassageScenario(gap_width_m=1.0), small_tables, PassageConfig())
    with pytest.raises(PassageError, match="speed_mps"):
        check_passage(PassageScenario(speed_mps=0.3), small_tables, PassageConfig())
    with pytest.raises(PassageError, match="comms"):
        PassageConfig(comms="radio")
    with pytest.raises(PassageError, match="gap_width_m"):
        PassageScenario(gap_width_m=-1.0)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "asmpc", "experiment", "formation-passage", *args],
                          capture_output=True, text=True, timeout=120)


def test_formation_passage_cli_json_and_text(small_build):
    p = _cli("--json", "--runs", "1", "--tables", str(small_build.path), "--comms", "perfect")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["summary"]["runs"] == 1 and r["summary"]["collisions"] == 0
    run = r["runs"][0]
    for k in ("reached", "transitions", "min_vehicle_distance_m", "min_obstacle_clearance_m", "collisions"):
        assert k in run
    assert [e["to"] for e in run["transitions"]] == SEQUENCE[1:]
    assert {"t_s", "from", "to", "event"} <= set(run["transitions"][0])


@pytest.mark.parametrize("args, option", [
    (["--runs", "0"], "--runs"),
    (["--gap-width", "5"], "--gap-width"),
    (["--gap-width", "-1"], "--gap-width"),
    (["--keep-out", "0"], "--keep-out"),
    (["--loss", "2"], "--loss"),
    (["--comms", "radio"], "--comms"),
    (["--tables", "/nonexistent.h5"], "--tables"),
])
def test_formation_passage_bad_input_exits_2(small_build, args, option):
    base = ["--tables", str(small_build.path)] if "--tables" not in args else []
    p = _cli(*base, *args)
    assert p.returncode == 2 and option in p.stderr and "Traceback" not in p.stderr, p.stderr
