"""A Kalman filter on constant parameters (§C.2): θ_{k+1} = θ_k + q_k, y_k = H_k θ_k + v_k.

Sample by sample (:class:`KalmanIdentifier`, numpy only: usable on board) or over a record
(:func:`kalman_identify`). One update with the row h (p,) and the measurement y:

    P⁻ = P + Q;  K = P⁻ h / (hᵀ P⁻ h + r);  θ ← θ + K (y − hᵀ θ);  P = (I − K hᵀ) P⁻ (I − K hᵀ)ᵀ + r K Kᵀ

(the Joseph form: P stays symmetric and positive semi-definite in floating point).

Defaults and why:
- q = 0 (Q = q I): the parameters are constant (the thesis: "could be defined as zero"). Then
  the filter is recursive least squares: after N rows θ minimises Σ (y − Hθ)²/r + (θ − θ0)ᵀ P0⁻¹
  (θ − θ0), so it converges to the batch estimate (C.22) as the prior's weight 1/p0 vanishes
  beside Σ h²/r. q > 0 lets θ drift (tracks slowly varying parameters, at the price of noise).
- r = 1 [y's unit²]: with q = 0 the estimate depends on p0/r only; P is θ's covariance only
  when r is the true variance of y's noise (set it so for on-board use, or rescale P by the
  residual variance, as asmpc-identify does).
- p0 = 1e6 per unknown parameter around θ0 = 0: a prior negligible beside any regressor that
  carries signal (1/p0 = 1e-6 against Σ h²/r). A *known* parameter (``known`` {index: value}) starts
  at its value with zero variance: its gain is zero, it never moves (the thesis's P(0) entry 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_Q = 0.0
DEFAULT_R = 1.0
DEFAULT_P0 = 1e6


class KalmanIdentifier:
    """Recursive parameter estimation, one row at a time. ``theta`` (p,), ``P`` (p, p), ``n_updates``.

    ``theta0``: the prior (default zeros); ``p0``: prior variance, a scalar or one per parameter;
    ``q``: process noise variance per step (scalar or per parameter); ``r``: measurement noise
    variance; ``known``: {index: value} parameters fixed exactly (P(0) entry 0)."""

    def __init__(self, n_params: int, theta0=None, p0=DEFAULT_P0, q=DEFAULT_Q, r=DEFAULT_R, known=None):
        n = int(n_params)
        if n < 1:
            raise ValueError(f"n_params = {n_params!r}: expected >= 1")
        self.theta = np.zeros(n) if theta0 is None else np.array(theta0, dtype=float).reshape(n)
        p0 = np.broadcast_to(np.asarray(p0, dtype=float), (n,)).copy()
        self.q = np.broadcast_to(np.asarray(q, dtype=float), (n,)).copy()
        if np.any(p0 < 0) or np.any(self.q < 0) or not float(r) > 0:
            raise ValueError("p0 and q must be >= 0 and r > 0")
        self.r = float(r)
        for j, v in dict(known or {}).items():
            self.theta[j] = float(v)
            p0[j] = 0.0
            self.q[j] = 0.0
        self.P = np.diag(p0)
        self.n_updates = 0
        self._eye = np.eye(n)

    def update(self, h, y) -> float:
        """Fold in one row (h, y); returns the innovation y − hᵀθ (before the update)."""
        h = np.asarray(h, dtype=float)
        p = self.P + np.diag(self.q) if self.q.any() else self.P
        ph = p @ h
        s = float(h @ ph) + self.r
        k = ph / s
        innov = float(y) - float(h @ self.theta)
        self.theta = self.theta + k * innov
        a = self._eye - np.outer(k, h)
        self.P = a @ p @ a.T + self.r * np.outer(k, k)
        self.n_updates += 1
        return innov


@dataclass(frozen=True)
class KalmanResult:
    """The final θ and P, and θ after every row (``history``, (rows, p))."""

    theta: np.ndarray
    P: np.ndarray
    history: np.ndarray

    def settled_row(self, rel_tol: float = 0.05) -> int | None:
        """The first row from which every parameter stays within ``rel_tol`` of its final value
        (None if it never does before the end)."""
        final = self.theta
        ok = np.all(np.abs(self.history - final) <= rel_tol * np.abs(final) + 1e-300, axis=1)
        bad = np.flatnonzero(~ok)
        if len(bad) == 0:
            return 0
        return int(bad[-1] + 1) if bad[-1] + 1 < len(ok) else None


def kalman_identify(H, y, **kwargs) -> KalmanResult:
    """Run :class:`KalmanIdentifier` (keyword arguments as there) over all the rows of H, y."""
    H = np.asarray(H, dtype=float)
    y = np.asarray(y, dtype=float)
    kf = KalmanIdentifier(H.shape[1], **kwargs)
    hist = np.empty_like(H)
    for i in range(len(y)):
        kf.update(H[i], y[i])
        hist[i] = kf.theta
    return KalmanResult(kf.theta.copy(), kf.P.copy(), hist)
