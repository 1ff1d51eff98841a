"""The REMUS 100 in the horizontal plane (surge, sway, yaw) with Prestero's (MIT/WHOI 2001)
coefficients.

State (x [m], y [m], psi [rad], u [m/s], v [m/s], r [rad/s]); controls (propeller [rpm],
rudder [rad]). Prestero's equations with x_G = y_G = 0 restricted to w = p = q = 0:

  (m - X_u̇) u̇           = X_u|u| u|u| + (m + X_vr) v r + X_rr r² + T(n)
  (m - Y_v̇) v̇ - Y_ṙ ṙ    = Y_v|v| v|v| + Y_r|r| r|r| + Y_uv u v + (Y_ur - m) u r + Y_uuδr u² δ
  -N_v̇ v̇ + (I_zz - N_ṙ) ṙ = N_v|v| v|v| + N_r|r| r|r| + N_uv u v + N_ur u r + N_uuδr u² δ

m v r and -m u r are the rigid-body Coriolis terms; X_vr v r + X_rr r² the added-mass
Coriolis terms in surge (Prestero's X_vr = -Y_v̇, X_rr = -Y_ṙ); Prestero's Y_ur, N_uv, N_ur
already hold the added-mass (Munk) parts. The 2 x 2 sway-yaw mass matrix is solved in
closed form in f. Thrust T = X_prop (n / n_0)|n / n_0| with Prestero's X_prop = 3.86 N at
n_0 = 1500 rpm (his trial point, ~1.5 m/s): the thrust that balances his own drag; see
docs/vehicles.md for why not Fossen's propeller, and for Y_v|v| (-1310 vs -131).
A current d = (c_x, c_y) [m/s, world frame] enters only the kinematics (body velocities
are relative to the water).

Model error (``[plant] parameter_scale``, ``model_error``; asmpc.models.perturb): the mass,
inertia, added masses, hydrodynamic coefficients, rudder coefficients and ``thrust_n`` are
perturbable, each independently (so Prestero's identities X_vr = -Y_v̇, X_rr = -Y_ṙ no longer
hold exactly in a perturbed plant). Not perturbable (``unperturbed_parameters``): the actuator
limits (rpm_min, rpm_max, rudder_max_rad), the actuator lags (propeller_lag_s, rudder_lag_s:
``[plant] lag_s`` sets the plant's) and ``thrust_rpm`` (the reference speed of thrust_n: scaling
it is scaling thrust_n by 1/factor²). The perturbed sway-yaw mass matrix must stay positive
definite (checked).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, asdict
from typing import ClassVar

import numpy as np

from asmpc.models.base import ParameterRange, Symmetry, half_spacing
from asmpc.models.lauv import DEG, absmax, check_order, check_parameters, kinematics, pose_limits
from asmpc.models.perturb import ACTUATOR_LAG, ACTUATOR_LIMIT
from asmpc.models.unicycle import Unicycle

_P = "Prestero 2001 (MIT/WHOI thesis), Table of coefficients"
_S = "2nd: Sgarioto (DSTO) REMUS coefficient file, Hall & Anstee trim study"


def _coef(low, high, unit, meaning):
    return ParameterRange(low, high, unit, meaning)


@dataclass(frozen=True)
class Remus100:
    mass_kg: float = 30.48
    izz_kgm2: float = 3.45
    x_udot: float = -0.93
    y_vdot: float = -35.5
    y_rdot: float = 1.93
    n_vdot: float = 1.93
    n_rdot: float = -4.88
    x_uu: float = -1.62
    x_vr: float = 35.5
    x_rr: float = -1.93
    y_vv: float = -1310.0
    y_rr: float = 0.632
    y_uv: float = -28.6
    y_ur: float = 5.22
    n_vv: float = -3.18
    n_rr: float = -94.0
    n_uv: float = -24.0
    n_ur: float = -2.00
    y_uudr: float = 9.64
    n_uudr: float = -6.15
    thrust_n: float = 3.86
    thrust_rpm: float = 1500.0
    rpm_min: float = 750.0
    rpm_max: float = 1525.0
    rudder_max_rad: float = 15 * DEG
    propeller_lag_s: float = 1.0
    rudder_lag_s: float = 0.1

    name: ClassVar[str] = "remus100"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "psi", "u", "v", "r")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "rad", "m/s", "m/s", "rad/s")
    control_names: ClassVar[tuple[str, ...]] = ("propeller", "rudder")
    control_units: ClassVar[tuple[str, ...]] = ("rpm", "rad")
    invariance: ClassVar[str] = "se2"
    symmetry: ClassVar[Symmetry] = Symmetry("se2", (0, 1, 2), (3, 4, 5))
    disturbance_names: ClassVar[tuple[str, ...]] = ("current_x", "current_y")
    heading_axes: ClassVar[tuple[int, ...]] = (2,)
    translation_axes: ClassVar[tuple[int, ...]] = (0, 1)
    margin: ClassVar[float] = 1.2
    parameter_ranges: ClassVar[dict[str, ParameterRange]] = {
        "mass_kg": ParameterRange(0.0, 1000.0, "kg", "mass m", low_open=True),
        "izz_kgm2": ParameterRange(0.0, 1000.0, "kg m²", "yaw moment of inertia I_zz", low_open=True),
        "x_udot": _coef(-1000.0, 0.0, "kg", "added mass X_u̇ (<= 0)"),
        "y_vdot": _coef(-1e4, 0.0, "kg", "added mass Y_v̇ (<= 0)"),
        "y_rdot": _coef(-1000.0, 1000.0, "kg m/rad", "added mass Y_ṙ"),
        "n_vdot": _coef(-1000.0, 1000.0, "kg m", "added mass N_v̇"),
        "n_rdot": _coef(-1000.0, 0.0, "kg m²/rad", "added inertia N_ṙ (<= 0)"),
        "x_uu": _coef(-1000.0, 0.0, "kg/m", "axial drag X_u|u| (<= 0)"),
        "x_vr": _coef(-1e4, 1e4, "kg/rad", "added-mass cross term X_vr"),
        "x_rr": _coef(-1000.0, 1000.0, "kg m/rad", "added-mass cross term X_rr"),
        "y_vv": _coef(-1e5, 0.0, "kg/m", "cross-flow drag Y_v|v| (<= 0)"),
        "y_rr": _coef(-1000.0, 1000.0, "kg m/rad²", "cross-flow drag Y_r|r|"),
        "y_uv": _coef(-1e4, 1e4, "kg/m", "body lift + fin Y_uv"),
        "y_ur": _coef(-1e4, 1e4, "kg/rad", "added mass + fin Y_ur"),
        "n_vv": _coef(-1e4, 1e4, "kg", "cross-flow drag N_v|v|"),
        "n_rr": _coef(-1e4, 0.0, "kg m²/rad²", "cross-flow drag N_r|r| (<= 0)"),
        "n_uv": _coef(-1e4, 1e4, "kg", "body lift + Munk + fin N_uv"),
        "n_ur": _coef(-1e4, 1e4, "kg m/rad", "added mass + fin N_ur"),
        "y_uudr": _coef(-1e4, 1e4, "kg/(m rad)", "rudder sway force Y_uuδr"),
        "n_uudr": _coef(-1e4, 1e4, "kg/rad", "rudder yaw moment N_uuδr"),
        "thrust_n": ParameterRange(0.0, 1000.0, "N", "propeller thrust X_prop at thrust_rpm", low_open=True),
        "thrust_rpm": ParameterRange(0.0, 1e4, "rpm", "propeller speed of thrust_n", low_open=True),
        "rpm_min": ParameterRange(0.0, 1e4, "rpm", "smallest propeller command", low_open=True),
        "rpm_max": ParameterRange(0.0, 1e4, "rpm", "largest propeller command", low_open=True),
        "rudder_max_rad": ParameterRange(0.0, 45 * DEG, "rad", "|rudder| bound", low_open=True),
        "propeller_lag_s": ParameterRange(0.0, 100.0, "s", "propeller first-order lag T_n (0 = none)"),
        "rudder_lag_s": ParameterRange(0.0, 100.0, "s", "rudder first-order lag T_δ (0 = none)"),
    }
    #: not scaled by a model error (module docstring): actuator limits and lags, the thrust's reference rpm
    unperturbed_parameters: ClassVar[dict[str, str]] = {
        "thrust_rpm": ("the reference propeller speed of thrust_n, not a coefficient (T = thrust_n (n/thrust_rpm)"
                       "|n/thrust_rpm|): scale thrust_n instead"),
        "rpm_min": ACTUATOR_LIMIT, "rpm_max": ACTUATOR_LIMIT, "rudder_max_rad": ACTUATOR_LIMIT,
        "propeller_lag_s": ACTUATOR_LAG, "rudder_lag_s": ACTUATOR_LAG}

    def __post_init__(self):
        check_parameters(self)
        check_order(self, "rpm_min", "rpm_max")
        m11, m12, m21, m22 = self._mass()
        if not m11 > 0 or not m22 > 0 or not m11 * m22 - m12 * m21 > 0:
            raise ValueError(f"y_rdot = {self.y_rdot!r}, n_vdot = {self.n_vdot!r}: the sway-yaw mass matrix "
                             f"[[m - Y_v̇, -Y_ṙ], [-N_v̇, I_zz - N_ṙ]] must be positive definite")

    # -- the dynamics --------------------------------------------------------------------

    def _mass(self):
        return (self.mass_kg - self.y_vdot, -self.y_rdot, -self.n_vdot, self.izz_kgm2 - self.n_rdot)

    def _minv(self):
        m11, m12, m21, m22 = self._mass()
        det = m11 * m22 - m12 * m21
        return m22 / det, -m12 / det, -m21 / det, m11 / det

    def thrust(self, n, xp=np):
        k = n / self.thrust_rpm
        return self.thrust_n * k * xp.abs(k)

    def forces(self, su, sv, r, n, delta, xp=np):
        """Surge force / (m - X_u̇) [m/s²], sway force Y and yaw moment N (before the mass matrix)."""
        m = self.mass_kg
        du = (self.x_uu * su * xp.abs(su) + (m + self.x_vr) * sv * r + self.x_rr * r * r
              + self.thrust(n, xp)) / (m - self.x_udot)
        uu = su * su
        fy = (self.y_vv * sv * xp.abs(sv) + self.y_rr * r * xp.abs(r) + self.y_uv * su * sv
              + (self.y_ur - m) * su * r + self.y_uudr * uu * delta)
        fn = (self.n_vv * sv * xp.abs(sv) + self.n_rr * r * xp.abs(r) + self.n_uv * su * sv
              + self.n_ur * su * r + self.n_uudr * uu * delta)
        return du, fy, fn

    def f(self, x, u, d=None, xp=np):
        """(u cos psi - v sin psi + c_x, u sin psi + v cos psi + c_y, r, u̇, v̇, ṙ);
        ``d`` = current (c_x, c_y) [m/s, world frame] or None."""
        su, sv, r = x[..., 3], x[..., 4], x[..., 5]
        du, fy, fn = self.forces(su, sv, r, u[..., 0], u[..., 1], xp)
        a, b, c, e = self._minv()
        xd, yd = kinematics(x, su, sv, d, xp)
        return xp.stack([xd, yd, r + 0.0 * su, du, a * fy + b * fn, c * fy + e * fn], axis=-1)

    def control_bounds(self):
        return (np.array([self.rpm_min, -self.rudder_max_rad]), np.array([self.rpm_max, self.rudder_max_rad]))

    # -- steady states ---------------------------------------------------------------------

    def steady_state(self, n: float, delta: float) -> tuple[float, float, float]:
        """(u, v, r) where the velocity rates vanish under constant (n, delta): damped Newton
        from the straight-line steady speed (RK4 integration for 200 s first if it fails)."""
        return _steady(self, float(n), float(delta))

    def steady_speed(self, n: float) -> float:
        """Straight-line steady speed: X_u|u| u² + T(n) = 0."""
        return float(np.sign(n) * math.sqrt(abs(self.thrust(n)) / -self.x_uu))

    def velocity_limits(self):
        """(u, v, r) ranges: u from rest to 1.2 x the straight steady speed at full
        propeller; |v|, |r| up to 1.2 x the full-rudder steady turn at full propeller (the
        steady states scale linearly with n: all forces are quadratic in the velocities)."""
        umax = self.steady_speed(self.rpm_max)
        _, v, r = self.steady_state(self.rpm_max, self.rudder_max_rad)
        k = self.margin
        return ((0.0, k * umax), (-k * abs(v), k * abs(v)), (-k * abs(r), k * abs(r)))

    def state_limits(self):
        return pose_limits() + self.velocity_limits()

    def actuator_lag_s(self):
        """(T_n, T_δ) = (1.0, 0.1) s, Fossen's PythonVehicleSimulator remus100 (0 -> None)."""
        return tuple(t if t > 0 else None for t in (float(self.propeller_lag_s), float(self.rudder_lag_s)))

    def kinematic_reduction(self) -> Unicycle:
        """Pose-only planning model: min/max speed = the straight-line steady surge speed at
        rpm_min/rpm_max; max_turn_rate = |r| of the full-rudder steady turn at rpm_min (the
        smallest full-rudder turn rate over the propeller range: steady states scale with n),
        so every (speed, turn rate) the unicycle may command is within the vehicle's steady
        turns. The surge speed in that turn is lower and the drift angle atan(v/u) is
        ignored (docs/vehicles.md gives both)."""
        wmin, wmax = self.steady_speed(self.rpm_min), self.steady_speed(self.rpm_max)
        _, _, r = self.steady_state(self.rpm_min, self.rudder_max_rad)
        return Unicycle(min_speed_mps=wmin, max_speed_mps=wmax, max_turn_rate_radps=float(min(abs(r), 10.0)))

    # -- bounds ------------------------------------------------------------------------------

    def _force_bounds(self, um, vm, rm):
        """Upper bounds of |u̇|, |Y|, |N| over |u| <= um, |v| <= vm, |r| <= rm and the controls."""
        m = self.mass_kg
        tm = self.thrust_n * (absmax(self.rpm_min, self.rpm_max) / self.thrust_rpm) ** 2
        du = (abs(self.x_uu) * um * um + abs(m + self.x_vr) * vm * rm + abs(self.x_rr) * rm * rm + tm) / (m - self.x_udot)
        dm = self.rudder_max_rad
        fy = (abs(self.y_vv) * vm * vm + abs(self.y_rr) * rm * rm + abs(self.y_uv) * um * vm
              + abs(self.y_ur - m) * um * rm + abs(self.y_uudr) * um * um * dm)
        fn = (abs(self.n_vv) * vm * vm + abs(self.n_rr) * rm * rm + abs(self.n_uv) * um * vm
              + abs(self.n_ur) * um * rm + abs(self.n_uudr) * um * um * dm)
        return du, fy, fn

    def rate_bounds(self, lower, upper):
        """Upper bounds of max |dx_i/dt| over the state box and the control bounds (still
        water): sums of the terms' largest magnitudes through |M⁻¹| entry-wise."""
        um, vm, rm = (absmax(lower[i], upper[i]) for i in (3, 4, 5))
        du, fy, fn = self._force_bounds(um, vm, rm)
        a, b, c, e = (abs(t) for t in self._minv())
        sp = math.hypot(um, vm)
        return np.array([sp, sp, rm, du, a * fy + b * fn, c * fy + e * fn])

    def lipschitz_x(self) -> float:
        """Euclidean Lipschitz bound of f in x over velocity_limits: the Frobenius norm of an
        entry-wise bound of |∂f/∂x| (sway-yaw rows: |M⁻¹| times the bounds of |∂(Y, N)/∂ν|)."""
        (_, um), (_, vm), (_, rm) = self.velocity_limits()
        m, dm = self.mass_kg, self.rudder_max_rad
        mu = m - self.x_udot
        # surge row: ∂/∂u, ∂/∂v, ∂/∂r
        s = (2 * abs(self.x_uu) * um / mu, abs(m + self.x_vr) * rm / mu,
             (abs(m + self.x_vr) * vm + 2 * abs(self.x_rr) * rm) / mu)
        jy = (abs(self.y_uv) * vm + abs(self.y_ur - m) * rm + 2 * abs(self.y_uudr) * um * dm,
              2 * abs(self.y_vv) * vm + abs(self.y_uv) * um,
              2 * abs(self.y_rr) * rm + abs(self.y_ur - m) * um)
        jn = (abs(self.n_uv) * vm + abs(self.n_ur) * rm + 2 * abs(self.n_uudr) * um * dm,
              2 * abs(self.n_vv) * vm + abs(self.n_uv) * um,
              2 * abs(self.n_rr) * rm + abs(self.n_ur) * um)
        a, b, c, e = (abs(t) for t in self._minv())
        rv = [a * y + b * n for y, n in zip(jy, jn)]
        rr = [c * y + e * n for y, n in zip(jy, jn)]
        kin = 2 * (um * um + vm * vm) + 2          # rows x, y: ∂/∂psi (<= speed) and ∂/∂(u, v) (unit)
        return float(math.sqrt(kin + 1 + sum(t * t for t in s) + sum(t * t for t in rv) + sum(t * t for t in rr)))

    def control_epsilon(self, levels_per_axis) -> float:
        """ε of Prop. 5.5.1 (Euclidean): |Δu̇| <= X_prop 2 n_max h_n / (n_0² (m - X_u̇));
        (Δv̇, Δṙ) = M⁻¹ (Y_uuδr, N_uuδr) u_max² Δδ with |Δδ| <= h_δ (u_max from velocity_limits)."""
        lo, hi = self.control_bounds()
        h = half_spacing(lo, hi, levels_per_axis)
        (_, um), _, _ = self.velocity_limits()
        du = self.thrust_n * 2 * absmax(lo[0], hi[0]) * h[0] / (self.thrust_rpm ** 2 * (self.mass_kg - self.x_udot))
        a, b, c, e = self._minv()
        k = um * um * h[1]
        dv = (a * self.y_uudr + b * self.n_uudr) * k
        dr = (c * self.y_uudr + e * self.n_uudr) * k
        return float(math.sqrt(du * du + dv * dv + dr * dr))

    def parameters(self) -> dict:
        return asdict(self)

    def sources(self) -> dict:
        out = {k: f"{_P}; {_S}" for k in ("mass_kg", "izz_kgm2", "x_udot", "y_vdot", "y_rdot", "n_vdot", "n_rdot",
                                           "x_vr", "x_rr", "y_rr", "y_uv", "y_ur", "n_vv", "n_rr", "n_uv", "n_ur",
                                           "y_uudr", "n_uudr")}
        out["x_uu"] = f"{_P}: -1.62 (Sgarioto's file derives -0.5 rho c_d A_f = -2.94 with c_d = 0.2)"
        out["y_vv"] = (f"{_P}: -1.310e3, also in Sgarioto's file; SCRIMMAGE's UUV6DOF.xml (citing Prestero) has "
                       "-131 -- Prestero's own cross-flow formula gives about -130 (docs/vehicles.md)")
        out["thrust_n"] = "Prestero 2001: X_prop = 3.86 N at 1500 rpm (~1.5 m/s), balancing his X_u|u|"
        out["thrust_rpm"] = "Prestero 2001: 1500 rpm trial point; thrust scaled as n|n| (assumption)"
        out["rpm_min"] = "choice: 50 % of the trial rpm (the thesis's propeller floor for controllability, §C.3)"
        out["rpm_max"] = "Fossen, PythonVehicleSimulator remus100.py: nMax = 1525 rpm"
        out["rudder_max_rad"] = "15°: Fossen, PythonVehicleSimulator remus100.py (deltaMax_r)"
        out["propeller_lag_s"] = "Fossen, PythonVehicleSimulator remus100.py: T_n = 1.0 s"
        out["rudder_lag_s"] = "Fossen, PythonVehicleSimulator remus100.py: T_delta = 0.1 s (1.0 in an older version)"
        return out


@functools.lru_cache(maxsize=256)
def _steady(model: Remus100, n: float, delta: float):
    u = np.array([n, delta])

    def res(z):
        return model.f(np.concatenate([np.zeros(3), z]), u)[3:]

    def newton(nu):
        for _ in range(60):
            r0 = res(nu)
            if np.max(np.abs(r0)) < 1e-12:
                return nu
            J = np.empty((3, 3))
            for j in range(3):
                e = np.zeros(3); e[j] = 1e-7 * max(1.0, abs(nu[j]))
                J[:, j] = (res(nu + e) - res(nu - e)) / (2 * e[j])
            step = np.linalg.solve(J, r0)
            t = 1.0                                     # damped: halve until the residual drops
            while t > 1e-4 and np.max(np.abs(res(nu - t * step))) >= np.max(np.abs(r0)):
                t *= 0.5
            nu = nu - t * step
        return None

    nu = newton(np.array([model.steady_speed(n), 0.0, 0.0]))
    if nu is None:                                      # fall back: integrate, then polish
        x = np.array([0.0, 0.0, 0.0, model.steady_speed(n), 0.0, 0.0])
        h = 0.05
        g = lambda s: model.f(s, u)
        for _ in range(4000):
            k1 = g(x); k2 = g(x + 0.5 * h * k1); k3 = g(x + 0.5 * h * k2); k4 = g(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        nu = newton(x[3:].copy())
        if nu is None:
            raise ValueError(f"no steady state of {model.name} found at n = {n:g} rpm, rudder = {delta:g} rad")
    return float(nu[0]), float(nu[1]), float(nu[2])
