"""The JAX offline compiler: attainable clouds, value functions, artifacts.

Importing this package enables float64 in JAX (value functions and clouds are compared
against closed forms at 1e-9; see docs/precision.md for where float32 is allowed).
"""

import jax

jax.config.update("jax_enable_x64", True)

from asmpc.offline.cloud import Cloud, build_cloud, hausdorff_distance  # noqa: E402
from asmpc.offline.value import ValueProblem, ValueSolution, solve_value, problem_from_config  # noqa: E402
from asmpc.offline.build import build_tables, BuildResult  # noqa: E402

__all__ = ["Cloud", "build_cloud", "hausdorff_distance", "ValueProblem", "ValueSolution", "solve_value",
           "problem_from_config", "build_tables", "BuildResult"]
