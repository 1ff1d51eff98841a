"""The LAUV in the vertical plane: decoupled heave and pitch at a cruise speed (the depth channel).

State (z [m, positive down], theta [rad, positive nose up], w [m/s, body heave, positive
down], q [rad/s]); control the stern planes delta_s [rad]. The identification forms of the
thesis, (C.16) and (C.17) with Table C.3 (SPEC §11), plus the depth kinematics:

    z'     = w cos θ - U0 sin θ                (Fossen's kinematics, no roll)
    θ'     = q
    w'     = alpha_w w + beta_w q + gamma_w δs                       (C.16)
    q'     = alpha_q θ + beta_q q + gamma_q w + epsilon_q δs          (C.17)

Readings (docs/vehicles.md, "The depth channel"): the thesis's linear kinematics z' = w (C.10)
is a body-frame statement; in the world frame the vehicle changes depth mainly by pitching,
-U0 sin θ, which (C.10) drops. Angles are read in rad and speeds in m/s: with Table C.3 a full
stern plane (25°) pitches the vehicle at ~0.07 rad/s and a 20° pitch at U0 = 1.5 m/s sinks
or rises at ~0.5 m/s, an AUV's usual dive rate. With epsilon_q < 0 a positive stern plane
pitches nose down, so the vehicle dives.

The planner runs this model at the constant ``speed_mps`` (U0): decoupled from the
horizontal plane, as the thesis's models are. The simulator's plant couples the two planes
(:meth:`LauvDepth.f_at_speed`: the actual surge speed u in the kinematics, fin forces
∝ u²; the horizontal kinematics gain cos θ; asmpc.sim.plant). The model is invariant to
translation in z only ("translation" symmetry, pose axis z): its clouds are stored from
z = 0 for a grid of initial (θ, w, q), its value table is over z relative to the target
depth and the absolute (θ, w, q).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from asmpc.models.base import ParameterRange, Symmetry, half_spacing
from asmpc.models.lauv import check_parameters
from asmpc.models.perturb import ACTUATOR_LIMIT

DEG = math.pi / 180.0
#: the deepest depth any depth table may describe [m] (±, relative): far below the LAUV's 50 m rating
MAX_DEPTH_RANGE_M = 1000.0


@dataclass(frozen=True)
class LauvDepth:
    """The LAUV's vertical plane at cruise speed ``speed_mps`` (module docstring); Table C.3 defaults."""

    alpha_w: float = -0.0850
    beta_w: float = -0.0066
    gamma_w: float = 0.0041
    alpha_q: float = -0.0184
    beta_q: float = -0.7227
    gamma_q: float = 0.0880
    epsilon_q: float = -0.1198
    speed_mps: float = 1.5            # U0, the cruise speed the planner assumes (the LAUV's nominal)
    stern_max_rad: float = 25 * DEG   # |δs| bound (DUNE's fin limit, as the rudder)
    pitch_max_rad: float = 20 * DEG   # |θ| limit: a state constraint of the depth channel

    name: ClassVar[str] = "lauv_depth"
    #: the decoupled channel this model serves ([depth] of a vehicle config; asmpc.config)
    channel: ClassVar[str] = "depth"
    state_names: ClassVar[tuple[str, ...]] = ("z", "theta", "w", "q")
    state_units: ClassVar[tuple[str, ...]] = ("m", "rad", "m/s", "rad/s")
    control_names: ClassVar[tuple[str, ...]] = ("stern",)
    control_units: ClassVar[tuple[str, ...]] = ("rad",)
    invariance: ClassVar[str] = "translation"
    symmetry: ClassVar[Symmetry] = Symmetry("translation", (0,), (1, 2, 3))
    disturbance_names: ClassVar[tuple[str, ...]] = ()
    heading_axes: ClassVar[tuple[int, ...]] = ()
    translation_axes: ClassVar[tuple[int, ...]] = (0,)
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "alpha_w": ParameterRange(-100.0, -1e-9, "1/s", "heave damping (C.16), < 0"),
        "beta_w": ParameterRange(-100.0, 100.0, "m/(s rad)", "heave coupling to q (C.16)"),
        "gamma_w": ParameterRange(-100.0, 100.0, "m/(s² rad)", "stern-plane heave gain (C.16)"),
        "alpha_q": ParameterRange(-100.0, 0.0, "1/s²", "pitch restoring term (C.17), <= 0"),
        "beta_q": ParameterRange(-100.0, -1e-9, "1/s", "pitch damping (C.17), < 0"),
        "gamma_q": ParameterRange(-100.0, 100.0, "rad/(s m)", "pitch coupling to w (C.17)"),
        "epsilon_q": ParameterRange(-100.0, 100.0, "1/s²", "stern-plane pitch gain (C.17), != 0"),
        "speed_mps": ParameterRange(0.0, 10.0, "m/s", "cruise surge speed U0 of the planner", low_open=True),
        "stern_max_rad": ParameterRange(0.0, 45 * DEG, "rad", "|stern plane| bound", low_open=True),
        "pitch_max_rad": ParameterRange(0.0, 80 * DEG, "rad", "|pitch| limit (state constraint)", low_open=True),
    }
    unperturbed_parameters: ClassVar[dict[str, str]] = {
        "speed_mps": "the planner's cruise speed: an operating point, not a model coefficient",
        "stern_max_rad": ACTUATOR_LIMIT, "pitch_max_rad": "an operating limit the controller knows"}

    def __post_init__(self):
        check_parameters(self)
        if self.epsilon_q == 0.0 and self.gamma_w == 0.0:
            raise ValueError("epsilon_q = gamma_w = 0: the stern planes would move nothing")

    # ------------------------------------------------------------------ dynamics
    def f_at_speed(self, x, u, speed, xp=np):
        """The derivative at surge speed ``speed`` [m/s] (the plant's coupling): the kinematics
        take the actual speed and the stern-plane terms scale with (speed / U0)² (fin lift ∝ u²)."""
        th, w, q = x[..., 1], x[..., 2], x[..., 3]
        d = u[..., 0]
        k = (speed / self.speed_mps) ** 2
        zd = w * xp.cos(th) - speed * xp.sin(th)
        wd = self.alpha_w * w + self.beta_w * q + k * self.gamma_w * d
        qd = self.alpha_q * th + self.beta_q * q + self.gamma_q * w + k * self.epsilon_q * d
        return xp.stack([zd, q + 0.0 * th, wd, qd], axis=-1)

    def f(self, x, u, d=None, xp=np):
        """(w cos θ - U0 sin θ, q, w', q') at the cruise speed; ``d`` is unused (no vertical current)."""
        return self.f_at_speed(x, u, self.speed_mps, xp)

    def control_bounds(self):
        return np.array([-self.stern_max_rad]), np.array([self.stern_max_rad])

    def velocity_limits(self):
        """(θ, w, q) ranges: θ within 1.5 x the pitch limit (the grid needs room past the
        constraint); w and q 1.5 x their steady values at full stern plane and the limit pitch."""
        a = np.array([[self.beta_q, self.gamma_q], [self.beta_w, self.alpha_w]])
        b = np.array([self.alpha_q * self.pitch_max_rad + abs(self.epsilon_q) * self.stern_max_rad,
                      abs(self.gamma_w) * self.stern_max_rad])
        q_ss, w_ss = np.abs(np.linalg.solve(a, -b))
        qm = max(1.5 * float(q_ss), 0.05)
        wm = max(1.5 * float(w_ss), 0.05)
        return ((-1.5 * self.pitch_max_rad, 1.5 * self.pitch_max_rad), (-wm, wm), (-qm, qm))

    def state_limits(self):
        return ((-MAX_DEPTH_RANGE_M, MAX_DEPTH_RANGE_M),) + tuple(
            (lo - 10.0, hi + 10.0) for lo, hi in self.velocity_limits())

    def actuator_lag_s(self):
        return (None,)

    def rate_bounds(self, lower, upper):
        """max |dx_i/dt| over the state box and the stern-plane bounds: every rate is affine in
        w, q, δ and bounded by |w| + U0 |sin θ|_max in z; the extremes at the box's corners."""
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        thm = min(max(abs(lo[1]), abs(hi[1])), math.pi / 2)
        wm, qm = max(abs(lo[2]), abs(hi[2])), max(abs(lo[3]), abs(hi[3]))
        dm = self.stern_max_rad
        zd = wm + self.speed_mps * math.sin(thm)
        wd = abs(self.alpha_w) * wm + abs(self.beta_w) * qm + abs(self.gamma_w) * dm
        qd = abs(self.alpha_q) * thm + abs(self.beta_q) * qm + abs(self.gamma_q) * wm + abs(self.epsilon_q) * dm
        return np.array([zd, qm, wd, qd])

    def lipschitz_x(self) -> float:
        """Frobenius norm of the entry-wise sup of |∂f/∂x|: ∂z'/∂θ <= |w| + U0, ∂z'/∂w <= 1,
        θ' = q (1), the linear heave and pitch rows."""
        _, (_, wm), _ = self.velocity_limits()
        return float(math.sqrt((wm + self.speed_mps) ** 2 + 1 + 1 + self.alpha_w ** 2 + self.beta_w ** 2
                               + self.alpha_q ** 2 + self.beta_q ** 2 + self.gamma_q ** 2))

    def control_epsilon(self, levels_per_axis) -> float:
        """ε of Prop. 5.5.1: |Δf| <= sqrt(gamma_w² + epsilon_q²) h, h the half spacing of δs."""
        lo, hi = self.control_bounds()
        h = half_spacing(lo, hi, levels_per_axis)[0]
        return float(math.hypot(self.gamma_w, self.epsilon_q) * h)

    def parameters(self) -> dict:
        return asdict(self)

    def sources(self) -> dict:
        return {
            "alpha_w": "Table C.3: -0.0850 (heave (C.16))", "beta_w": "Table C.3: -0.0066",
            "gamma_w": "Table C.3: 0.0041 (δs in rad)", "alpha_q": "Table C.3: -0.0184 (pitch (C.17))",
            "beta_q": "Table C.3: -0.7227", "gamma_q": "Table C.3: 0.0880", "epsilon_q": "Table C.3: -0.1198",
            "speed_mps": "the LAUV's nominal 1.5 m/s (SPEC §11)",
            "stern_max_rad": "25° (DUNE VSIM c_max_act = 0.4363 rad; the thesis gives none)",
            "pitch_max_rad": "20°: a usual AUV pitch limit (the thesis gives none)",
        }
