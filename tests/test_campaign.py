"""Mission campaigns: spec, seeded generation, executors, CLI, and closed-loop quality measured
as suite statistics on the default tables (thresholds from issue 7's goals, not from today's
figures).

The suites run with a budget of 10 s per step so that decisions do not depend on how loaded
the test machine is (a step cut short by the budget picks from fewer points); step times are
measured by ``make bench``, never asserted here.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from asmpc.campaign import dubins_length, load_campaign, make_run, mission_problems, run_campaign, summarize
from asmpc.config import ConfigError, load_scenario_config
from tests.conftest import EXAMPLES, ROOT

NO_BUDGET = {"budget_us": 1e7}
MIXED = EXAMPLES / "campaign_mixed.toml"
CORRIDOR = EXAMPLES / "campaign_corridor_noise.toml"


# ---------------------------------------------------------------- Dubins reference
@pytest.mark.parametrize("goal, rho, length", [
    ((10.0, 0.0, 0.0), 1.0, 10.0),                        # straight ahead
    ((0.0, 2.0, math.pi), 1.0, math.pi),                  # a half circle to the left
    ((0.0, -4.0, math.pi), 2.0, 2 * math.pi),             # a half circle to the right, ρ = 2
    ((0.0, 0.0, math.pi), 1.0, 7 * math.pi / 3),          # turn around on the spot (LRL)
    ((-5.0, 0.0, 0.0), 1.0, 5.0 + 2 * math.pi),           # behind: a full loop, then straight
    ((0.0, 0.0, 0.0), 1.0, 0.0),
])
def test_dubins_closed_forms(goal, rho, length):
    assert dubins_length((0.0, 0.0, 0.0), goal, rho) == pytest.approx(length, abs=1e-9)


def test_dubins_invariances_and_bounds():
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = rng.uniform(-5, 5, 3)
        b = rng.uniform(-5, 5, 3)
        L = dubins_length(a, b, 1.0)
        assert L >= math.hypot(b[0] - a[0], b[1] - a[1]) - 1e-9
        # a rigid motion of both poses changes nothing; scaling space scales the length
        ang, off = rng.uniform(-3, 3), rng.uniform(-9, 9, 2)
        R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        a2 = (*(R @ a[:2] + off), a[2] + ang)
        b2 = (*(R @ b[:2] + off), b[2] + ang)
        assert dubins_length(a2, b2, 1.0) == pytest.approx(L, abs=1e-7)
        assert dubins_length((2 * a[0], 2 * a[1], a[2]), (2 * b[0], 2 * b[1], b[2]), 2.0) == pytest.approx(2 * L, abs=1e-7)


# ---------------------------------------------------------------- spec and generation
def _campaign_file(tmp_path, body, mission=None):
    mission = mission or ('[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\n'
                          'position_tolerance_m = 0.25\nheading_tolerance_rad = 0.2\ntime_limit_s = 60.0\n')
    p = tmp_path / "c.toml"
    p.write_text(mission + body)
    return p


@pytest.mark.parametrize("body, key", [
    ('[campaign]\nrunz = 3\n', "campaign.runz"),
    ('[campaign]\n[[campaign.kind]]\nstart = { x = [3.0, 1.0] }\n', "campaign.kind[0].start.x"),
    ('[campaign]\n[[campaign.kind]]\nstart = { x = [0, 1], speed = 2 }\n', "campaign.kind[0].start.speed"),
    ('[campaign]\n[[campaign.kind]]\nobstacles = 3\n', "campaign.kind[0].obstacles"),
    ('[campaign]\n[[campaign.kind]]\nobstacles = { count = [0, 2], placement = "sky" }\n',
     "campaign.kind[0].obstacles.placement"),
    ('[campaign]\n[[campaign.kind]]\nobstacles = [{ center = [1.0], radius = 1.0 }]\n',
     "campaign.kind[0].obstacles[0].center"),
    ('[campaign]\n[[campaign.kind]]\nstarts = [[1.0, 2.0]]\n', "campaign.kind[0].starts[0]"),
    ('[campaign]\n[[campaign.kind]]\nname = "a"\n[[campaign.kind]]\nname = "a"\n', "campaign.kind"),
    ('[campaign]\n[[campaign.kind]]\nnoise = { process_std = [0.1, 0.1] }\n', "campaign.kind[0].noise.process_std"),
    ('[campaign]\nruns = 0\n', "campaign.runs"),
])
def test_bad_campaign_keys_are_named(tmp_path, body, key):
    with pytest.raises(ConfigError) as e:
        load_campaign(_campaign_file(tmp_path, body))
    assert e.value.key == key and str(tmp_path / "c.toml") in str(e.value)


def test_runs_are_a_function_of_seed_and_index_only():
    camp = load_campaign(MIXED)
    a = [make_run(camp, 5, i, 0.5) for i in range(40)]
    b = [make_run(camp, 5, i, 0.5) for i in reversed(range(40))][::-1]
    assert a == b
    assert make_run(camp, 6, 3, 0.5) != a[3]
    # kinds cycle with their weights: 'random' and the on-line obstacles kind twice per cycle
    cycle = [k for _, k in a[:len(camp.cycle)]]
    assert cycle.count("random") == 2 and cycle.count("obstacles_on_line") == 2 and len(cycle) == 9


def test_generated_obstacles_keep_start_and_target_clear_and_apart():
    camp = load_campaign(MIXED)
    margin, seen = 0.5, 0
    for i in range(300):
        sc, kind = make_run(camp, 0, i, margin)
        assert not mission_problems(sc, margin, sc.position_tolerance_m)
        obs = sc.obstacles
        seen += len(obs)
        for o in obs:
            assert math.hypot(sc.start[0] - o.x, sc.start[1] - o.y) >= o.radius + margin + 0.5 - 1e-9
            assert math.hypot(sc.target[0] - o.x, sc.target[1] - o.y) >= o.radius + margin + 0.25 + 0.5 - 1e-9
        for j, p in enumerate(obs):
            for q in obs[j + 1:]:
                assert math.hypot(p.x - q.x, p.y - q.y) >= p.radius + q.radius + 1.5 - 1e-9
        if kind == "obstacles_on_line":
            assert len(obs) >= 1
    assert seen > 100


def test_mission_problems_name_start_in_obstacle_margin_and_covered_target():
    sc = load_scenario_config(EXAMPLES / "obstacles.toml")
    assert mission_problems(sc, 0.5, 0.25) == []
    import dataclasses
    from asmpc.config import Obstacle
    inside = dataclasses.replace(sc, obstacles=(Obstacle(0.3, 0.0, 0.5),))
    assert "inside the obstacle" in mission_problems(inside, 0.5, 0.25)[0]
    margin = dataclasses.replace(sc, obstacles=(Obstacle(1.2, 0.0, 1.0),))
    assert "margin" in mission_problems(margin, 0.5, 0.25)[0]
    covered = dataclasses.replace(sc, obstacles=(Obstacle(10.2, 6.0, 0.3),))
    assert "covers the target" in mission_problems(covered, 0.5, 0.25)[0]


# ---------------------------------------------------------------- closed-loop quality, as suites
@pytest.fixture(scope="module")
def mixed_suite(default_build):
    """90 seeded mixed runs (seed 11: not the seed the examples were tried with): ten cycles of
    the campaign's 9 weighted kinds (6 obstacle-free, 3 with obstacles), so exactly the 60
    obstacle-free and 30 obstacle runs the tests below ask for at least (120 runs before)."""
    records = run_campaign(EXAMPLES / "unicycle.toml", default_build.path, MIXED, seed=11, runs=90, workers=2,
                           progress=False, controller_kwargs=NO_BUDGET)
    return records


def test_mixed_suite_reaches_every_target_without_collision(mixed_suite):
    s = summarize(mixed_suite)
    assert s["runs"] == 90 and s["success_rate"] == 1.0 and s["collisions"] == 0, s["failed"]
    assert set(s["statuses"]) <= {"ok"}, s["statuses"]


def test_mixed_suite_obstacle_free_runs_are_near_optimal(mixed_suite):
    """time / Dubins (an upper bound of the minimum time) p50 <= 1.0 and max <= 1.3;
    realized cost / V(x0) p50 in [0.95, 1.05] and p90 <= 1.15."""
    free = [r for r in mixed_suite if not r["obstacles"]]
    s = summarize(free)
    assert len(free) >= 60
    assert s["time_ratio"]["p50"] <= 1.0 and s["time_ratio"]["max"] <= 1.3, s["time_ratio"]
    assert 0.95 <= s["cost_ratio"]["p50"] <= 1.05 and s["cost_ratio"]["p90"] <= 1.15, s["cost_ratio"]


def test_mixed_suite_obstacle_runs_keep_their_clearance(mixed_suite):
    """The generator leaves room for 0.4 m everywhere (start/target clear by margin + 0.5 m,
    obstacles 1.5 m apart), so every run must keep it, with the margin never relaxed."""
    obst = [r for r in mixed_suite if r["obstacles"]]
    s = summarize(obst)
    assert len(obst) >= 30 and s["collisions"] == 0
    assert s["min_clearance_m"]["min"] >= 0.4, [(r["index"], r["min_clearance_m"]) for r in obst]
    assert s["margin_relaxed_steps"] == 0


@pytest.fixture(scope="module")
def corridor_suite(default_build):
    return run_campaign(EXAMPLES / "unicycle.toml", default_build.path, CORRIDOR, seed=3, runs=30, workers=2,
                        progress=False, controller_kwargs=NO_BUDGET)


def test_noisy_corridor_three_levels(corridor_suite):
    s = summarize(corridor_suite)
    assert set(s["by_kind"]) == {"low", "medium", "high"}
    assert all(v["runs"] == 10 for v in s["by_kind"].values())
    assert s["collisions"] == 0 and s["reached"] / s["runs"] >= 0.95, s["failed"]


# ---------------------------------------------------------------- executors
def test_dask_gives_the_same_runs_as_the_local_pool(default_build):
    distributed = pytest.importorskip("dask.distributed")
    args = (EXAMPLES / "unicycle.toml", default_build.path, MIXED)
    local = run_campaign(*args, seed=2, runs=6, workers=2, progress=False, controller_kwargs=NO_BUDGET)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as lc:
        remote = run_campaign(*args, seed=2, runs=6, executor=lc.scheduler_address, progress=False,
                              controller_kwargs=NO_BUDGET)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "step_us"} for r in rs]   # noqa: E731
    assert strip(remote) == strip(local)
    assert [r["index"] for r in remote] == list(range(6))


# ---------------------------------------------------------------- CLI
def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "asmpc.cli", "run", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_cli_campaign_json_replay_and_exit_codes(default_build, tmp_path):
    cfg = EXAMPLES / "unicycle.toml"
    r = _run(cfg, "--scenario", MIXED, "--tables", default_build.path, "--monte-carlo", 9, "--seed", 4,
             "--workers", 2, "--json", "--budget-us", 1e7)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for key in ("runs", "success_rate", "collisions", "min_clearance_m", "time_ratio", "cost_ratio", "step_us",
                "overruns", "statuses", "failed", "margin_relaxed_steps"):
        assert key in s
    assert s["runs"] == 9 and set(s["step_us"]) >= {"p50", "p99", "p999"} and set(s["time_ratio"]) >= {"p50", "p90", "max"}
    assert "9/9 runs" in r.stderr                                        # progress, plain lines off a TTY
    # replay run 4 alone: the same mission, the same result
    one = _run(cfg, "--scenario", MIXED, "--tables", default_build.path, "--seed", 4, "--run-index", 4, "--json",
               "--budget-us", 1e7)
    assert one.returncode == 0, one.stderr
    rec = run_campaign(cfg, default_build.path, MIXED, seed=4, runs=5, workers=1, progress=False,
                       controller_kwargs=NO_BUDGET)[4]
    assert json.loads(one.stdout)["sim_time_s"] == pytest.approx(rec["sim_time_s"], abs=1e-9)
    # a campaign whose runs cannot finish in time exits 1 and lists them
    short = tmp_path / "short.toml"
    short.write_text(MIXED.read_text().replace("time_limit_s = 90.0", "time_limit_s = 2.0"))
    r = _run(cfg, "--scenario", short, "--tables", default_build.path, "--monte-carlo", 3, "--json", "--quiet")
    assert r.returncode == 1 and json.loads(r.stdout)["failed"] and not r.stderr


@pytest.mark.parametrize("extra, needle", [
    (["--executor", "tcp://x"], "dask://HOST:PORT"),
    (["--plot", "x.png"], "--run-index"),
    (["--monte-carlo", "0"], "--monte-carlo"),
    (["--workers", "0"], "--workers"),
    (["--seed", "-1"], "--seed"),
])
def test_cli_campaign_bad_options_exit_2(default_build, extra, needle):
    r = _run(EXAMPLES / "unicycle.toml", "--scenario", MIXED, "--tables", default_build.path, *extra)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_cli_mission_with_start_in_an_obstacle_margin_or_covered_target_exits_2(default_build, tmp_path):
    base = (EXAMPLES / "obstacles.toml").read_text()
    for center, radius, needle in (("[0.3, 0.0]", "0.5", "inside the obstacle"), ("[1.2, 0.0]", "1.0", "margin"),
                                   ("[10.0, 6.2]", "0.4", "covers the target")):
        p = tmp_path / "m.toml"
        p.write_text(base.replace("center = [4.0, 1.5]\nradius = 0.8", f"center = {center}\nradius = {radius}"))
        r = _run(EXAMPLES / "unicycle.toml", "--scenario", p, "--tables", default_build.path)
        assert r.returncode == 2 and needle in r.stderr and str(p) in r.stderr, r.stderr


# ---------------------------------------------------------------- found by a new-user trial
def test_unsatisfiable_min_distance_is_refused(tmp_path):
    for body in ('[campaign]\n[[campaign.kind]]\nstart = { x = [0, 0.1], y = [0, 0.1] }\nmin_distance_m = 5.0\n',
                 '[campaign]\n[[campaign.kind]]\nstarts = [[0.1, 0.0, 0.0]]\nmin_distance_m = 5.0\n',
                 '[campaign]\n[[campaign.kind]]\nmin_distance_m = 5.0\n',
                 '[campaign]\n[[campaign.kind]]\nstart = { x = [-1e308, 1e308] }\n'):
        with pytest.raises(ConfigError) as e:
            load_campaign(_campaign_file(tmp_path, body))
        assert e.value.key.startswith("campaign.kind[0].")


def test_drawn_starts_keep_clear_of_fixed_obstacles(tmp_path):
    body = ('[campaign]\n[[campaign.kind]]\nstart = { x = [2.0, 4.0], y = [-1.0, 1.0] }\n'
            'obstacles = [{ center = [3.0, 0.0], radius = 0.6 }]\n')
    camp = load_campaign(_campaign_file(tmp_path, body))
    for i in range(100):
        sc, _ = make_run(camp, 0, i, 0.5)
        assert math.hypot(sc.start[0] - 3.0, sc.start[1]) >= 0.6 + 0.5
    from asmpc.campaign.generate import CampaignError
    impossible = load_campaign(_campaign_file(tmp_path, body.replace("radius = 0.6", "radius = 5.0")))
    with pytest.raises(CampaignError):
        make_run(impossible, 0, 0, 0.5)


@pytest.mark.parametrize("body, needle", [
    ('[campaign]\n[[campaign.kind]]\nstart = { x = [30.0, 40.0] }\n', "campaign.kind[0].start"),
    ('[campaign]\n[[campaign.kind]]\nstart = { x = 5.0 }\nobstacles = [{ center = [0.0, 0.0], radius = 1.0 }]\n',
     "covers the target"),
    ('[campaign]\n[[campaign.kind]]\nobstacles = [{ center = [0.1, 0.0], radius = 0.5 }]\n', "start is inside"),
])
def test_cli_campaigns_that_no_run_could_fly_exit_2(default_build, tmp_path, body, needle):
    r = _run(EXAMPLES / "unicycle.toml", "--scenario", _campaign_file(tmp_path, body), "--tables", default_build.path,
             "--monte-carlo", 2)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("extra, needle", [
    (["--executor", "dask://127.0.0.1:notaport"], "PORT"),
    (["--executor", "dask://127.0.0.1"], "PORT"),
    (["--run-index", "7", "--monte-carlo", "5"], "--run-index"),
    (["--run-index", "100000"], "campaign.runs"),             # beyond the campaign's own runs
    (["--run-index", "1", "--workers", "2"], "--workers"),
])
def test_cli_more_bad_campaign_options_exit_2(default_build, extra, needle):
    r = _run(EXAMPLES / "unicycle.toml", "--scenario", MIXED, "--tables", default_build.path, *extra)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_cli_campaign_options_without_a_campaign_exit_2(default_build):
    r = _run(EXAMPLES / "unicycle.toml", "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--tables",
             default_build.path, "--workers", 2)
    assert r.returncode == 2 and "[campaign]" in r.stderr
