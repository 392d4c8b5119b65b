"""The C FMUs flexsat builds: name -> model spec (fmus/c/build.py builds them).

    build_c(name, out_dir, params=None) -> Path of out_dir/<name>.fmu
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from flexsat.core import params as parameters

from .build import CFMUBuildError, ModelSpec, build_c_fmu
from .lqg_controller_spec import lqg_controller_spec
from .nmpc_controller_spec import nmpc_controller_spec
from .pd_controller_spec import pd_controller_spec
from .ppf_controller_spec import ppf_controller_spec
from .rom_plant_spec import rom_plant_spec

C_FMUS: dict[str, Callable[[parameters.SatelliteParams | None], ModelSpec]] = {
    "rom_plant": rom_plant_spec,
    "pd_controller": pd_controller_spec,
    "nmpc_controller": nmpc_controller_spec,
    "lqg_controller": lqg_controller_spec,
    "ppf_controller": ppf_controller_spec,
}


def c_fmu_names() -> list[str]:
    return list(C_FMUS)


def build_c(name: str, out_dir: str | Path, params: parameters.SatelliteParams | None = None, **options) -> Path:
    if name not in C_FMUS:
        raise CFMUBuildError(f"no C build of FMU {name!r}; C FMUs: {', '.join(C_FMUS)}")
    return build_c_fmu(C_FMUS[name](params), out_dir, **options)
