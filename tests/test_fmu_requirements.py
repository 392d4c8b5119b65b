"""Python FMUs declare what they import (resources/requirements.txt) and run in an environment holding only that.

Every registered FMU (fmus/registry.py): a fresh virtual environment (no system site packages, no flexsat) gets the FMU's
requirements.txt and fmpy from the package index, and simulates the FMU there. The truth plant (Exudyn, about
11 MB from the index) and the NARX controller (torch, about 180 MB) take minutes to install the first time: they
run with `-m validation` (CI: FLEXSAT_REDUCED=1, a shorter simulation); the environments are kept between
sessions, keyed by the requirement list.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from flexsat.fmus import registry

from tests.conftest import REDUCED
from tests.fmu_files import fmu_for_test

CACHE = Path(os.environ.get("FLEXSAT_CACHE", Path.home() / ".cache" / "flexsat"))
# What an FMU needs beyond numpy and pythonfmu, to be found in its declaration (a test that the measurement sees
# it); the others import the ROM or the PD law (casadi).
SPECIFIC = {"nmpc_controller": "daqp", "truth_plant": "exudyn", "narx_controller": "torch"}
SLOW = {"truth_plant", "narx_controller"}
# The host leaves with os._exit once it has printed: pythonfmu 0.7.0's library destructor
# (finalizePythonInterpreter) reads an instance that the exit handlers freed already (valgrind, here), which
# aborts the process at exit now and then ("corrupted double-linked list"); the results are complete by then.
EXIT = "import os, sys\nsys.stdout.flush()\nos._exit(0)\n"


def _venv_with(requirements: list[str]) -> Path:
    """A virtual environment (no system site packages, no flexsat) with `requirements` and fmpy as the host;
    kept between sessions, keyed by the requirement list."""
    key = hashlib.sha256("\n".join(requirements).encode()).hexdigest()[:12]
    folder = CACHE / f"venv-fmu-{key}"
    python = folder / "bin" / "python"
    if not (folder / "ready").exists():
        shutil.rmtree(folder, ignore_errors=True)
        subprocess.run(["python3", "-m", "venv", str(folder)], check=True)
        done = subprocess.run([str(python), "-m", "pip", "install", "-q", *requirements, "fmpy"],
                              capture_output=True, text=True)
        assert done.returncode == 0, f"pip install {requirements} failed:\n{done.stderr[-2000:]}"
        (folder / "ready").write_text("\n".join(requirements))
    return python


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.validation) if n in SLOW else n
                                  for n in registry.fmu_names(with_design=True)])
def test_a_python_fmu_runs_with_only_its_declared_requirements(tmp_path, name):
    path = fmu_for_test(name, tmp_path)
    with zipfile.ZipFile(path) as z:
        requirements = z.read("resources/requirements.txt").decode().split()
    for package in ("numpy", "pythonfmu", SPECIFIC.get(name, "casadi")):
        assert any(r.startswith(package + "==") for r in requirements), (package, requirements)
    assert not any(r.startswith(("tomli", "flexsat")) for r in requirements)
    python = _venv_with(requirements)
    steps = 5 if REDUCED else 10
    script = (f"from fmpy import simulate_fmu\nr = simulate_fmu({str(path)!r}, stop_time={steps * 0.01!r}, "
              f"step_size=0.01)\nimport numpy as np\nassert all(np.isfinite(list(row)).all() for row in r)\n"
              f"print(len(r))\n" + EXIT)
    done = subprocess.run([str(python), "-c", script], capture_output=True, text=True, cwd=tmp_path,
                          env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert int(done.stdout.split()[-1]) == steps + 1
