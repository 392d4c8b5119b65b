"""Results of a run on disk, written as the run goes (docs/cosim.md, "Results").

    DIR/results.csv   header `time,fmu.var,...`, one row per communication point, full float precision;
                      flushed to disk at least every `flush_interval` seconds of wall time and when the run stops
    DIR/results.mat   MATLAB file (scipy.io.savemat, format 5), written when the run ends, also when it fails:
                      time (n x 1) [s], values (n x m), names and units (1 x m cell arrays), signals (a struct,
                      one field per signal with the dots replaced by '_'), metadata (struct: system name, the full
                      system file text, package versions, seeds, status, message) and metadata_json (the same
                      as JSON text, for jsondecode)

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
    """

    def __init__(self, out_dir, names: list[str], units: list[str], n_rows: int, metadata: dict,
                 flush_interval: float = 0.5):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.names, self.units = list(names), list(units)
        self.metadata = dict(metadata)
        self.flush_interval = flush_interval
        self.data = np.full((n_rows, 1 + len(self.names)), np.nan)
        self.rows = 0
        self.csv_path = self.out_dir / "results.csv"
        self.mat_path = self.out_dir / "results.mat"
        self._file = open(self.csv_path, "w", newline="")
        self._file.write(",".join(["time"] + self.names) + "\n")
        self._file.flush()
        self._last_flush = time.monotonic()

    def write(self, t: float, values: np.ndarray) -> None:
        row = self.data[self.rows]
        row[0] = t
        row[1:] = values
        self.rows += 1
        self._file.write(",".join(map(repr, row.tolist())) + "\n")
        now = time.monotonic()
        if now - self._last_flush > self.flush_interval:
            self._file.flush()
            self._last_flush = now

    @property
    def time(self) -> np.ndarray:
        return self.data[:self.rows, 0]

    def signal(self, name: str) -> np.ndarray:
        return self.data[:self.rows, 1 + self.names.index(name)]

    def close(self, status: dict) -> None:
        """Flush and close the CSV, write the .mat with the metadata and `status`; safe to call twice."""
        if not self._file.closed:
            self._file.flush()
            self._file.close()
        self.metadata["status"] = status
        data = self.data[:self.rows]
        meta = {k: (json.dumps(v, default=str) if isinstance(v, (dict, list)) else v)
                for k, v in self.metadata.items() if v is not None}
        savemat(self.mat_path, {
            "time": data[:, :1],
            "values": data[:, 1:],
            "names": np.array(self.names, dtype=object).reshape(1, -1),
            "units": np.array(self.units, dtype=object).reshape(1, -1),
            "signals": {matlab_name(n): data[:, 1 + k] for k, n in enumerate(self.names)},
            "metadata": meta,
            "metadata_json": json.dumps(self.metadata, default=str),
        }, long_field_names=True, do_compression=True)
