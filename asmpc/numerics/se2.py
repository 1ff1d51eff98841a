"""Planar rigid-motion helpers (SE(2)): angle wrapping and rotations. Angles in rad."""

from __future__ import annotations

import numpy as np


def wrap_angle(a, xp=np):
    """Wrap angles to [-pi, pi)."""
    return xp.mod(a + np.pi, 2.0 * np.pi) - np.pi


def rotate(x, y, angle, xp=np):
    """Rotate the planar vectors (x, y) by ``angle`` (rad, counter-clockwise)."""
    c, s = xp.cos(angle), xp.sin(angle)
    return c * x - s * y, s * x + c * y
