"""The unicycle LQ problem of the thesis's §5.6.1, solved by its Pontryagin algorithm.

    minimise ½ z(T)ᵀ Q z(T) + ½ ∫_0^T [u w] R [u w]ᵀ dt,   |u| <= u_max, α <= w <= w_max

in Isaacs' coordinates (5.6): z = (X, Y, θ) with X' = -u Y, Y' = u X + w, θ' = u — the
vehicle's position relative to the target, in the vehicle's body frame (thesis heading
convention: x0' = w sin θ, y0' = w cos θ). Our unicycle (x' = w cos θ, y' = w sin θ) is the
thesis's with x and y swapped; the cost is invariant under that swap, so
``isaacs_from_relative`` maps a target-relative pose of ours to the thesis's z.

Algorithm (thesis §5.6.1): controls piecewise constant on M intervals; the state by the
closed form (5.7) on each interval; the adjoint in closed form (5.8) with p(T) = -Q z(T)
(5.9); ∇_(u,w) H = [p_y X - p_x Y + p_θ, p_y] - R [u, w] (5.10); projected-gradient steps
(5.11) (u, w) <- Proj_Ω[(u, w) + κ ∇H] with Armijo backtracking on J until the projected
gradient vanishes. The problem is not convex (the bilinear u z term), so several constant
initial controls are tried and the best local solution kept. This module shares no code
with the DP compiler.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UnicycleLQ:
    Q: tuple = (1.0, 1.0, 0.5)       # diagonal of Q (X, Y, θ)
    R: tuple = (0.2, 0.2)            # diagonal of R (u, w)
    u_max: float = 1.0
    w_min: float = 0.2
    w_max: float = 1.0
    horizon_s: float = 4.0
    intervals: int = 160


def isaacs_from_relative(e) -> np.ndarray:
    """Our target-relative pose (ex, ey, eθ) -> the thesis's Isaacs state z = (X, Y, θ)."""
    ex, ey, th = e
    dX0, dY0 = ey, ex                        # swap axes into the thesis's convention
    return np.array([np.cos(th) * dX0 - np.sin(th) * dY0, np.sin(th) * dX0 + np.cos(th) * dY0, th])


def _flow(z, u, w, tau):
    """Closed form (5.7) over one interval with constant (u, w); broadcasts over intervals."""
    X, Y, th = z[..., 0], z[..., 1], z[..., 2]
    c, s = np.cos(u * tau), np.sin(u * tau)
    small = np.abs(u) < 1e-9
    us = np.where(small, 1.0, u)
    ix = np.where(small, -w * u * tau * tau / 2, w * (c - 1.0) / us)
    iy = np.where(small, w * tau, w * s / us)
    return np.stack([c * X - s * Y + ix, s * X + c * Y + iy, th + u * tau], axis=-1)


def _trajectory(prob, z0, U):
    """States at the interval ends (M+1, 3), by (5.7) interval after interval."""
    dt = prob.horizon_s / prob.intervals
    X, Y, th = (float(v) for v in z0)
    out = [(X, Y, th)]
    for u, w in U.tolist():
        c, s = math.cos(u * dt), math.sin(u * dt)
        if abs(u) > 1e-9:
            ix, iy = w * (c - 1.0) / u, w * s / u
        else:
            ix, iy = -w * u * dt * dt / 2, w * dt
        X, Y, th = c * X - s * Y + ix, s * X + c * Y + iy, th + u * dt
        out.append((X, Y, th))
    return np.array(out)


def cost(prob, z0, U) -> float:
    zT = _trajectory(prob, z0, U)[-1]
    Q, R = np.asarray(prob.Q), np.asarray(prob.R)
    dt = prob.horizon_s / prob.intervals
    return 0.5 * float(zT @ (Q * zT)) + 0.5 * dt * float(np.sum(U ** 2 * R))


def gradient(prob, z0, U) -> np.ndarray:
    """dJ/dU = -∫ ∇_(u,w) H dt per interval, H from (5.8)-(5.10), evaluated at mid-interval."""
    Q, R = np.asarray(prob.Q), np.asarray(prob.R)
    dt = prob.horizon_s / prob.intervals
    zs = _trajectory(prob, z0, U)
    zT = zs[-1]
    pT = -Q * zT                                            # (5.9)
    zm = _flow(zs[:-1], U[:, 0], U[:, 1], dt / 2)           # mid-interval states
    d = zT[2] - zm[:, 2]                                    # θ2 - θ(t)
    px = pT[0] * np.cos(d) + pT[1] * np.sin(d)              # (5.8)
    py = -pT[0] * np.sin(d) + pT[1] * np.cos(d)
    dH = np.column_stack([py * zm[:, 0] - px * zm[:, 1] + pT[2], py]) - R * U     # (5.10)
    return -dH * dt


def _project(prob, U):
    return np.column_stack([np.clip(U[:, 0], -prob.u_max, prob.u_max), np.clip(U[:, 1], prob.w_min, prob.w_max)])


def solve_from(prob, z0, U0, max_iter=400, tol=1e-9):
    """Projected gradient with Armijo backtracking (5.11) from the control guess U0."""
    U = _project(prob, np.array(U0, float))
    J = cost(prob, z0, U)
    kappa = 1.0
    for _ in range(max_iter):
        G = gradient(prob, z0, U)
        step_ok = False
        while kappa > 1e-10:
            Un = _project(prob, U - kappa * G / (prob.horizon_s / prob.intervals))
            Jn = cost(prob, z0, Un)
            if Jn <= J - 1e-4 * np.sum(G * (U - Un)):
                step_ok = True
                break
            kappa *= 0.5
        if not step_ok or J - Jn < tol:
            if step_ok:
                U, J = Un, Jn
            break
        U, J = Un, Jn
        kappa = min(1.0, kappa * 2.0)
    return J, U


def value(prob: UnicycleLQ, e) -> tuple[float, np.ndarray]:
    """Optimal cost from our target-relative pose ``e``; returns (J*, controls (M, 2))."""
    z0 = isaacs_from_relative(e)
    best = (np.inf, None)
    for u0 in (-prob.u_max, -0.5 * prob.u_max, 0.0, 0.5 * prob.u_max, prob.u_max):
        for w0 in (prob.w_min, prob.w_max):
            J, U = solve_from(prob, z0, np.tile([u0, w0], (prob.intervals, 1)))
            if J < best[0]:
                best = (J, U)
    return best
