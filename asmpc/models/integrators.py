"""Reference models with closed-form value functions, used to verify the DP compiler.

- SingleIntegrator: x' = u, |u_i| <= max_speed (min time to a ball: (|x| - r) / v).
- DoubleIntegrator: position p [m], velocity v [m/s], p' = v, v' = a, |a| <= max_accel
  (LQ: V = x'Px from the Riccati equation while the bounds are inactive).
"""

from __future__ import annotations

from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np


@dataclass(frozen=True)
class SingleIntegrator:
    dim: int = 1
    max_speed_mps: float = 1.0

    name: ClassVar[str] = "single_integrator"
    invariance: ClassVar[str] = "translation"
    heading_axes: ClassVar[tuple[int, ...]] = ()

    @property
    def translation_axes(self):
        return tuple(range(self.dim))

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

    def f(self, x, u, xp=np):
        return u + 0.0 * x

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

    def f(self, x, u, xp=np):
        return xp.stack([x[..., 1], u[..., 0] + 0.0 * x[..., 0]], axis=-1)

    def control_bounds(self):
        return np.array([-self.max_accel_mps2]), np.array([self.max_accel_mps2])

    def lipschitz_x(self) -> float:
        return 1.0

    def parameters(self) -> dict:
        return asdict(self)
