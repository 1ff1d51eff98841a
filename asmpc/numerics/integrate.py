"""Fixed-step Runge-Kutta 4 for x' = f(x, u) with u held constant (zero-order hold)."""

from __future__ import annotations

import numpy as np


def rk4_step(f, x, u, h, xp=np):
    """One RK4 step of length ``h`` seconds; ``f(x, u, xp)`` broadcasts over leading axes."""
    k1 = f(x, u, xp)
    k2 = f(x + 0.5 * h * k1, u, xp)
    k3 = f(x + 0.5 * h * k2, u, xp)
    k4 = f(x + h * k3, u, xp)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_integrate(f, x, u, duration, substeps, xp=np):
    """Integrate over ``duration`` s in ``substeps`` RK4 steps; returns the end state."""
    h = duration / substeps
    for _ in range(int(substeps)):
        x = rk4_step(f, x, u, h, xp)
    return x
