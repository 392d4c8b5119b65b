"""`flexsat run SYSTEM.toml --out DIR`: co-simulate a system file (docs/cosim.md) or an SSP archive (docs/ssp.md).

Checks the options and the system before anything runs (exit 2 with every problem listed), runs it with a
progress bar on a terminal, prints a summary table and writes DIR/results.csv, DIR/results.mat and
DIR/summary.json. Exit code (app/exit_codes.py) 0 when the run (and its open-loop twin) completed, 3 when it
could not complete (results up to the failing step are kept), 130 when interrupted (Ctrl-C: stops after the
current step, rows so far kept).
"""
from __future__ import annotations

import sys

from flexsat.app import exit_codes

from .common import ProgressBar, add_fmu_cache_argument, format_table

HELP = "co-simulate a system description file (FMUs, connections, scenario)"


def register(p) -> None:
    p.add_argument("system", metavar="SYSTEM.toml", help="system description file, or an SSP 1.0 archive (.ssp)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for results and summary.json")
    add_fmu_cache_argument(p)
    p.add_argument("--reference", metavar="DIR", default=None,
                   help="an earlier open-loop run folder to compute the reductions against (instead of the "
                        "system's metrics.open_loop twin)")
    p.set_defaults(run=run)


def summary_rows(summary: dict) -> list[list]:
    m = summary["metrics"]
    rows = []
    if "tip_headline" in m:
        h = m["tip_headline"]
        rows.append([f"RMS tip, worst beam ({h['worst']}) [mm]", h["rms_m"] * 1e3])
        if "reduction_rms_percent" in h:
            rows.append(["RMS tip reduction vs open loop, worst beam [%]", h["reduction_rms_percent"]])
    for name, e in m.get("tip", {}).items():
        rows.append([f"{name} RMS [mm]", e["rms_m"] * 1e3])
        rows.append([f"{name} peak [mm]", e["peak_m"] * 1e3])
        rows.append([f"{name} settling into +-{e['settling_band_m'] * 1e3:g} mm [s]", e["settling_time_s"]])
        for key, label in (("reduction_rms_percent", "RMS reduction"), ("reduction_peak_percent",
                                                                         "peak reduction")):
            if key in e:
                rows.append([f"{name} {label} vs open loop [%]", e[key]])
    if "control" in m:
        rows.append(["control effort (RMS, summed channels)", m["control"]["effort_rms"]])
        rows.append(["saturation time [s]", m["control"]["saturation_time_s"]])
    if "attitude" in m:
        rows.append(["attitude error RMS [mrad]", m["attitude"]["rms_rad"] * 1e3])
        rows.append(["attitude error peak [mrad]", m["attitude"]["peak_rad"] * 1e3])
    return rows


def run(args) -> int:
    from flexsat.cosim.runner import run_system

    out = exit_codes.output_dir(args.out)
    if args.reference is not None:
        exit_codes.input_folder(args.reference, "--reference", "results.csv")
    bar = ProgressBar(f"flexsat run {args.system}")
    try:
        outcome = run_system(args.system, out, fmu_dir=args.fmu_cache, progress=bar,
                             reference_dir=args.reference)
    finally:
        bar.close()
    for warning in outcome.summary["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    for note in outcome.result.notes:
        print(f"note: {note}", file=sys.stderr)
    result = outcome.result
    print(f"{outcome.summary['system']}: {result.message} "
          f"({result.wall_time:.2f} s wall, {result.rejections} rejected steps)")
    if outcome.reference is not None and not outcome.reference.ok:
        print(f"open-loop twin failed: {outcome.reference.result.message}", file=sys.stderr)
    rows = summary_rows(outcome.summary)
    if rows:
        print(format_table(["metric", "value"], rows))
    print(f"results: {outcome.out_dir / 'results.csv'}, {outcome.out_dir / 'results.mat'}, "
          f"{outcome.out_dir / 'summary.json'}")
    if outcome.interrupted:
        print(f"flexsat run: interrupted at t = {result.time:.6g} s; {result.steps + 1} rows kept in "
              f"{outcome.out_dir / 'results.csv'}", file=sys.stderr)
        return exit_codes.INTERRUPTED
    if not result.ok:
        print(f"flexsat run: failed at {result.message}", file=sys.stderr)
    return exit_codes.OK if outcome.ok else exit_codes.INCOMPLETE
