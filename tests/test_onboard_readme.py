"""The README's "Embedding the runtime" snippet runs as written (issue 14)."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_snippet() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Embedding the runtime", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "expected one python block in the section"
    return blocks[0]


@pytest.fixture(scope="module")
def unicycle_h5(request):
    """build/unicycle.h5 when built (fast), else the session's small unicycle build (CI)."""
    p = ROOT / "build" / "unicycle.h5"
    return str(p) if p.exists() else str(request.getfixturevalue("small_build").path)


def test_readme_embedding_snippet_runs_as_written(unicycle_h5, tmp_path):
    # the snippet loads build/unicycle.h5 relative to the working directory: run it in a scratch
    # folder holding a copy (the session's small unicycle build where `make demo` has not run)
    (tmp_path / "build").mkdir()
    shutil.copy(unicycle_h5, tmp_path / "build" / "unicycle.h5")
    code = readme_snippet()
    assert "build/unicycle.h5" in code
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    first = r.stdout.split()[0]
    assert first in {"ok", "budget_exceeded", "margin_relaxed"}, r.stdout


LAUV_DEPTH = ROOT / "build" / "lauv_depth.h5"


@pytest.mark.skipif(not LAUV_DEPTH.exists(), reason="build/lauv_depth.h5 not built (make demo-depth)")
def test_onboard_doc_loop_snippet_runs_as_written(tmp_path):
    """docs/onboard.md's FixedRateLoop block (it used undefined x, y, heading, t, state, now)."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "onboard.md").read_text(), re.S)
    assert blocks, "no python block in docs/onboard.md"
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "lauv_depth.h5").symlink_to(LAUV_DEPTH)
    r = subprocess.run([sys.executable, "-c", blocks[0]], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] in {"ok", "budget_exceeded", "margin_relaxed"}, r.stdout
