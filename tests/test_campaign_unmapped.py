"""Campaigns of unmapped obstacle fields (issue 11): the passability check, the hybrid
architecture ([sensor], [mission] area_m) carried into every generated run, "wall" fields,
the per-run ``passable`` / ``final_mode`` and the summary's success over passable fields."""

import dataclasses
import math
import time

import pytest

from asmpc.campaign import load_campaign, make_run, run_campaign, summarize
from asmpc.campaign.generate import campaign_problems, run_area
from asmpc.campaign.passability import check, passable, passage_clearance
from tests.conftest import EXAMPLES

UNI = EXAMPLES / "campaign_unicycle_unmapped.toml"
LAUV = EXAMPLES / "campaign_lauv_unmapped.toml"
AREA = (0.0, 10.0, -6.0, 6.0)
C = 0.5                                          # the keep distance of these fields [m]


def _wall(gap, r=0.5, x=5.0, spacing=None):
    """Circles of radius r on x = const across y in [-8, 8], surfaces touching, but for one
    gap of ``gap`` m centred on y = 0."""
    obs, y = [], gap / 2 + r
    while y < 8.0:
        obs += [(x, y, r), (x, -y, r)]
        y += spacing or 2 * r
    return obs


# ---------------------------------------------------------------- passability
@pytest.mark.parametrize("gap, want", [(2 * C + 0.4, True), (2 * C + 0.25, True), (2 * C - 0.2, False),
                                       (0.0, False), (0.5, False)])
def test_a_wall_is_passable_only_through_a_gap_wider_than_twice_the_clearance(gap, want):
    c = check((0.0, 0.0), (10.0, 0.0), _wall(gap), C, AREA)
    assert c.passable is want, c
    assert c.reason == ("connected" if want else "no passage")


def test_an_empty_field_is_passable_and_a_wall_is_passable_around_without_an_area():
    assert passable((0.0, 0.0), (10.0, 0.0), [], C, AREA)
    assert passable((0.0, 0.0), (10.0, 0.0), [], C)
    # the same closed wall: cut off in the area, passable around its ends without one
    assert not passable((0.0, 0.0), (10.0, 0.0), _wall(0.0), C, AREA)
    assert passable((0.0, 0.0), (10.0, 0.0), _wall(0.0), C)


def test_an_enclosed_start_or_target_is_not_passable():
    ring = [(3.0 * math.cos(a), 3.0 * math.sin(a), 0.6)
            for a in [2 * math.pi * k / 14 for k in range(14)]]        # surfaces ~0.15 m apart
    c = check((0.0, 0.0), (8.0, 0.0), ring, C, (-5.0, 10.0, -5.0, 5.0))
    assert not c.passable and c.reason == "no passage"
    # enclosed target, and without an area (the box around everything has room outside)
    ring_t = [(x + 8.0, y, r) for x, y, r in ring]
    assert not passable((-4.0, 0.0), (8.0, 0.0), ring_t, C)
    # the same ring with one circle left out: a way in
    assert passable((0.0, 0.0), (8.0, 0.0), ring[1:], C, (-5.0, 10.0, -5.0, 5.0))


def test_a_start_or_target_inside_the_clearance_is_blocked():
    obs = [(1.0, 0.0, 0.6)]
    assert check((0.0, 0.0), (8.0, 0.0), obs, C, AREA).reason == "start blocked"
    assert check((8.0, 0.0), (1.0, 0.3), obs, C, AREA).reason == "target blocked"
    # the target's tolerance disc reaches free cells
    assert check((8.0, 0.0), (1.0, 1.1), obs, C, AREA, target_tolerance_m=0.4).passable
    assert check((20.0, 0.0), (8.0, 0.0), obs, C, AREA).reason == "start outside the area"


def test_passage_clearance_is_the_half_width_of_the_widest_gap():
    for gap in (0.8, 1.4, 2.0):
        pc = passage_clearance((0.0, 0.0), (10.0, 0.0), _wall(gap), AREA, tol_m=0.01)
        assert pc == pytest.approx(gap / 2, abs=0.05), (gap, pc)
        assert passable((0.0, 0.0), (10.0, 0.0), _wall(gap), pc - 0.05, AREA)
    assert passage_clearance((0.0, 0.0), (10.0, 0.0), [], AREA) == math.inf


def test_passability_is_fast():
    obs = [(-140.0 + 25 * k, 15.0 * math.sin(k), 2.0 + k) for k in range(6)]
    check((-150.0, 0.0), (0.0, 0.0), obs, 1.0, (-160.0, 10.0, -40.0, 40.0))      # warm
    t = time.perf_counter()
    for _ in range(10):
        check((-150.0, 0.0), (0.0, 0.0), obs, 1.0, (-160.0, 10.0, -40.0, 40.0))
        check((-10.0, 0.0), (0.0, 0.0), _wall(1.4, x=-5.0), C, (-11.0, 1.0, -4.0, 4.0))
    assert (time.perf_counter() - t) / 10 < 0.05


# ---------------------------------------------------------------- the hybrid architecture in every run
def test_sensor_and_area_reach_every_run_with_a_seed_of_its_own():
    camp = load_campaign(UNI)
    base = camp.base
    assert base.sensor is not None and base.area == (-11.0, 1.0, -4.0, 4.0)
    runs = [make_run(camp, 0, i, 0.5, info := {}) + (info,) for i in range(24)]
    seeds = {sc.sensor["seed"] for sc, _, _ in runs}
    assert len(seeds) == 24
    for sc, _, info in runs:
        assert sc.area == base.area
        assert {k: v for k, v in sc.sensor.items() if k != "seed"} == {k: v for k, v in base.sensor.items()
                                                                       if k != "seed"}
        assert info["sensor_seed"] == sc.sensor["seed"]
        assert base.area[0] <= sc.start[0] <= base.area[1] and base.area[2] <= sc.start[1] <= base.area[3]
    # replayable, and the sensor seed is the last draw: without [sensor] the runs are the same
    assert make_run(camp, 0, 5, 0.5) == runs[5][:2]
    bare = dataclasses.replace(camp, base=dataclasses.replace(base, sensor=None))
    for i in range(12):
        a, _ = make_run(bare, 0, i, 0.5)
        b = runs[i][0]
        assert (a.start, a.obstacles, a.noise) == (b.start, b.obstacles, b.noise) and a.sensor is None


def test_the_area_moves_with_a_kinds_own_target(tmp_path):
    text = UNI.read_text()
    p = tmp_path / "moved.toml"
    p.write_text(text.replace('name = "sparse"\n', 'name = "sparse"\ntarget = [5.0, 5.0, 0.0]\n', 1)
                 .replace('name = "field"\n', 'name = "field"\ntarget = [0.0, 0.0, 1.5707963267948966]\n', 1))
    camp = load_campaign(p)
    sc, kind = make_run(camp, 0, 0, 0.5)
    assert kind == "sparse" and sc.area == pytest.approx((-6.0, 6.0, 1.0, 9.0))
    sc, kind = make_run(camp, 0, 1, 0.5)        # turned by 90°: x_min..x_max becomes y
    assert kind == "field" and sc.area == pytest.approx((-4.0, 4.0, -11.0, 1.0))
    assert sc.area[2] <= sc.start[1] <= sc.area[3]
    assert run_area(camp.base, camp.base.target, dataclasses.replace(camp.kinds[0], transit=object())) is None


def test_walls_span_the_area_and_the_campaign_knows_which_fields_are_passable():
    from asmpc.campaign.runner import passability_fields
    camp = load_campaign(UNI)
    seen = {"wall": [], "closed_wall": []}
    for i in range(40):
        sc, kind = make_run(camp, 0, i, 0.5)
        obs = sc.obstacles
        for j, a in enumerate(obs):
            for b in obs[j + 1:]:
                assert math.hypot(a.x - b.x, a.y - b.y) >= a.radius + b.radius + 0.5 - 1e-9
        f = passability_fields(sc, 0.5)
        assert f["keep_m"] == pytest.approx(0.5 + 0.1 + 3 * 0.02) and isinstance(f["passable"], bool)
        if kind in seen:
            assert min(o.y - o.radius for o in obs) < sc.area[2] and max(o.y + o.radius for o in obs) > sc.area[3]
            seen[kind].append(f["passable"])
        else:
            assert f["passable"] and f["passage_clearance_m"] >= 0.5
    assert sum(seen["wall"]) >= 8 and sum(seen["closed_wall"]) <= 2, seen


def test_far_starts_need_kind_carrot_and_auv_starts_keep_their_velocities():
    camp = load_campaign(LAUV, 5)
    sc, _ = make_run(camp, 0, 0, 1.0)
    assert len(sc.start) == 5 and sc.start[3:] == (1.2, 0.0)

    class Grid:                                  # the LAUV's ±30 m value grid
        lower, upper = (-30.0, -30.0), (30.0, 30.0)
    assert campaign_problems(camp, Grid, 1.0) == []
    no_carrot = dataclasses.replace(camp, kinds=tuple(dataclasses.replace(k, carrot=False) for k in camp.kinds))
    assert any("grid" in why for _, why in campaign_problems(no_carrot, Grid, 1.0))
    out = dataclasses.replace(camp, base=dataclasses.replace(camp.base, area=(-120.0, 10.0, -40.0, 40.0)))
    probs = campaign_problems(out, Grid, 1.0)
    assert probs and all("operating area" in why for _, why in probs) and probs[0][0] == "campaign.kind[0].start"


# ---------------------------------------------------------------- flown end to end
def test_a_tiny_unmapped_campaign_flies_end_to_end(default_build):
    from asmpc.cli import _campaign_text
    recs = run_campaign(EXAMPLES / "unicycle.toml", default_build.path, UNI, seed=0, runs=3, workers=1,
                        progress=False, controller_kwargs={"budget_us": 1e7})
    for r in recs:
        assert r["final_mode"] in ("destination_reached", "mission_aborted", "mission_failed")
        assert isinstance(r["passable"], bool) and r["keep_m"] == pytest.approx(0.66) and r["safety_distance_m"] == 0.3
        assert r["collisions"] == 0 and r["sensor_seed"] is not None
        assert r["sweep_us"]["p99"] is not None and r["supervisor_places"][0] == "normal_mpc"
    s = summarize(recs, 2000.0, 0)
    assert sum(s["final_modes"].values()) == 3
    assert s["passable_runs"] + s["impassable_runs"] == 3
    assert s["success_rate_passable"] == pytest.approx(
        sum(r["reached"] and not r["collisions"] for r in recs if r["passable"]) / max(1, s["passable_runs"]))
    assert s["aborted_impassable"] == sum(r["final_mode"] == "mission_aborted" for r in recs if not r["passable"])
    for key in ("success_rate", "collisions", "min_clearance_m", "failed", "step_us"):    # unchanged keys
        assert key in s
    text = _campaign_text({"campaign": "u", "wall_s": 1.0, **s})
    assert "final modes" in text and "passable fields" in text and "sweep µs" in text
    # a campaign without [sensor] has no hybrid keys
    plain = summarize([dict(r, final_mode=None) for r in recs])
    assert "final_modes" not in plain and "success_rate_passable" not in plain
