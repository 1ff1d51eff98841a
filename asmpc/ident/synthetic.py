"""Synthetic identification logs: the decoupled models of App. C under square-wave excitation.

Each generator integrates its model with RK4 at ``integration_dt_s`` (default 0.01 s = 100 Hz)
under zero-order-hold inputs, samples every ``sample_dt_s`` (default 0.1 s = 10 Hz; ``jitter_s``
moves each sample time by up to ±jitter on the integration grid) and adds white Gaussian sensor
noise per column (:data:`SENSOR_NOISE`, standard deviations in the column's SI unit; the
propeller's is 1 % of its range). Inputs are square waves (§C.3, (C.25)) toggling between the
ends of their range after holds drawn uniformly in [1.5 τ, 2 τ] (τ the mode's time constant),
switching on the sample grid. Everything is seeded: the same call gives the same log.

- :func:`square_wave`: a schedule (switch times, levels) and :func:`hold` to evaluate it.
- :func:`surge_log`, :func:`yaw_log` (``form`` "thesis" (C.18) or "lauv", the repo's LAUV
  r' = α_r r + β_r u|u| δ_r with its surge), :func:`pitch_log`, :func:`heave_log` (one coupled
  vertical plane: heave (C.16) and pitch (C.17) with θ' = q, z' = w), :func:`lauv_log` (surge and
  yaw of :class:`asmpc.models.Lauv` in one log: both identifiable from it), :func:`make_log`.
- :class:`SyntheticLog`: the sampled ``t``, the measured ``columns``, the noise-free ``truth``,
  the true ``parameters``; ``write_csv(path)`` writes the log ``asmpc-identify`` reads.

Default true parameters (:data:`DEFAULT_PARAMETERS`) differ from Table C.3 (:data:`TABLE_C3`):
surge and yaw are Table C.3 x 1.3 or x 0.7, signs kept; the thesis yaw form's γ_r, the sway that
drives v and the vertical plane are chosen (Table C.3's vertical-plane values, read in SI units,
move w and q by less than the sensor noise: its planes were likely in degrees).
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from asmpc.ident.output import publish

DEG = math.pi / 180.0

#: Table C.3 (the thesis's identified LAUV; α_u with the sign of (C.29))
TABLE_C3 = {"alpha_u": -0.0364, "beta_u": 0.0100, "alpha_w": -0.0850, "beta_w": -0.0066, "gamma_w": 0.0041,
            "alpha_q": -0.0184, "beta_q": -0.7227, "gamma_q": 0.0880, "epsilon_q": -0.1198,
            "alpha_r": -0.0220, "beta_r": -0.1149}

#: the generators' true parameters (module docstring); per mode, SI units (u, v, w m/s; q, r rad/s;
#: θ, δ rad; n in the propeller's units, here the LAUV's "volt" of Fig. C.4)
DEFAULT_PARAMETERS = {
    "surge": {"alpha_u": -0.0364 * 1.3, "beta_u": 0.0100 * 0.7},
    "yaw_lauv": {"alpha_r": -0.0220 * 1.3, "beta_r": -0.1149 * 0.7},
    "yaw_thesis": {"alpha_r": -0.0220 * 1.3, "beta_r": -0.1149 * 0.7, "gamma_r": 0.03},
    "heave": {"alpha_w": -0.25, "beta_w": 0.60, "gamma_w": 0.70},
    "pitch": {"alpha_q": -0.50, "beta_q": -0.7227 * 1.3, "gamma_q": 0.30, "epsilon_q": -0.50},
}
#: the sway that drives v in the thesis yaw form (not identified): v' = a v + b r + c δ_r [1/s, m/s/rad, m/s²/rad]
DEFAULT_SWAY = {"a_v": -0.1, "b_v": 0.1, "c_v": 0.05}

#: white sensor noise standard deviations: velocities 1 cm/s, angles 0.5°, rates 0.07°/s (a MEMS
#: gyro at 10 Hz), fins 0.5°, propeller ("n") as a fraction of its range (1 %)
SENSOR_NOISE = {"u": 0.01, "v": 0.01, "w": 0.01, "z": 0.05, "theta": 0.5 * DEG, "psi": 0.5 * DEG,
                "q": 0.07 * DEG, "r": 0.07 * DEG, "delta_r": 0.5 * DEG, "delta_s": 0.5 * DEG, "n": 0.01,
                "x": 0.5, "y": 0.5}

#: default input ranges: propeller [V] (the LAUV's 50 %..100 %, §C.3), rudder and stern planes [rad]
N_RANGE = (1.75, 3.5)
RUDDER_RANGE = (-0.15, 0.15)
STERN_RANGE = (-0.15, 0.15)


@dataclass(frozen=True)
class SyntheticLog:
    """A sampled synthetic log: ``t`` [s], measured ``columns`` (noisy), noise-free ``truth`` (same
    keys, at the same times), the true ``parameters`` of the identified equation and the ``mode``."""

    mode: str
    t: np.ndarray
    columns: dict
    truth: dict
    parameters: dict
    extra: dict = field(default_factory=dict)

    def write_csv(self, path, columns=None) -> Path:
        """Write ``t`` and the measured columns (all, or ``columns``) as CSV with a header, atomically."""
        path = Path(path)
        names = list(self.columns) if columns is None else list(columns)
        data = np.column_stack([self.t] + [self.columns[c] for c in names])
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
        try:
            with os.fdopen(fd, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["t"] + names)
                w.writerows([[f"{x:.10g}" for x in row] for row in data])
            publish(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def square_wave(duration_s, lo, hi, tf_s, *, seed=0, step_s=0.1, start_high=True):
    """A square wave (C.25) over [0, duration_s]: levels alternating hi/lo (``start_high``), each held
    for a time drawn uniformly in ``tf_s`` = (min, max) [s] and rounded to ``step_s`` (switches on
    the sample grid). Returns (switch_times [s] starting at 0, levels), for :func:`hold`."""
    tmin, tmax = float(tf_s[0]), float(tf_s[1])
    if not 0 < tmin <= tmax:
        raise ValueError(f"tf_s = {tf_s!r}: expected 0 < min <= max [s]")
    rng = np.random.default_rng(seed)
    times, levels, t, high = [], [], 0.0, bool(start_high)
    while t < duration_s:
        times.append(t)
        levels.append(hi if high else lo)
        t += max(step_s, round(rng.uniform(tmin, tmax) / step_s) * step_s)
        high = not high
    return np.asarray(times), np.asarray(levels, dtype=float)


def hold(schedule, t):
    """The zero-order-hold value of a (switch_times, levels) schedule at times ``t`` (array)."""
    times, levels = schedule
    i = np.searchsorted(times, np.asarray(t) + 1e-9, side="right") - 1
    return levels[np.clip(i, 0, len(levels) - 1)]


def _rk4_linear(a, b, x0, inputs, dt):
    """RK4 for x' = A x + B v with v held over each step: one RK4 step of a linear system is the
    exact map x -> M x + N v with M = I + hA + (hA)²/2 + (hA)³/6 + (hA)⁴/24, N = (M - I) A⁻¹ B
    written as the same series (A may be singular); returns the states at every grid node."""
    n = a.shape[0]
    ha = dt * a
    m, term, nb = np.eye(n), np.eye(n), np.zeros_like(b)
    for k in range(1, 5):
        nb = nb + term @ b * (dt / k)          # Σ_{k=1..4} (hA)^{k-1} h B / k!
        term = term @ ha / k
        m = m + term
    out = np.empty((len(inputs) + 1, n))
    x = np.asarray(x0, dtype=float)
    out[0] = x
    for i, v in enumerate(inputs):
        x = m @ x + nb @ v
        out[i + 1] = x
    return out


def _rk4_surge_yaw(au, bu, ar, br, u0, r0, n, delta, dt):
    """RK4 (plain floats) of u' = α_u u|u| + β_u n|n|, r' = α_r r + β_r u|u| δ over the rows of
    (n, delta) held per step; returns u, r at every grid node."""
    u, r = float(u0), float(r0)
    us, rs = [u], [r]
    h2, h6 = dt / 2.0, dt / 6.0
    for ni, di in zip(n.tolist(), delta.tolist()):
        f = bu * ni * abs(ni)
        u1, r1 = u, r
        ku1 = au * u1 * abs(u1) + f
        kr1 = ar * r1 + br * u1 * abs(u1) * di
        u2, r2 = u + h2 * ku1, r + h2 * kr1
        ku2 = au * u2 * abs(u2) + f
        kr2 = ar * r2 + br * u2 * abs(u2) * di
        u3, r3 = u + h2 * ku2, r + h2 * kr2
        ku3 = au * u3 * abs(u3) + f
        kr3 = ar * r3 + br * u3 * abs(u3) * di
        u4, r4 = u + dt * ku3, r + dt * kr3
        ku4 = au * u4 * abs(u4) + f
        kr4 = ar * r4 + br * u4 * abs(u4) * di
        u += h6 * (ku1 + 2 * ku2 + 2 * ku3 + ku4)
        r += h6 * (kr1 + 2 * kr2 + 2 * kr3 + kr4)
        us.append(u)
        rs.append(r)
    return np.asarray(us), np.asarray(rs)


def _grid(duration_s, sample_dt_s, integration_dt_s, jitter_s, seed):
    """Fine grid size, the fine-grid index of every sample (sorted, unique), sample spacing in steps."""
    per = int(round(sample_dt_s / integration_dt_s))
    if per < 1 or abs(per * integration_dt_s - sample_dt_s) > 1e-9:
        raise ValueError("sample_dt_s must be a whole number of integration_dt_s")
    n_samples = int(round(duration_s / sample_dt_s)) + 1
    idx = np.arange(n_samples) * per
    j = int(round(jitter_s / integration_dt_s))
    if j:
        if 2 * j >= per:
            raise ValueError("jitter_s must be < sample_dt_s / 2")
        rng = np.random.default_rng(seed + 7919)
        idx[1:-1] += rng.integers(-j, j + 1, size=n_samples - 2)
    return idx[-1], idx


def _noisy(truth, noise, n_range, seed):
    rng = np.random.default_rng(seed + 104729)
    sig = dict(SENSOR_NOISE, **(noise or {}))
    out = {}
    for k, v in truth.items():
        s = sig.get(k, 0.0) * ((n_range[1] - n_range[0]) if k == "n" else 1.0)
        out[k] = v + (rng.normal(0.0, s, size=v.shape) if s > 0 else 0.0)
    return out


def _fine(schedules, duration_s, sample_dt_s, integration_dt_s, jitter_s, seed):
    """The fine grid's held inputs (one array per schedule, one value per step) and the sample indices."""
    n_fine, idx = _grid(duration_s, sample_dt_s, integration_dt_s, jitter_s, seed)
    tf = np.arange(n_fine) * integration_dt_s
    return {k: hold(s, tf) for k, s in schedules.items()}, idx


def _sampled(xs, names, schedules, idx, integration_dt_s):
    t = idx * integration_dt_s
    truth = {name: xs[idx, i] for i, name in enumerate(names)}
    for k, s in schedules.items():
        truth[k] = hold(s, t)          # the input applied from each sample on (ZOH)
    return t, truth


def _merge(defaults, params):
    p = dict(defaults)
    for k, v in (params or {}).items():
        if k not in p:
            raise KeyError(f"unknown parameter {k!r} (known: {', '.join(p)})")
        p[k] = float(v)
    return p


def surge_tau_s(params, n):
    """The surge time constant 1/(2 |α_u| u_∞) [s] at the steady speed of propeller n."""
    u = abs(n) * math.sqrt(params["beta_u"] / -params["alpha_u"])
    return 1.0 / (2.0 * abs(params["alpha_u"]) * u)


def surge_log(duration_s=600.0, *, params=None, n_range=N_RANGE, tf_s=None, seed=0, noise=None,
              sample_dt_s=0.1, integration_dt_s=0.01, jitter_s=0.0) -> SyntheticLog:
    """Surge (C.15) u' = α_u u|u| + β_u n|n|: the propeller a square wave over ``n_range``, holds in
    ``tf_s`` (default [1.5 τ, 2 τ], τ at the mid propeller); u starts at its steady speed at n_range[0].
    Columns t, u [m/s], n."""
    p = _merge(DEFAULT_PARAMETERS["surge"], params)
    if tf_s is None:
        tau = surge_tau_s(p, 0.5 * (n_range[0] + n_range[1]))
        tf_s = (1.5 * tau, 2.0 * tau)
    a, b = p["alpha_u"], p["beta_u"]
    sched = {"n": square_wave(duration_s, n_range[0], n_range[1], tf_s, seed=seed, step_s=sample_dt_s)}
    u0 = n_range[0] * math.sqrt(b / -a)
    inp, idx = _fine(sched, duration_s, sample_dt_s, integration_dt_s, jitter_s, seed)
    us, _ = _rk4_surge_yaw(a, b, 0.0, 0.0, u0, 0.0, inp["n"], 0.0 * inp["n"], integration_dt_s)
    t, truth = _sampled(us[:, None], ("u",), sched, idx, integration_dt_s)
    return SyntheticLog("surge", t, _noisy(truth, noise, n_range, seed), truth, p, {"tf_s": tuple(tf_s)})


def lauv_log(duration_s=1200.0, *, params=None, n_range=N_RANGE, rudder_range=(-0.05, 0.05), tf_u_s=None,
             tf_r_s=None, seed=0, noise=None, sample_dt_s=0.1, integration_dt_s=0.01, jitter_s=0.0) -> SyntheticLog:
    """The repo's LAUV (:class:`asmpc.models.Lauv`, surge + yaw, sway neglected: no v) with the
    propeller and the rudder independent square waves; ``params`` over alpha_u, beta_u, alpha_r,
    beta_r. Columns t, x, y, psi, u, r, n, delta_r. Holds: surge [1.5 τ_u, 2 τ_u], rudder
    [1.5 τ_r, 2 τ_r], τ_r = 1/|α_r|."""
    p = _merge({**DEFAULT_PARAMETERS["surge"], **DEFAULT_PARAMETERS["yaw_lauv"]}, params)
    au, bu, ar, br = p["alpha_u"], p["beta_u"], p["alpha_r"], p["beta_r"]
    if tf_u_s is None:
        tau = surge_tau_s(p, 0.5 * (n_range[0] + n_range[1]))
        tf_u_s = (1.5 * tau, 2.0 * tau)
    if tf_r_s is None:
        tf_r_s = (1.5 / abs(ar), 2.0 / abs(ar))
    sched = {"n": square_wave(duration_s, n_range[0], n_range[1], tf_u_s, seed=seed, step_s=sample_dt_s),
             "delta_r": square_wave(duration_s, rudder_range[0], rudder_range[1], tf_r_s, seed=seed + 1,
                                    step_s=sample_dt_s)}

    u0 = n_range[0] * math.sqrt(bu / -au)
    inp, idx = _fine(sched, duration_s, sample_dt_s, integration_dt_s, jitter_s, seed)
    us, rs = _rk4_surge_yaw(au, bu, ar, br, u0, 0.0, inp["n"], inp["delta_r"], integration_dt_s)
    # the kinematics (psi' = r, x' = u cos psi, y' = u sin psi) by the trapezoid rule on the fine grid
    h = integration_dt_s
    psi = np.concatenate([[0.0], np.cumsum(0.5 * h * (rs[1:] + rs[:-1]))])
    vx, vy = us * np.cos(psi), us * np.sin(psi)
    x = np.concatenate([[0.0], np.cumsum(0.5 * h * (vx[1:] + vx[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * h * (vy[1:] + vy[:-1]))])
    t, truth = _sampled(np.column_stack([x, y, psi, us, rs]), ("x", "y", "psi", "u", "r"), sched, idx, h)
    return SyntheticLog("lauv", t, _noisy(truth, noise, n_range, seed), truth, p,
                        {"tf_u_s": tuple(tf_u_s), "tf_r_s": tuple(tf_r_s)})


def yaw_log(duration_s=1200.0, *, form="thesis", params=None, sway=None, rudder_range=RUDDER_RANGE, tf_s=None,
            seed=0, noise=None, sample_dt_s=0.1, integration_dt_s=0.01, jitter_s=0.0, **lauv_kw) -> SyntheticLog:
    """Yaw. ``form="thesis"`` (C.18): r' = α_r r + β_r v + γ_r δ_r with the sway v' = a_v v + b_v r +
    c_v δ_r (:data:`DEFAULT_SWAY`, ``sway``) at a constant surge; columns t, r, v, delta_r.
    ``form="lauv"``: :func:`lauv_log` (r' = α_r r + β_r u|u| δ_r with its surge; ``params`` may hold
    the surge's too). Holds in ``tf_s`` (default [1.5 τ_r, 2 τ_r], τ_r = 1/|α_r|)."""
    if form == "lauv":
        return lauv_log(duration_s, params=params, tf_r_s=tf_s, seed=seed, noise=noise, sample_dt_s=sample_dt_s,
                        integration_dt_s=integration_dt_s, jitter_s=jitter_s,
                        **({"rudder_range": rudder_range} if rudder_range is not RUDDER_RANGE else {}), **lauv_kw)
    if form != "thesis":
        raise ValueError(f"form = {form!r}: expected 'thesis' or 'lauv'")
    p = _merge(DEFAULT_PARAMETERS["yaw_thesis"], params)
    s = _merge(DEFAULT_SWAY, sway)
    ar, br, gr = p["alpha_r"], p["beta_r"], p["gamma_r"]
    av, bv, cv = s["a_v"], s["b_v"], s["c_v"]
    if tf_s is None:
        tf_s = (1.5 / abs(ar), 2.0 / abs(ar))
    sched = {"delta_r": square_wave(duration_s, rudder_range[0], rudder_range[1], tf_s, seed=seed,
                                    step_s=sample_dt_s)}
    inp, idx = _fine(sched, duration_s, sample_dt_s, integration_dt_s, jitter_s, seed)
    xs = _rk4_linear(np.array([[ar, br], [bv, av]]), np.array([[gr], [cv]]), (0.0, 0.0),
                     inp["delta_r"][:, None], integration_dt_s)
    t, truth = _sampled(xs, ("r", "v"), sched, idx, integration_dt_s)
    return SyntheticLog("yaw", t, _noisy(truth, noise, N_RANGE, seed), truth, p, {"tf_s": tuple(tf_s), "sway": s})


def vertical_plane_log(duration_s=400.0, *, params=None, stern_range=STERN_RANGE, tf_s=None, seed=0, noise=None,
                       sample_dt_s=0.1, integration_dt_s=0.01, jitter_s=0.0) -> SyntheticLog:
    """Heave (C.16) and pitch (C.17) coupled, θ' = q, z' = w (C.10), the stern planes a square wave
    over ``stern_range``; ``params`` over both modes' parameters. Holds in ``tf_s`` (default
    [1.5 τ, 2 τ], τ = 1 / the slowest |real part| of the (θ, q, w) system's poles). Columns t, z,
    theta, w, q, delta_s; ``parameters`` holds both modes'."""
    p = _merge({**DEFAULT_PARAMETERS["heave"], **DEFAULT_PARAMETERS["pitch"]}, params)
    aw, bw, gw = p["alpha_w"], p["beta_w"], p["gamma_w"]
    aq, bq, gq, eq = p["alpha_q"], p["beta_q"], p["gamma_q"], p["epsilon_q"]
    if tf_s is None:
        a = np.array([[0.0, 1.0, 0.0], [aq, bq, gq], [0.0, bw, aw]])
        tau = 1.0 / min(abs(np.linalg.eigvals(a).real))
        tf_s = (1.5 * tau, 2.0 * tau)
    sched = {"delta_s": square_wave(duration_s, stern_range[0], stern_range[1], tf_s, seed=seed, step_s=sample_dt_s)}

    inp, idx = _fine(sched, duration_s, sample_dt_s, integration_dt_s, jitter_s, seed)
    a = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, aw, bw], [0.0, aq, gq, bq]])
    xs = _rk4_linear(a, np.array([[0.0], [0.0], [gw], [eq]]), (0.0,) * 4, inp["delta_s"][:, None],
                     integration_dt_s)
    t, truth = _sampled(xs, ("z", "theta", "w", "q"), sched, idx, integration_dt_s)
    return SyntheticLog("vertical", t, _noisy(truth, noise, N_RANGE, seed), truth, p, {"tf_s": tuple(tf_s)})


def _only(log: SyntheticLog, mode: str, keys) -> SyntheticLog:
    return SyntheticLog(mode, log.t, log.columns, log.truth, {k: log.parameters[k] for k in keys}, log.extra)


def pitch_log(duration_s=400.0, **kw) -> SyntheticLog:
    """:func:`vertical_plane_log` with ``parameters`` the pitch equation's (C.17)."""
    return _only(vertical_plane_log(duration_s, **kw), "pitch", DEFAULT_PARAMETERS["pitch"])


def heave_log(duration_s=400.0, **kw) -> SyntheticLog:
    """:func:`vertical_plane_log` with ``parameters`` the heave equation's (C.16)."""
    return _only(vertical_plane_log(duration_s, **kw), "heave", DEFAULT_PARAMETERS["heave"])


def make_log(mode: str, yaw_form: str = "thesis", **kw) -> SyntheticLog:
    """The synthetic log of ``mode`` ("surge", "yaw", "pitch", "heave"); ``parameters`` = the
    identified equation's only (for yaw in the lauv form: alpha_r, beta_r)."""
    if mode == "surge":
        return surge_log(**kw)
    if mode == "yaw":
        log = yaw_log(form=yaw_form, **kw)
        return _only(log, "yaw", DEFAULT_PARAMETERS["yaw_lauv"]) if yaw_form == "lauv" else log
    if mode == "pitch":
        return pitch_log(**kw)
    if mode == "heave":
        return heave_log(**kw)
    raise ValueError(f"mode = {mode!r}: expected surge, yaw, pitch or heave")
