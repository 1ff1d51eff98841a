"""The planar AUV model of thesis §4.4 with time constant τ [s] and its exact discretisation (4.4).

State ξ = [x y vx vy] (m, m, m/s, m/s), input u = [ux uy] (the commanded velocity, m/s):
ẋ = v, v̇ = (u − v)/τ. Output y = C ξ = [x y] (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg


def discretize(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ = e^{AT}, Ψ = ∫₀ᵀ e^{A(T−s)} ds B (zero-order hold, exact) from one matrix exponential
    of the augmented matrix [[A, B], [0, 0]]·T; T [s]."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * float(T))
    return E[:n, :n].copy(), E[:n, n:].copy()


@dataclass(frozen=True)
class PlanarTauModel:
    """ξ̇ = Aξ + Bu with the first-order velocity lag τ [s] (SPEC §10)."""

    tau: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"tau must be a positive number of seconds, got {self.tau!r}")

    @property
    def A(self) -> np.ndarray:
        a = -1.0 / self.tau
        return np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, a, 0], [0, 0, 0, a]], float)

    @property
    def B(self) -> np.ndarray:
        b = 1.0 / self.tau
        return np.array([[0, 0], [0, 0], [b, 0], [0, b]], float)

    @property
    def C(self) -> np.ndarray:
        return np.array([[1, 0, 0, 0], [0, 1, 0, 0]], float)

    def discrete(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Ψ) for the sampling period T [s]."""
        return discretize(self.A, self.B, T)

    def discrete_closed_form(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Ψ) written out: with e = e^{−T/τ}, Φ = [[I, τ(1−e)I], [0, eI]],
        Ψ = [[(T − τ(1−e))I], [(1−e)I]] (the reference the expm form is tested against)."""
        e = np.exp(-T / self.tau)
        I2 = np.eye(2)
        Phi = np.block([[I2, self.tau * (1 - e) * I2], [np.zeros((2, 2)), e * I2]])
        Psi = np.vstack([(T - self.tau * (1 - e)) * I2, (1 - e) * I2])
        return Phi, Psi
