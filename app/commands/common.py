"""Helpers shared by the subcommands: loading a parameter set, printing a table, a progress bar."""
from __future__ import annotations

import sys
import time

from flexsat.core import params as parameters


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


class ProgressBar:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal, at most every 0.1 s.

    Call it as progress(k, n, *extra) after step k of n (extra values, e.g. a training MSE, are shown after the
    count); the line ends when k reaches n or at `close()`."""

    def __init__(self, label: str, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.label, self.width = label, width
        self._last = 0.0
        self._open = False

    def __call__(self, k: int, n: int, *extra) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and k < n:
            return
        self._last = now
        filled = int(self.width * min(k, n) / max(n, 1))
        tail = "".join(f" {e:.4g}" if isinstance(e, float) else f" {e}" for e in extra)
        tail += "   " if extra else ""           # clears what a longer previous tail left on the line
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {k}/{n}{tail}")
        self._open = k < n
        if not self._open:
            self.stream.write("\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
