"""Helpers shared by the subcommands: loading a parameter set, printing a table."""
from __future__ import annotations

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
