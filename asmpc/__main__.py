"""``python -m asmpc {build,run,identify,inspect,experiment} ...``: the tools as one click group."""

from __future__ import annotations

import sys

from asmpc._entry import require_offline


def main() -> None:
    require_offline("python -m asmpc")
    import click

    from asmpc._version import __version__
    from asmpc.cli import build_main, identify_main, run_main

    @click.group(context_settings={"help_option_names": ["-h", "--help"]})
    @click.version_option(__version__, prog_name="asmpc")
    def group():
        """AS-MPC tools: compile tables (build), fly a mission (run), identify a model from a log
        (identify), verify and summarise an artifact (inspect), run the conventional-MPC formation
        experiments (experiment). `python -m asmpc COMMAND --help` for each."""

    @click.command("inspect", context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                                "help_option_names": []}, add_help_option=False)
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def inspect(args):
        """Verify an artifact and summarise it (asmpc-inspect; --help for its options)."""
        from asmpc.inspect_cli import main as inspect_main
        sys.exit(inspect_main(list(args)))

    group.add_command(build_main, "build")
    group.add_command(run_main, "run")
    @click.command("identify", context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                                 "help_option_names": []}, add_help_option=False)
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def identify(args):
        """Identify a decoupled model from a log, or write an excitation plan (asmpc-identify [plan]; --help)."""
        from asmpc.cli import plan_main
        args = list(args)
        if args and args[0] == "plan":
            plan_main(args=args[1:], prog_name="python -m asmpc identify plan")
        else:
            identify_main(args=args, prog_name="python -m asmpc identify")

    group.add_command(identify, "identify")

    @click.command("experiment", context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                                   "help_option_names": []}, add_help_option=False)
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def experiment(args):
        """Conventional-MPC formation experiments, Tables 4.2/4.3 (asmpc-experiment; --help)."""
        from asmpc.experiment_cli import main as experiment_main
        experiment_main(args=list(args), prog_name="python -m asmpc experiment")

    group.add_command(experiment, "experiment")
    group.add_command(inspect, "inspect")
    group(prog_name="python -m asmpc")


if __name__ == "__main__":
    main()
