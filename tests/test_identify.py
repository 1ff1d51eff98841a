"""System identification (asmpc.ident, thesis App. C): recovery on synthetic logs of every decoupled
model, the Kalman filter, validation, exactness on closed forms, the physical mappings, the TOML
output and its plug-in into a vehicle config (model.parameters_file)."""

from __future__ import annotations

import math
import re
import tomllib

import numpy as np
import pytest

from asmpc.config import ConfigError, load_vehicle_config
from asmpc.ident import synthetic
from asmpc.ident.identify import Options, identify, relative_errors
from asmpc.ident.kalman import KalmanIdentifier, kalman_identify
from asmpc.ident.least_squares import ExcitationError, batch_ls, windowed_ls
from asmpc.ident.log import LogError, read_log
from asmpc.ident.output import dumps, result_document, write_result
from asmpc.ident.physical import TABLE_C2, added_mass_coefficients, lamb_coefficients, physical_coefficients
from asmpc.ident.prefilter import StreamingPrefilter, gaussian_kernel, prefilter
from asmpc.ident.regressors import mode_spec, regression
from tests.conftest import EXAMPLES

CASES = [("surge", "thesis"), ("yaw", "thesis"), ("yaw", "lauv"), ("pitch", "thesis"), ("heave", "thesis")]
IDS = [f"{m}-{f}" for m, f in CASES]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Per case: the synthetic log (default true parameters, not Table C.3's), read back from its CSV,
    identified by least squares and by the Kalman filter."""
    d = tmp_path_factory.mktemp("ident")
    out = {}
    for mode, form in CASES:
        spec = mode_spec(mode, form)
        syn = synthetic.make_log(mode, form, seed=1)
        log = read_log(syn.write_csv(d / f"{mode}_{form}.csv"), spec.columns)
        out[(mode, form)] = (syn, log, spec, identify(log, spec, Options(method="ls")),
                             identify(log, spec, Options(method="kf")))
    return out


def test_true_parameters_are_not_table_c3():
    """Every generator parameter named in Table C.3 is >= 25 % off it; surge and yaw keep its signs
    (x 1.3 or x 0.7), the vertical plane is a set of its own."""
    for mode, params in synthetic.DEFAULT_PARAMETERS.items():
        for k, v in params.items():
            if k in synthetic.TABLE_C3:
                assert abs(v / synthetic.TABLE_C3[k] - 1.0) >= 0.25, (mode, k)
                if mode in ("surge", "yaw_lauv", "yaw_thesis"):
                    assert math.copysign(1.0, v) == math.copysign(1.0, synthetic.TABLE_C3[k]), (mode, k)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_least_squares_recovers_every_parameter_within_5_percent(runs, case):
    syn, _, spec, ls, _ = runs[case]
    err = relative_errors(ls.parameters, syn.parameters)
    assert set(err) == set(spec.parameters)
    assert max(err.values()) < 0.05, err


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_kalman_filter_converges_to_the_same_within_5_percent(runs, case):
    syn, _, spec, ls, kf = runs[case]
    err = relative_errors(kf.parameters, syn.parameters)
    assert max(err.values()) < 0.05, err
    # q = 0: recursive least squares, so it ends on the batch estimate ...
    assert max(relative_errors(kf.parameters, ls.parameters).values()) < 1e-3
    # ... and it got within 5 % of it well before the end of the identification part
    settled = kf.kalman.settled_row(0.05)
    assert settled is not None and settled < 0.5 * len(kf.kalman.history)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_free_run_fit_index_on_the_validation_half_below_0_1(runs, case):
    _, log, spec, ls, kf = runs[case]
    for res in (ls, kf):
        assert set(res.validation.J) == set(spec.states)
        assert max(res.validation.J.values()) < 0.1, res.validation.J
        v = res.validation
        assert v.t[0] == pytest.approx(log.t[0] + 0.5 * (log.t[-1] - log.t[0]), abs=0.11)
        # free run: it starts from the measured state and is driven by the inputs only
        assert v.simulated[spec.output][0] == v.measured[spec.output][0]


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_standard_errors_cover_the_error(runs, case):
    """The sandwich standard errors are honest: every error within 5 SE (the white-noise formula on
    the prefiltered rows would be several times smaller and fail this)."""
    syn, _, spec, ls, _ = runs[case]
    for k in spec.parameters:
        assert abs(ls.parameters[k] - syn.parameters[k]) < 5 * ls.standard_errors[k], k
        assert ls.standard_errors[k] < 0.05 * abs(syn.parameters[k]), k


def test_trapezoid_beats_euler_on_the_fast_pitch_mode(runs):
    syn, log, spec, ls, _ = runs[("pitch", "thesis")]
    eu = identify(log, spec, Options(discretisation="euler"))
    assert max(relative_errors(eu.parameters, syn.parameters).values()) > \
        2 * max(relative_errors(ls.parameters, syn.parameters).values())


def _closed_form(spec, theta, n=400, seed=3, euler=False):
    """A log that satisfies the rows exactly: random non-uniform steps, random exogenous states and
    held actuators, the output stepped by the (implicit) trapezoid or the Euler relation."""
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.07, 0.13, n - 1))])
    cols = {c: np.cumsum(rng.normal(0, 0.05, n)) + 1.0 for c in spec.exogenous}
    for a in spec.actuators:
        cols[a] = np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n] + (2.0 if a == "n" else 0.0)
    for s in spec.states:
        cols[s] = np.zeros(n)
    cols[spec.output][0] = 0.3
    if spec.mode == "pitch":
        cols["theta"][0] = 0.1
    from scipy.optimize import brentq
    for k in range(n - 1):
        ts = t[k + 1] - t[k]
        now = {c: cols[c][k] for c in cols}

        def resid(x1):
            nxt = dict(now, **{c: cols[c][k + 1] for c in spec.exogenous}, **{spec.output: x1})
            if spec.mode == "pitch":
                nxt["theta"] = cols["theta"][k] + ts * 0.5 * (cols["q"][k] + x1)
            h0 = np.array(spec.features(now))
            h = h0 if euler else 0.5 * (h0 + np.array(spec.features(nxt)))
            return x1 - cols[spec.output][k] - ts * float(h @ theta)

        x = cols[spec.output][k]
        cols[spec.output][k + 1] = brentq(resid, x - 5, x + 5, xtol=1e-15)
        if spec.mode == "pitch":
            cols["theta"][k + 1] = cols["theta"][k] + ts * (cols["q"][k] if euler else
                                                             0.5 * (cols["q"][k] + cols["q"][k + 1]))
    return t, cols


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("disc", ["trapezoid", "euler"])
def test_exact_on_a_closed_form_with_non_uniform_time(case, disc):
    spec = mode_spec(*case)
    theta = np.array([-0.3, 0.2, 0.15, -0.1][: spec.n_params])
    t, cols = _closed_form(spec, theta, euler=disc == "euler")
    reg = regression(spec, t, cols, discretisation=disc)
    assert np.allclose(batch_ls(reg.H, reg.y).theta, theta, rtol=1e-9, atol=1e-12)
    yf, hf, _ = prefilter(reg.y, reg.H, gaussian_kernel(0.3, 0.1))     # the filter keeps y = H θ exactly
    assert np.allclose(batch_ls(hf, yf).theta, theta, rtol=1e-9, atol=1e-12)
    for w in windowed_ls(reg.H, reg.y, t[reg.rows], 10.0):
        assert np.allclose(w.theta, theta, rtol=1e-8, atol=1e-12)


def test_known_parameters_are_held_by_both_methods(runs):
    syn, log, spec, _, _ = runs[("pitch", "thesis")]
    fixed = {"alpha_q": syn.parameters["alpha_q"]}
    for method in ("ls", "kf"):
        r = identify(log, spec, Options(method=method, known=fixed))
        assert r.parameters["alpha_q"] == fixed["alpha_q"] and r.standard_errors["alpha_q"] == 0.0
        assert max(relative_errors(r.parameters, syn.parameters).values()) < 0.05


def test_kalman_streaming_matches_the_batch_helper():
    rng = np.random.default_rng(0)
    theta = np.array([0.5, -1.5, 2.0])
    H = rng.normal(size=(600, 3))
    y = H @ theta + rng.normal(0, 0.3, 600)
    kern = gaussian_kernel(1.0, 0.1)
    yf, hf, _ = prefilter(y, H, kern)
    batch = kalman_identify(hf, yf)
    pf, kf = StreamingPrefilter(kern), KalmanIdentifier(3)
    for h, v in zip(H, y):
        row = pf.push(h, v)
        if row is not None:
            kf.update(*row)
    assert kf.n_updates == len(yf)
    assert np.allclose(kf.theta, batch.theta, rtol=1e-10) and np.allclose(kf.P, batch.P, rtol=1e-8)
    assert np.allclose(batch.theta, batch_ls(hf, yf).theta, rtol=1e-6)
    assert np.all(np.linalg.eigvalsh(kf.P) > 0)


def test_kalman_process_noise_tracks_a_parameter_change():
    rng = np.random.default_rng(1)
    H = rng.normal(size=(4000, 2))
    theta = np.where(np.arange(4000)[:, None] < 2000, [1.0, -1.0], [1.5, -1.0])
    y = np.sum(H * theta, axis=1) + rng.normal(0, 0.1, 4000)
    const = kalman_identify(H, y, r=0.01)
    track = kalman_identify(H, y, r=0.01, q=1e-5)
    assert abs(track.theta[0] - 1.5) < 0.05 < abs(const.theta[0] - 1.5)


def test_moving_windows_report_each_estimate_and_their_spread(runs):
    syn, log, spec, _, _ = runs[("surge", "thesis")]
    r = identify(log, spec, Options(window_s=100.0))
    w = r.as_dict()["windows"]
    assert w["count"] >= 4 and w["ill_conditioned"] == 0
    for win in w["windows"]:
        assert max(relative_errors(win["parameters"], syn.parameters).values()) < 0.1
    for k in spec.parameters:
        sp = w["spread"][k]
        assert sp["min"] <= sp["mean"] <= sp["max"] and 0 < sp["std"] < 0.05 * abs(sp["mean"])


def test_jittered_time_and_a_dropout(tmp_path):
    """Non-uniform time: jittered samples (each interval's own Ts) and a 6 s dropout (the interval
    spanning it skipped, the validation integrating across it)."""
    spec = mode_spec("surge")
    syn = synthetic.surge_log(jitter_s=0.03, seed=2)
    keep = np.ones(len(syn.t), bool)
    keep[1000:1060] = False
    t = syn.t[keep]
    lines = ["t,u,n"] + [f"{a:.10g},{b:.10g},{c:.10g}" for a, b, c in
                         zip(t, syn.columns["u"][keep], syn.columns["n"][keep])]
    p = tmp_path / "jitter.csv"
    p.write_text("\n".join(lines) + "\n")
    r = identify(read_log(p, spec.columns), spec)
    assert r.info["irregular_intervals"] == 1 and r.info["identification"]["irregular_intervals_skipped"] == 1
    assert max(relative_errors(r.parameters, syn.parameters).values()) < 0.05
    assert r.J < 0.1


def test_unexcited_records_are_refused_naming_the_input(tmp_path):
    spec = mode_spec("surge")
    log = read_log(synthetic.surge_log(n_range=(3.0, 3.0)).write_csv(tmp_path / "c.csv"), spec.columns)
    with pytest.raises(ExcitationError, match="column u .* does not vary above its noise.*excite the input n") as e:
        identify(log, spec)
    assert e.value.excite == "n"
    steady = dict(log.columns, u=np.full(log.n, 1.2))                    # no noise: exactly constant
    with pytest.raises(ExcitationError, match=r"column u \(the regressed state\) is constant \(1\.2\)"):
        identify(type(log)(log.source, log.t, steady, log.lines, log.header, log.sha256), spec)
    spec = mode_spec("pitch")
    log = read_log(synthetic.pitch_log(stern_range=(0.1, 0.1)).write_csv(tmp_path / "p.csv"), spec.columns)
    with pytest.raises(ExcitationError, match="excite the input delta_s"):
        identify(log, spec)
    # a sway that never moves: v is noise only, the thesis yaw form cannot give beta_r
    spec = mode_spec("yaw", "thesis")
    syn = synthetic.yaw_log(sway={"b_v": 0.0, "c_v": 0.0})
    with pytest.raises(ExcitationError, match=r"column v carries no signal.*--yaw-form lauv"):
        identify(read_log(syn.write_csv(tmp_path / "v.csv"), spec.columns), spec)


def test_too_short_a_record_is_refused(tmp_path):
    spec = mode_spec("pitch")
    log = read_log(synthetic.pitch_log(6.0).write_csv(tmp_path / "s.csv"), spec.columns)
    with pytest.raises(LogError, match=r"s\.csv: record too short to identify: the identification part "
                                 r"\(first 0\.5\) has 30 usable sample intervals over 3 s; 4 parameters need at least 40"):
        identify(log, spec)


def test_synthetic_lauv_log_follows_the_repo_lauv_model():
    from asmpc.models import Lauv
    syn = synthetic.lauv_log(60.0, seed=4)
    model = Lauv(**syn.parameters)
    tr = syn.truth
    for k in (0, 137, 400):
        x = np.array([tr[c][k] for c in ("x", "y", "psi", "u", "r")])
        u = np.array([tr["n"][k], tr["delta_r"][k]])
        h = 0.01
        for _ in range(10):
            k1 = model.f(x, u)
            k2 = model.f(x + h / 2 * k1, u)
            k3 = model.f(x + h / 2 * k2, u)
            k4 = model.f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert x[3] == pytest.approx(tr["u"][k + 1], abs=1e-12)
        assert x[4] == pytest.approx(tr["r"][k + 1], abs=1e-12)
        assert x[2] == pytest.approx(tr["psi"][k + 1], abs=1e-6)


def test_square_wave_holds_between_1_5_and_2_time_constants():
    times, levels = synthetic.square_wave(1000.0, 1.75, 3.5, (15.0, 20.0), seed=5)
    holds = np.diff(times)
    assert np.all((holds >= 15.0 - 0.05) & (holds <= 20.0 + 0.05))
    assert set(levels) == {1.75, 3.5} and np.all(levels[1:] != levels[:-1])
    assert synthetic.hold((times, levels), [0.0, times[1] - 1e-6, times[1]]).tolist() == [3.5, 3.5, 1.75]


def test_added_mass_table_lookup():
    for ab, kx, ky, kr in TABLE_C2:
        assert added_mass_coefficients(ab) == pytest.approx((kx, ky, kr), abs=1e-12)
    assert added_mass_coefficients(1.0) == (0.5, 0.5, 0.0)                 # a sphere
    mid = added_mass_coefficients(1.75)
    assert mid == pytest.approx(((0.305 + 0.209) / 2, (0.621 + 0.702) / 2, (0.094 + 0.24) / 2), abs=1e-12)
    for ab in TABLE_C2[:, 0]:                                               # the table is Lamb's closed form
        assert added_mass_coefficients(ab) == pytest.approx(lamb_coefficients(ab), abs=3e-3)
    for ab in np.linspace(1.0, 9.97, 60):                                   # and linear between its rows
        assert added_mass_coefficients(ab) == pytest.approx(lamb_coefficients(ab), abs=0.022 if ab < 1.5 else 8e-3)
    for bad in (0.9, 10.5, float("nan")):
        with pytest.raises(ValueError, match="outside Table C.2"):
            added_mass_coefficients(bad)


def test_physical_mappings_invert_the_model_equations():
    m, d, rho, dprop, u0, xfin, af = 18.0, 0.16, 1025.0, 0.1, 1.5, -0.5, 0.01
    base = physical_coefficients("surge", "thesis", {"alpha_u": -0.04, "beta_u": 0.01}, mass_kg=m, diameter_m=d,
                                 length_m=1.1, prop_diameter_m=dprop)
    a, b = base["ellipsoid_a_m"], base["ellipsoid_b_m"]
    assert b == 0.08 and 4 / 3 * math.pi * a * b * b * rho == pytest.approx(m)          # volume matched
    assert base["I_zz_kgm2"] == pytest.approx(m * (a * a + b * b) / 5)                  # a uniform ellipsoid
    # surge: (m - X_udot) u' = X_uu u|u| + K_T rho D^4 n|n|, X_uu = -½ C_D A rho
    xud, cd, kt = -base["k_x"] * m, 0.2, 0.3
    mu = m - xud
    p = {"alpha_u": -0.5 * cd * math.pi * b * b * rho / mu, "beta_u": kt * rho * dprop ** 4 / mu}
    s = physical_coefficients("surge", "thesis", p, mass_kg=m, diameter_m=d, prop_diameter_m=dprop)
    assert (s["X_udot_kg"], s["C_D"], s["K_T"]) == pytest.approx((xud, cd, kt))
    # pitch: (I_yy - M_qdot) q' = -z_G W theta + M_q q + M_w w + ½ rho x_fin C_La A_f U0² delta_s
    iy = base["I_yy_kgm2"] * (1 + base["k_r"])
    zg, mq, mw, cla = 0.01, -3.0, 1.2, 4.0
    p = {"alpha_q": -zg * m * 9.81 / iy, "beta_q": mq / iy, "gamma_q": mw / iy,
         "epsilon_q": 0.5 * rho * xfin * cla * af * u0 ** 2 / iy}
    s = physical_coefficients("pitch", "thesis", p, mass_kg=m, diameter_m=d, speed_mps=u0, fin_x_m=xfin,
                              fin_area_m2=af)
    assert (s["z_G_m"], s["M_q_kgm2_per_s"], s["M_w_kgm"], s["dCf_dalpha"]) == pytest.approx((zg, mq, mw, cla))
    # heave: (m - Z_wdot) w' = (m U0 + Z_q) q + Z_w w + ½ rho C_La A_f U0² delta_s, Z_wdot = -k_y m
    mw_ = m * (1 + base["k_y"])
    zq, zw = -5.0, -20.0
    p = {"alpha_w": zw / mw_, "beta_w": (m * u0 + zq) / mw_, "gamma_w": 0.5 * rho * cla * af * u0 ** 2 / mw_}
    s = physical_coefficients("heave", "thesis", p, mass_kg=m, diameter_m=d, speed_mps=u0, fin_area_m2=af)
    assert (s["Z_w_kg_per_s"], s["Z_q_kgm_per_s"], s["dCf_dalpha"]) == pytest.approx((zw, zq, cla))
    # yaw, lauv form: (I_zz - N_rdot) r' = N_r r + ½ rho x_fin C_La A_f u|u| delta_r
    iz = base["I_zz_kgm2"] * (1 + base["k_r"])
    p = {"alpha_r": -8.0 / iz, "beta_r": 0.5 * rho * xfin * cla * af / iz}
    s = physical_coefficients("yaw", "lauv", p, mass_kg=m, diameter_m=d, length_m=2 * -xfin, fin_area_m2=af)
    assert (s["N_r_kgm2_per_s"], s["dCf_dalpha"]) == pytest.approx((-8.0, cla))


def test_output_toml_round_trips(runs, tmp_path):
    _, _, spec, ls, _ = runs[("pitch", "thesis")]
    path = write_result(tmp_path / "p.toml", ls, {"mass_kg": 18.0})
    doc = tomllib.loads(path.read_text())
    assert doc["parameters"] == ls.parameters                              # floats written exactly (repr)
    assert doc["standard_errors"] == pytest.approx(ls.standard_errors, rel=1e-9)
    assert doc["fit"]["J"] == pytest.approx(ls.J, rel=1e-9) and doc["fit"]["J_output"] == "q"
    assert doc["fit"]["J_theta"] == pytest.approx(ls.validation.J["theta"], rel=1e-9)
    assert doc["source"]["sha256"] == ls.info["sha256"] and doc["source"]["rows_used"] == ls.info[
        "identification"]["rows_used"]
    assert doc["physical"] == {"mass_kg": 18.0}
    assert set(result_document(ls)) == {"parameters", "standard_errors", "fit", "source"}
    assert not list(tmp_path.glob(".p.toml.*"))                              # no temporary file left
    assert tomllib.loads(dumps({"a": {"b|c": 1.0, "n": float("nan"), "s": 'x"y', "l": [1, 2.5]}})) == \
        {"a": {"b|c": 1.0, "n": pytest.approx(float("nan"), nan_ok=True), "s": 'x"y', "l": [1, 2.5]}}


@pytest.fixture(scope="module")
def lauv_identified(tmp_path_factory):
    """Surge and yaw (lauv form) identified from one log of the repo's LAUV plant, with parameters
    near Table C.3's (so examples/lauv.toml's grids still hold them) but not equal to them."""
    d = tmp_path_factory.mktemp("lauv_id")
    truth = {"alpha_u": -0.0364 * 0.95, "beta_u": 0.0100 * 1.05, "alpha_r": -0.0220 * 1.1, "beta_r": -0.1149 * 0.9}
    syn = synthetic.lauv_log(params=truth, seed=6)
    csv = syn.write_csv(d / "lauv.csv")
    files = {}
    for mode, form in (("surge", "thesis"), ("yaw", "lauv")):
        spec = mode_spec(mode, form)
        res = identify(read_log(csv, spec.columns), spec)
        files[mode] = write_result(d / f"{mode}.toml", res)
    return d, truth, files


def _lauv_config(d, parameters_file, inline=""):
    text = (EXAMPLES / "lauv.toml").read_text()
    text = re.sub(r"^(alpha_u|beta_u|alpha_r|beta_r) = .*\n", "", text, flags=re.M)
    text = text.replace("[model.parameters]\n", f"parameters_file = {parameters_file}\n[model.parameters]\n{inline}")
    p = d / "cfg.toml"
    p.write_text(text)
    return p


def test_identified_parameters_plug_into_a_vehicle_config(lauv_identified):
    d, truth, files = lauv_identified
    cfg = load_vehicle_config(_lauv_config(d, '["surge.toml", "yaw.toml"]'))
    for mode, keys in (("surge", ("alpha_u", "beta_u")), ("yaw", ("alpha_r", "beta_r"))):
        ident = tomllib.loads(files[mode].read_text())["parameters"]
        for k in keys:
            assert getattr(cfg.model, k) == ident[k]
            assert abs(ident[k] / truth[k] - 1) < 0.05
    assert cfg.model.propeller_max == 3.5                                  # the config's own keys stay
    # one file; the inline [model.parameters] overrides it
    cfg = load_vehicle_config(_lauv_config(d, '"surge.toml"', "alpha_u = -0.037\n"))
    assert cfg.model.alpha_u == -0.037
    assert cfg.model.beta_u == tomllib.loads(files["surge"].read_text())["parameters"]["beta_u"]
    assert cfg.model.alpha_r == -0.0220                                    # the model default


def test_parameters_file_errors_name_the_key(lauv_identified, tmp_path):
    d, _, _ = lauv_identified
    with pytest.raises(ConfigError, match=r"cfg\.toml: model\.parameters_file = 'nope\.toml': expected a readable "
                                          r"TOML parameters file \(.*nope\.toml: a readable file"):
        load_vehicle_config(_lauv_config(d, '"nope.toml"'))
    with pytest.raises(ConfigError, match=r"model\.parameters_file = 3: expected a path"):
        load_vehicle_config(_lauv_config(d, "3"))
    (d / "thesis_yaw.toml").write_text("[parameters]\nalpha_r = -0.02\nbeta_r = -0.1\ngamma_r = 0.03\n")
    with pytest.raises(ConfigError, match=r"thesis_yaw\.toml: parameters\.gamma_r = 0\.03: expected a parameter of "
                                          r"model 'lauv'"):
        load_vehicle_config(_lauv_config(d, '"thesis_yaw.toml"'))
    (d / "positive.toml").write_text("[parameters]\nalpha_u = 0.0364\n")
    with pytest.raises(ConfigError, match=r"positive\.toml: parameters\.alpha_u = 0\.0364: expected a number >= -10"):
        load_vehicle_config(_lauv_config(d, '"positive.toml"'))
    (d / "empty.toml").write_text("[fit]\nJ = 0.1\n")
    with pytest.raises(ConfigError, match=r"empty\.toml: parameters = <missing>: expected a table \[parameters\]"):
        load_vehicle_config(_lauv_config(d, '"empty.toml"'))
