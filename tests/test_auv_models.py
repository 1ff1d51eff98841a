"""The AUV models (lauv, lauv_dune, remus100): closed forms, numpy/jax agreement, the
current's exactness, ε of Prop. 5.5.1 against a sampled sup, the kinematic reduction and
parameter validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asmpc.models import MODELS, Lauv, LauvDune, Remus100, Unicycle, make_model
from asmpc.models.base import box_levels

ALL = [Lauv(), LauvDune(), Remus100()]
IDS = [m.name for m in ALL]


def rk4(model, x, u, t, h, d=None):
    x = np.array(x, dtype=float)
    u = np.asarray(u, dtype=float)
    for _ in range(int(round(t / h))):
        k1 = model.f(x, u, d); k2 = model.f(x + 0.5 * h * k1, u, d)
        k3 = model.f(x + 0.5 * h * k2, u, d); k4 = model.f(x + h * k3, u, d)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def random_states(model, k, rng):
    lo = np.array([lo for lo, _ in model.velocity_limits()])
    hi = np.array([hi for _, hi in model.velocity_limits()])
    n = len(model.state_names)
    x = np.zeros((k, n))
    x[:, :2] = rng.uniform(-50, 50, (k, 2))
    x[:, 2] = rng.uniform(-math.pi, math.pi, k)
    x[:, list(model.symmetry.velocity_axes)] = rng.uniform(lo, hi, (k, len(lo)))
    return x


def random_controls(model, k, rng):
    lo, hi = model.control_bounds()
    return rng.uniform(lo, hi, (k, len(lo)))


# -- registry and protocol -----------------------------------------------------------------

@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_registered_with_the_protocol_attributes(model):
    assert MODELS[model.name] is type(model)
    assert make_model(model.name, {}) == model
    n = len(model.state_names)
    assert len(model.state_units) == n and model.control_names == ("propeller", "rudder")
    assert model.invariance == "se2" == model.symmetry.kind and model.symmetry.pose_axes == (0, 1, 2)
    assert sorted(model.symmetry.pose_axes + model.symmetry.velocity_axes) == list(range(n))
    assert model.heading_axes == (2,) and model.translation_axes == (0, 1)
    assert model.disturbance_names == ("current_x", "current_y")
    assert len(model.state_limits()) == n and len(model.velocity_limits()) == len(model.symmetry.velocity_axes)
    assert len(model.actuator_lag_s()) == 2
    assert set(model.sources()) == set(model.parameter_ranges) == set(model.parameters())
    assert all(isinstance(v, str) and v for v in model.sources().values())
    assert model.lipschitz_x() > 0


# -- closed forms ---------------------------------------------------------------------------

def test_lauv_surge_and_yaw_closed_forms():
    m = Lauv()
    n, delta = 2.86, 0.2
    u_inf = math.sqrt(m.beta_u * n * n / -m.alpha_u)
    assert m.steady_speed(n) == pytest.approx(u_inf, rel=1e-12)
    assert u_inf == pytest.approx(1.5, abs=0.01)                    # nominal 1.5 m/s
    assert 1 / (2 * -m.alpha_u * u_inf) == pytest.approx(9.2, abs=0.1)   # τ_u ≈ 10 s (thesis)
    x = rk4(m, [0, 0, 0, 0.5, 0.0], [n, 0.0], 120.0, 0.05)
    assert x[3] == pytest.approx(u_inf, abs=1e-4)
    # surge from u0 has the closed form of u' = -a u² + b: u = k tanh(a k t + atanh(u0/k))
    a, k, u0, t = -m.alpha_u, u_inf, 0.5, 7.0
    x = rk4(m, [0, 0, 0, u0, 0.0], [n, 0.0], t, 0.01)
    assert x[3] == pytest.approx(k * math.tanh(a * k * t + math.atanh(u0 / k)), abs=1e-9)
    # yaw at constant u: r(t) = r_inf (1 - exp(alpha_r t)) from rest
    r_inf = m.beta_r * u_inf * u_inf * delta / -m.alpha_r
    assert m.steady_turn_rate(u_inf, delta) == pytest.approx(r_inf, rel=1e-12)
    x = rk4(m, [0, 0, 0, u_inf, 0.0], [n, delta], 20.0, 0.01)
    assert x[3] == pytest.approx(u_inf, abs=1e-12)
    assert x[4] == pytest.approx(r_inf * (1 - math.exp(m.alpha_r * 20.0)), abs=1e-9)


def test_lauv_dune_steady_speed_solves_the_quadratic():
    m = LauvDune()
    rpm = np.array([750.0, 1200.0, 2500.0])
    speeds = [m.steady_speed(n) for n in rpm]
    for n, u in zip(rpm, speeds):
        s = n / 60
        t = (m.engine_k1 * s - m.engine_k2 * u) * s
        if t >= m.engine_max_force_n - 1e-9:          # clamped: X_u|u| u² + X_u u + T_max = 0
            a, b, c = -m.x_uu, -m.x_u, -m.engine_max_force_n
        else:                                         # K1 s² - K2 s u + X_u u + X_u|u| u² = 0
            a, b, c = -m.x_uu, -m.x_u + m.engine_k2 * s, -m.engine_k1 * s * s
        assert u == pytest.approx((-b + math.sqrt(b * b - 4 * a * c)) / (2 * a), rel=1e-10)
    x0 = np.zeros((3, 5)); x0[:, 3] = 0.5
    x = rk4(m, x0, np.stack([rpm, 0 * rpm], -1), 60.0, 0.02)
    assert x[:, 3] == pytest.approx(speeds, abs=1e-8)
    assert m.steady_speed(2500.0) == pytest.approx(1.7913, abs=1e-3)      # 12 N = 2.4 u + 2.4 u²


def test_lauv_dune_steady_turn_rate_closed_form():
    m = LauvDune()
    u, delta = 1.5, m.rudder_max_rad
    # I r' = N_r r + N_r|r| r|r| + N_ur u r + N_delta u² delta; N_delta < 0, delta > 0 -> r = -ρ,
    # ρ > 0 the root of -N_r|r| ρ² + (-N_r - N_ur u) ρ + N_delta u² delta = 0
    assert m.n_delta == pytest.approx(2 * -0.455 * 9.64 / 2 / 0.4363, rel=1e-12)
    a, b, c = -m.n_rr, -m.n_r - m.n_ur * u, m.n_delta * u * u * delta
    rho = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert m.steady_turn_rate(u, delta) == pytest.approx(-rho, rel=1e-12)
    assert rho == pytest.approx(0.573, abs=0.005)
    r = 0.0                                   # the yaw row alone at fixed u, RK4
    g = lambda q: m.yaw_accel(u, q, delta)
    for _ in range(2000):
        k1 = g(r); k2 = g(r + 0.0005 * k1); k3 = g(r + 0.0005 * k2); k4 = g(r + 0.001 * k3)
        r += 0.001 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert r == pytest.approx(-rho, abs=1e-9)


def test_remus_steady_state_is_a_zero_of_f_and_the_limit_of_the_dynamics():
    m = Remus100()
    assert m.steady_speed(1500.0) == pytest.approx(math.sqrt(3.86 / 1.62), rel=1e-12)
    u, v, r = m.steady_state(1500.0, m.rudder_max_rad)
    assert np.max(np.abs(m.f(np.array([0, 0, 0, u, v, r]), np.array([1500.0, m.rudder_max_rad]))[3:])) < 1e-10
    x = rk4(m, [0, 0, 0, m.steady_speed(1500.0), 0, 0], [1500.0, m.rudder_max_rad], 150.0, 0.1)
    assert x[3:] == pytest.approx([u, v, r], abs=1e-6)
    # steady states scale with n (all forces quadratic in the velocities)
    u2, v2, r2 = m.steady_state(750.0, m.rudder_max_rad)
    assert (u2, v2, r2) == pytest.approx((u / 2, v / 2, r / 2), rel=1e-7)


def test_remus_mass_matrix_is_solved_exactly():
    m = Remus100()
    rng = np.random.default_rng(3)
    x, uc = random_states(m, 50, rng), random_controls(m, 50, rng)
    acc = m.f(x, uc)
    _, fy, fn = m.forces(x[:, 3], x[:, 4], x[:, 5], uc[:, 0], uc[:, 1])
    mm = np.array([[m.mass_kg - m.y_vdot, -m.y_rdot], [-m.n_vdot, m.izz_kgm2 - m.n_rdot]])
    lhs = acc[:, 4:6] @ mm.T
    assert np.allclose(lhs, np.stack([fy, fn], -1), atol=1e-10)


# -- numpy and jax ------------------------------------------------------------------------

@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_numpy_and_jax_agree_under_jit_and_vmap(model):
    jax = pytest.importorskip("jax")
    from asmpc.offline._x64 import float64

    rng = np.random.default_rng(0)
    x, u = random_states(model, 64, rng), random_controls(model, 64, rng)
    d = rng.uniform(-0.3, 0.3, (64, 2))
    ref, ref0 = model.f(x, u, d), model.f(x, u)

    @float64
    def run():
        import jax.numpy as jnp
        g = jax.jit(lambda a, b, c: model.f(a, b, c, xp=jnp))
        one = jax.vmap(lambda a, b, c: model.f(a, b, c, xp=jnp))
        g0 = jax.jit(lambda a, b: model.f(a, b, None, xp=jnp))
        return np.asarray(g(x, u, d)), np.asarray(one(x, u, d)), np.asarray(g0(x, u))

    a, b, c = run()
    assert a.dtype == np.float64
    np.testing.assert_allclose(a, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c, ref0, rtol=1e-12, atol=1e-12)


# -- the current --------------------------------------------------------------------------

@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_constant_current_shifts_the_path_by_c_t_exactly(model):
    rng = np.random.default_rng(1)
    x0 = random_states(model, 1, rng)[0]
    u = random_controls(model, 1, rng)[0]
    c = np.array([0.17, -0.23])
    t, h = 6.0, 0.01
    still = rk4(model, x0, u, t, h)
    drift = rk4(model, x0, u, t, h, d=c)
    np.testing.assert_allclose(drift[:2] - still[:2], c * t, atol=1e-9)
    np.testing.assert_allclose(drift[2:], still[2:], atol=1e-9)


# -- ε of Prop. 5.5.1 --------------------------------------------------------------------

@pytest.mark.parametrize("model", ALL, ids=IDS)
@pytest.mark.parametrize("levels", [(2, 2), (3, 5), (7, 9)])
def test_control_epsilon_bounds_the_sampled_sup(model, levels):
    rng = np.random.default_rng(2)
    lo, hi = model.control_bounds()
    grid = box_levels(lo, hi, levels)
    k = 4000
    x, u = random_states(model, k, rng), random_controls(model, k, rng)
    # corners of the velocity box too (u_max, |r|max) where the gains peak
    near = np.stack([g[np.argmin(np.abs(g[None, :] - u[:, [i]]), axis=1)] for i, g in enumerate(grid)], -1)
    sup = np.max(np.linalg.norm(model.f(x, u) - model.f(x, near), axis=-1))
    eps = model.control_epsilon(levels)
    assert sup <= eps * (1 + 1e-12)
    assert sup > 0.05 * eps            # and not absurdly loose


@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_rate_bounds_and_lipschitz_bound_sampled_values(model):
    rng = np.random.default_rng(4)
    lo = np.array([a for a, _ in model.state_limits()])
    hi = np.array([b for _, b in model.state_limits()])
    lo[:2], hi[:2] = -10, 10
    x, u = random_states(model, 3000, rng), random_controls(model, 3000, rng)
    rates = model.rate_bounds(lo, hi)
    assert np.all(np.abs(model.f(x, u)) <= rates * (1 + 1e-12))
    # Lipschitz in x: difference quotients over nearby pairs within velocity_limits
    dx = rng.normal(size=x.shape) * 1e-4
    y = x + dx
    vel = list(model.symmetry.velocity_axes)
    vlo = np.array([a for a, _ in model.velocity_limits()]); vhi = np.array([b for _, b in model.velocity_limits()])
    ok = np.all((y[:, vel] >= vlo) & (y[:, vel] <= vhi), axis=1)
    q = np.linalg.norm(model.f(y, u) - model.f(x, u), axis=-1) / np.linalg.norm(dx, axis=-1)
    assert np.max(q[ok]) <= model.lipschitz_x()


# -- the kinematic reduction and the velocity limits ------------------------------------

@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_kinematic_reduction_lies_within_the_steady_states(model):
    uni = model.kinematic_reduction()
    assert isinstance(uni, Unicycle)
    assert 0 < uni.min_speed_mps <= uni.max_speed_mps and uni.max_turn_rate_radps > 0
    lo, hi = model.control_bounds()
    nv = len(model.state_names)
    # integrate (batched) from near the expected steady states: straight at both propeller
    # bounds, full rudder at both
    u = np.array([[lo[0], 0.0], [hi[0], 0.0], [lo[0], hi[1]], [hi[0], hi[1]]])
    x0 = np.zeros((4, nv))
    x0[:, 3] = 0.9 * np.array([uni.min_speed_mps, uni.max_speed_mps, uni.min_speed_mps, uni.max_speed_mps])
    t, h = {"lauv": (900.0, 0.2), "lauv_dune": (60.0, 0.02), "remus100": (250.0, 0.1)}[model.name]
    xe = rk4(model, x0, u, t, h)
    assert uni.min_speed_mps == pytest.approx(xe[0, 3], abs=1e-6)
    assert uni.max_speed_mps == pytest.approx(xe[1, 3], abs=1e-6)
    # max_turn_rate = the full-rudder steady turn at the smallest propeller command ...
    assert uni.max_turn_rate_radps == pytest.approx(abs(xe[2, -1]), rel=1e-6)
    # ... and the turn at the largest command is faster (the reduction is an inner one)
    assert abs(xe[3, -1]) >= uni.max_turn_rate_radps
    assert np.max(np.abs(model.f(xe, u)[:, 3:])) < 1e-6         # they are steady states


@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_random_flights_stay_within_the_velocity_limits(model):
    rng = np.random.default_rng(5)
    vel = list(model.symmetry.velocity_axes)
    vlo = np.array([a for a, _ in model.velocity_limits()]); vhi = np.array([b for _, b in model.velocity_limits()])
    lo, hi = model.control_bounds()
    x = np.zeros((32, len(model.state_names)))
    h = 0.02 if model.name == "lauv_dune" else 0.1
    for _ in range(20):                                   # a new random command every second-ish
        u = rng.uniform(lo, hi, (32, 2)); u[::4, 1] = hi[1]; u[1::4, 1] = lo[1]; u[::2, 0] = hi[0]
        x = rk4(model, x, u, 1.0 if model.name != "lauv" else 5.0, h)
        assert np.all(x[:, vel] >= vlo - 1e-9) and np.all(x[:, vel] <= vhi + 1e-9)


# -- validation -------------------------------------------------------------------------

@pytest.mark.parametrize("cls, bad", [
    (Lauv, {"alpha_u": 0.0364}), (Lauv, {"beta_u": -1.0}), (Lauv, {"propeller_min": 4.0}),
    (Lauv, {"rudder_max_rad": 1.0}), (Lauv, {"alpha_r": float("nan")}), (Lauv, {"beta_u": True}),
    (LauvDune, {"rpm_max": 3000.0}), (LauvDune, {"yaw_fins": 2.5}), (LauvDune, {"x_uu": 1.0}),
    (LauvDune, {"rudder_max_rad": 0.5}), (LauvDune, {"rpm_min": 0.0}), (LauvDune, {"fin_x_m": 0.0}),
    (Remus100, {"y_vv": 10.0}), (Remus100, {"mass_kg": 0.0}), (Remus100, {"rpm_min": 2000.0}),
    (Remus100, {"y_rdot": 100.0, "n_vdot": 100.0}), (Remus100, {"rudder_max_rad": -0.1}), (Remus100, {"thrust_n": "3.86"}),
])
def test_out_of_range_parameters_raise(cls, bad):
    with pytest.raises(ValueError):
        cls(**bad)


def test_make_model_refuses_unknown_parameters():
    with pytest.raises(TypeError):
        make_model("remus100", {"Y_vv": -131.0})
    assert make_model("remus100", {"y_vv": -131.0}).y_vv == -131.0
