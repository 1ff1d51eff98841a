"""asmpc — Attainable-Set Model Predictive Control for AUVs.

Offline, :mod:`asmpc.offline` (JAX) compiles attainable-set clouds and value functions
into a versioned HDF5 artifact (:mod:`asmpc.artifacts_schema`); online, :mod:`asmpc.online`
(numpy + h5py only) loads it and runs AS-MPC steps inside a time budget.
"""

from asmpc._version import __version__

__all__ = ["__version__"]
