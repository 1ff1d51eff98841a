"""Architecture rule 1: the runtime imports only the standard library, numpy and h5py."""

import subprocess
import sys

HEAVY = ("jax", "jaxlib", "scipy", "osqp", "click", "casadi", "matplotlib", "tqdm")


def test_import_asmpc_online_pulls_in_no_heavy_module():
    code = ("import sys, asmpc.online; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


def test_loading_tables_and_stepping_pulls_in_no_heavy_module(small_build):
    code = ("import sys; from asmpc.online import load_tables, Controller; "
            f"c = Controller(load_tables({small_build.path!r})); d = c.step([0, 0, 0], [3, 2, 1]); "
            f"print(d.status.value, sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "ok []", out
