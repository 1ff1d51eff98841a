"""The safe-passage test between two obstacles (thesis Fig. 6.7, SPEC §8), exactly as written:

    safe  ⇔  H1 + H2 − R1 − R2 − 2 d_s > 0

    H_i = sqrt(R_i² + L_i²)                               [m]
    L2  = |P_L − A|                                       [m]
    L1  = |A − P_V| − |sqrt((R1 + d_s)² − R1²)|           [m]

- P_V: the vehicle's position (x, y) [m];
- C1, C2: the centres of the two obstacles, R1, R2 their radii [m] (estimated from the range
  finder; obstacle 1 is the one whose L1 carries the safety correction — in Fig. 6.7 the
  nearer one, on the vehicle's side);
- P_L: the far point of the vehicle's line of passage through the gap (Fig. 6.7's P_L,
  "estimated with the range finder"; neither the thesis nor SPEC says more) [m];
- A: the intersection of the segments C1C2 and P_V P_L [m];
- d_s: the safety distance [m].

The test is strict: a margin of exactly 0 is not safe. When the two segments do not cross
(the line of passage does not go between the obstacles) A does not exist and the passage is
reported not safe (``crossing = False``). The gap |C1 − C2| − R1 − R2 (Fig. 6.7's d_p side)
is reported for information only: the formula as written does not use it.

Crossover points: SPEC §8 says only "extreme points of each contour" (no formula), so they
are not computed here; :class:`asmpc.sim.range_sensor.ContourMap` gives each contour's
leftmost and rightmost points as candidates. Standard library only.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

Point = Sequence[float]


class Passage(NamedTuple):
    """The result of :func:`safe_passage`; lengths in metres. ``A`` is None and the lengths
    NaN when the segments do not cross."""

    safe: bool
    margin: float           # H1 + H2 − R1 − R2 − 2 d_s [m]
    crossing: bool          # segments C1C2 and P_V P_L intersect
    A: Optional[tuple]      # their intersection (x, y) [m]
    L1: float
    L2: float
    H1: float
    H2: float
    gap_m: float            # |C1 − C2| − R1 − R2 [m], not used by the test


def _point(name: str, p) -> tuple:
    try:
        x, y = (float(v) for v in p)
    except Exception:  # noqa: BLE001
        raise ValueError(f"{name} must be a point (x, y) of two numbers, got {p!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite, got {p!r}")
    return x, y


def _length(name: str, v) -> float:
    try:
        f = float(v)
    except Exception:  # noqa: BLE001
        raise ValueError(f"{name} must be a number [m], got {v!r}") from None
    if not math.isfinite(f) or f < 0.0:
        raise ValueError(f"{name} must be finite and >= 0 [m], got {v!r}")
    return f


def segment_intersection(p1: Point, p2: Point, q1: Point, q2: Point) -> Optional[tuple]:
    """The intersection point of the closed segments p1p2 and q1q2, or None if they do not
    meet or are parallel (collinear overlaps count as not crossing)."""
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = p1, p2, q1, q2
    rx, ry, sx, sy = bx - ax, by - ay, dx - cx, dy - cy
    den = rx * sy - ry * sx
    if den == 0.0:
        return None
    qx, qy = cx - ax, cy - ay
    t = (qx * sy - qy * sx) / den
    u = (qx * ry - qy * rx) / den
    if not (0.0 <= t <= 1.0 and 0.0 <= u <= 1.0):
        return None
    return ax + t * rx, ay + t * ry


def safe_passage(p_v: Point, c1: Point, r1: float, c2: Point, r2: float, p_l: Point, d_s: float) -> Passage:
    """The Fig. 6.7 test for vehicle position ``p_v``, obstacles (``c1``, ``r1``) and (``c2``,
    ``r2``), far point ``p_l`` and safety distance ``d_s`` (all in metres; see the module
    docstring). Raises ValueError on non-finite input or a negative radius / distance."""
    pv, a1, a2, pl = _point("p_v", p_v), _point("c1", c1), _point("c2", c2), _point("p_l", p_l)
    r1, r2, d_s = _length("r1", r1), _length("r2", r2), _length("d_s", d_s)
    gap = math.hypot(a2[0] - a1[0], a2[1] - a1[1]) - r1 - r2
    a = segment_intersection(a1, a2, pv, pl)
    if a is None:
        nan = math.nan
        return Passage(False, nan, False, None, nan, nan, nan, nan, gap)
    l2 = math.hypot(pl[0] - a[0], pl[1] - a[1])
    l1 = math.hypot(a[0] - pv[0], a[1] - pv[1]) - abs(math.sqrt((r1 + d_s) ** 2 - r1 ** 2))
    h1 = math.sqrt(r1 * r1 + l1 * l1)
    h2 = math.sqrt(r2 * r2 + l2 * l2)
    margin = h1 + h2 - r1 - r2 - 2.0 * d_s
    return Passage(margin > 0.0, margin, True, a, l1, l2, h1, h2, gap)
