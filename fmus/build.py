"""Build the project's FMUs: `build_fmu(name, out_dir, params=None) -> Path` (file `out_dir/<name>.fmu`).

Each FMU is built by pythonfmu from its slave script (REGISTRY: FMU name -> module of fmus/), with
    resources/flexsat_params.toml   the parameter set (start values of the FMI parameters)
    resources/flexsat/              the flexsat package with the layers up to fmus (flexsat.layers_up_to("fmus")),
                                    so that the FMU runs on a machine with Python and the project's dependencies
                                    (numpy, scipy, ...) even without flexsat installed
and checked with `fmpy.validation.validate_fmu` before it is returned. A new FMU is one line in REGISTRY.
"""
from __future__ import annotations

import importlib
import shutil
import sys
import tempfile
from pathlib import Path

import flexsat
from fmpy.validation import validate_fmu
from pythonfmu.builder import FmuBuilder

from flexsat.core import params as parameters

from .adapter import PARAMS_RESOURCE

REGISTRY: dict[str, str] = {
    "rom_plant": "flexsat.fmus.rom_plant_fmu",
    "pd_controller": "flexsat.fmus.pd_fmu",
    "nmpc_controller": "flexsat.fmus.nmpc_fmu",
    "truth_plant": "flexsat.fmus.truth_plant_fmu",
}

# FMUs that wrap a trained model: built only with their model files (build_fmu(..., resources={name: path})),
# so they are not in `fmu_names()` (the FMUs buildable from the parameter set alone).
MODEL_FMUS: dict[str, tuple[str, tuple[str, ...]]] = {
    "narx_controller": ("flexsat.fmus.narx_fmu", ("narx_model.pt",)),
}

BUNDLED_LAYERS = flexsat.layers_up_to("fmus")

# Capabilities declared in <CoSimulation> (the adapter implements whole-state get/set and its serialisation).
CAPABILITIES = {
    "needsExecutionTool": True,             # a Python interpreter with numpy/scipy must be available
    "canHandleVariableCommunicationStepSize": True,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}


class FMUBuildError(RuntimeError):
    """An FMU could not be built or does not validate; the message names it."""


def fmu_names() -> list[str]:
    return list(REGISTRY)


def build_fmu(name: str, out_dir: str | Path, params: parameters.SatelliteParams | None = None,
              resources: dict[str, str | Path] | None = None) -> Path:
    """Build FMU `name` (REGISTRY or MODEL_FMUS) with parameter set `params` (default Table I) into
    `out_dir/<name>.fmu`; `resources` (file name in resources/ -> source path) adds files such as a trained model."""
    resources = {k: Path(v) for k, v in (resources or {}).items()}
    if name in MODEL_FMUS:
        module, required = MODEL_FMUS[name]
        missing = [r for r in required if r not in resources]
        if missing:
            raise FMUBuildError(f"FMU {name!r} needs resource file(s) {missing} (build_fmu(..., resources=...))")
    elif name in REGISTRY:
        module = REGISTRY[name]
    else:
        raise FMUBuildError(f"unknown FMU {name!r}; known: {fmu_names() + list(MODEL_FMUS)}")
    for key, path in resources.items():
        if not path.is_file():
            raise FMUBuildError(f"FMU {name!r}: resource {key!r}: no such file {path}")
    params = params or parameters.default_params()
    script = Path(importlib.import_module(module).__file__)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="flexsat_fmu_") as tmp:
        stage = Path(tmp)
        shutil.copy2(script, stage / script.name)
        parameters.save(params, stage / PARAMS_RESOURCE)
        bundle = stage / "flexsat"
        bundle.mkdir()
        shutil.copy2(Path(flexsat.__file__), bundle / "__init__.py")
        for layer in BUNDLED_LAYERS:
            shutil.copytree(flexsat.layer_dir(layer), bundle / layer, ignore=shutil.ignore_patterns("__pycache__"))
        for key, path in resources.items():
            shutil.copy2(path, stage / key)
        try:
            FmuBuilder.build_FMU(stage / script.name, dest=target,
                                 project_files=[stage / PARAMS_RESOURCE, bundle]
                                 + [stage / k for k in resources],
                                 **CAPABILITIES)
        finally:
            _forget(stage, script.stem)
    problems = validate_fmu(str(target))
    if problems:
        raise FMUBuildError(f"{target} does not validate:\n" + "\n".join(problems))
    return target


def build_all(out_dir: str | Path, params: parameters.SatelliteParams | None = None,
              names: list[str] | None = None) -> list[Path]:
    return [build_fmu(n, out_dir, params) for n in (names or fmu_names())]


def _forget(stage: Path, module: str) -> None:
    """Undo pythonfmu's build-time import: its sys.path entry and the staged slave module, so that the FMU
    later loads its own copy from its resources folder."""
    while str(stage) in sys.path:
        sys.path.remove(str(stage))
    sys.modules.pop(module, None)
