"""Bad input never gives a traceback: every case of issue 8 ("CLI and configs") exits 2 with
a message naming the file and the key, or runs correctly where it is valid; plus a seeded
config fuzz through the CLI's config loading path."""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
import tomllib

import pytest

from asmpc.config import ConfigError, check_work, load_scenario_config, load_vehicle_config
from tests.conftest import EXAMPLES, edit_toml

MISSION = EXAMPLES / "thesis_5_6_2.toml"


def cli(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "asmpc.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def refused(text, source="v.toml"):
    with pytest.raises(ConfigError) as e:
        load_vehicle_config(source, text=text)
    return str(e.value)


def assert_clean(msg: str):
    """No Python internals in a message meant for a user."""
    for bad in ("Traceback", "__init__", "not supported between", "unexpected keyword", "object has no",
                "NoneType", "Error:"):
        assert bad not in msg, msg


# --- the vehicle-config cases of the issue, in process: file + dotted key + value + expectation ---------

def _bounds(t, lo, hi):
    return (t.replace("lower = [-12.0, -12.0,", f"lower = [{lo}, {lo},")
             .replace("upper = [12.0, 12.0,", f"upper = [{hi}, {hi},"))


CASES = [
    # (id, edit of the default config, key in the message, words of the expectation)
    ("max_speed_inf", lambda t: edit_toml(t, max_speed_mps="inf"), "model.parameters.max_speed_mps = inf",
     "<= 50 m/s"),
    ("turn_rate_1e300", lambda t: edit_toml(t, max_turn_rate_radps="1e300"),
     "model.parameters.max_turn_rate_radps = 1e+300", "<= 10 rad/s"),
    ("delta_1e300", lambda t: edit_toml(t, delta_s="1e300"), "horizon.delta_s = 1e+300", "<= 1000 s"),
    ("step_1e-300", lambda t: edit_toml(t, integration_step_s="1e-300"), "horizon.integration_step_s = 1e-300",
     ">= 0.0001"),
    ("step_longer_than_segment", lambda t: edit_toml(t, integration_step_s="1.0"),
     "horizon.integration_step_s = 1.0", "<= one segment"),
    ("dt_4e5", lambda t: edit_toml(t, dt_s="4e5"), "value.dt_s = 400000.0", "<= 1000 s"),
    ("dt_50", lambda t: edit_toml(t, dt_s="50"), "value.dt_s = 50", "stays inside the grid"),
    ("levels_1000", lambda t: edit_toml(t, levels="[1000, 1000]"), "controls.levels = [1000, 1000]",
     "at most 1024 controls"),
    ("levels_1_1", lambda t: edit_toml(t, levels="[1, 1]"), "controls.levels = [1, 1]", ">= 2 values"),
    ("substeps_1e9", lambda t: edit_toml(t, substeps="1000000000"), "value.substeps = 1000000000", "<= 1000"),
    ("bounds_1e300", lambda t: _bounds(t, "-1e300", "1e300"), "value.lower = [-1e+300", "within the model's range"),
    ("max_iterations_3", lambda t: edit_toml(t, max_iterations="3"), "value.max_iterations = 3", ">= 30"),
    ("no_target_node", lambda t: edit_toml(t, points="[80, 80, 48]", position_tolerance_m="0.1"),
     "value.points = [80, 80, 48]", "a node inside the target set"),
    ("memory", lambda t: edit_toml(t, points="[401, 401, 64]").replace("tolerance = 1e-6", "tolerance = 1e-6\nmax_memory_gb = 0.1"), "value.points",
     "fits the memory allowed"),
    ("sequences", lambda t: edit_toml(t, levels="[9, 9]", segments="4"), "controls.levels = [9, 9]",
     "fewer sequences"),
    ("param_wrong_name", lambda t: t.replace("max_speed_mps = 1.0", "max_speed = 1.0"),
     "model.parameters.max_speed = 1.0", "did you mean 'max_speed_mps'"),
    ("param_string", lambda t: t.replace("max_speed_mps = 1.0", 'max_speed_mps = "fast"'),
     "model.parameters.max_speed_mps = 'fast'", "a number"),
    ("min_above_max", lambda t: t.replace("min_speed_mps = 0.2", "min_speed_mps = 2.0"), "model.parameters",
     "min_speed_mps = 2.0: expected <= max_speed_mps"),
    ("misspelt_required", lambda t: t.replace("segments = 3", "segmnets = 3"), "horizon.segmnets = 3",
     "did you mean 'segments'? horizon.segments is required"),
    ("misspelt_optional", lambda t: t.replace("substeps = 4", "substep = 4"), "value.substep = 4",
     "did you mean 'substeps'"),
    ("double_integrator", lambda t: edit_toml(t, name='"double_integrator"'), "model.name = 'double_integrator'",
     "the runtime can fly"),
    ("single_integrator", lambda t: edit_toml(t, name='"single_integrator"'), "model.name = 'single_integrator'",
     "the runtime can fly"),
    ("zero_cost", lambda t: edit_toml(t, time="0.0", control="[0.0, 0.0]"), "cost.time = 0.0", "a running cost > 0"),
    ("reference_coarser", lambda t: edit_toml(t, reference_levels="[3, 3]"), "cloud.reference_levels = [3, 3]",
     "at least controls.levels"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_vehicle_config_names_file_key_value_and_expectation(default_config_text, case):
    _, edit, key, expect = case
    msg = refused(edit(default_config_text))
    assert msg.startswith("v.toml: "), msg
    assert key in msg, msg
    assert expect in msg, msg
    assert_clean(msg)


def test_valid_edge_cases_are_accepted(default_config_text):
    """What stays valid: a fixed control axis with 1 level, a tolerance finer than the grid with
    the origin on a node, a comment edit (same canonical hash), 2 vs 2.0."""
    fixed = default_config_text.replace("min_speed_mps = 0.2", "min_speed_mps = 1.0") \
        .replace("levels = [5, 3]", "levels = [5, 1]").replace("reference_levels = [9, 5]", "reference_levels = [9, 1]") \
        .replace("fallback_control = [0.0, 0.2]", "fallback_control = [0.0, 1.0]")
    assert load_vehicle_config("v.toml", text=fixed).control_set().shape == (5, 2)
    a = load_vehicle_config("v.toml", text=default_config_text)
    b = load_vehicle_config("w.toml", text=default_config_text.replace("# Vehicle config", "# edited comment")
                            .replace("delta_s = 2.0", "delta_s = 2"))
    assert a.sha256 != b.sha256 and a.canonical_sha256 == b.canonical_sha256
    c = load_vehicle_config("v.toml", text=edit_toml(default_config_text, time="2.0"))
    assert c.canonical_sha256 != a.canonical_sha256


def test_work_estimate_agrees_with_the_compiler(default_config_text):
    """config's JAX-free memory estimate is the compiler's own formula."""
    from asmpc.offline.value import estimate_bytes, problem_from_config
    for text in (default_config_text, edit_toml(default_config_text, points="[41, 41, 32]", dtype='"float32"')):
        cfg = load_vehicle_config("v.toml", text=text)
        w = check_work(cfg)
        assert w.dp_bytes == estimate_bytes(problem_from_config(cfg))
    # the general path (state cost on a model without SE(2) invariance is refused, so compare
    # on a periodic-free unicycle grid where the shift path still applies)
    assert w.controls == 15 and w.sequences == 15 ** 3


def test_bad_scenarios(default_config):
    text = MISSION.read_text()
    seg = default_config.horizon.segment_s
    with pytest.raises(ConfigError, match=r"s\.toml: mission\.time_limit_s = 1000000000000\.0: expected .*<= 100000 s"):
        load_scenario_config("s.toml", text=text.replace("time_limit_s = 60.0", "time_limit_s = 1e12"))
    with pytest.raises(ConfigError, match=r"s\.toml: mission\.sim_dt_s = 1\.0: expected a plant step <= one "
                                          r"control segment"):
        load_scenario_config("s.toml", text=text.replace("sim_dt_s = 0.01", "sim_dt_s = 1.0"), segment_s=seg)
    with pytest.raises(ConfigError, match=r"mission\.strat = .*did you mean 'start'"):
        load_scenario_config("s.toml", text=text.replace("start = ", "strat = "))
    # a missing start is missing, not a misspelt target (a valid key not read yet)
    no_start = "\n".join(line for line in text.splitlines() if not line.startswith("start = "))
    with pytest.raises(ConfigError, match=r"mission\.start = <missing>: expected a value \(required\)"):
        load_scenario_config("s.toml", text=no_start)
    with pytest.raises(ConfigError, match=r"mission\.start = \[1e\+300"):
        load_scenario_config("s.toml", text=text.replace("start = [0.0, 0.0, 0.0]", "start = [1e300, 0.0, 0.0]"))
    # a [campaign] table belongs to asmpc.campaign: accepted here
    assert load_scenario_config("s.toml", text=text + "\n[campaign]\nruns = 3\n").start == (0.0, 0.0, 0.0)


# --- through the CLI (subprocesses): exit 2, file + key in the message, no traceback -----------------

def _cfg_file(tmp_path, text, name="v.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_binary_config_exits_2(tmp_path):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe garbage \xc3\x28")
    for args in (["build", p, "-o", tmp_path / "x.h5"], ["run", p, "--scenario", MISSION]):
        r = cli(*args)
        assert r.returncode == 2, r.stderr
        assert str(p) in r.stderr and "UTF-8" in r.stderr and "Traceback" not in r.stderr
    r = cli("run", EXAMPLES / "unicycle.toml", "--scenario", p)
    assert r.returncode == 2 and str(p) in r.stderr and "Traceback" not in r.stderr


def test_config_that_is_a_fifo_or_a_device_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "cfg.toml"
    os.mkfifo(fifo)
    for p in (fifo, "/dev/zero", tmp_path):
        with pytest.raises(ConfigError, match="expected a (regular file|config file)") as e:
            load_vehicle_config(p)
        assert str(p) in str(e.value)


@pytest.mark.parametrize("case", [c for c in CASES if c[0] in ("max_speed_inf", "dt_4e5", "levels_1000",
                                                             "substeps_1e9", "bounds_1e300", "double_integrator",
                                                             "param_wrong_name")], ids=lambda c: c[0])
def test_cli_refuses_before_any_work(default_config_text, tmp_path, case):
    _, edit, key, expect = case
    cfg = _cfg_file(tmp_path, edit(default_config_text))
    t0 = time.perf_counter()
    r = cli("build", cfg, "-o", tmp_path / "x.h5")
    assert r.returncode == 2, r.stderr
    assert f"{cfg}: {key}" in r.stderr and expect in r.stderr and "Traceback" not in r.stderr
    assert "cloud:" not in r.stderr and not (tmp_path / "x.h5").exists()
    assert time.perf_counter() - t0 < 30


def test_output_equal_to_an_input_is_refused(small_cfg_file, tmp_path):
    before = small_cfg_file.read_text()
    r = cli("build", small_cfg_file, "-o", small_cfg_file, "--quiet")
    assert r.returncode == 2 and "same file as the config" in r.stderr
    assert small_cfg_file.read_text() == before
    r = cli("run", small_cfg_file, "--scenario", MISSION, "--log", MISSION)
    assert r.returncode == 2 and "same file as the scenario" in r.stderr


def test_unwritable_output_is_refused_before_the_cloud(small_cfg_file, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli("build", small_cfg_file, "-o", blocker / "t.h5")          # not --quiet: the log would show work
    assert r.returncode == 2 and "cannot write" in r.stderr and "cloud:" not in r.stderr


@pytest.fixture(scope="module")
def small_cfg_file(tmp_path_factory, small_config_text):
    p = tmp_path_factory.mktemp("bad") / "small.toml"
    p.write_text(small_config_text)
    return p


def _zero_length_mission(tmp_path):
    text = MISSION.read_text().replace("target = [10.0, 6.0, 3.141592653589793]", "target = [0.0, 0.0, 0.0]")
    return _cfg_file(tmp_path, text, "zero.toml")


def test_target_equal_to_start_is_reached_at_t0(small_build, small_cfg_file, tmp_path):
    sc = _zero_length_mission(tmp_path)
    r = cli("run", small_cfg_file, "--scenario", sc, "--tables", small_build.path, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["reached"] is True and out["sim_time_s"] == 0.0 and out["steps"] == 0
    r = cli("run", small_cfg_file, "--scenario", sc, "--tables", small_build.path, "--table")
    assert r.returncode == 0, r.stderr
    assert "REACHED after 0 steps, 0.00 s" in r.stdout and "Traceback" not in r.stderr


def test_tables_vs_config(small_build, small_cfg_file, small_config_text, tmp_path):
    # a comment edit is the same config
    commented = _cfg_file(tmp_path, "# a new comment\n" + small_config_text, "commented.toml")
    r = cli("run", commented, "--scenario", MISSION, "--tables", small_build.path, "--json", "--max-wall-s", "60")
    assert r.returncode in (0, 1), r.stderr
    assert json.loads(r.stdout)["tables"]["config_matches"] is True and "warning" not in r.stderr
    # another config: exit 2, unless --allow-config-mismatch
    other = _cfg_file(tmp_path, edit_toml(small_config_text, time="2.0"), "other.toml")
    r = cli("run", other, "--scenario", MISSION, "--tables", small_build.path)
    assert r.returncode == 2 and "different config" in r.stderr and "--allow-config-mismatch" in r.stderr
    r = cli("run", other, "--scenario", MISSION, "--tables", small_build.path, "--json", "--allow-config-mismatch")
    assert r.returncode in (0, 1), r.stderr
    assert json.loads(r.stdout)["tables"]["config_matches"] is False and "warning" in r.stderr


def test_tables_of_another_model_are_always_refused(small_tables, small_cfg_file, monkeypatch):
    """Only the unicycle flies today, so another model's tables are simulated: load_tables
    returns the small tables relabelled as a 2-state model."""
    from click.testing import CliRunner

    import asmpc.online
    from asmpc.cli import run_main
    other = dataclasses.replace(small_tables, model_name="double_integrator", state_names=("p", "v"))
    monkeypatch.setattr(asmpc.online, "load_tables", lambda *a, **k: other)
    for extra in ([], ["--allow-config-mismatch"]):
        r = CliRunner().invoke(run_main, [str(small_cfg_file), "--scenario", str(MISSION), "--tables", "t.h5", *extra])
        assert r.exit_code == 2, r.output
        assert "tables of model 'double_integrator'" in r.output and "model.name = 'unicycle'" in r.output


def test_wall_clock_guard_stops_a_run(small_build, small_cfg_file):
    r = cli("run", small_cfg_file, "--scenario", MISSION, "--tables", small_build.path, "--json",
            "--max-wall-s", "1e-6")
    assert r.returncode == 1, r.stderr
    out = json.loads(r.stdout)
    assert out["reached"] is False and "wall-clock limit" in out["stop_reason"] and out["steps"] <= 1
    assert cli("run", small_cfg_file, "--scenario", MISSION, "--max-wall-s", "-1").returncode == 2


def test_unconverged_build_exits_2(small_config_text, tmp_path):
    """max_iterations above the propagation bound but too few to converge: exit 2, no file."""
    # the small config's own grid (the propagation bound is 30 sweeps either way): the build's
    # compilations are the session's small build's, from the test session's JAX cache
    text = edit_toml(small_config_text, max_iterations="31", tolerance="1e-12")
    cfg = _cfg_file(tmp_path, text)
    r = cli("build", cfg, "-o", tmp_path / "x.h5", "--quiet")
    assert r.returncode == 2, r.stderr
    assert "value.max_iterations = 31" in r.stderr and "value.allow_unconverged" in r.stderr
    assert not (tmp_path / "x.h5").exists()
    assert load_vehicle_config("v.toml", text=text.replace("tolerance = 1e-12", "tolerance = 1e-12\n"
                                                           "allow_unconverged = true")).value.allow_unconverged


def test_version_everywhere():
    from asmpc import __version__
    for cmd in ("build", "run", "inspect"):
        r = cli(cmd, "--version")
        assert r.returncode == 0 and __version__ in r.stdout, (cmd, r.stdout, r.stderr)
    r = subprocess.run([sys.executable, "-m", "asmpc", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and __version__ in r.stdout
    r = subprocess.run([sys.executable, "-m", "asmpc", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and all(c in r.stdout for c in ("build", "run", "inspect"))
    r = subprocess.run([sys.executable, "-m", "asmpc", "inspect", "/nonexistent.h5"], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


# --- config fuzz ------------------------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _toml(d: dict, prefix: str = "") -> str:
    """A small TOML writer: scalars first, then sub-tables, arrays of tables inline."""
    lines, subs = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{json.dumps(str(k))} = {_toml_value(v)}")
    out = "\n".join(lines) + "\n"
    for k, v in subs:
        name = f"{prefix}.{json.dumps(str(k))}" if prefix else json.dumps(str(k))
        out += f"\n[{name}]\n" + _toml(v, name)
    return out


EXTREMES = [math.inf, -math.inf, math.nan, 1e300, -1e300, 1e-300, 0, 0.0, -1, -1.0, 10**18, 2**63 - 1,
            1e9, 3, 2.5]
SWAPS = ["text", "", True, False, [], [1, "a"], [[1.0, 2.0]], {}, {"a": 1}, datetime.datetime(2026, 1, 1),
         datetime.date(2026, 1, 1), 7, 7.5, [1e300, -1e300, 0.0], [0, 0, 0], [True, False]]


def _leaves(d, path=()):
    for k, v in d.items():
        yield path + (k,), v
        if isinstance(v, dict):
            yield from _leaves(v, path + (k,))


def _mutate(base: dict, text: str, rng: random.Random) -> tuple[str, bytes | str]:
    import copy
    kind = rng.choice(["delete", "swap", "extreme", "random_key", "misspell", "length", "binary", "truncate",
                       "garbage_chars", "extreme", "swap", "element", "element"])
    if kind == "binary":
        return kind, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
    if kind == "truncate":
        return kind, text[:rng.randrange(len(text))]
    if kind == "garbage_chars":
        i = rng.randrange(len(text))
        junk = "".join(rng.choice("[]{}=\"'\\\n#.,0123456789eE+-_ax\x00\x7f\u00e9") for _ in range(rng.randrange(1, 8)))
        return kind, text[:i] + junk + text[i:]
    d = copy.deepcopy(base)
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        paths = list(_leaves(d))
        path, value = rng.choice(paths)
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if kind == "delete":
            del parent[key]
        elif kind == "swap":
            parent[key] = rng.choice(SWAPS)
        elif kind == "extreme":
            if isinstance(value, list) and value:
                value = list(value)
                value[rng.randrange(len(value))] = rng.choice(EXTREMES)
                parent[key] = value
            else:
                parent[key] = rng.choice(EXTREMES)
        elif kind == "random_key":
            target = parent[key] if isinstance(parent[key], dict) else parent
            target["".join(rng.choice("abcdefghijklmnop_") for _ in range(rng.randrange(1, 12)))] = rng.choice(SWAPS)
        elif kind == "misspell":
            k = str(key)
            i = rng.randrange(len(k))
            parent[k[:i] + rng.choice("xyz_") + k[i + 1:]] = parent.pop(key)
        elif kind == "element":           # one element of a list swapped for another type or extreme
            lists = [(pp, vv) for pp, vv in paths if isinstance(vv, list) and vv]
            path, value = rng.choice(lists)
            parent = d
            for k in path[:-1]:
                parent = parent[k]
            value = list(value)
            value[rng.randrange(len(value))] = rng.choice(EXTREMES + ["x", True, [1.0], {"a": 1}])
            parent[path[-1]] = value
        elif kind == "length" and isinstance(value, list):
            parent[key] = value + [value[0]] if value and rng.random() < 0.5 else value[:-1]
    return kind, _toml(d)


class _Timeout(Exception):
    pass


def _alarm(_sig, _frame):
    raise _Timeout()


def test_config_fuzz_gives_no_traceback_and_no_hang(small_config_text, tmp_path):
    """>= 200 seeded mutations of the small config through load_vehicle_config + check_work (the
    CLI's path before any JAX work): only ConfigError or success, each within 30 s."""
    rng = random.Random(20261214)
    base = tomllib.loads(small_config_text)
    counts, kinds, accepted, crashes, slowest = {"refused": 0, "accepted": 0}, {}, [], [], 0.0
    refused_files = []
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for i in range(300):
            kind, content = _mutate(base, small_config_text, rng)
            kinds[kind] = kinds.get(kind, 0) + 1
            p = tmp_path / f"m{i}.toml"
            p.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
            t0 = time.perf_counter()
            signal.alarm(30)
            try:
                cfg = load_vehicle_config(p)
                check_work(cfg)
                counts["accepted"] += 1
                accepted.append(kind)
            except ConfigError as e:
                counts["refused"] += 1
                assert str(p) in str(e) and e.key, str(e)
                assert_clean(str(e))
                refused_files.append(p)
            except _Timeout:
                crashes.append((i, kind, "hang > 30 s"))
            except Exception as e:  # noqa: BLE001  (the point of the test)
                crashes.append((i, kind, f"{type(e).__name__}: {e}"))
            finally:
                signal.alarm(0)
            slowest = max(slowest, time.perf_counter() - t0)
    finally:
        signal.signal(signal.SIGALRM, old)
    print(f"config fuzz: {sum(counts.values())} mutations {kinds}; {counts}; slowest {slowest:.2f} s")
    assert not crashes, crashes[:10]
    assert sum(counts.values()) >= 200 and counts["refused"] >= 100
    # a handful through the real CLI process: exit 2, one line naming the file, no traceback
    for p in rng.sample(refused_files, 6):
        r = cli("build", p, "-o", tmp_path / "out.h5", "--quiet", timeout=30)
        assert r.returncode == 2 and str(p) in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_mission_fuzz_gives_no_traceback(default_config, tmp_path):
    """150 seeded mutations of the mission file through load_scenario_config (as asmpc-run
    calls it, with the vehicle's segment): only ConfigError or success."""
    rng = random.Random(5)
    text = MISSION.read_text() + "\n[[obstacles]]\ncenter = [5.0, 3.0]\nradius = 1.0\n\n[noise]\nseed = 1\n"
    base = tomllib.loads(text)
    crashes, refused_n = [], 0
    for i in range(150):
        kind, content = _mutate(base, text, rng)
        p = tmp_path / f"s{i}.toml"
        p.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
        try:
            load_scenario_config(p, 3, segment_s=default_config.horizon.segment_s)
        except ConfigError as e:
            refused_n += 1
            assert str(p) in str(e)
            assert_clean(str(e))
        except Exception as e:  # noqa: BLE001
            crashes.append((i, kind, f"{type(e).__name__}: {e}"))
    assert not crashes, crashes[:10]
    assert refused_n >= 75


# ---------------------------------------------------------------- found by a second new-user trial
@pytest.mark.parametrize("key, value, match", [
    ("dt_s", "1e-320", "value.max_iterations"),            # a subnormal step: sweeps overflowed to inf
    ("fallback_control", "[1" + "0" * 400 + ", 0.2]", "runtime.fallback_control"),   # an int beyond float range
    ("merge_resolution", "[1e-20, 1e-20, 1e-20]", "cloud.merge_resolution"),      # collapsed the cloud
])
def test_overflowing_config_values_are_refused(default_config_text, key, value, match):
    e = refused(edit_toml(default_config_text, **{key: value}))
    assert match in str(e)


def test_outputs_that_are_not_regular_files_and_a_full_stdout_exit_2(small_build, tmp_path):
    cfg = EXAMPLES / "unicycle.toml"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for opt, path in (("--plot", fifo), ("--log", "/dev/full")):
        r = cli("run", cfg, "--scenario", EXAMPLES / "thesis_5_6_2.toml", "--tables", small_build.path,
                "--allow-config-mismatch", opt, path, timeout=60)
        assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "asmpc.inspect_cli", small_build.path], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=60)
    assert r.returncode == 2 and "cannot write the output" in r.stderr and "Traceback" not in r.stderr


def test_keygen_creates_the_key_directory(tmp_path):
    pytest.importorskip("cryptography")
    r = subprocess.run([sys.executable, "-m", "asmpc.artifacts_schema.seal", "keygen", str(tmp_path / "keys" / "k")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and (tmp_path / "keys" / "k.pub").exists(), r.stderr
