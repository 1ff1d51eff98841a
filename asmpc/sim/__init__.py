"""Closed-loop simulation: the true plant (numpy) driven by the online controller."""

from asmpc.sim.mission import MissionResult, run_mission

__all__ = ["MissionResult", "run_mission"]
