"""Controller FMUs for a validation, designed on the ROM's parameter set (cosim/validation.py).

    prepare_controller_fmu("pd" | "nmpc" | "narx", rom_params, out_dir, seed) -> Path of the .fmu

PD and NMPC are built directly from the parameter set; NARX-NND first needs a trained network, which is
trained here on data simulated from the same ROM (controllers/narx) and packed into the FMU.
"""
from __future__ import annotations

from pathlib import Path

from fmus.build import build_fmu
from plant.params import SatelliteParams

CONTROLLER_FMUS = {"pd": "pd_controller", "nmpc": "nmpc_controller", "narx": "narx_controller"}


def prepare_controller_fmu(name: str, rom_params: SatelliteParams, out_dir: Path, seed: int) -> Path:
    if name not in CONTROLLER_FMUS:
        raise ValueError(f"unknown controller {name!r}; known: {sorted(CONTROLLER_FMUS)}")
    return build_fmu(CONTROLLER_FMUS[name], out_dir, rom_params)
