"""asmpc.onboard (and asmpc-serve) import only numpy, h5py and the standard library, like asmpc.online."""

import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("jax", "jaxlib", "scipy", "osqp", "click", "casadi", "matplotlib", "tqdm", "pandas")


def _heavy_after(stmt: str) -> str:
    code = (f"import sys; {stmt}; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_import_asmpc_onboard_pulls_in_no_heavy_module():
    assert _heavy_after("import asmpc.onboard, asmpc.onboard.imc, asmpc.onboard.dune, asmpc.onboard.loop") == "[]"


@pytest.fixture(scope="module")
def unicycle_h5(request):
    p = Path(__file__).resolve().parents[1] / "build" / "unicycle.h5"
    return str(p) if p.exists() else str(request.getfixturevalue("small_build").path)


def test_serve_cli_flying_tables_pulls_in_no_heavy_module(unicycle_h5):
    stmt = ("from asmpc.online import load_tables, Controller; from asmpc.onboard import FixedRateLoop, DuneAdapter; "
            "import asmpc.serve_cli; "
            f"t = load_tables({unicycle_h5!r}); lp = FixedRateLoop(Controller(t)); lp.set_target((3, 2, 1)); "
            "lp.feed(0.0, (0, 0, 0)); c = lp.tick(0.05); DuneAdapter(t).frames(c, 0.0)")
    assert _heavy_after(stmt) == "[]"
