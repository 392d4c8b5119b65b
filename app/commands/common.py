"""Helpers shared by the subcommands: common arguments, loading a parameter set, writing an export, printing a
table, a progress bar."""
from __future__ import annotations

import sys
import time

from flexsat.app import exit_codes
from flexsat.core import params as parameters


def add_config_argument(parser) -> None:
    parser.add_argument("--config", metavar="FILE", help="satellite parameter file (TOML); default: Table I")


def add_fmu_cache_argument(parser) -> None:
    parser.add_argument("--fmu-cache", metavar="DIR", default=None,
                        help="where our FMUs are built (default: $FLEXSAT_FMU_CACHE or ~/.cache/flexsat/fmus)")


def add_cache_arguments(parser) -> None:
    """--fresh and --fmu-cache, for the commands that cache FMUs and controller designs."""
    parser.add_argument("--fresh", action="store_true",
                        help="rebuild the FMUs and the controller designs instead of reusing them from the cache")
    add_fmu_cache_argument(parser)


def write_export(out: str, suffix: str, kind: str, export) -> int:
    """Check that --out names a `suffix` file (`kind`, e.g. "an FMU"), call export(path), which returns an object
    with `.path` and `.notes`, print the notes on stderr and where it wrote; exit code 0."""
    path = exit_codes.output_file(out)
    if path.suffix != suffix:
        raise exit_codes.UsageError(f"--out {path}: {kind} is named *{suffix}")
    result = export(path)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {result.path}")
    return exit_codes.OK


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
