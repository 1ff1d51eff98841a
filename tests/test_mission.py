"""Closed loop: the thesis's §5.6.2 mission on the default tables."""

import numpy as np
import pytest

from asmpc.config import load_scenario_config
from asmpc.online import Controller, load_tables
from asmpc.sim import run_mission
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def mission(default_build, default_config):
    sc = load_scenario_config(EXAMPLES / "thesis_5_6_2.toml")
    return run_mission(Controller(load_tables(default_build.path), budget_us=1e7), default_config.model, default_config.cost, sc)


def test_thesis_5_6_2_example_reaches_the_target(mission):
    """A smoke test of the example; closed-loop quality is asserted over seeded suites
    (tests/test_campaign.py), not on this one mission."""
    assert mission.reached
    assert mission.final_position_error_m <= 0.25 and mission.final_heading_error_rad <= 0.2
    assert mission.collisions == 0 and mission.statuses == {"ok": mission.steps}


def test_default_build_converged_and_bounds_hold(default_build):
    assert default_build.value.converged
    assert default_build.hausdorff_estimate <= default_build.hausdorff_bound


def test_noisy_mission_is_reproducible_with_a_seed(small_build, small_config, tmp_path):
    text = (EXAMPLES / "thesis_5_6_2.toml").read_text().replace(
        "# [noise]\n# process_std = [0.01, 0.01, 0.005]   # per sqrt(s)\n# sensor_std = [0.02, 0.02, 0.01]\n# seed = 1",
        "[noise]\nprocess_std = [0.01, 0.01, 0.005]\nsensor_std = [0.02, 0.02, 0.01]\nseed = 7")
    p = tmp_path / "noisy.toml"
    p.write_text(text)
    sc = load_scenario_config(p)
    assert sc.noise is not None and sc.noise.seed == 7
    ctl = Controller(load_tables(small_build.path))
    a = run_mission(ctl, small_config.model, small_config.cost, sc)
    b = run_mission(ctl, small_config.model, small_config.cost, sc)
    np.testing.assert_array_equal(a.log["x"], b.log["x"])
    assert a.steps > 0


def test_online_obstacles_detour_keeps_the_margin_and_masking_alone_does_not(default_build, default_config):
    """With detour costs the vehicle turns away while margin-keeping paths exist: the margin is
    never relaxed. With the mask alone (V does not know the obstacles) it drives into the
    margin until no path keeps it: the issue-7 behaviour this test can tell apart. With the
    escape test alone (no detours) it keeps the margin too."""
    sc = load_scenario_config(EXAMPLES / "obstacles.toml")
    tables = load_tables(default_build.path)
    res = run_mission(Controller(tables, budget_us=1e7), default_config.model, default_config.cost, sc)
    assert res.reached and res.collisions == 0 and res.min_clearance_m >= 0.4
    assert res.margin_relaxed_steps == 0 and set(res.statuses) == {"ok"}
    # the mask alone: no detour cost and no escape test (asmpc/online/escape.py: it too turns the
    # vehicle away from what it would be trapped by)
    blind = run_mission(Controller(tables, budget_us=1e7, detours=False, escape=False), default_config.model,
                        default_config.cost, sc)
    assert blind.margin_relaxed_steps >= 1 and blind.min_clearance_m < 0.4
    escape_only = run_mission(Controller(tables, budget_us=1e7, detours=False), default_config.model,
                              default_config.cost, sc)
    assert escape_only.reached and escape_only.collisions == 0 and escape_only.margin_relaxed_steps == 0


def _accepts_current() -> bool:
    import inspect
    return "current" in inspect.signature(Controller.step).parameters


def test_waypoints_with_a_current_on_the_tables_and_the_plot(small_build, small_config, tmp_path):
    """A two-waypoint mission in a Gauss-Markov current: every waypoint reached, actuator limits
    respected at every sample, and the plot (trajectory + actuators) written."""
    from asmpc.report.plot import plot_mission
    p = tmp_path / "wp.toml"
    p.write_text("""
[mission]
start = [0.0, 0.0, 0.0]
time_limit_s = 120.0
[[mission.waypoints]]
x = 6.0
y = 2.0
tolerance_m = 0.5
[[mission.waypoints]]
x = 8.0
y = 8.0
tolerance_m = 0.5
[current]
kind = "gauss_markov"
speed_mps = 0.1
direction_rad = 1.0
mu_per_s = 0.1
sigma = 0.01
speed_max_mps = 0.15
seed = 2
""" + ("" if _accepts_current() else 'estimate = "none"\n'))   # until Controller.step takes current=
    sc = load_scenario_config(p, n_controls=2)
    tables = load_tables(small_build.path)
    res = run_mission(Controller(tables), small_config.model, small_config.cost, sc)
    assert res.reached and res.waypoints_reached == 2 and res.limit_violations == 0
    assert res.current_kind == "gauss_markov" and np.all(np.hypot(res.log["current_x"], res.log["current_y"]) <= 0.15 + 1e-12)
    png = tmp_path / "wp.png"
    plot_mission(png, res, tables, sc)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


class SurgeYaw:
    """A toy AUV for the plant: (x, y, psi, u, r), u' = thrust - u, r' = rudder - r."""
    name = "surge_yaw"
    state_names = ("x", "y", "psi", "u", "r")
    control_names = ("thrust", "rudder")

    def f(self, x, u, d=None, xp=np):
        from asmpc.models.base import current_of
        cx, cy = current_of(d, xp, x[..., 2])
        return xp.stack([x[..., 3] * xp.cos(x[..., 2]) + cx, x[..., 3] * xp.sin(x[..., 2]) + cy, x[..., 4],
                         u[..., 0] - x[..., 3], u[..., 1] - x[..., 4]], axis=-1)

    def control_bounds(self):
        return np.array([0.0, -0.5]), np.array([1.5, 0.5])

    def actuator_lag_s(self):
        return (0.5, None)

    def parameters(self):
        return {"max_speed_mps": 1.5}


def test_plot_of_a_model_with_velocity_states_and_lagged_actuators(tmp_path):
    """The time plot shows u, r and command vs actuator against the limits for an AUV-like model."""
    from types import SimpleNamespace

    from asmpc.config import ScenarioConfig, Waypoint
    from asmpc.report.plot import plot_mission

    class Hold:
        budget_us = 1e9

        def value(self, s, t):
            return 0.0

        def step(self, s, t, obstacles=(), current=None):
            return SimpleNamespace(controls=np.array([[2.0, 0.3], [1.0, -0.2]]), segment_s=0.5, hold_s=1.0,
                                   predicted_state=s, value=0.0, index=0, status=SimpleNamespace(value="ok"),
                                   elapsed_us=1.0)
    from asmpc.config import CurrentConfig
    sc = ScenarioConfig("t", (0.0,) * 5, (50.0, 0.0, 0.0), 0.3, 3.2, 6.0, 0.01,
                        waypoints=(Waypoint(50.0, 0.0, 0.3),), current=CurrentConfig("constant", 0.2, 1.5))
    res = run_mission(Hold(), SurgeYaw(), None, sc)
    assert res.lag_s == [0.5, None] and res.limit_violations == 0
    assert 0 < res.clamped_samples < res.samples and res.saturated_samples >= res.clamped_samples
    assert np.nanmax(res.log["thrust"]) <= 1.5 and np.nanmin(res.log["rudder"]) >= -0.5
    assert res.nominal_speed_mps == 1.5 and res.to_json_dict()["current"]["kind"] == "constant"
    png = tmp_path / "auv.png"
    plot_mission(png, res, None, sc)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
