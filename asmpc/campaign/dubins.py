"""Dubins path length: the shortest planar path between two poses with curvature <= 1/ρ.

Used as a reference for realized mission times of the unicycle: at full speed v and turn
rate ω the vehicle can fly any Dubins path of radius ρ = v/ω, so L/v is an upper bound on
its minimum time (it can also slow down to turn tighter, so the bound is not always tight).
The six words LSL, RSR, LSR, RSL, RLR, LRL (Dubins 1957; Shkel & Lumelsky 2001 formulas).
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def _mod(a: float) -> float:
    return a % TWO_PI


def dubins_length(start, goal, rho: float) -> float:
    """Length [m] of the shortest Dubins path from ``start`` to ``goal`` = (x, y, θ) [m, rad]."""
    if not rho > 0:
        raise ValueError("rho must be > 0")
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    D = math.hypot(dx, dy)
    d = D / rho
    th = math.atan2(dy, dx) if D > 0 else 0.0
    a, b = _mod(start[2] - th), _mod(goal[2] - th)
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    best = math.inf
    # LSL
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        t = _mod(-a + math.atan2(cb - ca, d + sa - sb))
        p = math.sqrt(p2)
        q = _mod(b - math.atan2(cb - ca, d + sa - sb))
        best = min(best, t + p + q)
    # RSR
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        t = _mod(a - math.atan2(ca - cb, d - sa + sb))
        p = math.sqrt(p2)
        q = _mod(-b + math.atan2(ca - cb, d - sa + sb))
        best = min(best, t + p + q)
    # LSR
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        t = _mod(-a + tmp)
        q = _mod(-_mod(b) + tmp)
        best = min(best, t + p + q)
    # RSL
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        t = _mod(a - tmp)
        q = _mod(b - tmp)
        best = min(best, t + p + q)
    # RLR
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(tmp) <= 1:
        p = _mod(TWO_PI - math.acos(tmp))
        t = _mod(a - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        q = _mod(a - b - t + p)
        best = min(best, t + p + q)
    # LRL
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (-sa + sb)) / 8.0
    if abs(tmp) <= 1:
        p = _mod(TWO_PI - math.acos(tmp))
        t = _mod(-a - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        q = _mod(_mod(b) - a - t + p)
        best = min(best, t + p + q)
    return best * rho
