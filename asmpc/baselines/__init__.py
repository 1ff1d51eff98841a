"""The conventional MPC of thesis Ch. 4 / SPEC §10: the baseline AS-MPC is measured against.

Offline/bench code (numpy, scipy, osqp); never imported by :mod:`asmpc.online`.

- :mod:`.model`: the planar vehicle with time constant τ, exact discretisation (4.4);
- :mod:`.condensed`: the prediction model (4.12) and the condensed QP (H, f, A_c, b_c);
- :mod:`.osqp_settings`: the OSQP settings that make solves (and their timings) reproducible;
- :mod:`.linear_mpc`: ``OsqpLinearMpc``, the single-vehicle tracking MPC timed by ``make bench``;
- :mod:`.formation_mpc`: the decentralised per-vehicle problem over i ∪ G(i) (4.5)–(4.10);
- :mod:`.kalman`: the per-vehicle Kalman filter of (4.13);
- :mod:`.obstacles`: a square obstacle turned into a half-plane constraint when detected (Fig. 4.11);
- :mod:`.metrics`: TM, FM, CE (CM) and C of §4.7;
- :mod:`.scenario`: the formation scenario (vehicles, slots, graph) and its validation;
- :mod:`.experiment`: the closed loop of §4.5 and the cells of Tables 4.2/4.3.

The acoustic channel, receiver buffer and neighbour predictor live in :mod:`asmpc.comms`.
"""

from asmpc.baselines.model import PlanarTauModel, discretize
from asmpc.baselines.condensed import prediction_matrices, condensed_qp
from asmpc.baselines.linear_mpc import OsqpLinearMpc
from asmpc.baselines.formation_mpc import FormationMpc
from asmpc.baselines.kalman import KalmanFilter
from asmpc.baselines.metrics import tracking_metric, formation_metric, control_effort, run_cost
from asmpc.baselines.scenario import FormationScenario, ScenarioError

__all__ = ["PlanarTauModel", "discretize", "prediction_matrices", "condensed_qp", "OsqpLinearMpc",
           "FormationMpc", "KalmanFilter", "tracking_metric", "formation_metric", "control_effort",
           "run_cost", "FormationScenario", "ScenarioError"]
