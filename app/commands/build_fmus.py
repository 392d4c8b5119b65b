"""`flexsat build-fmus --out DIR [--config FILE] [--only NAME...]`: build the project's FMI 2.0 co-simulation
FMUs (fmus/build.py) with a parameter set, one file DIR/<name>.fmu each, validated with fmpy."""
from __future__ import annotations

import sys

from flexsat.app import exit_codes
from flexsat.fmus.build import FMUBuildError, build_fmu, fmu_names

from .common import add_config_argument, load_params


def register(sub) -> None:
    p = sub.add_parser("build-fmus", help="build the FMI 2.0 co-simulation FMUs (ROM plant, PD controller, ...)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for the .fmu files")
    add_config_argument(p)
    p.add_argument("--only", nargs="+", metavar="NAME", help=f"build only these (known: {', '.join(fmu_names())})")
    p.set_defaults(run=run)


def run(args) -> int:
    names = args.only or fmu_names()
    unknown = [n for n in names if n not in fmu_names()]
    if unknown:
        raise exit_codes.UsageError(f"--only {unknown[0]}: unknown FMU; known: {', '.join(fmu_names())}")
    params = load_params(args.config)
    out = exit_codes.output_dir(args.out)
    failed = 0
    for name in names:
        try:
            print(f"{name}: {build_fmu(name, out, params)}")
        except FMUBuildError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            failed += 1
    return exit_codes.INCOMPLETE if failed else exit_codes.OK
