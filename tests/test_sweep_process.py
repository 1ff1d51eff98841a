"""Issue 11's budget: sweeps processed off the control loop (asmpc/onboard/sweeps.py).

The control side's manager never sweeps: it adopts the sensor side's snapshots. Whole missions
flown that way ([sensor] sweeps = "process") must be the missions flown with one manager; the
child process must give the snapshots of a local manager, report a sweep that raises without
raising, and stop cleanly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES


def _sweeps(n=12):
    """A vehicle flying past two circles, and the sensor's sweeps of them."""
    from asmpc.sim.range_sensor import RangeSensor, RangeSensorConfig
    sensor = RangeSensor(RangeSensorConfig(aperture_deg=45.0, sweep_period_s=0.5, max_range_m=8.0, rays=91,
                                           noise_std_m=0.02, dropout_p=0.05, seed=3))
    circles = np.array([[5.0, -0.8, 0.7], [5.5, 1.6, 0.6]])
    out = []
    for k in range(n):
        t = 0.5 * k
        pose = (0.45 * k, 0.05 * math.sin(k), 0.02 * k)
        out.append((sensor.sweep(pose, circles, t), pose, t))
    return out


def _config():
    from asmpc.online.obstacle_manager import ManagerConfig
    return ManagerConfig(T_rd_s=0.5, delta_s=2.0, safety_distance_m=0.3, margin_m=0.5, pad_m=0.26,
                         aperture_rad=math.radians(45.0), rays=91, max_range_m=8.0)


def _assert_same(a, b, where="snapshot"):
    """Deep equality of snapshot values: dicts, sequences, sets, arrays, floats (NaN = NaN),
    and objects by their attributes."""
    if isinstance(a, dict) or isinstance(b, dict):
        assert isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)
    elif isinstance(a, (set, frozenset)):
        assert a == b, where
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{k}]")
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        assert math.isnan(b), where
    elif hasattr(a, "__dict__") or hasattr(a, "__slots__"):
        assert type(a) is type(b), where
        _assert_same(vars(a) if hasattr(a, "__dict__") else {k: getattr(a, k) for k in a.__slots__},
                     vars(b) if hasattr(b, "__dict__") else {k: getattr(b, k) for k in b.__slots__}, where)
    else:
        assert a == b, (where, a, b)


def test_the_child_process_gives_the_snapshots_of_a_local_manager():
    from asmpc.online.obstacle_manager import ObstacleManager
    from asmpc.onboard.sweeps import SensorSide, SweepProcess, adopt
    cfg = _config()
    local, mirror = ObstacleManager(cfg), ObstacleManager(cfg)
    watch = SensorSide(cfg)                                # what a sweep writes, in this process
    with SweepProcess(cfg) as proc:
        for returns, pose, t in _sweeps():
            local.sweep(returns, pose, t)
            expected = watch.sweep(returns, pose, t)
            assert proc.submit(returns, pose, t)
            snap = proc.latest(timeout_s=30.0)
            assert snap is not None and proc.last_t == t
            adopt(mirror, snap)
            # everything a sweep writes, the same (sensor-only map and memory aside)
            _assert_same(snap, expected)                        # the child's snapshot: this process's
            _assert_same({k: getattr(mirror, k) for k in expected}, {k: getattr(local, k) for k in expected})
            assert mirror.circles == local.circles
            assert [p.tolist() for p in mirror.polylines] == [p.tolist() for p in local.polylines]
            assert [c.point for c in mirror.candidates] == [c.point for c in local.candidates]
            place = "read_contour" if t >= 1.5 else "no_obstacle_in_range"
            assert mirror.context(t, place, pose[:2], (10.0, 0.0)) == local.context(t, place, pose[:2], (10.0, 0.0))
            assert mirror.crossover_target(pose, (10.0, 0.0), lambda p: math.hypot(10 - p[0], p[1]), 1.0, t) == \
                local.crossover_target(pose, (10.0, 0.0), lambda p: math.hypot(10 - p[0], p[1]), 1.0, t)
        assert proc.errors == [] and len(proc.sweep_us) == 12 and proc.age_s() < 60.0
        assert proc.latest() is None                       # nothing new: None, no wait
    assert not proc.alive


def test_a_sweep_that_raises_in_the_child_is_reported_and_the_child_goes_on():
    from asmpc.onboard.sweeps import SweepProcess
    sweeps = _sweeps(3)
    with SweepProcess(_config()) as proc:
        assert proc.submit(["not a return"], (0.0, 0.0, 0.0), 0.0)
        assert proc.latest(timeout_s=30.0) is None         # the error, no snapshot
        assert len(proc.errors) == 1 and proc.errors[0][0] == 0.0 and "Error" in proc.errors[0][1]
        assert proc.age_s() == math.inf
        returns, pose, t = sweeps[1]
        assert proc.submit(returns, pose, t)
        assert proc.latest(timeout_s=30.0) is not None     # still serving
        assert proc.alive
    assert not proc.alive
    assert proc.submit(*sweeps[2]) is False                # gone: refused, not raised
    assert proc.latest() is None


@pytest.mark.parametrize("name", ["fig6_10_a", "no_passage"])
def test_sensor_sweeps_process_flies_the_same_mission_and_reports_its_times(default_build, default_config, name):
    """[sensor] sweeps = "process": the sweeps in a child interpreter, this side only adopting
    their snapshots (pickled across the process boundary) is the same mission as inline, sample
    for sample (fig6_10_a: a gap and a crossover; no_passage: the abort); the adoption timed."""
    import dataclasses
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    tables = load_tables(default_build.path)
    sc = load_scenario_config(EXAMPLES / f"{name}.toml")
    one = run_mission(Controller(tables, budget_us=1e7), default_config.model, default_config.cost, sc)
    sc2 = dataclasses.replace(sc, sensor={**sc.sensor, "sweeps": "process"})
    two = run_mission(Controller(tables, budget_us=1e7), default_config.model, default_config.cost, sc2)
    j1, j2 = one.to_json_dict(), two.to_json_dict()
    assert j1["transitions"] == j2["transitions"] and j1["final_mode"] == j2["final_mode"]
    assert j1["final_mode"] == ("mission_aborted" if name == "no_passage" else "destination_reached")
    assert one.hybrid["crossovers"] == two.hybrid["crossovers"]
    for k in one.log:
        np.testing.assert_array_equal(np.asarray(one.log[k]), np.asarray(two.log[k]), err_msg=k)
    h = two.hybrid
    assert h["sweep_processing"] == "process" and h["sweep_errors"] == []
    assert len(h["sweeps"]) == len(one.hybrid["sweeps"]) > 0          # the sweep poses, as inline
    assert len(h["_adopt_us"]) == len(h["_sweep_us"]) == len(one.hybrid["_sweep_us"]) > 0
    # a sweep's result is adopted and its contours prepared when it arrives, not in a decision
    assert h["_pre_step_us"] == h["_decision_hybrid_us"]
    assert len(h["_arrival_us"]) == len(h["_adopt_us"]) and all(
        ar >= ad for ar, ad in zip(h["_arrival_us"], h["_adopt_us"]))
    assert one.hybrid["sweep_processing"] == "inline" and one.hybrid["_adopt_us"] == []


def test_sensor_sweeps_must_be_inline_or_process(tmp_path):
    from asmpc.config import ConfigError, load_scenario_config
    text = (EXAMPLES / "fig6_12_e.toml").read_text().replace("[sensor]", '[sensor]\nsweeps = "thread"', 1)
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ConfigError, match="sweeps"):
        load_scenario_config(tmp_path / "s.toml")
    assert load_scenario_config(EXAMPLES / "fig6_12_e.toml").sensor["sweeps"] == "inline"


def test_the_crossover_choice_with_batched_values_is_the_same_choice():
    """crossover_target(costs=): the new candidates' V in one call (Controller.values), the same
    point as one cost() call per candidate; a costs() that raises falls back to cost()."""
    from asmpc.online.obstacle_manager import ObstacleManager
    cfg = _config()
    a, b, c = ObstacleManager(cfg), ObstacleManager(cfg), ObstacleManager(cfg)
    V = lambda p: math.hypot(10.0 - p[0], 0.3 - p[1]) * (1.0 + 0.1 * p[1])
    calls = []

    def costs(points):
        calls.append(len(points))
        return [V(p) for p in points]

    def broken(points):
        raise RuntimeError("no table")
    chosen = 0
    for returns, pose, t in _sweeps():
        for m in (a, b, c):
            m.sweep(returns, pose, t)
            m.context(t, "update_contour" if t >= 2.0 else "no_obstacle_in_range", pose[:2], (10.0, 0.3))
        pa = a.crossover_target(pose, (10.0, 0.3), V, 1.0, t)
        pb = b.crossover_target(pose, (10.0, 0.3), V, 1.0, t, costs=costs)
        pc = c.crossover_target(pose, (10.0, 0.3), V, 1.0, t, costs=broken)
        assert pa == pb == pc
        chosen += pa is not None
    assert chosen > 0 and calls and max(calls) > 1          # several candidates weighed in one call


def test_adopt_prepares_the_snapshot_contours_on_the_controllers(small_tables):
    """adopt(manager, snap, prepare=[controller]): the snapshot's attributes set on the manager,
    its polylines' shapes kept by each controller (the next step does not compute them)."""
    from types import SimpleNamespace
    from asmpc.online import Controller
    from asmpc.onboard.sweeps import adopt
    wall = np.array([(3.0, y) for y in np.linspace(-2.0, 2.0, 9)])
    m = SimpleNamespace(polylines=[], circles=[])
    a, b = Controller(small_tables), Controller(small_tables)
    adopt(m, {"polylines": [wall], "circles": [(1.0, 1.0, 0.5)]}, prepare=[a, b])
    assert m.circles == [(1.0, 1.0, 0.5)] and len(m.polylines) == 1
    assert len(a._contours) == len(b._contours) == 1
    adopt(m, {"polylines": []}, prepare=[a])                # nothing to prepare: nothing added
    assert len(a._contours) == 1


def test_prime_values_caches_what_the_crossover_choice_would_compute():
    """ObstacleManager.prime_values (V at a sweep's new candidates, when it arrives): the cache
    then holds exactly the values crossover_target's own batch call would have stored, only for
    candidates not banned nor cached, and a failing cost function leaves the cache alone."""
    from types import SimpleNamespace
    from asmpc.online.obstacle_manager import ManagerConfig, ObstacleManager
    m = ObstacleManager(ManagerConfig(T_rd_s=5.0, delta_s=1.0, safety_distance_m=0.3))
    m.candidates = [SimpleNamespace(point=(3.0, 1.0)), SimpleNamespace(point=(3.0, -1.0)),
                    SimpleNamespace(point=(9.0, 9.0))]
    m.given_up = [(0.0, 9.0, 9.0, "left")]                 # the third is banned
    calls = []

    def costs(points):
        calls.append(list(points))
        return [10.0 + p[0] + 2 * p[1] for p in points]
    assert m.prime_values(10.0, 0.0, costs) == 2
    assert m._v_cache == {(3.0, 1.0, 10.0, 0.0): 15.0, (3.0, -1.0, 10.0, 0.0): 11.0}
    assert m.prime_values(10.0, 0.0, costs) == 0 and len(calls) == 1      # cached: no second call

    def broken(points):
        raise RuntimeError("no V")
    assert m.prime_values(0.0, 10.0, broken) == 0 and len(m._v_cache) == 2


def test_values_are_primed_on_arrival_only_for_pose_only_tables(small_tables):
    from asmpc.online import Controller
    from asmpc.sim.hybrid import HybridRun
    ctl = Controller(small_tables)
    assert ctl.pose_only_value is True
    run = HybridRun({"aperture_deg": 45.0, "sweep_period_s": 5.0, "max_range_m": 8.0}, delta_s=1.0,
                    margin_m=0.5, time_limit_s=60.0, default_controller=ctl)
    assert run._prime_values is True
    not_pose = HybridRun({"aperture_deg": 45.0, "sweep_period_s": 5.0, "max_range_m": 8.0}, delta_s=1.0,
                         margin_m=0.5, time_limit_s=60.0,
                         default_controller=type("C", (), {"pose_only_value": False})())
    assert not_pose._prime_values is False
