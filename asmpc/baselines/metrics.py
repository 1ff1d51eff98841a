"""The performance metrics of thesis §4.7 (SPEC §10), on a run of K samples k = 1..K of period T [s].

All are L2 norms in time, sqrt(T Σ_k |·|²):
- TM = mean over vehicles of TM_i = sqrt(T Σ_k |p_ref,i,k − p_i,k|²) [m·√s];
- FM = sqrt(T Σ_k Σ_(i,j)∈E |p_j,k − p_i,k − d_ij,k|²), summed over the formation's undirected
  edges, each once (two vehicles: one edge, the thesis's formula) [m·√s];
- CE (CM) = mean over vehicles of sqrt(T Σ_k |u_i,k|²) (the thesis's TM-like per-vehicle norm,
  averaged as TM is) [m/s·√s];
- C = T Σ_k Σ_i [e_iᵀQe_i + u_iᵀRu_i + Σ_{j∈G(i)} f_ijᵀL f_ij]: every vehicle's stage cost (4.5)
  along the realised run, summed (each edge therefore counted twice, once per end).
"""

from __future__ import annotations

import numpy as np


def tracking_metric(pos, ref, T: float) -> float:
    """pos, ref: (K, n_vehicles, 2) [m] → TM."""
    e = np.asarray(ref, float) - np.asarray(pos, float)
    return float(np.mean(np.sqrt(T * np.sum(e ** 2, axis=(0, 2)))))


def formation_errors(pos, edges, offsets) -> np.ndarray:
    """(K, n_edges, 2): p_j − p_i − d_ij for edges (i, j); offsets (K, n_edges, 2) [m]."""
    pos = np.asarray(pos, float)
    i = np.array([a for a, _ in edges], int)
    j = np.array([b for _, b in edges], int)
    return pos[:, j] - pos[:, i] - np.asarray(offsets, float)


def formation_metric(pos, edges, offsets, T: float) -> float:
    """FM over the undirected edge list ``edges`` [(i, j)], d_ij,k = ``offsets`` (K, n_edges, 2)."""
    f = formation_errors(pos, edges, offsets)
    return float(np.sqrt(T * np.sum(f ** 2)))


def control_effort(u, T: float) -> float:
    """u: (K, n_vehicles, 2) [m/s] → CE (CM)."""
    return float(np.mean(np.sqrt(T * np.sum(np.asarray(u, float) ** 2, axis=(0, 2)))))


def run_cost(pos, ref, u, edges, offsets, T: float, Q, R, L) -> float:
    """C: the stage cost (4.5) of every vehicle along the run, times T, summed (see module doc)."""
    e = np.asarray(ref, float) - np.asarray(pos, float)
    u = np.asarray(u, float)
    f = formation_errors(pos, edges, offsets)
    c = np.einsum("kvi,ij,kvj->", e, np.asarray(Q, float), e) + np.einsum("kvi,ij,kvj->", u, np.asarray(R, float), u)
    c += 2.0 * np.einsum("kei,ij,kej->", f, np.asarray(L, float), f)
    return float(T * c)
