"""Build the FMI 3.0 test FMU (lag3.c + stubs.c + modelDescription.xml) with gcc and fmpy's FMI 3 headers.

    build_fmi3_lag(out_dir) -> Path of lag3.fmu (binary for x86_64-linux)
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).parent / "c-code"


def build_fmi3_lag(out_dir) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH: cannot compile the FMI 3 test FMU")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    library = out_dir / "lag3.so"
    command = [gcc, "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{HEADERS}",
               "-o", str(library), str(HERE / "lag3.c"), str(HERE / "stubs.c"), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"gcc failed ({' '.join(command)}):\n{done.stderr}")
    fmu = out_dir / "lag3.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(HERE / "modelDescription.xml", "modelDescription.xml")
        z.write(library, "binaries/x86_64-linux/lag3.so")
        z.write(HERE / "lag3.c", "sources/lag3.c")
    return fmu
