"""What one AS-MPC step returns: the decision and why."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


class Status(str, enum.Enum):
    """Outcome of a step. Anything but OK / BUDGET_EXCEEDED / MARGIN_RELAXED carries the
    fallback decision."""
    OK = "ok"                              # best cloud point chosen, within the budget
    BUDGET_EXCEEDED = "budget_exceeded"    # budget ran out: best of the points / obstacles processed so far
    MARGIN_RELAXED = "margin_relaxed"      # no path kept the clearance margin: best path clear of the radii
    INVALID_STATE = "invalid_state"        # state is not n real finite numbers (see online/inputs.py)
    INVALID_TARGET = "invalid_target"      # target is not 3 real finite numbers
    INVALID_OBSTACLES = "invalid_obstacles"  # obstacles not an iterable of finite (x, y, r >= 0) triples
    INVALID_CURRENT = "invalid_current"    # current estimate not 2 finite numbers within Controller.MAX_CURRENT_MPS
    INVALID_FORMATION = "invalid_formation"  # formation attractors not an iterable of finite (x, y, weight >= 0)
    INSIDE_OBSTACLE = "inside_obstacle"    # the vehicle is inside an on-line obstacle: the escape path is flown
    OUT_OF_TABLE = "out_of_table"          # state relative to target is outside the value grid
    ALL_BLOCKED = "all_blocked"            # every cloud path enters an obstacle: the clearest is flown
    UNREACHABLE = "unreachable"            # every remaining point has V = v_max
    INTERNAL_ERROR = "internal_error"      # unexpected exception, caught (message says which)


@dataclass(frozen=True)
class Decision:
    """The control to apply until the next step and what it is expected to achieve.

    ``controls`` (K', m), K' <= K, is applied piecewise constant, ``segment_s`` seconds each,
    for ``hold_s`` seconds in all (Δ, or less: the chosen path enters the target set
    part-way, or the controller replans every ``runtime.replan_s``; the last segment is then
    cut). ``predicted_state`` is the world-frame state at t0 + ``hold_s`` (NaN if unknown).
    ``value`` = J of the chosen path: its running cost + V at its end point (+ the detour and
    barrier costs of on-line obstacles), or its running cost up to entry into the target set
    (cost units; inf for a fallback). ``index`` is the cloud point chosen, in the artifact's
    order (-1 for a fallback). ``margin_relaxed``: no path kept the full obstacle margin;
    status MARGIN_RELAXED (or BUDGET_EXCEEDED, which takes precedence) and the message say
    how much was kept.

    Fallback (documented behaviour): the artifact's fallback sequence (config
    ``runtime.fallback_control`` held for Δ; the unicycle default is straight ahead at the
    minimum speed) with the status saying why. Except ALL_BLOCKED: there the cloud path with
    the largest clearance to the obstacles is flown (``index`` >= 0, ``value`` inf), since
    "straight ahead" would drive into what blocked every path. And INSIDE_OBSTACLE (the
    vehicle is closer than r to the centre of an on-line obstacle): the cloud path whose end
    point is clearest of every obstacle in reach (largest smallest distance-to-edge), ties
    broken by the clearance along the path, is flown (``index`` >= 0, ``value`` inf): the
    quickest way out, where straight ahead may go deeper.
    """
    controls: np.ndarray
    segment_s: float
    predicted_state: np.ndarray
    value: float
    index: int
    status: Status
    elapsed_us: float
    evaluated: int = 0
    message: str = ""
    duration_s: float | None = None       # how long to apply ``controls`` [s]; None: all of them
    margin_relaxed: bool = False           # the obstacle margin was dropped for this decision
    #: with ``margin_relaxed``: the clearance margin the chosen path still keeps from the known
    #: obstacles [m] (half or a quarter of the margin, or 0); None otherwise
    clearance_kept_m: float | None = None

    @property
    def hold_s(self) -> float:
        """Time to apply the decision before the next step [s]: ``duration_s``, or every
        segment of ``controls``. Shorter than Δ when the chosen path enters the target set
        part-way (only the controls up to entry are kept) or when the controller replans
        every ``replan_s`` < Δ. Control j applies over [j, j + 1) × segment_s, cut at hold_s."""
        return float(len(self.controls) * self.segment_s if self.duration_s is None else self.duration_s)

    @property
    def is_fallback(self) -> bool:
        return self.status not in (Status.OK, Status.BUDGET_EXCEEDED, Status.MARGIN_RELAXED)
