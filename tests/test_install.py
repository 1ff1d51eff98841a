"""A runtime-only install: `pip install .` (no extras) into a clean venv gives asmpc.online and
asmpc-inspect (numpy + h5py only), and asmpc-build says which extra to install. The build
prints no setuptools deprecation warning. Needs the package index (as `make install` does)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow      # a venv and a pip install: ~20-40 s; `make test-all` runs it


@pytest.fixture(scope="module")
def clean_venv(tmp_path_factory):
    venv = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-v", "--disable-pip-version-check",
                        str(ROOT)], capture_output=True, text=True, timeout=900, env=env, cwd=str(venv.parent))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return venv, env, r.stdout + r.stderr


def test_install_prints_no_deprecation_warning(clean_venv):
    _, _, log = clean_venv
    assert "Deprecat" not in log and "deprecat" not in log, [ln for ln in log.splitlines() if "eprecat" in ln][:5]


def test_runtime_and_inspect_work_without_extras(clean_venv, small_build):
    venv, env, _ = clean_venv
    py, bindir = str(venv / "bin" / "python"), venv / "bin"
    code = ("import importlib.util, asmpc, asmpc.online; "
            "from asmpc.online import Controller, load_tables; "
            "print(asmpc.__version__, [m for m in ('jax', 'click', 'scipy', 'tqdm') if importlib.util.find_spec(m)])")
    r = subprocess.run([py, "-c", code], capture_output=True, text=True, env=env, cwd=str(venv.parent))
    assert r.returncode == 0, r.stderr
    version, present = r.stdout.split(" ", 1)
    assert present.strip() == "[]"                       # nothing of the offline extra came along
    r = subprocess.run([str(bindir / "asmpc-inspect"), "--json", small_build.path], capture_output=True, text=True,
                       env=env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["model"]["name"] == "unicycle"
    r = subprocess.run([str(bindir / "asmpc-inspect"), "--version"], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and version in r.stdout
    r = subprocess.run([str(bindir / "asmpc-inspect"), str(venv / "missing.h5")], capture_output=True, text=True,
                       env=env)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert (venv / "lib").exists() and list((venv / "lib").glob("python3*/site-packages/asmpc/py.typed"))


def test_offline_tools_name_the_missing_extra(clean_venv):
    venv, env, _ = clean_venv
    for tool in ("asmpc-build", "asmpc-run"):
        r = subprocess.run([str(venv / "bin" / tool), "x.toml", "-o", "y.h5"], capture_output=True, text=True, env=env)
        assert r.returncode == 2, (tool, r.stderr)
        assert "'offline' extra" in r.stderr and 'pip install "asmpc[offline]"' in r.stderr
        assert "Traceback" not in r.stderr
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "asmpc", "build"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "'offline' extra" in r.stderr
