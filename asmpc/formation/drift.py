"""The disturbance of the Ch. 4 experiments on a kinematic plant, and its Kalman filter.

The conventional MPC's plant is x_{k+1} = Φx_k + Ψu_k + w_k with w_k ~ N(mean, var) on the
velocity components (:mod:`asmpc.baselines.experiment`). By linearity its velocity is the
controlled part plus a disturbance part d with d_{k+1} = a d_k + w_k, which moves the position by
g d_k per sample (a = Φ[2, 2] = e^{−T/τ}, g = Φ[0, 2] = τ(1 − e^{−T/τ})). A unicycle has no
velocity state, so the same sequence w_k (the same draws: common random numbers) is applied as
that drift: after each sample of the unicycle's own motion, p += g d_k, then d ← a d + w_k. The
position disturbance is therefore exactly the one the baseline's vehicles get.

The filter (:func:`drift_filter`) is the baseline's Kalman filter on z = [p_x, p_y, d_x, d_y]:
z_{k+1} = [[I, gI], [0, aI]] z_k + [I; 0] Δp_k + [0; w_k], y_k = p_k + s_k, with Δp_k the
vehicle's own motion over the sample (its heading is measured exactly and its controls are its
own, so Δp_k is known), W = diag(0, 0, var, var), V = sensor_var I: it knows the covariances,
not the noise mean, as in §4.6.
"""

from __future__ import annotations

import numpy as np

from asmpc.baselines.kalman import KalmanFilter
from asmpc.baselines.model import PlanarTauModel


def drift_gains(tau_s: float, T_s: float) -> tuple[float, float]:
    """(a, g): the drift's decay per sample and its position gain [s] (module doc)."""
    Phi, _ = PlanarTauModel(tau_s).discrete(T_s)
    return float(Phi[2, 2]), float(Phi[0, 2])


def drift_filter(p0, a: float, g: float, noise_var: float, sensor_var: float) -> KalmanFilter:
    I, Z = np.eye(2), np.zeros((2, 2))
    Phi = np.block([[I, g * I], [Z, a * I]])
    Psi = np.vstack([I, Z])
    C = np.hstack([I, Z])
    W = np.diag([0.0, 0.0, noise_var, noise_var])
    return KalmanFilter(Phi, Psi, C, W, sensor_var * I, np.concatenate([np.asarray(p0, float), [0.0, 0.0]]))
