"""What an AS-MPC vehicle tells its neighbours, and how a neighbour's position at t + Δ is predicted.

The packet (``STATE_BYTES`` = 10 float32 + an 8-byte stamp + a 1-byte id = 49 bytes) carries the
sender's estimate at its stamp: position (x, y) [m], heading ψ [rad], the control it is applying
(turn rate ω [rad/s], speed v [m/s]), its estimated drift velocity (d_x, d_y) [m/s], and its
intent: the end position (x_e, y_e) [m] of its current plan and that end's time t_e [s].

Prediction (:func:`predict_position`), ``mode``:
- ``"intent"`` (default): constant velocity from the sample's position towards the plan's end
  position (reached at t_e), extrapolated past t_e; plus the drift;
- ``"model"``: the neighbour's own model, the unicycle, run forward from the sample with its
  control held (constant turn rate and speed: an arc); plus the drift.
The drift evolves as the Ch. 4 disturbance makes it (d_{k+1} = a d_k, position gain g per sample;
:mod:`asmpc.formation.drift`). ``predict=False`` (the "no predictor" situation): the sample's
position is used as is, whatever its age and the horizon.
"""

from __future__ import annotations

import math

import numpy as np

STATE_BYTES = 49


def arc_displacement(psi: float, omega: float, v: float, dt: float) -> tuple[float, float]:
    """(dx, dy) [m] of a unicycle at heading ψ under (ω, v) held for dt [s] (exact)."""
    if dt <= 0:
        return 0.0, 0.0
    if abs(omega) < 1e-9:
        return v * dt * math.cos(psi), v * dt * math.sin(psi)
    r = v / omega
    return r * (math.sin(psi + omega * dt) - math.sin(psi)), -r * (math.cos(psi + omega * dt) - math.cos(psi))


def drift_displacement(d, dt: float, T: float, a: float, g: float) -> np.ndarray:
    """Position [m] a drift velocity d (2,) [m/s] adds over dt [s] (n = dt / T samples of gain g,
    decaying by a per sample): g d (1 − aⁿ) / (1 − a)."""
    n = max(0.0, dt / T)
    if n == 0:
        return np.zeros(2)
    s = n if abs(1.0 - a) < 1e-12 else (1.0 - a ** n) / (1.0 - a)
    return g * s * np.asarray(d, float)


def make_payload(x: float, y: float, psi: float, omega: float, v: float, drift, end=None,
                 end_t: float = math.nan) -> np.ndarray:
    e = (math.nan, math.nan) if end is None else end
    return np.array([x, y, psi, omega, v, float(drift[0]), float(drift[1]), float(e[0]), float(e[1]), end_t], float)


def predict_position(payload, stamp_s: float, t_s: float, T: float, a: float, g: float,
                     predict: bool = True, mode: str = "intent") -> np.ndarray:
    """The neighbour's position [m] at time t_s from a sample stamped stamp_s (see module doc);
    ``"intent"`` falls back to ``"model"`` when the sample has no plan end after its stamp."""
    p = np.asarray(payload, float)
    if not predict:
        return p[:2].copy()
    dt = t_s - stamp_s
    drift = drift_displacement(p[5:7], dt, T, a, g)
    if mode == "intent" and math.isfinite(p[9]) and p[9] > stamp_s + 1e-6:
        vel = (p[7:9] - p[:2]) / (p[9] - stamp_s)
        return p[:2] + vel * dt + drift
    dx, dy = arc_displacement(p[2], p[3], p[4], dt)
    return p[:2] + np.array([dx, dy]) + drift
