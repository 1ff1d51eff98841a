"""Backward attainable sets (time-to-reach tables) against brute force."""

import numpy as np
import pytest

from asmpc.config import load_vehicle_config
from asmpc.numerics import rk4_step
from asmpc.numerics.se2 import wrap_angle
from asmpc.offline import build_tables
from asmpc.online import BackwardReach, load_tables
from tests.conftest import edit_toml, without_ras_extras

TOL_P, TOL_H, H, SUB = 0.5, 0.5, 0.4, 4


@pytest.fixture(scope="module")
def bw(default_config_text, tmp_path_factory):
    text = edit_toml(without_ras_extras(default_config_text), levels="[3, 2]", segments="2", points="[61, 61, 32]", reference_levels="[5, 3]")
    text = text.replace("lower = [-12.0, -12.0,", "lower = [-5.0, -5.0,").replace("upper = [12.0, 12.0,", "upper = [5.0, 5.0,")
    text += (f'\n[backward]\nkind = "pose"\nposition_tolerance_m = {TOL_P}\nheading_tolerance_rad = {TOL_H}\n'
             'horizon_s = 2.4\n')
    cfg = load_vehicle_config("bw.toml", text=text)
    out = tmp_path_factory.mktemp("bw") / "bw.h5"
    build_tables(cfg, out)
    return cfg, BackwardReach(load_tables(out))


def _brute_force_time(cfg, z, steps=6):
    """Minimum first-entry time over every Ω_ε sequence switching each DP step (exact in
    discrete time: entry checked at every RK4 substep, no grid).

    Walked as the tree of sequence prefixes: step k integrates each of the |U|^(k+1) distinct
    prefixes once (sequences sharing a prefix share its states and its entry time), not every
    one of the |U|^steps sequences from the start; the leaves are every sequence, each with
    the same states as integrated one sequence at a time."""
    U = cfg.control_set()
    x = np.asarray(z, float)[None, :]
    T = np.full(1, np.inf)
    for k in range(steps):
        x, T = np.repeat(x, len(U), axis=0), np.repeat(T, len(U))       # each prefix, then every control
        u = np.tile(U, (len(x) // len(U), 1))
        for j in range(SUB):
            x = rk4_step(lambda z, uu, xp: cfg.model.f(z, uu, None, xp), x, u, H / SUB, np)
            inside = (np.hypot(x[:, 0], x[:, 1]) <= TOL_P) & (np.abs(wrap_angle(x[:, 2])) <= TOL_H)
            T = np.where(np.isinf(T) & inside, (k * SUB + j + 1) * H / SUB, T)
    return T.min()


def test_membership_matches_brute_force(bw):
    cfg, br = bw
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(60):
        z = np.array([rng.uniform(-1.6, 1.6), rng.uniform(-1.6, 1.6), rng.uniform(-np.pi, np.pi)])
        pairs.append((_brute_force_time(cfg, z), br.time_to_reach(z, (0.0, 0.0, 0.0))))
    bf, dp = np.array(pairs).T
    reached = np.isfinite(bf)
    assert reached.sum() >= 10
    # conservative: the table never claims the set sooner than brute force (to 0.1 s)
    assert np.all(dp[reached] >= bf[reached] - 0.1)
    for t in (1.2, 1.6, 2.0):
        away = np.abs(bf - t) > 0.3
        agree = (bf <= t) == np.array([br.can_reach(z, (0, 0, 0), t) for z in _states(60)])
        assert agree[away].mean() >= 0.95, (t, agree[away].mean())


def _states(n):
    rng = np.random.default_rng(0)
    return [np.array([rng.uniform(-1.6, 1.6), rng.uniform(-1.6, 1.6), rng.uniform(-np.pi, np.pi)]) for _ in range(n)]


def test_query_is_invariant_under_moving_the_set(bw):
    _, br = bw
    z, c = np.array([0.8, -0.4, 0.6]), np.array([0.0, 0.0, 0.0])
    a = 1.1
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    z2 = np.r_[R @ z[:2] + [3.0, 4.0], z[2] + a]
    c2 = np.r_[[3.0, 4.0], a]
    assert br.time_to_reach(z2, c2) == pytest.approx(br.time_to_reach(z, c), abs=1e-9)
    assert br.time_to_reach(c, c) == 0.0 and br.can_reach(c, c, 0.0)


def test_bad_queries_do_not_raise(bw):
    _, br = bw
    assert np.isnan(br.time_to_reach((np.nan, 0, 0), (0, 0, 0)))
    assert np.isnan(br.time_to_reach((1, 2), (0, 0, 0)))
    assert np.isnan(br.time_to_reach((100.0, 0, 0), (0, 0, 0)))
    assert not br.can_reach((100.0, 0, 0), (0, 0, 0), 5.0)
    assert not br.can_reach((0, 0, 0), (0, 0, 0), -1.0)
