"""`flexsat validate [--config FILE] --out DIR`: the model-fidelity validation report (cosim/validation.py)."""
from __future__ import annotations

from pathlib import Path

from flexsat.app import exit_codes
from flexsat.app.validation import Validation
from flexsat.app.validation_config import load_config
from .common import format_table


def register(sub) -> None:
    p = sub.add_parser("validate", help="hold the ROM-based design against the FE truth: report.html, metrics.json")
    p.add_argument("--config", metavar="FILE", help="validation configuration (TOML); default: built in")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--reduced", action="store_true", help="shorter runs of the same checks")
    p.set_defaults(run=run)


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
    config = load_config(args.config)         # the whole configuration, before the first run
    out = exit_codes.output_dir(args.out)
    report, metrics = Validation(config.reduced() if args.reduced else config, out).execute()
    print(summary_lines(report, metrics, out))
    return exit_codes.OK if report.passed else exit_codes.CHECK_FAILED
