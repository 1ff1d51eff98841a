"""Reference models with closed-form value functions, used to verify the DP compiler.

- SingleIntegrator: x' = u, |u_i| <= max_speed (min time to a ball: (|x| - r) / v).
- DoubleIntegrator: position p [m], velocity v [m/s], p' = v, v' = a, |a| <= max_accel
  (LQ: V = x'Px from the Riccati equation while the bounds are inactive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np

from asmpc.models.base import ParameterRange, Symmetry, unit_gain_epsilon
from asmpc.models.perturb import INTEGER_COUNT

_MAX_RANGE = 1.0e5     # the largest extent a value grid may span per axis (m, m/s)


def _check(model):
    for k, r in model.parameter_ranges.items():
        v = getattr(model, k)
        ok_type = isinstance(v, int) if r.integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type or not math.isfinite(v) or not r.admits(v):
            raise ValueError(f"{k} = {v!r}: expected {r.describe()}")


@dataclass(frozen=True)
class SingleIntegrator:
    dim: int = 1
    max_speed_mps: float = 1.0

    name: ClassVar[str] = "single_integrator"
    invariance: ClassVar[str] = "translation"
    heading_axes: ClassVar[tuple[int, ...]] = ()
    disturbance_names: ClassVar[tuple[str, ...]] = ()
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "dim": ParameterRange(1, 8, "", "number of axes", integer=True),
        "max_speed_mps": ParameterRange(0.0, 50.0, "m/s", "|velocity| bound per axis", low_open=True),
    }
    #: model error: max_speed_mps (the capability, as for the unicycle) is perturbable, dim is not
    unperturbed_parameters: ClassVar[dict[str, str]] = {"dim": "the number of axes, " + INTEGER_COUNT}

    def __post_init__(self):
        _check(self)

    def state_limits(self):
        return ((-_MAX_RANGE, _MAX_RANGE),) * self.dim

    def rate_bounds(self, lower, upper):
        return np.full(self.dim, float(self.max_speed_mps))

    @property
    def translation_axes(self):
        return tuple(range(self.dim))

    @property
    def symmetry(self) -> Symmetry:
        return Symmetry("translation", tuple(range(self.dim)), ())

    @property
    def state_names(self):
        return tuple(f"x{i}" for i in range(self.dim))

    @property
    def state_units(self):
        return ("m",) * self.dim

    @property
    def control_names(self):
        return tuple(f"v{i}" for i in range(self.dim))

    @property
    def control_units(self):
        return ("m/s",) * self.dim

    def f(self, x, u, d=None, xp=np):
        """x' = u (no disturbance input: ``d`` is ignored)."""
        return u + 0.0 * x

    def control_epsilon(self, levels_per_axis) -> float:
        lo, hi = self.control_bounds()
        return unit_gain_epsilon(lo, hi, levels_per_axis)

    def control_bounds(self):
        v = self.max_speed_mps
        return np.full(self.dim, -v), np.full(self.dim, v)

    def lipschitz_x(self) -> float:
        return 0.0

    def parameters(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DoubleIntegrator:
    max_accel_mps2: float = 1.0

    name: ClassVar[str] = "double_integrator"
    state_names: ClassVar[tuple[str, ...]] = ("p", "v")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m/s")
    control_names: ClassVar[tuple[str, ...]] = ("a",)
    control_units: ClassVar[tuple[str, ...]] = ("m/s^2",)
    invariance: ClassVar[str] = "none"
    heading_axes: ClassVar[tuple[int, ...]] = ()
    translation_axes: ClassVar[tuple[int, ...]] = (0,)
    symmetry: ClassVar[Symmetry] = Symmetry("none", (), (1,))
    disturbance_names: ClassVar[tuple[str, ...]] = ()
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "max_accel_mps2": ParameterRange(0.0, 100.0, "m/s^2", "|acceleration| bound", low_open=True),
    }
    #: model error: max_accel_mps2 (the capability) is perturbable
    unperturbed_parameters: ClassVar[dict[str, str]] = {}

    def __post_init__(self):
        _check(self)

    def state_limits(self):
        return ((-_MAX_RANGE, _MAX_RANGE), (-100.0, 100.0))

    def rate_bounds(self, lower, upper):
        """|p'| = |v| <= the grid's largest |v|; |v'| <= max_accel."""
        return np.array([max(abs(lower[1]), abs(upper[1])), float(self.max_accel_mps2)])

    def f(self, x, u, d=None, xp=np):
        """(v, a) (no disturbance input: ``d`` is ignored)."""
        return xp.stack([x[..., 1], u[..., 0] + 0.0 * x[..., 0]], axis=-1)

    def control_epsilon(self, levels_per_axis) -> float:
        lo, hi = self.control_bounds()
        return unit_gain_epsilon(lo, hi, levels_per_axis)

    def control_bounds(self):
        return np.array([-self.max_accel_mps2]), np.array([self.max_accel_mps2])

    def lipschitz_x(self) -> float:
        return 1.0

    def parameters(self) -> dict:
        return asdict(self)
