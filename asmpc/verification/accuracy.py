"""DP accuracy against exact answers at several resolutions (tests and docs/accuracy.md).

Each function returns one row per resolution: (label, max abs error, a relative figure).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from asmpc.config import TargetConfig
from asmpc.models import DoubleIntegrator, QuadraticRunningCost, SingleIntegrator, Unicycle
from asmpc.numerics import GridSpec, simplex_interpolate
from asmpc.offline.horizon import solve_finite_horizon, terminal_quadratic
from asmpc.offline.value import ValueProblem, solve_value
from asmpc.verification.unicycle_lq import UnicycleLQ, value as pontryagin_value

#: (grid points per axis, headings, DP step [s], turn-rate levels, speed levels)
UNICYCLE_LQ_LEVELS = [(25, 16, 0.4, 5, 3), (49, 32, 0.2, 9, 5), (97, 64, 0.1, 9, 5)]
LQ_LEVELS = [(21, 0.4), (41, 0.2), (81, 0.1)]


def riccati_double_integrator(h, q=(1.0, 1.0), r=1.0):
    """P of the discrete-time LQ problem of the exact double-integrator flow over h with held
    acceleration and stage cost ∫_0^h (x'Qx + r a²) dt (integrated in closed form)."""
    A = np.array([[1.0, h], [0.0, 1.0]])
    B = np.array([[h * h / 2], [h]])
    q1, q2 = q
    M = np.array([
        [q1 * h, q1 * h**2 / 2, q1 * h**3 / 6],
        [q1 * h**2 / 2, q1 * h**3 / 3 + q2 * h, q1 * h**4 / 8 + q2 * h**2 / 2],
        [q1 * h**3 / 6, q1 * h**4 / 8 + q2 * h**2 / 2, q1 * h**5 / 20 + q2 * h**3 / 3 + r * h],
    ])
    return scipy.linalg.solve_discrete_are(A, B, M[:2, :2], M[2:, 2:], s=M[:2, 2:])


def lq_double_integrator(points: int, h: float):
    """Max abs error on |x|_∞ <= 1 and max relative error where V >= 1, against x'Px."""
    g = GridSpec((-2.0, -2.0), (2.0, 2.0), (points, points), (False, False))
    p = ValueProblem(DoubleIntegrator(max_accel_mps2=8.0), g, np.linspace(-8, 8, 81)[:, None],
                     QuadraticRunningCost(0.0, (1.0, 1.0), (1.0,)), dt_s=h, substeps=4, target=None,
                     v_max=1e6, max_iterations=3000, tolerance=1e-9)
    s = solve_value(p)
    n = g.nodes()
    exact = np.einsum("ij,jk,ik->i", n, riccati_double_integrator(h), n)
    inner = np.all(np.abs(n) <= 1.0, axis=1)
    err = np.abs(s.V.ravel() - exact)[inner]
    big = exact[inner] >= 1.0
    return err.max(), (err[big] / exact[inner][big]).max(), s


def min_time_integrator(points: int):
    """Max abs error of the 1-D minimum time (|x| - r)/v with v h = spacing."""
    g = GridSpec((-5.0,), (5.0,), (points,), (False,))
    dx = 10.0 / (points - 1)
    p = ValueProblem(SingleIntegrator(1, 1.0), g, np.array([[-1.0], [0.0], [1.0]]),
                     QuadraticRunningCost(1.0, (0.0,), (0.0,)), dt_s=dx, substeps=1,
                     target=TargetConfig("ball", radius=0.5), v_max=100.0)
    s = solve_value(p)
    x = g.nodes()[:, 0]
    return float(np.abs(s.V - np.maximum(np.abs(x) - 0.5, 0.0)).max()), s


def unicycle_lq_states(n=20, seed=1):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)])


def unicycle_lq_reference(states, prob: UnicycleLQ = UnicycleLQ()):
    return np.array([pontryagin_value(prob, e)[0] for e in states])


def unicycle_lq_dp(level, states, prob: UnicycleLQ = UnicycleLQ()):
    """V_T of the §5.6.1 problem by the DP at ``level`` (see UNICYCLE_LQ_LEVELS), at states."""
    N, nth, h, nu, nw = level
    g = GridSpec((-6.0, -6.0, -np.pi), (6.0, 6.0, np.pi), (N, N, nth), (False, False, True))
    U = np.array([[u, w] for u in np.linspace(-prob.u_max, prob.u_max, nu)
                  for w in np.linspace(prob.w_min, prob.w_max, nw)])
    p = ValueProblem(Unicycle(prob.w_min, prob.w_max, prob.u_max), g, U,
                     QuadraticRunningCost(0.0, (0.0, 0.0, 0.0), tuple(r / 2 for r in prob.R)),
                     dt_s=h, substeps=2, target=TargetConfig("none"), v_max=1e6)
    fh = solve_finite_horizon(p, terminal_quadratic(g, prob.Q), prob.horizon_s, prob.horizon_s / 2)
    return simplex_interpolate(fh.V[-1], g, states), fh.seconds
