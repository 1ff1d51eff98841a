"""The prediction model X = 𝒜x + ℬU (4.12) and the condensed QP of (LQOCP) (SPEC §10).

With Y = 𝒞X (the predicted outputs), the cost
  Σ_k (y_ref − y)ᵀQ(y_ref − y) + Σ_k uᵀRu + Σ_k (F y − d)ᵀL(F y − d)
(F stacks the formation differences D(y_i − y_j)) equals, up to a constant, UᵀHU + 2fᵀU with
  G = 𝒞ℬ, H = GᵀQ̄G + GᵀF̄ᵀL̄F̄G + R̄, f = Gᵀ[Q̄(𝒞𝒜x − Y_ref) + F̄ᵀL̄(F̄𝒞𝒜x − d̄)],
and the box bounds give A_c U ≤ b_c with A_c = [E_u; E_x ℬ], b_c = [F_u; F_x − E_x 𝒜x].
"""

from __future__ import annotations

import numpy as np


def prediction_matrices(Phi: np.ndarray, Psi: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(𝒜, ℬ) with X = col(x_1..x_N) = 𝒜 x_0 + ℬ col(u_0..u_{N−1}) (4.12)."""
    n, m = Psi.shape
    Aa = np.zeros((n * N, n))
    Bb = np.zeros((n * N, m * N))
    P = np.eye(n)
    powers = [np.eye(n)]
    for k in range(N):
        P = Phi @ P
        Aa[k * n:(k + 1) * n] = P
        powers.append(P)
    for k in range(N):
        for j in range(k + 1):
            Bb[k * n:(k + 1) * n, j * m:(j + 1) * m] = powers[k - j] @ Psi
    return Aa, Bb


def condensed_qp(Aa, Bb, Cc, x0, yref, Qb, Rb, Fb=None, Lb=None, dvec=None,
                 x_bounds=None, u_bounds=None):
    """(H, f, A_c, b_c) of min UᵀHU + 2fᵀU s.t. A_c U ≤ b_c (SPEC §10, (4.12)).

    Aa, Bb: prediction matrices; Cc: block-diagonal output map (N·p × N·n); yref: (N·p,) stacked
    references; Qb, Rb: stacked weights; Fb, Lb, dvec: formation map, weight and targets (or None);
    x_bounds, u_bounds: (lower, upper) stacked over the horizon (or None: no rows).
    """
    G = Cc @ Bb
    y0 = Cc @ (Aa @ x0)
    H = G.T @ Qb @ G + Rb
    f = G.T @ Qb @ (y0 - yref)
    if Fb is not None:
        H = H + G.T @ Fb.T @ Lb @ Fb @ G
        f = f + G.T @ Fb.T @ Lb @ (Fb @ y0 - dvec)
    rows, rhs = [], []
    if u_bounds is not None:
        lo, hi = u_bounds
        I = np.eye(Bb.shape[1])
        rows += [I, -I]
        rhs += [np.asarray(hi, float), -np.asarray(lo, float)]
    if x_bounds is not None:
        lo, hi = x_bounds
        xf = Aa @ x0
        rows += [Bb, -Bb]
        rhs += [np.asarray(hi, float) - xf, -(np.asarray(lo, float) - xf)]
    Ac = np.vstack(rows) if rows else np.zeros((0, Bb.shape[1]))
    bc = np.concatenate(rhs) if rhs else np.zeros(0)
    return H, f, Ac, bc
