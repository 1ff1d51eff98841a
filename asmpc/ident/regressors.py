"""The decoupled models of App. C in identification form (C.15–C.18): y = H θ per log interval.

Every mode regresses the rate of one state, x' = h(states, inputs)ᵀ θ, with the rate taken over
each log interval k, y_k = (x_{k+1} − x_k)/Ts_k, Ts_k = t_{k+1} − t_k (the per-sample step:
non-uniform time needs no resampling). ``discretisation``:

- ``"trapezoid"`` (default): H_k = ½ (h(k) + h(k+1)), the states averaged over the interval and
  the actuators (n, δ_r, δ_s) held at their sample-k value (a zero-order hold, as the log records
  a command from its time stamp on). Exact to O(Ts²) where Euler is O(Ts), and the sensor noise
  of y_k ((e_{k+1} − e_k)/Ts) is uncorrelated with that of H_k ((e_k + e_{k+1})/2), so least squares
  is not biased by it (with Euler's h(k) the two share −e_k: a bias −σ²/(Ts var x) on a state's
  own coefficient, ~30 % on a slow yaw at 10 Hz with a 0.07°/s gyro).
- ``"euler"``: H_k = h(k), the thesis's forward-Euler form (C.26)–(C.28).

Either way θ holds the continuous-time coefficients (1/s, ... ) of the equations below. Modes
(``MODES``; units: u, v, w m/s; q, r rad/s; θ, δ rad; n the propeller's own unit):

- surge (C.15): u' = α_u u|u| + β_u n|n|
- yaw "thesis" (C.18): r' = α_r r + β_r v + γ_r δ_r;  yaw "lauv" (asmpc.models.Lauv, (C.2) with
  N_δ ∝ u|u|): r' = α_r r + β_r u|u| δ_r (sway neglected: a log of that plant has v ≡ 0)
- pitch (C.17): q' = α_q θ + β_q q + γ_q w + ε_q δ_s  (with θ' = q)
- heave (C.16): w' = α_w w + β_w q + γ_w δ_s
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

DISCRETISATIONS = ("trapezoid", "euler")
YAW_FORMS = ("thesis", "lauv")


@dataclass(frozen=True)
class ModeSpec:
    """One identification form. ``output``: the state whose rate is regressed; ``states``: the
    states a free-run simulation integrates (``output`` and, for pitch, θ with θ' = q);
    ``exogenous``: measured states taken as inputs (interpolated); ``actuators``: held inputs;
    ``regressors[i]`` (a display name) multiplies ``parameters[i]`` and is made of the log
    columns ``sources[i]``; ``features(values)`` -> the p regressor values (arrays or floats)."""

    mode: str
    form: str
    output: str
    parameters: tuple
    regressors: tuple
    sources: tuple
    states: tuple
    exogenous: tuple
    actuators: tuple
    features: Callable
    equation: str

    @property
    def columns(self) -> tuple:
        """The log columns this form needs (besides ``t``)."""
        out = []
        for c in self.states + self.exogenous + self.actuators:
            if c not in out:
                out.append(c)
        return tuple(out)

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    def rates(self, theta, values) -> dict:
        """d/dt of every simulated state: the regressed output's h·θ and the kinematics (θ' = q)."""
        h = self.features(values)
        out = {self.output: sum(th * hi for th, hi in zip(theta, h))}
        if self.mode == "pitch":
            out["theta"] = values["q"]
        return out


def _surge(v):
    return (v["u"] * abs(v["u"]), v["n"] * abs(v["n"]))


def _yaw_thesis(v):
    return (v["r"], v["v"], v["delta_r"])


def _yaw_lauv(v):
    return (v["r"], v["u"] * abs(v["u"]) * v["delta_r"])


def _pitch(v):
    return (v["theta"], v["q"], v["w"], v["delta_s"])


def _heave(v):
    return (v["w"], v["q"], v["delta_s"])


MODES = {
    ("surge", "thesis"): ModeSpec("surge", "thesis", "u", ("alpha_u", "beta_u"), ("u|u|", "n|n|"),
                                  (("u",), ("n",)), ("u",), (), ("n",), _surge, "u' = alpha_u u|u| + beta_u n|n|"),
    ("yaw", "thesis"): ModeSpec("yaw", "thesis", "r", ("alpha_r", "beta_r", "gamma_r"), ("r", "v", "delta_r"),
                                (("r",), ("v",), ("delta_r",)), ("r",), ("v",), ("delta_r",), _yaw_thesis,
                                "r' = alpha_r r + beta_r v + gamma_r delta_r"),
    ("yaw", "lauv"): ModeSpec("yaw", "lauv", "r", ("alpha_r", "beta_r"), ("r", "u|u| delta_r"),
                              (("r",), ("u", "delta_r")), ("r",), ("u",), ("delta_r",), _yaw_lauv,
                              "r' = alpha_r r + beta_r u|u| delta_r"),
    ("pitch", "thesis"): ModeSpec("pitch", "thesis", "q", ("alpha_q", "beta_q", "gamma_q", "epsilon_q"),
                                  ("theta", "q", "w", "delta_s"), (("theta",), ("q",), ("w",), ("delta_s",)),
                                  ("theta", "q"), ("w",), ("delta_s",), _pitch,
                                  "q' = alpha_q theta + beta_q q + gamma_q w + epsilon_q delta_s (theta' = q)"),
    ("heave", "thesis"): ModeSpec("heave", "thesis", "w", ("alpha_w", "beta_w", "gamma_w"), ("w", "q", "delta_s"),
                                  (("w",), ("q",), ("delta_s",)), ("w",), ("q",), ("delta_s",), _heave,
                                  "w' = alpha_w w + beta_w q + gamma_w delta_s"),
}
MODE_NAMES = ("surge", "yaw", "pitch", "heave")


def mode_spec(mode: str, yaw_form: str = "thesis") -> ModeSpec:
    """The form of ``mode`` (``yaw_form`` applies to yaw only); ValueError naming the bad choice."""
    if mode not in MODE_NAMES:
        raise ValueError(f"mode {mode!r}: expected one of {', '.join(MODE_NAMES)}")
    if yaw_form not in YAW_FORMS:
        raise ValueError(f"yaw form {yaw_form!r}: expected one of {', '.join(YAW_FORMS)}")
    return MODES[(mode, yaw_form if mode == "yaw" else "thesis")]


@dataclass(frozen=True)
class Regression:
    """y (m,) and H (m, p) over the intervals ``rows`` (interval k runs from sample k to k+1),
    with their steps ``ts`` [s]."""

    y: np.ndarray
    H: np.ndarray
    rows: np.ndarray
    ts: np.ndarray


def regression(spec: ModeSpec, t, columns, rows=None, discretisation: str = "trapezoid") -> Regression:
    """The rows y_k = (x_{k+1} − x_k)/Ts_k, H_k (module docstring) for the intervals ``rows``
    (default: all, 0..N−2) of a log with times ``t`` and ``columns`` (name -> array)."""
    if discretisation not in DISCRETISATIONS:
        raise ValueError(f"discretisation {discretisation!r}: expected one of {', '.join(DISCRETISATIONS)}")
    t = np.asarray(t, dtype=float)
    k = np.arange(len(t) - 1) if rows is None else np.asarray(rows, dtype=int)
    ts = t[k + 1] - t[k]
    x = np.asarray(columns[spec.output], dtype=float)
    y = (x[k + 1] - x[k]) / ts
    now = {c: np.asarray(columns[c], dtype=float)[k] for c in spec.columns}
    h = np.column_stack(spec.features(now))
    if discretisation == "trapezoid":
        nxt = {c: np.asarray(columns[c], dtype=float)[k + (0 if c in spec.actuators else 1)] for c in spec.columns}
        h = 0.5 * (h + np.column_stack(spec.features(nxt)))
    return Regression(y, h, k, ts)


def time_constant(spec: ModeSpec, theta, columns) -> float | None:
    """The identified equation's fastest time constant [s] (None when it is not stable): surge
    1/(2|α_u| rms u), yaw 1/|α_r|, heave 1/|α_w|, pitch 1/max|λ| of θ'' = α_q θ + β_q θ'. Used to
    place the prefilter's cut-off (asmpc.ident.prefilter.auto_cutoff)."""
    th = dict(zip(spec.parameters, (float(x) for x in theta)))
    if spec.mode == "surge":
        u = np.asarray(columns["u"], dtype=float)
        a = 2.0 * -th["alpha_u"] * float(np.sqrt(np.mean(u * u)))
    elif spec.mode == "yaw":
        a = -th["alpha_r"]
    elif spec.mode == "heave":
        a = -th["alpha_w"]
    else:
        lam = np.linalg.eigvals(np.array([[0.0, 1.0], [th["alpha_q"], th["beta_q"]]]))
        if np.any(lam.real >= 0):
            return None
        a = float(np.max(np.abs(lam)))
    return 1.0 / a if np.isfinite(a) and a > 0 else None
