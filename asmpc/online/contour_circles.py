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
    x, y = p[:, 0], p[:, 1]
    mx, my = float(x.mean()), float(y.mean())
    u, v = x - mx, y - my                         # centred: the normal equations decouple F
    z = u * u + v * v
    suu, suv, svv = float(u @ u), float(u @ v), float(v @ v)
    suz, svz = float(u @ z), float(v @ z)
    det = suu * svv - suv * suv
    if not det > 1e-12 * (suu + svv) ** 2:        # (nearly) collinear: no circle
        return None
    # [suu suv; suv svv] [D E]' = -[suz svz]', F = -mean(z)
    D = -(svv * suz - suv * svz) / det
    E = -(suu * svz - suv * suz) / det
    F = -float(z.mean())
    m = (mx, my)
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


#: the spacing of the circles that mask a contour polyline [m] (:func:`polyline_chain`)
CHAIN_SPACING_M = 0.8
#: at most this many chain circles per contour (a longer polyline is resampled more coarsely,
#: its circles grown to stay a solid wall)
MAX_CHAIN_CIRCLES = 200


def polyline_chain(points, pad_m: float = 0.0, spacing_m: float = CHAIN_SPACING_M) -> np.ndarray:
    """Circles (k, 3) [m] whose union covers the polyline ``points`` (m, 2) grown by ``pad_m``:
    centres every ``spacing_m`` along it (its vertices in order), radius spacing/2 + pad, so
    the chain is a solid wall even when the step's margin is relaxed to 0. A polyline longer
    than MAX_CHAIN_CIRCLES spacings is resampled coarser (radius grown with the spacing). One
    point gives one circle of radius pad (at least a hair). Non-finite vertices are dropped."""
    p = np.asarray(points, float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return np.zeros((0, 3))
    if len(p) == 1:
        return np.array([[p[0, 0], p[0, 1], max(float(pad_m), 1e-3)]])
    seg = np.hypot(*(p[1:] - p[:-1]).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s[-1])
    h = max(float(spacing_m), length / MAX_CHAIN_CIRCLES)
    k = max(2, int(math.ceil(length / h)) + 1)
    at = np.linspace(0.0, length, k)
    x, y = np.interp(at, s, p[:, 0]), np.interp(at, s, p[:, 1])
    r = (length / (k - 1)) / 2.0 + float(pad_m)
    return np.column_stack([x, y, np.full(k, max(r, 1e-3))])


def arc_residual(points, circle) -> float:
    """The rms radial residual [m] of ``points`` (k, 2) about ``circle`` (cx, cy, r)."""
    p = np.asarray(points, float).reshape(-1, 2)
    d = np.hypot(p[:, 0] - circle[0], p[:, 1] - circle[1]) - circle[2]
    return float(np.sqrt(np.mean(d * d))) if len(d) else math.inf


def enclosing_circle(points) -> tuple[float, float, float]:
    """A circle (cx, cy, r) [m] containing every point of ``points`` (m >= 1, finite): centred
    at their centroid, radius the largest distance to it. Cheap (a few numpy calls): the step
    uses it for a contour's detour cost, where the exact shape matters less than the time."""
    p = np.asarray(points, float).reshape(-1, 2)
    c = p.mean(axis=0)
    return float(c[0]), float(c[1]), float(np.sqrt(((p - c) ** 2).sum(axis=1).max()))
