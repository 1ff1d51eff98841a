"""Closed-loop simulation: the true plant (numpy) driven by the online controller.

- :mod:`asmpc.sim.plant`: actuator limits, first-order lag, RK4 at ``sim_dt_s``;
- :mod:`asmpc.sim.currents`: constant and Gauss–Markov current fields, optional shear;
- :mod:`asmpc.sim.engine`: one clock, agents (plant + controller + waypoints), a channel;
- :mod:`asmpc.sim.results`: :class:`MissionResult` and its JSON form.
"""

from asmpc.sim.currents import ConstantCurrent, CurrentField, GaussMarkovCurrent, make_field
from asmpc.sim.engine import Agent, Channel, Engine, make_agent, run_mission
from asmpc.sim.plant import Plant, plant_lags, plant_limits
from asmpc.sim.results import MissionResult, StepRecord

__all__ = ["Agent", "Channel", "ConstantCurrent", "CurrentField", "Engine", "GaussMarkovCurrent", "MissionResult",
           "Plant", "StepRecord", "make_agent", "make_field", "plant_lags", "plant_limits", "run_mission"]
