"""Formation patterns: slot offsets in the leader's frame, and the switch between two of them.

A pattern gives every vehicle a slot (along, lateral) [m] in the frame of the formation's
reference (the leader's slot, x along the track, y to its left). Vehicle 0 leads at (0, 0).

- ``TRIANGLE``: the leader ahead, the two followers 1.5 m behind and 1.2 m to either side
  (2.4 m wide: the wide survey pattern of thesis Fig. 6.10b);
- ``LINE``: single file along the track, 1.6 m apart; the order is fixed so that no two
  vehicles cross on the way: follower 1 (the left one) takes the place behind the leader,
  follower 2 (the right one) falls back behind it.

:func:`blend`: the slots of a place of the formation-pattern automaton
(:mod:`asmpc.online.automata.formation_pattern`) at a time: the pattern, or, while switching,
a *staggered* blend from one to the other over ``switch_s``: the along-track offsets move over
the first 75 % of it and the lateral ones over the last 75 % when the pattern narrows
(triangle -> line: the right follower has fallen back most of the way before the two followers
close in laterally), the other way round when it widens. Each axis moves at constant speed in
its phase, so the falling-back follower's reference speed is 0.5 − 1.7 / (0.75 switch_s) m/s
along the track (0.27 m/s at the default 10 s: above the unicycle's 0.2 m/s minimum). Over the
switch no two slots come closer than 1.6 m, the line's spacing (``min_slot_distance``, tested);
a plain linear blend gives 1.33 m.
"""

from __future__ import annotations

import numpy as np

from asmpc.online.automata.formation_pattern import PATTERN_OF

TRIANGLE = np.array([[0.0, 0.0], [-1.5, 1.2], [-1.5, -1.2]])
LINE = np.array([[0.0, 0.0], [-1.6, 0.0], [-3.2, 0.0]])
PATTERNS = {"triangle": TRIANGLE, "line": LINE}
#: a switch moves the along-track offsets over one part of it and the lateral ones over another,
#: overlapping: [0, 1 − STAGGER] and [STAGGER, 1] of switch_s (module doc)
STAGGER = 0.25


def pattern_width(slots, vehicle_radius_m: float, margin_m: float) -> float:
    """The free width [m] a pattern needs across the track: its lateral span, plus on each side
    the vehicle radius and the controller's obstacle margin."""
    y = np.asarray(slots, float)[:, 1]
    return float(y.max() - y.min() + 2.0 * (vehicle_radius_m + margin_m))


def blend(place: str, t_s, since_s: float, switch_s: float, patterns=None) -> np.ndarray:
    """Slots (n, 2) [m] of ``place`` at time(s) ``t_s`` (scalar: (n, 2); array (m,): (m, n, 2)),
    the place entered at ``since_s``: the linear blend of its (from, to) patterns."""
    pats = PATTERNS if patterns is None else patterns
    a, b = PATTERN_OF[place]
    A, B = np.asarray(pats[a], float), np.asarray(pats[b], float)
    t = np.asarray(t_s, float)
    if a == b:
        return np.broadcast_to(A, t.shape + A.shape).copy()
    return staggered(A, B, (t - since_s) / switch_s)


def phases(A, B) -> tuple[tuple[float, float], tuple[float, float]]:
    """The (start, end) fractions of a switch over which the along-track and the lateral offsets
    move: narrowing (B's lateral span smaller), along first; widening, lateral first."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    early, late = (0.0, 1.0 - STAGGER), (STAGGER, 1.0)
    narrowing = np.ptp(B[:, 1]) < np.ptp(A[:, 1])
    return (early, late) if narrowing else (late, early)


def staggered(A, B, s) -> np.ndarray:
    """Slots at switch fraction(s) ``s`` from pattern A to B: each axis blended linearly over its
    phase (:func:`phases`)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    s = np.asarray(s, float)[..., None]
    out = []
    for k, (lo, hi) in enumerate(phases(A, B)):
        f = np.clip((s - lo) / (hi - lo), 0.0, 1.0)
        out.append(A[:, k] + f * (B[:, k] - A[:, k]))
    return np.stack(out, -1)


blended_slots = blend


def min_slot_distance(A, B, samples: int = 201) -> float:
    """The smallest distance [m] between two slots over the switch from pattern A to B."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    P = staggered(A, B, np.linspace(0.0, 1.0, samples))
    d = np.linalg.norm(P[:, :, None, :] - P[:, None, :, :], axis=-1)
    n = A.shape[0]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return float(d.min())
