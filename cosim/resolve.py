"""Where an FMU of a system file comes from, and the cache of our FMUs (and of their design steps).

    fmu = "models/controller.fmu"   a file, relative to the system file (any tool's FMU)
    fmu = "rom_plant"               one of ours (flexsat.fmus.registry), built on demand into the FMU cache with the
                                    paper's parameter set (Table I) and seed 0, and reused while its key holds

    cached_fmu("narx_controller", params, seed) -> CachedFMU(path, design_dir, reused)

A cache entry is the folder `<cache>/<name>-<key>/` holding `<name>.fmu` and, for a controller with a design
step (e.g. the NARX training), `<name>-design/` with the design's files. The key is a hash of

    the source code   every .py/.toml/.c/.h file of the layers the FMUs bundle (core, plant, controllers, fmus)
                      and the FMU's slave script: a changed model gives a new FMU
    the parameters    the parameter set the FMU (and its design) is built from
    the seed          of the design step (only for an FMU that has one: the others take their seeds at run time)

so that a second `flexsat demo` reuses the NARX design and the FMUs of the first (`fresh=True` rebuilds them).
The cache folder is, in this order: the `fmu_dir` argument (`flexsat run --fmu-cache`), the environment variable
FLEXSAT_FMU_CACHE, ~/.cache/flexsat/fmus. Entries are written into a temporary folder and renamed into place,
so a concurrent run never sees half of one.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import flexsat
from flexsat.core.params import default_params
from flexsat.fmus import registry

SOURCE_SUFFIXES = (".py", ".toml", ".c", ".h")


@dataclass(frozen=True)
class CachedFMU:
    path: Path                  # the .fmu file
    design_dir: Path | None     # the design step's files (None: the FMU has no design step)
    reused: bool                # True: found in the cache, False: built now


def builtin_names() -> list[str]:
    """The names a system file may use for one of our FMUs."""
    return registry.fmu_names(with_design=True)


def cache_dir(fmu_dir=None) -> Path:
    if fmu_dir is not None:
        return Path(fmu_dir)
    env = os.environ.get("FLEXSAT_FMU_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "flexsat" / "fmus"


def source_hash() -> str:
    """Hash of the sources of the layers that the FMUs bundle."""
    h = hashlib.sha256()
    for layer in flexsat.layers_up_to("fmus"):
        root = flexsat.layer_dir(layer)
        for f in sorted(root.rglob("*")):
            if f.is_file() and f.suffix in SOURCE_SUFFIXES:
                h.update(f"{layer}/{f.relative_to(root)}".encode())
                h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(name: str, params=None, seed: int = 0) -> str:
    """The cache key of FMU `name` built from `params` (None: Table I) with design seed `seed` (module doc)."""
    spec = registry.fmu(name)
    h = hashlib.sha256(source_hash().encode())
    h.update(spec.slave_file().read_bytes())
    h.update(json.dumps((params or default_params()).to_dict(), sort_keys=True).encode())
    if spec.design:
        h.update(f"seed={int(seed)}".encode())
    return h.hexdigest()[:12]


def cached_fmu(name: str, params=None, seed: int = 0, fmu_dir=None, fresh: bool = False) -> CachedFMU:
    """FMU `name` from the cache, built (after its design step, if any) when missing or when `fresh`."""
    from flexsat.fmus.build import design_and_build

    spec = registry.fmu(name)
    folder = cache_dir(fmu_dir) / f"{name}-{cache_key(name, params, seed)}"
    target = folder / f"{name}.fmu"
    design = folder / f"{name}-design" if spec.design else None
    if target.is_file() and not fresh:
        return CachedFMU(target, design, reused=True)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=f".build-{name}-") as tmp:
        design_and_build(name, tmp, params, seed)
        if fresh and folder.exists():
            shutil.rmtree(folder)
        try:
            os.replace(tmp, folder)          # atomic: a concurrent run sees no half-written entry
        except OSError:
            if not target.is_file():         # not a concurrent build that landed first
                raise
        os.makedirs(tmp, exist_ok=True)      # for TemporaryDirectory's clean-up
    return CachedFMU(target, design, reused=False)


def resolve_fmu(ref: str, base_dir: Path, fmu_dir=None) -> Path:
    """The .fmu file for `ref` (see the module doc); raises FileNotFoundError / KeyError naming it."""
    if ref.endswith(".fmu"):
        path = (Path(base_dir) / ref).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"no FMU file {path}")
        return path
    names = builtin_names()
    if ref not in names:
        raise KeyError(f"{ref!r} is neither a .fmu file nor one of our FMUs {names}")
    return cached_fmu(ref, fmu_dir=fmu_dir).path
