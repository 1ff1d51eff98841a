"""A vehicle's held plan in the formation loops (asmpc_formation, passage): what a decision gives
it, and how its plant flies it over one clock period.

A plan is ``(t0, controls (K, m), segment_s, hold_s, end)``: decided at t0 [s], control j applies
over [t0 + j·segment_s, t0 + (j + 1)·segment_s) (the last one until the next decision), ``end`` the
predicted end position (x, y) [m] (what the packet announces as intent) or None.
"""

from __future__ import annotations

import numpy as np


def plan_from(d, t: float, last_control, delta_s: float) -> tuple:
    """The plan of Decision ``d`` taken at ``t`` [s]; a decision with nothing to fly keeps
    ``last_control`` (m,) for Δ = ``delta_s`` [s], with no announced end."""
    ctl = np.asarray(d.controls, float).reshape(-1, len(last_control))
    hold = float(d.hold_s) if len(ctl) else 0.0
    if not len(ctl) or not hold > 0:
        return t, np.asarray(last_control, float)[None, :].copy(), delta_s, delta_s, None
    ps = np.asarray(d.predicted_state, float)
    end = ps[:2].copy() if ps.size >= 2 and np.all(np.isfinite(ps[:2])) else None
    return t, ctl, float(d.segment_s), hold, end


def fly(plant, plan, t: float, T: float) -> np.ndarray:
    """Step ``plant`` over [t, t + T] [s] with ``plan``'s piecewise-constant controls (split at
    its segment ends); returns the control applied at t."""
    t0, ctl, seg, _hold, _end = plan
    cuts = [t] + [t0 + j * seg for j in range(1, len(ctl)) if t + 1e-9 < t0 + j * seg < t + T - 1e-9] + [t + T]
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        plant.step(ctl[min(int((lo - t0) / seg + 1e-9), len(ctl) - 1)], hi - lo)
    return ctl[min(int((t - t0) / seg + 1e-9), len(ctl) - 1)]
