"""Controller FMUs for a validation, designed on the ROM's parameter set (cosim/validation.py).

    prepare_controller_fmu("pd" | "nmpc" | "narx", rom_params, out_dir, seed) -> Path of the .fmu

PD and NMPC are built directly from the parameter set; NARX-NND first needs a trained network and discriminator,
trained here on data simulated from the same ROM (controllers/narx/design.py: bounded, seeded by `seed`) and packed
into the FMU's resources; the training files and their accuracy (narx_design.json) stay in out_dir/design.
"""
from __future__ import annotations

from pathlib import Path

from flexsat.controllers.narx.design import MODEL_FILE, NND_FILE, design_controller
from flexsat.fmus.build import build_fmu
from flexsat.core.params import SatelliteParams

CONTROLLER_FMUS = {"pd": "pd_controller", "nmpc": "nmpc_controller", "narx": "narx_controller"}


def prepare_controller_fmu(name: str, rom_params: SatelliteParams, out_dir: Path, seed: int) -> Path:
    if name not in CONTROLLER_FMUS:
        raise ValueError(f"unknown controller {name!r}; known: {sorted(CONTROLLER_FMUS)}")
    resources = None
    if name == "narx":
        design = design_controller(rom_params, Path(out_dir) / "design", seed)
        resources = {MODEL_FILE: design.model_file, NND_FILE: design.discriminator_file}
    return build_fmu(CONTROLLER_FMUS[name], out_dir, rom_params, resources=resources)
