"""asmpc-identify plan (issue 12 item 2): the square-wave schedule (T_f = factor x tau, levels LO/HI),
the section C.4 GoTo patterns as missions asmpc-run reads, and every refusal an exit 2 naming the option."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from asmpc.cli import identify_main, plan_main
from asmpc.config import load_scenario_config, load_vehicle_config
from asmpc.ident import synthetic
from asmpc.ident.plan import (PlanError, check_range, excitation_plan, mission_toml, pattern_legs,
                              pattern_waypoints)

ROOT = Path(__file__).resolve().parents[1]
LAUV = ROOT / "examples" / "lauv.toml"
REMUS = ROOT / "examples" / "remus100.toml"


def run(*args):
    r = CliRunner().invoke(plan_main, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    assert "Traceback" not in r.output
    return r.exit_code, r.output


def read_plan(path):
    rows = Path(path).read_text().splitlines()
    return rows[0], np.array([[float(x) for x in r.split(",")] for r in rows[1:]])


def test_square_wave_toggles_every_factor_tau_between_the_levels():
    p = excitation_plan("surge", 10.0, 1.75, 3.5)
    assert p.toggle_factor == 2.0 and p.toggle_s == 20.0 and p.duration_s == 400.0 and p.holds == 20
    assert np.allclose(np.diff(p.times), 20.0) and p.times[0] == 0.0
    assert p.levels[0] == 3.5 and set(p.levels.tolist()) == {1.75, 3.5}
    assert np.all(p.levels[1:] != p.levels[:-1])                  # a toggle at every switch
    q = excitation_plan("yaw", 45.45, -0.05, 0.05, toggle_factor=1.5, duration_s=1000.0)
    assert q.toggle_s == pytest.approx(68.2) and q.column == "delta_r" and q.actuator == "rudder"
    assert np.all(q.times < 1000.0) and len(q.times) == math.ceil(1000.0 / 68.2)
    assert excitation_plan("pitch", 3.0, -0.1, 0.1).column == "delta_s"


def test_a_synthetic_log_under_the_plan_applies_it_and_identifies(tmp_path):
    # the default surge parameters (not Table C.3's): tau ~ 10.5 s at the mid propeller
    plan = excitation_plan("surge", 10.5, 1.75, 3.5)
    log = synthetic.surge_log(plan.duration_s, n_range=(plan.lo, plan.hi), tf_s=(plan.toggle_s,) * 2, seed=4)
    assert np.array_equal(synthetic.hold(plan.schedule, log.t), log.truth["n"])
    from asmpc.ident.identify import Options, identify
    from asmpc.ident.log import read_log
    from asmpc.ident.regressors import mode_spec
    spec = mode_spec("surge", "thesis")
    res = identify(read_log(log.write_csv(tmp_path / "s.csv"), list(spec.columns)), spec, Options())
    for k, v in log.parameters.items():
        assert abs(res.parameters[k] / v - 1) < 0.05, (k, res.parameters[k], v)
    assert res.J < 0.1


def test_cli_writes_the_csv_and_the_missions(tmp_path):
    csv, mis = tmp_path / "p.csv", tmp_path / "m.toml"
    code, text = run("--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "-o", csv, "--mission", mis,
                     "--config", LAUV)
    assert code == 0, text
    assert "T_f = 20 s" in text and f"wrote {csv}" in text
    header, rows = read_plan(csv)
    assert header == "t,n" and rows[0].tolist() == [0.0, 3.5] and rows[-1][0] == 400.0
    assert np.allclose(np.diff(rows[:-1, 0]), 20.0) and set(rows[:, 1]) == {1.75, 3.5}
    cfg = load_vehicle_config(LAUV)
    sc = load_scenario_config(mis, len(cfg.model.state_names), segment_s=cfg.horizon.segment_s, n_controls=2)
    xs = [w.x for w in sc.waypoints]
    assert [w.y for w in sc.waypoints] == [0.0] * 10
    assert np.diff([0.0] + xs).tolist() == [10, 10, 8, 8, 7, 7, 6, 6, 5, 5]
    assert sc.start[3] == pytest.approx(cfg.model.steady_speed(2.625), abs=1e-4)
    assert {w.tolerance_m for w in sc.waypoints} == {2.5}          # the tables' target set, half the 5 m legs
    # yaw: 90-degree turns, legs 15, 10, 7, 5, 4, 3 m four times each; remus100 starts with 6 states
    code, text = run("--mode", "yaw", "--tau-s", "20", "--range", "-0.1", "0.1", "-o", csv, "--mission", mis,
                     "--config", REMUS)
    assert code == 0, text
    rcfg = load_vehicle_config(REMUS)
    sc = load_scenario_config(mis, 6, segment_s=rcfg.horizon.segment_s, n_controls=2)
    pts = np.array([[0.0, 0.0]] + [[w.x, w.y] for w in sc.waypoints])
    d = np.diff(pts, axis=0)
    assert np.hypot(*d.T).round(9).tolist() == [L for L in (15, 10, 7, 5, 4, 3) for _ in range(4)]
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    assert np.all(np.abs((d[:-1] * d[1:]).sum(axis=1)) < 1e-9)     # every turn 90 degrees
    assert np.all(np.sign(cross[[0, 1, 2]]) > 0) and np.all(np.sign(cross[[4, 5, 6]]) < 0)   # left, then right
    assert np.abs(pts).max() <= 15.0 and len(sc.start) == 6
    assert {w.tolerance_m for w in sc.waypoints} == {1.5}          # half the 3 m legs (remus100's target: 2.5 m)


def test_patterns_repeat_and_turn_one_way():
    legs, turns = pattern_legs("yaw", 2, "left")
    assert len(legs) == 48 and set(turns) == {math.pi / 2}
    wps = pattern_waypoints("surge", 3)
    assert len(wps) == 30 and wps[-1] == (3 * 72.0, 0.0)
    with pytest.raises(PlanError, match="--mission"):
        pattern_legs("pitch")


def test_stdout_and_json(tmp_path):
    code, text = run("--mode", "heave", "--tau-s", "4", "--range", "-0.15", "0.15")
    assert code == 0 and text.startswith("t,delta_s\n0,0.15\n8,-0.15\n")
    code, text = run("--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "-o", tmp_path / "p.csv",
                     "--json", "--toggle-factor", "1.5", "--duration-s", "600")
    assert code == 0, text
    d = json.loads(text)
    assert d["toggle_s"] == 15.0 and d["holds"] == 40 and d["range"] == [1.75, 3.5] and d["start_level"] == 3.5


def test_a_factor_outside_the_thesis_range_is_a_warning(tmp_path):
    code, text = run("--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "-o", tmp_path / "p.csv",
                     "--toggle-factor", "3")
    assert code == 0 and "warning: --toggle-factor 3: outside the thesis's T_f = 1.5-2 tau" in text


@pytest.mark.parametrize("args,pattern", [
    (["--mode", "surge", "--tau-s", "0", "--range", "1.75", "3.5"], r"--tau-s 0\.0: expected the mode's time constant"),
    (["--mode", "surge", "--tau-s", "-3", "--range", "1.75", "3.5"], r"--tau-s -3\.0: expected"),
    (["--mode", "surge", "--tau-s", "nan", "--range", "1.75", "3.5"], r"--tau-s nan: expected"),
    (["--mode", "surge", "--tau-s", "abc", "--range", "1.75", "3.5"], r"Invalid value for '--tau-s'"),
    (["--mode", "surge", "--tau-s", "10", "--range", "3.5", "1.75"], r"--range 3\.5 1\.75: expected LO < HI"),
    (["--mode", "surge", "--tau-s", "10", "--range", "2", "2"], r"--range 2 2: expected LO < HI"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "inf"], r"--range 1\.75 inf: expected two finite"),
    (["--mode", "yaw", "--tau-s", "45", "--range", "-15", "15"], r"--range -15 15: expected the rudder angle in rad"),
    (["--mode", "roll", "--tau-s", "10", "--range", "1", "2"], r"Invalid value for '--mode'"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "--toggle-factor", "0"], r"--toggle-factor 0\.0"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "--duration-s", "60"],
     r"--duration-s 60\.0: expected at least 4 toggle periods \(4 x T_f = 80 s\)"),
    (["--mode", "surge", "--tau-s", "0.01", "--range", "1.75", "3.5"],
     r"--tau-s 0\.01: T_f = 2 x τ = 0\.02 s is below"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1", "3.5", "--config", LAUV],
     r"--range 1 3\.5: outside the propeller limits \[1\.75, 3\.5\] V of model 'lauv' in .*lauv\.toml"),
    (["--mode", "yaw", "--tau-s", "45", "--range", "-0.5", "0.1", "--config", LAUV],
     r"--range -0\.5 0\.1: outside the rudder limits \[-0\.4363, 0\.4363\] rad"),
    (["--mode", "pitch", "--tau-s", "5", "--range", "-0.1", "0.1", "--config", LAUV],
     r"--config .*lauv\.toml: model 'lauv' has no stern planes control for --mode pitch \(its controls: propeller"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "--config", "nope.toml"],
     r"nope\.toml: .*expected a readable file.*\(--config\)"),
    (["--mode", "heave", "--tau-s", "5", "--range", "-0.1", "0.1", "--mission", "m.toml"],
     r"--mission m\.toml: thesis section C\.4 gives GoTo patterns for surge and yaw only"),
    (["--mode", "yaw", "--tau-s", "45", "--range", "-0.1", "0.1", "--mission", "m.toml", "--tolerance-m", "2"],
     r"--tolerance-m 2\.0: expected a positive number up to half the shortest leg \(1\.5 m\)"),
    (["--mode", "yaw", "--tau-s", "45", "--range", "-0.1", "0.1", "--mission", "m.toml", "--repeats", "0"],
     r"--repeats 0: expected an integer in 1\.\.100"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "--json"], r"--json: needs -o"),
    (["--mode", "yaw", "--tau-s", "45", "--range", "-0.1", "0.1", "--repeats", "2"],
     r"--repeats 2: applies to the waypoint pattern, give --mission"),
    (["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "--mission", "m.toml", "--turn", "left"],
     r"--turn left: applies to --mode yaw only"),
])
def test_bad_input_exits_2_naming_the_option(tmp_path, monkeypatch, args, pattern):
    monkeypatch.chdir(tmp_path)
    code, text = run(*args)
    assert code == 2, text
    assert __import__("re").search(pattern, text), text
    assert not list(tmp_path.iterdir())                      # nothing written


def test_unwritable_outputs_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    base = ["--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5"]
    code, text = run(*base, "-o", blocker / "p.csv")
    assert code == 2 and f"cannot write {blocker / 'p.csv'}" in text and "(-o)" in text
    code, text = run(*base, "-o", tmp_path / "p.csv", "--mission", blocker / "m.toml")
    assert code == 2 and "(--mission)" in text and not (tmp_path / "p.csv").exists()
    code, text = run(*base, "-o", tmp_path / "p.csv", "--mission", tmp_path / "p.csv")
    assert code == 2 and "-o and --mission name the same file" in text
    code, text = run(*base, "-o", tmp_path)
    assert code == 2 and "is a directory" in text
    code, text = run(*base, "-o", LAUV, "--config", LAUV)
    assert code == 2 and "is the same file as the config" in text


def test_check_range_api():
    m = load_vehicle_config(LAUV).model
    check_range("surge", 1.75, 3.5, m)
    with pytest.raises(PlanError) as e:
        check_range("surge", 1.75, 3.6, m)
    assert e.value.option == "--range"
    assert "plan" in mission_toml(excitation_plan("yaw", 45, -0.05, 0.05))     # default LAUV start: 5 states


def test_identify_help_names_the_plan_subcommand_and_entry_dispatches(tmp_path, monkeypatch, capsys):
    r = CliRunner().invoke(identify_main, ["--help"])
    assert r.exit_code == 0 and "asmpc-identify plan --mode MODE --tau-s TAU --range LO HI" in r.output
    from asmpc import _entry
    monkeypatch.setattr(sys, "argv", ["asmpc-identify", "plan", "--mode", "yaw", "--tau-s", "45", "--range", "-0.05",
                                      "0.05", "-o", str(tmp_path / "y.csv")])
    with pytest.raises(SystemExit) as e:
        _entry.identify()
    assert e.value.code in (0, None) and "yaw plan: rudder (delta_r)" in capsys.readouterr().out
    assert read_plan(tmp_path / "y.csv")[0] == "t,delta_r"


def test_installed_entry_point(tmp_path):
    exe = Path(sys.executable).with_name("asmpc-identify")
    if not exe.exists():
        pytest.skip("asmpc-identify not installed in this environment (pip install -e .)")
    ok = subprocess.run([exe, "plan", "--mode", "surge", "--tau-s", "10", "--range", "1.75", "3.5", "-o",
                         tmp_path / "p.csv"], capture_output=True, text=True)
    assert ok.returncode == 0 and (tmp_path / "p.csv").exists(), ok.stderr
    h = subprocess.run([exe, "plan", "--help"], capture_output=True, text=True)
    assert h.returncode == 0 and "Usage: asmpc-identify plan" in h.stdout
    r = subprocess.run([exe, "plan", "--mode", "surge", "--tau-s", "-1", "--range", "1.75", "3.5"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: --tau-s -1.0") and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("mode,tau,lo,hi", [("surge", 10, 1.75, 3.5), ("yaw", 45.45, -0.05, 0.05)])
def test_asmpc_run_flies_the_missions(tmp_path, mode, tau, lo, hi):
    tables = ROOT / "build" / "lauv.h5"
    if not tables.exists():
        pytest.skip("build/lauv.h5 not built (asmpc-build examples/lauv.toml -o build/lauv.h5)")
    mis = tmp_path / "m.toml"
    assert run("--mode", mode, "--tau-s", tau, "--range", lo, hi, "--mission", mis, "-o", tmp_path / "p.csv",
               "--config", LAUV)[0] == 0
    r = subprocess.run([sys.executable, "-m", "asmpc", "run", LAUV, "--scenario", mis, "--tables", tables, "--json"],
                       capture_output=True, text=True)
    d = json.loads(r.stdout)
    assert r.returncode == 0 and d["reached"] and d["waypoints_reached"] == d["n_waypoints"], r.stderr


def test_absurd_durations_are_refused_not_written():
    """A stranger's trial: --duration-s 1e12 never returned (memory grew to 6 GB)."""
    for args in (("--duration-s", "1e12"), ("--duration-s", "1e300"), ("--tau-s", "1e300")):
        base = {"--tau-s": "10", "--duration-s": None}
        base[args[0]] = args[1]
        opts = [x for k, v in base.items() if v is not None for x in (k, v)]
        code, out = run("--mode", "surge", "--range", "1.75", "3.5", *opts)
        assert code == 2 and args[0] in out, out
