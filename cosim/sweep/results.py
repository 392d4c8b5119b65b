"""One record per case, kept on disk as the sweep goes (docs/sweeps.md, "Results").

    DIR/sweep.json     what the sweep is (file, case count, fingerprint): --resume refuses another sweep's folder
    DIR/cases.jsonl    the journal: one JSON record per finished case, appended and synced as each case ends,
                       so an interrupted sweep keeps every case finished before the interruption
    DIR/cases.csv      the table, rewritten from the journal (at most every few seconds, and at the end)
    DIR/cases.parquet  the same table, when pyarrow is installed

A record: case, system, sample, grid_point, seed, the drawn values (one column per vary key, `KEY:factor`
for a factor), every number of summary.json's `metrics` flattened with dots
(`tip.plant.beam1.tip_deflection.rms_m`, `control.effort_rms`, `attitude.peak_rad`, ...), status ("ok" or
"failed"), error (the failure or exception, empty when ok), wall_time_s and worker.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

from flexsat.cosim.runner import json_safe

FIRST = ["case", "system", "sample", "grid_point", "seed"]
LAST = ["status", "error", "wall_time_s", "worker"]
JOURNAL, TABLE, PARQUET, IDENTITY = "cases.jsonl", "cases.csv", "cases.parquet", "sweep.json"


def flatten_metrics(metrics: dict, prefix: str = "") -> dict[str, float]:
    """The numbers of a summary.json `metrics` tree, keyed by their dotted path ("inf" / "nan" as floats)."""
    flat = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_metrics(value, name + "."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[name] = float(value)
        elif value in ("inf", "-inf", "nan"):
            flat[name] = float(value)
    return flat


def record(case, system: str, metrics: dict, status: str, error: str, wall_time: float, worker: str) -> dict:
    return {"case": case.id, "system": system, "sample": case.sample, "grid_point": case.grid_point,
            "seed": case.seed, "values": dict(case.values), "metrics": metrics, "status": status,
            "error": error, "wall_time_s": wall_time, "worker": worker}


class Journal:
    """The records of one sweep folder (see the module doc); `resume` keeps the records already there."""

    def __init__(self, folder, fingerprint: str, identity: dict, resume: bool):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / JOURNAL
        ident_path = self.folder / IDENTITY
        check_folder(self.folder, fingerprint, resume)
        self.records = load_journal(self.path) if resume else {}
        if not resume:
            self.path.write_text("")
        ident_path.write_text(json.dumps({**identity, "fingerprint": fingerprint}, indent=2))
        self._last_table = 0.0

    def add(self, rec: dict) -> None:
        self.records[rec["case"]] = rec
        with open(self.path, "a") as f:
            f.write(json.dumps(json_safe(rec)) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if time.monotonic() - self._last_table > 2.0:
            self.write_table()

    def write_table(self) -> Path:
        self._last_table = time.monotonic()
        return write_table(self.folder, self.records)


class SweepFolderError(ValueError):
    """The output folder does not fit the sweep: it holds another sweep, or results without --resume."""


def check_folder(folder, fingerprint: str, resume: bool) -> None:
    """SweepFolderError unless `folder` can take this sweep: new or empty, or (resume) a folder of this sweep."""
    folder = Path(folder)
    ident_path, journal = folder / IDENTITY, folder / JOURNAL
    if ident_path.is_file():
        old = json.loads(ident_path.read_text())
        if resume and old.get("fingerprint") != fingerprint:
            raise SweepFolderError(f"{folder}: holds another sweep ({old.get('sweep_file')}, fingerprint "
                                   f"{old.get('fingerprint')}, this one {fingerprint}); the sweep file, a system "
                                   "file or the FMUs changed, so its results cannot be resumed")
        if not resume and journal.is_file() and journal.stat().st_size:
            raise SweepFolderError(f"{folder}: holds the results of a sweep already; pass --resume to run only "
                                   "its missing cases, or choose another --out")
    elif resume and journal.is_file():
        raise SweepFolderError(f"{folder}: has {JOURNAL} but no {IDENTITY}; not a sweep folder to resume")


def load_journal(path) -> dict[int, dict]:
    """The records of a journal by case id; a last line cut by an interruption is ignored."""
    records = {}
    path = Path(path)
    if not path.is_file():
        return records
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        rec["metrics"] = {k: float(v) for k, v in rec["metrics"].items()}
        records[rec["case"]] = rec
    return records


def columns(records: dict[int, dict]) -> list[str]:
    """The table's columns: FIRST, the drawn values (file order), the metrics (sorted), LAST."""
    values, metrics = {}, set()
    for rec in records.values():
        values.update(dict.fromkeys(rec["values"]))
        metrics.update(rec["metrics"])
    return FIRST + list(values) + sorted(metrics) + LAST


def rows(records: dict[int, dict]) -> tuple[list[str], list[list]]:
    """(header, rows sorted by case id); a metric a case lacks is NaN."""
    header = columns(records)
    table = []
    for cid in sorted(records):
        rec = records[cid]
        flat = {**{k: rec[k] for k in FIRST + LAST}, **rec["values"]}
        table.append([flat.get(c, rec["metrics"].get(c, math.nan)) for c in header])
    return header, table


def write_table(folder, records: dict[int, dict]) -> Path:
    """DIR/cases.csv (atomically replaced), and DIR/cases.parquet when pyarrow is installed."""
    folder = Path(folder)
    header, table = rows(records)
    tmp = folder / (TABLE + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows([[repr(c) if isinstance(c, float) else c for c in row] for row in table])
    os.replace(tmp, folder / TABLE)
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return folder / TABLE
    columns_data = {name: [row[j] for row in table] for j, name in enumerate(header)}
    pyarrow.parquet.write_table(pyarrow.table(columns_data), folder / PARQUET)
    return folder / TABLE


def read_table(path) -> tuple[list[str], list[dict]]:
    """(header, rows as dicts) of a cases.csv, numbers as floats."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        out = []
        for row in reader:
            out.append({k: _parse(v) for k, v in row.items()})
        return reader.fieldnames or [], out


def _parse(text: str):
    try:
        return float(text)
    except ValueError:
        return text
