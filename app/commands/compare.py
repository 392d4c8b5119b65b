"""`flexsat compare [--config FILE] --out DIR [--reduced] [--workers N] [--scheduler ADDRESS] [--fresh]`: the
paper's Section V as one command (app/compare.py, docs/compare.md): every controller on the nominal and the
perturbed truth under the paper's three disturbances, a robustness sweep over the uncertainty set, the paper's
claims against our measurements. Writes DIR/report.html and DIR/metrics.json. FLEXSAT_REDUCED=1 (or --reduced):
2 s runs, the impulse only, a sweep of 2 samples. Exit code 0 when everything ran (a claim that does not hold is
a finding, not a failure), 3 when a sweep case failed (its error is in the report; the rest ran)."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from flexsat.app import exit_codes

from .common import add_cache_arguments, format_table

HELP = "the paper's Section V: every controller on the nominal and perturbed truth, a robustness sweep, the claims"


def register(p) -> None:
    p.add_argument("--config", metavar="FILE", help="compare configuration (TOML, docs/compare.md); default: built in")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: report.html, metrics.json")
    p.add_argument("--reduced", action="store_true",
                   help="2 s runs, the impulse only, 2 sweep samples (also FLEXSAT_REDUCED=1)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local Dask worker processes of the sweep (default: the configuration's, else the core count)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the sweep on an existing Dask scheduler: tcp://host:port or a scheduler file")
    add_cache_arguments(p)
    p.set_defaults(run=run)


def headline(metrics: dict) -> str:
    rows = []
    for kind, loop in metrics["closed_loop"].items():
        for ctrl, entry in loop.items():
            n, p = entry["truth"], entry["truth_perturbed"]
            rows.append([kind, ctrl, n["rms_tip_m"] * 1e3, p["rms_tip_m"] * 1e3, n["rms_voltage_v"],
                         100 * n["saturation_fraction"]])
    return format_table(["disturbance", "controller", "RMS tip nominal [mm]", "RMS tip perturbed [mm]",
                         "RMS voltage nominal [V]", "saturated nominal [%]"], rows)


def run(args) -> int:
    from flexsat.app.compare import Comparison
    from flexsat.app.compare_config import load_config

    if args.workers is not None and args.workers < 1:
        raise exit_codes.UsageError(f"--workers {args.workers}: must be at least 1")
    config = load_config(args.config)
    if args.reduced or os.environ.get("FLEXSAT_REDUCED") == "1":
        config = config.reduced()
    sweep = dataclasses.replace(config.sweep, workers=args.workers or config.sweep.workers,
                                scheduler=args.scheduler or config.sweep.scheduler)
    config = dataclasses.replace(config, sweep=sweep)
    out = exit_codes.output_dir(Path(args.out))
    comparison = Comparison(config, out, fresh=args.fresh, fmu_dir=args.fmu_cache)
    _, metrics = comparison.execute()
    note = comparison.cache_note()
    if note:
        print(note)
    print(headline(metrics))
    claims = metrics["claims"]
    held = sum(c["verdict"] == "holds" for c in claims)
    print(f"paper claims: {held} of {len(claims)} hold (the table in the report says which and by how much)")
    failed = (metrics.get("sweep") or {}).get("failed", [])
    for line in failed[:10]:
        print(f"sweep: failed {line}")
    print(f"report: {out / 'report.html'}\nmetrics: {out / 'metrics.json'}")
    return exit_codes.INCOMPLETE if failed else exit_codes.OK
