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
    margin until no path keeps it: the issue-7 behaviour this test can tell apart."""
    sc = load_scenario_config(EXAMPLES / "obstacles.toml")
    tables = load_tables(default_build.path)
    res = run_mission(Controller(tables, budget_us=1e7), default_config.model, default_config.cost, sc)
    assert res.reached and res.collisions == 0 and res.min_clearance_m >= 0.4
    assert res.margin_relaxed_steps == 0 and set(res.statuses) == {"ok"}
    blind = run_mission(Controller(tables, budget_us=1e7, detours=False), default_config.model, default_config.cost, sc)
    assert blind.margin_relaxed_steps >= 1 and blind.min_clearance_m < 0.4
