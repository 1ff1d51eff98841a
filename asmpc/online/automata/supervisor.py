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
trajectory" is this automaton's own guard. ``tables``: None = the mission's tables for every
place today (a place may bind a mode-specific cloud and V later).
"""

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
