"""`flexsat build-fmus --out DIR [--config FILE] [--only NAME...] [--seed N]`: build the project's FMI 2.0
co-simulation FMUs (fmus/build.py) with a parameter set, one file DIR/<name>.fmu each, validated with fmpy.

Without --only: every registered FMU that needs no design step. An FMU whose controller has a design step
(narx_controller: trained on the ROM of the parameter set, about 30 s) is built when named in --only; its design
files go to DIR/<name>-design/, seeded by --seed."""
from __future__ import annotations

import sys

from flexsat.app import exit_codes
from flexsat.fmus import registry

from .common import add_config_argument, load_params


HELP = "build the FMI 2.0 co-simulation FMUs (ROM plant, PD controller, ...)"


def register(p) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for the .fmu files")
    add_config_argument(p)
    designed = [n for n in registry.fmu_names(with_design=True) if n not in registry.fmu_names()]
    p.add_argument("--only", nargs="+", metavar="NAME",
                   help=f"build only these (default: {', '.join(registry.fmu_names())}; with a design step "
                        f"first: {', '.join(designed) or 'none'})")
    p.add_argument("--seed", type=int, default=0, help="seed of the design steps (default 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.fmus.build import FMUBuildError, design_and_build

    known = registry.fmu_names(with_design=True)
    names = args.only or registry.fmu_names()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise exit_codes.UsageError(f"--only {unknown[0]}: unknown FMU; known: {', '.join(known)}")
    params = load_params(args.config)
    out = exit_codes.output_dir(args.out)
    failed = 0
    for name in names:
        spec = registry.fmu(name)
        if spec.design:
            print(f"{name}: design step {spec.design} (seed {args.seed}) ...", flush=True)
        try:
            print(f"{name}: {design_and_build(name, out, params, args.seed)}")
        except FMUBuildError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            failed += 1
    return exit_codes.INCOMPLETE if failed else exit_codes.OK
