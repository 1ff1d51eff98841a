"""What one AS-MPC step returns: the decision and why."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


class Status(str, enum.Enum):
    """Outcome of a step. Anything but OK / BUDGET_EXCEEDED carries the fallback decision."""
    OK = "ok"                              # best cloud point chosen
    BUDGET_EXCEEDED = "budget_exceeded"    # budget ran out: best of the points evaluated so far
    INVALID_STATE = "invalid_state"        # state has the wrong shape or is NaN / infinite
    INVALID_TARGET = "invalid_target"      # target has the wrong shape or is NaN / infinite
    INVALID_OBSTACLES = "invalid_obstacles"  # obstacles not a list of finite (x, y, r >= 0)
    OUT_OF_TABLE = "out_of_table"          # state relative to target is outside the value grid
    ALL_BLOCKED = "all_blocked"            # every cloud path enters an obstacle: the clearest is flown
    UNREACHABLE = "unreachable"            # every remaining point has V = v_max
    INTERNAL_ERROR = "internal_error"      # unexpected exception, caught (message says which)


@dataclass(frozen=True)
class Decision:
    """The control to apply over the next Δ and what it is expected to achieve.

    ``controls`` (K, m) is applied piecewise constant, ``segment_s`` seconds each.
    ``predicted_state`` is the world-frame state at t0 + Δ (NaN if unknown).
    ``value`` = running cost of the chosen path + V at its end point (cost units; inf for a
    fallback). ``index`` is the cloud point chosen (-1 for a fallback).

    Fallback (documented behaviour): the artifact's fallback sequence (config
    ``runtime.fallback_control`` held for Δ; the unicycle default is straight ahead at the
    minimum speed) with the status saying why. Except ALL_BLOCKED: there the cloud path with
    the largest clearance to the obstacles is flown (``index`` >= 0, ``value`` inf), since
    "straight ahead" would drive into what blocked every path.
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

    @property
    def is_fallback(self) -> bool:
        return self.status not in (Status.OK, Status.BUDGET_EXCEEDED)
