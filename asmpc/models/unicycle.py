"""The unicycle of the thesis's §5.6 (model (5.5)).

State (x [m], y [m], theta [rad]); controls (turn_rate u [rad/s], speed w [m/s]) with
|u| <= max_turn_rate and min_speed <= w <= max_speed. The thesis prints
x' = w sin(theta), y' = w cos(theta) (heading measured from the y axis); we use the usual
x' = w cos(theta), y' = w sin(theta) (heading from the x axis, counter-clockwise). The two
differ by a fixed rotation of the plane and give the same problem.
"""

from __future__ import annotations

from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np


@dataclass(frozen=True)
class Unicycle:
    min_speed_mps: float = 0.2
    max_speed_mps: float = 1.0
    max_turn_rate_radps: float = 1.0

    name: ClassVar[str] = "unicycle"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "rad")
    control_names: ClassVar[tuple[str, ...]] = ("turn_rate", "speed")
    control_units: ClassVar[tuple[str, ...]] = ("rad/s", "m/s")
    invariance: ClassVar[str] = "se2"
    heading_axes: ClassVar[tuple[int, ...]] = (2,)
    #: f does not depend on these state axes (the DP's shift fast path uses it)
    translation_axes: ClassVar[tuple[int, ...]] = (0, 1)

    def __post_init__(self):
        if not (0.0 <= self.min_speed_mps <= self.max_speed_mps and self.max_speed_mps > 0):
            raise ValueError("need 0 <= min_speed_mps <= max_speed_mps and max_speed_mps > 0")
        if not self.max_turn_rate_radps > 0:
            raise ValueError("max_turn_rate_radps must be > 0")

    def f(self, x, u, xp=np):
        th = x[..., 2]
        w = u[..., 1]
        return xp.stack([w * xp.cos(th), w * xp.sin(th), u[..., 0] + 0.0 * th], axis=-1)

    def control_bounds(self):
        return (np.array([-self.max_turn_rate_radps, self.min_speed_mps]),
                np.array([self.max_turn_rate_radps, self.max_speed_mps]))

    def lipschitz_x(self) -> float:
        """Lipschitz constant of f in x (Euclidean): |∂f/∂theta| = w <= max speed."""
        return float(self.max_speed_mps)

    def parameters(self) -> dict:
        return asdict(self)
