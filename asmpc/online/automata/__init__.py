"""The thesis's hybrid automata (Ch. 6, SPEC §8), one module per figure, as data:

- :mod:`~asmpc.online.automata.main`: Fig. 6.3, the main system automaton;
- :mod:`~asmpc.online.automata.supervisor`: Fig. 6.4, the system supervisor (+ Explore mode);
- :mod:`~asmpc.online.automata.collision_avoidance`: Fig. 6.6, the obstacle collision-avoidance manager;
- :mod:`~asmpc.online.automata.formation_pattern`: Fig. 6.9(c), the formation-pattern automaton
  (triangle -> line -> triangle; flown by :mod:`asmpc.formation.passage`);
- :mod:`~asmpc.online.automata.context`: what their guards read, and the SPEC §8 rules;
- :mod:`~asmpc.online.automata.system`: the three run together, with a joint transition log.

The engine is :mod:`asmpc.online.automaton`. Standard library only.
"""

from asmpc.online.automata.collision_avoidance import COLLISION_AVOIDANCE_MANAGER
from asmpc.online.automata.context import MissionContext
from asmpc.online.automata.main import MAIN, OUTCOMES
from asmpc.online.automata.supervisor import SUPERVISOR
from asmpc.online.automata.system import HybridSystem, JointEntry

__all__ = ["COLLISION_AVOIDANCE_MANAGER", "MAIN", "OUTCOMES", "SUPERVISOR", "HybridSystem", "JointEntry",
           "MissionContext"]
