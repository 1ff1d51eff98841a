"""The depth channel (issue 12): the vertical-plane model, the [depth] config, the channel in the
artifact, the depth controller's rules and its closed loop (small tables built once)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from conftest import EXAMPLES, edit_toml

DEPTH = """
[depth.model]
name = "lauv_depth"
[depth.limits]
depth_min_m = 1.0
depth_max_m = 50.0
[depth.controls]
levels = [7]
[depth.horizon]
delta_s = 2.0
segments = 2
integration_step_s = 0.1
[depth.cost]
time = 0.0
state = [1.0, 2.0, 0.0, 20.0]
control = [0.5]
[depth.target]
kind = "none"
[depth.value]
state = "full"
lower = [-8.0, -0.45, -0.06, -0.12]
upper = [8.0, 0.45, 0.06, 0.12]
points = [25, 13, 3, 9]
dt_s = 0.25
max_iterations = 4000
tolerance = 1e-5
v_max = 100000.0
[depth.cloud]
merge_resolution = [0.0, 0.0, 0.0, 0.0]
[depth.cloud.slices]
lower = [-0.35, -0.04, -0.1]
upper = [0.35, 0.04, 0.1]
points = [5, 2, 3]
selection = "interpolate"
[depth.runtime]
budget_us = 1000.0
fallback_control = [0.0]
replan_s = 1.0
"""


def _horizontal() -> str:
    """examples/lauv_pose.toml on a small grid and few slices (builds in seconds)."""
    text = (EXAMPLES / "lauv_pose.toml").read_text()
    return edit_toml(text, points="[31, 31, 16]", max_iterations="400", tolerance="1e-5")


def _config_text(depth: str = DEPTH) -> str:
    text = _horizontal()
    text = re.sub(r"^points = \[5, 7\]", "points = [2, 3]", text, count=1, flags=re.M)   # the slice grid
    return text + depth


def _load(tmp_path, depth=DEPTH):
    from asmpc.config import load_vehicle_config
    p = tmp_path / "v.toml"
    p.write_text(_config_text(depth))
    return load_vehicle_config(p)


@pytest.fixture(scope="module")
def depth_tables(tmp_path_factory):
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import load_tables
    d = tmp_path_factory.mktemp("depth")
    (d / "v.toml").write_text(_config_text())
    cfg = load_vehicle_config(d / "v.toml")
    build_tables(cfg, d / "t.h5")
    return load_tables(d / "t.h5"), cfg, d


# ---------------------------------------------------------------- the model
def test_model_runs_under_numpy_and_jax_alike_and_a_positive_stern_plane_dives():
    import jax.numpy as jnp
    from asmpc.models import LauvDepth
    m = LauvDepth()
    rng = np.random.default_rng(0)
    x = rng.uniform([-5, -0.3, -0.05, -0.1], [5, 0.3, 0.05, 0.1], (50, 4))
    u = rng.uniform(-0.4, 0.4, (50, 1))
    np.testing.assert_allclose(np.asarray(m.f(jnp.asarray(x), jnp.asarray(u), xp=jnp)), m.f(x, u), rtol=1e-6,
                               atol=1e-9)
    np.testing.assert_allclose(m.f_at_speed(x, u, m.speed_mps), m.f(x, u))
    # z' = w cos θ - U sin θ exactly; the fin terms scale with (u / U0)²
    np.testing.assert_allclose(m.f(x, u)[:, 0], x[:, 2] * np.cos(x[:, 1]) - m.speed_mps * np.sin(x[:, 1]))
    k = m.f_at_speed(x, u, 0.5 * m.speed_mps) - m.f_at_speed(x, 0 * u, 0.5 * m.speed_mps)
    np.testing.assert_allclose(k[:, 3], 0.25 * m.epsilon_q * u[:, 0])
    # from rest, full positive stern plane for 10 s: nose down, deeper
    s = np.zeros(4)
    for _ in range(1000):
        s = s + 0.01 * m.f(s, np.array([m.stern_max_rad]))
    assert s[1] < -0.1 and s[0] > 0.5


def test_lauv_depth_is_refused_as_a_vehicle_with_the_place_it_belongs(tmp_path):
    from asmpc.config import ConfigError, load_vehicle_config
    text = _horizontal().replace('name = "lauv"', 'name = "lauv_depth"', 1)
    p = tmp_path / "v.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"model\.name.*\[depth\.model\]"):
        load_vehicle_config(p)


# ---------------------------------------------------------------- the config
def test_depth_section_parses_and_adds_the_pitch_box_to_the_dp(tmp_path):
    cfg = _load(tmp_path)
    d = cfg.depth
    assert d.depth_min_m == 1.0 and d.depth_max_m == 50.0
    v = d.vehicle
    assert v.model.name == "lauv_depth" and v.target.kind == "none" and v.value.state == "full"
    c = v.value.constraints
    assert c.lower[1] == pytest.approx(-v.model.pitch_max_rad) and c.upper[1] == pytest.approx(v.model.pitch_max_rad)
    # the canonical form carries the channel (a table rebuild when it changes) and not without it
    assert "depth" in cfg.canonical()
    from asmpc.config import load_vehicle_config
    (tmp_path / "h.toml").write_text(_horizontal())
    assert "depth" not in load_vehicle_config(tmp_path / "h.toml").canonical()


@pytest.mark.parametrize("edit, key, why", [
    (('kind = "none"', 'kind = "ball"\nradius = 1.0'), "depth.target.kind", "regulates"),
    (("state = [1.0, 2.0, 0.0, 20.0]", "state = [0.0, 2.0, 0.0, 20.0]"), "depth.cost.state", "weight > 0"),
    (('name = "lauv_depth"', 'name = "lauv"'), "depth.model.name", "depth channel"),
    (("depth_max_m = 50.0", "depth_max_m = 0.5"), "depth.limits.depth_max_m", "depth_min_m"),
    (("levels = [7]", "levels = [7, 2]"), "depth.controls.levels", ""),
    (("[depth.limits]", "[depth.limitz]"), "depth.limit", ""),
    (("points = [25, 13, 3, 9]", "points = [33, 10, 3, 7]"), "depth.value.points", "node at 0"),
    (('name = "lauv_depth"', 'name = "single_integrator"'), "depth.model.name", "'lauv_depth'"),
    (("[depth.cloud]", "[[depth.value.obstacles]]\ncenter = [5.0, 0.0]\nradius = 1.0\n[depth.cloud]"),
     "depth.value.obstacles", "no compiled obstacles"),
    (("time = 0.0", "time = 1.0"), "depth.cost.time", "never converges"),
    (('kind = "none"', 'kind = "nne"'), "depth.target.kind", "'none' for the depth channel"),
    (("depth_min_m = 1.0\n", ""), "depth.limits.depth_min_m", "required"),
])
def test_bad_depth_sections_name_the_key(tmp_path, edit, key, why):
    from asmpc.config import ConfigError
    with pytest.raises(ConfigError) as e:
        _load(tmp_path, DEPTH.replace(*edit, 1))
    assert key in str(e.value) and why in str(e.value)


def test_a_vehicle_without_a_surge_axis_gets_no_depth_channel_and_unknown_tables_are_named(tmp_path):
    from asmpc.config import ConfigError, load_vehicle_config
    p = tmp_path / "u.toml"
    p.write_text((EXAMPLES / "unicycle.toml").read_text() + DEPTH)
    with pytest.raises(ConfigError, match=r"depth.*surge-speed.*'unicycle' has no velocity axes"):
        load_vehicle_config(p)
    p.write_text(_config_text(DEPTH.replace("[depth.runtime]", "[deptth.runtime]")))
    with pytest.raises(ConfigError, match=r"deptth.*did you mean 'depth'"):
        load_vehicle_config(p)


def test_scenario_depth_keys(tmp_path):
    from asmpc.config import ConfigError, load_scenario_config
    base = ('[mission]\nstart = [0.0, 0.0, 0.0, 1.5, 0.0]\ntime_limit_s = 100.0\nposition_tolerance_m = 3.0\n'
            '[[mission.waypoints]]\nx = 50.0\ny = 0.0\ndepth_m = 12.0\n')
    sc = load_scenario_config(tmp_path / "s.toml", 5, text=base + "[depth]\nstart = [5.0, 0.0, 0.0, 0.0]\n")
    assert sc.depth.start == (5.0, 0.0, 0.0, 0.0) and sc.depth.hold_band_m == 0.5
    assert sc.waypoints[0].depth_m == 12.0
    with pytest.raises(ConfigError, match=r"waypoints\[0\]\.depth_m.*\[depth\]"):
        load_scenario_config(tmp_path / "s.toml", 5, text=base)
    with pytest.raises(ConfigError, match=r"depth\.start"):
        load_scenario_config(tmp_path / "s.toml", 5, text=base + "[depth]\nstart = [5.0, 0.0]\n")
    with pytest.raises(ConfigError, match=r"dpeth.*did you mean 'depth'"):       # before the depth_m check
        load_scenario_config(tmp_path / "s.toml", 5, text=base + "[dpeth]\nstart = [5.0, 0.0, 0.0, 0.0]\n")


# ---------------------------------------------------------------- the artifact
def test_the_channel_is_in_the_artifact_with_its_own_model(depth_tables):
    t, cfg, _ = depth_tables
    assert t.model_name == "lauv" and set(t.clouds) == {"main"} and set(t.values) == {"main"}
    ch = t.channels["depth"]
    assert ch.model_name == "lauv_depth" and ch.state_names == ("z", "theta", "w", "q")
    assert ch.cloud.points.shape[0] == 5 * 2 * 3 and ch.cloud.slice_axes == (1, 2, 3)
    assert ch.value.grid.shape == (25, 13, 3, 9) and ch.value.kind == "infinite"
    assert ch.limits == {"depth_min_m": 1.0, "depth_max_m": 50.0, "pitch_max_rad": pytest.approx(math.radians(20))}
    assert ch.replan_s == 1.0 and ch.fallback_control.tolist() == [0.0]
    # V is a regulator's: zero at rest at the target depth, growing with the depth error
    g = ch.value.grid
    iz = int(np.argmin(np.abs(np.linspace(g.lower[0], g.upper[0], g.shape[0]))))
    mid = tuple(int(np.argmin(np.abs(np.linspace(g.lower[a], g.upper[a], g.shape[a])))) for a in (1, 2, 3))
    row = ch.value.V[(slice(None),) + mid]
    assert row[iz] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(row[iz:]) > 0) and np.all(np.diff(row[:iz + 1]) < 0)


@pytest.mark.parametrize("limits", [{"depth_min_m": 50.0, "depth_max_m": 1.0, "pitch_max_rad": 0.3},
                                    {"depth_min_m": 1.0, "depth_max_m": 50.0, "pitch_max_rad": -1.0}, {}])
def test_impossible_channel_limits_are_refused_even_resealed(depth_tables, tmp_path, limits):
    import shutil

    import h5py

    from asmpc.online import ArtifactError, load_tables
    from test_artifact_trust import _attacker_reseal, fixed
    _, _, d = depth_tables
    bad = tmp_path / "bad.h5"
    shutil.copy(d / "t.h5", bad)
    with h5py.File(bad, "r+") as f:
        f["/channels/depth"].attrs["limits_json"] = fixed(json.dumps(limits))
    _attacker_reseal(bad)
    with pytest.raises(ArtifactError, match="limits_json.*depth_min_m < depth_max_m"):
        load_tables(bad)


def test_a_tampered_channel_is_refused(depth_tables, tmp_path):
    import shutil

    import h5py

    from asmpc.online import ArtifactError, load_tables
    _, _, d = depth_tables
    bad = tmp_path / "bad.h5"
    shutil.copy(d / "t.h5", bad)
    with h5py.File(bad, "r+") as f:
        f["/channels/depth"].attrs["limits_json"] = json.dumps({"depth_min_m": 1.0, "depth_max_m": 500.0,
                                                                "pitch_max_rad": 0.3491})
    with pytest.raises(ArtifactError, match="attributes_sha256|digest"):
        load_tables(bad)


# ---------------------------------------------------------------- the controller
def test_the_moved_cost_is_the_cost_of_the_path_flown_from_that_depth(depth_tables):
    """Stored cost from z = 0 + q_z (e² Δ + 2 e ∫dz dt) equals the cost of the same control
    sequence integrated from depth error e (a translation of the path: the exact identity, up
    to the quadrature of ∫dz dt)."""
    from asmpc.offline.build import build_cloud_for
    from asmpc.online.depth import DepthController
    t, cfg, _ = depth_tables
    c = DepthController(t)
    dcfg = cfg.depth.vehicle
    p = 3
    x0 = t.channels["depth"].cloud.paths[p, 0, 0].copy()
    for e in (-6.0, 2.5):
        x0[0] = e
        moved = build_cloud_for(dcfg, initial_states=x0[None], middle=0)
        ours = t.channels["depth"].cloud
        # the same control sequences (no merging), matched by value
        where = {tuple(np.round(u.ravel(), 12)): i for i, u in enumerate(moved.controls)}
        j = np.array([where[tuple(np.round(u.ravel(), 12))] for u in ours.controls])
        assert len(set(j.tolist())) == len(j) == len(moved.controls)
        predicted = ours.cost[p] + c._qz * (e * e * c._delta_s + 2 * e * c._I[p])
        np.testing.assert_allclose(moved.cost[0][j], predicted, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(moved.points[0][j, 0] - e, ours.points[p][:, 0], atol=1e-9)


def test_a_step_is_invariant_to_translating_state_and_target_in_depth(depth_tables):
    from asmpc.online.depth import DepthController
    t, _, _ = depth_tables
    c = DepthController(t)
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = np.array([rng.uniform(10, 30), rng.uniform(-0.3, 0.3), rng.uniform(-0.04, 0.04), rng.uniform(-0.1, 0.1)])
        zt = s[0] + rng.uniform(-7, 7)
        a = c.step(s, zt)
        b = c.step(s + np.array([9.0, 0, 0, 0]), zt + 9.0)
        assert {a.status.value, b.status.value} <= {"ok", "budget_exceeded"}    # (a preempted step: kept)
        assert a.index == b.index and a.value == pytest.approx(b.value, rel=1e-9)
        assert b.predicted_state[0] - a.predicted_state[0] == pytest.approx(9.0)


def test_bad_input_gets_the_fallback_and_never_raises(depth_tables):
    from asmpc.online import Status
    from asmpc.online.depth import DepthController
    c = DepthController(t := depth_tables[0])
    ok = np.array([10.0, 0.0, 0.0, 0.0])
    for bad in (None, [1.0, 2.0], [math.nan, 0, 0, 0], "abcd", [1, 2, 3, math.inf], object()):
        d = c.step(bad, 10.0)
        assert d.status is Status.INVALID_STATE and d.is_fallback and d.controls.tolist() == [[0.0]]
    for bad in (None, math.nan, "10", [10.0], True, math.inf, np.array([10.0]), np.array(math.nan)):
        d = c.step(ok, bad)
        assert d.status is Status.INVALID_TARGET and d.is_fallback
    assert c.step(ok, np.array(12.0)).status.value in ("ok", "budget_exceeded")     # a 0-d array is a number
    assert math.isnan(c.value(ok, "x")) and math.isfinite(c.value(ok, 12.0))
    with pytest.raises(ValueError, match="no 'pitch' channel"):
        DepthController(t, channel="pitch")


def test_band_and_pitch_limits_shape_the_choice(depth_tables):
    from asmpc.online import Status
    from asmpc.online.depth import DepthController
    c = DepthController(depth_tables[0])
    # a target above the band is clamped into it
    d = c.step(np.array([3.0, 0.0, 0.0, 0.0]), -4.0)
    assert d.status is Status.OK and "outside the band" in d.message
    # just below the band's top edge, nose up and pitching up: some paths would break the surface
    # band; the chosen one keeps it (on the controller's conservative bound of the blended paths)
    s = np.array([1.6, 0.2, 0.0, 0.02])
    d = c.step(s, 1.0)
    w, idx, _ = c._slices(s)
    top = s[0] + w @ c._dz_min[idx]
    assert d.status is Status.OK and np.any(top < 1.0) and top[d.index] >= 1.0
    ch = depth_tables[0].channels["depth"]
    # far outside: nose hard up at 1 m depth: every path breaks the band -> the least violating
    d = c.step(np.array([1.0, 0.35, 0.0, 0.1]), 1.0)
    assert d.status is Status.ALL_BLOCKED and "least violating" in d.message and d.index >= 0
    assert ch.control_lower[0] <= d.controls[0][0] <= ch.control_upper[0]


def test_closed_loop_depth_change_holds_the_band_and_the_limits(depth_tables):
    """A 6 m dive then a 6 m climb on the depth plant alone at cruise speed: every sample
    inside the pitch and stern limits and the depth band; each target reached within 0.5 m
    and held there."""
    from asmpc.config import DepthMissionConfig
    from asmpc.online.depth import DepthController
    from asmpc.sim.depth_loop import DepthLoop
    t, _, _ = depth_tables
    loop = DepthLoop(DepthController(t), DepthMissionConfig((10.0, 0.0, 0.0, 0.0), 0.5), [16.0, 10.0])
    loop.begin()
    times = [0.0]
    for k in (0, 1):
        for _ in range(int(60 / 0.05)):
            loop.advance(0.05, k, 1.5)
            times.append(loop.t)
    s = loop.summary(times)
    assert [g["target_m"] for g in s["targets"]] == [16.0, 10.0]
    assert s["held"], s
    assert all(g["settle_s"] < 40.0 and g["final_error_m"] < 0.2 for g in s["targets"]), s["targets"]
    assert s["pitch_limit_exceeded_samples"] == 0 and s["max_abs_pitch_rad"] <= s["pitch_max_rad"]
    assert s["stern_limit_exceeded_samples"] == 0 and s["outside_depth_band_samples"] == 0
    # (a loaded host may preempt a step past its budget: that keeps the decision, and is no fallback)
    assert s["statuses"].get("ok", 0) + s["statuses"].get("budget_exceeded", 0) == s["steps"]


# ---------------------------------------------------------------- the mission, end to end
SCENARIO = """[mission]
start = [0.0, 0.0, 0.0, 1.5, 0.0]
time_limit_s = 120.0
sim_dt_s = 0.05
position_tolerance_m = 3.0
[[mission.waypoints]]
x = 60.0
y = 0.0
depth_m = 12.0
[depth]
start = [6.0, 0.0, 0.0, 0.0]
"""


def _cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "asmpc.cli", *map(str, args)], capture_output=True, text=True)


def test_asmpc_run_flies_the_depth_channel_coupled_to_the_plant(depth_tables, tmp_path):
    t, _, d = depth_tables
    s = tmp_path / "s.toml"
    s.write_text(SCENARIO)
    log = tmp_path / "run.csv"
    r = _cli("run", d / "v.toml", "--scenario", s, "--tables", d / "t.h5", "--json", "--log", log)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    dep = out["depth"]
    assert out["reached"] and dep["targets"][0]["target_m"] == 12.0 and dep["held"]
    assert dep["pitch_limit_exceeded_samples"] == 0 and dep["outside_depth_band_samples"] == 0
    import csv
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    assert {"z", "theta", "w", "q", "stern", "stern_cmd", "depth_target", "x", "u"} <= set(rows[0])
    # the coupling: the vehicle is pitched while it dives, and its horizontal speed is u cos θ
    th = np.array([float(x["theta"]) for x in rows])
    assert np.abs(th).max() > 0.1
    i = int(np.argmax(np.abs(th)))
    dt = float(rows[i + 1]["t"]) - float(rows[i]["t"])
    vx = (float(rows[i + 1]["x"]) - float(rows[i]["x"])) / dt
    u = float(rows[i]["u"])
    assert vx < u * math.cos(0.5 * abs(th[i])) and vx == pytest.approx(u * math.cos(th[i]), rel=0.02)


def test_asmpc_run_refuses_depth_missions_it_cannot_fly(depth_tables, small_build, small_config_text, tmp_path):
    _, _, d = depth_tables
    s = tmp_path / "s.toml"
    s.write_text(SCENARIO.replace("depth_m = 12.0", "depth_m = 80.0"))
    r = _cli("run", d / "v.toml", "--scenario", s, "--tables", d / "t.h5")
    assert r.returncode == 2 and "waypoints[0].depth_m = 80" in r.stderr and "Traceback" not in r.stderr
    s.write_text(SCENARIO.replace("start = [6.0, 0.0, 0.0, 0.0]", "start = [0.2, 0.0, 0.0, 0.0]"))
    r = _cli("run", d / "v.toml", "--scenario", s, "--tables", d / "t.h5")
    assert r.returncode == 2 and "depth.start z = 0.2" in r.stderr
    s.write_text(SCENARIO.replace("start = [6.0, 0.0, 0.0, 0.0]", "start = [6.0, 0.0, 1000000.0, 0.0]"))
    r = _cli("run", d / "v.toml", "--scenario", s, "--tables", d / "t.h5")
    assert r.returncode == 2 and "depth.start w = 1e+06" in r.stderr
    s.write_text(SCENARIO.replace("sim_dt_s = 0.05", "sim_dt_s = 1.4"))
    r = _cli("run", d / "v.toml", "--scenario", s, "--tables", d / "t.h5")
    assert r.returncode == 2 and "mission.sim_dt_s = 1.4" in r.stderr
    # tables without a depth channel
    u = tmp_path / "u.toml"
    u.write_text(small_config_text)
    s.write_text("[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [5.0, 0.0, 0.0]\nposition_tolerance_m = 0.5\n"
                 "heading_tolerance_rad = 3.0\ntime_limit_s = 30.0\n[depth]\nstart = [6.0, 0.0, 0.0, 0.0]\n")
    r = _cli("run", u, "--scenario", s, "--tables", small_build.path)
    assert r.returncode == 2 and "no depth channel" in r.stderr and "Traceback" not in r.stderr


def test_the_depth_step_pulls_in_no_heavy_module(depth_tables):
    import subprocess
    import sys
    _, _, d = depth_tables
    code = ("import sys; from asmpc.online import load_tables, DepthController; "
            f"c = DepthController(load_tables({str(d / 't.h5')!r})); r = c.step([5.0, 0.0, 0.0, 0.0], 8.0); "
            "print(r.status.value in ('ok', 'budget_exceeded'), sorted({m.split('.')[0] for m in sys.modules} & "
            "{'jax', 'jaxlib', 'scipy', 'osqp', 'click', 'matplotlib', 'tqdm'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True []", out


def test_the_fallback_prediction_starts_from_the_middle_slice(depth_tables):
    """The fallback (rudder centred) is predicted from the middle of the velocity grid, r0 = 0: it
    stays straight (slice 0 started at r0 = -0.6 rad/s and predicted a turn)."""
    t, _, _ = depth_tables
    assert t.fallback_point[4] == 0.0 and abs(t.fallback_point[1]) < 1e-12 and t.fallback_point[0] > 0
    from asmpc.offline.cloud import middle_slice
    assert t.attrs["/runtime"]["fallback_slice"] == middle_slice(t.cloud.slice_points)


def test_a_campaign_run_that_breaks_a_depth_limit_fails():
    from types import SimpleNamespace

    from asmpc.campaign.runner import _depth_fields, _failed
    res = SimpleNamespace(depth={"outside_depth_band_samples": 329, "pitch_limit_exceeded_samples": 0, "held": False})
    f = _depth_fields(res)
    assert f == {"depth_limit_samples": 329, "depth_held": False}
    assert _failed({"reached": True, "collisions": 0, **f})
    assert not _failed({"reached": True, "collisions": 0, **_depth_fields(SimpleNamespace(depth=None))})
