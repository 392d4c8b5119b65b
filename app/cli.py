"""The `flexsat` command line. Each subcommand lives in its own module under app/commands/ with

    HELP = "one line for `flexsat --help`"
    def register(parser)     adds the command's arguments and `parser.set_defaults(run=run)`

The modules import only the standard library, numpy and the registry at their top; everything heavy (torch,
Exudyn, matplotlib, fmpy) is imported inside the function that needs it. Only the chosen command's `register`
runs, so `flexsat --help` and `flexsat run --help` start about as fast as `python -c "import numpy"`
(bench/cli_startup.py). BLAS runs on one thread (flexsat.core.blas), set before numpy is imported.

Every command exits with the same scheme (app/exit_codes.py, README "Exit codes", at the end of every
`--help`): 0 success, 1 a check failed, 2 usage or configuration error (nothing ran), 3 a run that could not
complete, 130 interrupted. A configuration error prints the file, the field, what was expected and what was
found, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from flexsat.core.blas import pin_blas_threads
from flexsat.core.schema import ConfigError

from . import exit_codes

COMMANDS = ["modes", "demo", "build-fmus", "run", "export-ssp", "export-closed-loop", "sweep", "validate", "narx",
            "compare"]


def _module(command: str):
    return importlib.import_module(f"flexsat.app.commands.{command.replace('-', '_')}")


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The parser, with the arguments of the command named in `argv` (the first word that is one) only."""
    parser = argparse.ArgumentParser(prog="flexsat", epilog=exit_codes.EPILOG, description=(
        "Design, co-simulate and validate PZT vibration control of flexible satellite appendages."))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = next((word for word in argv if not word.startswith("-")), None)
    for command in COMMANDS:
        module = _module(command)
        p = sub.add_parser(command, help=module.HELP, description=module.HELP)
        if command == chosen:
            module.register(p)
            _add_epilog(p)
    return parser


def _add_epilog(parser: argparse.ArgumentParser) -> None:
    """The exit-code scheme at the end of `--help` of a command and of its subcommands."""
    parser.epilog = exit_codes.EPILOG
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                _add_epilog(command)


def main(argv: list[str] | None = None) -> int:
    pin_blas_threads()
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)   # argparse exits 2 on a usage error, 0 after --help
    name = f"flexsat {args.command}"
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return exit_codes.INTERRUPTED
    except (ConfigError, exit_codes.UsageError, FileNotFoundError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return exit_codes.USAGE
    except (ValueError, KeyError, OSError, RuntimeError) as exc:
        print(f"{name}: could not complete: {exc}", file=sys.stderr)
        return exit_codes.INCOMPLETE



def console() -> None:
    """The `flexsat` command (and `python -m flexsat`): main() as a process, exit status its return value.

    A process that has instantiated a pythonfmu FMU (its native library embeds this interpreter) can abort in
    pythonfmu 0.7.0's exit-time destructor with "corrupted double-linked list" after its work is done and its
    results are written (docs/fmus.md, "Python FMUs"), which turned a completed run into a failed exit status.
    Such a process therefore leaves with os._exit after flushing its output, skipping the interpreter's
    finalisation; every file the commands write is closed by then."""
    code = main()
    if "pythonfmu" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
