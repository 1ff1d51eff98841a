"""asmpc-inspect: verify an artifact and summarise it. numpy + h5py only (no click, no JAX),
so it works after a plain ``pip install asmpc``.

Exit codes: 0 the artifact verified, 2 bad input (an artifact that cannot be trusted, a bad
option). Errors go to stderr as one line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from asmpc._version import __version__

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):          # argparse's own usage errors: exit 2, one line
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    """The option parser (options are added here; :func:`main` reads them)."""
    p = _Parser(prog="asmpc-inspect",
                description="Verify an artifact (schema version, every digest) and summarise it: model, the named "
                            "tables (clouds with their velocity slices, value tables with their axes and grids, sizes), "
                            "value function, cloud, Hausdorff figures, build statistics.")
    p.add_argument("tables_path", metavar="TABLES", help="the artifact (HDF5) to verify and summarise")
    p.add_argument("--json", dest="as_json", action="store_true", help="Print the summary as one JSON object.")
    p.add_argument("--trusted-key", dest="trusted_keys", action="append", default=[], metavar="PUB",
                   help="Ed25519 public key (PEM or 32 raw bytes); repeatable. When given, only artifacts signed "
                        "by one of these keys are accepted (needs the 'sign' extra).")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return p


def load_kwargs(args: argparse.Namespace) -> dict:
    """Keyword arguments for :func:`asmpc.online.load_tables` from the parsed options."""
    return {"trusted_keys": list(args.trusted_keys) or None}


def main(argv: Sequence[str] | None = None) -> int:
    """Run asmpc-inspect on ``argv`` (default: sys.argv[1:]); exits with the tool's code."""
    args = build_parser().parse_args(argv)
    from asmpc.online import ArtifactError, load_tables
    from asmpc.report.summary import artifact_summary, format_summary, to_json
    try:
        t = load_tables(args.tables_path, **load_kwargs(args))
    except ArtifactError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    s = artifact_summary(t)
    try:
        print(to_json(s) if args.as_json else format_summary(s), flush=True)
    except OSError as e:                    # a full disk or a closed pipe on stdout
        print(f"error: cannot write the output: {e.strerror or e}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
