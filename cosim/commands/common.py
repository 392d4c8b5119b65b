"""Helpers shared by the subcommands: loading a parameter set, printing a table."""
from __future__ import annotations

import sys

from plant import params as parameters


def add_config_argument(parser) -> None:
    parser.add_argument("--config", metavar="FILE", help="satellite parameter file (TOML); default: Table I")


def load_params(path: str | None) -> parameters.SatelliteParams:
    return parameters.load(path) if path else parameters.default_params()


def format_table(header: list[str], rows: list[list]) -> str:
    cells = [header] + [[f"{c:.4g}" if isinstance(c, float) else str(c) for c in row] for row in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def progress_bar(label: str, stream=None):
    """A `progress(k, n, *extra)` callback drawing a bar on stderr when it is a terminal; None otherwise."""
    stream = stream or sys.stderr
    if not stream.isatty():
        return None

    def show(k: int, n: int, *extra) -> None:
        width = 30
        filled = int(width * min(k, n) / max(n, 1))
        tail = "".join(f" {e:.4g}" if isinstance(e, float) else f" {e}" for e in extra)
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {k}/{n}{tail}   ")
        if k >= n:
            stream.write("\n")
        stream.flush()

    return show
