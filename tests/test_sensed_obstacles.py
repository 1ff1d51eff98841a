"""Issue 11, first wiring: the scenario's [sensor] table, circles fitted to sensed contours
(asmpc/online/contour_circles.py), and a mission whose controller sees only those."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES


def test_kasa_fit_is_exact_on_an_arc():
    from asmpc.online.contour_circles import fit_circle
    rng = np.random.default_rng(0)
    for _ in range(20):
        cx, cy, r = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(0.2, 10)
        a0 = rng.uniform(-math.pi, math.pi)
        ang = a0 + np.linspace(0, rng.uniform(0.3, 2.0), 12)
        pts = np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])
        fx, fy, fr = fit_circle(pts)
        assert (fx, fy, fr) == pytest.approx((cx, cy, r), abs=1e-7 * max(1.0, r))


def test_fit_refuses_too_few_or_collinear_points():
    from asmpc.online.contour_circles import fit_circle
    assert fit_circle([(0, 0), (1, 1)]) is None
    assert fit_circle([(0, 0), (1, 1), (2, 2), (3, 3)]) is None
    assert fit_circle([(0, 0), (1, 0), (math.nan, 1)]) is None


def test_contour_circle_contains_every_point_and_faces_away():
    from asmpc.online.contour_circles import contour_circle
    rng = np.random.default_rng(1)
    view = (0.0, 0.0)
    # an arc of a circle ahead, with noise: the fit
    ang = math.pi + np.linspace(-0.6, 0.6, 15)
    pts = np.column_stack([6 + np.cos(ang), 1 + np.sin(ang)]) + rng.normal(0, 0.02, (15, 2))
    cx, cy, r = contour_circle(pts, view, pad_m=0.1)
    assert np.all(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) <= r - 0.1 + 1e-12)
    assert math.hypot(cx - 6, cy - 1) < 0.3 and abs(r - 1.1) < 0.3
    # a flat wall seen face on: the chord rule, centre behind the wall
    wall = np.column_stack([np.full(9, 5.0), np.linspace(-2, 2, 9)])
    cx, cy, r = contour_circle(wall, view)
    assert cx > 5.0 and np.all(np.hypot(wall[:, 0] - cx, wall[:, 1] - cy) <= r + 1e-12)
    # one return: a small circle around it
    cx, cy, r = contour_circle([(3.0, 4.0)], view, pad_m=0.2)
    assert math.hypot(3.0 - cx, 4.0 - cy) <= r
    assert contour_circle(np.zeros((0, 2)), view) is None


def test_sensor_table_is_read_and_checked(tmp_path):
    from asmpc.config import ConfigError, load_scenario_config
    base = (EXAMPLES / "thesis_5_6_2.toml").read_text()
    p = tmp_path / "s.toml"
    p.write_text(base + "\n[sensor]\nmax_range_m = 15.0\nnoise_std_m = 0.05\n")
    sc = load_scenario_config(p)
    assert sc.sensor["max_range_m"] == 15.0 and sc.sensor["aperture_deg"] == 45.0 and sc.sensor["rays"] == 91
    assert load_scenario_config(EXAMPLES / "thesis_5_6_2.toml").sensor is None
    for bad, key in (("rays = 0", "sensor.rays"), ("aperture_deg = 200.0", "sensor.aperture_deg"),
                     ("dropout_p = 1.5", "sensor.dropout_p"), ("range = 3.0", "sensor.range")):
        p.write_text(base + f"\n[sensor]\n{bad}\n")
        with pytest.raises(ConfigError) as e:
            load_scenario_config(p)
        assert e.value.key == key, str(e.value)


def test_mission_with_unmapped_obstacles_sees_only_the_sensor(small_tables):
    from asmpc.config import Obstacle, load_scenario_config
    from asmpc.models import make_model
    from asmpc.models.base import QuadraticRunningCost
    from asmpc.online import Controller
    from asmpc.sim import run_mission
    tb = small_tables
    sc = load_scenario_config(EXAMPLES / "thesis_5_6_2.toml")
    sensor = {"aperture_deg": 45.0, "sweep_period_s": 2.0, "max_range_m": 20.0, "rays": 91, "noise_std_m": 0.0,
              "dropout_p": 0.0, "seed": 0, "circle_pad_m": 0.2}
    sc = dataclasses.replace(sc, target=(8.0, 0.0, 0.0), obstacles=(Obstacle(4.0, 0.3, 0.8),), sensor=sensor,
                             time_limit_s=40.0)
    model = make_model(tb.model_name, tb.model_parameters)
    cost = QuadraticRunningCost(1.0, (0.0,) * 3, (0.1, 0.0))
    seen = []

    class Spy(Controller):
        def step(self, state, target, obstacles=(), current=None, **kw):   # contours=, budget_us= from the engine
            seen.append(list(obstacles))
            return super().step(state, target, obstacles, current, **kw)

    res = run_mission(Spy(tb, budget_us=1e7), model, cost, sc)
    js = res.to_json_dict()
    assert res.reached and res.collisions == 0
    assert js["sensor"]["sweeps"] >= 1 and js["sensor"]["sensed_circles"]
    # the controller was never handed the true circle, only fitted ones
    assert all(tuple(o) != (4.0, 0.3, 0.8) for obs in seen for o in obs)
    assert any(obs for obs in seen)
    plain = run_mission(Controller(tb, budget_us=1e7), model, cost, dataclasses.replace(sc, sensor=None))
    assert plain.to_json_dict()["sensor"] is None


def test_unmapped_obstacles_example_is_flown_without_collision(default_build, default_config):
    """examples/unmapped_obstacles.toml: the §5.6.2 mission past two circles only the sensor sees."""
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    sc = load_scenario_config(EXAMPLES / "unmapped_obstacles.toml")
    assert sc.sensor is not None and len(sc.obstacles) == 2
    res = run_mission(Controller(load_tables(default_build.path)), default_config.model, default_config.cost, sc)
    assert res.reached and res.collisions == 0 and res.min_clearance_m > 0
    assert res.to_json_dict()["sensor"]["sweeps"] >= 3
