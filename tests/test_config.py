"""Config validation: every error names the key, the value and what was expected."""

import subprocess
import sys

import numpy as np
import pytest

from asmpc.config import ConfigError, load_scenario_config, load_vehicle_config
from tests.conftest import EXAMPLES, edit_toml


def test_examples_load(default_config):
    assert default_config.model.name == "unicycle"
    assert default_config.horizon.delta_s == 2.0
    assert default_config.control_set().shape == (15, 2)
    sc = load_scenario_config(EXAMPLES / "thesis_5_6_2.toml")
    assert sc.start == (0.0, 0.0, 0.0) and sc.target[:2] == (10.0, 6.0)


@pytest.mark.parametrize("key,value,match", [
    ("points", "[81, 1, 48]", r"value\.points = \[81, 1, 48\]: expected a list of 3 integers each >= 2"),
    ("delta_s", "-2.0", r"horizon\.delta_s = -2\.0: expected a number > 0"),
    ("levels", '"five"', r"controls\.levels = 'five': expected a list of 2 integers"),
    ("name", '"submarine"', r"model\.name = 'submarine': expected one of"),
    ("time", "true", r"cost\.time = True: expected a number"),
    ("upper", "[12.0, 12.0, 3.0]", r"value\.upper = .*: expected heading axis theta spanning 2π"),
    ("fallback_control", "[0.0, 5.0]", r"runtime\.fallback_control = \[0\.0, 5\.0\]: expected controls inside"),
])
def test_bad_vehicle_values_name_key_value_and_expectation(default_config_text, key, value, match):
    with pytest.raises(ConfigError, match=match):
        load_vehicle_config("v.toml", text=edit_toml(default_config_text, **{key: value}))


def test_unknown_keys_and_syntax_errors(default_config_text):
    with pytest.raises(ConfigError, match=r"horizon\.segmnets = 3: expected no such key"):
        load_vehicle_config("v.toml", text=default_config_text.replace("segments = 3", "segments = 3\nsegmnets = 3"))
    with pytest.raises(ConfigError, match="valid TOML"):
        load_vehicle_config("v.toml", text="[model\nname=1")
    with pytest.raises(ConfigError, match="a readable file"):
        load_vehicle_config("/nonexistent/v.toml")


def test_state_cost_is_refused_for_se2_models(default_config_text):
    with pytest.raises(ConfigError, match=r"cost\.state = \[1\.0, 0\.0, 0\.0\]: expected zeros"):
        load_vehicle_config("v.toml", text=default_config_text.replace("time = 1.0", "time = 1.0\nstate = [1.0, 0.0, 0.0]"))


def test_bad_scenario_values(tmp_path):
    text = (EXAMPLES / "thesis_5_6_2.toml").read_text()
    with pytest.raises(ConfigError, match=r"mission\.start = \[0\.0, 0\.0\]: expected a list of 3 numbers"):
        load_scenario_config("s.toml", text=text.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0]"))
    bad_obs = text + "\n[[obstacles]]\ncenter = [1.0, 2.0]\nradius = -1.0\n"
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.radius = -1\.0: expected a number > 0"):
        load_scenario_config("s.toml", text=bad_obs)


def test_cli_exits_2_on_config_errors(tmp_path, default_config_text):
    bad = tmp_path / "bad.toml"
    bad.write_text(edit_toml(default_config_text, delta_s="0"))
    for args in (["build", str(bad), "-o", str(tmp_path / "x.h5")],
                 ["run", str(bad), "--scenario", str(EXAMPLES / "thesis_5_6_2.toml")]):
        r = subprocess.run([sys.executable, "-m", "asmpc.cli", *args], capture_output=True, text=True)
        assert r.returncode == 2
        assert "horizon.delta_s = 0: expected a number > 0" in r.stderr
    assert not (tmp_path / "x.h5").exists()


def test_every_model_declares_the_ranges_of_its_parameters():
    from dataclasses import fields

    from asmpc.models import MODELS
    for cls in MODELS.values():
        assert set(cls.parameter_ranges) == {f.name for f in fields(cls)}, cls.name
        m = cls()
        for k, r in cls.parameter_ranges.items():
            assert r.admits(getattr(m, k)), (cls.name, k)
            with pytest.raises(ValueError, match=k):
                cls(**{k: r.high * 10 + 1})
        assert len(m.state_limits()) == len(m.state_names)


def test_importing_the_compiler_leaves_x64_alone_and_it_still_computes_in_float64():
    """In a fresh process (other tests switch x64 on globally): importing asmpc.offline leaves
    jax_enable_x64 off, and the compiler's entry points still compute in float64."""
    code = """
import jax, numpy as np, asmpc.offline, asmpc.cli
print(jax.config.jax_enable_x64)
from asmpc.models import QuadraticRunningCost, SingleIntegrator, Unicycle
from asmpc.numerics import GridSpec
from asmpc.config import TargetConfig
from asmpc.offline import ValueProblem, solve_value
from asmpc.offline.cloud import integrate_sequences
paths, cost = integrate_sequences(Unicycle(), QuadraticRunningCost(1.0, (0.0,) * 3, (0.1, 0.0)),
                                  np.array([[[0.3, 0.7]]]), 0.1, 7)
print(paths.dtype, cost.dtype)
g = GridSpec((-1.0,), (1.0,), (21,), (False,))
p = ValueProblem(SingleIntegrator(1, 1.0), g, np.array([[-1.0], [1.0]]), QuadraticRunningCost(1.0, (0.0,), (0.0,)),
                 dt_s=0.1, substeps=1, target=TargetConfig("ball", radius=0.0), v_max=1e3, tolerance=1e-14,
                 max_iterations=100)
V = solve_value(p).V
print(repr(float(V[0])))
print(jax.config.jax_enable_x64)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    before, dtypes, v0, after = r.stdout.split("\n")[:4]
    assert before == "False" and after == "False"
    assert dtypes == "float64 float64"
    # V(-1) = 1 s to go, exactly in float64 (0.1 s steps summed ten times); float32 is off by ~1e-7
    assert abs(float(v0) - 1.0) < 1e-12, v0
