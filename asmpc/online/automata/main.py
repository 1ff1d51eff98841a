"""Fig. 6.3, the main system automaton: the mission's life cycle.

    Beginning --Mission Start (Manual)--> Activate System Supervisor & Obstacle Management
    System --> Destination reached | Failed Mission | Mission Aborted --> End --Reset (Manual)--> Beginning

The three outcomes are final places (``final_mode`` of a run). "Mission Aborted" is entered
when the system supervisor (Fig. 6.4) reaches its Abort mission place: the event
``mission_aborted`` is given by :class:`~asmpc.online.automata.system.HybridSystem`.
"""

from asmpc.online.automata import context as rule
from asmpc.online.automaton import Automaton, Place, Transition

BEGINNING = "beginning"
ACTIVE = "active"
DESTINATION_REACHED = "destination_reached"
MISSION_FAILED = "mission_failed"
MISSION_ABORTED = "mission_aborted"
END = "end"

#: the final places, i.e. the possible ``final_mode`` values
OUTCOMES = (DESTINATION_REACHED, MISSION_ABORTED, MISSION_FAILED)

PLACES = (
    Place(BEGINNING, label="Beginning"),
    Place(ACTIVE, label="Activate System Supervisor & Obstacle Management System"),
    Place(DESTINATION_REACHED, final=True, label="Destination reached"),
    Place(MISSION_FAILED, final=True, label="Failed Mission"),
    Place(MISSION_ABORTED, final=True, label="Mission Aborted"),
    Place(END, label="End"),
)

# declaration order is priority order (a failure wins over reaching the target in the same tick)
TRANSITIONS = (
    Transition(BEGINNING, ACTIVE, "mission_start", external=True, label="Mission Start (Manual)"),
    Transition(ACTIVE, MISSION_ABORTED, "mission_aborted", external=True, label="(supervisor: Abort mission)"),
    Transition(ACTIVE, MISSION_FAILED, "mission_failed", guard=rule.mission_failed,
               label="(collision or time limit)"),
    Transition(ACTIVE, DESTINATION_REACHED, "destination_reached", guard=rule.destination_reached,
               label="(target reached)"),
    Transition(DESTINATION_REACHED, END, "end", external=True),
    Transition(MISSION_FAILED, END, "end", external=True),
    Transition(MISSION_ABORTED, END, "end", external=True),
    Transition(END, BEGINNING, "reset", external=True, label="Reset (Manual)"),
)

MAIN = Automaton("main (Fig. 6.3)", PLACES, TRANSITIONS, initial=BEGINNING)
