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


@dataclass(frozen=True)
class Symmetry:
    """What the runtime may move a stored cloud by, and which state axes select a cloud.

    ``kind``: "se2" -- f is invariant to planar translation and rotation of the pose axes
    ``pose_axes`` = (x, y, heading) state indices; the cloud is stored once per slice in the
    body frame and rotated/translated to the sampled pose on line. "translation" -- invariant
    to translating ``pose_axes`` only. "none" -- no invariance (the runtime cannot fly it).
    ``velocity_axes``: the state axes that break the invariance (body velocities u, r of a
    dynamic AUV): the attainable set depends on them, so clouds are stored for a grid of
    their initial values (slices) and chosen on line (SPEC §4). Every state axis is either a
    pose axis or a velocity axis for an "se2" model.
    """

    kind: str
    pose_axes: tuple[int, ...] = ()
    velocity_axes: tuple[int, ...] = ()

    @property
    def heading_axis(self) -> int | None:
        return self.pose_axes[2] if self.kind == "se2" else None


class Model(Protocol):
    """What the compiler, simulator and runtime need to know about a vehicle model (protocol v2).

    ``f(x, u, d, xp)``: the state derivative [SI units/s] for states ``x`` (..., n), controls
    ``u`` (..., m) and a disturbance ``d`` (..., len(disturbance_names)) or None (= zero):
    for planar vehicles the ocean current in the world frame (east, north) [m/s], entering
    the kinematics as a drift (body velocities are relative to the water). Written once over
    the array namespace ``xp`` (numpy or jax.numpy).
    """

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
    #: the structured symmetry (replaces ``invariance``, which stays as its ``kind``)
    symmetry: ClassVar[Symmetry]
    #: names of the disturbance components of ``d`` (planar vehicles: current_x, current_y [m/s])
    disturbance_names: ClassVar[tuple[str, ...]]
    #: parameter name -> why a model error may not scale it (actuator limits, lags, integers);
    #: every other parameter is perturbable (asmpc.models.perturb)
    unperturbed_parameters: ClassVar[dict[str, str]]

    def f(self, x, u, d=None, xp=np): ...
    def control_epsilon(self, levels_per_axis) -> float: ...
    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...
    def state_limits(self) -> tuple[tuple[float, float], ...]: ...
    def rate_bounds(self, lower, upper) -> np.ndarray: ...
    def lipschitz_x(self) -> float: ...
    def parameters(self) -> dict: ...


def box_levels(lower, upper, levels) -> list[np.ndarray]:
    """Ω_ε per axis: ``levels[i]`` evenly spaced values over [lower_i, upper_i] (vertices
    included; one level is the midpoint)."""
    return [np.linspace(lower[i], upper[i], levels[i]) if levels[i] > 1 else np.array([0.5 * (lower[i] + upper[i])])
            for i in range(len(levels))]


def half_spacing(lower, upper, levels) -> np.ndarray:
    """Half the spacing of Ω_ε per control axis: the covering radius of each axis's levels."""
    return np.array([(upper[i] - lower[i]) / (2 * (levels[i] - 1)) if levels[i] > 1 else (upper[i] - lower[i]) / 2
                     for i in range(len(levels))], dtype=float)


def unit_gain_epsilon(lower, upper, levels) -> float:
    """ε of Prop. 5.5.1 for an f affine in u with unit gains (|f(u) - f(u')| = |u - u'|):
    the Euclidean covering radius of Ω_ε."""
    return float(np.sqrt(np.sum(np.square(half_spacing(lower, upper, levels)))))


def current_of(d, xp, like):
    """(cx, cy) of a disturbance ``d`` (..., 2) [m/s], zeros when None."""
    if d is None:
        z = 0.0 * like
        return z, z
    return d[..., 0] + 0.0 * like, d[..., 1] + 0.0 * like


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
