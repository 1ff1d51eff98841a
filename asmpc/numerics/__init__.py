"""Numerical kernels shared by the offline compiler (under JAX) and the runtime (numpy).

Every function takes the array namespace ``xp`` (``numpy`` or ``jax.numpy``) so that the
same code runs in both worlds (architecture rule 2). This package imports numpy only.
"""

from asmpc.numerics.grid import GridSpec
from asmpc.numerics.simplex import SimplexInterpolator, simplex_interpolate
from asmpc.numerics.se2 import wrap_angle, rotate
from asmpc.numerics.integrate import rk4_step, rk4_integrate

__all__ = ["GridSpec", "SimplexInterpolator", "simplex_interpolate", "wrap_angle", "rotate",
           "rk4_step", "rk4_integrate"]
