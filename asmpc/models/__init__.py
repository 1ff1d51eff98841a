"""Vehicle and reference models, each written once over an array namespace ``xp``.

A model is a frozen dataclass with ``f(x, u, d, xp)`` (state derivative, SI units), names and
units of states and controls, control bounds, and its invariance (what the runtime may
transform the stored cloud by). Vehicles: ``lauv`` and ``lauv_dune`` (LAUV, surge + yaw,
thesis App. C and DUNE VSIM sets), ``remus100`` (surge, sway, yaw; Prestero 2001), ``lauv_depth`` (the LAUV's vertical
plane, heave + pitch: the depth channel); see
docs/vehicles.md. ``make_model(name, parameters)`` builds one from a config;
:mod:`asmpc.models.perturb` scales a model's perturbable parameters (the plant's model error).
"""

from asmpc.models.base import Model, ParameterRange, QuadraticRunningCost, Symmetry
from asmpc.models.unicycle import Unicycle
from asmpc.models.integrators import SingleIntegrator, DoubleIntegrator
from asmpc.models.lauv import Lauv, LauvDune
from asmpc.models.remus100 import Remus100
from asmpc.models.lauv_depth import LauvDepth
from asmpc.models.perturb import (ParameterScaleError, draw_parameter_scale, perturbable_parameters,
                                  scale_parameters)

MODELS = {m.name: m for m in (Unicycle, SingleIntegrator, DoubleIntegrator, Lauv, LauvDune, Remus100, LauvDepth)}


def make_model(name: str, parameters: dict) -> Model:
    """Instantiate a registered model; raises KeyError/TypeError/ValueError on bad input.

    Each model class declares ``parameter_ranges`` (name -> :class:`ParameterRange`) and
    checks them in ``__post_init__``; asmpc.config checks the same ranges first, with the
    config's file and dotted key in the message.
    """
    cls = MODELS[name]
    unknown = sorted(set(parameters) - set(cls.parameter_ranges))
    if unknown:
        raise TypeError(f"model {name!r} has no parameter {unknown[0]!r} "
                        f"(its parameters: {', '.join(cls.parameter_ranges)})")
    return cls(**parameters)


__all__ = ["Model", "Symmetry", "ParameterRange", "QuadraticRunningCost", "Unicycle", "SingleIntegrator", "DoubleIntegrator",
           "Lauv", "LauvDune", "Remus100", "LauvDepth", "MODELS", "make_model", "ParameterScaleError", "draw_parameter_scale",
           "perturbable_parameters", "scale_parameters"]
