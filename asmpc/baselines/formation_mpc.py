"""The decentralised per-vehicle problem (OCP_i) of thesis (4.5)–(4.10), solved by OSQP.

Vehicle i optimises the controls of its *local group* L = [i] + G(i) (itself first, then its
neighbours), as in the thesis's "each vehicle solves the same problem" scheme, and applies only its
own first control:

  min Σ_k Σ_{v∈L} (y_ref,v − y_v)ᵀQ(·) + Σ_k Σ_{v∈L} u_vᵀRu_v + Σ_k Σ_{j∈G(i)} (y_i − y_j − d_ij)ᵀL(·)
  s.t. x_{v,k+1} = Φx_{v,k} + Ψu_{v,k}, u ∈ [−u_max, u_max], x ∈ [x_lb, x_ub] (optional),
       n·p_{i,k} ≤ b for k = 1..N while an obstacle half-plane is active (:mod:`.obstacles`).

(D = I: the formation relation is the position difference.) Two formulations, one solution:
``"condensed"`` (default; U only, H, f of (4.12), constraints l ≤ A U ≤ u) and ``"sparse"``
(OSQP's natural form: z = [X; U] with the dynamics as equality rows). Set up once; each step
updates only q, l, u (and A's values when a half-plane changes), warm-started; settings in
:mod:`.osqp_settings`. Units: m, m/s, s.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from asmpc.baselines.condensed import prediction_matrices
from asmpc.baselines.osqp_settings import osqp_settings, solve as _solve, solved

INF = np.inf


class _PatternMatrix:
    """A CSC matrix with a fixed sparsity pattern (explicit zeros kept), so OSQP can take new
    values (``Ax``) without a new setup."""

    def __init__(self, dense: np.ndarray, mask: np.ndarray):
        r, c = np.nonzero(mask)
        m = sp.coo_matrix((dense[r, c], (r, c)), shape=dense.shape).tocsc()
        m.sort_indices()
        self.csc = m
        cols = np.repeat(np.arange(m.shape[1]), np.diff(m.indptr))
        self.rows, self.cols = m.indices.copy(), cols

    def values(self, dense: np.ndarray) -> np.ndarray:
        return dense[self.rows, self.cols]


class FormationMpc:
    """OCP_i for a local group of ``n_local`` vehicles sharing the model (Φ, Ψ, C).

    Q, R, L: 2×2 weights; u_max [m/s]; x_bounds: (lo (4,), hi (4,)) per vehicle or None;
    obstacle: reserve one half-plane row per predicted step of vehicle i (Fig. 4.11).
    """

    def __init__(self, Phi, Psi, C, n_local: int, N: int, Q, R, L, u_max: float = 10.0,
                 x_bounds=None, formulation: str = "condensed", obstacle: bool = False, settings=None):
        import osqp
        if formulation not in ("condensed", "sparse"):
            raise ValueError(f"formulation must be 'condensed' or 'sparse', got {formulation!r}")
        self.formulation, self.N, self.nl = formulation, int(N), int(n_local)
        n1, m1 = Psi.shape
        p1 = C.shape[0]
        nl, N = self.nl, self.N
        self.n, self.m, self.p = n1 * nl, m1 * nl, p1 * nl
        I = np.eye(nl)
        self.Phi_l, self.Psi_l, self.C_l = np.kron(I, Phi), np.kron(I, Psi), np.kron(I, C)
        Fk = np.zeros((p1 * (nl - 1), self.p))
        for e in range(nl - 1):                      # y_i − y_j for j = local 1..nl−1
            Fk[e * p1:(e + 1) * p1, :p1] = np.eye(p1)
            Fk[e * p1:(e + 1) * p1, (e + 1) * p1:(e + 2) * p1] = -np.eye(p1)
        self.Fk = Fk
        Qk, Lk, Rk = np.kron(I, Q), np.kron(np.eye(nl - 1), L), np.kron(I, R)
        self.u_max = float(u_max)
        self.x_bounds = None if x_bounds is None else (np.tile(np.asarray(x_bounds[0], float), nl),
                                                       np.tile(np.asarray(x_bounds[1], float), nl))
        self.obstacle = bool(obstacle)
        self._half = None
        self.Aa, self.Bb = prediction_matrices(self.Phi_l, self.Psi_l, N)
        IN = np.eye(N)
        self.Cc, self.Qb, self.Rb = np.kron(IN, self.C_l), np.kron(IN, Qk), np.kron(IN, Rk)
        self.Fb, self.Lb = np.kron(IN, Fk), np.kron(IN, Lk)
        settings = osqp_settings(**(settings or {}))
        nU = self.m * N
        if formulation == "condensed":
            G = self.Cc @ self.Bb
            self.G = G
            H = G.T @ self.Qb @ G + G.T @ self.Fb.T @ self.Lb @ self.Fb @ G + self.Rb
            self.H = H
            self._Mq = 2 * G.T @ self.Qb
            self._Ml = 2 * G.T @ self.Fb.T @ self.Lb
            blocks, masks = [np.eye(nU)], [np.eye(nU, dtype=bool)]
            if self.x_bounds is not None:
                blocks.append(self.Bb)
                masks.append(self.Bb != 0)
            if self.obstacle:
                Gi = self._own_position_rows(G)        # (N, 2, nU)
                blocks.append(Gi[:, 0] + Gi[:, 1])
                masks.append((Gi[:, 0] != 0) | (Gi[:, 1] != 0))
            P = sp.csc_matrix(np.triu(2 * H))
            nvar = nU
        else:
            nX = self.n * N
            Wk = self.C_l.T @ (Qk + Fk.T @ Lk @ Fk) @ self.C_l
            P = sp.block_diag([sp.kron(sp.identity(N), sp.csc_matrix(2 * Wk)),
                               sp.kron(sp.identity(N), sp.csc_matrix(2 * Rk))], format="csc")
            P = sp.triu(P, format="csc")
            Aeq = np.zeros((nX, nX + nU))
            for k in range(N):
                Aeq[k * self.n:(k + 1) * self.n, k * self.n:(k + 1) * self.n] = np.eye(self.n)
                if k:
                    Aeq[k * self.n:(k + 1) * self.n, (k - 1) * self.n:k * self.n] = -self.Phi_l
                Aeq[k * self.n:(k + 1) * self.n, nX + k * self.m:nX + (k + 1) * self.m] = -self.Psi_l
            self._Qy = [np.kron(IN, Qk), np.kron(IN, Fk.T @ Lk)]
            self._CcT = self.Cc.T
            blocks, masks = [Aeq, np.hstack([np.zeros((nU, nX)), np.eye(nU)])], []
            masks = [Aeq != 0, blocks[1] != 0]
            if self.x_bounds is not None:
                b = np.hstack([np.eye(nX), np.zeros((nX, nU))])
                blocks.append(b)
                masks.append(b != 0)
            if self.obstacle:
                Ci = np.zeros((N, 2, nX + nU))
                for k in range(N):
                    Ci[k, :, k * self.n:k * self.n + n1] = C
                blocks.append(Ci[:, 0] + Ci[:, 1])
                masks.append((Ci[:, 0] != 0) | (Ci[:, 1] != 0))
            self._Cown = Ci if self.obstacle else None
            nvar = nX + nU
        self._A_dense = np.vstack(blocks)
        self._A = _PatternMatrix(self._A_dense, np.vstack(masks))
        self._obs_row0 = self._A_dense.shape[0] - (N if self.obstacle else 0)
        self.nvar = nvar
        self.solver = osqp.OSQP()
        lo, hi = self._bounds(np.zeros(self.n))
        self.solver.setup(P=P, q=np.zeros(nvar), A=self._A.csc, l=lo, u=hi, **settings)
        self.last_status, self.last_solve_s = None, 0.0

    def _own_position_rows(self, G):
        """G's rows of vehicle i's predicted position (local index 0): (N, 2, nU)."""
        p1 = 2
        return np.stack([G[k * self.p:k * self.p + p1] for k in range(self.N)])

    def set_halfplane(self, halfplane, steps=None) -> None:
        """Activate n·p_i,k ≤ b on vehicle i's predicted positions k = 1..N (``(n (2,), b [m])``;
        ``steps``: a boolean mask (N,) of the steps it applies to, default all), or release it
        (None). Needs ``obstacle=True`` at construction."""
        if halfplane is not None and not self.obstacle:
            raise ValueError("this FormationMpc was built without obstacle rows (obstacle=True)")
        if halfplane is None:
            self._half = None
            return
        nvec, b = np.asarray(halfplane[0], float), float(halfplane[1])
        self._steps = np.ones(self.N, bool) if steps is None else np.asarray(steps, bool)
        if self._half is None or not np.array_equal(self._half[0], nvec):
            r0 = self._obs_row0
            if self.formulation == "condensed":
                Gi = self._own_position_rows(self.G)
                self._A_dense[r0:] = nvec[0] * Gi[:, 0] + nvec[1] * Gi[:, 1]
            else:
                self._A_dense[r0:] = nvec[0] * self._Cown[:, 0] + nvec[1] * self._Cown[:, 1]
            self.solver.update(Ax=self._A.values(self._A_dense))
        self._half = (nvec, b)

    def _bounds(self, x0):
        N, nU = self.N, self.m * self.N
        if self.formulation == "condensed":
            lo, hi = [-self.u_max * np.ones(nU)], [self.u_max * np.ones(nU)]
            if self.x_bounds is not None:
                xf = self.Aa @ x0
                lo.append(np.tile(self.x_bounds[0], N) - xf)
                hi.append(np.tile(self.x_bounds[1], N) - xf)
            if self.obstacle:
                if self._half is None:
                    lo.append(-INF * np.ones(N)), hi.append(INF * np.ones(N))
                else:
                    nvec, b = self._half
                    y0 = (self.Cc @ (self.Aa @ x0)).reshape(N, self.nl, 2)[:, 0]
                    lo.append(-INF * np.ones(N)), hi.append(np.where(self._steps, b - y0 @ nvec, INF))
        else:
            beq = np.zeros(self.n * N)
            beq[:self.n] = self.Phi_l @ x0
            lo, hi = [beq, -self.u_max * np.ones(nU)], [beq.copy(), self.u_max * np.ones(nU)]
            if self.x_bounds is not None:
                lo.append(np.tile(self.x_bounds[0], N)), hi.append(np.tile(self.x_bounds[1], N))
            if self.obstacle:
                lo.append(-INF * np.ones(N))
                hi.append(INF * np.ones(N) if self._half is None else np.where(self._steps, self._half[1], INF))
        return np.concatenate(lo), np.concatenate(hi)

    def linear_term(self, x0, yref, dref) -> np.ndarray:
        """OSQP's q for the current data (condensed: 2f of (4.12))."""
        yr = np.asarray(yref, float).ravel()
        dr = np.asarray(dref, float).ravel()
        if self.formulation == "condensed":
            y0 = self.Cc @ (self.Aa @ x0)
            return self._Mq @ (y0 - yr) + self._Ml @ (self.Fb @ y0 - dr)
        qx = -2 * self._CcT @ (self._Qy[0] @ yr + self._Qy[1] @ dr)
        return np.concatenate([qx, np.zeros(self.m * self.N)])

    def solve(self, x0, yref, dref):
        """x0: (4·n_local,) local states (vehicle i first) [m, m/s]; yref: (N, n_local, 2) output
        references [m]; dref: (N, n_local−1, 2) formation targets d_ij (y_i − y_j) [m].
        Returns (U (N, n_local, 2) [m/s] or None when OSQP did not solve, OSQP status)."""
        t0 = time.perf_counter()
        x0 = np.asarray(x0, float)
        lo, hi = self._bounds(x0)
        self.solver.update(q=self.linear_term(x0, yref, dref), l=lo, u=hi)
        res = _solve(self.solver)
        self.last_solve_s = time.perf_counter() - t0
        self.last_status = str(res.info.status)
        if not solved(res) or res.x is None or not np.all(np.isfinite(res.x)):
            return None, self.last_status
        U = res.x[-self.m * self.N:] if self.formulation == "sparse" else res.x
        return U.reshape(self.N, self.nl, 2).copy(), self.last_status
