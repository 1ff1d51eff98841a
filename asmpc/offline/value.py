"""The value function by dynamic programming on a grid (SPEC §3; thesis Def. 5.1, HJB).

Semi-Lagrangian value iteration: for every grid node x and every control u in Ω_ε, follow
the dynamics for one DP step h (RK4 substeps) to φ_h(x, u), and set

    V_{k+1}(x) = min_u [ c_h(x, u) + V_k(φ_h(x, u)) ],   c_h = ∫_0^h ℓ dt,

with V_k(φ) by Kuhn simplex interpolation. Because φ_h and c_h do not change between
sweeps, the simplex stencils (vertex indices, weights) and stage costs are computed once;
each sweep is then one gather, a weighted sum and a min — jitted, with the cell axis
sharded across the JAX devices when more than one is used.

Problem kinds:
- "first_exit" (target set given): V = 0 on the target set (pinned), V_0 = v_max
  elsewhere; iterates decrease to the cost of reaching the target. V = v_max means "the
  target cannot be reached within the grid".
- "infinite" (no target): V_0 = 0 and V_k rises to the infinite-horizon cost (LQ).
Nodes in ``blocked`` (state constraints, known obstacles) are pinned to v_max.
Outside the grid, V is extended by its boundary values (see asmpc.numerics.simplex).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from asmpc.numerics.grid import GridSpec
from asmpc.numerics.integrate import rk4_step
from asmpc.numerics.simplex import SimplexInterpolator


class GridTooLarge(ValueError):
    """The DP of this grid would not fit the memory allowed (estimated before allocating)."""


@dataclass(frozen=True)
class ValueProblem:
    model: object
    grid: GridSpec
    controls: np.ndarray           # (Nu, m) Ω_ε used by the DP
    running_cost: object           # QuadraticRunningCost
    dt_s: float                    # DP step h [s]
    substeps: int = 2
    target: object = None          # TargetConfig or None (infinite horizon)
    v_max: float = 1e3
    max_iterations: int = 1000
    tolerance: float = 1e-6
    dtype: str = "float64"
    blocked: np.ndarray | None = field(default=None, repr=False)   # bool, grid.shape
    max_memory_gb: float = 8.0

    @property
    def kind(self) -> str:
        return "first_exit" if self.target is not None and self.target.kind != "none" else "infinite"


@dataclass(frozen=True)
class ValueSolution:
    V: np.ndarray                  # grid.shape
    iterations: int
    residual: float
    converged: bool
    seconds: float                 # DP wall time including stencil precomputation and compile
    stencil_seconds: float
    devices: int
    peak_bytes_estimate: int
    residuals: tuple = ()


def problem_from_config(cfg, blocked=None) -> ValueProblem:
    """The DP problem a vehicle config describes (controls = the config's Ω_ε)."""
    v = cfg.value
    return ValueProblem(model=cfg.model, grid=v.grid, controls=cfg.control_set(), running_cost=cfg.cost,
                        dt_s=v.dt_s, substeps=v.substeps, target=cfg.target, v_max=v.v_max,
                        max_iterations=v.max_iterations, tolerance=v.tolerance, dtype=v.dtype,
                        blocked=blocked, max_memory_gb=v.max_memory_gb)


def estimate_bytes(p: ValueProblem) -> int:
    """Peak memory of the DP: stencils + stage costs + a few value-sized temporaries."""
    cells, nu, n = p.grid.size, len(p.controls), p.grid.ndim
    item = 8 if p.dtype == "float64" else 4
    stencils = nu * cells * (n + 1) * (4 + item)           # int32 indices + weights
    stage = nu * cells * item
    work = nu * cells * (n + 1) * item + nu * cells * (3 * n + 2) * 8   # one gather + precompute temporaries
    return int(stencils + stage + work + 8 * cells * item)


def _memory_limit(p: ValueProblem) -> int:
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 1 << 62
    return int(min(p.max_memory_gb * (1 << 30), 0.8 * phys))


def _stage(model, cost, dt, substeps, target=None):
    """φ_h, c_h and "entered the target" for a batch of states (..., n) under one control.

    First-exit semantics: when a substep ends inside the target set, the cost stops
    accruing there and the continuation value is 0 (the run is over), as in the
    simulator, which checks the target at every sample.
    """
    n = len(model.state_names)

    def aug(z, u, xp):
        dx = model.f(z[..., :n], u, xp)
        return xp.concatenate([dx, cost(z[..., :n], u, xp)[..., None]], axis=-1)

    def run(x, u):
        z = jnp.concatenate([x, jnp.zeros(x.shape[:-1] + (1,), x.dtype)], axis=-1)
        h = dt / substeps
        done = jnp.zeros(x.shape[:-1], bool)
        for _ in range(substeps):
            zn = rk4_step(aug, z, u, h, jnp)
            z = jnp.where(done[..., None], z, zn)
            if target is not None:
                done = done | target.contains(z[..., :n], jnp)
        return z[..., :n], z[..., n], done
    return run


def transition_stencils(p: ValueProblem):
    """Vertex indices (Nu, n+1, cells) int32, weights (Nu, n+1, cells), stage costs (Nu, cells)."""
    dt = jnp.float64 if p.dtype == "float64" else jnp.float32
    interp = SimplexInterpolator(p.grid, jnp, dtype=np.float64)
    to_flat = jnp.asarray(interp.padded_to_flat().astype(np.int32))
    first_exit = p.kind == "first_exit"
    run = _stage(p.model, p.running_cost, float(p.dt_s), int(p.substeps), p.target if first_exit else None)
    nodes_np = p.grid.nodes()
    nodes = jnp.asarray(nodes_np)
    # a node of the target set (V pinned to 0): the stencil of a path that entered the target
    goal = int(np.argmax(np.asarray(p.target.contains(nodes_np)))) if first_exit else 0
    e0 = jnp.zeros((p.grid.ndim + 1, 1)).at[0].set(1.0)

    @jax.jit
    def one(u):
        x1, c, done = run(nodes, u)
        flat, w = interp.stencil(x1.T)
        flat = jnp.where(done, goal, to_flat[flat])
        w = jnp.where(done, e0, w)
        return flat, w.astype(dt), c.astype(dt)

    outs = [one(jnp.asarray(u, jnp.float64)) for u in np.asarray(p.controls, float)]
    return (jnp.stack([o[0] for o in outs]), jnp.stack([o[1] for o in outs]), jnp.stack([o[2] for o in outs]))


def _sweep(V, flat, w, c, pinned, g, v_max):
    """One Bellman sweep: min over controls of stage cost + interpolated V."""
    cand = c + jnp.sum(w * V[flat], axis=1)
    best = jnp.minimum(jnp.min(cand, axis=0), v_max)
    return jnp.where(pinned, g, best)


def initial_values(p: ValueProblem):
    """(V_0, pinned mask, pinned values) as numpy arrays over the flat grid."""
    cells = p.grid.size
    nodes = p.grid.nodes()
    if p.kind == "first_exit":
        in_target = np.asarray(p.target.contains(nodes))
        if not in_target.any():
            raise ValueError("the target set contains no grid node: refine the grid or widen the tolerance")
        g = np.where(in_target, 0.0, p.v_max)
        pinned = in_target.copy()
        V0 = g.copy()
    else:
        g = np.zeros(cells)
        pinned = np.zeros(cells, bool)
        V0 = g.copy()
    if p.blocked is not None:
        b = np.asarray(p.blocked, bool).ravel()
        pinned |= b
        g = np.where(b, p.v_max, g)
        V0 = np.where(b, p.v_max, V0)
    return V0, pinned, g


def solve_value(p: ValueProblem, devices=None, progress=None, block: int = 10) -> ValueSolution:
    """Run value iteration to convergence (``tolerance``) or ``max_iterations``.

    ``devices``: list of JAX devices for the sharded sweep (default: all visible).
    ``progress``: optional callable(iterations_done, residual) for progress bars.
    """
    need = estimate_bytes(p)
    limit = _memory_limit(p)
    if need > limit:
        raise GridTooLarge(f"value grid {p.grid.shape} x {len(p.controls)} controls needs about "
                           f"{need / 2**30:.1f} GiB, more than the {limit / 2**30:.1f} GiB allowed "
                           f"(value.max_memory_gb or physical memory); coarsen the grid or use fewer controls")
    t0 = time.perf_counter()
    devices = list(devices) if devices is not None else jax.devices()
    dt = jnp.float64 if p.dtype == "float64" else jnp.float32
    V0, pinned, g = initial_values(p)
    flat, w, c = transition_stencils(p)
    cells = p.grid.size
    nd = len(devices)
    pad = (-cells) % nd
    if pad:
        flat = jnp.pad(flat, ((0, 0), (0, 0), (0, pad)))
        w = jnp.pad(w, ((0, 0), (0, 0), (0, pad)))
        c = jnp.pad(c, ((0, 0), (0, pad)))
        pinned = np.pad(pinned, (0, pad), constant_values=True)
        g = np.pad(g, (0, pad))
        V0 = np.pad(V0, (0, pad))
    mesh = jax.sharding.Mesh(np.array(devices), ("cells",))
    S = jax.sharding.NamedSharding
    P = jax.sharding.PartitionSpec
    rep = S(mesh, P())
    flat = jax.device_put(flat, S(mesh, P(None, None, "cells")))
    w = jax.device_put(w, S(mesh, P(None, None, "cells")))
    c = jax.device_put(c, S(mesh, P(None, "cells")))
    pinned_d = jax.device_put(jnp.asarray(pinned), S(mesh, P("cells")))
    g_d = jax.device_put(jnp.asarray(g, dt), S(mesh, P("cells")))
    V = jax.device_put(jnp.asarray(V0, dt), rep)
    t_stencil = time.perf_counter() - t0
    v_max = jnp.asarray(p.v_max, dt)

    @partial(jax.jit, static_argnums=(1,), out_shardings=(rep, rep))
    def run_block(V, k):
        def body(_, carry):
            V, _r = carry
            Vn = jax.lax.with_sharding_constraint(_sweep(V, flat, w, c, pinned_d, g_d, v_max), rep)
            return Vn, jnp.max(jnp.abs(Vn - V))
        return jax.lax.fori_loop(0, k, body, (V, jnp.asarray(jnp.inf, dt)))

    it, residual, history = 0, math.inf, []
    while it < p.max_iterations:
        k = min(block, p.max_iterations - it)
        V, r = run_block(V, k)
        it += k
        residual = float(r)
        history.append(residual)
        if progress is not None:
            progress(it, residual)
        if residual < p.tolerance:
            break
    Vh = np.asarray(V)[:cells].astype(np.float64).reshape(p.grid.shape)
    return ValueSolution(V=Vh, iterations=it, residual=residual, converged=residual < p.tolerance,
                         seconds=time.perf_counter() - t0, stencil_seconds=t_stencil, devices=nd,
                         peak_bytes_estimate=need, residuals=tuple(history))
