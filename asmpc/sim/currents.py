"""Ocean-current fields for the plant (the scenario's ``[current]`` table).

A field gives the current ``(c_x, c_y)`` [m/s] in the WORLD frame at a position and the
field's present time; ``direction`` is the direction the water flows TO (counter-clockwise
from the x axis), so a current of speed V and direction β is V (cos β, sin β).

- ``constant``: V and β fixed.
- ``gauss_markov``: a first-order Gauss–Markov speed and, independently, direction:
  dV = −μ (V − V̄) dt + σ dW, clamped to [V_min, V_max] after every step, and
  dβ = −μ_β (β − β̄) dt + σ_β dW_β, clamped to [β_min, β_max]. With V̄ = 0 this is the
  V̇c = −μ Vc + w of Fossen's handbook; here the mean V̄ is ``speed_mps`` (β̄ is
  ``direction_rad``), the process starts at its mean, and each plant step of length h uses
  the exact discretisation  V ← V̄ + e^{−μh}(V − V̄) + σ sqrt((1 − e^{−2μh}) / (2μ)) ξ
  (μ = 0: a random walk, variance σ² h), ξ ~ N(0, 1) from the field's own seeded
  ``numpy.random.Generator``. Unclamped, the stationary law is N(V̄, σ² / (2μ)).
  The field is held constant over one plant step (zero-order hold in time).
- optional linear shear (both kinds): the speed at (x, y) is V(t) + k (s − s₀) with s = y
  (``shear_axis = "y"``) or x, k = ``shear_per_s`` [(m/s)/m], s₀ = ``shear_origin_m``; the
  direction is unchanged (a negative total speed flows the other way). The clamp applies to
  the temporal process V(t), not to the sheared value.
"""

from __future__ import annotations

import math

import numpy as np


class CurrentField:
    """Base: no current. ``advance(h)`` moves the field's time by one plant step;
    ``at(x, y)`` is the current there now; ``mean_at(x, y)`` the field's mean there (what a
    controller told the "mean" estimate receives)."""

    kind = "none"

    def advance(self, h: float) -> None:
        pass

    def speed_direction(self) -> tuple[float, float]:
        return 0.0, 0.0

    def _shear(self, x, y):
        return 0.0

    def at(self, x: float, y: float) -> tuple[float, float]:
        v, b = self.speed_direction()
        v = v + self._shear(x, y)
        return v * math.cos(b), v * math.sin(b)

    def mean_at(self, x: float, y: float) -> tuple[float, float]:
        return self.at(x, y)


class ConstantCurrent(CurrentField):
    kind = "constant"

    def __init__(self, speed_mps: float, direction_rad: float, shear_axis: str = "none",
                 shear_per_s: float = 0.0, shear_origin_m: float = 0.0):
        self.speed, self.direction = float(speed_mps), float(direction_rad)
        self.shear_axis, self.shear_per_s, self.shear_origin_m = shear_axis, float(shear_per_s), float(shear_origin_m)

    def speed_direction(self):
        return self.speed, self.direction

    def _shear(self, x, y):
        if self.shear_axis == "none" or self.shear_per_s == 0.0:
            return 0.0
        s = y if self.shear_axis == "y" else x
        return self.shear_per_s * (s - self.shear_origin_m)


def _ou_coefficients(mu: float, sigma: float, h: float) -> tuple[float, float]:
    """(a, b) of the exact step X ← m + a (X − m) + b ξ of dX = −μ (X − m) dt + σ dW."""
    if mu * h < 1e-12:
        return 1.0 - mu * h, sigma * math.sqrt(h)
    a = math.exp(-mu * h)
    return a, sigma * math.sqrt(-math.expm1(-2.0 * mu * h) / (2.0 * mu))


class GaussMarkovCurrent(ConstantCurrent):
    kind = "gauss_markov"

    def __init__(self, speed_mps, direction_rad, mu_per_s, sigma, speed_min_mps, speed_max_mps,
                 direction_mu_per_s, direction_sigma, direction_min_rad, direction_max_rad, seed: int = 0,
                 shear_axis="none", shear_per_s=0.0, shear_origin_m=0.0):
        super().__init__(speed_mps, direction_rad, shear_axis, shear_per_s, shear_origin_m)
        self.mean_speed, self.mean_direction = float(speed_mps), float(direction_rad)
        self.mu, self.sigma = float(mu_per_s), float(sigma)
        self.vmin, self.vmax = float(speed_min_mps), float(speed_max_mps)
        self.mu_b, self.sigma_b = float(direction_mu_per_s), float(direction_sigma)
        self.bmin, self.bmax = float(direction_min_rad), float(direction_max_rad)
        self.rng = np.random.default_rng(int(seed))
        self._coef: dict = {}

    def advance(self, h: float) -> None:
        c = self._coef.get(h)
        if c is None:
            c = self._coef[h] = (_ou_coefficients(self.mu, self.sigma, h), _ou_coefficients(self.mu_b, self.sigma_b, h))
        (a, b), (ab, bb) = c
        xi = self.rng.standard_normal(2)
        v = self.mean_speed + a * (self.speed - self.mean_speed) + b * xi[0]
        d = self.mean_direction + ab * (self.direction - self.mean_direction) + bb * xi[1]
        self.speed = min(max(v, self.vmin), self.vmax)
        self.direction = min(max(d, self.bmin), self.bmax)

    def mean_at(self, x, y):
        v = self.mean_speed + self._shear(x, y)
        return v * math.cos(self.mean_direction), v * math.sin(self.mean_direction)


def make_field(cfg) -> CurrentField:
    """The field of a :class:`asmpc.config.CurrentConfig` (None or kind "none": no current)."""
    if cfg is None or cfg.kind == "none":
        return CurrentField()
    shear = dict(shear_axis=cfg.shear_axis, shear_per_s=cfg.shear_per_s, shear_origin_m=cfg.shear_origin_m)
    if cfg.kind == "constant":
        return ConstantCurrent(cfg.speed_mps, cfg.direction_rad, **shear)
    if cfg.kind == "gauss_markov":
        return GaussMarkovCurrent(cfg.speed_mps, cfg.direction_rad, cfg.mu_per_s, cfg.sigma, cfg.speed_min_mps,
                                  cfg.speed_max_mps, cfg.direction_mu_per_s, cfg.direction_sigma,
                                  cfg.direction_min_rad, cfg.direction_max_rad, cfg.seed, **shear)
    raise ValueError(f"unknown current kind {cfg.kind!r}")
