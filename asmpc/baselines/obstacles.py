"""Obstacle constraints of Fig. 4.11, kept simple: an axis-aligned square obstacle becomes, once
detected, one half-plane on the vehicle's predicted positions.

Detection: the vehicle is within ``detect_m`` [m] of the square and has not yet passed it
(along its direction of travel t̂, t̂·(p − c) ≤ h + margin). The half-plane is the face of the
square parallel to the travel direction on the vehicle's side (the side of the centre line
through the obstacle that the vehicle is on), pushed out by ``margin_m``:
    n̂·p ≥ n̂·c + h + margin, written for the QP as (−n̂)·p ≤ −(n̂·c + h + margin).
It applies to the predicted steps whose reference position is beside the square (along t̂,
within h + margin of its centre, :func:`steps_beside`): a vehicle is not asked to be clear of
the obstacle before it gets there, so the constraint is feasible when it is first switched on.
So vehicles on either side of the obstacle pass it on their own side (a two-vehicle formation
splits around it, keeping its lateral slots). The constraint is released once the vehicle is past.
"""

from __future__ import annotations

import numpy as np

_FACES = (np.array([1.0, 0.0]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.0, -1.0]))


def distance_to_square(p, obs) -> float:
    """Euclidean distance [m] from point p to the square (0 inside)."""
    d = np.maximum(np.abs(np.asarray(p, float) - (obs.x, obs.y)) - obs.half_side_m, 0.0)
    return float(np.hypot(*d))


def inside_square(p, obs, pad_m: float = 0.0) -> bool:
    return bool(np.all(np.abs(np.asarray(p, float) - (obs.x, obs.y)) < obs.half_side_m + pad_m))


def square_halfplane(p, heading, obs):
    """(n (2,), b [m]) with the constraint n·p ≤ b, or None when the obstacle is not (or no longer)
    relevant. p: the vehicle's position [m]; heading: its direction of travel (any length)."""
    p = np.asarray(p, float)
    t = np.asarray(heading, float)
    nt = np.linalg.norm(t)
    t = np.array([1.0, 0.0]) if nt == 0 else t / nt
    c = np.array([obs.x, obs.y])
    h, m = obs.half_side_m, obs.margin_m
    if distance_to_square(p, obs) > obs.detect_m or t @ (p - c) > h + m:
        return None
    side = sorted(_FACES, key=lambda n: abs(n @ t))[:2]          # the two faces parallel to travel
    n = max(side, key=lambda n: n @ (p - c))                     # the one on the vehicle's side
    return -n, -(n @ c + h + m)


def steps_beside(ref_positions, heading, obs) -> np.ndarray:
    """Boolean mask over predicted steps: the reference position (N, 2) [m] is within h + margin
    of the square's centre along the travel direction."""
    t = np.asarray(heading, float)
    nt = np.linalg.norm(t)
    t = np.array([1.0, 0.0]) if nt == 0 else t / nt
    along = (np.asarray(ref_positions, float) - (obs.x, obs.y)) @ t
    return np.abs(along) <= obs.half_side_m + obs.margin_m
