"""Where an FMU of a system file comes from: a path to an .fmu, or the name of one of ours, built on demand.

    fmu = "models/controller.fmu"   a file, relative to the system file (any tool's FMU)
    fmu = "rom_plant"               one of ours (flexsat.fmus.build.REGISTRY), built by `build_fmu` into
                                    the FMU cache and reused while the project's sources are unchanged

The cache folder is, in this order: the `fmu_dir` argument (`flexsat run --fmu-cache`), the environment
variable FLEXSAT_FMU_CACHE, ~/.cache/flexsat/fmus. Each build lands in `<cache>/<name>-<hash>/<name>.fmu`, the
hash covering the source files of the layers that the FMUs bundle (core/, plant/, controllers/, fmus/) (a changed model gives a new FMU).
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import flexsat


def builtin_names() -> list[str]:
    from flexsat.fmus.build import fmu_names
    return fmu_names()


def cache_dir(fmu_dir=None) -> Path:
    if fmu_dir is not None:
        return Path(fmu_dir)
    env = os.environ.get("FLEXSAT_FMU_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "flexsat" / "fmus"


def source_hash() -> str:
    h = hashlib.sha256()
    for layer in flexsat.layers_up_to("fmus"):
        root = flexsat.layer_dir(layer)
        for f in sorted(root.rglob("*")):
            if f.is_file() and f.suffix in (".py", ".toml", ".c", ".h"):
                h.update(f"{layer}/{f.relative_to(root)}".encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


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
    folder = cache_dir(fmu_dir) / f"{ref}-{source_hash()}"
    target = folder / f"{ref}.fmu"
    if not target.is_file():
        from flexsat.fmus.build import build_fmu
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
            built = build_fmu(ref, tmp)
            os.replace(built, target)        # atomic: a concurrent run sees no half-written FMU
    return target
