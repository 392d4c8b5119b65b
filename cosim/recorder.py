"""Results of a run on disk, written as the run goes (docs/cosim.md, "Results").

    DIR/results.csv   header `time,fmu.var,...`, one row per communication point, each number the shortest
                      decimal that reads back as the same double (repr()'s digits; for some magnitudes another
                      layout: 1.5e-7 for 1.5e-07, cosim/float_text.py); written and flushed to disk at least
                      every `flush_interval` seconds of wall time and when the run stops. Rows of floats wait in
                      `data` until then and are formatted in bulk (cosim/float_text.py: about a quarter of the
                      per-row cost of repr()); rows with integer columns are formatted as they come (repr())
    DIR/results.mat   MATLAB file (scipy.io.savemat, format 5, uncompressed: zlib saved about 6 % on a noisy
                      run's doubles and cost about 20 us of CPU per row, bench/master_overhead.py), written when the
                      run ends, also when it fails:
                      time (n x 1) [s], values (n x m, double), names and units (1 x m cell arrays), signals (a
                      struct, one n x 1 column per signal, the dots of its name replaced by '_'), metadata (nested
                      structs: system name, the full system file text, package versions, seeds, status, message;
                      names that are not MATLAB identifiers become one the way signal names do) and metadata_json
                      (the same as JSON text with the names as written, for jsondecode)

Integer signals (FMI 2 Integer, FMI 3 Int8..UInt64, Enumeration) are kept exactly, never through float64: the CSV
holds their decimal digits and signals.<name> is an int64 column (uint64 for UInt64); in `values`, a double
matrix, integers beyond 2^53 are rounded.

Row k holds the outputs at t_k and the inputs each FMU held over the step that ended at t_k (row 0: the values
set at initialisation). A run that fails in step k has rows 0..k-1 in both files.
"""
from __future__ import annotations

import json
import platform
import re
import time
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
from scipy.io import savemat

from .float_text import format_rows

INTEGER_TYPES = {"Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"}
PACKAGES = ("flexsat", "numpy", "scipy", "fmpy", "pythonfmu", "exudyn", "cvxpy", "torch")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    if versions["flexsat"] == "not installed":
        text = (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()
        found = re.search(r'^version\s*=\s*"([^"]+)"', text, re.M)
        versions["flexsat"] = f"{found.group(1)} (source checkout)" if found else "unknown"
    return versions


def matlab_name(name: str) -> str:
    """A valid MATLAB field name (letters, digits, '_', starting with a letter, at most 63 characters)."""
    s = re.sub(r"\W", "_", name)
    s = s if s[:1].isalpha() else "x" + s
    return s[:63]


class Recorder:
    """Streams rows to CSV as they come and keeps them for the .mat written by `close`.

    Args:
        out_dir: the run folder (created).
        names, units: the recorded signals "fmu.variable" and their units ("" if none).
        n_rows: number of rows expected (n_steps + 1), to preallocate.
        metadata: JSON-serialisable run metadata (system text, versions, seeds, ...).
        flush_interval: longest wall time [s] between flushes of the CSV.
        types: the signals' FMI types (default all Real); integer types are recorded exactly.
    """

    PIECE = 1024        # rows formatted at once: about 1 MB of text for 54 columns, buffers that stay in cache

    def __init__(self, out_dir, names: list[str], units: list[str], n_rows: int, metadata: dict,
                 flush_interval: float = 0.5, types: list[str] | None = None):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.names, self.units = list(names), list(units)
        self.types = list(types) if types is not None else ["Real"] * len(self.names)
        self.metadata = dict(metadata)
        self.flush_interval = flush_interval
        self.data = np.full((n_rows, 1 + len(self.names)), np.nan)
        # Integer columns: exact values (Python ints) beside their float copy in `data`.
        self.integer_columns = [k for k, t in enumerate(self.types) if t in INTEGER_TYPES]
        self.exact = np.zeros((n_rows, len(self.integer_columns)), dtype=object)
        self.rows = 0
        self._written = 0                   # rows already in the CSV (float rows wait for the next flush)
        self.csv_path = self.out_dir / "results.csv"
        self.mat_path = self.out_dir / "results.mat"
        self._file = open(self.csv_path, "w", newline="")
        self._file.write(",".join(["time"] + self.names) + "\n")
        self._file.flush()
        self._last_flush = time.monotonic()

    @classmethod
    def for_ports(cls, out_dir, ports, n_rows: int, metadata: dict, **options) -> "Recorder":
        """A recorder of the ports of a checked system (cosim.system.Port: name, variable unit and type)."""
        return cls(out_dir, [p.name for p in ports], [p.variable.unit or "" for p in ports], n_rows, metadata,
                   types=[p.variable.type for p in ports], **options)

    def write(self, t: float, values: np.ndarray, integers=()) -> None:
        """One row: `values` for every column (the integer columns' entries are ignored) and `integers`, the
        exact values (Python ints) of the integer columns in column order."""
        row = self.data[self.rows]
        row[0] = t
        row[1:] = values
        self.rows += 1
        if self.integer_columns:
            cells = list(map(repr, row.tolist()))
            self.exact[self.rows - 1] = integers
            for k, value in zip(self.integer_columns, integers):
                row[1 + k] = float(value)
                cells[1 + k] = str(int(value))
            self._file.write(",".join(cells) + "\n")
            self._written = self.rows
        now = time.monotonic()
        if now - self._last_flush > self.flush_interval:
            self._flush()
            self._last_flush = now

    def write_block(self, times: np.ndarray, values: np.ndarray) -> None:
        """Rows of floats at once (the compiled loop's chunks, cosim/stepping.py): `times` (m,) and `values`
        (m, columns); only for recorders without integer columns."""
        if self.integer_columns:
            raise ValueError("write_block: this recorder has integer columns; write them row by row")
        m = len(times)
        block = self.data[self.rows:self.rows + m]
        block[:, 0] = times
        block[:, 1:] = values
        self.rows += m
        now = time.monotonic()
        if now - self._last_flush > self.flush_interval:
            self._flush()
            self._last_flush = now

    def _flush(self) -> None:
        """Write the rows not yet in the CSV (float rows are formatted in bulk: cosim/float_text.py) and flush."""
        for start in range(self._written, self.rows, self.PIECE):
            self._file.write(format_rows(self.data[start:min(start + self.PIECE, self.rows)]))
        self._written = self.rows
        self._file.flush()

    def __del__(self):
        """Rows not yet written reach the CSV even if `close` is never called (an exception outside the master)."""
        try:
            if not self._file.closed:
                self._flush()
        except Exception:  # noqa: BLE001 - at interpreter exit anything may be gone
            pass

    @property
    def time(self) -> np.ndarray:
        return self.data[:self.rows, 0]

    def signal(self, name: str) -> np.ndarray:
        """A recorded signal: float64, or for an integer signal its exact values (int64, uint64 for UInt64)."""
        k = self.names.index(name)
        if k in self.integer_columns:
            return self._exact_column(k)
        return self.data[:self.rows, 1 + k]

    def _exact_column(self, k: int) -> np.ndarray:
        dtype = np.uint64 if self.types[k] == "UInt64" else np.int64
        return np.array(self.exact[:self.rows, self.integer_columns.index(k)].tolist(), dtype=dtype)

    def close(self, status: dict) -> None:
        """Flush and close the CSV, write the .mat with the metadata and `status`; safe to call twice."""
        if not self._file.closed:
            self._flush()
            self._file.close()
        self.metadata["status"] = status
        data = self.data[:self.rows]
        signals = {matlab_name(n): self._exact_column(k) if k in self.integer_columns else data[:, 1 + k]
                   for k, n in enumerate(self.names)}
        savemat(self.mat_path, {
            "time": data[:, :1],
            "values": data[:, 1:],
            "names": np.array(self.names, dtype=object).reshape(1, -1),
            "units": np.array(self.units, dtype=object).reshape(1, -1),
            "signals": {name: column.reshape(-1, 1) for name, column in signals.items()},
            "metadata": matlab_value(self.metadata),
            "metadata_json": json.dumps(self.metadata, default=str),
        }, long_field_names=True, do_compression=False)


def matlab_value(x):
    """A JSON-like value as MATLAB sees it: dict -> struct (keys made MATLAB names), list of strings -> 1 x n
    cell, list of numbers -> 1 x n double, None -> [] (empty), other lists -> 1 x n cell of converted items."""
    if isinstance(x, dict):
        return {matlab_name(str(k)): matlab_value(v) for k, v in x.items()}
    if x is None:
        return np.zeros((0, 0))
    if isinstance(x, (list, tuple)):
        if x and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
            return np.array(x, dtype=float).reshape(1, -1)
        cell = np.empty((1, len(x)), dtype=object)
        for k, v in enumerate(x):
            cell[0, k] = matlab_value(v)
        return cell
    if isinstance(x, (str, bool, int, float, np.number)):
        return x
    return str(x)
