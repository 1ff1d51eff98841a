"""The identification round trip, steps 1-3 (examples/identify_demo.py, issue 12 item 4): synthetic LAUV
logs under the excitation plans, asmpc-identify, and the vehicle config that carries the identified
parameters through model.parameters_file. The build and the flight are `make identify-demo`."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from asmpc.config import load_vehicle_config
from asmpc.ident import synthetic

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ("alpha_u", "beta_u", "alpha_r", "beta_r")


def _demo():
    spec = importlib.util.spec_from_file_location("identify_demo", ROOT / "examples" / "identify_demo.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def trip(tmp_path_factory):
    demo = _demo()
    out = tmp_path_factory.mktemp("identify_demo")
    model = demo.true_model()
    syn = demo.synthesise(out, model, seed=1)
    ident = demo.identify_logs(out, syn["logs"])
    return {"demo": demo, "out": out, "model": model, "syn": syn, "ident": ident, "config": demo.write_config(out)}


def test_logs_follow_the_plans(trip):
    syn = trip["syn"]
    ps, py = syn["plans"]["surge"], syn["plans"]["yaw"]
    assert ps.toggle_s == 20.0 and py.toggle_s == pytest.approx(90.9)           # T_f = 2 tau
    m = trip["model"]
    assert (ps.lo, ps.hi) == (m.propeller_min, m.propeller_max)
    for mode, col in (("surge", "n"), ("yaw", "delta_r")):
        plan = syn["plans"][mode]
        header = Path(syn["logs"][mode]).read_text().split("\n", 1)[0].split(",")
        data = np.loadtxt(syn["logs"][mode], delimiter=",", skiprows=1)
        t, logged = data[:, 0], data[:, header.index(col)]
        assert t[-1] == pytest.approx(plan.duration_s)
        # the logged input is the plan's square wave plus the sensor noise (0.5 deg on the rudder, 1 % on n)
        err = logged - synthetic.hold(plan.schedule, t)
        sigma = synthetic.SENSOR_NOISE[col] * ((plan.hi - plan.lo) if col == "n" else 1.0)
        assert 0.8 * sigma < err.std() < 1.2 * sigma and abs(err.mean()) < 0.1 * sigma
        plan_csv = np.loadtxt(syn["plan_csv"][mode], delimiter=",", skiprows=1)
        assert np.allclose(plan_csv[:-1, 0], plan.times) and np.allclose(plan_csv[:-1, 1], plan.levels)


def test_identified_parameters_within_5_percent_of_the_truth(trip):
    truth = trip["syn"]["truth"]
    assert truth == {"alpha_u": -0.0364, "beta_u": 0.0100, "alpha_r": -0.0220, "beta_r": -0.1149}   # examples/lauv.toml
    got = {**trip["ident"]["surge"]["parameters"], **trip["ident"]["yaw"]["parameters"]}
    assert set(got) == set(truth)
    for k, v in truth.items():
        assert abs(got[k] / v - 1) < 0.05, (k, got[k], v)
    for mode in ("surge", "yaw"):
        assert trip["ident"][mode]["J"] < 0.1


def test_the_written_config_carries_the_identified_parameters(trip):
    cfg = load_vehicle_config(trip["config"])
    true_cfg = load_vehicle_config(ROOT / "examples" / "lauv.toml")
    got = {**trip["ident"]["surge"]["parameters"], **trip["ident"]["yaw"]["parameters"]}
    for k, v in got.items():
        assert getattr(cfg.model, k) == v                     # bit for bit, through the TOML files
    for k in ("propeller_min", "propeller_max", "rudder_max_rad"):
        assert getattr(cfg.model, k) == getattr(true_cfg.model, k)
    assert cfg.canonical_sha256 != true_cfg.canonical_sha256     # the values enter the hash: tables mismatch
    text = Path(trip["config"]).read_text()
    assert 'parameters_file = ["surge.toml", "yaw.toml"]' in text and "alpha_u =" not in text
    a, b = json.loads(cfg.canonical_json), json.loads(true_cfg.canonical_json)
    for k in PARAMS:                                          # the same build otherwise
        del a["model"]["parameters"][k], b["model"]["parameters"][k]
    assert a == b
    # the PARAMS files are asmpc-identify's own output, read back
    for mode in ("surge", "yaw"):
        import tomllib
        doc = tomllib.loads((trip["out"] / f"{mode}.toml").read_text())
        assert doc["parameters"] == trip["ident"][mode]["parameters"]
