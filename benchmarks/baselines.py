"""Baselines measured against the AS-MPC step by ``make bench`` (bench extra only).

- ``OsqpLinearMpc`` (from :mod:`asmpc.baselines`): the condensed linear MPC of SPEC §10 / thesis
  Ch. 4 (planar vehicle with time constant τ, ξ = [x y vx vy]), QP min UᵀHU + 2fᵀU s.t. bounds,
  solved by OSQP, set up once and warm-started, updating only q each step.
- ``CasadiNmpc``: a multiple-shooting NMPC of the unicycle mission (CasADi + IPOPT, RK4,
  N steps of 0.1 s), warm-started from the previous solution.
"""

from __future__ import annotations

import time

import numpy as np

from asmpc.baselines import OsqpLinearMpc  # noqa: F401  (re-exported for bench_online.py)


def run_osqp(horizon: int, steps: int = 300):
    """Closed loop on a sinusoidal reference (1 m/s nominal); per-step solve times [s]."""
    mpc = OsqpLinearMpc(horizon)
    x = np.zeros(4)
    T = 0.1
    times = []
    for k in range(steps):
        t = k * T + T * np.arange(1, horizon + 1)
        yref = np.column_stack([t, np.sin(0.5 * t)])
        u, dt = mpc.step(x, yref)
        times.append(dt)
        x = mpc.Phi @ x + mpc.Psi @ u
    return np.asarray(times), x


class CasadiNmpc:
    def __init__(self, N: int = 20, T: float = 0.1, alpha: float = 0.2, w_max: float = 1.0, u_max: float = 1.0):
        import casadi as ca
        self.N, self.T = N, T
        X = ca.MX.sym("X", 3, N + 1)
        U = ca.MX.sym("U", 2, N)
        p = ca.MX.sym("p", 6)       # x0, target

        def f(x, u):
            return ca.vertcat(u[1] * ca.cos(x[2]), u[1] * ca.sin(x[2]), u[0])

        def rk4(x, u):
            k1 = f(x, u)
            k2 = f(x + T / 2 * k1, u)
            k3 = f(x + T / 2 * k2, u)
            k4 = f(x + T * k3, u)
            return x + T / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        J = 0
        g = [X[:, 0] - p[:3]]
        for k in range(N):
            d = X[:2, k] - p[3:5]
            J += T * (ca.sumsqr(d) + 0.5 * (1 - ca.cos(X[2, k] - p[5])) + 0.1 * U[0, k] ** 2)
            g.append(X[:, k + 1] - rk4(X[:, k], U[:, k]))
        d = X[:2, N] - p[3:5]
        J += 10 * (ca.sumsqr(d) + 2 * (1 - ca.cos(X[2, N] - p[5])))
        z = ca.vertcat(ca.vec(X), ca.vec(U))
        self.nx = 3 * (N + 1)
        nlp = {"x": z, "f": J, "g": ca.vertcat(*g), "p": p}
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": 0,
                                                        "ipopt.sb": "yes", "ipopt.max_iter": 100,
                                                        "ipopt.warm_start_init_point": "yes"})
        inf = np.inf
        self.lbz = np.r_[-inf * np.ones(self.nx), np.tile([-u_max, alpha], N)]
        self.ubz = np.r_[inf * np.ones(self.nx), np.tile([u_max, w_max], N)]
        self.ng = 3 * (N + 1)
        self.z0 = np.r_[np.zeros(self.nx), np.tile([0.0, alpha], N)]
        self.lam = None

    def step(self, x, target):
        t0 = time.perf_counter()
        args = dict(x0=self.z0, lbx=self.lbz, ubx=self.ubz, lbg=np.zeros(self.ng), ubg=np.zeros(self.ng),
                    p=np.r_[x, target])
        if self.lam is not None:
            args.update(lam_x0=self.lam[0], lam_g0=self.lam[1])
        sol = self.solver(**args)
        dt = time.perf_counter() - t0
        z = np.asarray(sol["x"]).ravel()
        self.z0 = z
        self.lam = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        u = z[self.nx:self.nx + 2]
        return u, dt


def run_nmpc(start, target, steps: int = 150, N: int = 20):
    """Closed loop of the §5.6.2 mission with the NMPC (exact unicycle plant, 0.1 s)."""
    from asmpc.models import Unicycle
    from asmpc.numerics import rk4_integrate
    nm = CasadiNmpc(N)
    model = Unicycle()
    x = np.asarray(start, float)
    times = []
    for _ in range(steps):
        u, dt = nm.step(x, np.asarray(target, float))
        times.append(dt)
        x = rk4_integrate(lambda z, uu, xp: model.f(z, uu, None, xp), x, u, 0.1, 10)
    return np.asarray(times), x
