"""float64 for the offline compiler without a process-wide side effect.

Importing :mod:`asmpc.offline` leaves ``jax_enable_x64`` as the process set it. Each public
entry point of the compiler (build_tables, build_cloud, integrate_sequences,
hausdorff_distance, solve_value, solve_finite_horizon, the transition builders) runs inside
a ``jax.enable_x64(True)`` scope, so it computes in float64 exactly as before (values are
compared with closed forms at 1e-9; docs/precision.md), and the caller's JAX code keeps its
own setting. Results come back as numpy arrays or float64 jax arrays.
"""

from __future__ import annotations

import functools

import jax


def _scope():
    ctx = getattr(jax, "enable_x64", None)          # jax >= 0.4.36: a config context manager
    if ctx is not None:
        return ctx(True)
    from jax.experimental import enable_x64          # older jax
    return enable_x64()


def float64(fn):
    """Run ``fn`` with jax_enable_x64 on, restoring the caller's setting afterwards."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _scope():
            return fn(*args, **kwargs)
    return wrapper
