"""Model error: a copy of a model with some of its parameters scaled (numpy only).

The simulated plant may fly a model whose parameters differ from the planning model the
tables were compiled with (``[plant] parameter_scale``, ``[plant] model_error``; campaign
kinds' ``model_error``: docs/config.md). Which parameters may be scaled is the model's
choice: every parameter in ``parameter_ranges`` except those listed, with the reason, in the
model class's ``unperturbed_parameters`` (actuator limits, actuator lags, integer counts,
reference points of a curve). A perturbed model is built with :func:`dataclasses.replace`,
so it passes the model's own checks (ranges, orders, positive mass matrix) or is refused.

Draws (:func:`draw_parameter_scale`): each perturbable parameter's factor is independently
uniform in [1 - e, 1 + e] (0 <= e < 1), from ``numpy.random.default_rng([seed, attempt])``
with attempt 0 first; a draw whose model fails the model's own checks (e.g. the unicycle's
``min_speed_mps <= max_speed_mps`` when the two are close) is redrawn, whole, with the next
attempt, at most :data:`MAX_REDRAWS` times (never clipped), then refused. The factors of a
seed are fixed: a replay draws the same ones.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Mapping

import numpy as np

#: draws tried (attempts 0 .. MAX_REDRAWS - 1) before a model error is refused
MAX_REDRAWS = 100

#: reasons shared by the models' ``unperturbed_parameters``
ACTUATOR_LIMIT = ("an actuator limit, not a dynamic coefficient (the controller knows the commanded limits; "
                  "narrow the plant's with [plant] control_lower/control_upper or actuator_limits_scale)")
ACTUATOR_LAG = "an actuator lag, not a dynamic coefficient (set the plant's with [plant] lag_s)"
INTEGER_COUNT = "an integer count, not a coefficient"


class ParameterScaleError(ValueError):
    """A scale that does not fit the model: ``name`` is the parameter (None: the whole table),
    ``value`` what was given, ``expected`` why it was refused. The message names the scenario
    key (``plant.parameter_scale.NAME`` or ``plant.parameter_scale``), without the file."""

    def __init__(self, name: str | None, value, expected: str, key: str | None = None):
        self.name, self.value, self.expected = name, value, expected
        self.key = key or ("plant.parameter_scale" + ("" if name is None else f".{name}"))
        super().__init__(f"{self.key} = {value!r}: expected {expected}")


def unperturbed_parameters(model) -> dict:
    """Parameter name -> why it may not be scaled (the model class's ``unperturbed_parameters``)."""
    return dict(getattr(model, "unperturbed_parameters", {}) or {})


def perturbable_parameters(model) -> tuple[str, ...]:
    """The parameters a model error may scale, in the model's declaration order."""
    fixed = unperturbed_parameters(model)
    return tuple(k for k in model.parameter_ranges if k not in fixed)


def check_factors(model, factors: Mapping[str, float]) -> None:
    """Each name a perturbable parameter of ``model``, each factor a finite number > 0
    (:class:`ParameterScaleError` otherwise)."""
    ok = perturbable_parameters(model)
    fixed = unperturbed_parameters(model)
    for name, f in factors.items():
        if name not in model.parameter_ranges:
            close = difflib.get_close_matches(str(name), list(model.parameter_ranges), n=1, cutoff=0.7)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ParameterScaleError(name, f, f"a parameter of model {model.name!r} ({hint}its perturbable "
                                      f"parameters: {', '.join(ok) or 'none'})")
        if name in fixed:
            raise ParameterScaleError(name, f, f"a perturbable parameter of model {model.name!r}: {name} is "
                                      f"{fixed[name]} (perturbable: {', '.join(ok) or 'none'})")
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or not f > 0:
            raise ParameterScaleError(name, f, "a finite factor > 0")


def scale_parameters(model, factors: Mapping[str, float]):
    """A copy of ``model`` with each named parameter multiplied by its factor (``model`` itself
    when there are none). Raises :class:`ParameterScaleError` for a name that is not a
    perturbable parameter, a factor that is not finite and > 0, or a perturbed model that
    fails the model's own checks."""
    if not factors:
        return model
    check_factors(model, factors)
    new = {k: getattr(model, k) * float(f) for k, f in factors.items()}
    try:
        return dataclasses.replace(model, **new)
    except (TypeError, ValueError) as e:
        raise ParameterScaleError(None, dict(factors), f"factors that keep model {model.name!r} valid: "
                                  f"the perturbed model has {e}") from None


def draw_parameter_scale(model, error: float, seed: int, base: Mapping[str, float] | None = None) -> dict:
    """Factors of a model error ``error`` = e: every perturbable parameter's factor uniform in
    [1 - e, 1 + e], independently, from ``default_rng([seed, attempt])`` (module docstring:
    whole redraws, at most MAX_REDRAWS); ``base`` (explicit factors) multiply the drawn ones.
    Returns {name: factor} in the model's parameter order; ``base`` alone when e = 0.
    ValueError when e is not in [0, 1) or no draw keeps the model valid."""
    base = dict(base or {})
    if isinstance(error, bool) or not isinstance(error, (int, float)) or not 0.0 <= error < 1.0:
        raise ParameterScaleError(None, error, "a model error e with 0 <= e < 1 (factors in [1 - e, 1 + e])",
                                  key="plant.model_error")
    check_factors(model, base)
    if error == 0.0:
        scale_parameters(model, base)
        return base
    names = perturbable_parameters(model)
    if not names:
        raise ParameterScaleError(None, error, f"no model error: model {model.name!r} has no perturbable "
                                  f"parameter ({', '.join(f'{k}: {v}' for k, v in unperturbed_parameters(model).items())})",
                                  key="plant.model_error")
    last = None
    for attempt in range(MAX_REDRAWS):
        u = np.random.default_rng([int(seed), attempt]).uniform(1.0 - error, 1.0 + error, len(names))
        scale = {k: float(f) * base.get(k, 1.0) for k, f in zip(names, u)}
        try:
            scale_parameters(model, scale)
        except ParameterScaleError as e:
            last = e
            continue
        return scale
    raise ParameterScaleError(None, error, f"a model error {MAX_REDRAWS} draws of which keep model {model.name!r} "
                              f"valid (seed {seed}; the last: {last.expected if last else ''})",
                              key="plant.model_error")
