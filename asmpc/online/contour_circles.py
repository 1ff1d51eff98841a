"""Circles the controller can mask, estimated from sensed obstacle contours (issue 11, SPEC §8).

A forward range sensor sees only the near side of an obstacle: a contour of returns (world
points, metres). The step masks circles (asmpc/online/obstacles.py), so each contour becomes
one circle that must contain the obstacle's part the sensor saw:

1. An algebraic least-squares circle fit (Kåsa: minimise Σ (x² + y² + D x + E y + F)²), exact
   for noise-free points on an arc. It is accepted when at least 3 points span more than
   ``min_span_m``, the radius is finite and at most ``max_radius_m``, and the centre lies on
   the far side of the points as seen from the vehicle (the sensed side faces the vehicle).
2. Otherwise (a flat or tiny contour, a wall seen edge-on): the circle on the chord between
   the contour's extreme points, pushed away from the vehicle by half the chord. It contains
   every point of the contour, and any obstacle of that width behind it, up to the chord.

Every circle is then grown by ``pad_m`` (range noise, the contour's residual), so the returned
circle contains each contour point. Pure numpy, no allocation beyond the contour's size.
"""

from __future__ import annotations

import math

import numpy as np


def fit_circle(points) -> tuple[float, float, float] | None:
    """Kåsa least-squares circle (cx, cy, r) [m] through ``points`` (k, 2); None when k < 3
    or the points are (nearly) collinear."""
    p = np.asarray(points, float).reshape(-1, 2)
    if len(p) < 3 or not np.all(np.isfinite(p)):
        return None
    m = p.mean(axis=0)
    q = p - m                                     # centred: better conditioned
    A = np.column_stack([q[:, 0], q[:, 1], np.ones(len(q))])
    b = -(q[:, 0] ** 2 + q[:, 1] ** 2)
    sol, _res, rank, sv = np.linalg.lstsq(A, b, rcond=None)
    if rank < 3 or sv[-1] <= 1e-9 * sv[0]:
        return None
    D, E, F = sol
    cx, cy = -D / 2.0, -E / 2.0
    r2 = cx * cx + cy * cy - F
    if not (r2 > 0 and math.isfinite(r2)):
        return None
    return float(cx + m[0]), float(cy + m[1]), float(math.sqrt(r2))


def contour_circle(points, viewpoint, *, min_span_m: float = 0.2, max_radius_m: float = 50.0,
                   pad_m: float = 0.0) -> tuple[float, float, float] | None:
    """One circle (cx, cy, r) [m] containing a contour's ``points`` (k, 2), seen from
    ``viewpoint`` (x, y) [m]; None for no points. See the module docstring for the rule."""
    p = np.asarray(points, float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return None
    vx, vy = float(viewpoint[0]), float(viewpoint[1])
    # the extreme points: smallest and largest bearing from the viewpoint (unwrapped about the mean)
    ang = np.arctan2(p[:, 1] - vy, p[:, 0] - vx)
    mid = math.atan2(float(np.sin(ang).mean()), float(np.cos(ang).mean()))
    rel = np.remainder(ang - mid + math.pi, 2 * math.pi) - math.pi
    a, b = p[int(np.argmin(rel))], p[int(np.argmax(rel))]
    span = float(np.hypot(*(b - a)))
    fit = fit_circle(p) if span > min_span_m else None
    if fit is not None:
        cx, cy, r = fit
        # the centre must be farther from the vehicle than the points' centroid (far side)
        cen = p.mean(axis=0)
        ok = r <= max_radius_m and math.hypot(cx - vx, cy - vy) > math.hypot(cen[0] - vx, cen[1] - vy)
        if not ok:
            fit = None
    if fit is None:
        mx, my = (a + b) / 2.0
        half = max(span / 2.0, 1e-3)
        dx, dy = mx - vx, my - vy
        d = math.hypot(dx, dy)
        ux, uy = (dx / d, dy / d) if d > 0 else (1.0, 0.0)
        cx, cy = mx + ux * half, my + uy * half
        r = half * math.sqrt(2.0)               # reaches both chord ends from the pushed centre
    # grow to contain every point, plus the pad
    reach = float(np.max(np.hypot(p[:, 0] - cx, p[:, 1] - cy)))
    r = max(r, reach) + float(pad_m)
    return float(cx), float(cy), float(r)
