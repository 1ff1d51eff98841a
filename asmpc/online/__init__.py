"""The onboard AS-MPC runtime: numpy + h5py + the standard library only.

    tables = load_tables("unicycle.h5")       # verified, or ArtifactError
    ctl = Controller(tables)
    d = ctl.step(state, target, obstacles)    # never raises; d.status says what happened
    dc = DepthController(tables)              # the depth channel, when the tables hold one
    dd = dc.step((z, theta, w, q), depth)     # never raises either

No jax, scipy, osqp or click is imported here (a test guards it), so the runtime embeds
in an onboard process with a small footprint.
"""

from asmpc.artifacts_schema.io import ArtifactError
from asmpc.online.tables import Tables, load_tables
from asmpc.online.decision import Decision, Status
from asmpc.online.controller import Controller
from asmpc.online.depth import DepthController
from asmpc.online.reach import BackwardReach

__all__ = ["ArtifactError", "Tables", "load_tables", "Decision", "Status", "Controller", "DepthController", "BackwardReach"]
