"""RAS-MPC (issue 10): the drift observer, target entry under a current, the intermediate
clouds A(jΔ/N) and the corrections through A_f ∩ A_b, γ "auto", and bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES


# ---------------------------------------------------------------- the drift observer
def test_observer_is_dead_beat_on_a_constant_current_with_gain_one():
    from asmpc.online.observer import DriftObserver
    obs = DriftObserver(gain=1.0)
    c = (0.21, -0.13)
    # the prediction ignored the current: the position is off by c h after a hold of h
    obs.expect(1.0, 2.0, 0.5, 2.0)
    obs.update(1.0 + c[0] * 0.5, 2.0 + c[1] * 0.5)
    assert obs.current() == pytest.approx(c, abs=1e-12)
    # the next prediction uses it: no error, the estimate stays
    obs.expect(3.0, 4.0, 0.5, 2.0)
    obs.update(3.0, 4.0)
    assert obs.current() == pytest.approx(c, abs=1e-12)
    # added to the caller's estimate
    assert obs.current((0.1, 0.1)) == pytest.approx((c[0] + 0.1, c[1] + 0.1), abs=1e-12)


def test_observer_converges_geometrically_and_caps():
    from asmpc.online.observer import DriftObserver
    g, c, h = 0.3, 0.25, 0.5
    obs = DriftObserver(gain=g, max_mps=5.0)
    for k in range(1, 30):
        r = obs.current()[0]
        obs.expect(0.0 + r * h, 0.0, h, 2.0)          # the plant drifts c h, the plan r h
        obs.update(c * h, 0.0)
        assert obs.current()[0] == pytest.approx(c * (1 - (1 - g) ** k), rel=1e-12)
    fast = DriftObserver(gain=1.0, max_mps=1.0)
    for _ in range(3):                       # 0.9 m/s residual each time: the sum is capped
        r = fast.current()[0]
        fast.expect(r, 0.0, 1.0, 1.0)
        fast.update(r + 0.9, 0.0)
    assert math.hypot(*fast.current()) <= 1.0 and fast.rejected == 0
    fast.expect(0.0, 0.0, 1.0, 1.0)
    fast.update(30.0, 40.0)                  # 50 m/s: a jump, not a current
    assert fast.rejected == 1 and math.hypot(*fast.current()) <= 1.0


def test_observer_discard_and_bad_values():
    from asmpc.online.observer import DriftObserver
    obs = DriftObserver()
    obs.expect(0.0, 0.0, 1.0, 2.0)
    obs.discard()
    obs.update(5.0, 5.0)                     # nothing expected: no update
    assert obs.current() == (0.0, 0.0) and obs.updates == 0
    obs.expect(0.0, 0.0, 1.0, 2.0)
    obs.update(math.nan, 0.0)                # a NaN measurement is ignored
    assert obs.current() == (0.0, 0.0)
    with pytest.raises(ValueError):
        DriftObserver(gain=0.0)
    with pytest.raises(ValueError):
        DriftObserver(window=0)


def test_gamma_estimate_is_the_p90_of_off_plan_distances_with_deadband_and_cap():
    from asmpc.online.observer import DriftObserver
    obs = DriftObserver(gain=1e-9, window=10, gamma_cap_m=0.7, deadband_m=0.05)
    assert obs.gamma_m() == 0.0
    for e in (0.01, 0.02, 0.03):             # per hold of 1 s, Δ = 2 s: off-plan 2e per Δ
        obs.expect(0.0, 0.0, 1.0, 2.0)
        obs.update(e, 0.0)
    assert obs.gamma_m() == 0.06             # nearest-rank p90 of (0.02, 0.04, 0.06)
    obs2 = DriftObserver(gain=1e-9, deadband_m=0.05)
    obs2.expect(0.0, 0.0, 1.0, 2.0)
    obs2.update(0.02, 0.0)                   # 0.04 m per Δ: inside the deadband
    assert obs2.gamma_m() == 0.0
    for _ in range(12):
        obs.expect(0.0, 0.0, 1.0, 2.0)
        obs.update(1.0, 0.0)
    assert obs.gamma_m() == 0.7              # capped; the window forgot the small ones


# ---------------------------------------------------------------- target entry under a current
def test_entry_under_drift_matches_brute_force(small_tables):
    from asmpc.online import Controller
    ctl = Controller(small_tables, budget_us=1e7)
    ent = ctl._entry
    rng = np.random.default_rng(3)
    px1, py1 = ent._pxf.reshape(ent._S1, ent.N), ent._pyf.reshape(ent._S1, ent.N)
    th1 = ent._thf.reshape(ent._S1, ent.N)
    t = (np.arange(ent._S1) + 1)[:, None] * ent.sample_s
    found = 0
    for _ in range(60):
        w = rng.uniform(-0.6, 0.6, 2)
        k0, i0 = rng.integers(ent._S1), rng.integers(ent.N)
        bx = px1[k0, i0] + w[0] * t[k0, 0] + rng.uniform(-0.1, 0.1)
        by = py1[k0, i0] + w[1] * t[k0, 0] + rng.uniform(-0.1, 0.1)
        phi = -th1[k0, i0] + rng.uniform(-0.1, 0.1)
        paths, ks, _ = ent.entries(bx, by, phi, (w[0], w[1]))
        inside = ((px1 + w[0] * t - bx) ** 2 + (py1 + w[1] * t - by) ** 2 <= ent.tol_p ** 2) & \
                 (np.abs(np.remainder(th1 + phi + math.pi, 2 * math.pi) - math.pi) <= ent.tol_h)
        want = {i: int(np.flatnonzero(inside[:, i])[0]) + 1 for i in range(ent.N) if inside[:, i].any()}
        assert dict(zip(paths.tolist(), ks.tolist())) == want
        found += len(want)
    assert found > 60


def test_entry_is_scored_under_a_current(small_tables):
    """Near the target, a step told the current finishes inside the horizon (it used to
    skip entry scoring under a current and fly past)."""
    from asmpc.online import Controller
    ctl = Controller(small_tables, budget_us=1e7)
    hits = 0
    for x in np.linspace(-1.6, -0.6, 6):
        d = ctl.step((x, 0.2, 0.0), (0.0, 0.0, 0.0), current=(0.0, -0.1))
        hits += "enters the target" in d.message
    assert hits >= 1


# ---------------------------------------------------------------- intermediate clouds
@pytest.fixture(scope="module")
def inter_tables(small_config_text, tmp_path_factory):
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import load_tables
    d = tmp_path_factory.mktemp("inter")
    (d / "i.toml").write_text(small_config_text.replace("[cloud]\n", "[cloud]\nmargins = true\nintermediate = 2\n", 1))
    return load_tables(build_tables(load_vehicle_config(d / "i.toml"), d / "i.h5").path)


def test_intermediate_cloud_is_the_distinct_prefixes_at_half_delta(inter_tables):
    tb = inter_tables
    main, half = tb.clouds["main"], tb.clouds["main_t1of2"]
    S = main.paths.shape[2]
    k = (S - 1) // 2
    assert half.time_s == pytest.approx(tb.delta_s / 2) and half.controls.shape[1] == k
    # every Δ-cloud path passes through a point of A(Δ/2) at Δ/2, and the prefixes are distinct
    mid = main.paths[0, :, k, :]
    d = np.linalg.norm(mid[:, None, :] - half.points[0][None, :, :], axis=2).min(axis=1)
    assert d.max() < 1e-12
    flat = half.controls.reshape(len(half.controls), -1)
    assert len(np.unique(flat, axis=0)) == len(flat)
    assert half.margin.shape == half.points.shape[:2] and np.all(half.margin >= 0)
    # the path of a prefix is the Δ path's head
    assert np.allclose(half.paths[0, :, -1, :], half.points[0])


def test_intermediate_config_checks(small_config_text, tmp_path):
    from asmpc.config import ConfigError, load_vehicle_config
    p = tmp_path / "bad.toml"
    p.write_text(small_config_text.replace("[cloud]\n", "[cloud]\nmargins = true\nintermediate = 7\n", 1))
    with pytest.raises(ConfigError, match="cloud.intermediate.*divisor"):
        load_vehicle_config(p)
    p.write_text(small_config_text.replace("[cloud]\n", "[cloud]\nintermediate = 2\n", 1))
    with pytest.raises(ConfigError, match="cloud.intermediate.*margins"):
        load_vehicle_config(p)


def test_correction_through_intermediate_sets_reaches_a_cloud_point(inter_tables):
    """z* = the end of a stored Δ path from x: the correction at t = 0 with Δ left picks a
    first half from which z* is in the stored A(Δ/2) (distance ~0), and the last correction
    at Δ/2 lands on z* within the merge cell."""
    from asmpc.numerics.integrate import rk4_step
    from asmpc.models import make_model
    from asmpc.online import Controller
    tb = inter_tables
    ctl = Controller(tb, budget_us=1e7, mode="ras", n_gamma=2)
    assert ctl._inter is not None
    model = make_model(tb.model_name, tb.model_parameters)
    f = lambda z, u, xp: model.f(z, u, None, xp)          # noqa: E731
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)])
        i = int(rng.integers(tb.cloud.points.shape[1]))
        z = ctl._world(x, tb.cloud.points[0, i])
        d = ctl.correct(tuple(x), z, tb.delta_s)
        assert d.status.value == "ok" and "A_f ∩ A_b" in d.message
        assert float(d.message.split("z* ")[1].split(" ")[0]) < 0.2
        y = x.copy()
        for u in d.controls:
            for _ in range(4):
                y = rk4_step(f, y, np.asarray(u), d.segment_s / 4, np)
        assert np.allclose(y, d.predicted_state, atol=1e-6)
        d2 = ctl.correct(tuple(y), z, tb.delta_s / 2)
        assert d2.status.value == "ok"
        end = d2.predicted_state
        miss = math.hypot(end[0] - z[0], end[1] - z[1])
        assert miss < 0.35                                     # within ~the ε-net's cells


# ---------------------------------------------------------------- modes and bad input
def test_auto_gamma_needs_margins_and_the_observer(small_tables, inter_tables):
    from asmpc.online import Controller
    with pytest.raises(ValueError, match="needs cloud margins"):
        Controller(small_tables, mode="ras", gamma_m="auto", n_gamma=2)
    with pytest.raises(ValueError, match="observe_current"):
        Controller(inter_tables, mode="ras", gamma_m="auto", n_gamma=2, observe_current=False)
    with pytest.raises(ValueError, match="gamma_m must be"):
        Controller(inter_tables, mode="ras", gamma_m="big", n_gamma=2)
    with pytest.raises(ValueError, match="n_gamma"):
        Controller(inter_tables, mode="ras", n_gamma=0)
    ctl = Controller(inter_tables, mode="ras", gamma_m="auto", n_gamma=2)
    assert ctl.observer.gamma_cap_m <= ctl.max_margin_m


def test_current_faster_than_the_vehicle_is_not_reached_and_never_crashes(small_tables):
    from asmpc.config import CurrentConfig, load_scenario_config
    from asmpc.models import make_model
    from asmpc.models.base import QuadraticRunningCost
    from asmpc.online import Controller
    from asmpc.sim import run_mission
    tb = small_tables
    sc = load_scenario_config(EXAMPLES / "thesis_5_6_2.toml")
    # 1.5 m/s against the target: the unicycle's top speed is 1 m/s
    sc = dataclasses.replace(sc, target=(5.0, 0.0, 0.0), time_limit_s=20.0,
                             current=CurrentConfig(kind="constant", speed_mps=1.5, direction_rad=math.pi,
                                                   estimate="none"))
    model = make_model(tb.model_name, tb.model_parameters)
    cost = QuadraticRunningCost(1.0, (0.0,) * 3, (0.1, 0.0))
    for kw in ({}, {"mode": "ras", "n_gamma": 2}):
        res = run_mission(Controller(tb, budget_us=1e7, **kw), model, cost, sc)
        assert not res.reached and res.steps > 0
        assert "internal_error" not in res.statuses
        assert res.to_json_dict()["mode"] == kw.get("mode", "as")


def test_controller_reuse_forgets_the_last_mission(inter_tables):
    from asmpc.online import Controller
    ctl = Controller(inter_tables, mode="ras", n_gamma=2)
    ctl.observer.expect(0.0, 0.0, 1.0, 2.0)
    ctl.observer.update(0.3, 0.0)
    assert ctl.observer.current() != (0.0, 0.0)
    ctl.reset()
    assert ctl.observer.current() == (0.0, 0.0) and ctl.last_plan is None
