"""asmpc — Attainable-Set Model Predictive Control for AUVs.

Offline, :mod:`asmpc.offline` (JAX) compiles attainable-set clouds and value functions
into a versioned HDF5 artifact (:mod:`asmpc.artifacts_schema`); online, :mod:`asmpc.online`
(numpy + h5py only) loads it and runs AS-MPC steps inside a time budget.
"""

__version__ = "0.1.0"
