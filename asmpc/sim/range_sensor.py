"""The forward range sensor of thesis §6.5 (SPEC §8) and the contours built from its returns.

:class:`RangeSensor`: ``rays`` beams evenly spread over the aperture ±``aperture_deg``
(default ±45°) about the vehicle's x axis; one full sweep every ``sweep_period_s`` = T_rd
(default 5 s), taken at one instant from the pose given (the vehicle's motion during a
sweep is neglected). Each beam returns the exact distance along the ray to the nearest
circle it meets (ray-circle intersection, 0 if the sensor is inside a circle) when that
distance is at most ``max_range_m``; the returned range carries Gaussian noise of std
``noise_std_m`` (clipped at 0; a noisy range beyond ``max_range_m`` is dropped), and each hit is lost with probability ``dropout_p``. Noise
and dropouts come from the sensor's own seeded ``numpy.random.Generator``, which draws the
same numbers per sweep whatever is hit, so a seed fixes the whole sequence.

:class:`~asmpc.online.contours.ContourMap` (the contours built from the returns, on line) and
:class:`~asmpc.online.contours.RangeReturn` live in :mod:`asmpc.online.contours`; they are
re-exported here.

Angles in radians, counter-clockwise positive (left of the vehicle is a positive bearing);
lengths in metres; numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from asmpc.online.contours import Contour, ContourMap, RangeReturn  # noqa: F401  (re-exported)


@dataclass(frozen=True)
class RangeSensorConfig:
    """The sensor's settings (see the module docstring); ``from_table`` reads a TOML table."""

    aperture_deg: float = 45.0      # half-aperture: beams from -aperture to +aperture [deg]
    sweep_period_s: float = 5.0     # T_rd [s]
    max_range_m: float = 20.0
    rays: int = 91                  # beams per sweep (91 over ±45°: one per degree)
    noise_std_m: float = 0.0
    dropout_p: float = 0.0
    seed: int = 0

    def __post_init__(self):
        def bad(key, value, want):
            raise ValueError(f"range sensor: {key} = {value!r}: expected {want}")
        for key, low_open in (("aperture_deg", True), ("sweep_period_s", True), ("max_range_m", True),
                              ("noise_std_m", False)):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) \
                    or v < 0 or (low_open and v == 0):
                bad(key, v, "a finite number " + ("> 0" if low_open else ">= 0"))
        if self.aperture_deg > 180.0:
            bad("aperture_deg", self.aperture_deg, "at most 180 (a half-aperture)")
        if not isinstance(self.rays, int) or isinstance(self.rays, bool) or self.rays < 1:
            bad("rays", self.rays, "an integer >= 1")
        p = self.dropout_p
        if not isinstance(p, (int, float)) or isinstance(p, bool) or not (0.0 <= p <= 1.0):
            bad("dropout_p", p, "a probability in [0, 1]")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad("seed", self.seed, "an integer >= 0")

    @classmethod
    def from_table(cls, table: Optional[dict]) -> "RangeSensorConfig":
        """From a mapping with any of the field names as keys (unknown keys: ValueError)."""
        table = dict(table or {})
        known = set(cls.__dataclass_fields__)
        extra = sorted(set(table) - known)
        if extra:
            raise ValueError(f"range sensor: unknown key(s) {extra}; known: {sorted(known)}")
        return cls(**table)


class RangeSensor:
    """A forward range sensor (see the module docstring)."""

    def __init__(self, config: Optional[RangeSensorConfig] = None):
        self.config = config if config is not None else RangeSensorConfig()
        c = self.config
        half = math.radians(c.aperture_deg)
        self.bearings = np.linspace(-half, half, c.rays) if c.rays > 1 else np.zeros(1)
        self._rng = np.random.default_rng(c.seed)
        self.last_sweep_s: Optional[float] = None

    @property
    def period_s(self) -> float:
        """T_rd [s]."""
        return self.config.sweep_period_s

    def due(self, t: float) -> bool:
        """Whether a sweep is due at time ``t`` [s] (none yet, or T_rd since the last)."""
        return self.last_sweep_s is None or t >= self.last_sweep_s + self.config.sweep_period_s - 1e-9

    def true_ranges(self, pose, circles) -> np.ndarray:
        """Exact distance along every beam to the nearest circle (inf: no circle on the beam;
        0: the sensor is inside one), ignoring the maximum range. ``pose`` (x, y, ψ) [m, m,
        rad], ``circles`` (k, 3) of (x, y, r) [m]."""
        x, y, psi = (float(v) for v in pose[:3])
        circ = np.asarray(circles, dtype=float).reshape(-1, 3)
        out = np.full(self.bearings.shape, np.inf)
        if circ.size == 0:
            return out
        ang = psi + self.bearings
        ux, uy = np.cos(ang)[:, None], np.sin(ang)[:, None]          # (R, 1)
        fx, fy = x - circ[:, 0], y - circ[:, 1]                        # centre -> sensor, (K,)
        r = circ[:, 2]
        fn = np.hypot(fx, fy)
        b = fx * ux + fy * uy                                          # f·u, (R, K)
        # |f|² − r² and r² − (distance from the centre to the beam's line)², as products of
        # sums and differences (no cancellation for far, small circles)
        c = (fn - r) * (fn + r)                                        # (K,)
        perp = np.abs(fx * uy - fy * ux)                               # (R, K)
        disc = (r - perp) * (r + perp)
        inside = np.broadcast_to(c <= 0.0, disc.shape)
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
            # near root −b − sqrt(disc), written c / (−b + sqrt(disc)) (exact algebra, stable
            # when the circle is ahead: b < 0)
            q = -b + root
            near = np.where(b < 0.0, c / np.where(q > 0.0, q, np.nan), -b - root)
        hit = (disc >= 0.0) & (near >= 0.0) & ~inside
        dist = np.where(hit, near, np.inf)
        dist = np.where(inside, 0.0, dist)
        return dist.min(axis=1)

    def sweep(self, pose, circles, t: float) -> list:
        """One full sweep at time ``t`` [s] from ``pose`` (x, y, ψ): the :class:`RangeReturn` s
        of the beams that hit a circle within the maximum range, after dropouts, in bearing
        order (right to left)."""
        c = self.config
        true = self.true_ranges(pose, circles)
        noise = self._rng.standard_normal(true.shape) * c.noise_std_m
        keep = self._rng.random(true.shape) >= c.dropout_p
        self.last_sweep_s = float(t)
        x, y, psi = (float(v) for v in pose[:3])
        out = []
        for i in np.flatnonzero((true <= c.max_range_m) & keep):
            rng = max(0.0, float(true[i] + noise[i]))
            if rng > c.max_range_m:
                continue                        # the sensor reports nothing beyond its range
            a = psi + float(self.bearings[i])
            out.append(RangeReturn(float(self.bearings[i]), rng, (x + rng * math.cos(a), y + rng * math.sin(a)),
                                   float(t)))
        return out
