"""flexsat: design, co-simulate and validate PZT vibration control of flexible satellite appendages.

The package is built from the repository's top-level folders, one folder a layer, each importing only the
layers below it (tests/test_layers.py enforces the order):

    flexsat.core         core/         parameter set and TOML loading, port names, the Block interface, units, metrics
    flexsat.plant        plant/        mode shapes, PZT laws, the ROM, the Exudyn truth plant, disturbances
    flexsat.controllers  controllers/  PD, Kalman estimator, NMPC, NARX-NND, the closed-loop runner
    flexsat.fmus         fmus/         FMI co-simulation FMUs of the plants and controllers
    flexsat.cosim        cosim/        the co-simulation master: system files, scenarios, recorder, runner
    flexsat.app          app/          the model-fidelity validation, reports, figures and the command line
"""
from __future__ import annotations

from importlib import metadata
from pathlib import Path

LAYERS: tuple[str, ...] = ("core", "plant", "controllers", "fmus", "cosim", "app")

try:
    __version__ = metadata.version("flexsat")
except metadata.PackageNotFoundError:      # a checkout that is not installed
    __version__ = "0+unknown"


def layer_dir(layer: str) -> Path:
    """The folder holding layer `layer`'s sources (a checkout's top-level folder, or site-packages/flexsat/<layer>)."""
    import importlib

    if layer not in LAYERS:
        raise KeyError(f"unknown layer {layer!r}; layers: {LAYERS}")
    return Path(importlib.import_module(f"flexsat.{layer}").__file__).parent


def layers_up_to(layer: str) -> tuple[str, ...]:
    """`layer` and every layer below it: what code of `layer` may import (and what an FMU of it bundles)."""
    return LAYERS[: LAYERS.index(layer) + 1]
