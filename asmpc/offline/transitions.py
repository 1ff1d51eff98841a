"""One DP step's transitions, precomputed once for all sweeps (see value.py).

Two representations of the same linear map V -> (candidate value per cell and control):

- :class:`GeneralTransitions`: per cell and control, the simplex stencil of φ_h(x, u)
  (n+1 flat vertex indices and weights) and the stage cost — one gather per sweep. Works
  for every model.
- :class:`ShiftTransitions`: for models whose dynamics do not depend on some state axes
  (translation invariance: x, y of the unicycle), φ_h(x, u) - x is the same for every cell
  that shares the non-invariant coordinates (heading). The dynamics are integrated only on
  the non-invariant sub-grid (64 headings instead of 650k cells) and every vertex of the
  simplex is a *shifted slab* of V (contiguous copies instead of scattered gathers). Cells
  where invariance breaks — a step that can enter the target set mid-way, or pass through
  a compiled obstacle or a state bound — are "exceptional" and get general stencils that
  override the shifted result. The selection is geometric and conservative (every cell
  within one step's reach of the target set, an obstacle or a bound), so both
  representations give the same V (a test checks it).

Edge extension outside the grid: the general path clamps coordinates; the shift path pads
V with its edge values. Both equal V at the clamped point, because the Kuhn triangulation
restricted to a face is the Kuhn triangulation of that face.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from asmpc.offline._x64 import float64
from asmpc.numerics.grid import GridSpec
from asmpc.numerics.integrate import rk4_step
from asmpc.numerics.simplex import SimplexInterpolator
from asmpc.models.constraints import Constraints  # noqa: F401  (re-exported)


def _stage(model, cost, dt, substeps, target=None, constraints=None):
    """φ_h, c_h, "entered the target" and "violated a constraint" for states (..., n).

    First-exit semantics: when a substep ends inside the target set, the cost stops
    accruing and the continuation is V = 0 (the simulator checks the target at every
    sample). A substep ending in an obstacle or outside a state bound makes the move
    infeasible. Also returns every substep state (for reach computations).
    """
    n = len(model.state_names)

    def aug(z, u, xp):
        dx = model.f(z[..., :n], u, None, xp)
        return xp.concatenate([dx, cost(z[..., :n], u, xp)[..., None]], axis=-1)

    def run(x, u):
        z = jnp.concatenate([x, jnp.zeros(x.shape[:-1] + (1,), x.dtype)], axis=-1)
        h = dt / substeps
        done = jnp.zeros(x.shape[:-1], bool)
        hit = jnp.zeros(x.shape[:-1], bool)
        subs = []
        for _ in range(substeps):
            zn = rk4_step(aug, z, u, h, jnp)
            z = jnp.where(done[..., None], z, zn)
            subs.append(z[..., :n])
            if constraints is not None and constraints.active:
                hit = hit | (~done & constraints.violated(z[..., :n], jnp))
            if target is not None:
                done = done | target.contains(z[..., :n], jnp)
        return z[..., :n], z[..., n], done, hit, jnp.stack(subs)
    return run


@dataclass(frozen=True)
class GeneralTransitions:
    flat: jax.Array      # (U, n+1, C) int32 flat grid indices
    w: jax.Array         # (U, n+1, C)
    c: jax.Array         # (U, C) stage cost (v_max where the move is infeasible)

    def candidates(self, V):
        """(C,) min over controls of c + interpolated V (V flat over the grid)."""
        return jnp.min(self.c + jnp.sum(self.w * V[self.flat], axis=1), axis=0)


@float64
def general_transitions(p, nodes: np.ndarray, dtype) -> GeneralTransitions:
    """Stencils of the cells at ``nodes`` (C, n) for every control of problem ``p``."""
    interp = SimplexInterpolator(p.grid, jnp, dtype=np.float64)
    to_flat = jnp.asarray(interp.padded_to_flat().astype(np.int32))
    first_exit = p.kind == "first_exit"
    run = _stage(p.model, p.running_cost, float(p.dt_s), int(p.substeps), p.target if first_exit else None,
                 p.constraints)
    goal = int(np.argmax(np.asarray(p.target.contains(p.grid.nodes())))) if first_exit else 0
    e0 = jnp.zeros((p.grid.ndim + 1, 1)).at[0].set(1.0)
    x = jnp.asarray(nodes)
    v_max = float(p.v_max)

    @jax.jit
    def one(u):
        x1, c, done, hit, _ = run(x, u)
        flat, w = interp.stencil(x1.T)
        flat = jnp.where(done, goal, to_flat[flat])   # entered the target: continue at a V = 0 node
        w = jnp.where(done, e0, w)
        c = jnp.where(hit, v_max, c)
        return flat.astype(jnp.int32), w.astype(dtype), c.astype(dtype)

    outs = [one(jnp.asarray(u, jnp.float64)) for u in np.asarray(p.controls, float)]
    return GeneralTransitions(jnp.stack([o[0] for o in outs]), jnp.stack([o[1] for o in outs]),
                              jnp.stack([o[2] for o in outs]))


def invariant_axes(p) -> tuple[int, ...]:
    """Axes the shift path may use: translation-invariant, non-periodic, cost-free."""
    axes = getattr(p.model, "translation_axes", ())
    return tuple(a for a in axes if not p.grid.periodic[a] and p.running_cost.state[a] == 0.0)


@dataclass(frozen=True)
class ShiftTransitions:
    grid: GridSpec
    inv: tuple           # invariant axes
    non: tuple           # non-invariant axes
    pad: tuple           # edge padding per invariant axis (cells)
    nk: jax.Array        # (K, U, n+1) int32: flat index into the non-invariant sub-grid
    shift: jax.Array     # (K, U, n+1, |inv|) int32: integer shift per invariant axis
    w: jax.Array         # (K, U, n+1)
    c: jax.Array         # (K, U)
    exc_idx: jax.Array   # (E,) flat grid indices of exceptional cells
    exc: GeneralTransitions | None
    K: int               # sub-grid nodes before padding for sharding
    devices: int = 1     # the sub-grid axis is split into this many shards

    @property
    def perm(self):
        return self.non + self.inv

    def candidates(self, V):
        """(cells,) min over controls of c + interpolated V; V flat over the grid."""
        g = self.grid
        inv_shape = tuple(g.shape[a] for a in self.inv)
        Kp = self.nk.shape[0]
        Vt = jnp.transpose(V.reshape(g.shape), self.perm).reshape((-1,) + inv_shape)
        Vp = jnp.pad(Vt, [(0, 0)] + [(q, q) for q in self.pad], mode="edge")
        pad = jnp.asarray(self.pad, jnp.int32)

        def slab(nk, s):
            return jax.lax.dynamic_slice(Vp, (nk, *(pad + s)), (1,) + inv_shape)[0]


        n_u, n_v = self.nk.shape[1], self.nk.shape[2]

        def per_node(_, xs):
            """One sub-grid node (heading): controls and vertices unrolled, so XLA fuses the
            (U x (n+1)) slab reads into one pass with a running min (cache-sized)."""
            nk_k, sh_k, w_k, c_k = xs                                     # (U, n+1), (U, n+1, I), ...
            best = None
            for u in range(n_u):
                acc = c_k[u]
                for v in range(n_v):
                    acc = acc + w_k[u, v] * slab(nk_k[u, v], sh_k[u, v])
                best = acc if best is None else jnp.minimum(best, acc)
            return None, best

        def per_device(nk, sh, w, c):
            return jax.lax.scan(per_node, None, (nk, sh, w, c))[1]      # (K/D, *inv)

        D = self.devices
        split = lambda a: a.reshape((D, Kp // D) + a.shape[1:])  # noqa: E731
        best = jax.vmap(per_device)(split(self.nk), split(self.shift), split(self.w), split(self.c))
        best = best.reshape((Kp,) + inv_shape)
        best = best[: self.K]
        non_shape = tuple(g.shape[a] for a in self.non)
        best = best.reshape(non_shape + inv_shape)
        inv_perm = np.argsort(self.perm)
        best = jnp.transpose(best, inv_perm).reshape(-1)
        if self.exc is not None:
            best = best.at[self.exc_idx].set(self.exc.candidates(V))
        return best


@float64
def shift_transitions(p, dtype, n_devices: int = 1) -> ShiftTransitions:
    g = p.grid
    inv = invariant_axes(p)
    non = tuple(a for a in range(g.ndim) if a not in inv)
    n = g.ndim
    # the non-invariant sub-grid, invariant coordinates at 0
    sub_axes = [g.axes()[a] for a in non]
    mesh = np.meshgrid(*sub_axes, indexing="ij") if non else []
    K = int(np.prod([len(a) for a in sub_axes])) if non else 1
    x0 = np.zeros((K, n))
    for j, a in enumerate(non):
        x0[:, a] = mesh[j].ravel()
    run = _stage(p.model, p.running_cost, float(p.dt_s), int(p.substeps))
    U = np.asarray(p.controls, float)
    x1, c, _, _, subs = jax.jit(jax.vmap(lambda u: run(jnp.asarray(x0), u)))(jnp.asarray(U))
    x1, c, subs = np.asarray(x1), np.asarray(c), np.asarray(subs)     # (U, K, n), (U, K), (U, S, K, n)
    spacing, lower = g.spacing, np.asarray(g.lower)
    # grid coordinates of the end point: invariant axes relative to the start cell
    gcoord = np.empty_like(x1)
    for a in range(n):
        gcoord[..., a] = x1[..., a] / spacing[a] if a in inv else (x1[..., a] - lower[a]) / spacing[a]
    shape = np.asarray(g.shape, float)
    per = np.asarray(g.periodic)
    base = np.empty_like(gcoord)
    frac = np.empty_like(gcoord)
    for a in range(n):
        ga = gcoord[..., a]
        if a in inv:
            b = np.floor(ga)
        else:
            ga = ga - shape[a] * np.floor(ga / shape[a]) if per[a] else np.clip(ga, 0.0, shape[a] - 1.0)
            b = np.minimum(np.floor(ga), shape[a] - 1.0 if per[a] else shape[a] - 2.0)
        base[..., a], frac[..., a] = b, ga - b
    # Kuhn vertices: sort fractions descending (stable: ties by axis order, as the runtime)
    order = np.argsort(-frac, axis=-1, kind="stable")                  # (U, K, n)
    fs = np.take_along_axis(frac, order, axis=-1)
    w = np.concatenate([1.0 - fs[..., :1], fs[..., :-1] - fs[..., 1:], fs[..., -1:]], axis=-1)   # (U, K, n+1)
    steps = np.cumsum(order[..., :, None] == np.arange(n), axis=-2)                              # (U, K, n, n)
    offs = np.concatenate([np.zeros(steps.shape[:-2] + (1, n), steps.dtype), steps], axis=-2)   # (U, K, n+1, n)
    idx = base[..., None, :].astype(np.int64) + offs                                             # (U, K, n+1, n)
    non_shape = [g.shape[a] for a in non]
    nk = np.zeros(idx.shape[:-1], np.int64)
    stride = 1
    for j in range(len(non) - 1, -1, -1):
        a = non[j]
        ia = idx[..., a] % g.shape[a] if per[a] else idx[..., a]
        nk += ia * stride
        stride *= non_shape[j]
    shift = np.stack([idx[..., a] for a in inv], axis=-1) if inv else np.zeros(idx.shape[:-1] + (0,), np.int64)
    pad = tuple(int(max(1, np.abs(shift[..., j]).max())) for j in range(len(inv)))
    # exceptional cells: within one step's reach (along invariant axes) of anything that
    # breaks translation invariance
    reach = np.abs(subs[..., list(inv)]).max(axis=(0, 1, 2)) if inv else np.zeros(0)
    exc_mask = _exceptional(p, inv, reach)
    exc_idx = np.flatnonzero(exc_mask)
    exc = general_transitions(p, g.nodes()[exc_idx], dtype) if len(exc_idx) else None
    # to (K, U, ...) and pad K to a multiple of the devices (padded rows are never read back)
    Kp = K + (-K) % n_devices

    def tk(a, fill=0):
        a = np.swapaxes(a, 0, 1)
        if Kp > K:
            a = np.concatenate([a, np.full((Kp - K,) + a.shape[1:], fill, a.dtype)], axis=0)
        return a
    return ShiftTransitions(
        grid=g, inv=inv, non=non, pad=pad, nk=jnp.asarray(tk(nk).astype(np.int32)),
        shift=jnp.asarray(tk(shift).astype(np.int32)), w=jnp.asarray(tk(w).astype(dtype)),
        c=jnp.asarray(tk(c).astype(dtype)), exc_idx=jnp.asarray(exc_idx.astype(np.int32)), exc=exc, K=K,
        devices=n_devices)


def _exceptional(p, inv, reach) -> np.ndarray:
    """Cells whose one-step move may depend on more than the non-invariant coordinates."""
    g = p.grid
    nodes = g.nodes()
    mask = np.zeros(g.size, bool)
    if not inv:
        return mask
    pos = nodes[:, list(inv)]
    margin = reach + 1e-9

    def near_box(lo, hi):
        return np.all((pos >= lo - margin) & (pos <= hi + margin), axis=1)
    if p.kind == "first_exit":
        t = p.target
        r = t.position_tolerance_m if t.kind == "pose" else t.radius
        lo = np.full(len(inv), -np.inf)
        hi = np.full(len(inv), np.inf)
        for j, a in enumerate(inv):
            if t.kind == "ball" or a in (0, 1):
                lo[j], hi[j] = -r, r
        mask |= near_box(lo, hi)
    cons = p.constraints
    if cons is not None:
        for cx, cy, r in cons.obstacles:
            lo = np.full(len(inv), -np.inf)
            hi = np.full(len(inv), np.inf)
            for j, a in enumerate(inv):
                if a == 0:
                    lo[j], hi[j] = cx - r, cx + r
                elif a == 1:
                    lo[j], hi[j] = cy - r, cy + r
            mask |= near_box(lo, hi)
        if cons.lower is not None:
            lo = np.asarray(cons.lower)[list(inv)]
            hi = np.asarray(cons.upper)[list(inv)]
            inside = np.all((pos >= lo + margin) & (pos <= hi - margin), axis=1)
            mask |= ~inside
    return mask


def _register(cls, arrays):
    static = [f for f in cls.__dataclass_fields__ if f not in arrays]

    def flatten(t):
        return [getattr(t, a) for a in arrays], tuple(getattr(t, s) for s in static)

    def unflatten(aux, children):
        return cls(**dict(zip(arrays, children)), **dict(zip(static, aux)))
    jax.tree_util.register_pytree_node(cls, flatten, unflatten)


_register(GeneralTransitions, ("flat", "w", "c"))
_register(ShiftTransitions, ("nk", "shift", "w", "c", "exc_idx", "exc"))
