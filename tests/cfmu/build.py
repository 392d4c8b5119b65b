"""Build the C test FMU (saturating_filter.c + modelDescription.xml) into a folder, with gcc and fmpy's FMI 2 headers.

    build_c_fmu(out_dir, fixed_step=False, state=True, outputs_after_first_step=False, terminate_at=None)
        -> Path to the .fmu

Each feature is a compile-time flag of saturating_filter.c and, where the standard has one, a capability flag
in modelDescription.xml (fixed_step: canHandleVariableCommunicationStepSize="false"; state=False:
canGetAndSetFMUstate="false"; terminate_at [s]: the FMU ends the simulation there, CFMU_TERMINATE_AT). The FMU
carries its source in sources/ and a linux64 binary. FLEXSAT_TEST_CFLAGS adds compiler flags (the sanitizer run,
tests/fmi3lag/build.py).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import uuid
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "saturating_filter.c"
HEADERS = Path(fmpy.__file__).parent / "c-code"


class CFMUBuildError(RuntimeError):
    """gcc is missing or the C FMU did not compile; the message has gcc's output."""


def variant_name(fixed_step: bool, state: bool, outputs_after_first_step: bool, terminate: bool = False) -> str:
    flags = [("fixedstep", fixed_step), ("nostate", not state), ("lateoutputs", outputs_after_first_step),
             ("terminate", terminate)]
    return "_".join(["saturating_filter"] + [tag for tag, on in flags if on])


def build_c_fmu(out_dir: str | Path, fixed_step: bool = False, state: bool = True,
                outputs_after_first_step: bool = False, terminate_at: float | None = None) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise CFMUBuildError("gcc not found on PATH: cannot compile the C test FMU")
    out_dir = Path(out_dir)
    identifier = variant_name(fixed_step, state, outputs_after_first_step, terminate_at is not None)
    guid = "{" + str(uuid.uuid4()) + "}"
    stage = out_dir / f"{identifier}_build"
    (stage / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    (stage / "sources").mkdir(exist_ok=True)
    defines = [f'-DCFMU_GUID="{guid}"']
    defines += ["-DCFMU_FIXED_STEP"] if fixed_step else []
    defines += [] if state else ["-DCFMU_NO_STATE"]
    defines += ["-DCFMU_OUTPUTS_AFTER_FIRST_STEP"] if outputs_after_first_step else []
    defines += [f"-DCFMU_TERMINATE_AT={float(terminate_at)!r}"] if terminate_at is not None else []
    library = stage / "binaries" / "linux64" / f"{identifier}.so"
    command = [gcc, "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
               *os.environ.get("FLEXSAT_TEST_CFLAGS", "").split(), f"-I{HEADERS}", *defines, "-o", str(library),
               str(SOURCE), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise CFMUBuildError(f"gcc failed ({' '.join(command)}):\n{done.stderr}")
    description = (HERE / "modelDescription.xml").read_text().format(
        model_identifier=identifier, guid=guid, variable_step=str(not fixed_step).lower(),
        state=str(state).lower())
    fmu = out_dir / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", description)
        z.write(library, f"binaries/linux64/{identifier}.so")
        z.write(SOURCE, "sources/saturating_filter.c")
    shutil.rmtree(stage)
    return fmu
