"""``OsqpLinearMpc``: the single-vehicle condensed tracking MPC timed by ``make bench``.

The planar τ model (:mod:`.model`), QP min UᵀHU + 2fᵀU s.t. |u| ≤ u_max (:mod:`.condensed`),
solved by OSQP, set up once and warm-started, updating only q each step. Its settings are the
bench's historical ones (eps 1e-5, no polish, ρ adapted at a fixed interval of 25 iterations).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from asmpc.baselines.condensed import prediction_matrices
from asmpc.baselines.model import PlanarTauModel
from asmpc.baselines.osqp_settings import osqp_settings, solve as _solve


class OsqpLinearMpc:
    """Tracks a position reference; horizon N steps of T [s], weights q (position) and r (input),
    inputs bounded by ±u_max [m/s]."""

    def __init__(self, horizon: int, T: float = 0.1, tau: float = 1.0, q=10.0, r=0.1, u_max=10.0):
        import osqp
        model = PlanarTauModel(tau)
        Phi, Psi = model.discrete(T)
        n, m, N = 4, 2, int(horizon)
        self.N, self.Phi, self.Psi = N, Phi, Psi
        self.Aa, self.Bb = prediction_matrices(Phi, Psi, N)
        self.Cb = np.kron(np.eye(N), model.C)
        self.Qb = np.kron(np.eye(N), q * np.eye(2))
        Rb = np.kron(np.eye(N), r * np.eye(m))
        self.G = self.Cb @ self.Bb
        H = self.G.T @ self.Qb @ self.G + Rb
        self.solver = osqp.OSQP()
        self.solver.setup(P=sp.csc_matrix(2 * np.triu(H)), q=np.zeros(m * N), A=sp.identity(m * N, format="csc"),
                          l=-u_max * np.ones(m * N), u=u_max * np.ones(m * N),
                          **osqp_settings(eps_abs=1e-5, eps_rel=1e-5, max_iter=4000))

    def step(self, x, yref):
        """One MPC step from state x (4,) tracking yref (N, 2) [m]; returns (u0 [m/s], seconds)."""
        t0 = time.perf_counter()
        e = self.Cb @ (self.Aa @ x) - np.asarray(yref, float).ravel()
        self.solver.update(q=2 * self.G.T @ self.Qb @ e)
        res = _solve(self.solver)
        dt = time.perf_counter() - t0
        return res.x[:2], dt
