"""The per-vehicle Kalman filter of thesis §4.6 for x_{k+1} = Φx_k + Ψu_k + v_k, y_k = Cx_k + s_k
(4.13), v ~ N(·, W), s ~ N(·, V). The filter knows the covariances W, V, not the noise means
(an unmodelled mean is what the thesis's (0.1, ·) and (0.2, ·) columns measure)."""

from __future__ import annotations

import numpy as np


class KalmanFilter:
    """x̂(k|k−1) = Φx̂ + Ψu, P(k|k−1) = ΦPΦᵀ + W; K = P Cᵀ(CPCᵀ + V)⁻¹,
    x̂(k|k) = x̂ + K(y − Cx̂), P(k|k) = P − K S Kᵀ. Units: those of the state (m, m/s)."""

    def __init__(self, Phi, Psi, C, W, V, x0, P0=None):
        self.Phi, self.Psi, self.C = (np.asarray(a, float) for a in (Phi, Psi, C))
        self.W, self.V = np.asarray(W, float), np.asarray(V, float)
        self.x = np.asarray(x0, float).copy()
        self.P = np.zeros((len(self.x),) * 2) if P0 is None else np.asarray(P0, float).copy()

    def predict(self, u) -> np.ndarray:
        self.x = self.Phi @ self.x + self.Psi @ np.asarray(u, float)
        self.P = self.Phi @ self.P @ self.Phi.T + self.W
        return self.x

    def update(self, y) -> np.ndarray:
        S = self.C @ self.P @ self.C.T + self.V
        if not np.any(S):          # exact model and exact sensor: nothing to correct
            return self.x
        K = np.linalg.solve(S.T, (self.P @ self.C.T).T).T
        self.x = self.x + K @ (np.asarray(y, float) - self.C @ self.x)
        self.P = self.P - K @ S @ K.T
        return self.x
