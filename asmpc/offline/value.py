"""The value function by dynamic programming on a grid (SPEC §3; thesis Def. 5.1, HJB).

Semi-Lagrangian value iteration: for every grid node x and every control u in Ω_ε, follow
the dynamics for one DP step h (RK4 substeps) to φ_h(x, u), and set

    V_{k+1}(x) = min_u [ c_h(x, u) + V_k(φ_h(x, u)) ],   c_h = ∫_0^h ℓ dt,

with V_k(φ) by Kuhn simplex interpolation. Because φ_h and c_h do not change between
sweeps, the simplex stencils and stage costs are computed once (asmpc.offline.transitions:
"shift" slabs for translation-invariant models, per-cell "general" gathers otherwise);
each sweep is then a weighted sum and a min — jitted, sharded across the JAX devices when
more than one is used.

Problem kinds:
- "first_exit" (target set given): V = 0 on the target set (pinned), V_0 = v_max
  elsewhere; iterates decrease to the cost of reaching the target. V = v_max means "the
  target cannot be reached within the grid".
- "infinite" (no target): V_0 = 0 and V_k rises to the infinite-horizon cost (LQ).
Nodes violating ``constraints`` (compiled obstacles, a state box) are pinned to v_max,
and a move whose substeps violate them costs v_max.
Outside the grid, V is extended by its boundary values (see asmpc.numerics.simplex).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from asmpc.offline._x64 import float64
from asmpc.numerics.grid import GridSpec
from asmpc.offline.transitions import (Constraints, GeneralTransitions, ShiftTransitions, general_transitions,
                                       invariant_axes, shift_transitions)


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
    constraints: Constraints | None = None   # obstacles / state box compiled in (infeasible)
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
    method: str = "general"


def problem_from_config(cfg) -> ValueProblem:
    """The DP problem a vehicle config describes: value.state = "full" runs the vehicle
    model with its Ω_ε and running cost over the full state grid; "pose" runs
    ``model.kinematic_reduction()`` over the pose grid with Ω_ε = value.controls and the
    time cost alone (``VehicleConfig.dp_model``, ``dp_control_set``, ``dp_cost``)."""
    v = cfg.value
    return ValueProblem(model=cfg.dp_model, grid=v.grid, controls=cfg.dp_control_set(), running_cost=cfg.dp_cost,
                        dt_s=v.dt_s, substeps=v.substeps, target=cfg.target, v_max=v.v_max,
                        max_iterations=v.max_iterations, tolerance=v.tolerance, dtype=v.dtype,
                        constraints=v.constraints, max_memory_gb=v.max_memory_gb)


def choose_method(p: ValueProblem, method: str = "auto") -> str:
    if method == "auto":
        return "shift" if invariant_axes(p) else "general"
    if method == "shift" and not invariant_axes(p):
        raise ValueError("the shift method needs translation-invariant, cost-free, non-periodic axes")
    return method


def estimate_bytes(p: ValueProblem, method: str = "auto") -> int:
    """Peak memory of the DP [bytes], estimated before anything is allocated."""
    cells, nu, n = p.grid.size, len(p.controls), p.grid.ndim
    item = 8 if p.dtype == "float64" else 4
    values = 8 * cells * item                                   # V, V_new, pinned values, padding, transposes
    if choose_method(p, method) == "general":
        stencils = nu * cells * (n + 1) * (4 + item) + nu * cells * item
        # one gather over every control, plus ~4 float64 temporaries of one control's precompute
        work = nu * cells * (n + 1) * item + 4 * cells * (3 * n + 6) * 8
        return int(stencils + work + values)
    # shift: per-control slabs (n+1) x cells, the exceptional cells' stencils are small
    return int((n + 1) * cells * item * 2 + values + cells * 8)


def _memory_limit(p: ValueProblem) -> int:
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 1 << 62
    return int(min(p.max_memory_gb * (1 << 30), 0.8 * phys))


def initial_values(p: ValueProblem):
    """(V_0, pinned mask, pinned values) as numpy arrays over the flat grid."""
    cells = p.grid.size
    nodes = p.grid.nodes()
    blocked = (np.asarray(p.constraints.violated(nodes)) if p.constraints is not None and p.constraints.active
               else np.zeros(cells, bool))
    if p.kind == "first_exit":
        in_target = np.asarray(p.target.contains(nodes))
        if not (in_target & ~blocked).any():
            if in_target.any():
                raise ValueError("the compiled obstacles / state bounds cover every grid node of the target set")
            raise ValueError("the target set contains no grid node: refine the grid or widen the tolerance")
        g = np.where(in_target, 0.0, p.v_max)
        pinned = in_target.copy()
    else:
        g = np.zeros(cells)
        pinned = np.zeros(cells, bool)
    pinned |= blocked
    g = np.where(blocked, p.v_max, g)
    return g.copy(), pinned, g


@float64
def solve_value(p: ValueProblem, devices=None, progress=None, block: int = 10,
                method: str = "auto") -> ValueSolution:
    """Run value iteration to convergence (``tolerance``) or ``max_iterations``.

    ``devices``: JAX devices to shard the sweep over (default: all visible). ``method``:
    "shift" (translation-invariant models), "general", or "auto" (shift where it applies).
    ``progress``: optional callable(iterations_done, residual) for progress bars.
    """
    method = choose_method(p, method)
    need = estimate_bytes(p, method)
    limit = _memory_limit(p)
    if need > limit:
        raise GridTooLarge(f"value grid {p.grid.shape} x {len(p.controls)} controls needs about "
                           f"{need / 2**30:.1f} GiB, more than the {limit / 2**30:.1f} GiB allowed "
                           f"(value.max_memory_gb or physical memory); coarsen the grid or use fewer controls")
    t0 = time.perf_counter()
    devices = list(devices) if devices is not None else jax.devices()
    nd = len(devices)
    dt = jnp.float64 if p.dtype == "float64" else jnp.float32
    V0, pinned, g = initial_values(p)
    mesh = jax.sharding.Mesh(np.array(devices), ("d",))
    S, P = jax.sharding.NamedSharding, jax.sharding.PartitionSpec
    rep = S(mesh, P())
    if method == "shift":
        trans = shift_transitions(p, dt, nd)
        split = S(mesh, P("d"))          # shard the sub-grid (heading) axis
        trans = ShiftTransitions(**{**trans.__dict__, "nk": jax.device_put(trans.nk, split),
                                    "shift": jax.device_put(trans.shift, split),
                                    "w": jax.device_put(trans.w, split), "c": jax.device_put(trans.c, split)})
    else:
        trans = general_transitions(p, p.grid.nodes(), dt)
        pad = (-p.grid.size) % nd        # shard the cell axis; padded cells are dropped below
        if pad:
            trans = GeneralTransitions(jnp.pad(trans.flat, ((0, 0), (0, 0), (0, pad))),
                                       jnp.pad(trans.w, ((0, 0), (0, 0), (0, pad))),
                                       jnp.pad(trans.c, ((0, 0), (0, pad))))
        cells3 = S(mesh, P(None, None, "d"))
        trans = GeneralTransitions(jax.device_put(trans.flat, cells3), jax.device_put(trans.w, cells3),
                                   jax.device_put(trans.c, S(mesh, P(None, "d"))))
    cells = p.grid.size
    V = jax.device_put(jnp.asarray(V0, dt), rep)
    pinned_d = jax.device_put(jnp.asarray(pinned), rep)
    g_d = jax.device_put(jnp.asarray(g, dt), rep)
    t_stencil = time.perf_counter() - t0
    v_max = float(p.v_max)

    @partial(jax.jit, static_argnums=(2,), out_shardings=(rep, rep))
    def run_block(V, trans, k):
        def body(_, carry):
            V, _r = carry
            best = trans.candidates(V)[:cells]
            best = jnp.minimum(best, jnp.asarray(v_max, dt))
            Vn = jax.lax.with_sharding_constraint(jnp.where(pinned_d, g_d, best), rep)
            return Vn, jnp.max(jnp.abs(Vn - V))
        return jax.lax.fori_loop(0, k, body, (V, jnp.asarray(jnp.inf, dt)))

    it, residual, history = 0, math.inf, []
    while it < p.max_iterations:
        k = min(block, p.max_iterations - it)
        V, r = run_block(V, trans, k)
        it += k
        residual = float(r)
        history.append(residual)
        if progress is not None:
            progress(it, residual)
        if residual < p.tolerance:
            break
    Vh = np.asarray(V).astype(np.float64).reshape(p.grid.shape)
    return ValueSolution(V=Vh, iterations=it, residual=residual, converged=residual < p.tolerance,
                         seconds=time.perf_counter() - t0, stencil_seconds=t_stencil, devices=nd,
                         peak_bytes_estimate=need, residuals=tuple(history), method=method)
