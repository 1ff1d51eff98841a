"""Physical coefficients from the identified ones, where mass and geometry are given (App. C.1).

The hull is approximated by a prolate ellipsoid (Fig. C.3): b = c = half the diameter, and the
semi-axis a set so that the ellipsoid's volume is the vehicle's, V = m/ρ (a neutrally buoyant
vehicle, W = B, as the heave model (C.8) assumes), a = 3 m / (4 π ρ b²). Then

    B/g = (4/3) π a b c ρ (= m),  I_yy = I_zz = 4 (a² + b²) π a b c ρ / 15,  A = π b²
    X_u̇ = −k_x B/g,  Z_ẇ = −k_y m (k_z = k_y),  N_ṙ = −k_r I_zz,  M_q̇ = −k_r I_yy

with k_x, k_y, k_r interpolated (linearly in a/b) in Table C.2 (:data:`TABLE_C2`, a/b in [1, 9.97]).
The table's rows agree with Lamb's closed form (:func:`lamb_coefficients`) within 0.003; between rows
the linear interpolation is off it by up to 0.021 (a/b in (1, 1.5)), 0.008 beyond 1.5.
Added-mass derivatives are negative here (the thesis writes X_u̇ = −k_x B/g but N_ṙ = k_r I_zz;
the inertia that multiplies r' is I_zz − N_ṙ = (1 + k_r) I_zz either way it is meant).

The mappings back, from the model equations of SPEC §11 divided through by the inertia:

- surge (C.1): X_u|u| = α_u (m − X_u̇) [kg/m], C_D = −2 X_u|u| /(A ρ) (the thesis's C_D = 2 α_u (m − X_u̇)/(A ρ)
  with its positive α_u of Table C.3; here α_u < 0 as in (C.29), so the drag C_D > 0), and with
  the propeller diameter D, K_T = β_u (m − X_u̇)/(ρ D⁴) (dimensionless only when n is in rev/s).
- yaw (C.3): N_r, N_v, N_δ = (α_r, β_r, γ_r) (I_zz − N_ṙ); lauv form (C.2) with N_δ = ½ ρ x_fin
  ∂C_f/∂α A_f u|u|: N_r = α_r (I_zz − N_ṙ), ∂C_f/∂α = 2 β_r (I_zz − N_ṙ)/(ρ x_fin A_f).
- pitch (C.6): z_G = −α_q (I_yy − M_q̇)/W (W = m g), M_q, M_w, M_δ = (β_q, γ_q, ε_q)(I_yy − M_q̇),
  ∂C_f/∂α = 2 M_δ /(ρ x_fin A_f U0²).
- heave (C.8): Z_w = α_w (m − Z_ẇ), m U0 + Z_q = β_w (m − Z_ẇ) (Z_q needs U0), Z_δ = γ_w (m − Z_ẇ),
  ∂C_f/∂α = 2 Z_δ /(ρ A_f U0²).

The fin terms carry ρ (lift = ½ ρ U² A C_L); the thesis's expressions omit it (theirs are ρ times
ours). They need the fins' x position x_fin [m] (default −length/2: at the tail), their area A_f
[m²] and, for pitch and heave (linear in δ), the speed U0 [m/s].
"""

from __future__ import annotations

import math

import numpy as np

G = 9.81
RHO_SEAWATER = 1025.0

#: Table C.2: a/b -> (k_x, k_y, k_r), the prolate ellipsoid's added-mass coefficients (Lamb's k1, k2, k')
TABLE_C2 = np.array([
    [1.00, 0.500, 0.500, 0.000],
    [1.50, 0.305, 0.621, 0.094],
    [2.00, 0.209, 0.702, 0.240],
    [2.51, 0.156, 0.763, 0.367],
    [2.99, 0.122, 0.803, 0.465],
    [3.99, 0.082, 0.860, 0.608],
    [4.99, 0.059, 0.895, 0.701],
    [6.01, 0.045, 0.918, 0.764],
    [6.97, 0.036, 0.933, 0.805],
    [8.01, 0.029, 0.945, 0.840],
    [9.02, 0.024, 0.954, 0.865],
    [9.97, 0.021, 0.960, 0.883],
])


class PhysicalError(ValueError):
    """Geometry that cannot be mapped: ``option`` (the CLI flag) and the reason."""

    def __init__(self, option: str, value, reason: str):
        self.option, self.value = option, value
        super().__init__(f"{option} {value!r}: {reason}")


def added_mass_coefficients(a_over_b: float) -> tuple[float, float, float]:
    """(k_x, k_y, k_r) of Table C.2 at ``a_over_b``, linear between its rows; ValueError outside [1, 9.97]."""
    lo, hi = TABLE_C2[0, 0], TABLE_C2[-1, 0]
    if not (math.isfinite(a_over_b) and lo <= a_over_b <= hi):
        raise ValueError(f"a/b = {a_over_b:.4g} outside Table C.2 ({lo:g}..{hi:g}): the hull must be a prolate "
                         f"ellipsoid no more slender than 10:1")
    return tuple(float(np.interp(a_over_b, TABLE_C2[:, 0], TABLE_C2[:, j])) for j in (1, 2, 3))


def lamb_coefficients(a_over_b: float) -> tuple[float, float, float]:
    """Lamb's closed form (k1, k2, k') of a prolate spheroid (the source of Table C.2; a cross-check)."""
    if a_over_b == 1.0:
        return 0.5, 0.5, 0.0
    e = math.sqrt(1.0 - 1.0 / a_over_b ** 2)
    lg = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e ** 3 * (0.5 * lg - e)
    beta0 = 1.0 / e ** 2 - (1.0 - e * e) / (2.0 * e ** 3) * lg
    k1, k2 = alpha0 / (2.0 - alpha0), beta0 / (2.0 - beta0)
    kr = e ** 4 * (beta0 - alpha0) / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * (beta0 - alpha0)))
    return k1, k2, kr


def _positive(option, v, required=True):
    if v is None:
        if required:
            raise PhysicalError(option, v, "required for the physical coefficients")
        return None
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise PhysicalError(option, v, "expected a positive, finite number")
    return float(v)


def physical_coefficients(mode: str, form: str, params: dict, *, mass_kg, diameter_m, length_m=None,
                          prop_diameter_m=None, rho=RHO_SEAWATER, speed_mps=None, fin_x_m=None,
                          fin_area_m2=None) -> dict:
    """The physical coefficients (module docstring) as {name: value}, names carrying their unit
    (``_kg``, ``_kgm2``, ...; C_D, K_T and the lift slope are dimensionless). Terms whose inputs are
    missing are left out. PhysicalError names the offending option."""
    m = _positive("--mass-kg", mass_kg)
    d = _positive("--diameter-m", diameter_m)
    length = _positive("--length-m", length_m, required=False)
    rho = _positive("--rho", rho)
    dprop = _positive("--prop-diameter-m", prop_diameter_m, required=False)
    u0 = _positive("--speed-mps", speed_mps, required=False)
    af = _positive("--fin-area-m2", fin_area_m2, required=False)
    if fin_x_m is not None and not (isinstance(fin_x_m, (int, float)) and math.isfinite(fin_x_m) and fin_x_m != 0):
        raise PhysicalError("--fin-x-m", fin_x_m, "expected a finite, non-zero position [m] (negative: aft)")
    xfin = float(fin_x_m) if fin_x_m is not None else (-length / 2.0 if length else None)
    b = d / 2.0
    a = 3.0 * m / (4.0 * math.pi * rho * b * b)
    try:
        kx, ky, kr = added_mass_coefficients(a / b)
    except ValueError as e:
        raise PhysicalError("--mass-kg/--diameter-m", [mass_kg, diameter_m],
                            f"the volume-matched ellipsoid (a = {a:.3g} m, b = {b:.3g} m) has {e}") from None
    bg = 4.0 / 3.0 * math.pi * a * b * b * rho
    inertia = 4.0 * (a * a + b * b) * math.pi * a * b * b * rho / 15.0
    area = math.pi * b * b
    out = {"ellipsoid_a_m": a, "ellipsoid_b_m": b, "a_over_b": a / b, "k_x": kx, "k_y": ky, "k_r": kr,
           "buoyant_mass_kg": bg, "area_m2": area, "I_yy_kgm2": inertia, "I_zz_kgm2": inertia}
    if length:
        out["ellipsoid_length_over_length"] = 2.0 * a / length
    if mode == "surge":
        xud = -kx * bg
        mu = m - xud
        xuu = params["alpha_u"] * mu
        out.update({"X_udot_kg": xud, "X_uu_kg_per_m": xuu, "C_D": -2.0 * xuu / (area * rho)})
        if dprop:
            out["K_T"] = params["beta_u"] * mu / (rho * dprop ** 4)
    elif mode == "yaw":
        nrd = -kr * inertia
        iz = inertia - nrd
        out.update({"N_rdot_kgm2": nrd, "N_r_kgm2_per_s": params["alpha_r"] * iz})
        if form == "thesis":
            out.update({"N_v_kgm_per_s": params["beta_r"] * iz, "N_delta_Nm_per_rad": params["gamma_r"] * iz})
            if xfin and af and u0:
                out["dCf_dalpha"] = 2.0 * params["gamma_r"] * iz / (rho * xfin * af * u0 * u0)
        else:
            out["N_delta_per_u2_kg_per_rad"] = params["beta_r"] * iz
            if xfin and af:
                out["dCf_dalpha"] = 2.0 * params["beta_r"] * iz / (rho * xfin * af)
    elif mode == "pitch":
        mqd = -kr * inertia
        iy = inertia - mqd
        md = params["epsilon_q"] * iy
        out.update({"M_qdot_kgm2": mqd, "z_G_m": -params["alpha_q"] * iy / (m * G),
                    "M_q_kgm2_per_s": params["beta_q"] * iy, "M_w_kgm": params["gamma_q"] * iy,
                    "M_delta_Nm_per_rad": md})
        if xfin and af and u0:
            out["dCf_dalpha"] = 2.0 * md / (rho * xfin * af * u0 * u0)
    elif mode == "heave":
        zwd = -ky * m
        mw = m - zwd
        zd = params["gamma_w"] * mw
        out.update({"Z_wdot_kg": zwd, "Z_w_kg_per_s": params["alpha_w"] * mw, "mU0_plus_Z_q_kgm_per_s":
                    params["beta_w"] * mw, "Z_delta_N_per_rad": zd})
        if u0:
            out["Z_q_kgm_per_s"] = params["beta_w"] * mw - m * u0
            if af:
                out["dCf_dalpha"] = 2.0 * zd / (rho * af * u0 * u0)
    out["rho_kgm3"] = rho
    out["mass_kg"] = m
    return out
