"""Finite horizon V_T: AS-MPC with V_{T-Δ} takes the T-horizon MPC's first decision."""

import numpy as np
import pytest

from asmpc.config import TargetConfig, load_vehicle_config
from asmpc.models import QuadraticRunningCost, SingleIntegrator
from asmpc.numerics import GridSpec, simplex_interpolate
from asmpc.offline import ValueProblem, build_tables
from asmpc.offline.cloud import build_cloud
from asmpc.offline.horizon import solve_finite_horizon, terminal_quadratic
from asmpc.online import Controller, load_tables
from tests.conftest import edit_toml, without_ras_extras


def test_single_integrator_decisions_equal_brute_force_exactly():
    """Cloud points and DP transitions land on grid nodes, so V_T is exact and AS-MPC's
    decision (cost + V_{T-Δ}) attains the brute-force T-horizon optimum at every start."""
    m = SingleIntegrator(1, 1.0)
    g = GridSpec((-6.0,), (6.0,), (25,), (False,))
    U = np.array([[-1.0], [0.0], [1.0]])
    cost = QuadraticRunningCost(0.0, (0.0,), (0.1,))
    cloud = build_cloud(m, cost, U, segments=2, delta_s=1.0, substeps_per_segment=4, merge_resolution=(0.0,))
    p = ValueProblem(m, g, U, cost, dt_s=0.5, substeps=4, target=TargetConfig("none"), v_max=1e6)
    fh = solve_finite_horizon(p, terminal_quadratic(g, (1.0,)), horizon_s=3.0, delta_s=1.0)
    assert fh.V.shape == (4, 25) and np.allclose(fh.times_s, [0, 1, 2, 3])
    d, c = cloud.points[:, 0], cloud.cost
    for x0 in np.arange(-2.5, 2.51, 0.5):
        # brute force over three cloud points in a row
        x3 = x0 + d[:, None, None] + d[None, :, None] + d[None, None, :]
        J = c[:, None, None] + c[None, :, None] + c[None, None, :] + 0.5 * x3 ** 2
        bf_first = J.min(axis=(1, 2))
        as_first = c + simplex_interpolate(fh.V[2], g, (x0 + d)[:, None])
        i = int(np.argmin(as_first))
        assert bf_first[i] == pytest.approx(bf_first.min(), abs=1e-12)
        np.testing.assert_allclose(as_first, bf_first, atol=1e-12)
        assert simplex_interpolate(fh.V[3], g, np.array([[x0]]))[0] == pytest.approx(bf_first.min(), abs=1e-12)


@pytest.fixture(scope="module")
def vt_tables(default_config_text, tmp_path_factory):
    text = edit_toml(without_ras_extras(default_config_text), levels="[3, 2]", segments="2", points="[41, 41, 32]", dt_s="1.0",
                     merge_resolution="[0.0, 0.0, 0.0]", substeps="8", reference_levels="[5, 3]")
    text = text.replace("time = 1.0\ncontrol = [0.1, 0.0]", "time = 0.0\ncontrol = [0.1, 0.1]\nterminal = [1.0, 1.0, 0.5]")
    text = text.replace('kind = "pose"\nposition_tolerance_m = 0.25\nheading_tolerance_rad = 0.2', 'kind = "none"')
    text = text.replace("lower = [-12.0, -12.0,", "lower = [-8.0, -8.0,").replace("upper = [12.0, 12.0,", "upper = [8.0, 8.0,")
    text = text.replace("tolerance = 1e-6", "tolerance = 1e-6\nhorizon_s = 4.0")
    cfg = load_vehicle_config("vt.toml", text=text)
    out = tmp_path_factory.mktemp("vt") / "vt.h5"
    build_tables(cfg, out)
    return load_tables(out)


def _compose(s, d):
    c, sn = np.cos(s[..., 2]), np.sin(s[..., 2])
    return np.stack([s[..., 0] + c * d[..., 0] - sn * d[..., 1], s[..., 1] + sn * d[..., 0] + c * d[..., 1],
                     s[..., 2] + d[..., 2]], axis=-1)


def test_unicycle_as_mpc_with_v_t_takes_the_brute_force_first_decision(vt_tables):
    """T = 2Δ. Brute force: every pair of cloud points, cost + ½ eᵀWe at the end. AS-MPC:
    the runtime stepping on V_{T-Δ}. They agree unless the two best first decisions are
    closer than the table's interpolation error (then the chosen one is within 5% of J*)."""
    t = vt_tables
    assert t.value_kind == "finite_horizon" and list(t.times_s) == [0.0, 2.0, 4.0]
    np.testing.assert_array_equal(t.V, t.V_T[1])
    ctl = Controller(t, budget_us=1e7)
    P, C = t.cloud_points, t.cloud_cost

    def g(e):
        th = (e[..., 2] + np.pi) % (2 * np.pi) - np.pi
        return 0.5 * (e[..., 0] ** 2 + e[..., 1] ** 2 + 0.5 * th ** 2)
    rng = np.random.default_rng(0)
    agree, n = 0, 40
    for _ in range(n):
        s = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)])
        Z = _compose(s[None], P)
        J = C + (C[None, :] + g(_compose(Z[:, None, :], P[None, :, :]))).min(axis=1)
        d = ctl.step(s, np.zeros(3))
        assert d.status.value == "ok"
        agree += d.index == int(np.argmin(J))
        assert J[d.index] - J.min() <= 0.05 * J.min() + 1e-9
    assert agree >= 0.85 * n, agree
    # V_T at the start is the brute-force optimum up to the grid error
    assert ctl.value((1.0, -1.0, 0.5), (0, 0, 0), time_to_go_s=0.0) == pytest.approx(g(np.array([1.0, -1.0, 0.5])),
                                                                                     rel=0.05)


def test_finite_horizon_config_errors(default_config_text):
    from asmpc.config import ConfigError
    with pytest.raises(ConfigError, match=r"value\.horizon_s = 3\.0: expected a multiple of horizon\.delta_s"):
        load_vehicle_config("v.toml", text=default_config_text.replace("tolerance = 1e-6", "tolerance = 1e-6\nhorizon_s = 3.0"))
    with pytest.raises(ConfigError, match=r"value\.dt_s = 0\.3: expected a divisor"):
        load_vehicle_config("v.toml", text=edit_toml(default_config_text, dt_s="0.3").replace(
            "tolerance = 1e-6", "tolerance = 1e-6\nhorizon_s = 4.0"))


def test_values_on_v_t_tables_is_value_at_the_full_horizon(vt_tables):
    ctl = Controller(vt_tables, budget_us=1e7)
    rng = np.random.default_rng(2)
    S = np.column_stack([rng.uniform(-9, 9, 60), rng.uniform(-9, 9, 60), rng.uniform(-4, 4, 60)])
    one = np.array([ctl.value(s, (0.5, -0.5, 0.3)) for s in S])
    many = ctl.values(S, (0.5, -0.5, 0.3))
    assert np.array_equal(np.isnan(one), np.isnan(many)) and np.isfinite(one).sum() > 10
    np.testing.assert_array_equal(one[np.isfinite(one)], many[np.isfinite(many)])
