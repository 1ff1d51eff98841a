"""Per-point margins of an attainable cloud: the distance to the cloud's boundary (RAS-MPC, SPEC §7).

RAS-MPC picks a point z with z + γB ⊂ A_f: the attainable set shrunk by γ. With the
margin of every cloud point stored, that set is simply ``margin >= γ``. This module
computes the margins offline; the artifact stores them as ``/clouds/<name>/margin (P, N)``.

**The metric.** Margins are measured in the cloud's Hausdorff metric over the **pose axes
only**: planar position in metres and heading in metres as ``heading_scale_m`` × the wrapped
heading difference (rad). The velocity axes of an AUV cloud (end surge, sway, yaw rate) are
left out: a point's margin is the distance, in the pose, to the boundary of the projection
of the slice onto the pose space. γ bounds the *pose* error that a current or model error
builds up over Δ, and the end velocities are not what RAS-MPC shrinks the set by.
``heading_scale_m = 0`` drops the heading (planar margins).

**The boundary.** The cloud is a finite ε-net, so its boundary is defined on the points:

1. A fixed set of D unit directions in the metric space (:func:`unit_directions`: ±1 in
   1-D, D evenly spaced angles in 2-D, a Fibonacci sphere in 3-D, the ± axes plus seeded
   random directions above).
2. A point p is **covered** in direction d when another cloud point q lies in the cone of
   half-angle α around d ahead of p within the radius R: 0 < |q − p| ≤ R and
   angle(q − p, d) ≤ α (differences wrapped on the heading).
3. p is a **boundary point** when some direction is not covered (an empty direction sector:
   nothing of the cloud lies ahead of p that way). Points in a hole of the cloud wider than
   R count as boundary too: the runtime cannot pick what the cloud does not hold.
4. A point's **margin** is its distance to the nearest boundary point (0 for a boundary point).

Defaults: α = 45°, D = 48 in 3-D (covering angle ≈ 17° < 90° − α, so a point on a flat
face always has an uncovered direction near the outward normal), and R = 3 × the cloud's
spacing, the spacing being the larger of the median nearest-neighbour distance and the
largest merge cell (metric units) over the pose axes. On a dense grid in a box this finds
exactly the outer layer and gives the exact distance to the faces; in a disk, within one grid
spacing (tests/test_margins.py).

Cost: one k-d tree (scipy, periodic on the heading) per slice and all pairs within R:
O(N · neighbours · D) per slice, vectorised. Measured here (2 CPU cores): the default
unicycle cloud (1 × 745 points) 0.03 s; LAUV (35 × 441) 0.5–1.0 s; REMUS 100 (60 × 441) 2.3–2.5 s;
uniform random 60 × 3000 points in a box 4.1 s.

What the stored AUV clouds look like in this metric (examples/lauv.toml, remus100.toml at
the time of writing, the defaults above): over Δ their pose sets are thin (the end x spans
0.43 m on the LAUV's middle slice, 0.23 m on the REMUS 100's, a few point spacings), and
most points are boundary points: LAUV 98% of the points, each slice's largest margin 0.019 m at the median slice
(0–0.043 m); REMUS 100 85%, 0.038 m (0.010–0.075 m). In the plane alone
(``heading_scale_m = 0``): LAUV 25% boundary points, largest margins 0.12–0.18 m; REMUS 100
30%, 0.02–0.08 m. A γ-shrunk pose set of such a cloud is empty for γ of a few cm:
RAS-MPC on the AUVs needs denser or longer clouds, or planar margins.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

DEFAULT_HALF_ANGLE_DEG = 45.0
DEFAULT_RADIUS_FACTOR = 3.0


def unit_directions(dim: int, count: int | None = None, seed: int = 0) -> np.ndarray:
    """A fixed set of unit directions (D, dim) covering the sphere S^{dim-1}."""
    if dim < 1:
        raise ValueError(f"dim {dim}: expected >= 1")
    if dim == 1:
        return np.array([[1.0], [-1.0]])
    if dim == 2:
        k = count or 16
        a = 2 * np.pi * np.arange(k) / k
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    if dim == 3:
        k = count or 48
        i = np.arange(k) + 0.5
        z = 1 - 2 * i / k
        phi = np.pi * (1 + 5 ** 0.5) * i
        r = np.sqrt(1 - z ** 2)
        return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    k = count or 32 * dim
    eye = np.eye(dim)
    rnd = np.random.default_rng(seed).standard_normal((max(k - 2 * dim, 0), dim))
    d = np.concatenate([eye, -eye, rnd])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def metric_coordinates(points: np.ndarray, axes: Sequence[int], heading_axes: Sequence[int] = (),
                       heading_scale_m: float = 1.0):
    """The coordinates (..., d) of ``points`` (..., n) in the margin metric, and each
    coordinate's period (d,) (0: not periodic). Heading axes are scaled by
    ``heading_scale_m`` (period 2π × scale) and dropped when the scale is 0."""
    pts = np.asarray(points, dtype=np.float64)
    cols, periods = [], []
    for a in axes:
        if a in heading_axes:
            if heading_scale_m <= 0:
                continue
            cols.append(pts[..., a] * heading_scale_m)
            periods.append(2 * np.pi * heading_scale_m)
        else:
            cols.append(pts[..., a])
            periods.append(0.0)
    return np.stack(cols, axis=-1), np.asarray(periods)


def _wrap(d: np.ndarray, periods: np.ndarray) -> np.ndarray:
    per = periods > 0
    if not per.any():
        return d
    L = np.where(per, periods, 1.0)
    return np.where(per, d - L * np.round(d / L), d)


def _frame(coords: np.ndarray, periods: np.ndarray, reach: float):
    """(lo, box) of a toroidal k-d tree over ``coords`` (N, d): the periodic axes keep their
    period; the others are shifted to 0 and given a box wider than their span + 2 ``reach``,
    so no wrapped image comes within ``reach``."""
    per = periods > 0
    lo = np.where(per, 0.0, coords.min(axis=0))
    box = np.where(per, periods, np.ptp(coords, axis=0) + 2 * reach + 1.0)
    return lo, box


def _tree(coords: np.ndarray, periods: np.ndarray, frame):
    """A k-d tree over ``coords`` in ``frame`` (None: plain, no periodic axis), and the
    coordinates it holds."""
    from scipy.spatial import cKDTree
    if frame is None:
        return cKDTree(coords), coords
    c = _place(coords, periods, frame)
    return cKDTree(c, boxsize=frame[1]), c


def _place(coords: np.ndarray, periods: np.ndarray, frame) -> np.ndarray:
    """``coords`` in ``frame`` (from :func:`_frame`)."""
    if frame is None:
        return coords
    lo, box = frame
    per = periods > 0
    c = np.where(per, np.mod(coords, np.where(per, periods, 1.0)), coords - lo)
    return np.where(c >= box, 0.0, c)    # mod may round up to the period itself


def _frame_or_none(coords, periods, reach):
    return _frame(coords, periods, reach) if (periods > 0).any() else None


def spacing(coords: np.ndarray, periods: np.ndarray) -> float:
    """Median nearest-neighbour distance of the points (coincident points left out)."""
    if len(coords) < 2:
        return 0.0
    tree, c = _tree(coords, periods, _frame_or_none(coords, periods, float(np.linalg.norm(np.ptp(coords, 0)))))
    d, _ = tree.query(c, k=min(len(c), 8))
    d = np.where(d > 1e-12, d, np.inf).min(axis=1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if len(d) else 0.0


def boundary_mask(coords: np.ndarray, periods: np.ndarray, radius: float, directions: np.ndarray | None = None,
                  half_angle_deg: float = DEFAULT_HALF_ANGLE_DEG) -> np.ndarray:
    """(N,) True for the boundary points of the point set ``coords`` (N, d): those with an
    uncovered direction (module doc)."""
    coords = np.asarray(coords, np.float64)
    N, dim = coords.shape
    dirs = unit_directions(dim) if directions is None else np.asarray(directions, np.float64)
    if N < 2 or not radius > 0:
        return np.ones(N, bool)
    tree, _ = _tree(coords, periods, _frame_or_none(coords, periods, radius))
    pairs = tree.query_pairs(radius, output_type="ndarray")      # (M, 2), i < j
    if len(pairs) == 0:
        return np.ones(N, bool)
    i, j = pairs[:, 0], pairs[:, 1]
    v = _wrap(coords[j] - coords[i], periods)
    norm = np.linalg.norm(v, axis=1)
    ok = norm > 1e-12                       # a duplicate covers nothing
    i, j, v = i[ok], j[ok], v[ok] / norm[ok, None]
    cos_a = math.cos(math.radians(half_angle_deg))
    # (M, D): q = j is ahead of p = i in direction d when u·d >= cos α, i ahead of j when <= -cos α
    dots = v.astype(np.float32) @ dirs.T.astype(np.float32)
    D = len(dirs)
    # the covered directions of each pair as bits, OR-reduced per point (pairs sorted by point)
    bits = np.concatenate([np.packbits(dots >= cos_a, axis=1, bitorder="little"),
                           np.packbits(dots <= -cos_a, axis=1, bitorder="little")])      # (2M, ceil(D/8))
    owner = np.concatenate([i, j])
    order = np.argsort(owner, kind="stable")
    owner, bits = owner[order], bits[order]
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    covered = np.zeros((N, bits.shape[1]), np.uint8)
    covered[owner[starts]] = np.bitwise_or.reduceat(bits, starts, axis=0)
    full = np.packbits(np.ones((1, D), bool), axis=1, bitorder="little")[0]
    return ~(covered == full).all(axis=1)


def distance_to(coords: np.ndarray, targets: np.ndarray, periods: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the nearest of ``targets`` (periodic axes wrapped)."""
    both = np.concatenate([coords, targets])
    frame = _frame_or_none(both, periods, float(np.linalg.norm(np.ptp(both, axis=0))))
    tree, _ = _tree(targets, periods, frame)
    d, _ = tree.query(_place(coords, periods, frame))
    return d


def point_margins(coords: np.ndarray, periods: np.ndarray, radius: float, directions: np.ndarray | None = None,
                  half_angle_deg: float = DEFAULT_HALF_ANGLE_DEG):
    """Margins (N,) and boundary mask (N,) of the point set ``coords`` (N, d)."""
    coords = np.asarray(coords, np.float64)
    b = boundary_mask(coords, periods, radius, directions, half_angle_deg)
    m = np.zeros(len(coords))
    if b.all():
        return m, b
    if not b.any():
        raise ValueError("the cloud has no boundary point (every axis periodic?): margins undefined")
    m[~b] = distance_to(coords[~b], coords[b], periods)
    return m, b


def cloud_margins(points: np.ndarray, axes: Sequence[int], heading_axes: Sequence[int] = (),
                  heading_scale_m: float = 1.0, merge_resolution: Sequence[float] | None = None, *,
                  radius: float | None = None, radius_factor: float = DEFAULT_RADIUS_FACTOR,
                  directions: np.ndarray | None = None, half_angle_deg: float = DEFAULT_HALF_ANGLE_DEG,
                  return_boundary: bool = False):
    """Margins (P, N) of a sliced cloud's points (P, N, n) (or (N,) for points (N, n)).

    ``axes``: the state axes of the metric (the pose axes); ``radius`` the cone radius R
    (default ``radius_factor`` × the slice's spacing: the larger of its median
    nearest-neighbour distance and its largest metric merge cell). With
    ``return_boundary`` also the boundary masks, same shape."""
    pts = np.asarray(points, np.float64)
    single = pts.ndim == 2
    if single:
        pts = pts[None]
    coords, periods = metric_coordinates(pts, axes, heading_axes, heading_scale_m)
    cell = 0.0
    if merge_resolution is not None:
        res = np.asarray(merge_resolution, float)
        cells = [res[a] * (heading_scale_m if a in heading_axes else 1.0) for a in axes
                 if not (a in heading_axes and heading_scale_m <= 0)]
        cell = float(max(cells, default=0.0))
    P, N = pts.shape[:2]
    margins = np.zeros((P, N))
    bounds = np.zeros((P, N), bool)
    for p in range(P):
        r = radius if radius is not None else radius_factor * max(spacing(coords[p], periods), cell)
        margins[p], bounds[p] = point_margins(coords[p], periods, r, directions, half_angle_deg)
    if single:
        margins, bounds = margins[0], bounds[0]
    return (margins, bounds) if return_boundary else margins


def margins_for(cfg, points: np.ndarray, **kw):
    """Margins (P, N) of a cloud of ``cfg``'s model (points (P, N, n)) over its pose axes."""
    m = cfg.model
    axes = tuple(m.symmetry.pose_axes) or tuple(range(len(m.state_names)))
    return cloud_margins(points, axes, tuple(m.heading_axes), cfg.cloud.heading_scale_m,
                         cfg.cloud.merge_resolution, **kw)
