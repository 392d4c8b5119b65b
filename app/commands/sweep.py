"""`flexsat sweep SWEEP.toml --out DIR`: a parameter or Monte Carlo sweep on Dask (docs/sweeps.md).

Checks the sweep file and its system files before anything runs (exit 2 with every problem listed), builds the
FMUs once, runs the cases on a LocalCluster of `--workers` processes or on the cluster of `--scheduler`, with a
progress bar (cases done, failed, time left), writes DIR/cases.csv (and cases.parquet with pyarrow) as cases
finish, then DIR/report.html, and prints a summary. Exit code (app/exit_codes.py) 0 when every case ran, 3 when
a case failed (its error is in cases.csv; the others ran), 2 on bad input (the sweep file, a system file, the
options, an --out folder of another sweep), 130 on an interrupt (the finished cases stay on disk: --resume).
Dask is imported here only, when the command runs.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

from flexsat.app import exit_codes

from .common import ProgressBar, format_table


HELP = "parameter / Monte Carlo sweep of a system file, on Dask (local processes or a cluster)"


def register(p) -> None:
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (docs/sweeps.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: cases.csv, report.html")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the core count); ignored with --scheduler")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="an existing Dask scheduler: tcp://host:port or a scheduler file")
    p.add_argument("--resume", action="store_true", help="run only the cases of DIR without a result")
    p.add_argument("--keep-runs", action="store_true",
                   help="keep each case's run folder (results.csv, summary.json) in DIR/runs/case-<id>")
    p.set_defaults(run=run)


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "left ?"
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"left {minutes}m{secs:02d}s" if minutes else f"left {secs}s"


def run(args) -> int:
    from flexsat.app.sweep_report import write_report
    from flexsat.cosim.sweep.execution import connect, run_sweep
    from flexsat.cosim.sweep.plan import make_plan
    from flexsat.cosim.sweep.results import SweepFolderError, check_folder

    if args.workers is not None and args.workers < 1:
        raise exit_codes.UsageError(f"--workers {args.workers}: must be at least 1")
    plan = make_plan(args.sweep)
    out = exit_codes.output_dir(args.out)
    try:
        check_folder(out, plan.fingerprint, args.resume)     # before a cluster starts
    except SweepFolderError as exc:
        raise exit_codes.UsageError(f"--out {exc}") from None
    where = args.scheduler or f"a local cluster of {args.workers or 'one process per core'} worker(s)"
    print(f"{args.sweep}: {len(plan.cases)} cases on {len(plan.systems)} system(s), on {where}")
    bar = ProgressBar(f"flexsat sweep {Path(args.sweep).name}")
    try:
        with connect(args.scheduler, args.workers) as client:
            outcome = run_sweep(plan, args.out, client, resume=args.resume, keep_runs=args.keep_runs,
                                progress=lambda k, n, failed, left: bar(k, n, f"failed {failed}",
                                                                       _duration(left)))
    finally:
        bar.close()
    report = write_report(plan, outcome.records, Path(args.out))
    print(f"{len(outcome.records)} cases ({outcome.ran} run now), {len(outcome.failed)} failed")
    rows = summary_rows(outcome.records)
    if rows:
        print(format_table(["system", "metric", "min", "median", "max"], rows))
    for rec in sorted(outcome.failed, key=lambda r: r["case"])[:10]:
        print(f"failed: case {rec['case']}: {rec['error']}", file=sys.stderr)
    print(f"results: {outcome.table}, {report}")
    return exit_codes.INCOMPLETE if outcome.failed else exit_codes.OK


def summary_rows(records: dict) -> list[list]:
    """min / median / max of the headline metrics (tip RMS and peak, control effort) per system."""
    import numpy as np

    rows = []
    ok = [r for r in records.values() if r["status"] == "ok"]
    for system in sorted({r["system"] for r in ok}):
        mine = [r for r in ok if r["system"] == system]
        names = sorted({m for r in mine for m in r["metrics"]
                        if m.endswith((".rms_m", ".peak_m")) or m == "control.effort_rms"})
        for name in names:
            x = np.array([r["metrics"].get(name, math.nan) for r in mine])
            x = x[np.isfinite(x)]
            if x.size:
                rows.append([system, name, float(x.min()), float(np.median(x)), float(x.max())])
    return rows
