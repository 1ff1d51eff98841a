"""The model protocol and the running cost shared by all models."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np


@dataclass(frozen=True)
class ParameterRange:
    """The physical range a model declares for one of its parameters (checked at config time).

    ``low``/``high`` bound the value (``low_open``: strictly above ``low``); ``integer``:
    the value must be an integer; ``unit`` and ``meaning`` are shown in error messages.
    """

    low: float
    high: float
    unit: str = ""
    meaning: str = ""
    low_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        lo = f"{'>' if self.low_open else '>='} {self.low:g}"
        unit = f" {self.unit}" if self.unit else ""
        return f"{kind} {lo} and <= {self.high:g}{unit}"

    def admits(self, v) -> bool:
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high


class Model(Protocol):
    """What the compiler, simulator and runtime need to know about a vehicle model."""

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    state_units: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]
    control_units: ClassVar[tuple[str, ...]]
    #: "se2": invariant to planar translation and rotation (axes x, y, heading = 0, 1, 2);
    #: "translation": invariant to translation of every axis in ``translation_axes``.
    invariance: ClassVar[str]
    heading_axes: ClassVar[tuple[int, ...]]
    #: state axes f does not depend on (translation invariance); the DP exploits them
    translation_axes: ClassVar[tuple[int, ...]]

    #: parameter name -> its physical range (config-time validation, asmpc.config)
    parameter_ranges: ClassVar[dict[str, ParameterRange]]

    def f(self, x, u, xp=np): ...
    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...
    def state_limits(self) -> tuple[tuple[float, float], ...]: ...
    def rate_bounds(self, lower, upper) -> np.ndarray: ...
    def lipschitz_x(self) -> float: ...
    def parameters(self) -> dict: ...


@dataclass(frozen=True)
class QuadraticRunningCost:
    """Running cost ℓ(x, u) = time + Σ q_i x_i² + Σ r_i u_i²  [cost units per second].

    ``time`` > 0 with a target set gives a minimum-time-like problem (V ~ seconds to go);
    ``time`` = 0 with ``state`` weights gives an LQ problem. For SE(2)-invariant models the
    state weights must be zero: the stored cloud's running cost must not depend on pose.
    """

    time: float
    state: tuple[float, ...]
    control: tuple[float, ...]

    def __call__(self, x, u, xp=np):
        q = xp.asarray(self.state, dtype=x.dtype)
        r = xp.asarray(self.control, dtype=u.dtype)
        return self.time + xp.sum(q * x * x, axis=-1) + xp.sum(r * u * u, axis=-1)

    @property
    def depends_on_state(self) -> bool:
        return any(q != 0.0 for q in self.state)
