"""Fig. 6.4, the system supervisor automaton: which AS-MPC mode runs.

    Normal MPC Mode --Obs. in range--> Explore Mode --Obs. Crossover points detected-->
    Collision Avoidance Mode (Reach set ∩ free space) --Obs. Overcome--> Normal MPC Mode
    Explore | Collision Avoidance --Obs. M. S. Error--> Abort mission
    Collision Avoidance --No feasible reach set trajectory--> Abort mission
    Abort mission --Reset (Manual)--> Normal MPC Mode

Fig. 6.4 is the thesis's "compact form": its Normal MPC place also covers the Explore mode
of Figs. 6.5/6.8 and §6.5 ("the system goes into explore mode (Figure 6.6) activating the
obstacle contour reading task"), which is a place of its own here; the second "Obs.
Overcome" edge of Fig. 6.4 is read as Explore -> Normal (the obstacle left before its
contour concluded). The obstacle events are the obstacle manager's (Fig. 6.6), given by
:class:`~asmpc.online.automata.system.HybridSystem` (external edges); "no feasible
trajectory" is this automaton's own guard. ``tables``: None = the mission's tables in every
place of :data:`SUPERVISOR`; :func:`bind_tables` gives a copy whose places bind table sets of the
artifact (``[hybrid] tables`` of the vehicle config, docs/hybrid.md "Places binding tables").
"""

import dataclasses

from asmpc.online.automata import context as rule
from asmpc.online.automaton import Automaton, Place, Transition

NORMAL_MPC = "normal_mpc"
EXPLORE = "explore"
COLLISION_AVOIDANCE = "collision_avoidance"
ABORT_MISSION = "abort_mission"

PLACES = (
    Place(NORMAL_MPC, label="Normal MPC Mode"),
    Place(EXPLORE, label="Explore Mode (Figs. 6.5, 6.8)"),
    Place(COLLISION_AVOIDANCE, invariant=lambda c: not rule.no_feasible_trajectory(c),
          label="Collision Avoidance Mode (Reach set ∩ free space)"),
    Place(ABORT_MISSION, final=True, label="Abort mission"),
)

TRANSITIONS = (
    Transition(NORMAL_MPC, EXPLORE, "obstacle_in_range", external=True, label="(Obs. in range, Fig. 6.6)"),
    Transition(EXPLORE, ABORT_MISSION, "obstacle_management_error", external=True, label="Obs. M. S. Error"),
    Transition(EXPLORE, COLLISION_AVOIDANCE, "crossover_points_detected", external=True,
               label="Obs. Crossover points detected"),
    Transition(EXPLORE, NORMAL_MPC, "obstacle_overcome", external=True, label="Obs. Overcome"),
    Transition(COLLISION_AVOIDANCE, ABORT_MISSION, "no_feasible_trajectory", guard=rule.no_feasible_trajectory,
               label="No feasible reach set trajectory"),
    Transition(COLLISION_AVOIDANCE, ABORT_MISSION, "obstacle_management_error", external=True,
               label="Obs. M. S. Error"),
    Transition(COLLISION_AVOIDANCE, NORMAL_MPC, "obstacle_overcome", external=True, label="Obs. Overcome"),
    Transition(ABORT_MISSION, NORMAL_MPC, "reset", external=True, label="Reset (Manual)"),
)

SUPERVISOR = Automaton("system supervisor (Fig. 6.4)", PLACES, TRANSITIONS, initial=NORMAL_MPC)


#: the places that may bind a table set (an outcome flies nothing)
BINDABLE = tuple(p.name for p in PLACES if not p.final)


def bind_tables(place_tables) -> Automaton:
    """:data:`SUPERVISOR` with ``place_tables`` {place: table-set name} bound (``Place.tables``);
    places not named keep None (the default tables). Raises ValueError for a place that is not
    one of :data:`BINDABLE` or a name that is not a non-empty string."""
    binding = dict(place_tables or {})
    for place, name in binding.items():
        if place not in BINDABLE:
            raise ValueError(f"place {place!r} cannot bind tables: expected one of the supervisor's places "
                             f"{list(BINDABLE)}")
        if not isinstance(name, str) or not name:
            raise ValueError(f"place {place!r}: table-set name {name!r} is not a non-empty string")
    if not binding:
        return SUPERVISOR
    places = tuple(dataclasses.replace(p, tables=binding.get(p.name)) for p in PLACES)
    return Automaton(SUPERVISOR.name, places, TRANSITIONS, initial=NORMAL_MPC)
