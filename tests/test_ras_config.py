"""RAS-MPC as a runtime mode (issue 10): runtime.mode and [runtime.ras] in the vehicle config,
the Controller kwargs they give, asmpc-run --mode, and the campaign statistics it adds."""

from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys

import pytest

from asmpc.config import (ConfigError, RuntimeConfig, check_ras, controller_kwargs, load_vehicle_config,
                          runtime_mode_dict)
from tests.conftest import EXAMPLES, ROOT

MISSION = EXAMPLES / "thesis_5_6_2.toml"


def _with(text: str, mode: str | None = None, ras: str | None = None) -> str:
    """The config text with ``mode = ...`` in [runtime] and a [runtime.ras] table appended."""
    if mode is not None:
        text = text.replace("[runtime]\n", f"[runtime]\nmode = {mode}\n", 1)
    if ras is not None:
        text = text.rstrip("\n") + "\n\n[runtime.ras]\n" + ras + "\n"
    return text


def _load(tmp_path, text):
    p = tmp_path / "v.toml"
    p.write_text(text)
    return load_vehicle_config(p)


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "asmpc.cli", "run", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def _controller_takes_observe_current() -> bool:
    from asmpc.online import Controller
    return "observe_current" in inspect.signature(Controller).parameters


needs_full_controller = pytest.mark.skipif(not _controller_takes_observe_current(),
                                           reason="Controller does not take observe_current yet")


@pytest.fixture(scope="module")
def cfg_file(tmp_path_factory, small_config_text):
    p = tmp_path_factory.mktemp("ras_cli") / "small.toml"
    p.write_text(small_config_text)
    return p


# ---------------------------------------------------------------- parsing
def test_defaults_keep_as_and_old_configs(small_config):
    rt = small_config.runtime
    assert (rt.mode, rt.gamma_m, rt.n_gamma, rt.observe_current) == ("as", 0.0, 3, True)
    assert controller_kwargs(rt) == {}
    assert small_config.runtime_mode() == {"mode": "as", "ras": None}
    # an old RuntimeConfig built positionally still works (defaults for the new fields)
    assert RuntimeConfig(2000.0, 256, (0.0, 0.2)).mode == "as"


def test_valid_ras_settings_and_the_canonical_hash_is_unchanged(tmp_path, small_config_text, small_config):
    cfg = _load(tmp_path, _with(small_config_text, '"ras"', "gamma_m = 0.2\nn_gamma = 2\nobserve_current = false"))
    rt = cfg.runtime
    assert (rt.mode, rt.gamma_m, rt.n_gamma, rt.observe_current) == ("ras", 0.2, 2, False)
    # the mode chooses how tables are flown, not what they are: tables built before it still match
    assert cfg.canonical_sha256 == small_config.canonical_sha256
    assert "mode" not in cfg.canonical()["runtime"] and "ras" not in cfg.canonical()["runtime"]
    auto = _load(tmp_path, _with(small_config_text, '"ras"', 'gamma_m = "auto"\nn_gamma = 1'))
    assert auto.runtime.gamma_m == "auto" and auto.runtime.n_gamma == 1
    integer = _load(tmp_path, _with(small_config_text, '"ras"', "gamma_m = 1\nn_gamma = 5"))
    assert integer.runtime.gamma_m == 1.0 and isinstance(integer.runtime.gamma_m, float)


def test_ras_keys_are_accepted_in_as_mode(tmp_path, small_config_text):
    # n_gamma = 3 does not divide the small config's 20 path samples per Δ: only checked when flown in ras
    cfg = _load(tmp_path, _with(small_config_text, '"as"', "gamma_m = 0.4\nn_gamma = 3"))
    assert cfg.runtime.mode == "as" and cfg.runtime.gamma_m == 0.4
    assert controller_kwargs(cfg.runtime) == {}
    with pytest.raises(ConfigError) as e:
        check_ras(cfg, "ras")
    assert e.value.key == "runtime.ras.n_gamma" and "divisor" in str(e.value)
    check_ras(cfg)                                        # "as": nothing to check
    # gamma_m = "auto" without the observer: refused only when flown in ras
    off = _load(tmp_path, _with(small_config_text, None, 'gamma_m = "auto"\nn_gamma = 2\nobserve_current = false'))
    with pytest.raises(ConfigError) as e:
        check_ras(off, "ras")
    assert e.value.key == "runtime.ras.observe_current"


@pytest.mark.parametrize("mode, ras, key, needle", [
    ('"robust"', None, "runtime.mode", "'as', 'ras'"),
    ("1", None, "runtime.mode", "'as', 'ras'"),
    (None, "gamma_m = -0.1", "runtime.ras.gamma_m", ">= 0"),
    (None, 'gamma_m = "big"', "runtime.ras.gamma_m", "'auto'"),
    (None, "gamma_m = true", "runtime.ras.gamma_m", "'auto'"),
    (None, "gamma_m = nan", "runtime.ras.gamma_m", ">= 0"),
    (None, "gamma_m = inf", "runtime.ras.gamma_m", ">= 0"),
    (None, "gamma_m = [0.1]", "runtime.ras.gamma_m", ">= 0"),
    (None, "n_gamma = 0", "runtime.ras.n_gamma", "an integer >= 1 and <= 64"),
    (None, "n_gamma = 65", "runtime.ras.n_gamma", "an integer >= 1 and <= 64"),
    (None, "n_gamma = 2.0", "runtime.ras.n_gamma", "an integer"),
    (None, 'n_gamma = "2"', "runtime.ras.n_gamma", "an integer"),
    (None, "observe_current = 1", "runtime.ras.observe_current", "true or false"),
    (None, 'corrections = "replan"', "runtime.ras.corrections", "feasibility"),
    (None, "gama_m = 0.1", "runtime.ras.gama_m", "did you mean 'gamma_m'"),
    ('"ras"', "n_gamma = 3", "runtime.ras.n_gamma", "path-sample intervals per Δ"),
    ('"ras"', 'gamma_m = "auto"\nn_gamma = 2\nobserve_current = false', "runtime.ras.observe_current",
     "gamma_m = 'auto'"),
])
def test_bad_values_name_the_key(tmp_path, small_config_text, mode, ras, key, needle):
    with pytest.raises(ConfigError) as e:
        _load(tmp_path, _with(small_config_text, mode, ras))
    assert e.value.key == key, str(e.value)
    assert needle in str(e.value) and str(tmp_path / "v.toml") in str(e.value)


def test_ras_must_be_a_table(tmp_path, small_config_text):
    with pytest.raises(ConfigError) as e:
        _load(tmp_path, small_config_text.replace("[runtime]\n", "[runtime]\nras = 3\n", 1))
    assert e.value.key == "runtime.ras" and "a table" in str(e.value)


# ---------------------------------------------------------------- the kwargs helper
def test_controller_kwargs(tmp_path, small_config_text):
    cfg = _load(tmp_path, _with(small_config_text, '"ras"', "gamma_m = 0.25\nn_gamma = 2"))
    kw = controller_kwargs(cfg.runtime)
    assert kw == {"mode": "ras", "gamma_m": 0.25, "n_gamma": 2, "observe_current": True, "corrections": "redecide"}
    assert controller_kwargs(cfg.runtime, "as") == {}                 # --mode as on a ras config
    hash(tuple(sorted(kw.items())))                                   # the campaign worker's cache key
    auto = RuntimeConfig(2000.0, 256, (0.0, 0.2), gamma_m="auto", n_gamma=4)
    kw = controller_kwargs(auto, "ras")
    assert kw["gamma_m"] == "auto" and kw["n_gamma"] == 4
    hash(tuple(sorted(kw.items())))
    assert runtime_mode_dict(auto, "ras") == {"mode": "ras", "ras": {"gamma_m": "auto", "n_gamma": 4,
                                                                      "observe_current": True,
                                                                      "corrections": "redecide"}}
    with pytest.raises(ValueError, match="mode must be"):
        controller_kwargs(auto, "robust")


def test_as_kwargs_build_the_controller_as_before(small_tables, small_config):
    from asmpc.online import Controller
    ctl = Controller(small_tables, budget_us=1e7, **controller_kwargs(small_config.runtime))
    assert ctl.mode == "as" and ctl.replan_s == pytest.approx(small_tables.delta_s)


@needs_full_controller
def test_ras_kwargs_build_a_ras_controller(small_tables, tmp_path, small_config_text):
    from asmpc.online import Controller
    cfg = _load(tmp_path, _with(small_config_text, '"ras"', "gamma_m = 0.0\nn_gamma = 2"))
    ctl = Controller(small_tables, budget_us=1e7, **controller_kwargs(cfg.runtime))
    assert ctl.mode == "ras" and ctl.replan_s == pytest.approx(small_tables.delta_s / 2)


# ---------------------------------------------------------------- asmpc-run --mode
def test_help_lists_mode():
    r = _cli("--help")
    assert r.returncode == 0 and "--mode" in r.stdout and "ras" in r.stdout


def test_bad_mode_exits_2(small_build, cfg_file):
    r = _cli(cfg_file, "--scenario", MISSION, "--tables", small_build.path, "--mode", "robust")
    assert r.returncode == 2 and "--mode" in r.stderr and "Traceback" not in r.stderr


def test_mode_ras_checks_n_gamma_against_the_horizon(small_build, cfg_file):
    # the small config's default n_gamma = 3 does not divide its 20 path samples per Δ
    r = _cli(cfg_file, "--scenario", MISSION, "--tables", small_build.path, "--mode", "ras")
    assert r.returncode == 2, r.stderr
    assert "runtime.ras.n_gamma = 3" in r.stderr and "--mode ras" in r.stderr and "Traceback" not in r.stderr


@needs_full_controller
def test_mode_ras_refused_by_the_controller_names_the_key(small_build, tmp_path, small_config_text):
    # tables built without [cloud] margins = true cannot fly gamma_m > 0
    cfg = tmp_path / "v.toml"
    cfg.write_text(_with(small_config_text, None, "gamma_m = 0.1\nn_gamma = 2"))
    r = _cli(cfg, "--scenario", MISSION, "--tables", small_build.path, "--mode", "ras")
    assert r.returncode == 2, r.stderr
    assert "runtime.ras.gamma_m = 0.1 m" in r.stderr and "margins" in r.stderr and "Traceback" not in r.stderr


def test_run_json_reports_the_mode(small_build, cfg_file):
    r = _cli(cfg_file, "--scenario", MISSION, "--tables", small_build.path, "--json", "--budget-us", 1e7,
             "--mode", "as")
    assert r.returncode in (0, 1), r.stderr
    out = json.loads(r.stdout)
    assert out["mode"] == "as" and out["ras"] is None and out["tables"]["config_matches"] is True


@needs_full_controller
def test_run_json_in_ras_mode(small_build, tmp_path, small_config_text):
    cfg = tmp_path / "v.toml"
    cfg.write_text(_with(small_config_text, '"ras"', "gamma_m = 0.0\nn_gamma = 2"))
    r = _cli(cfg, "--scenario", MISSION, "--tables", small_build.path, "--json", "--budget-us", 1e7)
    assert r.returncode in (0, 1), r.stderr
    out = json.loads(r.stdout)
    assert out["mode"] == "ras" and out["ras"] == {"gamma_m": 0.0, "n_gamma": 2, "observe_current": True,
                                                   "corrections": "redecide"}
    assert out["tables"]["config_matches"] is True                  # the mode is not part of the tables


# ---------------------------------------------------------------- campaign statistics
def _record(i, reached, fe, cost, gamma=None, values=None, kind="k"):
    return {"index": i, "kind": kind, "reached": reached, "collisions": 0, "min_clearance_m": None,
            "sim_time_s": 10.0, "time_ratio": 1.0, "time_over_value": 1.0, "cost_ratio": 1.0,
            "realized_cost": cost, "final_position_error_m": fe, "step_us": [50.0], "overruns": 0,
            "statuses": {"ok": 1}, "margin_relaxed_steps": 0, "gamma_m": gamma, "gamma_m_values": values}


def test_summarize_final_error_realized_cost_and_gamma():
    from asmpc.campaign import summarize
    recs = [_record(0, True, 0.1, 10.0), _record(1, True, 0.2, 20.0), _record(2, False, 5.0, 99.0)]
    s = summarize(recs, 2000.0, 0)
    assert s["final_position_error_m"]["n"] == 3 and s["final_position_error_m"]["max"] == 5.0
    assert set(s["final_position_error_m"]) >= {"p50", "p95", "max"}
    assert s["realized_cost"]["n"] == 2 and s["realized_cost"]["p50"] == pytest.approx(15.0)
    assert s["realized_cost"]["max"] == 20.0                     # the unreached run's 99 is left out
    assert s["gamma_m"] is None
    # per-decision values: pooled over every decision
    recs = [_record(0, True, 0.1, 1.0, {"p50": 0.1, "p95": 0.1, "max": 0.1}, [0.1, 0.1]),
            _record(1, True, 0.1, 1.0, {"p50": 0.3, "p95": 0.3, "max": 0.3}, [0.3])]
    g = summarize(recs)["gamma_m"]
    assert g["over"] == "decisions" and g["n"] == 3 and g["max"] == pytest.approx(0.3)
    assert g["p50"] == pytest.approx(0.1)
    # only the runs' own summaries: combined over runs
    recs = [_record(0, True, 0.1, 1.0, {"p50": 0.1, "p95": 0.2, "max": 0.4}),
            _record(1, True, 0.1, 1.0, {"p50": 0.3, "p95": 0.3, "max": 0.5}), _record(2, True, 0.1, 1.0)]
    g = summarize(recs)["gamma_m"]
    assert g["over"] == "runs" and g["n"] == 2 and g["max"] == 0.5 and g["p50"] == pytest.approx(0.2)


def test_campaign_text_shows_the_new_lines():
    from asmpc.campaign import summarize
    from asmpc.cli import _campaign_text
    recs = [_record(0, True, 0.1, 10.0, {"p50": 0.1, "p95": 0.2, "max": 0.4}), _record(1, False, 3.0, 5.0)]
    s = {"campaign": "c", "wall_s": 1.0, "mode": "ras",
         "ras": {"gamma_m": "auto", "n_gamma": 3, "observe_current": True, "corrections": "redecide"},
         **summarize(recs, 2000.0, 0)}
    text = _campaign_text(s)
    assert "final position error m p50" in text and "realized cost p50 10.000" in text
    assert "mode ras: gamma_m auto, n_gamma 3" in text and "γ used m p50 0.100" in text


def test_result_dict_carries_the_new_fields(small_tables, small_config):
    from asmpc.campaign.runner import result_dict
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller
    from asmpc.sim import run_mission
    sc = load_scenario_config(MISSION, 3, segment_s=small_config.horizon.segment_s, n_controls=2)
    res = run_mission(Controller(small_tables, budget_us=1e7), small_config.model, small_config.cost, sc)
    rec = result_dict(0, "k", sc, res, None)
    assert rec["final_position_error_m"] == pytest.approx(res.final_position_error_m)
    assert rec["realized_cost"] == pytest.approx(res.realized_cost) and math.isfinite(rec["realized_cost"])
    assert rec["gamma_m"] is None and rec["gamma_m_values"] is None       # AS: no γ


def _tiny_campaign(tmp_path):
    p = tmp_path / "camp.toml"
    p.write_text('[mission]\nstart = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nposition_tolerance_m = 0.25\n'
                 'heading_tolerance_rad = 0.2\ntime_limit_s = 30.0\n\n[campaign]\nruns = 2\n\n'
                 '[[campaign.kind]]\nstart = { x = [-4.0, -3.0], y = [-1.0, 1.0], heading = [-0.3, 0.3] }\n')
    return p


def test_cli_campaign_json_reports_mode_and_statistics(small_build, cfg_file, tmp_path):
    r = _cli(cfg_file, "--scenario", _tiny_campaign(tmp_path), "--tables", small_build.path, "--workers", 1,
             "--json", "--quiet", "--budget-us", 1e7)
    assert r.returncode in (0, 1), r.stderr
    s = json.loads(r.stdout)
    assert s["mode"] == "as" and s["ras"] is None and s["gamma_m"] is None
    assert s["final_position_error_m"]["n"] == 2 and "p50" in s["realized_cost"]


@needs_full_controller
def test_campaign_workers_fly_the_mode(small_build, tmp_path, small_config_text):
    from asmpc.campaign import run_campaign
    cfg = tmp_path / "v.toml"
    cfg.write_text(_with(small_config_text, '"ras"', "gamma_m = 0.0\nn_gamma = 2"))
    kw = {"budget_us": 1e7, **controller_kwargs(load_vehicle_config(cfg).runtime)}
    recs = run_campaign(cfg, small_build.path, _tiny_campaign(tmp_path), seed=0, runs=2, workers=1,
                        progress=False, controller_kwargs=kw)
    assert [r["mode"] for r in recs] == ["ras", "ras"]
    from asmpc.campaign import summarize
    g = summarize(recs)["gamma_m"]
    assert g is not None and g["over"] == "decisions" and g["max"] == pytest.approx(0.0)
