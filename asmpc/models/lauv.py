"""The LAUV (LSTS, Porto) in the horizontal plane: decoupled surge and yaw, two parameter sets.

State (x [m], y [m], psi [rad], u [m/s], r [rad/s]); controls (propeller, rudder [rad]).
Sway is neglected (v = 0), as in the thesis's decoupled models (App. C, (C.1), (C.2)).
Body velocities are relative to the water: an ocean current ``d`` = (c_x, c_y) [m/s, world
frame] enters only the kinematics, x' = u cos psi + c_x, y' = u sin psi + c_y, so with a
constant uniform current a path is the still-water path plus c·t (exactly).

- :class:`Lauv` ("lauv"): the thesis's identified model (C.15), (C.2)/(C.18), Table C.3.
- :class:`LauvDune` ("lauv_dune"): the physical set of LSTS DUNE's VSIM LAUV
  (``etc/common/vsim-models.ini``; ``src/Simulators/VSIM``), reduced to surge and yaw.

Both sets, the readings chosen where the sources are ambiguous and the figures they give
(speeds, time constants, turning radius) are in docs/vehicles.md.

Model error (``[plant] parameter_scale``, ``model_error``; asmpc.models.perturb): the dynamic
coefficients are perturbable -- ``lauv``: alpha_u, beta_u, alpha_r, beta_r; ``lauv_dune``:
the inertias, drags, body lift, fin force and position, and the engine's K1, K2 and max force.
Not perturbable (``unperturbed_parameters``): the actuator limits (propeller/rpm bounds,
rudder_max_rad: commanded limits the controller knows, set in the plant by ``[plant]``
control_lower/upper) and ``yaw_fins`` (an integer count). A factor > 0 keeps every sign.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np

from asmpc.models.base import ParameterRange, Symmetry, current_of, half_spacing
from asmpc.models.perturb import ACTUATOR_LIMIT, INTEGER_COUNT
from asmpc.models.unicycle import MAX_RANGE_M, Unicycle

DEG = math.pi / 180.0
#: DUNE VSIM's full fin actuation (``c_max_act`` in src/Simulators/VSIM/VSIM/Fin.hpp) [rad]
DUNE_FIN_MAX_ACT_RAD = 0.4363


def check_parameters(model) -> None:
    """Every declared parameter is a finite number (an int where declared) within its range."""
    for k, r in model.parameter_ranges.items():
        v = getattr(model, k)
        ok_type = isinstance(v, int) if r.integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type or not math.isfinite(v) or not r.admits(v):
            raise ValueError(f"{k} = {v!r}: expected {r.describe()}")


def check_order(model, low: str, high: str) -> None:
    a, b = getattr(model, low), getattr(model, high)
    if not a <= b:
        raise ValueError(f"{low} = {a!r}: expected <= {high} ({b!r})")


def pose_limits():
    """±100 km of position, ±2π of heading (where a value grid's bounds may lie)."""
    return ((-MAX_RANGE_M, MAX_RANGE_M), (-MAX_RANGE_M, MAX_RANGE_M), (-2 * math.pi, 2 * math.pi))


def kinematics(x, speed_u, speed_v, d, xp):
    """World-frame position rates of body velocities (u, v) plus the current."""
    psi = x[..., 2]
    c, s = xp.cos(psi), xp.sin(psi)
    cx, cy = current_of(d, xp, psi)
    return speed_u * c - speed_v * s + cx, speed_u * s + speed_v * c + cy


def absmax(lo, hi) -> float:
    return float(max(abs(lo), abs(hi)))


class _SurgeYaw:
    """What the two LAUV sets share: names, symmetry, limits, the reduction and the checks."""

    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "psi", "u", "r")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "rad", "m/s", "rad/s")
    control_names: ClassVar[tuple[str, ...]] = ("propeller", "rudder")
    invariance: ClassVar[str] = "se2"
    symmetry: ClassVar[Symmetry] = Symmetry("se2", (0, 1, 2), (3, 4))
    disturbance_names: ClassVar[tuple[str, ...]] = ("current_x", "current_y")
    heading_axes: ClassVar[tuple[int, ...]] = (2,)
    translation_axes: ClassVar[tuple[int, ...]] = (0, 1)
    #: margin on the steady states for velocity_limits (a first-order mode does not overshoot)
    margin: ClassVar[float] = 1.1

    # -- to be provided: surge_accel(u, n, xp), yaw_accel(u, r, delta, xp), steady_speed(n),
    #    steady_turn_rate(u, delta), propeller_bounds(), rudder_max

    def f(self, x, u, d=None, xp=np):
        """(u cos psi + c_x, u sin psi + c_y, r, u', r'); ``d`` = current (c_x, c_y) [m/s] or None."""
        su, r = x[..., 3], x[..., 4]
        n, delta = u[..., 0], u[..., 1]
        xd, yd = kinematics(x, su, 0.0 * su, d, xp)
        return xp.stack([xd, yd, r + 0.0 * su, self.surge_accel(su, n, xp), self.yaw_accel(su, r, delta, xp)], axis=-1)

    def control_bounds(self):
        lo, hi = self.propeller_bounds()
        return np.array([lo, -self.rudder_max_rad]), np.array([hi, self.rudder_max_rad])

    def velocity_limits(self):
        """(u, r) ranges: u from rest to 1.1 x the steady speed at full propeller; |r| up to
        1.1 x the steady turn rate at that speed and full rudder (surge and yaw are first
        order and decoupled here: no transient leaves these bounds from inside them)."""
        lo, hi = self.propeller_bounds()
        umax = self.steady_speed(hi)
        rmax = abs(self.steady_turn_rate(umax, self.rudder_max_rad))
        return ((0.0, self.margin * umax), (-self.margin * rmax, self.margin * rmax))

    def state_limits(self):
        return pose_limits() + self.velocity_limits()

    def actuator_lag_s(self):
        """The sources give no actuator lag for either control (None, None)."""
        return (None, None)

    def kinematic_reduction(self) -> Unicycle:
        """The pose-only planning model. min_speed = the steady surge speed at the smallest
        propeller command, max_speed = the steady speed at the largest; max_turn_rate = the
        steady turn rate at full rudder *at min_speed*: the turn rate grows with speed
        (fin moment ∝ u²), so every (speed, turn rate) the unicycle may command is a steady
        state the vehicle can hold (an inner approximation of its steady-state set)."""
        lo, hi = self.propeller_bounds()
        wmin, wmax = self.steady_speed(lo), self.steady_speed(hi)
        return Unicycle(min_speed_mps=float(wmin), max_speed_mps=float(wmax),
                        max_turn_rate_radps=float(min(abs(self.steady_turn_rate(wmin, self.rudder_max_rad)), 10.0)))

    def parameters(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Lauv(_SurgeYaw):
    """The thesis's identified LAUV (App. C, Table C.3), surge and yaw decoupled.

    u' = alpha_u u|u| + beta_u n|n|               (C.15), alpha_u with the sign of (C.29)
    r' = alpha_r r + beta_r u|u| delta            (C.2) in identification form: the fin moment
                                                   N_delta = ½ x_fin ∂C_f/∂α A_f u|u| (App. C)

    Readings (the thesis's units are ambiguous; docs/vehicles.md):
    - u in m/s; n is the propeller command in the thesis's "volt" units of Fig. C.4 (axis to
      ~3.5). Then u_∞ = n sqrt(beta_u / -alpha_u) = 0.524 n: 1.83 m/s at 3.5 V, the nominal
      1.5 m/s at 2.86 V, and the surge time constant 1/(2 |alpha_u| u) = 9.2 s at 1.5 m/s,
      the thesis's τ_u ≈ 10 s. (n in percent would give 52 m/s; n as a fraction 0.52 m/s.)
    - propeller bounds [1.75, 3.5] V: the thesis keeps the propeller at or above 50 % for
      controllability (§C.3) and Fig. C.4 tops out at ~3.5 -> 100 % = 3.5 V.
    - rudder delta in rad, |delta| <= 25° (DUNE's fin limit; the thesis gives none);
      r in rad/s. This gives τ_r = 1/|alpha_r| = 45 s and a full-rudder yaw acceleration
      |beta_r| u² delta = 0.11 rad/s² at 1.5 m/s: a 90° turn in ~5 s, as DUNE's set does
      (~3 s); but its steady full-rudder turn rate, 5.1 rad/s at 1.5 m/s, lies far beyond
      the identification data (turns of a few seconds never reach it).
    """

    alpha_u: float = -0.0364
    beta_u: float = 0.0100
    alpha_r: float = -0.0220
    beta_r: float = -0.1149
    propeller_min: float = 1.75
    propeller_max: float = 3.5
    rudder_max_rad: float = 25 * DEG

    name: ClassVar[str] = "lauv"
    control_units: ClassVar[tuple[str, ...]] = ("V", "rad")
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "alpha_u": ParameterRange(-10.0, -1e-9, "1/m", "surge quadratic drag / mass (C.15), < 0"),
        "beta_u": ParameterRange(0.0, 10.0, "m/(s² V²)", "propeller gain (C.15)", low_open=True),
        "alpha_r": ParameterRange(-100.0, -1e-9, "1/s", "yaw linear damping / inertia (C.2), < 0"),
        "beta_r": ParameterRange(-100.0, -1e-9, "1/(m² rad)", "rudder gain on u|u| delta (C.2), < 0"),
        "propeller_min": ParameterRange(0.0, 100.0, "V", "smallest propeller command (>= 50 %, §C.3)", low_open=True),
        "propeller_max": ParameterRange(0.0, 100.0, "V", "largest propeller command", low_open=True),
        "rudder_max_rad": ParameterRange(0.0, 45 * DEG, "rad", "|rudder| bound", low_open=True),
    }
    #: not scaled by a model error (module docstring): the actuator limits
    unperturbed_parameters: ClassVar[dict[str, str]] = {
        "propeller_min": ACTUATOR_LIMIT, "propeller_max": ACTUATOR_LIMIT, "rudder_max_rad": ACTUATOR_LIMIT}

    def __post_init__(self):
        check_parameters(self)
        check_order(self, "propeller_min", "propeller_max")

    def surge_accel(self, u, n, xp=np):
        return self.alpha_u * u * xp.abs(u) + self.beta_u * n * xp.abs(n)

    def yaw_accel(self, u, r, delta, xp=np):
        return self.alpha_r * r + self.beta_r * u * xp.abs(u) * delta

    def propeller_bounds(self):
        return float(self.propeller_min), float(self.propeller_max)

    def steady_speed(self, n):
        """u_∞ = sign(n) |n| sqrt(beta_u / -alpha_u)."""
        return float(np.sign(n) * abs(n) * math.sqrt(self.beta_u / -self.alpha_u))

    def steady_turn_rate(self, u, delta):
        """r_∞ = beta_r u|u| delta / -alpha_r."""
        return float(self.beta_r * u * abs(u) * delta / -self.alpha_r)

    def rate_bounds(self, lower, upper):
        """max |dx_i/dt| over the state box and the control bounds (still water): u' and r'
        are monotone in each of u, r, n, delta, so the extremes lie at the box's corners."""
        lo_u, hi_u, lo_r, hi_r = float(lower[3]), float(upper[3]), float(lower[4]), float(upper[4])
        (n0, d0), (n1, d1) = zip(*self.control_bounds())
        us, rs, ns, ds = (lo_u, hi_u), (lo_r, hi_r), (n0, n1), (d0, d1)
        du = max(abs(self.surge_accel(a, b)) for a in us for b in ns)
        dr = max(abs(self.yaw_accel(a, b, c)) for a in us for b in rs for c in ds)
        v = absmax(lo_u, hi_u)
        return np.array([v, v, absmax(lo_r, hi_r), du, dr])

    def lipschitz_x(self) -> float:
        """Euclidean Lipschitz bound of f in x over velocity_limits: the Frobenius norm of
        the entry-wise sup of |∂f/∂x|: kinematics (|u|, 1 per row pair), ψ' = r (1),
        ∂u'/∂u = 2|alpha_u||u|, ∂r'/∂r = |alpha_r|, ∂r'/∂u = 2|beta_r||u| delta_max."""
        (_, um), _ = self.velocity_limits()
        dm = self.rudder_max_rad
        return float(math.sqrt(um ** 2 + 1 + 1 + (2 * self.alpha_u * um) ** 2 + self.alpha_r ** 2
                               + (2 * self.beta_r * um * dm) ** 2))

    def control_epsilon(self, levels_per_axis) -> float:
        """ε of Prop. 5.5.1 (Euclidean over f's rows): with h = the half spacing of the levels,
        |Δu'| <= beta_u · 2 n_max · h_n (|d(n|n|)/dn| = 2|n|) and |Δr'| <= |beta_r| u_max² h_delta,
        u_max the largest |u| in velocity_limits."""
        lo, hi = self.control_bounds()
        h = half_spacing(lo, hi, levels_per_axis)
        (_, um), _ = self.velocity_limits()
        nmax = absmax(lo[0], hi[0])
        return float(math.hypot(self.beta_u * 2 * nmax * h[0], abs(self.beta_r) * um * um * h[1]))

    def sources(self) -> dict:
        return {
            "alpha_u": "Table C.3 (0.0364) with the sign of (C.29): u(k+1) - u(k) = -0.0364 u|u| Ts + 0.0100 n|n| Ts",
            "beta_u": "Table C.3 / (C.29): 0.0100; n in the 'volt' units of Fig. C.4",
            "alpha_r": "Table C.3: -0.0220 (yaw, side-slip neglected, (C.2)); r in rad/s",
            "beta_r": "Table C.3: -0.1149, read as the gain on u|u| delta (N_delta = ½ x_fin ∂C_f/∂α A_f u|u|, App. C); delta in rad",
            "propeller_min": "§C.3: the propeller should not go below 50 % for controllability: 50 % of 3.5 V",
            "propeller_max": "Fig. C.4: the propeller command axis tops out at ~3.5 'volt' (= 100 %)",
            "rudder_max_rad": "25° (DUNE VSIM c_max_act = 0.4363 rad; the thesis gives no bound)",
        }


@dataclass(frozen=True)
class LauvDune(_SurgeYaw):
    """The LAUV of LSTS DUNE's VSIM (etc/common/vsim-models.ini, [VSIM/Model/lauv]), surge + yaw.

    m_u u' = X_u u + X_u|u| u|u| + T(n, u)
    I_r r' = N_r r + N_r|r| r|r| + N_ur u r + N_delta u² delta

    - m_u = 19 kg, I_r = 2.1 kg m²: VSIM's "Inertial Matrix" entries, which VSIM divides the
      forces by (rigid body + added mass; 19 = the pre-2013 mass 18 kg + 1 kg added mass --
      the 24 kg mass of today's file enters only VSIM's Coriolis and restoring terms).
    - drag: linear (1,1) -2.4, (6,6) -9.7; quadratic (1,1) -2.4, (6,6) -9.1; body lift
      N_ur = -1.53 (VSIM "Body Lift Coefficients"[7]: N = (6.0 v - 1.53 r) u).
    - rudder: VSIM fin i gives the force (F_i/2)(delta/0.4363) U² and the yaw moment
      x_fin (|F_i|/2)(delta/0.4363) U² (Fin.cpp). Of the 4 fins in a "+", fins 0 and 3 (the
      vertical pair, force along y) act in yaw and take the rudder command; fins 1 and 2 act
      in pitch. N_delta = 2 x_fin (9.64/2)/0.4363 = -10.05 N m/(rad (m/s)²).
    - thrust: VSIM's engine (Engine.cpp): s = n/60 rps, T = clip((K1 s - K2 U)|s|, ±12 N),
      K1 = 0.96, K2 = 12.6, n <= 2500 rpm, U = |u| here.
    Dropped with the sway (v = 0) and the vertical plane: the cross drag terms (2,6), (6,2),
    (3,5), (5,3), the body lift terms in v, the Coriolis terms (all ∝ v, w, p or q), the
    fins' sway force, restoring forces.
    """

    inertia_u_kg: float = 19.0
    inertia_r_kgm2: float = 2.1
    x_u: float = -2.4
    x_uu: float = -2.4
    n_r: float = -9.7
    n_rr: float = -9.1
    n_ur: float = -1.53
    fin_force_n: float = 9.64
    fin_x_m: float = -0.455
    yaw_fins: int = 2
    engine_k1: float = 0.96
    engine_k2: float = 12.6
    engine_max_force_n: float = 12.0
    rpm_min: float = 750.0
    rpm_max: float = 2500.0
    rudder_max_rad: float = 25 * DEG

    name: ClassVar[str] = "lauv_dune"
    control_units: ClassVar[tuple[str, ...]] = ("rpm", "rad")
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "inertia_u_kg": ParameterRange(0.0, 1000.0, "kg", "surge mass + added mass", low_open=True),
        "inertia_r_kgm2": ParameterRange(0.0, 1000.0, "kg m²", "yaw inertia + added inertia", low_open=True),
        "x_u": ParameterRange(-1000.0, 0.0, "kg/s", "surge linear drag X_u (<= 0)"),
        "x_uu": ParameterRange(-1000.0, 0.0, "kg/m", "surge quadratic drag X_u|u| (<= 0)"),
        "n_r": ParameterRange(-1000.0, 0.0, "kg m²/s", "yaw linear drag N_r (<= 0)"),
        "n_rr": ParameterRange(-1000.0, 0.0, "kg m²", "yaw quadratic drag N_r|r| (<= 0)"),
        "n_ur": ParameterRange(-1000.0, 0.0, "kg m", "yaw body lift N_ur (<= 0)"),
        "fin_force_n": ParameterRange(0.0, 1000.0, "N/(m/s)²", "VSIM fin force coefficient (twice a fin's full-deflection force)", low_open=True),
        "fin_x_m": ParameterRange(-5.0, 0.0, "m", "fins' x position (aft of the origin)", low_open=False),
        "yaw_fins": ParameterRange(1, 4, "", "fins acting in yaw", integer=True),
        "engine_k1": ParameterRange(0.0, 100.0, "N/rps²", "VSIM engine K_1 (thrust K1 s|s|)", low_open=True),
        "engine_k2": ParameterRange(0.0, 1000.0, "N s/(m rps)", "VSIM engine K_2 (advance-speed loss)"),
        "engine_max_force_n": ParameterRange(0.0, 1000.0, "N", "VSIM engine max force", low_open=True),
        "rpm_min": ParameterRange(0.0, 2500.0, "rpm", "smallest propeller command", low_open=True),
        "rpm_max": ParameterRange(0.0, 2500.0, "rpm", "largest propeller command (VSIM: 2500)", low_open=True),
        "rudder_max_rad": ParameterRange(0.0, 25.0001 * DEG, "rad", "|rudder| bound (VSIM: 0.4363 = 25°)", low_open=True),
    }
    #: not scaled by a model error (module docstring): the actuator limits and the fin count
    unperturbed_parameters: ClassVar[dict[str, str]] = {
        "yaw_fins": "the number of fins acting in yaw, " + INTEGER_COUNT,
        "rpm_min": ACTUATOR_LIMIT, "rpm_max": ACTUATOR_LIMIT, "rudder_max_rad": ACTUATOR_LIMIT}

    def __post_init__(self):
        check_parameters(self)
        check_order(self, "rpm_min", "rpm_max")
        if self.fin_x_m == 0.0:
            raise ValueError("fin_x_m = 0.0: expected < 0 (fins aft of the origin give the yaw moment)")

    @property
    def n_delta(self) -> float:
        """N_delta [N m/(rad (m/s)²)] = yaw_fins · x_fin · (F/2) / 0.4363."""
        return self.yaw_fins * self.fin_x_m * (self.fin_force_n / 2) / DUNE_FIN_MAX_ACT_RAD

    def thrust(self, u, n, xp=np):
        s = n / 60.0
        t = (self.engine_k1 * s - self.engine_k2 * xp.abs(u)) * xp.abs(s)
        return xp.clip(t, -self.engine_max_force_n, self.engine_max_force_n)

    def surge_accel(self, u, n, xp=np):
        return (self.x_u * u + self.x_uu * u * xp.abs(u) + self.thrust(u, n, xp)) / self.inertia_u_kg

    def yaw_accel(self, u, r, delta, xp=np):
        return (self.n_r * r + self.n_rr * r * xp.abs(r) + self.n_ur * u * r
                + self.n_delta * u * u * delta) / self.inertia_r_kgm2

    def propeller_bounds(self):
        return float(self.rpm_min), float(self.rpm_max)

    def steady_speed(self, n):
        """The u >= 0 root of X_u u + X_u|u| u² + T(n, u) = 0 (T decreases in u: bisection)."""
        lo, hi = 0.0, 50.0
        g = lambda v: self.x_u * v + self.x_uu * v * v + float(self.thrust(v, n))
        if g(0.0) <= 0.0:
            return 0.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if g(mid) > 0 else (lo, mid)
        return 0.5 * (lo + hi)

    def steady_turn_rate(self, u, delta):
        """The root of N_r r + N_r|r| r|r| + N_ur u r + N_delta u² delta = 0 (a quadratic)."""
        m = self.n_delta * u * u * delta              # the fin moment; r has its sign
        a, b = -self.n_rr, -(self.n_r + self.n_ur * u)
        if a == 0.0:
            return float(m / b) if b else 0.0
        k = abs(m)
        r = (-b + math.sqrt(b * b + 4 * a * k)) / (2 * a)
        return float(math.copysign(r, m))

    def rate_bounds(self, lower, upper):
        """max |dx_i/dt| bounds over the state box and the control bounds (still water): the
        sum of the terms' largest magnitudes (the thrust at most its clamp)."""
        um, rm = absmax(lower[3], upper[3]), absmax(lower[4], upper[4])
        du = (abs(self.x_u) * um + abs(self.x_uu) * um * um + self.engine_max_force_n) / self.inertia_u_kg
        dr = (abs(self.n_r) * rm + abs(self.n_rr) * rm * rm + abs(self.n_ur) * um * rm
              + abs(self.n_delta) * um * um * self.rudder_max_rad) / self.inertia_r_kgm2
        return np.array([um, um, rm, du, dr])

    def _unclamped_s_max(self, um: float) -> float:
        """The largest rps s <= s_max at which the thrust is below its clamp for some u in
        [0, um]: K1 s² - K2 um s < T_max (beyond it dT/du = dT/ds = 0)."""
        smax = self.rpm_max / 60.0
        k1, k2, t = self.engine_k1, self.engine_k2, self.engine_max_force_n
        return min(smax, (k2 * um + math.sqrt((k2 * um) ** 2 + 4 * k1 * t)) / (2 * k1))

    def _thrust_ds_bound(self, um: float) -> float:
        """sup |dT/ds| over the unclamped region (s in the bounds, u in [0, um]):
        dT/ds = 2 K1 s - K2 u; where K1 s² - K2 u s < T_max, 2 K1 s - K2 u < 2 T_max/s + K2 u,
        so dT/ds <= 2 K1 min(s*, s_max) with s* the crossing of 2 K1 s and 2 T_max/s + K2 um;
        -dT/ds <= K2 um."""
        smax = self.rpm_max / 60.0
        k1, k2, t = self.engine_k1, self.engine_k2, self.engine_max_force_n
        s_star = (k2 * um + math.sqrt((k2 * um) ** 2 + 16 * k1 * t)) / (4 * k1)
        return max(2 * k1 * min(s_star, smax), k2 * um)

    def lipschitz_x(self) -> float:
        """Euclidean Lipschitz bound of f in x over velocity_limits (Frobenius norm of the
        entry-wise sup of |∂f/∂x|). ∂u'/∂u <= (|X_u| + 2|X_u|u|| u_max + K2 s_c)/m_u, s_c the
        largest rps at which the thrust is not clamped: VSIM's advance-speed term K2 s makes
        the surge stiff (time constant ~0.08 s at 1.5 m/s, 0.07 s just below the clamp) and
        this bound large (~18 1/s); the term is a contraction, so a one-sided bound would be
        far smaller (the compiler uses this one). The smooth alternative thrust
        (engine_k1 = 0.006912, engine_k2 = 0: T = 12 N (n/2500)|n/2500|) gives ~2.2 1/s."""
        (_, um), (_, rm) = self.velocity_limits()
        a = (abs(self.x_u) + 2 * abs(self.x_uu) * um + self.engine_k2 * self._unclamped_s_max(um)) / self.inertia_u_kg
        b = (abs(self.n_r) + 2 * abs(self.n_rr) * rm + abs(self.n_ur) * um) / self.inertia_r_kgm2
        c = (abs(self.n_ur) * rm + 2 * abs(self.n_delta) * um * self.rudder_max_rad) / self.inertia_r_kgm2
        return float(math.sqrt(um ** 2 + 1 + 1 + a * a + b * b + c * c))

    def control_epsilon(self, levels_per_axis) -> float:
        """ε of Prop. 5.5.1 (Euclidean): the clamp is 1-Lipschitz and flat where active, so
        |ΔT| <= min(sup|dT/ds| · h_n/60, 2 T_max) (sup over the unclamped region, see
        ``_thrust_ds_bound``) and |Δu'| <= that / m_u; |Δr'| <= |N_delta| u_max² h_delta / I_r."""
        lo, hi = self.control_bounds()
        h = half_spacing(lo, hi, levels_per_axis)
        (_, um), _ = self.velocity_limits()
        dt = min(self._thrust_ds_bound(um) * h[0] / 60.0, 2 * self.engine_max_force_n)
        du = dt / self.inertia_u_kg
        dr = abs(self.n_delta) * um * um * h[1] / self.inertia_r_kgm2
        return float(math.hypot(du, dr))

    def sources(self) -> dict:
        ini = "DUNE etc/common/vsim-models.ini [VSIM/Model/lauv]"
        return {
            "inertia_u_kg": f"{ini}: Inertial Matrix (1,1) = 19 (rigid + added mass; mass = 24 kg, 18 before 2013)",
            "inertia_r_kgm2": f"{ini}: Inertial Matrix (6,6) = 2.1",
            "x_u": f"{ini}: Linear Drag Coefficients (1,1) = -2.4",
            "x_uu": f"{ini}: Quadratic Drag Coefficients (1,1) = -2.4",
            "n_r": f"{ini}: Linear Drag Coefficients (6,6) = -9.7",
            "n_rr": f"{ini}: Quadratic Drag Coefficients (6,6) = -9.1",
            "n_ur": f"{ini}: Body Lift Coefficients [7] = -1.53 (N += -1.53 u r, UUV.cpp)",
            "fin_force_n": f"{ini}: Fin Force 0/3 = (0, 9.64, 0); Fin.cpp: force = F/2 (delta/0.4363) U²",
            "fin_x_m": f"{ini}: Fin Position x = -0.455",
            "yaw_fins": f"{ini}: Fin Count = 4; fins 0 and 3 (vertical, force along y) act in yaw",
            "engine_k1": f"{ini}: Engine Parameters 0 = (0.96, 12.6, 2500): K_1; Engine.cpp T = (K1 s - K2 U)|s|",
            "engine_k2": f"{ini}: Engine Parameters 0: K_2 = 12.6",
            "engine_max_force_n": f"{ini}: Engine Max Force = 12",
            "rpm_min": "choice: 750 rpm, steady 0.93 m/s = the thesis set's speed at its 50 % propeller floor (§C.3)",
            "rpm_max": f"{ini}: Engine Parameters 0 [2] = 2500 rpm",
            "rudder_max_rad": "DUNE src/Simulators/VSIM/VSIM/Fin.hpp: c_max_act = 0.4363 rad (25°)",
        }
