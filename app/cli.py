"""The `flexsat` command line. Each subcommand lives in its own module under app/commands/ and registers
itself with `register(subparsers)`; `flexsat --help` lists them.

Every command exits with the same scheme (app/exit_codes.py, README "Exit codes"): 0 success, 1 a check
failed, 2 usage or configuration error (nothing ran), 3 a run that could not complete, 130 interrupted. A
configuration error prints the file, the field and what was expected, never a traceback.
"""
from __future__ import annotations

import argparse
import sys

from flexsat.core.schema import ConfigError

from . import exit_codes
from .commands import build_fmus, demo, modes, narx, run, validate

COMMANDS = [modes, demo, build_fmus, run, validate, narx]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexsat", epilog=exit_codes.EPILOG, description=(
        "Design, co-simulate and validate PZT vibration control of flexible satellite appendages."))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    for name, command in sub.choices.items():
        _add_epilog(command)
    return parser


def _add_epilog(parser: argparse.ArgumentParser) -> None:
    """The exit-code scheme at the end of `--help` of a command and of its subcommands."""
    parser.epilog = exit_codes.EPILOG
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                _add_epilog(command)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)    # argparse exits 2 on a usage error, 0 after --help
    name = f"flexsat {args.command}"
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return exit_codes.INTERRUPTED
    except (ConfigError, exit_codes.UsageError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return exit_codes.USAGE
    except (ValueError, KeyError, OSError, RuntimeError) as exc:
        print(f"{name}: could not complete: {exc}", file=sys.stderr)
        return exit_codes.INCOMPLETE


if __name__ == "__main__":
    sys.exit(main())
