"""Shared fixtures: a small, fast vehicle config and the default tables (built once)."""

from __future__ import annotations

import atexit
import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# JAX's persistent compilation cache, fresh for each test session (an empty temporary folder,
# removed at exit; a JAX_COMPILATION_CACHE_DIR of the caller's own is left alone). The tests
# build, solve and run the same few stencils again and again, in this process and in the CLI
# subprocesses (which inherit the environment): XLA compilation was most of the suite's time.
# Only compilation is shared: every computation still runs, and a changed computation is a
# different cache key. Set here, at import, before anything imports jax.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _JAX_CACHE, _JAX_CACHE_OWNER = tempfile.mkdtemp(prefix="asmpc-tests-jax-cache-"), os.getpid()
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _JAX_CACHE
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")     # small compiles add up too

    @atexit.register
    def _remove_jax_cache():
        if os.getpid() == _JAX_CACHE_OWNER:          # not in a forked child that exits through atexit
            shutil.rmtree(_JAX_CACHE, ignore_errors=True)


def edit_toml(text: str, **keys) -> str:
    """Replace ``key = value`` lines (first match of each key) in a TOML text."""
    for k, v in keys.items():
        text, n = re.subn(rf"^{k} = .*$", f"{k} = {v}", text, count=1, flags=re.M)
        assert n == 1, k
    return text


def without_ras_extras(text: str) -> str:
    """The default config without its RAS-MPC extras (cloud margins, intermediate clouds), for
    tests that change the horizon (an intermediate count must divide its path samples) or add
    the extras themselves."""
    return re.sub(r"^(margins|intermediate) = .*\n", "", text, flags=re.M)


@pytest.fixture(scope="session")
def default_config_text() -> str:
    return (EXAMPLES / "unicycle.toml").read_text()


@pytest.fixture(scope="session")
def small_config_text(default_config_text) -> str:
    """The unicycle on a coarse grid and a small control set: builds in a few seconds."""
    return edit_toml(without_ras_extras(default_config_text), levels="[3, 2]", segments="2", points="[31, 31, 16]",
                     reference_levels="[5, 3]", max_iterations="300", tolerance="1e-5")


@pytest.fixture(scope="session")
def small_config(small_config_text, tmp_path_factory):
    from asmpc.config import load_vehicle_config
    p = tmp_path_factory.mktemp("cfg") / "small.toml"
    p.write_text(small_config_text)
    return load_vehicle_config(p)


@pytest.fixture(scope="session")
def small_build(small_config, tmp_path_factory):
    from asmpc.offline import build_tables
    out = tmp_path_factory.mktemp("tables") / "small.h5"
    return build_tables(small_config, out)


@pytest.fixture(scope="session")
def small_tables(small_build):
    from asmpc.online import load_tables
    return load_tables(small_build.path)


@pytest.fixture(scope="session")
def default_config():
    from asmpc.config import load_vehicle_config
    return load_vehicle_config(EXAMPLES / "unicycle.toml")


@pytest.fixture(scope="session")
def default_build(default_config, tmp_path_factory):
    from asmpc.offline import build_tables
    out = tmp_path_factory.mktemp("tables") / "unicycle.h5"
    return build_tables(default_config, out)
