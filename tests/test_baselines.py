"""asmpc.baselines: the τ model, the condensed QP, OSQP formulations, Kalman filter, metrics,
obstacle half-planes and scenario validation."""

import math

import numpy as np
import pytest
import scipy.linalg

from asmpc.baselines import (FormationMpc, KalmanFilter, OsqpLinearMpc, PlanarTauModel, condensed_qp,
                             control_effort, formation_metric, prediction_matrices, run_cost, tracking_metric)
from asmpc.baselines.experiment import CommsConfig, run_formation
from asmpc.baselines.obstacles import square_halfplane
from asmpc.baselines.scenario import (FormationScenario, Obstacle, ScenarioError, Vehicle, scenario_from_dict)

Q, R, L = 10 * np.eye(2), 0.1 * np.eye(2), 100 * np.eye(2)


@pytest.mark.parametrize("tau,T", [(1.0, 0.1), (0.3, 0.05), (5.0, 1.0)])
def test_discretisation_matches_closed_form(tau, T):
    m = PlanarTauModel(tau)
    Phi, Psi = m.discrete(T)
    Phi_c, Psi_c = m.discrete_closed_form(T)
    np.testing.assert_allclose(Phi, Phi_c, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Psi, Psi_c, rtol=0, atol=1e-13)


def test_prediction_matrices_match_the_recursion():
    Phi, Psi = PlanarTauModel(0.7).discrete(0.1)
    N = 6
    Aa, Bb = prediction_matrices(Phi, Psi, N)
    rng = np.random.default_rng(1)
    x0, U = rng.normal(size=4), rng.normal(size=(N, 2))
    x, X = x0, []
    for k in range(N):
        x = Phi @ x + Psi @ U[k]
        X.append(x)
    np.testing.assert_allclose(Aa @ x0 + Bb @ U.ravel(), np.concatenate(X), atol=1e-12)


def _problem(nl=2, N=5):
    m = PlanarTauModel(1.0)
    Phi, Psi = m.discrete(0.1)
    rng = np.random.default_rng(3)
    x0 = rng.normal(scale=0.3, size=4 * nl)
    Aa, _ = prediction_matrices(np.kron(np.eye(nl), Phi), np.kron(np.eye(nl), Psi), N)
    free = (Aa @ x0).reshape(N, nl, 4)[..., :2]           # the free response, plus a few cm
    yref = free + rng.normal(scale=0.03, size=(N, nl, 2))
    dref = free[:, :1] - free[:, 1:] + rng.normal(scale=0.03, size=(N, nl - 1, 2))
    return m, Phi, Psi, x0, yref, dref


def test_condensed_qp_equals_the_direct_least_squares_solution():
    m, Phi, Psi, x0, yref, dref = _problem()
    mpc = FormationMpc(Phi, Psi, m.C, 2, 5, Q, R, L)
    H, f, Ac, bc = condensed_qp(mpc.Aa, mpc.Bb, mpc.Cc, x0, yref.ravel(), mpc.Qb, mpc.Rb, mpc.Fb, mpc.Lb,
                                dref.ravel(), u_bounds=(-10 * np.ones(20), 10 * np.ones(20)))
    U_qp = np.linalg.solve(H, -f)
    # the direct form: stack √Q(Y − Yref), √L(FY − d), √R U with Y = G U + y0 and least-squares it
    G, y0 = mpc.Cc @ mpc.Bb, mpc.Cc @ (mpc.Aa @ x0)
    Fb = mpc.Fb
    M = np.vstack([math.sqrt(10) * G, 10 * Fb @ G, math.sqrt(0.1) * np.eye(20)])
    rhs = np.concatenate([math.sqrt(10) * (yref.ravel() - y0), 10 * (dref.ravel() - Fb @ y0), np.zeros(20)])
    U_ls = np.linalg.lstsq(M, rhs, rcond=None)[0]
    np.testing.assert_allclose(U_qp, U_ls, atol=1e-9)
    assert np.all(Ac @ U_qp <= bc)                       # no bound active: the box is slack
    # OSQP on the same problem (eps 1e-6) agrees with the closed form, in both formulations
    for form in ("condensed", "sparse"):
        U, status = FormationMpc(Phi, Psi, m.C, 2, 5, Q, R, L, formulation=form).solve(x0, yref, dref)
        assert status == "solved"
        np.testing.assert_allclose(U.ravel(), U_ls, atol=2e-4)


def test_bounds_and_halfplane_bind_in_both_formulations():
    m, Phi, Psi, x0, yref, dref = _problem()
    yref = yref + np.array([3.0, 0.0])                    # far away: the ±u_max box must bind
    sols = []
    for form in ("condensed", "sparse"):
        mpc = FormationMpc(Phi, Psi, m.C, 2, 5, Q, R, L, u_max=2.0, formulation=form, obstacle=True)
        mpc.set_halfplane((np.array([1.0, 0.0]), x0[0] + 0.05))      # x_i ≤ x_i(0) + 5 cm
        U, status = mpc.solve(x0, yref, dref)
        assert status.startswith("solved")
        assert np.max(np.abs(U)) <= 2.0 + 1e-4
        X = (mpc.Aa @ x0 + mpc.Bb @ U.ravel()).reshape(5, 8)
        assert np.all(X[:, 0] <= x0[0] + 0.05 + 1e-4)
        assert np.isclose(U[:, 1].max(), 2.0, atol=1e-4)            # the neighbour runs at the bound
        sols.append(U)
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-3)


def test_bench_mpc_tracks_within_bounds():
    mpc = OsqpLinearMpc(5)
    x = np.zeros(4)
    for k in range(100):
        t = k * 0.1 + 0.1 * np.arange(1, 6)
        u, dt = mpc.step(x, np.column_stack([t, np.zeros(5)]))
        assert np.all(np.abs(u) <= 10 + 1e-6) and dt > 0
        x = mpc.Phi @ x + mpc.Psi @ u
    assert abs(x[0] - 10.0) < 0.3 and abs(x[1]) < 1e-6


def test_kalman_gain_converges_to_the_riccati_solution():
    m = PlanarTauModel(1.0)
    Phi, Psi = m.discrete(0.1)
    W, V = np.diag([0, 0, 0.05, 0.05]), 0.16 * np.eye(2)
    kf = KalmanFilter(Phi, Psi, m.C, W, V, np.zeros(4), P0=np.eye(4))
    for _ in range(3000):
        kf.predict(np.zeros(2))
        kf.update(np.zeros(2))
    P_pred = scipy.linalg.solve_discrete_are(Phi.T, m.C.T, W, V)     # the a-priori covariance
    kf.predict(np.zeros(2))
    np.testing.assert_allclose(kf.P, P_pred, rtol=1e-6, atol=1e-10)


def test_kalman_is_exact_without_noise():
    m = PlanarTauModel(1.0)
    Phi, Psi = m.discrete(0.1)
    x = np.array([1.0, 2.0, 0.5, -0.5])
    kf = KalmanFilter(Phi, Psi, m.C, np.zeros((4, 4)), np.zeros((2, 2)), x)
    for k in range(20):
        u = np.array([np.sin(k), 1.0])
        x = Phi @ x + Psi @ u
        kf.predict(u)
        np.testing.assert_allclose(kf.update(m.C @ x), x, atol=1e-12)


def test_metrics_on_known_signals():
    K, T = 50, 0.1
    pos = np.zeros((K, 2, 2))
    ref = np.zeros((K, 2, 2))
    ref[:, 0, 0] = 0.3                                  # vehicle 0 off by 0.3 m, vehicle 1 on its reference
    assert math.isclose(tracking_metric(pos, ref, T), 0.5 * math.sqrt(T * K * 0.09), rel_tol=1e-12)
    offs = np.tile([0.0, -1.0], (K, 1, 1))
    pos[:, 1, 1] = -1.2                                 # formation error 0.2 m along y
    assert math.isclose(formation_metric(pos, [(0, 1)], offs, T), math.sqrt(T * K * 0.04), rel_tol=1e-12)
    u = np.ones((K, 2, 2))
    assert math.isclose(control_effort(u, T), math.sqrt(T * K * 2), rel_tol=1e-12)


def test_run_cost_is_the_weighted_sum_of_the_squared_metrics():
    sc = FormationScenario()
    r = run_formation(sc, CommsConfig(), 0.0, 0.05, seed=4, record=True)
    T = sc.T_s
    tm_i = np.sqrt(T * np.sum((r["references"] - r["positions"]) ** 2, axis=(0, 2)))
    ce_i = np.sqrt(T * np.sum(r["controls"] ** 2, axis=(0, 2)))
    expect = sc.q * np.sum(tm_i ** 2) + sc.r * np.sum(ce_i ** 2) + 2 * sc.l * r["FM"] ** 2
    assert math.isclose(r["C"], expect, rel_tol=1e-10)
    assert math.isclose(r["TM"], tm_i.mean(), rel_tol=1e-12) and math.isclose(r["CM"], ce_i.mean(), rel_tol=1e-12)


def test_sparse_and_condensed_runs_agree():
    sc = FormationScenario()
    a = run_formation(sc, CommsConfig(), 0.0, 0.1, seed=2, formulation="condensed")
    b = run_formation(sc, CommsConfig(), 0.0, 0.1, seed=2, formulation="sparse")
    for k in ("TM", "FM", "CM", "C"):
        assert math.isclose(a[k], b[k], rel_tol=1e-3), k


def test_square_halfplane_side_and_release():
    ob = Obstacle(5.0, 0.0, 0.5, detect_m=2.0, margin_m=0.2)
    assert square_halfplane((0.0, 0.3), (1, 0), ob) is None            # not yet detected
    n, b = square_halfplane((4.0, 0.3), (1, 0), ob)                   # above the centre: pass above
    assert np.allclose(n, [0, -1]) and math.isclose(b, -0.7)          # −y ≤ −0.7, i.e. y ≥ 0.7
    n, b = square_halfplane((4.0, -0.3), (1, 0), ob)
    assert np.allclose(n, [0, 1]) and math.isclose(b, -0.7)           # y ≤ −0.7
    assert square_halfplane((5.8, 0.9), (1, 0), ob) is None            # past it: released


def test_formation_splits_around_an_obstacle_without_collision():
    sc = FormationScenario(amplitude_m=0.0, obstacles=(Obstacle(4.0, 0.0, 0.2, detect_m=2.5, margin_m=0.15),))
    r = run_formation(sc, CommsConfig(), 0.0, 0.0, seed=0, record=True)
    assert r["obstacle_collisions"] == 0
    near = np.abs(r["positions"][:, :, 0] - 4.0) <= 0.2
    assert near.any() and np.all(np.abs(r["positions"][:, :, 1][near]) >= 0.2 + 0.15 - 1e-3)
    # the same run without the constraint: vehicle slots at ±0.5 m pass clear anyway; tighten the slots
    wide = (Obstacle(4.0, 0.0, 0.4, detect_m=2.5, margin_m=0.15),)
    sc2 = FormationScenario(vehicles=(Vehicle("a", (0, 0.25)), Vehicle("b", (0, -0.25))), edges=(("a", "b"),),
                            amplitude_m=0.0, obstacles=wide)
    free = FormationScenario(vehicles=sc2.vehicles, edges=sc2.edges, amplitude_m=0.0)
    hit = run_formation(free, CommsConfig(), 0.0, 0.0, seed=0, record=True)
    assert np.any(np.all(np.abs(hit["positions"] - (4.0, 0.0)) < 0.4, axis=-1))   # it would hit it
    ok = run_formation(sc2, CommsConfig(), 0.0, 0.0, seed=0, record=True)
    assert ok["obstacle_collisions"] == 0          # (a few steps may fall back on the previous plan)
    near = np.abs(ok["positions"][:, :, 0] - 4.0) <= 0.4
    assert near.any() and np.all(np.abs(ok["positions"][:, :, 1][near]) >= 0.4 + 0.15 - 1e-3)


@pytest.mark.parametrize("d,msg", [
    ({"vehicles": [{"id": "a", "slot": [0, 1]}, {"id": "a", "slot": [0, -1]}], "edges": [["a", "a"]]}, "duplicate vehicle id"),
    ({"vehicles": [{"id": "a", "slot": [0, 1]}, {"id": "b", "slot": [0, 1.1]}], "edges": [["a", "b"]]}, "overlap"),
    ({"vehicles": [{"id": "a", "slot": [0, 1]}, {"id": "b", "slot": [0, -1]}, {"id": "c", "slot": [1, 0]}],
      "edges": [["a", "b"]]}, "not connected"),
    ({"vehicles": [{"id": "a", "slot": [0, 1]}, {"id": "b", "slot": [0, -1]}], "edges": [["a", "z"]]}, "unknown vehicle id"),
    ({"tau_s": -1}, "tau_s"),
    ({"colour": 3}, "unknown field"),
])
def test_scenario_validation(d, msg):
    with pytest.raises(ScenarioError, match=msg):
        scenario_from_dict(d)


def test_three_vehicle_triangle_runs():
    sc = scenario_from_dict({"vehicles": [{"id": "a", "slot": [0.5, 0]}, {"id": "b", "slot": [-0.5, 0.6]},
                                          {"id": "c", "slot": [-0.5, -0.6]}],
                             "edges": [["a", "b"], ["a", "c"], ["b", "c"]]})
    assert sc.neighbours(0) == [1, 2]
    r = run_formation(sc, CommsConfig(), 0.0, 0.02, seed=1)
    assert r["qp_failures"] == 0 and all(math.isfinite(r[k]) for k in ("TM", "FM", "CM", "C"))
