"""asmpc on board: the runtime in a vehicle's process (numpy + h5py + the standard library only).

    from asmpc.online import load_tables, Controller, DepthController
    from asmpc.onboard import FixedRateLoop, DuneAdapter

    tables = load_tables("build/lauv_depth.h5")
    loop = FixedRateLoop(Controller(tables), DepthController(tables), rate_hz=10)
    loop.set_target((300.0, 40.0, 0.0), depth_m=10.0)        # x east, y north [m], heading [rad]
    loop.feed(0.0, (0.0, 0.0, 0.0, 1.0, 0.0), (2.0, 0.0, 0.0, 0.0))   # sensor thread: t, state, (z, θ, w, q)
    cmd = loop.tick(0.02)                       # control thread, every 1 / rate_hz

(docs/onboard.md's copy of this runs in tests/test_onboard_readme.py.)

:mod:`asmpc.onboard.loop` (the loop, its fallback and its thread handoff), :mod:`asmpc.onboard.imc`
(the IMC codec), :mod:`asmpc.onboard.dune` (EstimatedState in, Desired* out), ``asmpc-serve``
(asmpc/serve_cli.py) and docs/onboard.md. No jax, scipy, osqp, click or matplotlib is imported
here (tests/test_onboard_imports.py guards it).
"""

from asmpc.onboard.loop import Command, FixedRateLoop, StateMailbox, STALE, DEADLINE, EXPIRED, set_realtime
from asmpc.onboard.dune import DuneAdapter, heading_to_psi, psi_to_heading
from asmpc.onboard import imc

__all__ = ["Command", "FixedRateLoop", "StateMailbox", "STALE", "DEADLINE", "EXPIRED", "DuneAdapter",
           "heading_to_psi", "psi_to_heading", "imc", "set_realtime"]
