"""`flexsat validate [--config FILE] --out DIR [--reduced] [--fresh]`: the model-fidelity validation report
(app/validation.py). The FMUs and the controllers' designs come from the FMU cache when their sources,
parameters and seed are unchanged (cosim/resolve.py); --fresh rebuilds them."""
from __future__ import annotations

from pathlib import Path

from flexsat.app import exit_codes

from .common import add_cache_arguments, format_table

HELP = "hold the ROM-based design against the FE truth: report.html, metrics.json"


def register(p) -> None:
    p.add_argument("--config", metavar="FILE", help="validation configuration (TOML); default: built in")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--reduced", action="store_true", help="shorter runs of the same checks")
    add_cache_arguments(p)
    p.set_defaults(run=run)


def execute(config, out: Path, args) -> int:
    """Run the validation `config` into `out` with the cache arguments of `args`, print its summary;
    exit code 0 when every check passed, 1 (exit_codes.CHECK_FAILED) otherwise."""
    from flexsat.app.validation import Validation

    out = exit_codes.output_dir(out)
    validation = Validation(config, out, fresh=args.fresh, fmu_dir=args.fmu_cache)
    report, metrics = validation.execute()
    note = validation.cache_note()
    if note:
        print(note)
    print(summary_lines(report, metrics, out))
    return exit_codes.OK if report.passed else exit_codes.CHECK_FAILED


def headline(metrics: dict) -> str:
    rows = []
    for ctrl, entry in metrics.get("closed_loop", {}).items():
        for plant in ("rom", "truth"):
            e = entry[plant]
            rows.append([ctrl, plant, e["rms_tip_m"] * 1e3, e["peak_tip_m"] * 1e3, e["reduction_percent"],
                         e["settling_time_s"]])
    return format_table(["controller", "plant", "RMS tip [mm]", "peak tip [mm]", "reduction [%]",
                         "settling [s]"], rows)


def summary_lines(report, metrics: dict, out: Path) -> str:
    """Headline table, verdict with every failed check, and the paths of the report and the metrics."""
    failed = [c for c in report.checks if not c.passed]
    return "\n".join([headline(metrics),
                      f"{len(report.checks) - len(failed)} of {len(report.checks)} checks passed"
                      + "".join(f"\n  FAIL {c.name}: {c.value:.4g} {c.unit} (limit {c.limit:.4g})" for c in failed),
                      f"report: {out / 'report.html'}", f"metrics: {out / 'metrics.json'}"])


def run(args) -> int:
    from flexsat.app.validation_config import load_config

    config = load_config(args.config)         # the whole configuration, before the first run
    return execute(config.reduced() if args.reduced else config, Path(args.out), args)
