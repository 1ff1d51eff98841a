"""The simulated vehicle: any model (protocol v2 ``f(x, u, d, xp)``) behind actuator limits
and first-order actuator lag, separate from the controller's planning model.

One plant sample of length h:

1. the command u_c (the controller's control) is clamped to the actuator limits [lo, hi]
   (the model's ``control_bounds()``, optionally narrowed by the scenario's ``[plant]``);
2. the actuator positions a are extra states: a control with a lag time constant T follows
   ȧ = (u_c − a) / T, a control without one applies u_c at once (a = u_c). The lag is linear
   with the command held over the sample, so its exact solution
   a(τ) = u_c + (a₀ − u_c) e^{−τ/T} is used at the RK4 stage times (no step-size limit; a
   convex combination of a₀ and u_c, so it never leaves [lo, hi]);
3. the state and the running cost are integrated with one RK4 step, f evaluated with the
   actuator positions and the current d = field.at(x, y) at each stage position
   (a position-dependent, sheared field is seen by every stage); process noise is added
   after the step.

Counters, one per plant sample:
- ``clamped``: the command lay outside [lo, hi] on some control by more than TOL (it was clamped);
- ``saturated``: clamped, or some actuator position at the end of the sample lies within TOL
  of lo or hi (it is at its limit) — controls with lo == hi (fixed on purpose) are not counted;
- ``violation``: some actuator position (end of sample) is outside [lo − 1e-9, hi + 1e-9]
  — zero by construction; counted as a check.
TOL = 1e-9 · max(1, hi − lo).

Model error: the plant flies :func:`plant_model` -- the vehicle config's model with the
scenario's ``[plant] parameter_scale`` (explicit factors) and ``model_error`` (factors drawn
from ``model_error_seed``, multiplying the explicit ones) applied to its perturbable
parameters (``asmpc.models.perturb``; each model class names the parameters it keeps, and
why, in ``unperturbed_parameters``: actuator limits, lags, integer counts). The controller
keeps its tables, compiled with the nominal model, and the mission's nominal speed is the
nominal model's. The factors flown are ``Plant.parameter_scale`` and the run's JSON
``plant_parameter_scale``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asmpc.models.perturb import draw_parameter_scale, scale_parameters

VIOLATION_TOL = 1e-9


def plant_parameter_scale(model, cfg=None) -> dict:
    """{parameter: factor} the plant applies to ``model`` under a PlantConfig: the explicit
    ``parameter_scale`` times, with ``model_error`` e > 0, factors drawn uniform in [1 - e, 1 + e]
    from ``model_error_seed`` (asmpc.models.perturb.draw_parameter_scale). {} = the nominal
    model. ValueError (a ParameterScaleError naming the ``plant.`` key) when the factors do not
    fit the model."""
    if cfg is None:
        return {}
    base = dict(getattr(cfg, "parameter_scale", ()) or ())
    e = float(getattr(cfg, "model_error", 0.0) or 0.0)
    if e > 0:
        return draw_parameter_scale(model, e, int(getattr(cfg, "model_error_seed", 0)), base)
    scale_parameters(model, base)          # checked: names, factors, the perturbed model
    return base


def plant_model(model, cfg=None):
    """The model the plant flies: ``model`` with :func:`plant_parameter_scale` applied (``model``
    itself when there is no scale)."""
    return scale_parameters(model, plant_parameter_scale(model, cfg))


def plant_limits(model, cfg=None) -> tuple[np.ndarray, np.ndarray]:
    """The actuator limits of the plant of ``model`` under a :class:`asmpc.config.PlantConfig`:
    the control bounds of the plant's model (:func:`plant_model`: the AUVs' limits are not
    perturbable, the unicycle's envelope is), or ``centre ± scale · half-range``
    (``actuator_limits_scale``), or the explicit ``control_lower``/``control_upper`` (which
    must lie within those bounds; ValueError otherwise, also for a ``[plant]`` parameter scale
    that does not fit the model)."""
    return _limits(plant_model(model, cfg), cfg)


def _limits(model, cfg=None) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = (np.asarray(b, float).copy() for b in model.control_bounds())
    if cfg is None:
        return lo, hi
    if cfg.control_lower is not None:
        clo, chi = np.asarray(cfg.control_lower, float), np.asarray(cfg.control_upper, float)
        if clo.shape != lo.shape or chi.shape != hi.shape:
            raise ValueError(f"plant.control_lower/upper: {len(lo)} numbers expected (one per control "
                             f"{list(model.control_names)})")
        if np.any(clo < lo - 1e-12) or np.any(chi > hi + 1e-12):
            raise ValueError(f"plant.control_lower/upper = {clo.tolist()}/{chi.tolist()}: expected limits within "
                             f"the model's control bounds {lo.tolist()}/{hi.tolist()}")
        return clo, chi
    s = float(cfg.actuator_limits_scale)
    if s != 1.0:
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
        return c - s * r, c + s * r
    return lo, hi


def plant_lags(model, cfg=None) -> tuple:
    """Per-control lag time constants [s] (None = no lag): ``[plant] lag_s`` if given, else the
    model's ``actuator_lag_s()`` where it has one; all None when ``[plant] lag = false``."""
    m = len(model.control_names)
    if cfg is not None and not cfg.lag:
        return (None,) * m
    if cfg is not None and cfg.lag_s is not None:
        if len(cfg.lag_s) != m:
            raise ValueError(f"plant.lag_s: {m} numbers expected (one per control {list(model.control_names)})")
        return tuple(None if (v is None or v <= 0) else float(v) for v in cfg.lag_s)
    fn = getattr(model, "actuator_lag_s", None)
    if fn is None:
        return (None,) * m
    lags = tuple(fn())
    if len(lags) != m:
        raise ValueError(f"{model.name}.actuator_lag_s(): {len(lags)} values for {m} controls")
    return tuple(None if (v is None or v <= 0) else float(v) for v in lags)


@dataclass
class SampleInfo:
    clamped: np.ndarray        # (m,) bool: command clamped on that control
    at_limit: np.ndarray       # (m,) bool: actuator at a limit after the sample
    saturated: bool
    violation: bool
    command: np.ndarray        # (m,) the clamped command


class Plant:
    """State ``x`` (n,), actuator positions ``actuators`` (m,), accumulated running ``cost``."""

    def __init__(self, model, running_cost=None, *, lower=None, upper=None, lag_s=None):
        self.model = model
        self.running_cost = running_cost
        b = model.control_bounds()
        self.lower = np.asarray(b[0] if lower is None else lower, float)
        self.upper = np.asarray(b[1] if upper is None else upper, float)
        self.m = len(self.lower)
        self.lag_s = tuple(lag_s) if lag_s is not None else (None,) * self.m
        self._lagged = np.array([t is not None for t in self.lag_s])
        self._inv_t = np.array([1.0 / t if t is not None else 0.0 for t in self.lag_s])
        span = self.upper - self.lower
        self._tol = VIOLATION_TOL * np.maximum(1.0, span)
        self._free = span > 0                     # lo == hi: fixed on purpose, never "saturated"
        self._any_lag = bool(self._lagged.any())
        self._cmd_obj, self._cmd = None, None
        self.x = None
        self.actuators = None
        self.cost = 0.0
        self.n = len(model.state_names)
        #: {parameter: factor} of the model error flown ({} = the model as given; see from_config)
        self.parameter_scale: dict = {}

    @classmethod
    def from_config(cls, model, running_cost, cfg=None) -> "Plant":
        """The plant of a scenario's ``[plant]``: the model error applied to ``model`` (the
        nominal one, the tables' own), then the limits and lags (module docstring)."""
        scale = plant_parameter_scale(model, cfg)
        pm = scale_parameters(model, scale)
        lo, hi = _limits(pm, cfg)
        plant = cls(pm, running_cost, lower=lo, upper=hi, lag_s=plant_lags(pm, cfg))
        plant.parameter_scale = dict(scale)
        return plant

    def reset(self, x0, actuators=None) -> None:
        self.x = np.asarray(x0, float).copy()
        self.actuators = None if actuators is None else np.clip(np.asarray(actuators, float), self.lower, self.upper)
        self.cost = 0.0
        self._cmd_obj, self._cmd = None, None

    def _actuator_at(self, a0, u, tau):
        if not self._any_lag:
            return u
        decay = np.exp(-tau * self._inv_t)            # 1 where there is no lag: then a = u below
        a = u + (a0 - u) * decay
        return np.where(self._lagged, a, u)

    def step(self, command, h: float, field=None, noise=None) -> SampleInfo:
        """Advance one sample of ``h`` s under ``command`` (held), the current ``field``
        (None: still water) and an additive state ``noise`` (already scaled, or None)."""
        key = tuple(map(float, command))
        if key != self._cmd_obj:                 # the same command over a segment: clamp once
            cmd_raw = np.asarray(key, float)
            u = np.minimum(np.maximum(cmd_raw, self.lower), self.upper)
            clamped = (cmd_raw < self.lower - self._tol) | (cmd_raw > self.upper + self._tol)
            self._cmd_obj, self._cmd = key, (u, clamped, bool(np.any(clamped & self._free)), None)
        u, clamped, any_clamped, cached = self._cmd
        a0 = u if self.actuators is None else self.actuators
        f, cost, n = self.model.f, self.running_cost, self.n
        has_field = field is not None and field.kind != "none"

        def rates(x, tau):
            a = self._actuator_at(a0, u, tau)
            d = np.asarray(field.at(float(x[0]), float(x[1])), float) if has_field else None
            dx = f(x, a, d, np)
            dc = float(cost(x, a, np)) if cost is not None else 0.0
            return dx, dc

        x = self.x
        k1, c1 = rates(x, 0.0)
        k2, c2 = rates(x + 0.5 * h * k1, 0.5 * h)
        k3, c3 = rates(x + 0.5 * h * k2, 0.5 * h)
        k4, c4 = rates(x + h * k3, h)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.cost += (h / 6.0) * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        if noise is not None:
            x = x + noise
        self.x = x
        lagged = self._any_lag
        self.actuators = np.asarray(self._actuator_at(a0, u, h), float) if lagged else u
        if cached is not None and not lagged:   # no lag: a = u, the checks hold for the whole segment
            return cached
        a = self.actuators
        at_limit = self._free & ((a <= self.lower + self._tol) | (a >= self.upper - self._tol))
        violation = bool(np.any(a < self.lower - VIOLATION_TOL) or np.any(a > self.upper + VIOLATION_TOL)
                         or not np.all(np.isfinite(a)))
        info = SampleInfo(clamped, at_limit, bool(any_clamped or np.any(at_limit)), violation, u)
        if not lagged:
            self._cmd = (u, clamped, any_clamped, info)
        return info


def step_response(plant: Plant, command, duration_s: float, h: float) -> np.ndarray:
    """Actuator positions after each of round(duration/h) samples under a held ``command``
    (for tests and plots)."""
    out = []
    for _ in range(int(round(duration_s / h))):
        plant.step(command, h)
        out.append(plant.actuators.copy())
    return np.asarray(out)
