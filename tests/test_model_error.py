"""Model error (issue 10): ``[plant] parameter_scale`` / ``model_error`` and the campaign kinds'
``model_error``: parsing, the plant flying the perturbed model while the controller keeps its
tables, and the seeded per-run draws."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from asmpc.campaign import load_campaign, make_run
from asmpc.campaign.generate import campaign_problems, run_parameter_scale
from asmpc.campaign.spec import Campaign, Kind
from asmpc.config import ConfigError, PlantConfig, load_scenario_config
from asmpc.models import MODELS, Lauv, LauvDune, Remus100, Unicycle
from asmpc.models.perturb import (MAX_REDRAWS, ParameterScaleError, draw_parameter_scale, perturbable_parameters,
                                  scale_parameters, unperturbed_parameters)
from asmpc.sim import Plant, run_mission
from asmpc.sim.plant import plant_limits, plant_model, plant_parameter_scale
from tests.conftest import EXAMPLES

MISSION = """[mission]
start = [0.0, 0.0, 0.0]
target = [100.0, 0.0, 0.0]
position_tolerance_m = 0.1
heading_tolerance_rad = 0.1
time_limit_s = 6.0
sim_dt_s = 0.01
"""
LAUV_MISSION = MISSION.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0, 0.0, 1.0, 0.0]")


def _scenario(body, n_states=3, model=None, mission=MISSION):
    return load_scenario_config("s.toml", n_states, mission + body, n_controls=2, model=model)


class FixedController:
    """Always the same command, held for 1 s in two segments (no tables)."""

    budget_us = 1e9

    def __init__(self, u):
        self.u = np.asarray(u, float)

    def value(self, state, target):
        return 0.0

    def step(self, state, target, obstacles=(), **kw):
        return SimpleNamespace(controls=np.tile(self.u, (2, 1)), segment_s=0.5, hold_s=1.0,
                               predicted_state=np.array(state), value=0.0, index=0,
                               status=SimpleNamespace(value="ok"), elapsed_us=1.0, margin_relaxed=False)


# ---------------------------------------------------------------- the models' choice
def test_every_parameter_is_perturbable_or_has_a_reason():
    expected = {
        "unicycle": ("min_speed_mps", "max_speed_mps", "max_turn_rate_radps"),
        "lauv": ("alpha_u", "beta_u", "alpha_r", "beta_r"),
        "lauv_dune": ("inertia_u_kg", "inertia_r_kgm2", "x_u", "x_uu", "n_r", "n_rr", "n_ur", "fin_force_n",
                      "fin_x_m", "engine_k1", "engine_k2", "engine_max_force_n"),
    }
    for name, cls in MODELS.items():
        m = cls()
        fixed = unperturbed_parameters(m)
        assert set(fixed) <= set(m.parameter_ranges), name
        assert all(isinstance(v, str) and v for v in fixed.values()), name
        assert set(perturbable_parameters(m)) | set(fixed) == set(m.parameter_ranges), name
        # integers, limits and lags are never perturbable
        for k, r in m.parameter_ranges.items():
            if r.integer or k.endswith("_lag_s") or k in ("rpm_min", "rpm_max", "propeller_min", "propeller_max",
                                                           "rudder_max_rad"):
                assert k in fixed, (name, k)
        if name in expected:
            assert perturbable_parameters(m) == expected[name]
    rem = perturbable_parameters(Remus100())
    assert "thrust_n" in rem and "thrust_rpm" not in rem and "y_vv" in rem and "mass_kg" in rem
    # every default model takes a ±20 % draw
    for name, cls in MODELS.items():
        s = draw_parameter_scale(cls(), 0.2, 7)
        assert set(s) == set(perturbable_parameters(cls()))
        assert all(0.8 <= f <= 1.2 for f in s.values())


def test_scale_parameters_multiplies_and_checks():
    m = scale_parameters(Lauv(), {"beta_u": 1.21, "alpha_r": 0.5})
    assert m.beta_u == pytest.approx(0.0121) and m.alpha_r == pytest.approx(-0.011)
    assert m.alpha_u == Lauv().alpha_u and m.propeller_max == Lauv().propeller_max
    assert scale_parameters(Lauv(), {}) == Lauv()
    with pytest.raises(ParameterScaleError, match="actuator limit"):
        scale_parameters(Lauv(), {"rudder_max_rad": 0.9})
    with pytest.raises(ParameterScaleError, match="did you mean 'beta_u'"):
        scale_parameters(Lauv(), {"beta_uu": 0.9})
    with pytest.raises(ParameterScaleError, match="min_speed_mps"):        # check_order of the model
        scale_parameters(Unicycle(), {"min_speed_mps": 6.0})
    with pytest.raises(ParameterScaleError, match="integer count"):
        scale_parameters(LauvDune(), {"yaw_fins": 2.0})


# ---------------------------------------------------------------- [plant] parsing
def test_parameter_scale_parses_and_is_checked_against_the_model():
    sc = _scenario("[plant]\nparameter_scale = { beta_u = 1.1, alpha_r = 0.9 }\n", 5, Lauv(), LAUV_MISSION)
    assert sc.plant.scale == {"alpha_r": 0.9, "beta_u": 1.1}
    assert sc.plant.model_error == 0.0
    # without the model only the shape is checked (asmpc-run checks the names via plant_limits)
    assert _scenario("[plant]\nparameter_scale = { anything = 2 }\n").plant.scale == {"anything": 2.0}
    assert _scenario("").plant.parameter_scale == ()


@pytest.mark.parametrize("body, key, needle", [
    ("parameter_scale = { beta_x = 1.1 }", "plant.parameter_scale.beta_x", "a parameter of model 'lauv'"),
    ("parameter_scale = { beta_u = 0.0 }", "plant.parameter_scale.beta_u", "> 0"),
    ("parameter_scale = { beta_u = -1.1 }", "plant.parameter_scale.beta_u", "> 0"),
    ("parameter_scale = { beta_u = nan }", "plant.parameter_scale.beta_u", "> 0"),
    ("parameter_scale = { beta_u = inf }", "plant.parameter_scale.beta_u", "> 0"),
    ("parameter_scale = { beta_u = '1.1' }", "plant.parameter_scale.beta_u", "> 0"),
    ("parameter_scale = { propeller_max = 1.1 }", "plant.parameter_scale.propeller_max", "actuator limit"),
    ("parameter_scale = 1.1", "plant.parameter_scale", "a table"),
    ("model_error = 1.0", "plant.model_error", "< 1"),
    ("model_error = -0.1", "plant.model_error", "< 1"),
    ("model_error_seed = 3", "plant.model_error_seed", "model_error > 0"),
    ("model_error = 0.2\nmodel_error_seed = -3", "plant.model_error_seed", "integer"),
    ("parameter_scael = { beta_u = 1.1 }", "plant.parameter_scael", "did you mean 'parameter_scale'"),
])
def test_bad_parameter_scales_are_named(body, key, needle):
    with pytest.raises(ConfigError) as e:
        _scenario(f"[plant]\n{body}\n", 5, Lauv(), LAUV_MISSION)
    assert e.value.key == key and e.value.source == "s.toml"
    assert needle in str(e.value)
    assert str(e.value).startswith(f"s.toml: {key} = ")


def test_non_perturbable_remus_parameters_and_an_invalid_perturbed_model():
    mission = MISSION.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]")
    for name, needle in (("rudder_lag_s", "actuator lag"), ("thrust_rpm", "scale thrust_n"),
                         ("rpm_max", "actuator limit")):
        with pytest.raises(ConfigError) as e:
            _scenario(f"[plant]\nparameter_scale = {{ {name} = 1.1 }}\n", 6, Remus100(), mission)
        assert e.value.key == f"plant.parameter_scale.{name}" and needle in str(e.value)
    assert _scenario("[plant]\nparameter_scale = { y_vv = 0.1, mass_kg = 1.2 }\n", 6, Remus100(),
                     mission).plant.scale == {"mass_kg": 1.2, "y_vv": 0.1}
    with pytest.raises(ConfigError) as e:      # the perturbed unicycle would have min speed > max speed
        _scenario("[plant]\nparameter_scale = { min_speed_mps = 6.0 }\n", 3, Unicycle())
    assert e.value.key == "plant.parameter_scale" and "min_speed_mps" in str(e.value)


def test_the_cli_check_of_plant_limits_names_the_key():
    """asmpc-run checks [plant] with plant_limits/plant_lags (ValueError -> exit 2, the scenario named)."""
    with pytest.raises(ValueError, match=r"^plant\.parameter_scale\.nope = 1\.1: expected a parameter"):
        plant_limits(Lauv(), PlantConfig(parameter_scale=(("nope", 1.1),)))
    with pytest.raises(ValueError, match=r"^plant\.parameter_scale\.rudder_max_rad = "):
        plant_limits(Lauv(), PlantConfig(parameter_scale=(("rudder_max_rad", 1.1),)))


# ---------------------------------------------------------------- the plant flies the perturbed model
def test_unicycle_plant_flies_the_scaled_envelope_in_closed_form():
    """Commanding (1 rad/s, 1 m/s) at the nominal limits: the nominal plant flies the unit circle,
    the plant with max speed × 0.8 and max turn rate × 0.5 is clamped to (0.5 rad/s, 0.8 m/s) and
    flies the circle of radius 1.6: x = 1.6 sin(t/2), y = 1.6 (1 - cos(t/2))."""
    ctl = FixedController([1.0, 1.0])
    nominal = run_mission(ctl, Unicycle(), None, _scenario(""))
    sc = _scenario("[plant]\nparameter_scale = { max_speed_mps = 0.8, max_turn_rate_radps = 0.5 }\n",
                   model=Unicycle())
    res = run_mission(ctl, Unicycle(), None, sc)
    t = res.log["t"]
    np.testing.assert_allclose(res.log["x"], 1.6 * np.sin(0.5 * t), atol=1e-9)
    np.testing.assert_allclose(res.log["y"], 1.6 * (1 - np.cos(0.5 * t)), atol=1e-9)
    tn = nominal.log["t"]
    np.testing.assert_allclose(nominal.log["x"], np.sin(tn), atol=1e-9)
    np.testing.assert_allclose(nominal.log["y"], 1 - np.cos(tn), atol=1e-9)
    assert res.plant_parameter_scale == {"max_speed_mps": 0.8, "max_turn_rate_radps": 0.5}
    js = res.to_json_dict()
    assert js["plant_parameter_scale"] == {"max_speed_mps": 0.8, "max_turn_rate_radps": 0.5}
    assert js["actuator_limits"]["upper"] == pytest.approx([0.5, 0.8])
    assert nominal.to_json_dict()["plant_parameter_scale"] == {}
    # the nominal speed of leg_time_ratio stays the planning model's
    assert res.nominal_speed_mps == nominal.nominal_speed_mps == 1.0


def test_lauv_plant_surge_follows_the_scaled_closed_form():
    """u' = α u|u| + s β n² from rest: u(t) = u∞ tanh(n sqrt(-α s β) t), u∞ = n sqrt(s β / -α)."""
    n, s, h = 3.0, 1.21, 0.05
    base = Lauv()
    for scale in (1.0, s):
        cfg = PlantConfig(parameter_scale=(("beta_u", scale),))
        plant = Plant.from_config(base, None, cfg)
        assert plant.model.beta_u == pytest.approx(base.beta_u * scale)
        assert plant.parameter_scale == {"beta_u": scale}
        plant.reset([0.0, 0.0, 0.0, 0.0, 0.0])
        us = []
        for _ in range(int(120 / h)):
            plant.step([n, 0.0], h)
            us.append(plant.x[3])
        t = h * np.arange(1, len(us) + 1)
        b, a = base.beta_u * scale, base.alpha_u
        np.testing.assert_allclose(us, n * math.sqrt(b / -a) * np.tanh(n * math.sqrt(-a * b) * t), atol=1e-7)
    # the steady speed grows by sqrt(1.21) = 1.1
    assert us[-1] == pytest.approx(1.1 * base.steady_speed(n), rel=1e-5)
    assert plant_model(base, None) is base and Plant.from_config(base, None, PlantConfig()).model is base


# ---------------------------------------------------------------- draws
def test_plant_model_error_draw_is_seeded_bounded_and_multiplies_the_explicit_scale():
    cfg = PlantConfig(model_error=0.2, model_error_seed=11)
    a, b = plant_parameter_scale(Lauv(), cfg), plant_parameter_scale(Lauv(), cfg)
    assert a == b and tuple(a) == perturbable_parameters(Lauv())
    assert all(0.8 <= f <= 1.2 for f in a.values()) and len(set(a.values())) == len(a)
    assert a != plant_parameter_scale(Lauv(), PlantConfig(model_error=0.2, model_error_seed=12))
    both = plant_parameter_scale(Lauv(), PlantConfig(parameter_scale=(("beta_u", 2.0),), model_error=0.2,
                                                     model_error_seed=11))
    assert both["beta_u"] == pytest.approx(2.0 * a["beta_u"]) and both["alpha_r"] == a["alpha_r"]
    assert Plant.from_config(Lauv(), None, cfg).parameter_scale == a
    assert draw_parameter_scale(Lauv(), 0.0, 5) == {}


def test_invalid_draws_are_redrawn_whole_and_bounded():
    """A fixed-speed unicycle (min = max speed): half the draws break min <= max and are redrawn."""
    m = Unicycle(min_speed_mps=1.0, max_speed_mps=1.0, max_turn_rate_radps=1.0)
    redrawn = 0
    for seed in range(40):
        s = draw_parameter_scale(m, 0.2, seed)
        assert s["min_speed_mps"] <= s["max_speed_mps"] and all(0.8 <= f <= 1.2 for f in s.values())
        u0 = np.random.default_rng([seed, 0]).uniform(0.8, 1.2, 3)
        if u0[0] > u0[1]:                  # attempt 0 was invalid: the next whole draw is used
            redrawn += 1
            u1 = np.random.default_rng([seed, 1]).uniform(0.8, 1.2, 3)
            if u1[0] <= u1[1]:
                assert [s[k] for k in perturbable_parameters(m)] == pytest.approx(list(u1))
        else:
            assert [s[k] for k in perturbable_parameters(m)] == pytest.approx(list(u0))
    assert redrawn > 5
    # no draw can keep min speed 1.5 x [0.8, 1.2] below max speed 1.0 x [0.8, 1.2]: refused after MAX_REDRAWS
    with pytest.raises(ParameterScaleError, match=f"{MAX_REDRAWS} draws"):
        draw_parameter_scale(Unicycle(0.5, 1.0), 0.2, 0, {"min_speed_mps": 3.0})
    with pytest.raises(ParameterScaleError, match="< 1"):
        draw_parameter_scale(Lauv(), 1.0, 0)


# ---------------------------------------------------------------- campaign kinds
def test_campaign_model_error_is_drawn_per_run_and_replayable():
    camp = load_campaign(EXAMPLES / "campaign_lauv_model_error.toml", 5)
    plain = load_campaign(EXAMPLES / "campaign_lauv_transit.toml", 5)
    assert camp.kinds[0].model_error == 0.2 and plain.kinds[0].model_error is None
    seen = []
    for i in range(6):
        info = {}
        sc, _ = make_run(camp, 0, i, 0.5, info)
        again, _ = make_run(camp, 0, i, 0.5)
        assert sc == again                                            # a function of (seed, index) alone
        assert sc.plant.model_error == 0.2 and info["model_error_seed"] == sc.plant.model_error_seed
        f = run_parameter_scale(sc, Lauv())
        assert tuple(f) == perturbable_parameters(Lauv()) and all(0.8 <= v <= 1.2 for v in f.values())
        seen.append(tuple(f.values()))
        # the same transit, current and noise as the campaign without the model error
        ref, _ = make_run(plain, 0, i, 0.5)
        assert (sc.waypoints, sc.start, sc.current, sc.noise) == (ref.waypoints, ref.start, ref.current, ref.noise)
        assert ref.plant == PlantConfig()
    assert len(set(seen)) == 6
    other, _ = make_run(camp, 1, 0, 0.5)
    assert run_parameter_scale(other, Lauv()) != dict(zip(perturbable_parameters(Lauv()), seen[0]))


@pytest.mark.parametrize("value", ["1.0", "1.5", "-0.1", "'0.2'", "true", "nan"])
def test_campaign_model_error_out_of_range_is_refused(tmp_path, value):
    p = tmp_path / "c.toml"
    p.write_text(MISSION + f"[campaign]\n[[campaign.kind]]\nmodel_error = {value}\n")
    with pytest.raises(ConfigError) as e:
        load_campaign(p, 3)
    assert e.value.key == "campaign.kind[0].model_error" and "< 1" in str(e.value)


def test_campaign_problems_names_a_model_error_out_of_range():
    base = _scenario("")
    grid = SimpleNamespace(lower=np.array([-200.0, -200.0]), upper=np.array([200.0, 200.0]))
    bad = Campaign("c.toml", "c", base, (Kind("k", model_error=1.5),), 1, 0, (0,))
    assert [k for k, _ in campaign_problems(bad, grid, 0.5)] == ["campaign.kind[0].model_error"]
    ok = Campaign("c.toml", "c", base, (Kind("k", model_error=0.2),), 1, 0, (0,))
    assert campaign_problems(ok, grid, 0.5) == []
