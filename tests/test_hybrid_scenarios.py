"""Issue 11: the thesis's hybrid-architecture scenarios flown end to end (Figs. 6.10a, 6.12a-f,
no passage), with the automata driven by the range sensor only; their transition logs against
the automata; and the scenario checks that refuse what cannot be simulated."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import EXAMPLES

REACHING = ["fig6_12_a", "fig6_12_b", "fig6_12_c", "fig6_12_d", "fig6_12_e", "fig6_12_f", "fig6_10_a"]


@pytest.fixture(scope="module")
def fly(default_build, default_config):
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    tables = load_tables(default_build.path)
    cache = {}

    def run(name):
        if name not in cache:
            sc = load_scenario_config(EXAMPLES / f"{name}.toml")
            cache[name] = (sc, run_mission(Controller(tables), default_config.model, default_config.cost, sc))
        return cache[name]
    return run


def _declared(automaton) -> set:
    return {(t.source, t.target, t.event) for t in automaton.transitions}


def _check_log(js) -> None:
    """Every logged edge is an edge of its automaton, in time order, each from the place the
    previous edge of that automaton left it in."""
    from asmpc.online.automata import collision_avoidance, main, supervisor
    autos = {"main": main.MAIN, "supervisor": supervisor.SUPERVISOR,
             "obstacles": collision_avoidance.COLLISION_AVOIDANCE_MANAGER}
    at = {k: a.initial for k, a in autos.items()}
    last_t = -np.inf
    for e in js["transitions"]:
        assert (e["from"], e["to"], e["event"]) in _declared(autos[e["automaton"]]), e
        assert e["from"] == at[e["automaton"]], e
        assert e["t_s"] >= last_t
        at[e["automaton"]], last_t = e["to"], e["t_s"]


@pytest.mark.parametrize("name", REACHING)
def test_figure_scenarios_reach_with_clearance(fly, name):
    sc, res = fly(name)
    js = res.to_json_dict()
    assert res.reached and res.collisions == 0, (name, js["stop_reason"])
    assert js["final_mode"] == "destination_reached"
    assert js["safety_distance_m"] == pytest.approx(sc.sensor["safety_distance_m"])
    if sc.obstacles:
        assert js["min_clearance_m"] >= js["safety_distance_m"], name
    _check_log(js)
    places = js["hybrid"]["places"]
    assert places["main"] == ["beginning", "active", "destination_reached", "end"]
    if not sc.obstacles:
        assert places["supervisor"] == ["normal_mpc"] and places["obstacles"] == ["no_obstacle_in_range"]
    else:
        # each encounter: Normal -> Explore (in range) -> Collision Avoidance (crossover points)
        sup = places["supervisor"]
        assert sup[:3] == ["normal_mpc", "explore", "collision_avoidance"], sup
        assert "abort_mission" not in sup
        assert places["obstacles"][:3] == ["no_obstacle_in_range", "read_contour", "update_contour"]


def test_the_controller_is_never_told_the_true_circles(fly):
    sc, res = fly("fig6_12_e")
    true = {(o.x, o.y, o.radius) for o in sc.obstacles}
    told = {tuple(c) for c in res.to_json_dict()["hybrid"]["sensed_circles"]}
    assert told and not (told & true)


def _y_at(res, x0):
    log = res.log
    i = int(np.argmin(np.abs(log["x"] - x0)))
    return float(log["y"][i])


def test_spaced_obstacles_are_passed_between_and_close_ones_around(fly):
    """Fig. 6.12(c): the gap is a safe passage, flown; (d): too close, gone around both."""
    _, spaced = fly("fig6_12_c")           # obstacles at (5, ±1.5), r 0.5
    assert abs(_y_at(spaced, 5.0)) < 1.0 - 0.3
    _, close = fly("fig6_12_d")            # obstacles at (5, ±0.6), r 0.5: 0.2 m apart
    assert abs(_y_at(close, 5.0)) > 1.1 + 0.3
    assert close.to_json_dict()["hybrid"]["crossovers"]


def test_no_passage_aborts_without_collision(fly):
    sc, res = fly("no_passage")
    js = res.to_json_dict()
    assert js["final_mode"] == "mission_aborted" and not res.reached and res.collisions == 0
    _check_log(js)
    assert js["hybrid"]["places"]["supervisor"][-1] == "abort_mission"
    assert js["hybrid"]["places"]["main"] == ["beginning", "active", "mission_aborted", "end"]
    assert res.sim_time_s < sc.time_limit_s / 2      # it stopped at the abort, not at the time limit


def test_no_passage_cli_exits_1_with_the_mode(default_build):
    r = subprocess.run([sys.executable, "-m", "asmpc.cli", "run", EXAMPLES / "unicycle.toml", "--scenario",
                        EXAMPLES / "no_passage.toml", "--tables", default_build.path, "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    js = json.loads(r.stdout)
    assert js["final_mode"] == "mission_aborted" and js["collisions"] == 0
    assert [e["event"] for e in js["transitions"]][-2:] == ["mission_aborted", "end"]


def _scenario_with(tmp_path, obstacles, extra=""):
    text = ("[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [10.0, 0.0, 0.0]\nposition_tolerance_m = 0.25\n"
            "heading_tolerance_rad = 0.2\ntime_limit_s = 30.0\n" + extra)
    for x, y, r in obstacles:
        text += f"\n[[obstacles]]\ncenter = [{x}, {y}]\nradius = {r}\n"
    p = tmp_path / "s.toml"
    p.write_text(text + "\n[sensor]\nsweep_period_s = 0.5\nmax_range_m = 8.0\n")
    return p


@pytest.mark.parametrize("obstacles, extra, key, words", [
    ([(5.0, 0.0, 0.6), (5.8, 0.5, 0.5)], "", "obstacles[1]", "overlap"),
    ([(5.0, 0.0, 0.0)], "", "obstacles[0].radius", "> 0"),
    ([(0.2, 0.0, 0.5)], "", "obstacles[0]", "start is inside"),
    ([(10.0, 0.1, 0.5)], "", "obstacles[0]", "covers the target"),
    ([], "area_m = [1.0, 12.0, -3.0, 3.0]\n", "mission.area_m", "contains the start"),
    ([], "area_m = [0.0, 12.0, 3.0, -3.0]\n", "mission.area_m", "y_min < y_max"),
])
def test_bad_obstacles_and_areas_exit_2_naming_the_problem(default_build, tmp_path, obstacles, extra, key, words):
    p = _scenario_with(tmp_path, obstacles, extra)
    r = subprocess.run([sys.executable, "-m", "asmpc.cli", "run", EXAMPLES / "unicycle.toml", "--scenario", p,
                        "--tables", default_build.path], capture_output=True, text=True)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    assert key in r.stderr and words in r.stderr, r.stderr


def test_touching_obstacles_are_not_overlapping(tmp_path):
    from asmpc.config import load_scenario_config
    p = _scenario_with(tmp_path, [(5.0, 0.0, 0.5), (6.0, 0.0, 0.5)])
    assert len(load_scenario_config(p).obstacles) == 2


def test_overlap_check_scales_to_many_obstacles(tmp_path):
    """10,000 apart circles on a grid load (the sweep is not quadratic), one moved onto its
    neighbour is found."""
    import time
    from asmpc.config import ConfigError, load_scenario_config
    xs = [(20.0 + 1.0 * (i % 100), -50.0 + 1.0 * (i // 100), 0.4) for i in range(10_000)]
    p = _scenario_with(tmp_path, xs)
    t0 = time.perf_counter()
    assert len(load_scenario_config(p).obstacles) == 10_000
    assert time.perf_counter() - t0 < 30.0
    xs[5077] = (xs[5076][0] + 0.5, xs[5076][1], 0.4)
    p = _scenario_with(tmp_path, xs)
    with pytest.raises(ConfigError) as e:
        load_scenario_config(p)
    assert "obstacles[5077]" in str(e.value) and "obstacles[5076]" in str(e.value)


def _hold_over_draws(default_build, default_config, name, draws):
    """Not only the showcase draw: other sensor seeds (200 + k) and starts moved by up to 0.2 m
    and 0.1 rad (the step's budget lifted so the outcome does not depend on the host's load);
    the draws k of ``draws`` out of one seeded sequence, so draw k is the same in either test."""
    import dataclasses
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    ctl = Controller(load_tables(default_build.path), budget_us=1e7)
    base = load_scenario_config(EXAMPLES / f"{name}.toml")
    rng = np.random.default_rng(7)
    for k in range(max(draws) + 1):
        start = (0.0, float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1)))
        if k not in draws:
            continue
        sc = dataclasses.replace(base, start=start, sensor={**base.sensor, "seed": 200 + k})
        res = run_mission(ctl, default_config.model, default_config.cost, sc)
        js = res.to_json_dict()
        assert res.collisions == 0, (name, k)
        if name == "no_passage":
            assert js["final_mode"] == "mission_aborted", (k, js["hybrid"]["places"])
        else:
            assert js["final_mode"] == "destination_reached", (name, k, js["stop_reason"])
            if sc.obstacles:
                assert js["min_clearance_m"] >= js["safety_distance_m"], (name, k)
        _check_log(js)


@pytest.mark.parametrize("name", REACHING + ["no_passage"])
def test_figure_scenarios_hold_over_another_sensor_seed_and_a_moved_start(default_build, default_config, name):
    """Each scenario's outcome off the showcase draw: sensor seed 200 and a moved start."""
    _hold_over_draws(default_build, default_config, name, draws=(0,))


@pytest.mark.slow
@pytest.mark.parametrize("name", REACHING + ["no_passage"])
def test_figure_scenarios_hold_over_sensor_seeds_and_moved_starts(default_build, default_config, name):
    """Two more draws (seeds 201, 202). `make test-all`; the default suite flies draw 0 of the
    same sequence (test_figure_scenarios_hold_over_another_sensor_seed_and_a_moved_start)."""
    _hold_over_draws(default_build, default_config, name, draws=(1, 2))


def test_a_blocked_decision_in_collision_avoidance_aborts_before_it_is_flown(default_build, default_config):
    """Fig. 6.4's "no feasible reach-set trajectory" is found by the decision itself: the
    supervisor aborts at that decision's time, and its escape path is not flown (the LAUV's
    could collide before the next tick). A margin relaxed so far that the clearance kept plus the
    sensed circles' pad is below d_s counts as infeasible too."""
    import dataclasses as dc
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.online.decision import Status
    from asmpc.sim import run_mission
    tables = load_tables(default_build.path)
    sc = load_scenario_config(EXAMPLES / "fig6_12_b.toml")
    plain = run_mission(Controller(tables, budget_us=1e7), default_config.model, default_config.cost, sc)
    js = plain.to_json_dict()
    assert js["final_mode"] == "destination_reached"
    t_ca = min(e["t_s"] for e in js["transitions"] if e["to"] == "collision_avoidance")
    ds = sc.sensor["safety_distance_m"]
    pad = sc.sensor["circle_pad_m"] + 3.0 * sc.sensor["noise_std_m"]     # the sensed circles' allowance
    assert pad < ds

    def relaxed(kept):
        return lambda d: dc.replace(d, status=Status.MARGIN_RELAXED, margin_relaxed=True, clearance_kept_m=kept)
    for change, aborts in ((lambda d: dc.replace(d, status=Status.ALL_BLOCKED), True),
                           (relaxed(0.0), True), (relaxed(ds - pad - 0.01), True),
                           (relaxed(ds - pad + 0.01), False), (relaxed(ds + 0.05), False)):
        calls = []

        class Changed(Controller):
            def step(self, state, target, obstacles=(), current=None, **kw):
                d = super().step(state, target, obstacles, current, **kw)
                calls.append(d)
                return change(d) if len(calls) == n_before_ca + 1 else d
        n_before_ca = sum(r.t < t_ca - 1e-9 for r in plain.records)
        res = run_mission(Changed(tables, budget_us=1e7), default_config.model, default_config.cost, sc)
        j = res.to_json_dict()
        t_dec = res.records[n_before_ca].t
        if aborts:
            assert j["final_mode"] == "mission_aborted", j["stop_reason"]
            abort = [e for e in j["transitions"] if e["to"] == "abort_mission"]
            assert abort and abort[0]["t_s"] == pytest.approx(t_dec)        # at the decision itself
            assert len(res.records) == n_before_ca + 1                      # nothing decided after it
            assert np.asarray(res.log["t"])[-1] <= t_dec + 1e-9              # and nothing flown
        else:
            assert j["final_mode"] == "destination_reached"


@pytest.mark.parametrize("offset", [0.0, 0.7, -1.5])
def test_a_narrow_passable_gap_is_taken_with_the_escape_test_run_in_full(default_build, default_config, offset):
    """examples/narrow_gap.toml: a wall with a 1.6 m gap (a 0.28 m corridor at the keep
    distance), on the line to the target or 1.5 m off it. With the escape test run in full
    (a budget that cuts nothing) the maneuvers keep d_s, not the margin, so the gap is no dead
    end: the vehicle goes through (before, it loitered in front of it and aborted). At 0.7 m
    off, the side circles of the two chains facing the gap are those of the obstacles at
    their ends (fitted nearer the extreme when the first reach takes in two circles); they
    were the chains' enclosing circles, which left no gap, and the mission aborted at 2 s."""
    import dataclasses
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    sc = load_scenario_config(EXAMPLES / "narrow_gap.toml")
    sc = dataclasses.replace(sc, obstacles=tuple(dataclasses.replace(o, y=o.y + offset) for o in sc.obstacles))
    res = run_mission(Controller(load_tables(default_build.path), budget_us=1e7), default_config.model,
                      default_config.cost, sc)
    js = res.to_json_dict()
    assert js["final_mode"] == "destination_reached", js["stop_reason"]
    assert res.collisions == 0 and js["min_clearance_m"] >= js["safety_distance_m"]
    through = [e for e in js["transitions"] if e["automaton"] == "supervisor"]
    assert [e["to"] for e in through[:3]] == ["explore", "collision_avoidance", "normal_mpc"]
    _check_log(js)


def test_an_obstacle_whose_sides_lie_near_the_sensors_range_is_not_a_wall_without_passage(
        default_build, default_config, tmp_path):
    """A 2 m circle first seen with its sides beyond max range - (margin + d_s + pad + keep):
    they are unresolved only by range, so the reading waits RANGE_HOLD_SWEEPS more sweep periods
    before concluding "no crossover point", the vehicle closes in, and the sides resolve
    (found by a stranger trial: it aborted at 2.0 s on every seed)."""
    import dataclasses
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    text = ("[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [14.0, 0.0, 0.0]\nposition_tolerance_m = 0.25\n"
            "heading_tolerance_rad = 0.2\ntime_limit_s = 60.0\nsim_dt_s = 0.01\narea_m = [0.0, 17.0, -6.0, 6.0]\n"
            "[[obstacles]]\ncenter = [9.8, 0.0]\nradius = 2.0\n"
            "[sensor]\nsweep_period_s = 0.5\nmax_range_m = 8.0\nrays = 91\nnoise_std_m = 0.02\ndropout_p = 0.05\n"
            "seed = 1\ncircle_pad_m = 0.1\nsafety_distance_m = 0.3\n")
    p = tmp_path / "at_range.toml"
    p.write_text(text)
    base = load_scenario_config(p)
    ctl = Controller(load_tables(default_build.path))
    for seed in (1, 2):
        sc = dataclasses.replace(base, sensor={**base.sensor, "seed": seed})
        js = run_mission(ctl, default_config.model, default_config.cost, sc).to_json_dict()
        assert js["final_mode"] == "destination_reached", (seed, js["stop_reason"])
        assert js["collisions"] == 0 and js["min_clearance_m"] >= js["safety_distance_m"]
