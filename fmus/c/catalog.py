"""The C FMUs flexsat builds: name -> model spec (fmus/c/build.py builds them).

    build_c(name, out_dir, params=None, design=None) -> Path of out_dir/<name>.fmu

An FMU whose controller has a design step in the registry (fmus/registry.py; narx_controller: the trained network)
is built from that step's files, `design` = {file name: path}; its spec function takes them as second argument.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from flexsat.core import params as parameters

from .. import registry
from .build import CFMUBuildError, ModelSpec, build_c_fmu
from .lqg_controller_spec import lqg_controller_spec
from .nmpc_controller_spec import nmpc_controller_spec
from .pd_controller_spec import pd_controller_spec
from .ppf_controller_spec import ppf_controller_spec
from .rom_plant_spec import rom_plant_spec


def _narx_controller_spec(params, design):
    from .narx_controller_spec import narx_controller_spec    # imports torch: only when it is built
    return narx_controller_spec(params, design)


C_FMUS: dict[str, Callable[..., ModelSpec]] = {
    "rom_plant": rom_plant_spec,
    "pd_controller": pd_controller_spec,
    "nmpc_controller": nmpc_controller_spec,
    "lqg_controller": lqg_controller_spec,
    "ppf_controller": ppf_controller_spec,
    "narx_controller": _narx_controller_spec,
}


def needs_design(name: str) -> bool:
    """True if C FMU `name` is built from the files of its controller's design step."""
    return bool(registry.fmu(name).design)


def c_fmu_names(with_design: bool = False) -> list[str]:
    """The C FMUs built from a parameter set alone, or (with_design) also those that need a design step first."""
    return [n for n in C_FMUS if with_design or not needs_design(n)]


def build_c(name: str, out_dir: str | Path, params: parameters.SatelliteParams | None = None,
            design: dict[str, Path] | None = None, **options) -> Path:
    if name not in C_FMUS:
        raise CFMUBuildError(f"no C build of FMU {name!r}; C FMUs: {', '.join(C_FMUS)}")
    if needs_design(name):
        if design is None:
            raise CFMUBuildError(f"C FMU {name!r} is built from the files of its design step "
                                 f"{registry.fmu(name).design} (build_c(..., design=...); flexsat build-fmus "
                                 f"--language c --only {name} runs it)")
        spec = C_FMUS[name](params, design)
    else:
        spec = C_FMUS[name](params)
    return build_c_fmu(spec, out_dir, **options)
