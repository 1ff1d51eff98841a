"""Regular state grids: bounds, points per axis, periodic axes.

Convention (used by the DP, the artifact and the runtime alike):
- a non-periodic axis with ``n`` points spans ``[lower, upper]`` inclusive, spacing
  ``(upper - lower) / (n - 1)``;
- a periodic axis (heading) with ``n`` points spans ``[lower, upper)``, spacing
  ``(upper - lower) / n``; node ``n`` is node ``0`` again.
Values are stored in C order, axis 0 slowest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """A regular grid. ``lower``/``upper`` are in the state's units (m, rad, m/s ...)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]

    def __post_init__(self):
        n = len(self.shape)
        if not (len(self.lower) == len(self.upper) == len(self.periodic) == n):
            raise ValueError("grid lower/upper/shape/periodic must have the same length")
        for i in range(n):
            if self.shape[i] < 2:
                raise ValueError(f"grid axis {i} needs at least 2 points, got {self.shape[i]}")
            if not self.upper[i] > self.lower[i]:
                raise ValueError(f"grid axis {i}: upper ({self.upper[i]}) must exceed lower ({self.lower[i]})")

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def spacing(self) -> np.ndarray:
        lo, hi, n = np.array(self.lower), np.array(self.upper), np.array(self.shape, float)
        return (hi - lo) / np.where(self.periodic, n, n - 1)

    @property
    def strides(self) -> np.ndarray:
        """Flat-index strides of C order."""
        s = np.ones(self.ndim, dtype=np.int64)
        for i in range(self.ndim - 2, -1, -1):
            s[i] = s[i + 1] * self.shape[i + 1]
        return s

    def axes(self) -> list[np.ndarray]:
        """Node coordinates per axis."""
        return [self.lower[i] + self.spacing[i] * np.arange(self.shape[i]) for i in range(self.ndim)]

    def nodes(self) -> np.ndarray:
        """All node coordinates, shape ``(size, ndim)``, C order."""
        mesh = np.meshgrid(*self.axes(), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=-1)

    def contains(self, points: np.ndarray, xp=np) -> "np.ndarray":
        """True where ``points`` (..., ndim) lie inside the bounds of every non-periodic axis."""
        lo = xp.asarray(self.lower)
        hi = xp.asarray(self.upper)
        per = xp.asarray(self.periodic)
        inside = (points >= lo) & (points <= hi)
        return xp.all(inside | per, axis=-1)

    def to_attrs(self) -> dict:
        return {"lower": np.asarray(self.lower, float), "upper": np.asarray(self.upper, float),
                "shape": np.asarray(self.shape, np.int64), "periodic": np.asarray(self.periodic, bool)}

    @classmethod
    def from_attrs(cls, attrs) -> "GridSpec":
        return cls(tuple(float(v) for v in attrs["lower"]), tuple(float(v) for v in attrs["upper"]),
                   tuple(int(v) for v in attrs["shape"]), tuple(bool(v) for v in attrs["periodic"]))
