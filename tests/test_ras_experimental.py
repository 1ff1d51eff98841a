"""RAS-MPC (issue 10): the γ-shrunk choice and the feasibility-only
corrections inside Δ (Controller(mode="ras"), Controller.correct, the engine's loop)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def margin_tables(small_config_text, tmp_path_factory):
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import load_tables
    d = tmp_path_factory.mktemp("ras")
    (d / "m.toml").write_text(small_config_text.replace("[cloud]\n", "[cloud]\nmargins = true\n", 1))
    return load_tables(build_tables(load_vehicle_config(d / "m.toml"), d / "m.h5").path)


def test_mode_and_gamma_are_checked(margin_tables, small_tables):
    from asmpc.online import Controller
    with pytest.raises(ValueError, match="mode must be"):
        Controller(margin_tables, mode="robust")
    with pytest.raises(ValueError, match="needs cloud margins"):
        Controller(small_tables, mode="ras", gamma_m=0.1, n_gamma=1)
    top = float(margin_tables.cloud.margin.max())
    with pytest.raises(ValueError, match="larger than the largest margin"):
        Controller(margin_tables, mode="ras", gamma_m=top * 1.5 + 0.01, n_gamma=1)


def test_ras_step_keeps_margin_and_corrections_follow_the_plan(margin_tables):
    from asmpc.numerics.integrate import rk4_step
    from asmpc.models import make_model
    from asmpc.online import Controller
    tb = margin_tables
    segs = tb.segments
    ctl = Controller(tb, budget_us=1e7, mode="ras", gamma_m=0.05, n_gamma=segs)
    model = make_model(tb.model_name, tb.model_parameters)
    x = np.array([-4.0, 2.0, 0.3])
    d = ctl.step(tuple(x), (0.0, 0.0, 0.0))
    assert d.status.value == "ok" and d.hold_s == pytest.approx(tb.delta_s / segs)
    i = list(ctl._order_list).index(d.index)
    assert np.asarray(tb.cloud.margin)[0, ctl._order][i] >= 0.05
    plan, remaining = ctl.last_plan, tb.delta_s - d.hold_s
    f = lambda z, u, xp: model.f(z, u, None, xp)          # noqa: E731
    for u in d.controls:                                   # fly the first Δ / n_gamma exactly
        for _ in range(20):
            x = rk4_step(f, x, np.asarray(u), d.segment_s / 20, np)
    c = ctl.correct(tuple(x), plan, remaining)
    assert c.status.value == "ok" and c.hold_s == pytest.approx(tb.delta_s / segs)
    miss = float(re.search(r"ras correction: ([0-9.e+-]+)", c.message).group(1))
    assert miss < 0.5                                       # some cloud path still ends near z*


def test_correct_never_raises(margin_tables):
    from asmpc.online import Controller
    ctl = Controller(margin_tables, budget_us=1e7, mode="ras", gamma_m=0.0, n_gamma=1)
    for s, p, cur in ((None, (0, 0, 0), None), ((0.0, 0.0, 0.0), "x", None), ((0.0, 0.0, 0.0), (1.0, 1.0, 0.0), "n"),
                      ((math.nan, 0.0, 0.0), (1.0, 1.0, 0.0), None), ((0.0, 0.0, 0.0), (1.0, 1.0, 0.0), (99.0, 0.0))):
        d = ctl.correct(s, p, 1.0, current=cur)
        assert d.is_fallback


def test_ras_mission_in_an_unknown_current(margin_tables, tmp_path):
    import dataclasses
    from asmpc.config import CurrentConfig, load_scenario_config
    from asmpc.models import make_model
    from asmpc.models.base import QuadraticRunningCost
    from asmpc.online import Controller
    from asmpc.sim import run_mission
    tb = margin_tables
    sc = load_scenario_config(EXAMPLES / "thesis_5_6_2.toml")
    sc = dataclasses.replace(sc, target=(5.0, 3.0, 0.0), current=CurrentConfig(kind="constant", speed_mps=0.15,
                                                                              direction_rad=1.0, estimate="none"))
    model = make_model(tb.model_name, tb.model_parameters)
    ctl = Controller(tb, budget_us=1e7, mode="ras", gamma_m=0.05, n_gamma=tb.segments)
    res = run_mission(ctl, model, QuadraticRunningCost(1.0, (0.0,) * 3, (0.1, 0.0)), sc)
    assert res.steps > 0 and "internal_error" not in res.statuses
