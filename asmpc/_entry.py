"""Console entry points that need the ``offline`` extra (click, JAX, ...).

A plain ``pip install asmpc`` installs the runtime and asmpc-inspect only; asmpc-build and
asmpc-run then say which extra to install (exit 2) instead of dying on an ImportError.
"""

from __future__ import annotations

import errno
import importlib.util
import sys

EXIT_BAD_INPUT = 2
#: import names of the ``offline`` extra (pyproject.toml [project.optional-dependencies])
OFFLINE_MODULES = ("click", "jax", "scipy", "tqdm", "matplotlib")


def missing_offline_modules() -> list[str]:
    return [m for m in OFFLINE_MODULES if importlib.util.find_spec(m) is None]


def require_offline(tool: str) -> None:
    """Exit 2 with the pip command when a module of the ``offline`` extra is missing."""
    missing = missing_offline_modules()
    if missing:
        print(f"error: {tool} needs the 'offline' extra (missing: {', '.join(missing)}); "
              f"install it with: pip install \"asmpc[offline]\" (from a checkout: pip install \".[offline]\")",
              file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def _output_guard(main) -> None:
    """Run a CLI; a stdout or stderr that cannot be written (a full disk, a closed pipe) is an
    exit 2 with one line, not a traceback."""
    try:
        main()
    except OSError as e:
        if e.errno not in (errno.ENOSPC, errno.EPIPE, errno.EIO, errno.EBADF):
            raise
        try:
            print(f"error: cannot write the output: {e.strerror or e}", file=sys.stderr)
        except OSError:
            pass
        sys.exit(EXIT_BAD_INPUT)


def build() -> None:
    require_offline("asmpc-build")
    from asmpc.cli import build_main
    _output_guard(build_main)


def run() -> None:
    require_offline("asmpc-run")
    from asmpc.cli import run_main
    _output_guard(run_main)


def identify() -> None:
    """asmpc-identify LOG.csv ...; ``asmpc-identify plan ...`` writes an excitation plan instead
    (a log file named plan: ./plan)."""
    require_offline("asmpc-identify")
    if len(sys.argv) > 1 and sys.argv[1] == "plan":
        from asmpc.cli import plan_main
        _output_guard(lambda: plan_main(args=sys.argv[2:], prog_name="asmpc-identify plan"))
        return
    from asmpc.cli import identify_main
    _output_guard(identify_main)


def experiment() -> None:
    """asmpc-experiment table-4.2|table-4.3 ...: the conventional-MPC formation experiments."""
    require_offline("asmpc-experiment")
    from asmpc.experiment_cli import main
    _output_guard(main)
