"""The JAX offline compiler: attainable clouds, value functions, artifacts.

The compiler computes in float64 (value functions and clouds are compared against closed
forms at 1e-9; see docs/precision.md for where float32 is allowed). Importing this package
does not switch ``jax_enable_x64`` on for the process: every public entry point runs in its
own float64 scope (asmpc.offline._x64).
"""

from asmpc.offline.cloud import Cloud, build_cloud, hausdorff_distance
from asmpc.offline.value import ValueProblem, ValueSolution, solve_value, problem_from_config
from asmpc.offline.build import build_tables, BuildResult

__all__ = ["Cloud", "build_cloud", "hausdorff_distance", "ValueProblem", "ValueSolution", "solve_value",
           "problem_from_config", "build_tables", "BuildResult"]
