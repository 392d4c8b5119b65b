"""The `flexsat` command line. Each subcommand lives in its own module under app/commands/ with

    HELP = "one line for `flexsat --help`"
    def register(parser)     adds the command's arguments and `parser.set_defaults(run=run)`

The modules import only the standard library, numpy and the registry at their top; everything heavy (torch,
Exudyn, matplotlib, fmpy) is imported inside the function that needs it. Only the chosen command's `register`
runs, so `flexsat --help` and `flexsat run --help` start about as fast as `python -c "import numpy"`
(bench/cli_startup.py). BLAS runs on one thread (flexsat.core.blas), set before numpy is imported.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from flexsat.core.blas import pin_blas_threads

COMMANDS = ["modes", "demo", "build-fmus", "run", "sweep", "validate", "narx"]


def _module(command: str):
    return importlib.import_module(f"flexsat.app.commands.{command.replace('-', '_')}")


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The parser, with the arguments of the command named in `argv` (the first word that is one) only."""
    parser = argparse.ArgumentParser(prog="flexsat", description=(
        "Design, co-simulate and validate PZT vibration control of flexible satellite appendages."))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = next((word for word in argv if not word.startswith("-")), None)
    for command in COMMANDS:
        module = _module(command)
        p = sub.add_parser(command, help=module.HELP, description=module.HELP)
        if command == chosen:
            module.register(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    pin_blas_threads()
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("flexsat: interrupted", file=sys.stderr)
        return 130
    except (ValueError, KeyError, OSError, RuntimeError) as exc:
        print(f"flexsat {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
