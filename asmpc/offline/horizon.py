"""Finite-horizon value functions V_T as time-indexed tables (SPEC §6: V_T makes AS-MPC
equivalent to T-horizon MPC).

V_0 = g (terminal cost on the grid), V_{k+1} = min_u [c_h + V_k ∘ φ_h]. V_{jΔ} is stored
for j = 0..T/Δ (time to go jΔ). The runtime steps on V_{T-Δ}: the cloud covers the first
Δ of the horizon and V_{T-Δ} the rest, so cost(point) + V_{T-Δ}(point) is the T-horizon
cost of starting with that point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from asmpc.offline._x64 import float64
from asmpc.offline.transitions import general_transitions, shift_transitions
from asmpc.offline.value import ValueProblem, choose_method, initial_values


@dataclass(frozen=True)
class HorizonSolution:
    V: np.ndarray          # (J+1, *grid.shape): V[j] = value with time to go j * delta_s
    times_s: np.ndarray    # (J+1,) time to go of each table [s]
    seconds: float


def terminal_quadratic(grid, weights) -> np.ndarray:
    """g(e) = ½ Σ w_i e_i² on the grid nodes (headings already wrapped by the grid)."""
    nodes = grid.nodes()
    return 0.5 * np.sum(np.asarray(weights) * nodes ** 2, axis=1).reshape(grid.shape)


@float64
def solve_finite_horizon(p: ValueProblem, terminal: np.ndarray, horizon_s: float, delta_s: float,
                         method: str = "auto") -> HorizonSolution:
    """V_jΔ for j = 0 .. horizon_s / delta_s by backward DP with step ``p.dt_s``."""
    t0 = time.perf_counter()
    steps_per_delta = int(round(delta_s / p.dt_s))
    J = int(round(horizon_s / delta_s))
    if abs(steps_per_delta * p.dt_s - delta_s) > 1e-9 or abs(J * delta_s - horizon_s) > 1e-9:
        raise ValueError(f"the horizon ({horizon_s} s) must be a multiple of Δ ({delta_s} s), and Δ a "
                         f"multiple of the DP step ({p.dt_s} s)")
    dt = jnp.float64 if p.dtype == "float64" else jnp.float32
    method = choose_method(p, method)
    trans = shift_transitions(p, dt) if method == "shift" else general_transitions(p, p.grid.nodes(), dt)
    _, pinned, g = initial_values(p)
    cells = p.grid.size
    V = jnp.asarray(np.where(pinned, g, np.asarray(terminal, float).ravel()), dt)
    pinned_d, g_d = jnp.asarray(pinned), jnp.asarray(g, dt)

    @partial(jax.jit, static_argnums=(2,))
    def advance(V, trans, k):
        def body(_, V):
            best = jnp.minimum(trans.candidates(V)[:cells], jnp.asarray(p.v_max, dt))
            return jnp.where(pinned_d, g_d, best)
        return jax.lax.fori_loop(0, k, body, V)

    out = [np.asarray(V)]
    for _ in range(J):
        V = advance(V, trans, steps_per_delta)
        out.append(np.asarray(V))
    tables = np.stack(out).astype(np.float64).reshape((J + 1,) + p.grid.shape)
    return HorizonSolution(tables, delta_s * np.arange(J + 1), time.perf_counter() - t0)
