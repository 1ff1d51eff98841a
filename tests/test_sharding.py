"""The sharded DP equals the single-device DP (XLA's forced host device count)."""

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys
import numpy as np
import jax
from asmpc.config import load_vehicle_config
from asmpc.offline import problem_from_config, solve_value
from asmpc.models import DoubleIntegrator, QuadraticRunningCost
from asmpc.numerics import GridSpec
from asmpc.offline import ValueProblem
cfg = load_vehicle_config("s.toml", text=sys.stdin.read())
p = problem_from_config(cfg)
devs = jax.devices()
counts = [int(a) for a in sys.argv[1:]]
out = {"devices": len(devs), **{str(n): {} for n in counts}}
for method in ("shift", "general"):
    one = solve_value(p, devices=devs[:1], method=method)
    for n in counts:
        many = solve_value(p, devices=devs[:n], method=method)
        out[str(n)][method] = float(np.abs(one.V - many.V).max())
        out[str(n)][method + "_devices"] = many.devices
# a model without invariant axes (general path only), grid size not a multiple of the devices
g = GridSpec((-2.0, -2.0), (2.0, 2.0), (21, 19), (False, False))
q = ValueProblem(DoubleIntegrator(4.0), g, np.linspace(-4, 4, 9)[:, None], QuadraticRunningCost(0.0, (1.0, 1.0), (1.0,)),
                 dt_s=0.2, target=None, v_max=1e6, max_iterations=300, tolerance=1e-8)
one = solve_value(q, devices=devs[:1]).V
for n in counts:
    out[str(n)]["lq"] = float(np.abs(one - solve_value(q, devices=devs[:n]).V).max())
print(json.dumps(out))
"""

COUNTS = (2, 4)


@pytest.fixture(scope="module")
def sharded(small_config_text):
    """One process with max(COUNTS) forced CPU devices solves each problem on 1 device and on
    the first n of them for every n in COUNTS (one process, not one per n: the single-device
    solves and their compilations are shared; each sharded solve is its own)."""
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={max(COUNTS)}", JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", SCRIPT, *map(str, COUNTS)], input=small_config_text,
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("n", COUNTS)
def test_sharded_dp_equals_single_device(n, sharded):
    assert sharded["devices"] == max(COUNTS)
    out = sharded[str(n)]
    assert out["shift_devices"] == n and out["general_devices"] == n
    assert out["shift"] <= 1e-10 and out["general"] <= 1e-10 and out["lq"] <= 1e-10, out


@pytest.mark.slow
def test_fine_build_on_two_forced_devices_equals_one(tmp_path):
    """The issue's check: the fine grid built on 2 forced CPU devices gives the same /values/main/V
    (relative difference <= 1e-5) as the single-device build. `pytest -m slow`."""
    import h5py
    import numpy as np
    from tests.conftest import EXAMPLES
    outs = {}
    for n in (1, 2):
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}", JAX_PLATFORMS="cpu")
        out = tmp_path / f"fine{n}.h5"
        r = subprocess.run([sys.executable, "-m", "asmpc.cli", "build", str(EXAMPLES / "unicycle_fine.toml"), "-o",
                            str(out), "--quiet", "--json"], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr[-2000:]
        assert json.loads(r.stdout)["build"]["devices"] == n
        with h5py.File(out) as f:
            outs[n] = f["/values/main/V"][()]
    assert np.abs(outs[1] - outs[2]).max() <= 1e-5 * np.abs(outs[1]).max()
