"""The `flexsat` command line. Each subcommand lives in its own module under cosim/commands/ and registers
itself with `register(subparsers)`; `flexsat --help` lists them."""
from __future__ import annotations

import argparse
import sys

from .commands import build_fmus, demo, modes, narx, run, sweep, validate

COMMANDS = [modes, demo, build_fmus, run, sweep, validate, narx]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexsat", description=(
        "Design, co-simulate and validate PZT vibration control of flexible satellite appendages."))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
