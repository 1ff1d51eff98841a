"""Places binding tables (issue 11, build item 1): a vehicle config's table sets ([modes.<name>]),
the supervisor places that fly them ([hybrid] tables), their build into one artifact, the
runtime's view (Tables.modes) and the hybrid run's controller switch (docs/hybrid.md,
"Places binding tables"). Tiny grids and clouds: the whole module runs in well under a minute."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from asmpc.config import ConfigError, load_scenario_config, load_vehicle_config
from tests.conftest import EXAMPLES

BASE = """
[model]
name = "unicycle"
[model.parameters]
min_speed_mps = 0.2
max_speed_mps = 1.0
max_turn_rate_radps = 1.0
[controls]
levels = [3, 2]
[horizon]
delta_s = 1.0
segments = 2
integration_step_s = 0.25
[cost]
time = 1.0
[target]
kind = "pose"
position_tolerance_m = 0.5
heading_tolerance_rad = 0.5
[value]
lower = [-4.0, -4.0, -3.141592653589793]
upper = [4.0, 4.0, 3.141592653589793]
points = [17, 17, 12]
dt_s = 0.5
max_iterations = 400
[cloud]
merge_resolution = [0.2, 0.2, 0.2]
[runtime]
fallback_control = [0.0, 0.2]
"""

CAREFUL = """
[modes.careful.model.parameters]
max_speed_mps = 0.5
[modes.careful.controls]
levels = [5, 2]
[modes.careful.runtime]
budget_us = 3000.0
[hybrid]
tables = { collision_avoidance = "careful" }
"""

SCENARIO = """
[mission]
name = "tiny obstacle"
start = [0.0, 0.0, 0.0]
target = [6.0, 0.0, 0.0]
position_tolerance_m = 0.5
heading_tolerance_rad = 0.5
time_limit_s = 40.0
sim_dt_s = 0.05
area_m = [-1.0, 9.0, -3.0, 3.0]
[[obstacles]]
center = [3.0, 0.2]
radius = 0.5
[sensor]
aperture_deg = 45.0
sweep_period_s = 0.25
max_range_m = 4.0
rays = 61
noise_std_m = 0.0
dropout_p = 0.0
seed = 1
circle_pad_m = 0.1
safety_distance_m = 0.2
"""


def refused(text: str, source: str = "m.toml") -> ConfigError:
    with pytest.raises(ConfigError) as e:
        load_vehicle_config(source, text=text)
    return e.value


# --- config ---------------------------------------------------------------------------------------------

def test_config_reads_sets_and_bindings():
    cfg = load_vehicle_config("m.toml", text=BASE + CAREFUL)
    assert list(cfg.modes) == ["careful"] and cfg.place_tables == {"collision_avoidance": "careful"}
    m = cfg.modes["careful"]
    assert m.model.name == "unicycle" and m.model.parameters()["max_speed_mps"] == 0.5
    assert m.control_levels == (5, 2) and m.runtime.budget_us == 3000.0
    assert m.horizon == cfg.horizon and m.value.grid == cfg.value.grid          # inherited sections
    assert float(m.control_set()[:, 1].max()) == 0.5
    # the sets and bindings enter the canonical config; a config without them keeps its hash
    plain = load_vehicle_config("m.toml", text=BASE)
    assert "modes" in cfg.canonical() and "modes" not in plain.canonical()
    assert cfg.canonical_sha256 != plain.canonical_sha256
    assert load_vehicle_config("m.toml", text=BASE + "\n# a comment\n").canonical_sha256 == plain.canonical_sha256


@pytest.mark.parametrize("extra, key, why", [
    ('[modes.careful.controls]\nlevels = [5, 2]\n[hybrid]\ntables = { colision_avoidance = "careful" }\n',
     "hybrid.tables.colision_avoidance", "collision_avoidance"),                     # unknown place
    ('[modes.careful.controls]\nlevels = [5, 2]\n[hybrid]\ntables = { abort_mission = "careful" }\n',
     "hybrid.tables.abort_mission", "a place of the system supervisor"),             # a final place
    ('[modes.careful.controls]\nlevels = [5, 2]\n[hybrid]\ntables = { explore = "carefull" }\n',
     "hybrid.tables.explore", "'careful'"),                                           # unknown set
    ('[hybrid]\ntables = { explore = "careful" }\n', "hybrid.tables.explore", "declare one with [modes"),
    ('[hybrid]\ntable = { explore = "main" }\n', "hybrid.table", "did you mean 'tables'"),
    ('[modes.careful.model]\nname = "lauv"\n', "modes.careful.model.name", "the vehicle's model"),   # other model
    ('[modes.careful.value]\nstate = "pose"\n', "modes.careful.value", ""),           # another state layout
    ('[modes.careful.model.parameters]\nmax_speed_mps = 2.0\n', "modes.careful.model.parameters",
     "never extend"),
    ('[modes.careful.controls]\nlevels = [5, 0]\n', "modes.careful.controls.levels", ">= 1"),  # bad override
    ('[modes.careful.controls]\nlevel = [5, 2]\n', "modes.careful.controls.level", "did you mean"),
    ('[modes.careful.horizon]\nsegments = 8\n', "modes.careful.horizon.integration_step_s", "one segment"),
    ('[modes.careful.backward]\nkind = "pose"\n', "modes.careful.backward", "a section a table set may override"),
    ('[modes.careful.runtime]\nmode = "ras"\n', "modes.careful.runtime.mode", "no runtime mode"),
    ('[modes.main.controls]\nlevels = [5, 2]\n', "modes.main", "not 'main'"),
    ('[modes.careful]\n', "modes.careful", "at least one section"),
    ('[modes]\ncareful = 3\n', "modes.careful", "a table"),
])
def test_config_refusals_name_file_key_and_reason(extra, key, why):
    e = refused(BASE + extra)
    assert e.source == "m.toml" and e.key.startswith(key), (e.key, str(e))
    assert why in str(e), str(e)


def test_state_layout_refusal():
    e = refused(BASE + '[modes.careful.value]\nstate = "pose"\n')
    # the unicycle has no velocity axes: "pose" is refused by the set's own checks, naming the set's key
    assert e.key == "modes.careful.value.state"


def test_main_binding_is_the_default():
    cfg = load_vehicle_config("m.toml", text=BASE + '[hybrid]\ntables = { explore = "main" }\n')
    assert cfg.place_tables == {} and cfg.modes == {}


# --- build + artifact -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from asmpc.offline import build_tables
    d = tmp_path_factory.mktemp("modes")
    (d / "m.toml").write_text(BASE + CAREFUL)
    (d / "s.toml").write_text(SCENARIO)
    lines = []
    res = build_tables(load_vehicle_config(d / "m.toml"), d / "m.h5", log=lines.append)
    return d, res, lines


def test_build_writes_the_set_as_named_tables(built):
    from asmpc.online import load_tables
    d, res, lines = built
    assert any(ln.startswith("careful: cloud:") for ln in lines) and any("careful: value:" in ln for ln in lines)
    assert any("table set 'careful'" in ln for ln in lines)
    t = load_tables(res.path)
    assert t.manifest["modes"] == {"careful": {"cloud": "careful", "value": "careful"}}
    assert t.place_tables == {"collision_avoidance": "careful"}
    assert set(t.clouds) == {"main", "careful"} and set(t.values) == {"main", "careful"}
    m = t.modes["careful"]
    assert m.table_set == "careful" and m.cloud_name == "careful" and m.value_name == "careful"
    assert m.control_levels.shape == (10, 2) and float(m.control_levels[:, 1].max()) == 0.5
    assert float(m.cloud.controls[..., 1].max()) == 0.5 and float(t.cloud.controls[..., 1].max()) == 1.0
    assert m.budget_us == 3000.0 and t.budget_us == 2000.0
    assert m.model_parameters["max_speed_mps"] == 0.5 and t.model_parameters["max_speed_mps"] == 1.0
    assert t.for_place("collision_avoidance") is m and t.for_place("normal_mpc") is t and t.for_place(None) is t
    # the set's V is its own (a slower vehicle takes longer everywhere)
    assert float(np.median(m.V[m.V < m.v_max])) > float(np.median(t.V[t.V < t.v_max]))
    lazy = load_tables(res.path, lazy=True)
    assert lazy.modes["careful"].cloud.n_points == m.cloud.n_points


def _reseal(path):
    from tests.test_artifact_trust import _attacker_reseal
    _attacker_reseal(path)


def test_tampered_set_is_refused(built, tmp_path):
    from asmpc.artifacts_schema.io import ArtifactError
    from asmpc.online import load_tables
    d, res, _ = built
    # a flipped byte in the set's levels: the dataset digest (behind the file seal) refuses it
    p = tmp_path / "flip.h5"
    shutil.copy(res.path, p)
    with h5py.File(p, "r+") as f:
        f["/modes/careful/levels"][0, 1] = 0.21
    with pytest.raises(ArtifactError):
        load_tables(p)
    from asmpc.artifacts_schema.seal import seal_file
    seal_file(p)                                  # the seal redone: the dataset digest still refuses
    with pytest.raises(ArtifactError) as e:
        load_tables(p)
    assert e.value.check == "digest" and "/modes/careful/levels" in str(e.value)
    # resealed by an attacker with every digest recomputed: the sense checks refuse a level beyond the set's bounds
    p2 = tmp_path / "over.h5"
    shutil.copy(res.path, p2)
    with h5py.File(p2, "r+") as f:
        f["/modes/careful/levels"][0, 1] = 0.9
    _reseal(p2)
    with pytest.raises(ArtifactError) as e:
        load_tables(p2)
    assert e.value.check == "bounds" and "/modes/careful/levels" in str(e.value)


def _edit_manifest(src, dst, fn):
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        man = json.loads(f.attrs["manifest_json"])
        fn(man)
        from tests.test_artifact_trust import fixed
        f.attrs["manifest_json"] = fixed(json.dumps(man, sort_keys=True))
    _reseal(dst)


def test_binding_to_a_missing_set_is_refused_on_load(built, tmp_path):
    from asmpc.artifacts_schema.io import ArtifactError
    from asmpc.online import load_tables
    d, res, _ = built
    p = tmp_path / "bind.h5"
    _edit_manifest(res.path, p, lambda man: man["place_tables"].update(explore="fast"))
    with pytest.raises(ArtifactError) as e:
        load_tables(p)
    assert e.value.check == "manifest" and "'fast'" in str(e.value) and "does not hold" in str(e.value)
    # a set sharing the default tables is refused too
    p2 = tmp_path / "share.h5"
    _edit_manifest(res.path, p2, lambda man: man["modes"].update(fast={"cloud": "main", "value": "main"}))
    with pytest.raises(ArtifactError) as e:
        load_tables(p2)
    assert e.value.check == "manifest"


def test_set_bound_to_a_missing_controller_is_refused(built):
    from asmpc.online import load_tables
    from asmpc.sim.hybrid import HybridRun, mode_controllers
    import dataclasses
    d, res, _ = built
    t = load_tables(res.path)
    with pytest.raises(ValueError, match="does not hold"):
        mode_controllers(dataclasses.replace(t, place_tables={"explore": "fast"}), lambda x: x)
    sc = load_scenario_config(d / "s.toml", 3)
    with pytest.raises(ValueError, match="no controller"):
        HybridRun(sc.sensor, delta_s=1.0, margin_m=0.5, time_limit_s=10.0, place_tables={"explore": "careful"})


# --- the engine -----------------------------------------------------------------------------------------

def test_engine_flies_the_bound_set_in_its_place(built):
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    d, res, _ = built
    cfg = load_vehicle_config(d / "m.toml")
    t = load_tables(res.path)
    sc = load_scenario_config(d / "s.toml", 3, segment_s=cfg.horizon.segment_s, n_controls=2)
    r = run_mission(Controller(t), cfg.model, cfg.cost, sc)
    assert r.reached and r.collisions == 0
    h = r.hybrid
    by = h["decisions_by_tables"]
    assert by.get("careful", 0) >= 1 and by.get("main", 0) >= 1 and sum(by.values()) == r.steps
    assert h["place_tables"] == {"collision_avoidance": "careful"}
    tr = [e for e in r.to_json_dict()["transitions"] if e["automaton"] == "supervisor"]
    assert [e["tables"] for e in tr if e["to"] == "collision_avoidance"] == ["careful"] * sum(
        1 for e in tr if e["to"] == "collision_avoidance")
    assert all(e["tables"] == "main" for e in tr if e["to"] != "collision_avoidance")
    assert {e["tables"] for e in h["mode_timeline"]} == {"main", "careful"}


def test_decisions_use_the_sets_controls(built):
    """Asserted on the decisions themselves: in collision avoidance only the careful set's
    Ω_ε (speeds <= 0.5 m/s, 5 turn rates), elsewhere only the default's (3 turn rates, 0.2 / 1.0 m/s)."""
    from asmpc.online import Controller, load_tables
    from asmpc.sim.engine import Engine, make_agent, make_field
    d, res, _ = built
    cfg = load_vehicle_config(d / "m.toml")
    t = load_tables(res.path)
    sc = load_scenario_config(d / "s.toml", 3, segment_s=cfg.horizon.segment_s, n_controls=2)
    ctl = Controller(t)
    agent = make_agent(ctl, cfg.model, cfg.cost, sc)
    assert set(agent.controllers) == {"careful"} and agent.controllers["careful"].tables.table_set == "careful"
    careful_ctl = agent.controllers["careful"]
    Engine([agent], make_field(None)).run()
    h = agent.hybrid
    assert len(h.decision_tables) == len(h._decision_controls) == agent.steps
    main_rows = {tuple(u) for u in t.control_levels}
    careful_rows = {tuple(u) for u in t.modes["careful"].control_levels}
    seen = {"careful": 0, "main": 0}
    for (_t, place, name), u in zip(h.decision_tables, h._decision_controls):
        assert name == ("careful" if place == "collision_avoidance" else "main")
        rows = careful_rows if name == "careful" else main_rows
        assert all(tuple(r) in rows for r in u), (place, u)
        seen[name] += 1
    assert seen["careful"] >= 1 and seen["main"] >= 1
    # one controller per set, built once: the agent flew these same objects
    assert agent.controllers["careful"] is careful_ctl and agent.default_controller is ctl


def test_without_sensor_the_default_tables_fly(built):
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    d, res, _ = built
    cfg = load_vehicle_config(d / "m.toml")
    text = SCENARIO.split("[sensor]")[0].replace("[[obstacles]]\ncenter = [3.0, 0.2]\nradius = 0.5\n", "")
    p = d / "plain.toml"
    p.write_text(text)
    sc = load_scenario_config(p, 3, segment_s=cfg.horizon.segment_s, n_controls=2)
    r = run_mission(Controller(load_tables(res.path)), cfg.model, cfg.cost, sc)
    assert r.reached and r.hybrid is None


# --- CLI --------------------------------------------------------------------------------------------------

def test_cli_bad_input_exits_2(built, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE + '[modes.careful.controls]\nlevels = [5, 2]\n[hybrid]\ntables = { explore = "fast" }\n')
    r = subprocess.run([sys.executable, "-m", "asmpc", "build", str(bad), "-o", str(tmp_path / "x.h5")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "hybrid.tables.explore" in r.stderr and str(bad) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    d, res, _ = built
    r = subprocess.run([sys.executable, "-m", "asmpc", "run", str(bad), "--scenario", str(d / "s.toml"),
                        "--tables", res.path], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "hybrid.tables.explore" in r.stderr, r.stderr
    # an artifact binding a set it lacks: refused on load, exit 2
    p = tmp_path / "bind.h5"
    _edit_manifest(res.path, p, lambda man: man["place_tables"].update(explore="fast"))
    r = subprocess.run([sys.executable, "-m", "asmpc", "run", str(d / "m.toml"), "--scenario", str(d / "s.toml"),
                        "--tables", str(p)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "'fast'" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_cli_run_reports_the_tables_per_decision(built):
    d, res, _ = built
    r = subprocess.run([sys.executable, "-m", "asmpc", "run", str(d / "m.toml"), "--scenario", str(d / "s.toml"),
                        "--tables", res.path, "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    assert js["hybrid"]["place_tables"] == {"collision_avoidance": "careful"}
    assert js["hybrid"]["decisions_by_tables"]["careful"] >= 1
    assert all("tables" in e for e in js["transitions"])


def test_example_config_reads():
    cfg = load_vehicle_config(EXAMPLES / "unicycle_modes.toml")
    assert cfg.place_tables == {"collision_avoidance": "careful"}
    main = load_vehicle_config(EXAMPLES / "unicycle.toml")
    # the example's main tables are examples/unicycle.toml's: only the set and the binding differ
    a, b = cfg.canonical(), main.canonical()
    assert {k for k in a if a.get(k) != b.get(k)} == {"modes", "hybrid"}


def test_bind_tables_puts_the_binding_in_the_places():
    from asmpc.online.automata import supervisor as sup
    from asmpc.online.automata.system import HybridSystem
    a = sup.bind_tables({"collision_avoidance": "careful"})
    assert {p.name: p.tables for p in a.places}["collision_avoidance"] == "careful"
    assert all(p.tables is None for p in a.places if p.name != "collision_avoidance")
    assert sup.bind_tables({}) is sup.SUPERVISOR and all(p.tables is None for p in sup.SUPERVISOR.places)
    hs = HybridSystem(supervisor_automaton=a)
    assert hs.mode == "normal_mpc" and hs.tables is None
    for bad in ({"abort_mission": "careful"}, {"nowhere": "careful"}, {"explore": ""}):
        with pytest.raises(ValueError):
            sup.bind_tables(bad)


def test_a_mismatched_config_binding_is_warned_about(built, tmp_path):
    """--allow-config-mismatch flies the file's binding: a config binding another set (or none)
    is said so, not only "a different config"."""
    d, res, _ = built
    other = tmp_path / "other.toml"
    other.write_text(BASE)                                   # no [modes], no binding
    r = subprocess.run([sys.executable, "-m", "asmpc", "run", str(other), "--scenario", str(d / "s.toml"),
                        "--tables", res.path, "--allow-config-mismatch", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode in (0, 1), r.stderr
    assert "[hybrid] tables" in r.stderr and "the file's binding is flown" in r.stderr, r.stderr
    assert "collision_avoidance" in r.stderr and "Traceback" not in r.stderr
