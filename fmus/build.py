"""Build the project's FMUs: `build_fmu(name, out_dir, params=None) -> Path` (file `out_dir/<name>.fmu`).

Each FMU is built by pythonfmu from the slave script its plant or controller declares (fmus/registry.py), with
    resources/flexsat_params.toml   the parameter set (start values of the FMI parameters)
    resources/flexsat/              the flexsat package with the layers up to fmus (flexsat.layers_up_to("fmus")),
                                    so that the FMU runs on a machine with Python and the project's dependencies
                                    (numpy, scipy, ...) even without flexsat installed
    resources/<file>                the files of a controller's design step (e.g. the trained NARX model)
    resources/requirements.txt      the Python packages (pinned) the FMU imports, measured (fmus/requirements.py)
and checked with `fmpy.validation.validate_fmu` before it is returned. A new FMU is a declaration in the registry.
"""
from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import flexsat
from fmpy.validation import validate_fmu
from pythonfmu.builder import FmuBuilder

from flexsat.core import params as parameters

from . import registry
from .adapter import PARAMS_RESOURCE
from .requirements import requirements
from .registry import fmu_names

BUNDLED_LAYERS = flexsat.layers_up_to("fmus")
REQUIREMENTS = "requirements.txt"       # resources/requirements.txt: the Python packages the FMU imports

# Capabilities declared in <CoSimulation> (the adapter implements whole-state get/set and its serialisation).
# canHandleVariableCommunicationStepSize is the adapter's (BlockSlave.to_xml): true unless the block is fixed-step.
CAPABILITIES = {
    "needsExecutionTool": True,             # a Python interpreter with numpy/scipy must be available
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}


class FMUBuildError(RuntimeError):
    """An FMU could not be built or does not validate; the message names it."""


def build_fmu(name: str, out_dir: str | Path, params: parameters.SatelliteParams | None = None,
              resources: dict[str, str | Path] | None = None) -> Path:
    """Build FMU `name` (fmus/registry.py) with parameter set `params` (default Table I) into
    `out_dir/<name>.fmu`; `resources` (file name in resources/ -> source path) adds files such as a trained model
    (a controller with a design step needs the files it declares)."""
    resources = {k: Path(v) for k, v in (resources or {}).items()}
    try:
        spec = registry.fmu(name)
    except registry.RegistryError as exc:
        raise FMUBuildError(str(exc)) from None
    missing = [r for r in spec.resources if r not in resources]
    if missing:
        raise FMUBuildError(f"FMU {name!r} needs resource file(s) {missing} from its design step "
                            f"{spec.design} (build_fmu(..., resources=...))")
    for key, path in resources.items():
        if not path.is_file():
            raise FMUBuildError(f"FMU {name!r}: resource {key!r}: no such file {path}")
    params = params or parameters.default_params()
    script = spec.slave_file()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="flexsat_fmu_") as tmp:
        stage = Path(tmp)
        shutil.copy2(script, stage / script.name)
        parameters.save(params, stage / PARAMS_RESOURCE)
        for key, path in resources.items():
            shutil.copy2(path, stage / key)
        (stage / REQUIREMENTS).write_text("\n".join(requirements(spec.slave, str(stage))) + "\n")
        bundle = stage / "flexsat"
        bundle.mkdir()
        shutil.copy2(Path(flexsat.__file__), bundle / "__init__.py")
        for layer in BUNDLED_LAYERS:
            shutil.copytree(flexsat.layer_dir(layer), bundle / layer, ignore=shutil.ignore_patterns("__pycache__"))
        try:
            FmuBuilder.build_FMU(stage / script.name, dest=target,
                                 project_files=[stage / PARAMS_RESOURCE, stage / REQUIREMENTS, bundle]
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


def design_and_build(name: str, out_dir: str | Path, params: parameters.SatelliteParams | None = None,
                     seed: int = 0) -> Path:
    """Build FMU `name` into `out_dir/<name>.fmu`, first running its design step (if it declares one) on
    `params` with `seed`, into `out_dir/<name>-design/`, whose files become the FMU's resources."""
    spec = registry.fmu(name)
    params = params or parameters.default_params()
    resources = None
    if spec.design:
        resources = spec.design_step()(params, Path(out_dir) / f"{name}-design", seed)
        if set(resources) != set(spec.resources):
            raise FMUBuildError(f"FMU {name!r}: design step {spec.design} gave files {sorted(resources)}, "
                                f"the registry declares {sorted(spec.resources)}")
    return build_fmu(name, out_dir, params, resources=resources)


def _forget(stage: Path, module: str) -> None:
    """Undo pythonfmu's build-time import: its sys.path entry and the staged slave module, so that the FMU
    later loads its own copy from its resources folder."""
    while str(stage) in sys.path:
        sys.path.remove(str(stage))
    sys.modules.pop(module, None)
