"""asmpc-experiment: the Table 4.2/4.3 trends on a reduced run count, JSON shape, determinism,
bad input (exit 2, never a traceback) and the ``python -m asmpc experiment`` dispatch."""

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from asmpc.baselines.experiment import NOISE_LEVELS, table_cells, trends
from asmpc.experiment_cli import cli


@pytest.fixture(scope="module")
def cells():
    return (table_cells("table-4.2", runs=2, seed=0, workers=2)
            + table_cells("table-4.3", runs=2, seed=0, workers=2)[7:])


def test_table_trends_on_two_runs(cells):
    tr = trends(cells)
    assert tr["comms_on_beats_off_FM"]["holds"]
    assert tr["deterministic_cell_equal"]["holds"]
    assert tr["predictor_beats_no_predictor_TM"]["holds"] and tr["predictor_beats_no_predictor_C"]["holds"]
    for s in ("comms_off", "comms_on", "delay_predictor"):
        assert tr[f"mean_hurts_more_than_variance_{s}_TM"]["holds"]
    # comms_on_beats_off_TM does not hold for this model (docs/formations.md reports it); it is
    # a target of issue 13, not a property to pin either way
    det = [c for c in cells if (c["noise_mean"], c["noise_var"]) == (0.0, 0.0)]
    assert det[3]["situation"] == "delay_no_predictor" and det[3]["TM"] > 2 * det[0]["TM"]


def test_json_shape_and_determinism():
    r = CliRunner()
    a = r.invoke(cli, ["table-4.3", "--json", "--runs", "1", "--seed", "3"])
    b = r.invoke(cli, ["table-4.3", "--json", "--runs", "1", "--seed", "3", "--workers", "2"])
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    ja, jb = json.loads(a.output), json.loads(b.output)
    assert ja["cells"] == jb["cells"]
    assert len(ja["cells"]) == 2 * len(NOISE_LEVELS)
    for c in ja["cells"]:
        assert {"situation", "noise_mean", "noise_var", "TM", "FM", "CM", "C"} <= set(c)
    assert {c["situation"] for c in ja["cells"]} == {"delay_predictor", "delay_no_predictor"}


def test_text_table_has_thesis_numbers_beside_ours():
    res = CliRunner().invoke(cli, ["table-4.3", "--runs", "1"])
    assert res.exit_code == 0
    assert "(1.32)" in res.output and "(208.25)" in res.output and "trends:" in res.output


def _scenario(tmp_path, text):
    p = tmp_path / "sc.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("args,needle", [
    (["table-4.2", "--runs", "0"], "--runs"),
    (["table-4.2", "--workers", "0"], "--workers"),
    (["table-4.2", "--seed", "-1"], "--seed"),
    (["table-4.2", "--formulation", "dense"], "--formulation"),
    (["table-4.9"], "table-4.9"),
])
def test_bad_options_exit_2(args, needle):
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2 and needle in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("toml,needle", [
    ('vehicles = [{id = "a", slot = [0, 1]}, {id = "b", slot = [0, -1]}, {id = "c", slot = [1, 0]}]\n'
     'edges = [["a", "b"]]\n', "not connected"),
    ('vehicles = [{id = "a", slot = [0, 1]}, {id = "a", slot = [0, -1]}]\nedges = [["a", "a"]]\n', "duplicate vehicle id"),
    ('vehicles = [{id = "a", slot = [0, 0.5]}, {id = "b", slot = [0, 0.5]}]\nedges = [["a", "b"]]\n', "overlap"),
    ('vehicles = [{id = "a", slot = [0, 1]}\n', "not valid TOML"),
])
def test_bad_scenarios_exit_2(tmp_path, toml, needle):
    res = CliRunner().invoke(cli, ["table-4.2", "--runs", "1", "--scenario", _scenario(tmp_path, toml)])
    assert res.exit_code == 2, res.output
    assert "--scenario" in res.output and needle in res.output and "Traceback" not in res.output


def test_missing_scenario_file_exit_2(tmp_path):
    res = CliRunner().invoke(cli, ["table-4.2", "--scenario", str(tmp_path / "nope.toml")])
    assert res.exit_code == 2 and "cannot read" in res.output


def test_python_m_asmpc_experiment_dispatches():
    out = subprocess.run([sys.executable, "-m", "asmpc", "experiment", "table-4.2", "--help"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "--runs" in out.stdout and "--workers" in out.stdout


def _exp(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "asmpc", "experiment", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("args, option", [
    (["formation-compare", "--lead-s", "inf"], "--lead-s"),
    (["formation-compare", "--track-weight", "nan"], "--track-weight"),
    (["formation-compare", "--formation-weight", "nan"], "--formation-weight"),
    (["formation-compare", "--loss", "nan"], "--loss"),
    (["formation-compare", "--noise-var", "nan"], "--noise-var"),
    (["formation-compare", "--extra-delay-s", "nan"], "--extra-delay-s"),
    (["formation-passage", "--delay-s", "nan"], "--delay-s"),
    (["formation-passage", "--sensor-std", "inf"], "--sensor-std"),
])
def test_formation_commands_refuse_nan_and_inf(args, option):
    """click's FloatRange lets NaN through: the commands refuse it (exit 2, the option named)."""
    r = _exp(*args, "--runs", "1")
    assert r.returncode == 2 and option in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("text, said", [
    ("duration_s = 1e9\n", "clock samples"),
    ('vehicles = "abc"\n', "vehicles: must be a list"),
    ('[[vehicles]]\nid = "a"\nslot = [0.0]\n', "vehicles[0]"),
    ("[[obstacles]]\nx = 1.0\ny = 0.0\nhalf_side_m = [1.0]\n", "obstacles[0].half_side_m"),
    ("[[obstacles]]\nx = 1.0\ny = 0.0\ncenter = 2.0\n", "obstacles[0].center: unknown key"),
])
def test_formation_compare_scenario_shapes_are_named(small_build, tmp_path, text, said):
    f = tmp_path / "s.toml"
    f.write_text(text)
    r = _exp("formation-compare", "--scenario", str(f), "--runs", "1", "--tables", str(small_build.path))
    assert r.returncode == 2 and said in r.stderr and "--scenario" in r.stderr and "Traceback" not in r.stderr, \
        r.stderr


def test_passage_errors_name_the_option_once_and_version_answers(small_build):
    r = _exp("formation-passage", "--vehicle-radius", "5", "--tables", str(small_build.path))
    assert r.returncode == 2 and "--vehicle-radius" in r.stderr and "gap_width_m:" not in r.stderr, r.stderr
    r = _exp("--version")
    assert r.returncode == 0 and "asmpc-experiment" in r.stdout
