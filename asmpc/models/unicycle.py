"""The unicycle of the thesis's §5.6 (model (5.5)).

State (x [m], y [m], theta [rad]); controls (turn_rate u [rad/s], speed w [m/s]) with
|u| <= max_turn_rate and min_speed <= w <= max_speed. The thesis prints
x' = w sin(theta), y' = w cos(theta) (heading measured from the y axis); we use the usual
x' = w cos(theta), y' = w sin(theta) (heading from the x axis, counter-clockwise). The two
differ by a fixed rotation of the plane and give the same problem.

Model error (``[plant] parameter_scale``, ``model_error``; asmpc.models.perturb): all three
parameters are perturbable. The unicycle has no dynamic coefficients: its speed and
turn-rate envelope *is* the vehicle's capability (the kinematic reduction of an AUV takes
them from its steady states), so a scaled plant is a vehicle that is slower or faster, or
turns tighter or wider, than planned; the plant's actuator limits are the perturbed bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np

from asmpc.models.base import ParameterRange, Symmetry, current_of, unit_gain_epsilon

#: the largest mission area a value grid may span [m] (a grid is over the pose relative to the target)
MAX_RANGE_M = 1.0e5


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
    symmetry: ClassVar[Symmetry] = Symmetry("se2", (0, 1, 2), ())
    disturbance_names: ClassVar[tuple[str, ...]] = ("current_x", "current_y")
    heading_axes: ClassVar[tuple[int, ...]] = (2,)
    #: f does not depend on these state axes (the DP's shift fast path uses it)
    translation_axes: ClassVar[tuple[int, ...]] = (0, 1)
    #: physical ranges of the parameters (an AUV: tens of m/s at most, a few rad/s of turn)
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "min_speed_mps": ParameterRange(0.0, 50.0, "m/s", "α, the slowest forward speed"),
        "max_speed_mps": ParameterRange(0.0, 50.0, "m/s", "the fastest forward speed", low_open=True),
        "max_turn_rate_radps": ParameterRange(0.0, 10.0, "rad/s", "|turn rate| bound", low_open=True),
    }
    #: none: every parameter may be scaled by a model error (module docstring)
    unperturbed_parameters: ClassVar[dict[str, str]] = {}

    def __post_init__(self):
        for k, r in self.parameter_ranges.items():
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not r.admits(v):
                raise ValueError(f"{k} = {v!r}: expected {r.describe()}")
        if not self.min_speed_mps <= self.max_speed_mps:
            raise ValueError(f"min_speed_mps = {self.min_speed_mps!r}: expected <= max_speed_mps "
                             f"({self.max_speed_mps!r})")

    def f(self, x, u, d=None, xp=np):
        """(w cos θ + c_x, w sin θ + c_y, turn rate); ``d`` = current (c_x, c_y) [m/s] or None."""
        th = x[..., 2]
        w = u[..., 1]
        cx, cy = current_of(d, xp, th)
        return xp.stack([w * xp.cos(th) + cx, w * xp.sin(th) + cy, u[..., 0] + 0.0 * th], axis=-1)

    def control_epsilon(self, levels_per_axis) -> float:
        """ε of Prop. 5.5.1: f is affine in (turn rate, speed) with unit gains."""
        lo, hi = self.control_bounds()
        return unit_gain_epsilon(lo, hi, levels_per_axis)

    def control_bounds(self):
        return (np.array([-self.max_turn_rate_radps, self.min_speed_mps]),
                np.array([self.max_turn_rate_radps, self.max_speed_mps]))

    def state_limits(self):
        """Where a value grid's bounds may lie: ±100 km of position, ±2π of heading."""
        return ((-MAX_RANGE_M, MAX_RANGE_M), (-MAX_RANGE_M, MAX_RANGE_M), (-2 * math.pi, 2 * math.pi))

    def rate_bounds(self, lower, upper):
        """max |dx_i/dt| over any state and the control bounds: speed, speed, turn rate."""
        v = max(abs(self.min_speed_mps), abs(self.max_speed_mps))
        return np.array([v, v, self.max_turn_rate_radps])

    def lipschitz_x(self) -> float:
        """Lipschitz constant of f in x (Euclidean): |∂f/∂theta| = w <= max speed."""
        return float(self.max_speed_mps)

    def parameters(self) -> dict:
        return asdict(self)
