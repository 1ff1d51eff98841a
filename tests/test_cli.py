"""The command-line tools end to end on the small tables."""

import csv
import json
import subprocess
import sys

import pytest

from tests.conftest import EXAMPLES

RUN_KEYS = {"reached", "final_position_error_m", "final_heading_error_rad", "steps", "sim_time_s",
            "realized_cost", "predicted_cost", "collisions", "step_us", "budget_us", "overruns", "tables"}


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "asmpc.cli", *map(str, args)], capture_output=True, text=True,
                          env=env)


@pytest.fixture(scope="module")
def small_cfg_file(tmp_path_factory, small_config_text):
    p = tmp_path_factory.mktemp("cli") / "small.toml"
    p.write_text(small_config_text)
    return p


def test_run_json_log_and_plot(small_build, small_cfg_file, tmp_path):
    log, png = tmp_path / "run.csv", tmp_path / "run.png"
    r = cli("run", small_cfg_file, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--tables", small_build.path,
            "--json", "--log", log, "--plot", png)
    assert r.returncode in (0, 1), r.stderr
    out = json.loads(r.stdout)
    assert RUN_KEYS <= set(out)
    assert set(out["step_us"]) >= {"p50", "p99", "max"}
    assert out["tables"]["sha256"] and out["tables"]["config_matches"] is True
    assert r.returncode == (0 if out["reached"] else 1)
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    assert {"t", "x", "y", "theta", "turn_rate", "speed"} <= set(rows[0])
    assert float(rows[-1]["t"]) == pytest.approx(out["sim_time_s"], abs=1e-4)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inspect_json_reports_build_seconds(small_build):
    r = cli("inspect", "--json", small_build.path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["build"]["seconds"] > 0 and s["schema_version"] == 2
    assert s["cloud"]["hausdorff_estimate"] <= s["cloud"]["hausdorff_bound"]
    text = cli("inspect", small_build.path).stdout
    assert "Hausdorff" in text and "sweeps" in text


def test_run_without_tables_builds_into_the_cache_and_reuses_it(small_cfg_file, tmp_path):
    import os
    env = dict(os.environ, ASMPC_CACHE_DIR=str(tmp_path / "cache"))
    a = cli("run", small_cfg_file, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--json", env=env)
    assert a.returncode in (0, 1), a.stderr
    assert "building tables" in a.stderr
    cached = list((tmp_path / "cache").glob("*.h5"))
    assert len(cached) == 1
    b = cli("run", small_cfg_file, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--json", env=env)
    assert "building tables" not in b.stderr
    assert json.loads(b.stdout)["tables"]["sha256"] == json.loads(a.stdout)["tables"]["sha256"]


def test_help_explains_every_option():
    for cmd in ("build", "run", "inspect"):
        r = cli(cmd, "--help")
        assert r.returncode == 0
    r = cli("run", "--help")
    for opt in ("--scenario", "--tables", "--json", "--plot", "--log", "--table", "--budget-us"):
        assert opt in r.stdout


def test_bad_options_exit_2(small_build, small_cfg_file):
    assert cli("run", small_cfg_file, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--tables", small_build.path,
               "--budget-us", "-5").returncode == 2
    assert cli("run", small_cfg_file).returncode == 2                     # --scenario missing
    assert cli("build", small_cfg_file, "-o", "/tmp/x.h5", "--devices", "64").returncode == 2


def test_unwritable_outputs_and_a_start_outside_the_table_exit_2(small_build, small_cfg_file, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli("build", small_cfg_file, "-o", blocker / "sub" / "t.h5", "--quiet")
    assert r.returncode == 2 and "cannot write" in r.stderr
    r = cli("run", small_cfg_file, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--tables", small_build.path,
            "--log", blocker / "x.csv")
    assert r.returncode == 2 and "cannot write" in r.stderr
    # a start 100 m from the target, far outside the ±12 m grid: flown towards a carrot on the
    # straight leg (the simulation engine's rule for targets beyond Controller.position_range_m)
    far = tmp_path / "far.toml"
    far.write_text((EXAMPLES / "thesis_5_6_2.toml").read_text().replace("start = [0.0, 0.0, 0.0]", "start = [-90.0, 0.0, 0.0]")
                   .replace("time_limit_s = 60.0", "time_limit_s = 300.0"))
    r = cli("run", small_cfg_file, "--scenario", far, "--tables", small_build.path, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["reached"] and out["carrot_steps"] > 0 and out["statuses"].get("out_of_table", 0) == 0
