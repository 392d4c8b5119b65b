"""`flexsat demo`: the main job with no argument. Builds the FMUs, runs the default model-fidelity validation
(cosim/validation.py) into DIR, prints the headline table, the verdict and where the report is."""
from __future__ import annotations

from flexsat.app import exit_codes
from flexsat.app.validation import Validation
from flexsat.app.validation_config import ValidationConfig
from .validate import summary_lines


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the default validation end to end and print the headline table")
    p.add_argument("--out", default="flexsat-demo", metavar="DIR", help="output folder (default: flexsat-demo)")
    p.set_defaults(run=run)


def run(args) -> int:
    out = exit_codes.output_dir(args.out)
    print("flexsat demo: the paper's satellite (Table I), ROM and Exudyn truth plant as FMUs, PD, NMPC and "
          "NARX-NND designed (NARX: trained) on the ROM, the paper's disturbances, through the co-simulation "
          "master ...", flush=True)
    report, metrics = Validation(ValidationConfig(), out).execute()
    print(summary_lines(report, metrics, out))
    return 0
