"""`flexsat build-fmus --out DIR [--config FILE] [--language python|c] [--only NAME...]`: build the project's
FMI 2.0 co-simulation FMUs with a parameter set, one file DIR/<name>.fmu each, validated with fmpy.

--language python (default): pythonfmu FMUs of every block (fmus/build.py); the importing side needs Python.
--language c: C FMUs of the ROM plant and the PD controller (fmus/c/), with linux64 and win64 binaries and their
sources; nothing Python at run time. Without gcc it names what to install and exits with status 2; without the
mingw cross-compiler it builds linux64 binaries only and warns.
"""
from __future__ import annotations

import sys
import warnings

from flexsat.fmus.build import FMUBuildError, build_fmu, fmu_names

from .common import add_config_argument, load_params


def register(sub) -> None:
    p = sub.add_parser("build-fmus", help="build the FMI 2.0 co-simulation FMUs (ROM plant, PD controller, ...)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for the .fmu files")
    add_config_argument(p)
    p.add_argument("--language", choices=("python", "c"), default="python",
                   help="python: pythonfmu FMUs of every block (default); c: C FMUs (rom_plant, pd_controller) "
                        "that need no Python")
    p.add_argument("--only", nargs="+", metavar="NAME", help=f"build only these (known: {', '.join(fmu_names())})")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.language == "c":
        return _run_c(args)
    names = args.only or fmu_names()
    unknown = [n for n in names if n not in fmu_names()]
    if unknown:
        raise ValueError(f"unknown FMU {unknown[0]!r}; known: {', '.join(fmu_names())}")
    params = load_params(args.config)
    failed = 0
    for name in names:
        try:
            print(f"{name}: {build_fmu(name, args.out, params)}")
        except FMUBuildError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


def _run_c(args) -> int:
    from fmpy.validation import validate_fmu

    from flexsat.fmus.c.build import CFMUBuildError, CompilerMissing
    from flexsat.fmus.c.catalog import build_c, c_fmu_names

    names = args.only or c_fmu_names()
    unknown = [n for n in names if n not in c_fmu_names()]
    if unknown:
        raise ValueError(f"no C build of FMU {unknown[0]!r}; C FMUs: {', '.join(c_fmu_names())}")
    params = load_params(args.config)
    failed = 0
    for name in names:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                path = build_c(name, args.out, params)
            for w in caught:
                print(f"{name}: warning: {w.message}", file=sys.stderr)
            problems = validate_fmu(str(path))
            if problems:
                raise CFMUBuildError(f"{path} does not validate:\n" + "\n".join(problems))
            print(f"{name}: {path}")
        except CompilerMissing as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except CFMUBuildError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0
