"""Known obstacles and state bounds compiled into the DP."""

import json

import numpy as np
import pytest

from asmpc.config import ConfigError, load_vehicle_config
from asmpc.models.constraints import Constraints
from asmpc.offline import build_tables, problem_from_config, solve_value
from asmpc.offline.value import GridTooLarge
from asmpc.online import load_tables
from tests.conftest import edit_toml

OBSTACLE = "\n[[value.obstacles]]\ncenter = [3.0, 0.0]\nradius = 1.0\n"


def _with(text, extra):
    # [[value.obstacles]] must follow the [value] table's keys
    return text.replace("\n[cloud]", extra + "\n[cloud]")


@pytest.fixture(scope="module")
def walled_build(small_config_text, tmp_path_factory):
    """The small config with OBSTACLE compiled in, built once for the module (its value is
    solve_value(problem_from_config(cfg)), as the build solves it)."""
    cfg = load_vehicle_config("d.toml", text=_with(small_config_text, OBSTACLE))
    return cfg, build_tables(cfg, tmp_path_factory.mktemp("walled") / "t.h5")


def test_obstacle_cells_are_infeasible_and_the_value_goes_around(small_config, small_build, walled_build):
    # the two DP solutions as the builds solved them: solve_value(problem_from_config(...)) of the
    # small config and of the same config with OBSTACLE (the session's and the module's build)
    free, (walled, wb) = small_config, walled_build
    assert walled.value.constraints == Constraints(((3.0, 0.0, 1.0),))
    assert free.value.constraints is None
    Vf = small_build.value.V
    s = wb.value
    nodes = free.value.grid.nodes()
    inside = np.hypot(nodes[:, 0] - 3.0, nodes[:, 1]) <= 1.0
    assert np.all(s.V.ravel()[inside] == walled.value.v_max)
    # removing options can only raise the value (the Bellman operator is monotone) ...
    assert np.all(s.V >= Vf - 1e-9)
    # ... and right behind the obstacle (x > 4, y = 0, facing the target) it must go around
    behind = (np.abs(nodes[:, 0] - 5.6) < 0.5) & (np.abs(nodes[:, 1]) < 0.1) & (np.abs(np.abs(nodes[:, 2]) - np.pi) < 0.3)
    assert behind.any() and np.all(s.V.ravel()[behind] > Vf.ravel()[behind] + 0.3)


def test_shift_and_general_paths_agree_with_obstacles_and_bounds(small_config_text):
    text = _with(small_config_text, OBSTACLE).replace("tolerance = 1e-5", "tolerance = 1e-5\nstate_lower = [-9.0, -5.0, -4.0]\nstate_upper = [9.0, 5.0, 4.0]")
    p = problem_from_config(load_vehicle_config("c.toml", text=text))
    a, b = solve_value(p, method="general"), solve_value(p, method="shift")
    assert b.method == "shift" and a.method == "general"
    np.testing.assert_allclose(a.V, b.V, atol=1e-9)
    nodes = p.grid.nodes()
    out = np.abs(nodes[:, 1]) > 5.0
    assert out.any() and np.all(a.V.ravel()[out] == p.v_max)


def test_artifact_records_the_compiled_obstacles(walled_build):
    t = load_tables(walled_build[1].path)
    assert json.loads(t.attrs["/value"]["constraints_json"])["obstacles"] == [[3.0, 0.0, 1.0]]


def test_obstacle_covering_the_target_is_refused(small_config_text):
    bad = "\n[[value.obstacles]]\ncenter = [0.3, 0.0]\nradius = 0.5\n"
    with pytest.raises(ConfigError, match=r"value\.obstacles\[0\] = .*: expected an obstacle clear of the target set \(it covers the target"):
        load_vehicle_config("e.toml", text=_with(small_config_text, bad))


def test_grid_too_large_is_refused_before_allocation(small_config_text):
    text = edit_toml(small_config_text, points="[2001, 2001, 512]")
    # the config reader refuses it first (docs/config.md, "Checks before any work") ...
    with pytest.raises(ConfigError, match=r"value\.points = \[2001, 2001, 512\]: expected a build that fits the "
                                          r"memory allowed: about [0-9.]+ GiB"):
        load_vehicle_config("f.toml", text=text)
    # ... and the DP's own guard still holds for problems built in Python
    import dataclasses
    from asmpc.numerics import GridSpec
    p = problem_from_config(load_vehicle_config("f.toml", text=small_config_text))
    big = dataclasses.replace(p, grid=GridSpec(p.grid.lower, p.grid.upper, (2001, 2001, 512), p.grid.periodic))
    with pytest.raises(GridTooLarge, match=r"needs about [0-9.]+ GiB, more than the [0-9.]+ GiB allowed"):
        solve_value(big)


def test_cli_refuses_a_too_large_grid_with_exit_2(small_config_text, tmp_path):
    import subprocess
    import sys
    p = tmp_path / "big.toml"
    p.write_text(edit_toml(small_config_text, points="[2001, 2001, 512]"))
    r = subprocess.run([sys.executable, "-m", "asmpc.cli", "build", str(p), "-o", str(tmp_path / "x.h5"), "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "GiB" in r.stderr and not (tmp_path / "x.h5").exists()


def test_runtime_masks_paths_through_compiled_obstacles_and_the_mission_avoids_them(walled_build, tmp_path):
    """Compiled obstacles move with the target: flying at the target from behind an obstacle
    the loop goes around it, with no collision."""
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller
    from asmpc.sim import run_mission
    from tests.conftest import EXAMPLES
    cfg, wb = walled_build
    ctl = Controller(load_tables(wb.path), budget_us=1e7)
    target = (2.0, 1.0, np.pi / 2)                  # the obstacle sits 3 m ahead of the target pose
    (ox, oy, r), = ctl.compiled_obstacles_world(target)
    assert (ox, oy, r) == pytest.approx((2.0, 4.0, 1.0))
    text = (EXAMPLES / "thesis_5_6_2.toml").read_text().replace("start = [0.0, 0.0, 0.0]", "start = [2.0, 6.5, -1.5707963]")
    text = text.replace("target = [10.0, 6.0, 3.141592653589793]", "target = [2.0, 1.0, 1.5707963267948966]")
    text = text.replace("position_tolerance_m = 0.25", "position_tolerance_m = 0.5").replace(
        "heading_tolerance_rad = 0.2", "heading_tolerance_rad = 0.5")
    p = tmp_path / "m.toml"
    p.write_text(text)
    res = run_mission(ctl, cfg.model, cfg.cost, load_scenario_config(p))
    assert res.collisions == 0 and res.min_clearance_m > 0
    assert res.reached
