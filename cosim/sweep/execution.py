"""The cases of a sweep on a Dask cluster (docs/sweeps.md, "Running on a cluster").

    with connect(workers=2) as client:             # LocalCluster: 2 processes, 1 thread each
        outcome = run_sweep(plan, "out/sweep", client)

`run_sweep` installs the plan's FMUs on every worker, present and future (a Dask worker plugin: each file is
written under the worker's FMU cache, cosim/resolve.py, at its cache-relative path, unless already there), then
submits the cases that have no record yet and writes each record to the journal as its case finishes
(results.py). A case runs `cosim.runner.run_system` on its open-loop twin (when the system has one) and then on its own
system file against that twin, in a scratch folder (`DIR/runs/case-<id>` with keep_runs; the twin in its
`open_loop/`); a failed twin leaves the case's own metrics without reductions. A case that fails or raises is a record with status "failed" and its
error. A worker that dies is replaced (the nanny restarts it) and the scheduler re-runs its case elsewhere, up
to `distributed.scheduler.allowed-failures` times (Dask's default 3) before the case is recorded as failed.
Cases in one worker process run one at a time (pythonfmu FMUs share the worker's interpreter).
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from distributed import Client, LocalCluster, as_completed, get_worker
from distributed.diagnostics.plugin import WorkerPlugin
from scipy.io import loadmat

from flexsat.cosim.resolve import cache_dir
from flexsat.cosim.runner import run_system

from . import results
from .plan import TWIN_FILE, SweepPlan, write_documents
from .sampling import Case

_ONE_CASE_AT_A_TIME = threading.Lock()


class FmuInstaller(WorkerPlugin):
    """Writes the sweep's FMUs into each worker's FMU cache (see the module doc)."""

    name = "flexsat-fmus"

    def __init__(self, files: dict[str, bytes]):
        self.files = files

    def setup(self, worker=None) -> None:
        install_fmus(self.files)


def install_fmus(files: dict[str, bytes], root=None) -> Path:
    """Each cache-relative path of `files` written under the FMU cache unless already there; the cache."""
    root = cache_dir(root)
    for relative, data in files.items():
        target = root / relative
        if target.is_file() and target.stat().st_size == len(data):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".ship-")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, target)             # atomic: a concurrent case sees no half-written FMU
    return root


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs for one case: the case, its system tables, and its FMUs in the cache."""
    case: Case
    system: str
    main: dict
    twin: dict | None
    fmus: dict                              # (document, FMU instance) -> cache-relative path
    keep_dir: str | None                    # the case's run folder to keep, else a scratch folder


def case_tasks(plan: SweepPlan, cases: list[Case], keep_root: Path | None) -> list[CaseTask]:
    tasks = []
    for case in cases:
        main, twin = plan.documents(case)
        keep = str(Path(keep_root) / f"case-{case.id:05d}") if keep_root else None
        tasks.append(CaseTask(case, plan.systems[case.system].name, main, twin,
                              plan.shipped_references(case), keep))
    return tasks


def worker_name() -> str:
    try:
        return str(get_worker().name)
    except ValueError:                      # not on a Dask worker
        return f"{socket.gethostname()}:{os.getpid()}"


def run_case(task: CaseTask) -> dict:
    """One case on this process (a Dask worker or not): the record of results.py; never raises."""
    with _ONE_CASE_AT_A_TIME:
        start = time.perf_counter()
        folder = Path(task.keep_dir) if task.keep_dir else Path(tempfile.mkdtemp(prefix="flexsat-case-"))
        metrics, status, error = {}, "failed", ""
        try:
            root = cache_dir()
            references = {key: root / relative for key, relative in task.fmus.items()}
            missing = sorted({str(p) for p in references.values() if not p.is_file()})
            if missing:
                raise FileNotFoundError(f"the sweep's FMUs are not in this worker's cache: {missing}")
            system_file = write_documents(folder, task.main, task.twin, references)
            reference, errors = None, []
            if task.twin is not None:
                twin, error = _run(folder / TWIN_FILE, folder / "open_loop")
                if error:
                    errors.append(f"open-loop twin: {error}")
                else:
                    reference = twin.out_dir
            outcome, error = _run(system_file, folder, reference)
            if error:
                errors.insert(0, error)
            metrics = results.flatten_metrics(outcome.summary["metrics"]) if outcome else {}
            status, error = ("failed", "; ".join(errors)) if errors else ("ok", "")
        except Exception as exc:  # noqa: BLE001 - any error of one case is that case's result
            error = f"{type(exc).__name__}: {exc}"
        finally:
            if not task.keep_dir:
                shutil.rmtree(folder, ignore_errors=True)
        return results.record(task.case, task.system, metrics, status, error, time.perf_counter() - start,
                              worker_name())


def _run(system_file: Path, folder: Path, reference: Path | None = None):
    """(outcome, "") of one run_system call, (outcome, its failure) when the run failed, (None, the failure and
    the exception) when run_system raised."""
    try:
        outcome = run_system(system_file, folder, reference_dir=reference, twin=False)
    except Exception as exc:  # noqa: BLE001 - reported as the case's error
        return None, "; ".join(m for m in (_failure_message(folder), f"{type(exc).__name__}: {exc}") if m)
    return outcome, "" if outcome.result.ok else outcome.result.message


def _failure_message(folder: Path) -> str:
    """The failure a run folder's results.mat records (written even when the run raised afterwards), or ""."""
    path = folder / "results.mat"
    if not path.is_file():
        return ""
    try:
        status = json.loads(str(loadmat(path)["metadata_json"][0]))["status"]
    except (OSError, ValueError, KeyError, IndexError):
        return ""
    return "" if status.get("status") == "completed" else str(status.get("message", ""))


@dataclass
class SweepOutcome:
    records: dict[int, dict]                # every record of the folder, by case id
    ran: int                                # cases run by this call (the rest came from the journal)
    table: Path

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records.values() if r["status"] != "ok"]


def run_sweep(plan: SweepPlan, out_dir, client: Client, resume: bool = False, keep_runs: bool = False,
              progress=None) -> SweepOutcome:
    """Run the plan's cases that have no record in `out_dir` on `client`'s cluster (see the module doc).

    progress(done, total, failed, seconds_left) is called after every finished case (seconds_left: None
    before the first). Records are on disk as they arrive; on KeyboardInterrupt the pending cases are
    cancelled, the table is written and the interrupt propagates."""
    out = Path(out_dir).resolve()
    identity = {"sweep_file": str(plan.spec.path), "cases": len(plan.cases),
                "systems": [str(p) for p in plan.spec.systems]}
    journal = results.Journal(out, plan.fingerprint, identity, resume)
    pending = [c for c in plan.cases if c.id not in journal.records]
    total, done = len(plan.cases), len(plan.cases) - len(pending)
    failed = sum(r["status"] != "ok" for r in journal.records.values())
    if progress:
        progress(done, total, failed, None)
    futures = []
    try:
        if pending:
            client.register_plugin(FmuInstaller(plan.shipment))
            tasks = case_tasks(plan, pending, out / "runs" if keep_runs else None)
            futures = client.map(run_case, tasks, pure=False)
            by_future = dict(zip(futures, pending))
            start = time.monotonic()
            for n, future in enumerate(as_completed(futures), 1):
                try:
                    rec = future.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker after the allowed retries
                    rec = results.record(by_future[future], plan.systems[by_future[future].system].name, {},
                                         "failed", f"{type(exc).__name__}: {exc}", 0.0, "")
                future.release()
                journal.add(rec)
                done += 1
                failed += rec["status"] != "ok"
                if progress:
                    left = (time.monotonic() - start) / n * (len(pending) - n)
                    progress(done, total, failed, left)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise
    finally:
        table = journal.write_table()
    return SweepOutcome(journal.records, len(pending), table)


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None):
    """A Dask client, closed on exit: of the existing scheduler `scheduler` (an address tcp://host:port or a
    scheduler file), else of a new LocalCluster of `workers` processes (default: the core count), one thread
    each, closed with it."""
    if scheduler:
        client = Client(scheduler_file=scheduler) if Path(scheduler).is_file() else Client(scheduler)
        with client:
            yield client
        return
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield client
