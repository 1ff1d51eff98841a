"""What the guards of the thesis automata read, and the SPEC §8 rules as predicates.

:class:`MissionContext` is a plain, mutable record that the caller (the simulator, or an
onboard process) fills before each :meth:`~asmpc.online.automata.system.HybridSystem.tick`
from the range sensor, the contour map and the controller. The rules (SPEC §8, thesis §6.5):

* an obstacle is *in range* when present for more than 3 T_rd   -> :func:`in_range`
* an obstacle is *overcome* when nothing is in range for more than 3 T_rd -> :func:`overcome`
* abort if contour finding takes longer than 3Δ                  -> :func:`contour_too_slow`
* abort if the crossover points are not found                   -> :func:`no_crossover`
* crossover points detected (then Collision Avoidance mode)     -> :func:`crossover_detected`
* no feasible reach-set trajectory (abort)                      -> :func:`no_feasible_trajectory`

"More than" / "longer than" are strict (>). The predicates never raise on NaN (a NaN
time compares false).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: thesis §6.5: sweep period of the forward range sensor T_rd [s]
T_RD_S = 5.0
#: thesis §6.5: sweeps an obstacle must be present to be "in range", and absent to be "overcome"
SWEEPS_IN_RANGE = 3
#: thesis §6.5 / Fig. 6.6 ("Δ>3"): contour finding may take at most this many control horizons Δ
HORIZONS_TO_CONTOUR = 3


@dataclass
class MissionContext:
    """The discrete-event inputs of the automata; times in seconds.

    - ``t_s``: mission time [s].
    - ``T_rd_s``: the range sensor's sweep period T_rd [s]; ``delta_s``: the control horizon Δ [s].
    - ``time_in_range_s``: how long some obstacle has been continuously present in the sensor's
      returns [s] (0 when nothing is seen).
    - ``time_clear_s``: how long nothing has been in range [s] (0 while something is).
    - ``contour_time_s``: how long the contour reading has been going on without yielding
      crossover points [s] (counted from the "obstacle in range" event).
    - ``contour_detected``: the contour reading has concluded (e.g. the contours' extreme points
      stayed fixed for 3 T_rd); ``crossover_points``: how many crossover candidates it found.
    - ``feasible``: some reach-set trajectory avoids the free-space intersection's obstacles
      (the controller did not report every path blocked).
    - ``target_reached``: the mission's destination is reached (its tolerances).
    - ``collided``: the vehicle hit an obstacle; ``time_limit_s``: the mission's time limit [s]
      (either fails the mission).
    """

    t_s: float = 0.0
    T_rd_s: float = T_RD_S
    delta_s: float = 2.0
    time_in_range_s: float = 0.0
    time_clear_s: float = 0.0
    contour_time_s: float = 0.0
    contour_detected: bool = False
    crossover_points: int = 0
    feasible: bool = True
    target_reached: bool = False
    collided: bool = False
    time_limit_s: float = math.inf


def in_range(c: MissionContext) -> bool:
    """An obstacle has been present for more than 3 T_rd."""
    return c.time_in_range_s > SWEEPS_IN_RANGE * c.T_rd_s


def overcome(c: MissionContext) -> bool:
    """Nothing has been in range for more than 3 T_rd."""
    return c.time_clear_s > SWEEPS_IN_RANGE * c.T_rd_s


def contour_too_slow(c: MissionContext) -> bool:
    """Contour finding has taken longer than 3Δ without crossover points."""
    return c.contour_time_s > HORIZONS_TO_CONTOUR * c.delta_s


def no_crossover(c: MissionContext) -> bool:
    """The contour reading concluded and found no crossover point."""
    return bool(c.contour_detected) and int(c.crossover_points) <= 0


def crossover_detected(c: MissionContext) -> bool:
    """The contour reading concluded with at least one crossover point."""
    return bool(c.contour_detected) and int(c.crossover_points) > 0


def obstacle_management_error(c: MissionContext) -> bool:
    """The obstacle management system's error: contour too slow, or no crossover point."""
    return contour_too_slow(c) or no_crossover(c)


def no_feasible_trajectory(c: MissionContext) -> bool:
    """No reach-set trajectory is left in the free space."""
    return not bool(c.feasible)


def mission_failed(c: MissionContext) -> bool:
    """A collision, or the mission's time limit passed."""
    return bool(c.collided) or c.t_s > c.time_limit_s


def destination_reached(c: MissionContext) -> bool:
    return bool(c.target_reached)
