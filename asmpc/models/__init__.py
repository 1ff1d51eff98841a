"""Vehicle and reference models, each written once over an array namespace ``xp``.

A model is a frozen dataclass with ``f(x, u, xp)`` (state derivative, SI units), names and
units of states and controls, control bounds, and its invariance (what the runtime may
transform the stored cloud by). ``make_model(name, parameters)`` builds one from a config.
"""

from asmpc.models.base import Model, QuadraticRunningCost
from asmpc.models.unicycle import Unicycle
from asmpc.models.integrators import SingleIntegrator, DoubleIntegrator

MODELS = {m.name: m for m in (Unicycle, SingleIntegrator, DoubleIntegrator)}


def make_model(name: str, parameters: dict) -> Model:
    """Instantiate a registered model; raises KeyError/TypeError/ValueError on bad input."""
    cls = MODELS[name]
    return cls(**parameters)


__all__ = ["Model", "QuadraticRunningCost", "Unicycle", "SingleIntegrator", "DoubleIntegrator",
           "MODELS", "make_model"]
