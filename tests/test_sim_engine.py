"""The simulation engine: plant (limits, lag), current fields, waypoints, carrot, results."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from asmpc.config import ConfigError, CurrentConfig, PlantConfig, load_scenario_config
from asmpc.models.unicycle import Unicycle
from asmpc.sim import Agent, Engine, Plant, make_agent, make_field, run_mission
from asmpc.sim.engine import carrot_point, resolve_waypoints, segment_distance


# -- helpers --------------------------------------------------------------------------------------

class FixedController:
    """Controller-free flight: always the same control for ``hold_s``; records its calls."""

    budget_us = 1e9

    def __init__(self, u, hold_s=1.0, segments=2, position_range_m=None, accepts_current=True):
        self.u = np.asarray(u, float)
        self.hold_s, self.segments = hold_s, segments
        self.calls = []
        if position_range_m is not None:
            self.position_range_m = position_range_m
        self.accepts_current = accepts_current

    def value(self, state, target):
        return math.hypot(state[0] - target[0], state[1] - target[1])

    def step(self, state, target, obstacles=(), **kw):
        if kw and not self.accepts_current:
            raise TypeError("unexpected keyword")
        self.calls.append((np.array(state), tuple(target), kw.get("current", "absent")))
        seg = self.hold_s / self.segments
        return SimpleNamespace(controls=np.tile(self.u, (self.segments, 1)), segment_s=seg, hold_s=self.hold_s,
                               predicted_state=np.array(state), value=0.0, index=0,
                               status=SimpleNamespace(value="ok"), elapsed_us=1.0, margin_relaxed=False)


def scenario(tmp_path, body: str, n_states=3, **kw):
    p = tmp_path / "s.toml"
    p.write_text(body)
    return load_scenario_config(p, n_states, **kw)


ZERO_COST = None


# -- plant ------------------------------------------------------------------------------------------

def test_lag_follows_the_first_order_step_response_in_closed_form():
    T = (0.3, 0.5)
    plant = Plant(Unicycle(), None, lag_s=T)
    plant.reset([0.0, 0.0, 0.0], actuators=[0.0, 0.2])
    h, n = 0.01, 300
    for k in range(1, n + 1):
        info = plant.step([1.0, 1.0], h)
        t = k * h
        assert plant.actuators[0] == pytest.approx(1 - math.exp(-t / T[0]), abs=1e-12)
        assert plant.actuators[1] == pytest.approx(1 + (0.2 - 1) * math.exp(-t / T[1]), abs=1e-12)
        assert not info.violation
    t = n * h
    # heading = ∫ turn rate = t - T (1 - e^{-t/T}): the lagged actuator is seen by every RK4 stage
    assert plant.x[2] == pytest.approx(t - T[0] * (1 - math.exp(-t / T[0])), abs=1e-9)


def test_clamping_counts_saturation_and_never_violates_the_limits():
    plant = Plant.from_config(Unicycle(), None, PlantConfig(lag_s=(0.2, 0.4)))
    plant.reset([0.0, 0.0, 0.0])
    sat = clamped = viol = 0
    for _ in range(200):
        info = plant.step([5.0, -3.0], 0.01)             # far outside [-1, 1] x [0.2, 1]
        sat += info.saturated
        clamped += bool(info.clamped.any())
        viol += info.violation
        assert plant.lower[1] - 1e-12 <= plant.actuators[1] <= plant.upper[1] + 1e-12
    assert viol == 0 and sat == 200 and clamped == 200
    np.testing.assert_allclose(plant.actuators, [1.0, 0.2])
    inside = Plant(Unicycle(), None)
    inside.reset([0.0, 0.0, 0.0])
    info = inside.step([0.5, 0.6], 0.01)
    assert not info.saturated and not info.violation
    info = inside.step([1.0, 0.6], 0.01)                  # at the limit: saturated, not clamped
    assert info.saturated and not info.clamped.any()


def test_narrower_limits_from_the_scale_and_explicit_limits_within_the_bounds():
    from asmpc.sim.plant import plant_limits
    lo, hi = plant_limits(Unicycle(), PlantConfig(actuator_limits_scale=0.5))
    np.testing.assert_allclose(lo, [-0.5, 0.4])
    np.testing.assert_allclose(hi, [0.5, 0.8])
    with pytest.raises(ValueError, match="within"):
        plant_limits(Unicycle(), PlantConfig(control_lower=(-2.0, 0.2), control_upper=(1.0, 1.0)))


# -- currents ---------------------------------------------------------------------------------------

def _gm(seed=3, **kw):
    base = dict(kind="gauss_markov", speed_mps=0.2, direction_rad=0.5, mu_per_s=0.5, sigma=0.02,
                speed_min_mps=0.0, speed_max_mps=1.0, direction_mu_per_s=0.2, direction_sigma=0.05,
                direction_min_rad=-3.0, direction_max_rad=3.0, seed=seed)
    base.update(kw)
    return make_field(CurrentConfig(**base))


def _trace(field, n, h):
    out = np.empty((n, 2))
    for i in range(n):
        field.advance(h)
        out[i] = field.speed, field.direction
    return out


def test_gauss_markov_stays_within_its_clamps_and_is_reproducible_by_seed():
    kw = dict(sigma=0.2, speed_min_mps=0.1, speed_max_mps=0.3, direction_sigma=0.5,
              direction_min_rad=0.2, direction_max_rad=0.8)
    a, b, c = (_trace(_gm(s, **kw), 20_000, 0.1) for s in (3, 3, 4))
    assert a[:, 0].min() >= 0.1 and a[:, 0].max() <= 0.3
    assert a[:, 1].min() >= 0.2 and a[:, 1].max() <= 0.8
    assert (a[:, 0] == 0.1).any() and (a[:, 0] == 0.3).any()     # the clamps were active
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_gauss_markov_sample_moments_match_the_stationary_law():
    mu, sigma, h = 0.5, 0.02, 0.1
    tr = _trace(_gm(11, mu_per_s=mu, sigma=sigma), 200_000, h)[2_000:]
    var = sigma ** 2 / (2 * mu)                          # N(mean, σ²/2μ)
    assert tr[:, 0].mean() == pytest.approx(0.2, abs=5 * math.sqrt(var / (len(tr) * h * mu / 2)))
    assert tr[:, 0].var() == pytest.approx(var, rel=0.15)
    # the lag-1 autocorrelation is e^{-μh} (exact discretisation)
    d = tr[:, 0] - tr[:, 0].mean()
    assert np.dot(d[1:], d[:-1]) / np.dot(d, d) == pytest.approx(math.exp(-mu * h), abs=0.01)


def test_constant_current_drifts_the_unicycle_by_exactly_c_times_t():
    c = make_field(CurrentConfig(kind="constant", speed_mps=0.3, direction_rad=2.0))
    cx, cy = 0.3 * math.cos(2.0), 0.3 * math.sin(2.0)
    still, drift = Plant(Unicycle(), None), Plant(Unicycle(), None)
    still.reset([1.0, 2.0, 0.3])
    drift.reset([1.0, 2.0, 0.3])
    h, n = 0.01, 1000
    for _ in range(n):
        still.step([0.4, 0.7], h)
        drift.step([0.4, 0.7], h, c)
    t = n * h
    np.testing.assert_allclose(drift.x - still.x, [cx * t, cy * t, 0.0], atol=1e-10)


def test_shear_grows_the_speed_with_the_coordinate():
    f = make_field(CurrentConfig(kind="constant", speed_mps=0.1, direction_rad=0.0, shear_axis="y",
                                 shear_per_s=0.01, shear_origin_m=5.0))
    assert f.at(0.0, 5.0) == pytest.approx((0.1, 0.0))
    assert f.at(0.0, 15.0) == pytest.approx((0.2, 0.0))


# -- engine: waypoints, carrot, current estimate -------------------------------------------------

LINE = """
[mission]
start = [0.0, 0.0, 0.0]
time_limit_s = 30.0
sim_dt_s = 0.01
[[mission.waypoints]]
x = 10.0
y = 0.0
tolerance_m = 0.25
"""


def test_a_straight_leg_flown_straight_has_no_cross_track_error(tmp_path):
    sc = scenario(tmp_path, LINE)
    res = run_mission(FixedController([0.0, 1.0]), Unicycle(), None, sc)
    assert res.reached and res.n_waypoints == 1 and res.waypoints_reached == 1
    assert res.cross_track_m.max() < 1e-12
    assert res.leg_times_s[0] == pytest.approx(9.75, abs=0.011)
    assert res.leg_lengths_m == [10.0] and res.nominal_speed_mps == 1.0
    assert res.leg_time_ratio[0] == pytest.approx(0.975, abs=0.002)
    j = res.to_json_dict()
    assert j["cross_track_m"]["p95"] < 1e-12 and j["limit_violations"] == 0
    assert j["saturated_samples"] == j["samples"] == res.samples     # speed at its maximum throughout


def test_a_waypoint_reached_mid_decision_asks_for_a_new_decision(tmp_path):
    body = LINE.replace("x = 10.0", "x = 1.0") + "[[mission.waypoints]]\nx = 3.0\ny = 0.0\ntolerance_m = 0.25\n"
    ctl = FixedController([0.0, 1.0], hold_s=2.0)
    res = run_mission(ctl, Unicycle(), None, scenario(tmp_path, body))
    assert res.reached and res.waypoints_reached == 2
    t_wp1 = res.leg_times_s[0]
    assert t_wp1 == pytest.approx(0.75, abs=0.011)
    assert [round(r.t, 6) for r in res.records][:2] == [0.0, round(t_wp1, 6)]   # not at 2.0 s
    assert res.records[1].target[:2] == (3.0, 0.0) and res.records[1].waypoint == 1


def test_carrot_on_the_leg_at_the_controllers_range(tmp_path):
    assert carrot_point(0, 0, 0, 0, 20, 0, 5.0) == pytest.approx((5.0, 0.0, 0.0))
    x, y, h = carrot_point(2, 3, 0, 0, 20, 0, 5.0)              # 3 m off the leg: 4 m ahead
    assert (x, y, h) == pytest.approx((6.0, 0.0, 0.0))
    assert math.hypot(x - 2, y - 3) == pytest.approx(5.0)
    assert carrot_point(0, 8, 0, 0, 20, 0, 5.0) == pytest.approx((0.0, 3.0, 0.0))  # beyond R: towards the leg
    assert carrot_point(18, 0, 0, 0, 20, 0, 5.0) is None
    assert segment_distance(5, 2, 0, 0, 10, 0) == pytest.approx(2.0)
    body = LINE.replace("x = 10.0", "x = 20.0").replace("time_limit_s = 30.0", "time_limit_s = 40.0")
    ctl = FixedController([0.0, 1.0], position_range_m=5.0)
    res = run_mission(ctl, Unicycle(), None, scenario(tmp_path, body))
    assert res.reached and res.carrot_steps > 0
    for state, target, _cur in ctl.calls:
        d = math.hypot(target[0] - state[0], target[1] - state[1])
        assert d <= 5.0 + 1e-9


def test_the_current_estimate_is_passed_only_when_the_scenario_has_a_current(tmp_path):
    ctl = FixedController([0.0, 0.5])
    run_mission(ctl, Unicycle(), None, scenario(tmp_path, LINE))
    assert all(c == "absent" for *_, c in ctl.calls)
    body = LINE + "[current]\nkind = \"constant\"\nspeed_mps = 0.2\ndirection_rad = 1.5707963267948966\n"
    ctl = FixedController([0.0, 1.0])
    res = run_mission(ctl, Unicycle(), None, scenario(tmp_path, body))
    assert ctl.calls[0][2] == pytest.approx((0.0, 0.2), abs=1e-12)
    # drift: y = 0.2 t exactly, x = t
    assert res.log["y"][-1] == pytest.approx(0.2 * res.log["t"][-1], abs=1e-9)
    assert res.log["current_y"][0] == pytest.approx(0.2)
    ctl = FixedController([0.0, 1.0])
    run_mission(ctl, Unicycle(), None, scenario(tmp_path, body + 'estimate = "none"\n'))
    assert all(c == "absent" for *_, c in ctl.calls)


def test_two_agents_share_one_clock(tmp_path):
    sc = scenario(tmp_path, LINE)
    a = make_agent(FixedController([0.0, 1.0]), Unicycle(), None, sc, name="a")
    b = make_agent(FixedController([0.0, 0.3]), Unicycle(), None, sc, name="b")
    ra, rb = Engine([a, b]).run()
    assert ra.reached and not rb.reached
    assert ra.sim_time_s == pytest.approx(9.75, abs=0.011) and rb.sim_time_s == pytest.approx(30.0)
    assert isinstance(a, Agent)


def test_unicycle_mission_through_three_waypoints_on_tables(small_build, small_config, tmp_path):
    from asmpc.online import Controller, load_tables
    body = """
[mission]
start = [0.0, 0.0, 0.0]
time_limit_s = 120.0
sim_dt_s = 0.01
[[mission.waypoints]]
x = 6.0
y = 0.0
tolerance_m = 0.5
[[mission.waypoints]]
x = 6.0
y = 6.0
tolerance_m = 0.5
[[mission.waypoints]]
x = 0.0
y = 6.0
tolerance_m = 0.5
heading_rad = 3.141592653589793
heading_tolerance_rad = 0.5
"""
    sc = scenario(tmp_path, body)
    assert [w[2] for w in resolve_waypoints(sc)] == pytest.approx([0.0, math.pi / 2, math.pi])
    res = run_mission(Controller(load_tables(small_build.path)), small_config.model, small_config.cost, sc)
    assert res.reached and res.waypoints_reached == 3 and res.collisions == 0
    assert all(t is not None and t > 0 for t in res.leg_times_s)
    assert res.limit_violations == 0
    j = res.to_json_dict()
    assert j["n_waypoints"] == 3 and j["leg_time_ratio_p50"] >= 1.0 and j["cross_track_m"]["p95"] is not None


# -- config -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("extra, key", [
    ('[current]\nkind = "gauss"\n', "current.kind"),
    ('[current]\nkind = "constant"\nspeed_mps = 0.1\nmu_per_s = 0.1\n', "current.mu_per_s"),
    ('[current]\nkind = "gauss_markov"\nspeed_mps = 0.5\nspeed_max_mps = 0.3\n', "current.speed_mps"),
    ('[current]\nkind = "gauss_markov"\nspeed_min_mps = 0.4\nspeed_max_mps = 0.3\n', "current.speed_min_mps"),
    ('[current]\nkind = "constant"\nestimate = "perfect"\n', "current.estimate"),
    ('[current]\nkind = "constant"\nshear_axis = "z"\n', "current.shear_axis"),
    ('[plant]\nlagg = true\n', "plant.lagg"),
    ('[plant]\nactuator_limits_scale = 1.5\n', "plant.actuator_limits_scale"),
    ('[plant]\ncontrol_lower = [0.0, 0.0]\n', "plant.control_upper"),
    ('[plant]\nlag_s = [0.1]\n', "plant.lag_s"),
])
def test_bad_scenario_keys_name_the_key(tmp_path, extra, key):
    with pytest.raises(ConfigError) as e:
        scenario(tmp_path, LINE + extra, n_controls=2)
    assert e.value.key == key


@pytest.mark.parametrize("edit, key", [
    (("tolerance_m = 0.25\n", ""), "mission.waypoints[0].tolerance_m"),
    (("y = 0.0\n", "y = 0.0\nheading_tolerance_rad = -1\n"), "mission.waypoints[0].heading_tolerance_rad"),
    (("y = 0.0\n", "y = 0.0\nspeed = 1\n"), "mission.waypoints[0].speed"),
    (("start = [0.0, 0.0, 0.0]\n", "start = [0.0, 0.0, 0.0]\ntarget = [1.0, 1.0, 0.0]\n"), "mission.target"),
    (("start = [0.0, 0.0, 0.0]\n", "start = [0.0, 0.0, 0.0]\nnominal_speed_mps = 0\n"), "mission.nominal_speed_mps"),
])
def test_bad_waypoint_keys_name_the_key(tmp_path, edit, key):
    with pytest.raises(ConfigError) as e:
        scenario(tmp_path, LINE.replace(*edit))
    assert e.value.key == key


def test_waypoint_defaults_and_the_target_of_a_waypoint_mission(tmp_path):
    sc = scenario(tmp_path, LINE.replace("tolerance_m = 0.25\n", "") .replace(
        "sim_dt_s = 0.01\n", "sim_dt_s = 0.01\nposition_tolerance_m = 0.4\n"))
    w = sc.waypoints[0]
    assert w.tolerance_m == 0.4 and w.heading_rad is None and w.heading_tolerance_rad == math.pi
    assert sc.target == (10.0, 0.0, 0.0) and sc.position_tolerance_m == 0.4
    sc = scenario(tmp_path, LINE + '[current]\nkind = "gauss_markov"\nspeed_mps = 0.2\nmu_per_s = 0.1\n'
                  'sigma = 0.01\nspeed_max_mps = 0.3\nseed = 5\n[plant]\nlag = false\n', n_controls=2)
    assert sc.current.kind == "gauss_markov" and sc.current.seed == 5 and sc.current.estimate == "true"
    assert sc.plant.lag is False


def test_current_estimates_beyond_the_controllers_cap_are_capped(small_build, small_config, tmp_path):
    """A 6 m/s current: the plant flows in it, the controller is told at most its
    MAX_CURRENT_MPS (never invalid_current), and the capped decisions are counted."""
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    p = tmp_path / "fast.toml"
    p.write_text('[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [8.0, 0.0, 0.0]\nposition_tolerance_m = 0.5\n'
                 'heading_tolerance_rad = 3.14\ntime_limit_s = 4.0\nsim_dt_s = 0.05\n'
                 '[current]\nkind = "constant"\nspeed_mps = 6.0\ndirection_rad = 1.0\n')
    sc = load_scenario_config(p)
    res = run_mission(Controller(load_tables(small_build.path), budget_us=1e7), small_config.model, small_config.cost, sc)
    assert "invalid_current" not in res.statuses
    assert res.current_capped_steps == res.steps > 0
