"""On-line drift observer for RAS-MPC: the current the tables do not know, learnt from the
controller's own prediction errors (SPEC §7; docs/design.md, "RAS-MPC").

Every decision predicts where the vehicle will be when its hold ends (the cloud path's end
point moved to the sampled state, drifted by the current the step used). At the next
decision the measured position differs from that prediction by e = p_measured − p_predicted
[m]; over a hold of h [s] a constant unmodelled current c contributes exactly (c − ĉ) h to e
for a kinematic current model (asmpc/models/base.py: the current enters the kinematics
only). The observer is an integral estimator of that residual drift:

    r̂ ← r̂ + g · e / h,      the current used next: c_used = c_caller + r̂,

with gain 0 < g <= 1 (g = 1: dead-beat for a constant current and exact predictions; smaller
g averages sensor noise: with white position noise σ per axis the estimate's stationary
std is about sqrt(g / (2 − g)) · sqrt(2) σ / h). r̂ also absorbs any other persistent
position error (model error), which is what offset-free MPC wants. |c_used| is capped at the
controller's ``MAX_CURRENT_MPS``.

γ estimate ("auto"): the distance the vehicle is pushed off its plan over one horizon Δ is
|e| Δ / h; γ̂ is the 90th percentile of the last ``window`` such values, capped at
``gamma_cap_m`` (the controller passes the 75th percentile of the cloud margins, so at least
a quarter of the points always stays eligible). Values below ``deadband_m`` (default 5 cm)
give γ̂ = 0: errors that small are the tables' own interpolation error (the §5.6.2
mission's are ~1e-8 m between samples), and even a tiny γ > 0 removes every boundary point
(more than half of the default unicycle cloud has margin 0), which costs the calm mission
4.7 % of its realized cost. Before the first error is seen, γ̂ = 0.

Outliers: an error that implies a residual drift |e| / h above ``max_mps`` (the fastest current
the step accepts) is not a current — a position fix that jumped, a vehicle moved by hand, a
caller that skipped decisions — and is ignored (counted in ``rejected``), so one bad sample
cannot saturate the estimate.

Only the position axes are observed; headings and body velocities are not. Pure Python +
math: a few microseconds per update.
"""

from __future__ import annotations

import math


class DriftObserver:
    """Integral estimate of the unmodelled drift velocity [m/s] (world frame) and of the
    robustness margin γ [m]. ``expect`` records a decision's prediction, ``update`` compares
    the next measured position with it; ``discard`` forgets a prediction the caller did not
    fly to its end (the hold was cut)."""

    def __init__(self, gain: float = 0.3, window: int = 10, gamma_cap_m: float = math.inf,
                 max_mps: float = 5.0, deadband_m: float = 0.05):
        if not (0.0 < gain <= 1.0):
            raise ValueError(f"observer gain must be in (0, 1], got {gain!r}")
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"observer window must be an integer >= 1, got {window!r}")
        self.gain, self.window = float(gain), int(window)
        self.gamma_cap_m, self.max_mps = float(gamma_cap_m), float(max_mps)
        self.deadband_m = float(deadband_m)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new mission)."""
        self.rx = self.ry = 0.0
        self._pending = None           # (x, y, hold_s, delta_s) of the last prediction
        self._errors: list[float] = []
        self.updates = 0
        self.rejected = 0

    def expect(self, x: float, y: float, hold_s: float, delta_s: float) -> None:
        """The last decision predicts the position (x, y) [m] after ``hold_s`` [s]."""
        if math.isfinite(x) and math.isfinite(y) and hold_s > 0.0:
            self._pending = (float(x), float(y), float(hold_s), float(delta_s))
        else:
            self._pending = None

    def discard(self) -> None:
        self._pending = None

    def update(self, x: float, y: float) -> None:
        """The measured position (x, y) [m] at the end of the last prediction's hold."""
        p, self._pending = self._pending, None
        if p is None or not (math.isfinite(x) and math.isfinite(y)):
            return
        ex, ey = x - p[0], y - p[1]
        h = p[2]
        if not math.hypot(ex, ey) <= self.max_mps * h:       # not a current (NaN-safe)
            self.rejected += 1
            return
        self.rx, self.ry = _capped(self.rx + self.gain * ex / h, self.ry + self.gain * ey / h, self.max_mps)
        self._errors.append(math.hypot(ex, ey) * p[3] / h)
        if len(self._errors) > self.window:
            del self._errors[0]
        self.updates += 1

    def current(self, caller=None) -> tuple[float, float]:
        """The current to plan with: the caller's estimate (or none) plus the residual drift,
        capped at ``max_mps``."""
        cx, cy = (0.0, 0.0) if caller is None else (float(caller[0]), float(caller[1]))
        return _capped(cx + self.rx, cy + self.ry, self.max_mps)

    def gamma_m(self) -> float:
        """γ̂ [m]: the 90th percentile (nearest rank) of the recent off-plan distances per Δ."""
        if not self._errors:
            return 0.0
        e = sorted(self._errors)
        q = e[min(len(e) - 1, int(math.ceil(0.9 * len(e))) - 1)]
        return 0.0 if q < self.deadband_m else min(q, self.gamma_cap_m)


def _capped(x: float, y: float, cap: float) -> tuple[float, float]:
    """(x, y) scaled to a speed just below ``cap`` [m/s] when faster (the step refuses > cap)."""
    sp = math.hypot(x, y)
    if sp > cap:
        k = cap / sp * (1.0 - 1e-12)
        return x * k, y * k
    return x, y
