"""Build FMI 3.0 test FMUs written in C with gcc (tests/fmi3lag, tests/fmi3probe), with the FMI 3 machinery of the
project's C FMUs (fmus/c/fmi3.py: the refusing definitions of the functions a source lacks, the platform folder;
fmus/c/build.py: the compiler, flags and headers).

    build_fmi3_lag(out_dir) -> Path of lag3.fmu (binary for x86_64-linux)
    build_fmi3(out_dir, identifier, source, description, defines=()) -> Path of <identifier>.fmu

Every FMI 3 function that fmpy loads and the C source does not define returns fmi3Error (fmi3_unsupported.c,
generated from fmi3Functions.h); the master never calls them for a co-simulation FMU. FLEXSAT_TEST_CFLAGS adds
compiler flags, for the sanitizer run (docs/cosim.md, "Testing with FMUs of other tools"):
FLEXSAT_TEST_CFLAGS="-fsanitize=address,undefined -fno-sanitize-recover=all".
"""
from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

from flexsat.fmus.c import fmi3
from flexsat.fmus.c.build import TOOLCHAINS, compile_binary

HERE = Path(__file__).resolve().parent
LINUX = next(t for t in TOOLCHAINS if t.platform == "linux64")


def build_fmi3(out_dir, identifier: str, source: Path, description: str, defines=()) -> Path:
    """Compile `source` (+ the generated refusals) into binaries/x86_64-linux/<identifier>.so and zip the FMU with
    the model description text and the source."""
    if shutil.which(LINUX.compiler) is None:
        raise RuntimeError("gcc not found on PATH: cannot compile the FMI 3 test FMU")
    out_dir = Path(out_dir)
    stage = out_dir / f"{identifier}_sources"
    stage.mkdir(parents=True, exist_ok=True)
    shutil.copy2(source, stage / source.name)
    (stage / "fmi3_unsupported.c").write_text(fmi3.unsupported_source(source.read_text()))
    library = out_dir / f"{identifier}.so"
    compile_binary(LINUX, stage, library, (*defines, *os.environ.get("FLEXSAT_TEST_CFLAGS", "").split()))
    fmu = out_dir / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", description)
        z.write(library, f"binaries/{fmi3.PLATFORM_TUPLES[LINUX.platform]}/{identifier}.so")
        z.write(source, f"sources/{source.name}")
    return fmu


def build_fmi3_lag(out_dir) -> Path:
    return build_fmi3(out_dir, "lag3", HERE / "lag3.c", (HERE / "modelDescription.xml").read_text())
