"""A neighbour's state as vehicle i believes it: the last received sample, run forward by the
neighbour's model x_{k+1} = Φx_k + Ψu_k with the controls i planned for it, while data is missing
or late (thesis §4.5 step 3b). With ``predict=False`` the last sample is held as is (the
"no predictor" rows of Table 4.3)."""

from __future__ import annotations

import numpy as np


class NeighbourPredictor:
    """Phi, Psi: the neighbour's discrete model (period T [s]); x0 at step k0; ``controls(k)``:
    the control [m/s] vehicle i planned for the neighbour at step k (zeros before any plan)."""

    def __init__(self, Phi, Psi, x0, k0: int = 0, predict: bool = True):
        self.Phi, self.Psi = np.asarray(Phi, float), np.asarray(Psi, float)
        self.x = np.asarray(x0, float).copy()
        self.k = int(k0)
        self.predict = bool(predict)
        self.last_sample_k = int(k0)

    def reset(self, x, k_stamp: int) -> None:
        """A received sample of the neighbour's state at step k_stamp (ignored when older than the
        one held)."""
        if k_stamp < self.last_sample_k:
            return
        self.x = np.asarray(x, float).copy()
        self.k = self.last_sample_k = int(k_stamp)

    def state_at(self, k: int, controls) -> np.ndarray:
        """The believed state at step k (run forward from the held sample when predicting)."""
        if self.predict:
            while self.k < k:
                self.x = self.Phi @ self.x + self.Psi @ np.asarray(controls(self.k), float)
                self.k += 1
        return self.x.copy()

    def age_steps(self, k: int) -> int:
        """How many steps old the last real sample is at step k."""
        return int(k - self.last_sample_k)
