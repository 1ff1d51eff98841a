"""Fly a scenario in closed loop (kept for imports): :func:`run_mission` is a one-agent run of
the engine (:mod:`asmpc.sim.engine`): the true plant (:mod:`asmpc.sim.plant`: the model's
dynamics behind actuator limits and lag, RK4 at ``scenario.sim_dt_s``, the running cost
integrated alongside), the scenario's current field (:mod:`asmpc.sim.currents`), seeded
process noise (Brownian, std per sqrt(s)) and a noisy sample (sensor noise) given to the
controller at every decision; waypoints are checked at every plant sample. Results:
:class:`asmpc.sim.results.MissionResult`.
"""

from __future__ import annotations

from asmpc.sim.engine import run_mission
from asmpc.sim.results import MissionResult, StepRecord

__all__ = ["MissionResult", "StepRecord", "run_mission"]
