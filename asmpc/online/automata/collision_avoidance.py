"""Fig. 6.6, the obstacle collision-avoidance manager: the contour reading task.

    No obstacle in range --Obs. In range [> 3 T_rd]--> Read Obs. Contour
    Read Obs. Contour --Obs. M. S. Error [Δ>3: > 3Δ, or no crossover point]--> Failed
    Read Obs. Contour --Obs. Contour detected / Crossover points detected--> Update Obs. Contour
    Read Obs. Contour --Obs. Overcome [nothing in range > 3 T_rd]--> No obstacle in range
    Update Obs. Contour --Obs. M. S. Error [crossover points lost]--> Failed
    Update Obs. Contour --Obs. Overcome [nothing in range > 3 T_rd]--> No obstacle in range
    Failed --Reset (Manual)--> No obstacle in range

Every edge but the reset is guarded by a SPEC §8 rule of
:mod:`asmpc.online.automata.context`; the event names are the ones the system supervisor
(Fig. 6.4) listens to. Errors are declared first, so they win a tie. Not drawn as an edge:
Fig. 6.6's second "Obs. Crossover points detected" (read as the contour updates of the
Update place, which change no place here).
"""

from asmpc.online.automata import context as rule
from asmpc.online.automaton import Automaton, Place, Transition

NO_OBSTACLE = "no_obstacle_in_range"
READ_CONTOUR = "read_contour"
UPDATE_CONTOUR = "update_contour"
FAILED = "failed"

PLACES = (
    Place(NO_OBSTACLE, label="No obstacle in range"),
    Place(READ_CONTOUR, label="Read Obs. Contour"),
    Place(UPDATE_CONTOUR, label="Update Obs. Contour"),
    Place(FAILED, final=True, label="Failed"),
)

TRANSITIONS = (
    Transition(NO_OBSTACLE, READ_CONTOUR, "obstacle_in_range", guard=rule.in_range, label="Obs. In range"),
    Transition(READ_CONTOUR, FAILED, "obstacle_management_error", guard=rule.obstacle_management_error,
               label="Obs. M. S. Error / Δ>3"),
    Transition(READ_CONTOUR, UPDATE_CONTOUR, "crossover_points_detected", guard=rule.crossover_detected,
               label="Obs. Contour detected, Obs. Crossover points detected"),
    Transition(READ_CONTOUR, NO_OBSTACLE, "obstacle_overcome", guard=rule.overcome, label="(Obs. Overcome)"),
    Transition(UPDATE_CONTOUR, FAILED, "obstacle_management_error", guard=rule.no_crossover,
               label="Obs. M. S. Error"),
    Transition(UPDATE_CONTOUR, NO_OBSTACLE, "obstacle_overcome", guard=rule.overcome, label="Obs. Overcome"),
    Transition(FAILED, NO_OBSTACLE, "reset", external=True, label="Reset (Manual)"),
)

COLLISION_AVOIDANCE_MANAGER = Automaton("obstacle collision avoidance management (Fig. 6.6)", PLACES, TRANSITIONS,
                                        initial=NO_OBSTACLE)
