"""The ε-dense attainable cloud of one control horizon (SPEC §4, thesis §5.5.1–5.5.2).

Every piecewise-constant control sequence with N_Δ segments and values in Ω_ε is
integrated from the origin of the body frame (RK4, one vectorised JAX computation);
each end point keeps its control sequence, its running cost and its intermediate states.
The cloud is then merged into an ε-net: end points falling in the same cell of
``merge_resolution`` (heading wrapped) are near-duplicates and only the cheapest is kept.

A vehicle whose body velocities are state (an AUV: surge u, yaw rate r) has a cloud per
*slice*: the same sequences integrated from each initial velocity of a slice grid (pose at
the origin), all slices in one vectorised call (:func:`build_sliced_cloud`). Point i of
every slice is the same control sequence, so slices can be interpolated point by point:
the ε-net is merged once, over all slices (``merge="union"``: a sequence is kept when it is
the cheapest of its cell in *any* slice, so every slice's kept points are an ε-net of that
slice; ``"middle"``: the net of the middle slice alone, the same indices kept everywhere).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from asmpc.offline._x64 import float64
from asmpc.numerics.integrate import rk4_step
from asmpc.numerics.se2 import wrap_angle


@dataclass(frozen=True)
class Cloud:
    """Attainable points from the body-frame origin over Δ. Shapes: see artifact schema."""
    points: np.ndarray     # (N, n) end states
    controls: np.ndarray   # (N, K, m) control sequences
    cost: np.ndarray       # (N,) running cost of each path
    paths: np.ndarray      # (N, S, n) intermediate states, start included
    n_sequences: int       # sequences before merging


def control_sequences(levels: np.ndarray, segments: int) -> np.ndarray:
    """All sequences of ``segments`` controls drawn from ``levels`` (Nu, m): (Nu^K, K, m)."""
    idx = np.array(list(itertools.product(range(len(levels)), repeat=segments)), dtype=np.int64)
    return levels[idx]


@partial(jax.jit, static_argnums=(0, 1, 4, 5))
def _integrate(f, running_cost, controls, x0, segment_s, substeps):
    """Integrate every sequence from its initial state ``x0`` (B, n); returns paths (S, n)
    per sequence and running costs."""
    n_seq, k, _ = controls.shape
    n = f.n_states
    h = segment_s / substeps

    def aug(z, u, xp):
        dx = f(z[..., :n], u, xp)
        return xp.concatenate([dx, running_cost(z[..., :n], u, xp)[..., None]], axis=-1)

    def seg(z, u):
        def sub(z, _):
            z = rk4_step(aug, z, u, h, jnp)
            return z, z[..., :n]
        return jax.lax.scan(sub, z, None, length=substeps)

    z0 = jnp.concatenate([x0, jnp.zeros((n_seq, 1), x0.dtype)], axis=-1)
    z, states = jax.lax.scan(seg, z0, jnp.swapaxes(controls, 0, 1))      # states (K, sub, N, n)
    states = states.reshape(k * substeps, n_seq, n)
    paths = jnp.concatenate([x0[None], states], axis=0)
    return jnp.swapaxes(paths, 0, 1), z[:, n]


class _Dynamics:
    """Hashable wrapper so a frozen model can be a static jit argument."""

    def __init__(self, model):
        self.model, self.n_states = model, len(model.state_names)

    def __call__(self, x, u, xp):
        return self.model.f(x, u, None, xp)

    def __hash__(self):
        return hash((type(self.model), tuple(sorted(self.model.parameters().items()))))

    def __eq__(self, other):
        return isinstance(other, _Dynamics) and hash(self) == hash(other)


class _Cost:
    def __init__(self, cost):
        self.cost = cost

    def __call__(self, x, u, xp):
        return self.cost(x, u, xp)

    def __hash__(self):
        return hash(self.cost)

    def __eq__(self, other):
        return isinstance(other, _Cost) and self.cost == other.cost


@float64
def integrate_sequences(model, running_cost, controls: np.ndarray, segment_s: float, substeps: int,
                        initial_states=None):
    """Paths and running costs of control sequences (N, K, m).

    ``initial_states`` None: from the origin; returns paths (N, S, n) and costs (N,).
    ``initial_states`` (P, n): every sequence from every initial state, in one vectorised
    call; returns paths (P, N, S, n) and costs (P, N).
    """
    controls = np.asarray(controls, np.float64)
    N = controls.shape[0]
    n = len(model.state_names)
    if initial_states is None:
        x0 = np.zeros((N, n))
    else:
        init = np.asarray(initial_states, np.float64).reshape(-1, n)
        P = init.shape[0]
        x0 = np.repeat(init, N, axis=0)
        controls = np.tile(controls, (P, 1, 1))
    paths, cost = _integrate(_Dynamics(model), _Cost(running_cost), jnp.asarray(controls, jnp.float64),
                             jnp.asarray(x0, jnp.float64), float(segment_s), int(substeps))
    paths, cost = np.asarray(paths), np.asarray(cost)
    if initial_states is not None:
        paths = paths.reshape(P, N, *paths.shape[1:])
        cost = cost.reshape(P, N)
    return paths, cost


def merge_epsilon_net(points: np.ndarray, cost: np.ndarray, resolution, heading_axes=()) -> np.ndarray:
    """Indices of an ε-net of ``points``: one point (the cheapest) per resolution cell.

    Cells are ``floor(x / resolution)`` per axis with headings wrapped to [-π, π) first; a
    resolution of 0 on an axis keeps that axis exact. Ties in cost keep the first sequence.
    Returned indices are sorted by cost (cheapest first).
    """
    p = np.array(points, dtype=float, copy=True)
    for a in heading_axes:
        p[:, a] = wrap_angle(p[:, a])
    res = np.asarray(resolution, dtype=float)
    safe = np.where(res > 0, res, 1.0)
    keys = np.where(res > 0, np.floor(p / safe), np.round(p, 12) * 1e12).astype(np.int64)
    order = np.lexsort((np.arange(len(cost)), cost) + tuple(keys[:, i] for i in range(keys.shape[1] - 1, -1, -1)))
    k_sorted = keys[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(k_sorted[1:] != k_sorted[:-1], axis=1)
    keep = order[first]
    return keep[np.argsort(cost[keep], kind="stable")]


@float64
def build_cloud(model, running_cost, levels: np.ndarray, segments: int, delta_s: float,
                substeps_per_segment: int, merge_resolution) -> Cloud:
    """The merged ε-dense cloud for control set ``levels`` (Nu, m) over Δ = ``delta_s``."""
    seqs = control_sequences(np.asarray(levels, float), segments)
    paths, cost = integrate_sequences(model, running_cost, seqs, delta_s / segments, substeps_per_segment)
    keep = merge_epsilon_net(paths[:, -1], cost, merge_resolution, model.heading_axes)
    paths = paths[keep]
    points = paths[:, -1].copy()
    for a in model.heading_axes:   # end headings wrapped to [-π, π); paths keep the unwrapped turn
        points[:, a] = wrap_angle(points[:, a])
    return Cloud(points=points, controls=seqs[keep], cost=cost[keep], paths=paths, n_sequences=len(seqs))


@dataclass(frozen=True)
class SlicedCloud:
    """Attainable points over Δ from each slice's initial state (pose at the body-frame origin).

    Shapes: points (P, N, n) (pose axes: displacement in the body frame, heading wrapped;
    velocity axes: absolute end values), controls (N, K, m) shared by every slice, cost
    (P, N), paths (P, N, S, n) (start included, heading unwrapped)."""
    points: np.ndarray
    controls: np.ndarray
    cost: np.ndarray
    paths: np.ndarray
    n_sequences: int
    initial_states: np.ndarray     # (P, n) start of each slice
    middle: int                    # index of the middle slice

    @property
    def n_slices(self) -> int:
        return int(self.points.shape[0])

    def slice(self, p: int) -> Cloud:
        return Cloud(points=self.points[p], controls=self.controls, cost=self.cost[p], paths=self.paths[p],
                     n_sequences=self.n_sequences)


def middle_slice(points_per_axis) -> int:
    """Index (row-major) of the slice at the middle of the slice grid (0 for one slice)."""
    pts = tuple(int(k) for k in points_per_axis)
    if not pts:
        return 0
    return int(np.ravel_multi_index(tuple(k // 2 for k in pts), pts))


@float64
def build_sliced_cloud(model, running_cost, levels: np.ndarray, segments: int, delta_s: float,
                       substeps_per_segment: int, merge_resolution, initial_states, middle: int = 0,
                       merge: str = "union") -> SlicedCloud:
    """The merged cloud for every initial state (P, n) of the slice grid (see module doc).

    With one slice (P = 1, the unicycle) this is :func:`build_cloud` exactly: same points,
    same order."""
    init = np.asarray(initial_states, np.float64)
    seqs = control_sequences(np.asarray(levels, float), segments)
    paths, cost = integrate_sequences(model, running_cost, seqs, delta_s / segments, substeps_per_segment,
                                      initial_states=init)
    P = init.shape[0]
    if P == 1 or merge == "middle":
        keep = merge_epsilon_net(paths[middle, :, -1], cost[middle], merge_resolution, model.heading_axes)
    elif merge == "union":
        nets = [merge_epsilon_net(paths[p, :, -1], cost[p], merge_resolution, model.heading_axes) for p in range(P)]
        keep = np.unique(np.concatenate(nets))
        keep = keep[np.argsort(cost[middle, keep], kind="stable")]     # cheapest first on the middle slice
    else:
        raise ValueError(f"merge {merge!r}: expected 'union' or 'middle'")
    paths = paths[:, keep]
    points = paths[:, :, -1].copy()
    for a in model.heading_axes:   # end headings wrapped to [-π, π); paths keep the unwrapped turn
        points[..., a] = wrap_angle(points[..., a])
    return SlicedCloud(points=points, controls=seqs[keep], cost=cost[:, keep], paths=paths, n_sequences=len(seqs),
                       initial_states=init, middle=int(middle))


@jax.jit
def _directed(a, b, scale, periodic):
    """max over a of min over b of the weighted distance (periodic axes wrapped)."""
    def one(p):
        d = p - b
        d = jnp.where(periodic, jnp.mod(d + jnp.pi, 2 * jnp.pi) - jnp.pi, d)
        return jnp.min(jnp.sum((d * scale) ** 2, axis=-1))
    return jnp.sqrt(jnp.max(jax.lax.map(one, a, batch_size=256)))


@float64
def hausdorff_distance(a: np.ndarray, b: np.ndarray, heading_axes=(), heading_scale_m: float = 1.0) -> float:
    """Hausdorff distance between point sets (rows), headings wrapped and weighted by
    ``heading_scale_m`` metres per radian (other axes in their own units)."""
    n = a.shape[1]
    scale = np.ones(n)
    periodic = np.zeros(n, bool)
    for ax in heading_axes:
        scale[ax] = heading_scale_m
        periodic[ax] = True
    aa, bb = jnp.asarray(a, jnp.float64), jnp.asarray(b, jnp.float64)
    s, p = jnp.asarray(scale), jnp.asarray(periodic)
    return float(max(_directed(aa, bb, s, p), _directed(bb, aa, s, p)))
