"""A coarse-to-fine order of the cloud, so that any prefix of it is an even cover.

When the budget only lets the step evaluate the first chunks, those chunks should cover the
attainable set as evenly as the points allow, not one corner of it. Farthest-point order
(each next point is the one farthest from all taken so far, in (x, y, heading) with the
heading in radians as metres) makes every prefix a coarser ε-net of the same set. O(N²) at
setup, so clouds above ``exact_limit`` points use a seeded random permutation instead (still
even in expectation).
"""

from __future__ import annotations

import numpy as np


def coarse_to_fine_order(points: np.ndarray, exact_limit: int = 8192) -> np.ndarray:
    """Permutation (N,) of the cloud ``points`` (N, n): farthest-point order from the point
    nearest the body-frame origin (or a seeded random one for N > ``exact_limit``)."""
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    if n > exact_limit:
        return np.random.default_rng(0).permutation(n)
    d = np.full(n, np.inf)
    order = np.empty(n, dtype=np.intp)
    cur = int(np.argmin(np.einsum("ij,ij->i", pts, pts)))
    for k in range(n):
        order[k] = cur
        diff = pts - pts[cur]
        np.minimum(d, np.einsum("ij,ij->i", diff, diff), out=d)
        d[cur] = -1.0
        cur = int(np.argmax(d))
    return order
