"""`flexsat demo [--out DIR] [--fresh]`: the main job with no argument. Builds the FMUs (or reuses them, and the
NARX design, from the FMU cache), runs the default model-fidelity validation (app/validation.py) into DIR,
prints the headline table, the verdict and where the report is."""
from __future__ import annotations

from pathlib import Path

from .common import add_cache_arguments
from .validate import execute


HELP = "run the default validation end to end and print the headline table"


def register(p) -> None:
    p.add_argument("--out", default="flexsat-demo", metavar="DIR", help="output folder (default: flexsat-demo)")
    add_cache_arguments(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.app.validation_config import ValidationConfig

    print("flexsat demo: the paper's satellite (Table I), ROM and Exudyn truth plant as FMUs, PD, NMPC and "
          "NARX-NND designed (NARX: trained) on the ROM, the paper's disturbances, through the co-simulation "
          "master ...", flush=True)
    execute(ValidationConfig(), Path(args.out), args)
    return 0
