"""`flexsat build-fmus --out DIR [--config FILE] [--language python|c] [--fmi-version 2|3] [--only NAME...]
[--seed N]`: build the project's co-simulation FMUs (fmus/build.py) with a parameter set, one file DIR/<name>.fmu
each, validated with fmpy.

--language python (default): pythonfmu FMUs; the importing side needs Python (docs/fmus.md). Without --only:
every registered FMU that needs no design step. An FMU whose controller has a design step (narx_controller:
trained on the ROM of the parameter set, about 30 s) is built when named in --only; its design files go to
DIR/<name>-design/, seeded by --seed.
--language c: C FMUs of the ROM plant and the PD, NMPC, LQG and PPF controllers (fmus/c/catalog.py), with
linux64 and win64 binaries and their sources; nothing Python at run time; with --only narx_controller also the
NARX controller, after its design step (as above; the trained network goes into the FMU's
resources/narx_model.bin, adaptation off). Without gcc it names what to install and exits with status 2;
without the mingw cross-compiler it builds linux64 binaries only and warns.
--fmi-version 3 (with --language c): FMI 3.0 co-simulation FMUs of the same models (an FMU has one FMI version:
build the FMI 2 and FMI 3 FMUs into two folders). The Python FMUs are FMI 2.0 only (pythonfmu)."""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

from flexsat.app import exit_codes
from flexsat.fmus import registry

from .common import add_config_argument, load_params


HELP = "build the FMI co-simulation FMUs (ROM plant, PD controller, ...)"


def register(p) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for the .fmu files")
    add_config_argument(p)
    p.add_argument("--language", choices=("python", "c"), default="python",
                   help="python: pythonfmu FMUs (default); c: C FMUs of rom_plant, pd_controller, nmpc_controller, "
                        "lqg_controller and ppf_controller (and, with --only, narx_controller) that need no Python "
                        "(linux64 + win64 binaries and sources)")
    p.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help="FMI version of the C FMUs: 2 (default) or 3 (--language c only; one FMU per version)")
    designed = [n for n in registry.fmu_names(with_design=True) if n not in registry.fmu_names()]
    p.add_argument("--only", nargs="+", metavar="NAME",
                   help=f"build only these (default: {', '.join(registry.fmu_names())}; with a design step "
                        f"first: {', '.join(designed) or 'none'})")
    p.add_argument("--seed", type=int, default=0, help="seed of the design steps (default 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.language == "c":
        return _run_c(args)
    if args.fmi_version != 2:
        raise exit_codes.UsageError("--fmi-version 3 needs --language c: the Python FMUs (pythonfmu) are FMI 2.0 only")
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


def _run_c(args) -> int:
    from fmpy.validation import validate_fmu

    from flexsat.fmus.c.build import CFMUBuildError, CompilerMissing
    from flexsat.fmus.c.catalog import build_c, c_fmu_names, needs_design

    known = c_fmu_names(with_design=True)
    names = args.only or c_fmu_names()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"no C build of FMU {unknown[0]!r}; C FMUs: {', '.join(known)}")
    params = load_params(args.config)
    failed = 0
    for name in names:
        try:
            design = None
            if needs_design(name):
                spec = registry.fmu(name)
                print(f"{name}: design step {spec.design} (seed {args.seed}) ...", flush=True)
                design = spec.design_step()(params, Path(args.out) / f"{name}-design", args.seed)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                path = build_c(name, args.out, params, design=design, fmi_version=args.fmi_version)
            for w in caught:
                print(f"{name}: warning: {w.message}", file=sys.stderr)
            problems = validate_fmu(str(path))
            if problems:
                raise CFMUBuildError(f"{path} does not validate:\n" + "\n".join(problems))
            print(f"{name}: {path}")
        except CompilerMissing as exc:
            print(f"error: {exc}", file=sys.stderr)
            return exit_codes.USAGE
        except CFMUBuildError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            failed += 1
    return exit_codes.INCOMPLETE if failed else exit_codes.OK
