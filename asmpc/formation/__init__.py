"""AS-MPC formations (issue 13 items 5–6): N unicycles or LAUVs on one clock, each with its own
:class:`asmpc.online.Controller` on shared tables, over the acoustic channel of :mod:`asmpc.comms`,
measured with the metrics of :mod:`asmpc.baselines.metrics` beside the conventional MPC.

- :mod:`.neighbour`: what a vehicle sends and how a neighbour's position at t + Δ is predicted;
- :mod:`.drift`: the disturbance of the Ch. 4 experiments applied to a kinematic plant, and the
  Kalman filter that estimates position and drift;
- :mod:`.asmpc_formation`: the closed loop (:func:`run_asmpc_formation`);
- :mod:`.compare`: conventional MPC vs AS-MPC on one scenario (``asmpc-experiment formation-compare``);
- :mod:`.patterns`: triangle and line slots and the staggered switch between them;
- :mod:`.passage`: three vehicles through a narrow gap on the Fig. 6.9c pattern automaton
  (``asmpc-experiment formation-passage``).

docs/formations.md, "AS-MPC formations", has the choices and the measured comparison.
"""

from asmpc.formation.asmpc_formation import AsmpcFormationConfig, run_asmpc_formation, check_reference_feasible
from asmpc.formation.compare import LAUV_FORMATION, compare_scenario, formation_compare, lauv_scenario
from asmpc.formation.passage import PassageConfig, PassageScenario, passage_experiment, run_passage

__all__ = ["AsmpcFormationConfig", "run_asmpc_formation", "check_reference_feasible", "compare_scenario",
           "formation_compare", "lauv_scenario", "LAUV_FORMATION", "PassageConfig", "PassageScenario",
           "passage_experiment", "run_passage"]
